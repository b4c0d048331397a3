"""``python -m flexarm_mj COMMAND [ARGS]``: one entry for every command line of the package.

COMMAND is one of :data:`COMMANDS`; the rest of the line goes to that command unchanged
(``python -m flexarm_mj analyze case2 --controller lab`` is ``analyze``'s ``case2 --controller lab``).
"""

import sys

#: Command name → the module whose ``__main__`` block runs it.
COMMANDS = {
    "run": "flexarm_mj.cli.run", "analyze": "flexarm_mj.cli.analyze", "identify": "flexarm_mj.cli.identify",
    "view": "flexarm_mj.cli.view", "sweep": "flexarm_mj.sweep", "mjcf": "flexarm_mj.cli.mjcf",
    "export": "flexarm_mj.cli.export", "calibrate": "flexarm_mj.cli.calibrate",
}
USAGE = "usage: python -m flexarm_mj {" + ",".join(COMMANDS) + "} [ARGS ...]   (COMMAND --help for its options)"

if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(USAGE)
        sys.exit(0 if len(sys.argv) >= 2 else 2)
    name = sys.argv[1]
    if name not in COMMANDS:
        print(f"flexarm_mj: error: unknown command {name!r}; {USAGE}", file=sys.stderr)
        sys.exit(2)
    import runpy

    sys.argv = [f"python -m flexarm_mj {name}", *sys.argv[2:]]
    runpy.run_module(COMMANDS[name], run_name="__main__", alter_sys=True)
