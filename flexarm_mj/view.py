"""``python -m flexarm_mj.view``: the command line of :mod:`flexarm_mj.cli.view` (kept at this address)."""

if __name__ == "__main__":
    import runpy

    runpy.run_module("flexarm_mj.cli.view", run_name="__main__", alter_sys=True)
