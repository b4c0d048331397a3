"""``python -m flexarm_mj.mjcf``: the command line of :mod:`flexarm_mj.cli.mjcf` (kept at this address)."""

if __name__ == "__main__":
    import runpy

    runpy.run_module("flexarm_mj.cli.mjcf", run_name="__main__", alter_sys=True)
