"""Run a sweep on Dask distributed: a LocalCluster of processes, or an existing scheduler by address.

The driver submits batches of points (several points per Dask task), writes each finished batch
as an atomic Parquet chunk file, and merges the chunks into ``results.parquet`` at the end. A crash
of the driver loses at most the batches in flight; ``resume=True`` recomputes only the points whose
key is not stored. A worker that dies mid-task has its task rerun on another worker by the Dask
scheduler (up to ``distributed.scheduler.allowed-failures`` times; past that the points of the
task become ``error`` rows).
"""

from __future__ import annotations

import importlib.util
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ParameterError
from ..fileio import write_json
from .keys import METRICS, run_batch, warm_up
from .spec import SweepSpec, load_spec, parse_spec
from .table import CHUNKS, RESULTS, merge, stored_rows, write_chunk

__all__ = ["run", "SweepReport", "connect", "probe", "batch_size", "WORKER_ENV", "DEFAULT_TIMEOUT"]

#: Seconds to wait for a scheduler given by address.
DEFAULT_TIMEOUT = 10.0
#: Environment of the local workers: one BLAS thread per process (the workers are the parallelism).
#: The BLAS thread count changes the last bits of a run (5.6e-11 rad/s measured on a case-2 point
#: at rtol = 1e-3), so results are bit-reproducible between processes of the same configuration.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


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
        Dask workers seen at the start.
    batch : int
        Points per Dask task.
    dashboard : str
        Dask dashboard address ("" when unavailable).
    compute_s : float
        Wall time from the first submitted task to the last chunk stored [s] (no cluster start-up,
        no merge): the throughput is ``computed / compute_s``.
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
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                           env=WORKER_ENV)
    return Client(cluster, set_as_default=False), cluster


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


def batch_size(n_points: int, n_workers: int, requested: int = 0) -> int:
    """Points per Dask task: ``requested`` if > 0, else about 4 tasks per worker, at most 8 points each.

    A 0.15 s run costs ~1 ms of scheduling; batching amortises it and the chunk-file write while
    keeping the tasks small enough to balance the workers and to lose little when one dies.
    """
    if requested:
        return requested
    return max(1, min(8, math.ceil(n_points / (4 * max(n_workers, 1)))))


class _Progress:
    """Progress line on stderr: done/failed counts, elapsed time and ETA."""

    def __init__(self, total: int, stream=None, every: float = 1.0):
        self.total, self.stream, self.every = total, stream, every
        self.t0 = time.perf_counter()
        self.last = -1e9
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def update(self, done: int, failed: int, final: bool = False) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        if not final and now - self.last < self.every:
            return
        self.last = now
        el = now - self.t0
        eta = el / done * (self.total - done) if done else float("nan")
        width = 24
        bar = "#" * int(width * done / max(self.total, 1))
        line = (f"sweep [{bar:<{width}}] {done}/{self.total} done, {failed} failed, {el:.1f} s elapsed, "
                f"ETA {eta:.0f} s" if done < self.total else
                f"sweep [{bar:<{width}}] {done}/{self.total} done, {failed} failed, {el:.1f} s")
        self.stream.write(("\r" + line + ("\n" if final else "")) if self.tty else line + "\n")
        self.stream.flush()


def _as_spec(spec) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, dict):
        return parse_spec(spec)
    if isinstance(spec, (str, os.PathLike)):
        return load_spec(spec)
    raise ParameterError(f"spec must be a SweepSpec, a dict or a TOML path, got {type(spec).__name__}")


def run(spec, out, workers: int | None = None, scheduler: str | None = None, resume: bool = False, *,
        timeout: float = DEFAULT_TIMEOUT, progress=True, log=None) -> SweepReport:
    """Run a sweep and write ``out/results.parquet`` (see :mod:`flexarm_mj.sweep.table` for the columns).

    Parameters
    ----------
    spec : SweepSpec, dict or path
        The sweep (a TOML file path, its parsed dict, or a :class:`SweepSpec`).
    out : path
        Output folder: ``results.parquet``, ``spec.json``, ``chunks/`` while running, ``npz/``.
    workers : int, optional
        Processes of a new LocalCluster (default: the number of CPUs).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) instead of a LocalCluster.
    resume : bool
        Continue a sweep in ``out``: compute only the points whose key is not stored. Without it,
        an ``out`` that already holds a sweep is refused.
    timeout : float
        Seconds to wait for ``scheduler`` to answer.
    progress : bool or callable
        True: a progress line on stderr; a callable gets ``(done, failed, total)`` after each batch.
    log : file, optional
        Where the summary lines go (default stdout; ``progress=False`` and ``log=False`` silence all).

    Returns
    -------
    SweepReport

    Raises
    ------
    ParameterError
        A bad spec, a busy ``out`` without ``resume``, or a scheduler that does not answer — found
        before anything is written.
    """
    t0 = time.perf_counter()
    spec = _as_spec(spec)
    out = Path(out)
    say = (lambda *a: None) if log is False else (lambda msg: print(msg, file=log or sys.stdout, flush=True))
    points = spec.points()
    by_key = {p.key: p for p in points}
    if len(by_key) != len(points):
        raise ParameterError("two points of the spec have identical settings (a value listed twice?)")
    busy = (out / RESULTS).exists() or (out / CHUNKS).is_dir()
    if busy and not resume:
        raise ParameterError(f"{str(out)!r} already holds a sweep: pass resume (--resume) to continue it, or "
                             "choose another output folder")
    client, cluster = connect(workers, scheduler, timeout)
    try:
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        dashboard = client.dashboard_link if importlib.util.find_spec("bokeh") else ""
        say(f"dask: {client.scheduler.address}, {n_workers} worker(s); dashboard: "
            + (dashboard or "unavailable (pip install bokeh to enable it)"))
        try:
            versions = set(client.run(warm_up, spec.engine).values())
        except Exception as exc:  # noqa: BLE001 - e.g. the workers lack flexarm_mj
            raise ParameterError(f"the Dask workers cannot run flexarm_mj ({type(exc).__name__}: {exc})") from None
        from .. import __version__ as version

        if versions - {version}:
            raise ParameterError(f"the Dask workers run flexarm_mj {', '.join(sorted(versions))}, this driver "
                                 f"{version}: install the same version on both")
        stored = stored_rows(out) if resume else {}
        todo = [p for p in points if p.key not in stored]
        reused = len(points) - len(todo)
        if resume:
            say(f"resume: {reused} of {len(points)} points already stored; recomputing {len(todo)}")
        write_json(out / "spec.json", {"spec": _spec_dict(spec), "points": len(points)})
        npz_dir = str(out / "npz") if spec.npz else None
        bs = batch_size(len(todo), n_workers, spec.batch)
        tc = time.perf_counter()
        failed = _compute(client, spec, out, todo, by_key, bs, npz_dir, progress)
        compute_s = time.perf_counter() - tc
        n_rows, missing = merge(out, spec, points)
        if missing:
            raise RuntimeError(f"{len(missing)} point(s) missing after the sweep (first key {missing[0].key})")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    counts = _counts(out)
    say(f"sweep: {n_rows} rows ({', '.join(f'{k} {v}' for k, v in counts.items())}), computed {len(todo)}, "
        f"reused {reused}, {failed} failed this run → {out / RESULTS}")
    return SweepReport(out / RESULTS, len(points), len(todo), reused, counts, time.perf_counter() - t0,
                       n_workers, bs, dashboard, compute_s)


def _compute(client, spec, out, todo, by_key, bs, npz_dir, progress) -> int:
    """Submit ``todo`` in batches of ``bs``; store each finished batch as a chunk; return the failed count."""
    from distributed import as_completed

    if not todo:
        return 0
    bar = _Progress(len(todo), sys.stderr if progress is True else None)
    batches = [todo[i:i + bs] for i in range(0, len(todo), bs)]
    futures = {}
    for batch in batches:
        items = [(p.key, p.settings) for p in batch]
        fut = client.submit(run_batch, items, npz_dir, pure=False, key=f"flexarm-sweep-{batch[0].key}-{os.getpid()}")
        futures[fut] = batch
    done = failed = 0
    for fut in as_completed(list(futures), loop=client.loop):
        batch = futures.pop(fut)
        try:
            rows = fut.result()
        except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: the task took down its workers
            msg = f"{type(exc).__name__}: {exc}".splitlines()[0]
            rows = [{"key": p.key, "status": "error", "message": msg} for p in batch]
            rows = [{**{m: float("nan") for m in METRICS}, **r} for r in rows]
        write_chunk(out, spec, by_key, rows, f"{batch[0].key}")
        done += len(rows)
        failed += sum(r["status"] != "ok" for r in rows)
        if callable(progress):
            progress(done, failed, len(todo))
        bar.update(done, failed, final=done == len(todo))
    return failed


def _counts(out: Path) -> dict:
    from .table import read_table

    status = read_table(out / RESULTS)["status"]
    return {s: int((status == s).sum()) for s in ("ok", "unstable", "error")}


def _spec_dict(spec: SweepSpec) -> dict:
    return {"case": spec.case, "controller": spec.controller, "engine": spec.engine, "model": spec.model,
            "duration": spec.duration, "window": list(spec.window), "batch": spec.batch, "npz": spec.npz,
            "fixed": spec.fixed, "grid": spec.grid, "random": spec.random, "n": spec.n, "seed": spec.seed}
