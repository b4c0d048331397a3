"""Command line: ``python -m flexarm_mj.sweep SPEC.toml [--workers N | --scheduler ADDRESS] [--out DIR] [--resume]``."""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj.sweep")

import argparse
import os
import sys
from pathlib import Path

EPILOG = """examples:
  python -m flexarm_mj.sweep spec.toml --workers 2 --out sweeps/l2m2
  python -m flexarm_mj.sweep spec.toml --out sweeps/l2m2 --resume     # after a crash: only what is missing
  python -m flexarm_mj.sweep spec.toml --scheduler tcp://10.0.0.5:8786 # an existing Dask cluster

outputs (in --out, default sweeps/<spec name>):
  results.parquet              one row per point (docs/sweeps.md lists the columns and units)
  spec.json                    the validated spec
  heatmap_<metric>_<x>_<y>.png with a grid of >= 2 axes;  histogram_<metric>.png with [random]
  robustness.json, .md         with [random]: the robustness report and its verdict; with its
  robustness_histograms.png, robustness_ecdf.png   figures
  npz/<key>.npz                with npz = true in the spec

exit codes: 0 done (unstable or failed points are rows of the table), 2 bad input (one line on
stderr, nothing written; also a scheduler with no worker, or a worker that does not answer,
within --timeout), 3 points lost with
their workers or the scheduler (every worker or the scheduler gone for --timeout; the table is written, no report; --resume completes them),
130/143 interrupted (finished points are kept; --resume continues)
"""


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers must be an integer >= 1, got {text!r}") from None
    if not 1 <= n <= 1024:
        raise argparse.ArgumentTypeError(f"--workers must be an integer in [1, 1024], got {text!r}")
    return n


def _timeout(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--timeout must be a number of seconds, got {text!r}") from None
    if not 0 < v <= 3600:          # inf or 1e300 would overflow Dask's timers
        raise argparse.ArgumentTypeError(f"--timeout must be in (0, 3600] s, got {text!r}")
    return v


def _quiet_dask() -> None:
    """Dask's, Tornado's and asyncio's own log records (a closed comm while the cluster stops on an
    interrupt, a worker restarted) stay off stderr: the tool's outcome is its one line and exit
    code, a lost worker is retried (``runner``), a task's error is a row of the table."""
    import logging

    logging.disable(logging.CRITICAL)       # every logger of this process: the tool itself prints, never logs


def main(argv=None) -> int:
    """Run the sweep CLI; return the exit code (flexarm_mj.cli.boundary's boundary: one line, 2/1/130/143)."""
    from flexarm_mj.cli.boundary import guarded

    return guarded("flexarm_mj.sweep", _main, argv)


def _main(argv) -> int:
    from flexarm_mj.cli.boundary import OneLineParser
    from flexarm_mj.errors import ParameterError

    ap = OneLineParser(prog="python -m flexarm_mj.sweep", description="Run a sweep / Monte-Carlo "
                                 "spec on Dask distributed into a Parquet table.", epilog=EPILOG,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="the sweep spec (TOML; see docs/sweeps.md)")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_workers, default=None, help="processes of a local Dask cluster "
                       "(default: the number of CPUs)")
    where.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, "
                       "e.g. tcp://host:8786")
    ap.add_argument("--out", default=None, help="output folder (default sweeps/<spec name>)")
    ap.add_argument("--resume", action="store_true", help="continue the sweep in --out: compute only "
                    "the points not stored yet")
    ap.add_argument("--timeout", type=_timeout, default=10.0, help="seconds to wait for --scheduler, for a first "
                    "worker, for every worker to answer before the warm-up, and for a lost scheduler or one left "
                    "without workers (then the unfinished points are lost: exit 3) (default 10; at most 3600)")
    ap.add_argument("--metric", action="append", default=None, help="metric column for the figures "
                    "(repeatable; default e3)")
    ap.add_argument("--no-figures", action="store_true", help="write the table only")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    ap.add_argument("--debug", action="store_true", help="print the traceback of an unexpected error")
    args = ap.parse_args(argv)
    if args.out is not None and not args.out.strip():
        raise ParameterError("--out is empty; give a folder")
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "critical")   # Dask's own logs stay off stderr (and
    from flexarm_mj.model.fileio import check_input_file                           # the workers', which inherit it)
    from flexarm_mj.sweep.figures import metric_label, write_figures
    from flexarm_mj.sweep.runner import run
    from flexarm_mj.sweep.spec import load_spec

    check_input_file(args.spec, "spec")
    spec = load_spec(args.spec)
    metrics = args.metric or ["e3"]
    for m in metrics:
        metric_label(m)
    out = Path(args.out) if args.out is not None else Path("sweeps") / Path(args.spec).stem
    _quiet_dask()
    figures = []

    def finish(folder):         # the figures are committed with the table (one commit point)
        figures.extend(write_figures(folder, spec, metrics))

    run(spec, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
        timeout=args.timeout, progress=not args.quiet, finish=None if args.no_figures else finish)
    for p in figures:
        print(f"figure: {out / Path(p).name}")
    return 0


if __name__ == "__main__":
    from flexarm_mj.cli.boundary import run_cli

    run_cli("flexarm_mj.sweep", _main)
