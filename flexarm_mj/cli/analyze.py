"""Command line: ``python -m flexarm_mj analyze case2 --controller lab --out DIR`` — loop poles and margins.

Writes ``analysis.md`` (margins per motor, modes, what the model includes, the ±30 % robustness
table), ``bode.png`` (the loop transfer of each motor, margins marked), ``poles.png`` and
``robustness.png`` (margins against each parameter) into DIR; without ``--out`` prints the
Markdown. Exit codes as every tool of the package (:mod:`flexarm_mj.cli.boundary`): 0 ok, 2 bad
input or a controller/case with no linear analysis (one line on stderr, nothing written), 130/143
interrupted.
"""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj analyze")

import argparse
import sys

from flexarm_mj.cli.boundary import OneLineParser, guarded, prepare_out_dir, remove_created_dirs, run_cli
from flexarm_mj.cli.flags import add_law_flags, check_law_flags, controllers, law_options
from flexarm_mj.errors import CliError

__all__ = ["main", "build_parser", "OUTPUTS"]

#: The files this command writes into ``--out`` (those of an earlier analysis not written again
#: are removed at the commit, e.g. ``robustness.png`` after ``--no-robustness``).
OUTPUTS = ("analysis.md", "bode.png", "poles.png", "robustness.png")

EXAMPLES = """examples:
  python -m flexarm_mj analyze case1 --controller pd
  python -m flexarm_mj analyze case2 --controller lab --out renders/loop_lab_case2
  python -m flexarm_mj analyze case2 --controller pd --at 15 16.5 18
  python -m flexarm_mj analyze case1 --controller lab --delay --ideal-sensors --out /tmp/lab
"""


def build_parser() -> argparse.ArgumentParser:
    from flexarm_mj.model.cases import CASES

    ap = OneLineParser(prog="python -m flexarm_mj analyze", description=__doc__.split("\n\n")[0], epilog=EXAMPLES,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=list(CASES))
    laws = controllers()
    ap.add_argument("--controller", default="pd", choices=list(laws))
    ap.add_argument("--at", type=float, nargs="+", help="case 2: frozen times [s] (default four over 2π s after 15 s)")
    ap.add_argument("--delay", action="store_true", help="lab: the one-sample computation delay")
    ap.add_argument("--ideal-sensors", action="store_true", help="lab: the true state, no encoders' velocity filter")
    ap.add_argument("--no-robustness", action="store_true",
                    help="skip the ±30 %% parameter study (ks, bs, M2; L2 on case 2) and robustness.png")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    ap.add_argument("--out", help="folder for analysis.md, bode.png, poles.png, robustness.png (default: print "
                                  "the Markdown)")
    add_law_flags(ap, laws)     # the laws' declared options (e.g. --feedforward, a plugin's own)
    return ap


def _body(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    opts = {}
    if args.delay or args.ideal_sensors:
        if args.controller != "lab":
            raise CliError("--delay and --ideal-sensors apply to --controller lab only")
        if args.delay:
            opts["delay"] = True
        if args.ideal_sensors:
            opts["encoder_counts"] = None
    check_law_flags(args, [args.controller])
    opts.update(law_options(args, args.controller))
    out = created = None
    if args.out is not None:
        out, created = prepare_out_dir(args.out)      # checked before any work
    say = _progress(args.quiet)
    try:
        from flexarm_mj.analysis.loop import analyze, check_analysable

        check_analysable(args.case)                  # a bad case: its one line, no progress line before it
        say(f"designing and linearising {args.controller} on {args.case}")

        result = analyze(args.case, args.controller, at=args.at, **opts)
        from flexarm_mj.analysis.loop_report import bode_figure, poles_figure, report_markdown, robustness_figure
        from flexarm_mj.analysis.loop_robustness import robustness, table

        text = report_markdown(result)
        rows = None
        if not args.no_robustness:
            say("robustness: one parameter at a time, ±30 %")
            rows = robustness(args.case, args.controller, at=args.at,
                              progress=lambda k, n, p, f: say(f"robustness {k}/{n}: {p} × {f:g}"), **opts)
            text += ("\n## Robustness: one parameter at a time, ±30 %, the controller on its nominal design\n\n"
                     + table(rows) + "\n")
        if out is None:
            print(text)
            return 0
        from flexarm_mj.model.fileio import save_figure, staged_output, write_text

        say("writing analysis.md and the figures")
        with staged_output(out, OUTPUTS) as st:      # the one commit point: all four files or none
            write_text(st.path("analysis.md"), text)
            save_figure(bode_figure(result), st.path("bode.png"))
            save_figure(poles_figure(result), st.path("poles.png"))
            if rows is not None:
                save_figure(robustness_figure(rows, f"{args.controller} on {args.case}: margins as one "
                                                    "parameter varies (nominal design)"), st.path("robustness.png"))
    except BaseException:
        if created:
            remove_created_dirs(created)
        raise
    print("\n".join(f"{f}  (replaced the earlier one)" if f.name in st.replaced else str(f) for f in st.files))
    if st.removed:
        print(f"removed from the earlier analysis (not written by this one): {', '.join(st.removed)}")
    return 0


def _progress(quiet: bool):
    """``say(msg)``: one progress line on stderr, ``analyze: [elapsed s] msg`` (nothing when quiet)."""
    import time

    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if not quiet:
            print(f"analyze: [{time.perf_counter() - t0:5.1f} s] {msg}", file=sys.stderr, flush=True)
    return say


def main(argv: list[str] | None = None) -> int:
    """Entry point: the error boundary of :func:`flexarm_mj.cli.boundary.guarded` around the analysis."""
    return guarded("flexarm_mj analyze", _body, sys.argv[1:] if argv is None else list(argv))


if __name__ == "__main__":
    run_cli("flexarm_mj analyze", _body)
