"""How a sweep's points are cut into Dask tasks, and the progress line.

A case-2 point on the default analytic path takes ~14 ms on one core, while a Dask task costs the
driver, the scheduler and the worker ~1–3 ms of CPU (messages, (de)serialisation, bookkeeping)
on the same cores. So points are batched into tasks sized by their expected time: large tasks
first (little overhead), shrinking towards the end of the sweep (guided self-scheduling: each task
takes 1/(2 × workers) of what is left) so that the workers finish together, and never so large that
a worker killed mid-task loses more than :data:`TASK_MAX_S` of work.
"""

from __future__ import annotations

import math
import time

__all__ = ["TASK_MAX_S", "TASK_MIN_S", "GUIDE", "batch_plan", "Progress"]

#: Largest expected task time [s] (what a killed worker loses at most, and the overhead's floor).
TASK_MAX_S = 1.0
#: Smallest expected task time [s] at the end of a sweep (unless fewer points are left).
TASK_MIN_S = 0.1
#: Each task takes 1/(GUIDE × workers) of the points left (then clipped to the two bounds above).
GUIDE = 2


def batch_plan(n_points: int, n_workers: int, point_s: float = float("nan"), requested: int = 0) -> list[int]:
    """Points per task, in submission order; the sizes add up to ``n_points``.

    Parameters
    ----------
    n_points : int
        Points to compute.
    n_workers : int
        Dask workers (threads) sharing them.
    point_s : float
        Expected wall time of one point [s] (measured on a worker); NaN or ≤ 0 when unknown, then
        every task holds one point.
    requested : int
        A fixed number of points per task (the spec's ``batch``; 0: automatic).

    Returns
    -------
    list of int
        Task sizes: ``requested`` each if given; else guided, each ``ceil(left / (GUIDE × workers))``
        clipped to ``[TASK_MIN_S, TASK_MAX_S] / point_s``, the lower bound never above a worker's
        share of what is left, ``ceil(left / workers)`` (a small sweep still uses every worker).
    """
    if n_points <= 0:
        return []
    if requested:
        return [requested] * (n_points // requested) + ([n_points % requested] if n_points % requested else [])
    if not (point_s > 0 and math.isfinite(point_s)):
        return [1] * n_points
    hi = max(1, math.floor(TASK_MAX_S / point_s))
    lo = min(hi, max(1, math.ceil(TASK_MIN_S / point_s)))
    w = max(n_workers, 1)
    sizes, left = [], n_points
    while left:
        b = min(left, max(min(lo, math.ceil(left / w)), min(hi, math.ceil(left / (GUIDE * w)))))
        sizes.append(b)
        left -= b
    return sizes


class Progress:
    """Progress line on ``stream``: done/failed counts, elapsed time and ETA (None: silent).

    On a terminal one line rewritten in place; otherwise a line at most every ``every`` [s].
    """

    def __init__(self, total: int, stream=None, every: float = 1.0):
        self.total, self.stream, self.every = total, stream, every
        self.t0 = time.perf_counter()
        self.last = -1e9
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def update(self, done: int, failed: int, final: bool = False) -> None:
        """Show ``done`` of the total, ``failed`` of them not ok; ``final`` forces the line and ends it."""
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
