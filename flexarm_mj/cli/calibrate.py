"""Command line: from a lab log to a verified lab controller (:mod:`flexarm_mj.studies.calibrate`)::

  python -m flexarm_mj calibrate LOG.csv --free ks,bs,ka,bv,M2 [--params known.toml] --out DIR \\
      [--case case2] [--structure integral|static] [--draws 20] [--require e1_max=1e-4,e3_max=1e-4,yield=0.9]

Identifies the free parameters, designs the lab controller on the estimates, analyses its margins
at the estimate and the corners of the 95 % box, and runs a Monte-Carlo over the identified
uncertainty. Writes :data:`OUTPUTS` into ``DIR`` together (all or none): ``identified.toml``,
``design.json`` (the export's format: gains, estimator, the parameters it was designed on; ``run
--controller lab --design-params design.json`` runs it), ``report.md`` (the verdict first),
``calibration.json``, ``calibration.png`` (the Monte-Carlo's errors against the requirements),
and the identification's ``identification.md``, ``identification.json``, ``fit.png``.

A log the model does not explain stops after the identification: ``report.md`` is the
identification's (its first line says so), with ``fit.png`` and ``identification.json``; no
``identified.toml``, no design; exit 1. A calibration whose verdict is ``misses`` writes every file
and exits 0 (the verdict is in ``report.md``'s first lines and on stdout). Progress on stderr.
Python spelling: ``python -m flexarm_mj calibrate`` only (the package root holds no more modules).
"""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj calibrate")

import sys

from flexarm_mj.cli.boundary import (OneLineParser, guarded, prepare_out_dir, remove_created_dirs, run_cli,
                                     timed_progress)
from flexarm_mj.cli.flags import integer
from flexarm_mj.cli.identify import add_fit_flags
from flexarm_mj.errors import EXIT_CODES, CliError

__all__ = ["main", "build_parser", "OUTPUTS"]

#: The files a calibration writes into ``--out`` (replacing those of an earlier calibration).
OUTPUTS = ("identified.toml", "design.json", "report.md", "calibration.json", "calibration.png",
           "identification.md", "identification.json", "fit.png")


def build_parser() -> OneLineParser:
    from flexarm_mj.studies.calibrate import DEFAULT_DRAWS, DEFAULT_REQUIREMENTS, DEFAULT_SEED

    ap = OneLineParser(prog="python -m flexarm_mj calibrate",
                       description="Identify the arm from a lab log, re-design the lab controller on the estimates, "
                                   "check its margins over the 95 % box and its yield over the uncertainty.")
    ap.add_argument("log", metavar="LOG", help="the lab log (.csv or .npz; docs/identification.md)")
    ap.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_fit_flags(ap)
    ap.add_argument("--case", choices=("case1", "case2"), help="the case designed for (default the log header's)")
    ap.add_argument("--structure", choices=("integral", "static"), default="integral",
                    help="the lab law designed (default integral)")
    ap.add_argument("--draws", type=integer("--draws", 1), metavar="N",
                    help=f"Monte-Carlo runs (default {DEFAULT_DRAWS})")
    ap.add_argument("--seed", type=integer("--seed", 0), help=f"seed of the Monte-Carlo draws (default {DEFAULT_SEED})")
    ap.add_argument("--engine", choices=("analytic", "mujoco"), help="plant of the Monte-Carlo runs (default analytic)")
    ap.add_argument("--require", metavar="K=V,...",
                    help="requirements of the yield: e1_max, e3_max [rad], yield (default "
                         + ",".join(f"{k}={v:g}" for k, v in DEFAULT_REQUIREMENTS.items()) + ")")
    ap.add_argument("--quiet", action="store_true", help="print nothing on success")
    return ap


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    return guarded("flexarm_mj calibrate", _main, sys.argv[1:] if argv is None else list(argv))


def _requirements(text: str | None) -> dict | None:
    from flexarm_mj.errors import ParameterError
    from flexarm_mj.sweep.montecarlo import parse_requirements

    if text is None:
        return None
    table = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        k, sep, v = part.partition("=")
        try:
            if not sep:
                raise ValueError
            table[k.strip()] = float(v)
        except ValueError:
            raise CliError(f"--require {text!r}: give K=V pairs, e.g. e1_max=1e-4,e3_max=1e-4,yield=0.9") from None
    try:
        return parse_requirements({"requirements": table}, True)
    except ParameterError as exc:
        raise CliError(f"--require: {str(exc).replace('[requirements] ', '')}") from None


def _main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    import flexarm_mj as fm
    from flexarm_mj.errors import ParameterError
    from flexarm_mj.ident import read_log
    from flexarm_mj.ident.fit import check_setup, start_params
    from flexarm_mj.model.fileio import check_input_file, staged_output, write_json, write_text
    from flexarm_mj.studies import calibrate as cb

    req = _requirements(args.require)
    if args.params is not None:
        check_input_file(args.params, "--params")
    log = read_log(args.log)                    # every check before any output
    case = args.case or log.case
    if not case:
        raise CliError(f"the log {args.log!r} does not name its case (no 'case' header key): give --case")
    if log.case and args.case and log.case != args.case:
        raise CliError(f"--case {args.case} contradicts the log's header (case = {log.case})")
    free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    params0, note, warning = start_params(log, fm.load_params(args.params) if args.params else None, free)
    opts = {k: getattr(args, k) for k in ("window", "delay", "drive") if getattr(args, k) is not None}
    if args.sigma is not None:
        opts["noise"] = args.sigma
    try:
        check_setup(log, free, params0, **opts)
    except ParameterError as exc:
        raise ParameterError(f"{str(exc).replace('identify: ', '', 1)} (log {args.log!r})") from None
    if warning:
        print(warning, file=sys.stderr, flush=True)
    if note and not args.quiet:
        print(note, file=sys.stderr, flush=True)
    out, created = prepare_out_dir(args.out)
    progress = timed_progress("calibrate", args.quiet, 6)
    try:
        cal = cb.calibrate(log, free, params0, case=case, structure=args.structure,
                           draws=cb.DEFAULT_DRAWS if args.draws is None else args.draws, requirements=req,
                           seed=cb.DEFAULT_SEED if args.seed is None else args.seed,
                           engine=args.engine or "analytic", progress=progress, **opts)
        res = cal.ident
        with staged_output(out, OUTPUTS) as st:      # the one commit point: the files or none
            if not cal.adequate:                     # stop after step 1: the identification's report only
                write_text(st.path("report.md"), res.report())
            else:
                from flexarm_mj.export.lab import design_record
                from flexarm_mj.export.package import design_json

                write_text(st.path("identified.toml"), res.to_toml())
                write_text(st.path("design.json"), design_json(design_record(cal.law), case=case))
                write_text(st.path("report.md"), cb.report_markdown(cal))
                write_json(st.path("calibration.json"), cb.as_dict(cal))
                cb.figure(cal, st.path("calibration.png"))
                write_text(st.path("identification.md"), res.report())
            res.figure(st.path("fit.png"))
            write_json(st.path("identification.json"), res.as_dict())
    except BaseException:
        remove_created_dirs(created)
        raise
    if not cal.adequate:
        print(f"calibrate: {cal.verdict()}", file=sys.stderr, flush=True)
        if not args.quiet:
            print("files written:", *[f"  {p}" for p in st.files], sep="\n")
        return EXIT_CODES["failed"]
    if not args.quiet:
        print(f"verdict: {cal.verdict()}", *[f"  {k} = {res.values[k]:.8g} ± {res.stderr[k]:.3g}" for k in res.free],
              "files written:", *[f"  {p}" for p in st.files], sep="\n")
    return 0


if __name__ == "__main__":
    run_cli("flexarm_mj calibrate", _main)
