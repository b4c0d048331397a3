"""Command line::

    python -m flexarm_mj export CASE --controller lab [--params FILE.toml] [--design-params FILE.toml]
                                [lab options] [--duration S] [--float] [--check] --out DIR

writes the lab controller of CASE as self-contained C (:mod:`flexarm_mj.export`): ``flexarm_lab.c``,
``flexarm_lab.h``, ``README.md``, ``design.json``. Exporting needs no compiler; ``--check``
compiles the C with the strict line (:data:`flexarm_mj.export.cc.CFLAGS`) and compares one second
of samples with the CasADi sample function (bit for bit; with ``--float`` it states the largest
deviation) before the files are moved into place: a compile error or a mismatch is one line, exit 2,
and nothing written; without a compiler ``--check`` is refused before the design.
"""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj export")

__all__ = ["main"]

PROG = "python -m flexarm_mj export"


def main(argv: list[str] | None = None) -> int:
    """``python -m flexarm_mj export ...``; returns the exit code (bad input: one line, exit 2, nothing written)."""
    from flexarm_mj.cli.boundary import guarded

    return guarded(PROG, _main, argv)


def _parser():
    from flexarm_mj.cli.boundary import OneLineParser
    from flexarm_mj.cli.flags import add_lab_flags, positive_float

    ap = OneLineParser(prog=PROG, description="Export the lab controller as self-contained C99.")
    ap.add_argument("case", choices=("case1", "case2"), help="the case whose reference the controller tracks")
    ap.add_argument("--controller", required=True, choices=("lab",), help="the controller to export (lab)")
    ap.add_argument("--params", metavar="FILE.toml", help="parameter overrides of the arm (name = value)")
    ap.add_argument("--design-params", metavar="FILE",
                    help="parameters the design is made on: a .toml, or a design.json (default: those of --params)")
    ap.add_argument("--duration", type=positive_float("--duration"), default=20.0, metavar="S",
                    help="length of the plan table [s] (default 20; after it the last row is held)")
    ap.add_argument("--float", action="store_true", dest="single",
                    help="single-precision arithmetic (targets without double); deviates from the double export")
    ap.add_argument("--check", action="store_true",
                    help="compile the C (cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic) and compare it with CasADi")
    ap.add_argument("--out", required=True, metavar="DIR", help="output folder")
    ap.add_argument("--debug", action="store_true", help="print the traceback of an unexpected error")
    add_lab_flags(ap)
    return ap


def _main(argv: list[str]) -> int:
    from flexarm_mj.cli.boundary import prepare_out_dir, remove_created_dirs
    from flexarm_mj.errors import CliError
    from flexarm_mj.model.fileio import check_input_file

    args = _parser().parse_args(argv)
    if args.seed is not None:
        raise CliError("--seed: the noise seed is the simulation's, not the controller's (the design uses --noise)")
    for flag in ("params", "design_params"):
        if getattr(args, flag) is not None:
            check_input_file(getattr(args, flag), "--" + flag.replace("_", "-"))
    if args.check:
        from flexarm_mj.export.cc import find_cc

        if find_cc() is None:           # before the design: a check that cannot run writes nothing
            raise CliError("--check needs a C compiler (cc, gcc or clang) on PATH; none here (without --check "
                           "the export needs none)")
    out, created = prepare_out_dir(args.out)      # before the design: an unwritable --out costs nothing
    try:
        st, checked = _export(args, out)
    except BaseException:
        remove_created_dirs(created)
        raise
    for p in st.files:
        print(f"wrote {p}" + ("  (replaced the earlier one)" if p.name in st.replaced else ""))
    if checked:
        print(checked)
    return 0


def _export(args, out):
    """The design, the files staged in ``out`` and (``--check``) checked, then committed."""
    import math

    import flexarm_mj as fm
    from flexarm_mj.cli.flags import lab_options
    from flexarm_mj.export.lab import counts_sample
    from flexarm_mj.export.package import FILES, stage_export
    from flexarm_mj.model.fileio import staged_output

    case = fm.get_case(args.case)
    params = case.default_params()
    if args.params is not None:
        params = fm.load_params(args.params, params)
    from flexarm_mj.cli.flags import load_design_params

    design = load_design_params(args.design_params, case.default_params()) if args.design_params else None
    opts = lab_options(args, "analytic")
    law = fm.make_controller("lab", params, reference=case.reference, start_pose=tuple(case.x0[0::2]),
                             design_params=design, **opts)
    sample = counts_sample(law, case.x0)
    n_rows = int(math.floor(args.duration / law.period + 1e-9))
    checked = None
    # the one commit point: the four files, checked (--check) before they are moved into place, or
    # none of them (a signal, a full disk, a compile error or a mismatch leaves the folder as it was)
    with staged_output(out, FILES) as st:
        stage_export(st, sample, n_rows, args.case, "float" if args.single else "double")
        if args.check:
            from flexarm_mj.export.sil import check_export

            checked = check_export(sample, st.dir, exact=not args.single)
    return st, checked


if __name__ == "__main__":
    from flexarm_mj.cli.boundary import run_cli

    run_cli(PROG, _main)
