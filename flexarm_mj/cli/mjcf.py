"""Command line (works from an installed package too)::

    python -m flexarm_mj.mjcf [--out DIR] [--variant NAME | --params FILE.toml]

writes ``flexarm.xml`` and ``scene.xml`` (:mod:`flexarm_mj.model.mjcf`) atomically into ``DIR``
(default: the checkout's ``models/`` when run from the repository, else ``./models``).
"""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj.mjcf")

from flexarm_mj.model.mjcf import default_models_dir, write_models
from flexarm_mj.model.params import ArmParams, load_params, variant

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """``python -m flexarm_mj.mjcf [--out DIR] [--variant NAME | --params FILE.toml]``; returns the exit code.

    The boundary of every tool (:mod:`flexarm_mj.cli.boundary`): bad input or an ``--out`` that
    cannot be written is one line and exit 2 with nothing written; SIGINT/SIGTERM 130/143; the two
    files are written together or not at all.
    """
    from flexarm_mj.cli.boundary import guarded

    return guarded("flexarm_mj.mjcf", _main, argv)


def _main(argv: list[str]) -> int:
    from flexarm_mj.cli.boundary import OneLineParser, prepare_out_dir, remove_created_dirs
    from flexarm_mj.model.fileio import check_input_file

    ap = OneLineParser(prog="python -m flexarm_mj.mjcf",
                       description="Write the MJCF arm (flexarm.xml) and its scene (scene.xml).")
    ap.add_argument("--out", default=None,
                    help="output folder (default: the checkout's models/ when run from the repository, else ./models)")
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--variant", help="a case-2 variant of Tables 3-6, e.g. L2_0.05_M2_1 (default Table 1)")
    group.add_argument("--params", help="a TOML file of ArmParams overrides")
    ap.add_argument("--debug", action="store_true", help="print the traceback of an unexpected error")
    args = ap.parse_args(argv)
    if args.params is not None:
        check_input_file(args.params, "--params")
    params = variant(args.variant) if args.variant else load_params(args.params) if args.params else ArmParams()
    out, created = prepare_out_dir(str(default_models_dir() if args.out is None else args.out))
    try:
        paths = write_models(params, out)
    except BaseException:
        remove_created_dirs(created)
        raise
    for path in paths:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    from flexarm_mj.cli.boundary import run_cli

    run_cli("flexarm_mj.mjcf", _main)
