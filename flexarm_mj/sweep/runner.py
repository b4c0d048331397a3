"""Run a sweep on Dask distributed: a LocalCluster of processes, or an existing scheduler by address.

The driver submits batches of points (several points per Dask task), writes each finished batch
as an atomic Parquet chunk file, and merges the chunks into ``results.parquet`` at the end. A crash
of the driver loses at most the batches in flight; ``resume=True`` recomputes only the points whose
key is not stored. A worker that dies mid-task has its task rerun on another worker by the Dask
scheduler (up to ``distributed.scheduler.allowed-failures`` times; past that the points of the
task become ``error`` rows).
"""

from __future__ import annotations

import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from flexarm_mj.errors import IncompleteSweep, ParameterError
from flexarm_mj.model.fileio import write_json
from flexarm_mj.sweep.keys import METRICS
from flexarm_mj.sweep.worker import run_batch, warm_up
from flexarm_mj.sweep.spec import SweepSpec, load_spec, parse_spec
from flexarm_mj.sweep.table import CHUNKS, LOST, RESULTS, is_lost, merge, remove_chunks, stored_rows, write_chunk
from flexarm_mj.sweep.tasks import Progress, batch_plan, deal

__all__ = ["run", "SweepReport", "connect", "probe", "dashboard_link", "check_out", "check_bound", "WORKER_ENV",
           "WORKER_CONFIG", "DEFAULT_TIMEOUT", "SPEC_FILE", "ATTEMPTS"]

#: Seconds to wait for a scheduler given by address.
DEFAULT_TIMEOUT = 10.0
#: A sweep whose whole work (points × the time of one, measured in this process) is at most this
#: [s] runs here, without Dask, when no worker count or scheduler was asked for: starting even one
#: local worker (its process, imports and warm-up) took 3–7 s on 2 cores at load 3–9, more than
#: such a sweep's work (the 16-point example: ~1.2 s).
IN_PROCESS_WORK_S = 5.0
#: Environment of the local workers: one BLAS thread per process (the workers are the parallelism).
#: The BLAS thread count changes the last bits of a run (5.6e-11 rad/s measured on a case-2 point
#: at rtol = 1e-3), so results are bit-reproducible between processes of the same configuration.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Dask configuration of a LocalCluster (its scheduler and nannies run in the driver's process, on the
#: same cores as the workers): no statistical profiler (it samples every thread's stack every 10 ms,
#: in the worker's GIL, for a dashboard panel only), and the housekeeping timers slowed down — the
#: event-loop watchdog from every 20 ms to 100 ms, the system monitor (dashboard graphs) from 0.5 s to
#: 2 s, the nannies' memory check from 0.1 s to 1 s. Measured on an idle 2-worker cluster: 107 →
#: 34 ms of CPU per second (driver + workers), i.e. from 5 % to under 2 % of the 2 cores. Dask's
#: worker-saturation stays 1.1 (a busy worker holds its next task, so it starts without a round trip
#: to the scheduler): 1.0 (a task sent only to a free worker) measured 12–14 % overhead on the
#: 32-point case-2 grid against 9.5–10 %, 5.1 % against 3.6 % on 200 points (interleaved, 8 and 3 runs).
WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "100ms",
                 "distributed.admin.system-monitor.interval": "2s",
                 "distributed.worker.memory.monitor-interval": "1s"}


@dataclass
class SweepReport:
    """What a sweep did.

    Attributes
    ----------
    path : Path
        The table (``out/results.parquet``).
    total : int
        Points in the spec (= rows of the table).
    computed : int
        Points run by this call.
    reused : int
        Points found already stored (``resume=True``).
    counts : dict
        Rows per status (ok, unstable, error).
    wall_s : float
        Wall time of the call [s].
    workers : int
        Dask workers seen at the start (0: run in this process, see :data:`IN_PROCESS_WORK_S`).
    batch : int
        Points in the largest Dask task (the tasks shrink towards the end, see
        :func:`flexarm_mj.sweep.tasks.batch_plan`).
    dashboard : str
        Dask dashboard address ("" when the scheduler runs none: ``bokeh`` is not installed there).
    compute_s : float
        Wall time from the first submitted task to the last chunk stored [s] (no cluster start-up,
        no warm-up, no merge): the throughput is ``computed / compute_s``.
    tasks : int
        Dask tasks run.
    point_s : float
        Wall time of one point measured on the workers before the sweep [s] (the slowest worker's;
        it sizes the tasks, see :func:`flexarm_mj.sweep.worker.warm_up`).
    timing : dict
        Where the driver's time went [s]: ``connect_s`` (cluster start or connection),
        ``warmup_s`` (imports and one-time costs on every worker), ``submit_s``, ``write_s``
        (chunk files; ``writes`` of them), ``progress_s``, ``merge_s``, ``driver_cpu_s`` (CPU time
        of this process while computing: the client, and the scheduler of a LocalCluster, which
        runs in this process); and ``task_log``, one dict
        per task: ``points``, ``pid``, ``submitted``, ``start``, ``end``, ``received``
        (``time.time()`` [s]) and ``compute_s`` (Σ of its points' ``wall_s`` [s]).
    """

    path: Path
    total: int
    computed: int
    reused: int
    counts: dict = field(default_factory=dict)
    wall_s: float = 0.0
    workers: int = 0
    batch: int = 0
    dashboard: str = ""
    compute_s: float = 0.0
    tasks: int = 0
    point_s: float = float("nan")
    timing: dict = field(default_factory=dict)


def connect(workers: int | None = None, scheduler: str | None = None, timeout: float = DEFAULT_TIMEOUT):
    """A Dask client: on the scheduler at ``scheduler``, else on a new LocalCluster of ``workers`` processes.

    Returns ``(client, cluster)``; ``cluster`` is None for an existing scheduler. Raises
    :class:`ParameterError` if the scheduler does not answer within ``timeout`` [s].
    """
    from distributed import Client, LocalCluster

    if scheduler is not None and workers is not None:
        raise ParameterError("give either workers (a local cluster) or a scheduler address, not both")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler:
            raise ParameterError(f"scheduler must be an address such as 'tcp://host:8786', got {scheduler!r}")
        try:
            probe(scheduler, timeout)
            return Client(scheduler, timeout=timeout, set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f"scheduler {scheduler!r} did not answer within {timeout:g} s "
                                 f"({type(exc).__name__})") from None
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    import dask

    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                               env=WORKER_ENV, preload=["flexarm_mj.sweep.worker_signals"])
    return Client(cluster, set_as_default=False), cluster


def dashboard_link(client, timeout: float = 2.0) -> str:
    """The address of the scheduler's dashboard; "" when it serves none.

    The scheduler always runs an HTTP server (health, metrics), but the dashboard pages need
    ``bokeh`` in the scheduler's environment (``pip install 'flexarm_mj[dashboard]'``). The
    scheduler's plot index (``individual-plots.json``, empty without bokeh; it opens no dashboard
    session) says which, within ``timeout`` [s].
    """
    import json
    import urllib.request

    try:
        link = client.dashboard_link
        direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))   # the scheduler, not a proxy
        with direct.open(link.rsplit("/", 1)[0] + "/individual-plots.json", timeout=timeout) as page:
            plots = json.loads(page.read())
    except Exception:  # noqa: BLE001 - no HTTP server, unreachable, not JSON: the address is informative only
        return ""
    return link if plots else ""


def probe(address: str, timeout: float) -> dict:
    """Ask the Dask scheduler at ``address`` for its identity within ``timeout`` [s].

    ``distributed.Client`` waits forever on an endpoint that accepts the TCP connection but never
    answers the handshake; this probe (in its own thread and event loop) gives up after ``timeout``.
    Raises TimeoutError or OSError.
    """
    import asyncio
    import threading

    from distributed.comm import connect as comm_connect

    async def ask():
        comm = await comm_connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            comm.abort()

    box: dict = {}

    def target():
        try:
            box["identity"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            box["error"] = exc

    th = threading.Thread(target=target, name="flexarm-sweep-probe", daemon=True)
    th.start()
    th.join(timeout + 5.0)
    if "identity" in box:
        return box["identity"]
    err = box.get("error")
    raise err if isinstance(err, (OSError, TimeoutError)) else TimeoutError(str(err))


def _as_spec(spec) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, dict):
        return parse_spec(spec)
    if isinstance(spec, (str, os.PathLike)):
        return load_spec(spec)
    raise ParameterError(f"spec must be a SweepSpec, a dict or a TOML path, got {type(spec).__name__}")


#: File of the validated spec inside the output folder: it binds the folder to its spec.
SPEC_FILE = "spec.json"
#: Attempts at starting the cluster and at the warm-up when a worker is lost in them.
ATTEMPTS = 3
#: Names of the exceptions that say a worker (or its connection) was lost, not that it cannot run.
_LOST_ERRORS = ("CommClosedError", "KilledWorker", "StreamClosedError", "TimeoutError", "CancelledError",
                "FutureCancelledError", "ConnectionResetError", "BrokenPipeError", "EOFError")


def _worker_lost(exc: BaseException) -> bool:
    """Whether ``exc`` (from starting the cluster or a call on its workers) is a lost worker."""
    names = {c.__name__ for c in type(exc).__mro__}
    return bool(names & set(_LOST_ERRORS)) or "Nanny failed to start" in str(exc) or (
        isinstance(exc, OSError) and not isinstance(exc, (FileNotFoundError, PermissionError)))


def check_out(out) -> tuple[Path, list[Path]]:
    """``out`` as a writable output folder, created if missing (with the folders created, for
    :func:`flexarm_mj.cli.boundary.remove_created_dirs`): checked before any cluster starts.
    Raises :class:`ParameterError` ('' , a file, a read-only folder)."""
    from flexarm_mj.cli.boundary import prepare_out_dir
    from flexarm_mj.errors import CliError

    if not isinstance(out, (str, os.PathLike)) or not str(out).strip():
        raise ParameterError(f"out must be a folder path, got {out!r}")
    try:
        return prepare_out_dir(str(out))
    except CliError as exc:
        raise ParameterError(str(exc).replace("--out", "output folder", 1)) from None


def _bound_spec(spec, points) -> dict:
    """What ``spec.json`` holds for ``spec``, as JSON reads it back (tuples as lists)."""
    import json

    return json.loads(json.dumps({"spec": _spec_dict(spec), "points": len(points)}, default=float))


def check_bound(out: Path, spec, points) -> None:
    """Refuse to continue a sweep in ``out`` with another spec than the one it was started with
    (``spec.json``): its stored rows would be discarded at the merge. :class:`ParameterError`."""
    import json

    path = Path(out) / SPEC_FILE
    try:
        stored = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{str(out)!r} holds sweep results but no {SPEC_FILE}: it cannot be told which spec "
                             "they belong to; choose another output folder") from None
    except (OSError, ValueError) as exc:
        raise ParameterError(f"{path} is damaged ({type(exc).__name__}); the folder's spec is unknown: choose "
                             "another output folder") from None
    if stored != _bound_spec(spec, points):
        raise ParameterError(f"{str(out)!r} holds a sweep of another spec ({path} differs): --resume continues "
                             "the same spec only; choose another output folder (nothing was changed)")


def run(spec, out, workers: int | None = None, scheduler: str | None = None, resume: bool = False, *,
        timeout: float = DEFAULT_TIMEOUT, progress=True, log=None, finish=None) -> SweepReport:
    """Run a sweep and write ``out/results.parquet`` (see :mod:`flexarm_mj.sweep.table` for the columns).

    Parameters
    ----------
    spec : SweepSpec, dict or path
        The sweep (a TOML file path, its parsed dict, or a :class:`SweepSpec`).
    out : path
        Output folder: ``results.parquet``, ``spec.json`` (the spec the folder is bound to),
        ``chunks/`` while running, ``npz/``.
    workers : int, optional
        Processes of a new LocalCluster (default: the number of CPUs, unless the sweep's whole
        work, timed on one point here, is at most :data:`IN_PROCESS_WORK_S`: then it runs in this
        process, without Dask, and the report's ``workers`` is 0).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) instead of a LocalCluster.
    resume : bool
        Continue a sweep in ``out`` with the same spec: compute the points not stored, the points
        whose worker was lost (:func:`flexarm_mj.sweep.table.is_lost`) and those of damaged files
        (each named on the log). Without it, an ``out`` that already holds a sweep is refused.
    timeout : float
        Seconds to wait for ``scheduler`` to answer, and then for a first worker to register with
        it (a scheduler without workers is a :class:`ParameterError` after that long), and then for
        every registered worker to answer a call that does no work (a suspended worker is a
        :class:`ParameterError` after that long). A scheduler lost while the tasks run and not back
        within ``timeout`` leaves the unfinished points lost (:class:`IncompleteSweep`).
    progress : bool or callable
        True: a progress line on stderr; a callable gets ``(done, failed, total)`` after each batch.
    log : file, optional
        Where the summary lines go (default stdout; ``progress=False`` and ``log=False`` silence all).
    finish : callable, optional
        ``finish(folder)`` writes further outputs derived from ``folder/results.parquet`` into
        ``folder`` (the command line's figures): they are committed with the table, together.

    Returns
    -------
    SweepReport

    Raises
    ------
    ParameterError
        A bad spec or ``out``, a busy ``out`` without ``resume``, a resume with another spec, or a
        scheduler that does not answer — found before any cluster starts or anything is written.
        A fresh sweep that fails or is interrupted before its first chunk leaves nothing behind;
        one that fails on the file system (a full disk) removes what it wrote; once the table is
        committed nothing removes it.
    IncompleteSweep
        Points lost with their workers or the scheduler (``error`` rows the table holds, that
        ``resume=True`` computes again): the table is written, no report is computed from it.
    """
    t0 = time.perf_counter()
    spec = _as_spec(spec)
    say = (lambda *a: None) if log is False else (lambda msg: print(msg, file=log or sys.stdout, flush=True))
    points = spec.points()
    if len({p.key for p in points}) != len(points):
        raise ParameterError("two points of the spec have identical settings (a value listed twice?)")
    if not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and 0 < timeout <= 3600):
        raise ParameterError(f"timeout must be a number of seconds in (0, 3600], got {timeout!r}")
    if out is not None and Path(str(out)).exists() and not Path(str(out)).is_dir():
        raise ParameterError(f"output folder {str(out)!r} exists and is not a folder")
    out_given = Path(out) if isinstance(out, (str, os.PathLike)) and str(out).strip() else None
    busy = out_given is not None and ((out_given / RESULTS).exists() or (out_given / CHUNKS).is_dir())
    if busy and not resume:
        raise ParameterError(f"{str(out)!r} already holds a sweep: pass resume (--resume) to continue it, or "
                             "choose another output folder")
    out, created = check_out(out)
    damaged: list = []
    if busy:
        check_bound(out, spec, points)
        stored = stored_rows(out, damaged)
    else:
        stored = {}
    todo = [p for p in points if p.key not in stored or is_lost(stored[p.key])]
    lost = sum(p.key in stored for p in todo)
    reused = len(points) - len(todo)
    for path, why in damaged:
        say(f"resume: {path} is damaged ({why}); its points are computed again")
    if resume:
        say(f"resume: {reused} of {len(points)} points already stored; recomputing {len(todo)}"
            + (f" ({lost} lost with their workers)" if lost else ""))
    fresh = not busy
    try:
        if fresh:
            write_json(out / SPEC_FILE, _bound_spec(spec, points))
        return _run(spec, out, points, todo, reused, workers, scheduler, timeout, progress, say, t0, finish)
    except BaseException as exc:
        # a fresh sweep that stored nothing, or met a full disk, leaves nothing; once its table is
        # committed (the chunks consumed by the merge) the table is kept whatever comes after
        if fresh and not (out / RESULTS).exists() and (isinstance(exc, OSError) or not _chunk_count(out)):
            _remove_partial(out, created)
        raise


def _chunk_count(out: Path) -> int:
    d = out / CHUNKS
    return sum(1 for _ in d.glob("*.json")) if d.is_dir() else 0


def _remove_partial(out: Path, created: list) -> None:
    """Remove what a fresh sweep wrote into ``out`` (spec, chunks, table) and the folders it created."""
    import shutil

    from flexarm_mj.cli.boundary import remove_created_dirs

    for name in (RESULTS, SPEC_FILE):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / CHUNKS, ignore_errors=True)
    remove_created_dirs(created)


def _start(workers, scheduler, timeout, say):
    """``connect`` with retries: a worker lost while the cluster starts is tried again."""
    for attempt in range(1, ATTEMPTS + 1):
        try:
            return connect(workers, scheduler, timeout)
        except ParameterError:
            raise
        except Exception as exc:  # noqa: BLE001 - "Nanny failed to start", a closed comm, ...
            if not _worker_lost(exc) or attempt == ATTEMPTS:
                raise RuntimeError(f"the Dask cluster did not start ({type(exc).__name__}: {exc})") from None
            say(f"dask: a worker was lost while the cluster started ({type(exc).__name__}); starting again")


def _answering(client, n_workers: int, timeout: float) -> None:
    """Every registered worker answers a call that does no work within ``timeout`` [s] (the
    ``--timeout``), else :class:`ParameterError` (exit 2, nothing computed).

    A worker that registered and then stopped answering (a suspended process, a frozen host) would
    otherwise hold the warm-up, whose own length (imports and a point) has no bound to state.
    The call runs in a daemon thread: a call that never returns is left behind, not waited for.
    """
    import threading

    box: dict = {}

    def call():
        try:
            box["answers"] = client.run(os.getpid, on_error="return")
        except Exception as exc:  # noqa: BLE001 - reported by the warm-up, which says what it is
            box["error"] = exc

    th = threading.Thread(target=call, name="flexarm-dask-ping", daemon=True)
    th.start()
    th.join(timeout)
    if th.is_alive():
        raise ParameterError(f"the Dask workers of {client.scheduler.address} did not all answer within {timeout:g} s "
                             f"(the --timeout; {n_workers} registered): a worker is suspended or unreachable; "
                             "nothing was computed")


def _warm(client, spec, todo, n_workers, say) -> list:
    """The warm-up on every worker, again on the workers there are when one was lost in it."""
    probes = _probes(todo)
    for attempt in range(1, ATTEMPTS + 1):
        try:    # imports, one-time costs (the sweep's integrator) and a timed point, on every worker
            return list(client.run(warm_up, spec.engine, probes, _designs()).values())
        except Exception as exc:  # noqa: BLE001 - e.g. the workers lack flexarm_mj
            if not _worker_lost(exc):
                raise ParameterError(f"the Dask workers cannot run flexarm_mj ({type(exc).__name__}: {exc})") \
                    from None
            if attempt == ATTEMPTS:
                raise RuntimeError(f"Dask workers were lost in {ATTEMPTS} warm-ups in a row "
                                   f"({type(exc).__name__})") from None
            say(f"dask: a worker was lost during the warm-up ({type(exc).__name__}); warming up again")
            try:
                client.wait_for_workers(max(1, n_workers), timeout=60)
            except Exception:  # noqa: BLE001 - fewer workers came back: warm up those there are
                pass


def _designs() -> list:
    """The lab designs this process holds (the spec check made the sweep's, with the workers' one BLAS
    thread): shipped to the workers with the warm-up, so that none designs again."""
    from flexarm_mj.control.lab import cached_designs

    return cached_designs()


def _probes(todo) -> list:
    return [p.settings for p in todo[::max(1, len(todo) // 3)][:3]]   # spread over the sweep


def _in_process(spec, out, points, todo, reused, progress, say, t0, finish=None):
    """Run a small sweep in this process when it is short (see :data:`IN_PROCESS_WORK_S`); None
    (nothing run, nothing written) when its work is longer and Dask workers are worth starting."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):       # the workers' one BLAS thread (WORKER_ENV): the same bits
        return _in_process_one_thread(spec, out, points, todo, reused, progress, say, t0, finish)


def _in_process_one_thread(spec, out, points, todo, reused, progress, say, t0, finish=None):
    tw = time.perf_counter()
    point_s = warm_up(spec.engine, _probes(todo))["point_s"]
    timing = {"connect_s": 0.0, "warmup_s": time.perf_counter() - tw}
    work = len(todo) * point_s
    if not work <= IN_PROCESS_WORK_S:       # NaN (no point ran ok) also goes to the workers
        return None
    say(f"sweep: {len(todo)} points × {point_s:.3g} s = {work:.2g} s of work, under the {IN_PROCESS_WORK_S:g} s "
        "a Dask worker takes to start: run in this process (--workers N to use a cluster)")
    npz_dir = str(out / "npz") if spec.npz else None
    tc = time.perf_counter()
    timing.update(submit_s=0.0, write_s=0.0, writes=0, progress_s=0.0, driver_cpu_s=0.0, task_log=[])
    bar = Progress(len(todo), sys.stderr if progress is True else None)
    done = failed = 0
    cpu0 = time.process_time()
    sizes = batch_plan(len(todo), 2, point_s, spec.batch)      # a chunk written now and then, as the workers do
    for batch in deal(todo, sizes):
        res = run_batch([(p.key, p.settings) for p in batch], npz_dir=npz_dir)
        timing["task_log"].append({"points": len(batch), "pid": res["pid"], "submitted": res["start"],
                                   "start": res["start"], "end": res["end"], "received": res["end"],
                                   "compute_s": res["compute_s"]})
        tw = time.perf_counter()
        write_chunk(out, res["rows"], batch[0].key)
        timing["write_s"] += time.perf_counter() - tw
        timing["writes"] += 1
        done += len(batch)
        failed += sum(r["status"] != "ok" for r in res["rows"])
        if callable(progress):
            progress(done, failed, len(todo))
        bar.update(done, failed, final=done == len(todo))
    timing["driver_cpu_s"] = time.process_time() - cpu0
    compute_s = time.perf_counter() - tc
    return _complete(spec, out, points, todo, reused, failed, t0, 0, sizes, None, compute_s, point_s, timing,
                     say, finish)


def _run(spec, out, points, todo, reused, workers, scheduler, timeout, progress, say, t0, finish=None):
    if workers is None and scheduler is None and todo:
        small = _in_process(spec, out, points, todo, reused, progress, say, t0, finish)
        if small is not None:
            return small
    tk = time.perf_counter()
    client, cluster = _start(workers, scheduler, timeout, say)
    timing = {"connect_s": time.perf_counter() - tk}
    try:
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        if not n_workers and todo:          # a scheduler without workers: refused, never a silent wait
            try:
                client.wait_for_workers(1, timeout=timeout)
            except (TimeoutError, OSError):
                raise ParameterError(f"scheduler {client.scheduler.address} has no worker (none registered within "
                                     f"{timeout:g} s, the --timeout): start one with 'dask worker "
                                     f"{client.scheduler.address}'; nothing was computed") from None
            n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        if todo:
            _answering(client, n_workers, timeout)
        dashboard = dashboard_link(client)
        say(f"dask: {client.scheduler.address}, {n_workers} worker(s); dashboard: "
            + (dashboard or "unavailable (install bokeh to enable it: pip install 'flexarm_mj[dashboard]')"))
        tw = time.perf_counter()
        warm = _warm(client, spec, todo, n_workers, say)
        timing["warmup_s"] = time.perf_counter() - tw
        from flexarm_mj import __version__ as version

        versions = {w["version"] for w in warm}
        if versions - {version}:
            raise ParameterError(f"the Dask workers run flexarm_mj {', '.join(sorted(versions))}, this driver "
                                 f"{version}: install the same version on both")
        point_s = max((w["point_s"] for w in warm), default=float("nan"))
        npz_dir = str(out / "npz") if spec.npz else None
        sizes = batch_plan(len(todo), n_workers, point_s, spec.batch)
        tc = time.perf_counter()
        failed = _compute(client, out, todo, sizes, npz_dir, progress, timing, timeout)
        compute_s = time.perf_counter() - tc
    finally:
        _close(client, cluster)
    return _complete(spec, out, points, todo, reused, failed, t0, n_workers, sizes, dashboard, compute_s, point_s,
                     timing, say, finish)


def _complete(spec, out, points, todo, reused, failed, t0, n_workers, sizes, dashboard, compute_s, point_s,
              timing, say, finish=None) -> SweepReport:
    """The end of every sweep, in Dask workers or in this process: the commit (:func:`_finish`), the
    report, and :class:`IncompleteSweep` when points were lost."""
    tm = time.perf_counter()
    n_rows, counts, lost = _finish(out, spec, points, say, finish)
    timing["merge_s"] = time.perf_counter() - tm
    say(f"sweep: {n_rows} rows ({', '.join(f'{k} {v}' for k, v in counts.items())}), computed {len(todo)}, "
        f"reused {reused}, {failed} failed this run → {out / RESULTS}")
    report = SweepReport(out / RESULTS, len(points), len(todo), reused, counts, time.perf_counter() - t0,
                         n_workers, max(sizes, default=0), dashboard, compute_s, len(sizes), point_s, timing)
    if lost:
        raise IncompleteSweep(f"{lost} of {len(points)} point(s) were not computed: their worker or the scheduler "
                              f"was lost; the table {out / RESULTS} holds them as error rows and no report was "
                              "computed; --resume completes them", report, lost)
    return report


def _finish(out: Path, spec, points, say, finish=None) -> tuple[int, dict, int]:
    """The sweep's one commit point: the merged table, its robustness report (Monte-Carlo) and
    what ``finish(stage_dir)`` writes (the command line's figures) are written into a stage and
    moved into ``out`` together (:func:`flexarm_mj.model.fileio.staged_output`); the chunks are
    removed only after that. A report is never computed from a table with lost points (their
    metrics are not results). Returns the rows, the counts per status and the lost points."""
    from flexarm_mj.model.fileio import staged_output
    from flexarm_mj.sweep.robustness import REPORT_JSON, REPORT_MD, write_report

    with staged_output(out, (RESULTS, REPORT_JSON, REPORT_MD)) as st:
        n_rows, missing = merge(out, spec, points, into=st.dir)
        if missing:
            raise RuntimeError(f"{len(missing)} point(s) missing after the sweep (first key {missing[0].key})")
        lost = _lost(st.dir)
        counts = _counts(st.dir)
        if not lost:
            if spec.monte_carlo:       # the robustness report beside the table (flexarm_mj.sweep.robustness)
                write_report(st.dir, spec)
            if finish is not None:
                finish(st.dir)
    remove_chunks(out)
    for path in st.files:
        if path.name in (REPORT_JSON, REPORT_MD):
            say(f"robustness: {path}")
    return n_rows, counts, lost


def _lost(folder: Path) -> int:
    """Rows of ``folder/results.parquet`` that record a lost worker (:func:`~flexarm_mj.sweep.table.is_lost`)."""
    from flexarm_mj.sweep.table import read_table

    t = read_table(Path(folder) / RESULTS)
    return sum(is_lost({"status": s, "message": m}) for s, m in zip(t["status"], t["message"]))


def _close(client, cluster) -> None:
    """Close the client and a LocalCluster; what Dask says while closing stays off stderr."""
    import contextlib
    import io

    with contextlib.redirect_stderr(io.StringIO()):
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()


def _compute(client, out, todo, sizes, npz_dir, progress, timing: dict, timeout: float | None = None) -> int:
    """Submit ``todo`` as tasks of ``sizes`` points; store the finished tasks as chunks; return the failed count.

    The tasks that finish while a chunk is being written are stored together in the next chunk
    (one file per group, not per task). Fills ``timing`` (see :class:`SweepReport`).
    """
    from distributed import as_completed

    timing.update(submit_s=0.0, write_s=0.0, writes=0, progress_s=0.0, driver_cpu_s=0.0, task_log=[])
    if not todo:
        return 0
    cpu0 = time.process_time()
    bar = Progress(len(todo), sys.stderr if progress is True else None)
    ts = time.perf_counter()
    run_id = uuid.uuid4().hex[:8]
    batches = deal(todo, sizes)
    # one message for all the tasks (client.submit in a loop sends the first alone and the rest
    # ~10 ms later, Dask's batching interval, so the second worker started late); the scheduler runs
    # them in this order (large ones first)
    futs = client.map(run_batch, [[(p.key, p.settings) for p in b] for b in batches], npz_dir=npz_dir, pure=False,
                      key=[f"flexarm-sweep-{run_id}-{k:06d}-{b[0].key}" for k, b in enumerate(batches)])
    submitted = time.time()
    futures = {fut: (b, submitted) for fut, b in zip(futs, batches)}
    timing["submit_s"] = time.perf_counter() - ts
    done = failed = 0
    # results gathered by the client's event loop as the tasks finish (not one blocking fetch each)
    finished = as_completed(list(futures), loop=client.loop, with_results=True, raise_errors=False)
    for group in _groups(finished, client, futures, timeout):
        rows, first = [], None
        for fut, res in group:
            batch, submitted = futures.pop(fut)
            first = first or batch[0].key
            if not (isinstance(res, dict) and "rows" in res):   # e.g. KilledWorker: the task took down its workers
                exc = res[1] if isinstance(res, tuple) else res
                msg = f"{type(exc).__name__}: {exc}".splitlines()[0]
                rows += [{**{m: float("nan") for m in METRICS}, "key": p.key, "status": "error",
                          "message": LOST + msg} for p in batch]      # --resume computes these again
                continue
            rows += res["rows"]
            timing["task_log"].append({"points": len(batch), "pid": res["pid"], "submitted": submitted,
                                       "start": res["start"], "end": res["end"], "received": time.time(),
                                       "compute_s": res["compute_s"]})
        tw = time.perf_counter()
        write_chunk(out, rows, first)
        tp = time.perf_counter()
        timing["write_s"] += tp - tw
        timing["writes"] += 1
        done += len(rows)
        failed += sum(r["status"] != "ok" for r in rows)
        if callable(progress):
            progress(done, failed, len(todo))
        bar.update(done, failed, final=done == len(todo))
        timing["progress_s"] += time.perf_counter() - tp
    timing["driver_cpu_s"] = time.process_time() - cpu0
    return failed


#: Seconds between two counts of the scheduler's workers while the driver waits for results.
WORKER_CHECK_S = 1.0


def _n_workers(client) -> int | None:
    """The workers the scheduler has now (None when it does not say)."""
    try:
        return len(client.scheduler_info(n_workers=-1).get("workers", {}))
    except Exception:  # noqa: BLE001 - a scheduler that does not answer is the other bound's case
        return None


def _groups(finished, client, futures: dict, timeout: float | None):
    """The finished tasks in groups, as ``as_completed.batches`` gives them, but bounded when the
    tasks cannot finish: after ``timeout`` [s] without a connection to the scheduler
    (``client.status`` not ``running``), or with a scheduler that has no worker left (every worker
    died and none came back: counted every :data:`WORKER_CHECK_S`), the tasks not finished are given
    as lost (a ``CancelledError``), so the sweep ends with them counted (exit 3, ``--resume``)
    instead of waiting on a cluster that cannot run them.
    """
    from concurrent.futures import CancelledError

    gone_since = idle_since = None
    next_count = 0.0
    while not finished.is_empty():
        if finished.has_ready():
            yield finished.next_batch(block=False)
            continue
        with finished.thread_condition:
            finished.thread_condition.wait(timeout=0.1)
        if timeout is None:
            continue
        now = time.monotonic()
        why = None
        if client.status == "running":
            gone_since = None
            if now >= next_count:
                next_count = now + WORKER_CHECK_S
                idle_since = (idle_since or now) if _n_workers(client) == 0 else None
            if idle_since is not None and now - idle_since >= timeout:
                why = f"no-worker (the scheduler had no worker for {timeout:g} s)"
        else:
            gone_since = gone_since or now
            if now - gone_since >= timeout:
                why = f"scheduler-connection-lost (no scheduler for {timeout:g} s)"
        if why:
            ready = finished.next_batch(block=False)
            done = {f for f, _ in ready}
            lost = [(f, CancelledError(why)) for f in futures if f not in done]
            finished.clear()
            yield ready + lost
            return


def _counts(out: Path) -> dict:
    from flexarm_mj.sweep.table import read_table

    status = read_table(out / RESULTS)["status"]
    return {s: int((status == s).sum()) for s in ("ok", "unstable", "error")}


def _spec_dict(spec: SweepSpec) -> dict:
    return {"case": spec.case, "controller": spec.controller, "engine": spec.engine, "model": spec.model,
            "duration": spec.duration, "window": list(spec.window), "batch": spec.batch, "npz": spec.npz,
            "fixed": spec.fixed, "grid": spec.grid, "random": spec.random, "n": spec.n, "seed": spec.seed,
            "design": spec.design, "requirements": spec.requirements}
