"""How a sweep's points are cut into Dask tasks, and the progress line.

A case-2 point on the default analytic path takes ~14 ms on one core, while a Dask task costs the
driver, the scheduler and the worker ~1–3 ms of CPU (messages, (de)serialisation, bookkeeping)
on the same cores. So points are batched into tasks sized by their expected time, in rounds of one
task per worker: large rounds first (little overhead), shrinking towards the end of the sweep
(guided self-scheduling: each task takes 1/(2 × workers) of what is left) so that the workers
finish together, and never so large that a worker killed mid-task loses more than
:data:`TASK_MAX_S` of work.

Two facts of the Dask scheduler shape the plan. A busy worker already holds its next task
(``worker-saturation`` 1.1, so a task starts without a round trip), so each worker is committed to
two tasks from the start, and to one task ahead afterwards: the tasks of one round have equal
sizes, so that no worker is dealt a larger pair (with sizes 8, 8, 8, 4, 2, 1, 1 on 2 workers one
worker was dealt 8 + 8 and the other 8 + 4 at the start, and finished 40–50 ms later). And
neighbouring grid points cost alike (a case-2 point takes 10–23 ms across the (L2, M2) grid), so a
task of neighbours would be cheap or dear as a whole: :func:`deal` fills each task with points
spread over the whole sweep (a low-discrepancy order), so tasks of equal size cost alike.
"""

from __future__ import annotations

import math
import time

__all__ = ["TASK_MAX_S", "TASK_MIN_S", "GUIDE", "batch_plan", "deal", "Progress"]

#: Largest expected task time [s] (what a killed worker loses at most, and the overhead's floor).
TASK_MAX_S = 1.0
#: Smallest expected task time [s] at the end of a sweep (unless fewer points are left).
TASK_MIN_S = 0.05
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
        Task sizes: ``requested`` each if given; else rounds of ``n_workers`` equal tasks, each
        task ``ceil(left / (GUIDE × workers))`` points clipped to ``[TASK_MIN_S, TASK_MAX_S] /
        point_s``; the last round (when less than a further round of the smallest tasks would be
        left) shares what is left over at most ``n_workers`` tasks whose sizes differ by at most
        one (a small sweep still uses every worker).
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
        b = min(hi, max(lo, math.ceil(left / (GUIDE * w))))
        if left - w * b < w * lo:                  # the last round: what is left, shared evenly
            if left > w * hi:                      # (a round of the largest tasks first)
                sizes += [hi] * w
                left -= hi * w
            k = min(w, left)
            q, r = divmod(left, k)
            sizes += [q + 1] * r + [q] * (k - r)
            break
        sizes += [b] * w
        left -= b * w
    return sizes


def deal(items: list, sizes: list[int]) -> list[list]:
    """Cut ``items`` into consecutive tasks of ``sizes``, each task a sample spread over all of them.

    The items are taken in a low-discrepancy order (item ``i`` sorted by the fractional part of
    ``i × φ``, φ the golden ratio), so any task holds items from the whole sweep, not a block of
    neighbours. Deterministic; every item lands in exactly one task.
    """
    if sum(sizes) != len(items):
        raise ValueError(f"task sizes add up to {sum(sizes)}, not {len(items)} items")
    order = sorted(range(len(items)), key=lambda i: (i * 0.6180339887498949) % 1.0)
    out, k = [], 0
    for n in sizes:
        out.append([items[j] for j in sorted(order[k:k + n])])
        k += n
    return out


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
