"""Command line: identify the arm from a lab log, or record one.

Identify (writes ``identified.toml``, loadable with ``run --params``, ``report.md`` and ``fit.png``)::

  python -m flexarm_mj identify LOG.csv --free ks,bs,ka,bv,M2 --params known.toml --out DIR

Record an experiment (the lab controller designed on the nominal arm, run on a plant)::

  python -m flexarm_mj identify --record case2 --engine mujoco --noise 1 --seed 3 --out log.csv \\
      [--plant truth.toml] [--duration 20] [--multisine 2]

A fit the model does not explain (the adequacy test of :mod:`flexarm_mj.ident.adequacy` fails,
or the fit does not converge) writes ``report.md`` (its first line says so, with the figures),
``fit.png`` and ``identification.json``, no ``identified.toml``, and exits with 1.

A bad log (missing column, t not increasing or not uniform, NaN, counts that are not integers,
another resolution with ``--counts``, an empty file) is one line on stderr, exit 2, and nothing is
written (the log is read and checked before the output folder is touched). Exit codes:
:mod:`flexarm_mj.cli.boundary`.
"""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj identify")

import sys

from flexarm_mj.cli.boundary import (OneLineParser, guarded, prepare_out_dir, remove_created_dirs, run_cli,
                                     timed_progress)
from flexarm_mj.cli.flags import integer, nonnegative_float, positive_float
from flexarm_mj.errors import EXIT_CODES, CliError

__all__ = ["main", "build_parser", "OUTPUTS"]

#: The files an identification writes into ``--out``: written together, replacing those of an
#: earlier identification in the folder (so a folder never mixes two fits).
OUTPUTS = ("identified.toml", "report.md", "fit.png", "identification.json")


def add_fit_flags(ap) -> None:
    """The fit's flags, shared by ``identify`` and ``calibrate``: --free, --params, --window, --delay,
    --drive, --sigma."""
    ap.add_argument("--free", default="ks,bs,ka,bv,M2", metavar="NAMES",
                    help="parameters to identify, comma-separated (default ks,bs,ka,bv,M2)")
    ap.add_argument("--params", metavar="FILE.toml",
                    help="known parameters and starting point (name = value; variant = ...; default the log "
                         "header's, else Table 1)")
    ap.add_argument("--window", type=positive_float("--window"), metavar="S", help="window length [s] (default 0.5)")
    ap.add_argument("--delay", type=integer("--delay"), metavar="N",
                    help="computation delay [samples] replayed (default the log header's delay_samples, else 0)")
    ap.add_argument("--drive", choices=("lag", "pi"),
                    help="drive model of the replay: the first-order current loop (lag) or a PI loop with back-EMF "
                         "(pi); default the log header's drive, else lag")
    ap.add_argument("--sigma", type=nonnegative_float("--sigma"), metavar="COUNTS",
                    help="encoder noise σ of the adequacy test (and of calibrate's design; default the log "
                         "header's noise_counts, else estimated)")


def build_parser() -> OneLineParser:
    ap = OneLineParser(prog="python -m flexarm_mj identify",
                       description="Identify the arm's parameters from a lab log (or record a log with --record).")
    ap.add_argument("log", nargs="?", metavar="LOG", help="the lab log (.csv or .npz; docs/identification.md)")
    ap.add_argument("--out", required=True, metavar="DIR|FILE",
                    help="output folder (identify) or log file .csv/.npz (--record)")
    add_fit_flags(ap)
    ap.add_argument("--counts", type=integer("--counts"), metavar="N",
                    help="the encoder resolution expected [counts per revolution]; a log of another is refused")
    ap.add_argument("--coulomb", metavar="FC1,FC2",
                    help="Coulomb friction on the link joints in the replay [N m]: known, or the start of a freed "
                         "fc1/fc2, in place of the --params file's (default: that file's fc1, fc2, else 0,0: none)")
    g = ap.add_argument_group("recording (--record)")
    g.add_argument("--record", choices=("case1", "case2"), help="record a log of this case instead of identifying")
    g.add_argument("--engine", choices=("mujoco", "analytic"), help="the plant's engine (default mujoco)")
    g.add_argument("--plant", metavar="FILE.toml", help="the plant's parameters (default: the case's nominal arm)")
    g.add_argument("--noise", type=nonnegative_float("--noise"), metavar="COUNTS",
                   help="encoder noise σ [counts] (default 1)")
    g.add_argument("--seed", type=integer("--seed"), help="noise seed (default 0)")
    g.add_argument("--duration", type=positive_float("--duration"), metavar="S", help="length of the record [s] (20)")
    g.add_argument("--multisine", type=nonnegative_float("--multisine"), metavar="A",
                   help="add a multisine of this peak [A] to the commands after the start (default 0: none)")
    ap.add_argument("--quiet", action="store_true", help="print nothing on success")
    return ap


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    return guarded("flexarm_mj identify", _main, sys.argv[1:] if argv is None else list(argv))


_RECORD_ONLY = ("engine", "plant", "noise", "seed", "duration", "multisine")
_IDENTIFY_ONLY = ("window", "counts", "delay", "sigma", "coulomb", "drive")


def _main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.record:
        if args.log is not None:
            raise CliError("give either a LOG to identify or --record CASE, not both")
        bad = [f"--{k}" for k in _IDENTIFY_ONLY if getattr(args, k) is not None]
        if bad or args.free != "ks,bs,ka,bv,M2":
            raise CliError(f"{', '.join(bad) or '--free'} does not apply to --record")
        return _record(args)
    if args.log is None:
        raise CliError("give a LOG to identify (or --record CASE to record one)")
    bad = [f"--{k}" for k in _RECORD_ONLY if getattr(args, k) is not None]
    if bad:
        raise CliError(f"{', '.join(bad)} applies to --record only")
    return _identify(args)


def _say(args, *lines) -> None:
    if not args.quiet:
        print(*lines, sep="\n", flush=True)


def _record(args) -> int:
    from pathlib import Path

    import flexarm_mj as fm
    from flexarm_mj.ident.excitation import record_log

    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".npz"):
        raise CliError(f"--out {args.out!r}: with --record, the log file must end in .csv or .npz")
    if out.is_dir():
        raise CliError(f"--out {args.out!r} is a folder; with --record give a log file name")
    case = fm.get_case(args.record)
    nominal = case.default_params()
    design = fm.load_params(args.params, nominal) if args.params else nominal
    plant = fm.load_params(args.plant, nominal) if args.plant else design
    try:        # the log's folder is created and probed before the physics (removed again on failure)
        _, created = prepare_out_dir(str(out.parent))
    except CliError as exc:
        raise CliError(f"--out {args.out!r}: {str(exc).replace('--out ', 'its folder ', 1)}") from None
    if not args.quiet:
        print(f"identify: recording {args.record} on {args.engine or 'mujoco'} (a closed-loop run, then the log)",
              file=sys.stderr, flush=True)
    try:
        path = record_log(out, args.record, engine=args.engine or "mujoco", plant=plant, design=design,
                          duration=args.duration or 20.0, noise=1.0 if args.noise is None else args.noise,
                          seed=args.seed or 0, multisine=args.multisine or 0.0)
    except BaseException:
        remove_created_dirs(created)
        raise
    _say(args, f"log written: {path}")
    return 0


def _identify(args) -> int:
    import flexarm_mj as fm
    from flexarm_mj.model.fileio import write_json, write_text
    from flexarm_mj.ident import identify, read_log

    log = read_log(args.log, counts_per_rev=args.counts)       # every check before any output
    free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    from flexarm_mj.ident.fit import check_setup, start_params

    params0, note, warning = start_params(log, fm.load_params(args.params) if args.params else None, free)
    opts = {} if args.window is None else {"window": args.window}
    if args.delay is not None:
        opts["delay"] = args.delay
    if args.sigma is not None:
        opts["noise"] = args.sigma
    if args.drive is not None:
        opts["drive"] = args.drive
    if args.coulomb is not None:
        parts = [v.strip() for v in args.coulomb.split(",")]
        try:
            opts["coulomb"] = tuple(float(v) for v in parts)
        except ValueError:
            raise CliError(f"--coulomb {args.coulomb!r}: give two numbers FC1,FC2 [N m]") from None
    from flexarm_mj.errors import ParameterError

    try:
        check_setup(log, free, params0, **opts)
    except ParameterError as exc:       # e.g. too few windows: the message names the log
        raise ParameterError(f"{str(exc).replace('identify: ', '', 1)} (log {args.log!r})") from None
    if warning:
        print(warning, file=sys.stderr, flush=True)
    if note:
        _say(args, note)
    out, created = prepare_out_dir(args.out)
    from flexarm_mj.model.fileio import staged_output
    progress = timed_progress("identify", args.quiet)
    try:
        progress(f"fitting {', '.join(free)} to {args.log}")
        res = identify(log, free, params0, progress=progress, **opts)
        with staged_output(out, OUTPUTS) as st:      # the one commit point: the files or none
            if res.adequate:                          # a misfit writes no loadable parameters
                write_text(st.path("identified.toml"), res.to_toml())
            write_text(st.path("report.md"), res.report())
            res.figure(st.path("fit.png"))
            write_json(st.path("identification.json"), res.as_dict())
    except BaseException:
        remove_created_dirs(created)
        raise
    _say(args, res.verdict(), *[f"  {k} = {res.values[k]:.8g} ± {res.stderr[k]:.3g}"
                                f"{'' if res.identifiable[k] else '  (not identifiable)'}" for k in res.free],
         "files written:", *[f"  {p}" + ("  (replaced the earlier one)" if p.name in st.replaced else "")
                             for p in st.files],
         *([f"removed from the earlier identification: {', '.join(st.removed)}"] if st.removed else []))
    if not res.adequate:
        if args.quiet:
            print(res.verdict(), file=sys.stderr, flush=True)
        return EXIT_CODES["failed"]
    return 0


if __name__ == "__main__":
    run_cli("flexarm_mj identify", _main)
