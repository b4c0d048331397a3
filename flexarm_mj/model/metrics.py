"""Error metrics of the paper: highest error in a window (signed), IAE, percentage reduction."""

from __future__ import annotations

import math

import numpy as np

from flexarm_mj.errors import ParameterError

__all__ = ["window_mask", "metric_window", "max_error", "iae", "reduction", "PAPER_WINDOW", "mean_link2_speed"]

#: The paper's window for its "highest error" figures [s] (Tables 2-6: t = [15:20] s of a 20 s run).
PAPER_WINDOW = (15.0, 20.0)


def window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    """Boolean mask of the samples of ``t`` inside the closed ``window`` (all when None)."""
    t = np.asarray(t)
    if window is None:
        return np.ones(t.shape, bool)
    try:
        lo, hi = (float(w) for w in window)
        if isinstance(window, (str, bytes, dict)) or any(isinstance(w, (bool, str)) for w in window):
            raise TypeError
    except (TypeError, ValueError):
        raise ParameterError(f"window must be (start, end) in s, two numbers, got {window!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or not lo <= hi:
        raise ParameterError(f"window must be (start, end) with start <= end, got {window!r}")
    m = (t >= lo - 1e-12) & (t <= hi + 1e-12)
    if not m.any():
        raise ParameterError(f"window {window!r} holds no sample (t spans {t[0]:g}..{t[-1]:g} s)")
    return m


def metric_window(duration: float) -> tuple[float, float]:
    """The window [s] of the "highest error" figures for a run of ``duration`` seconds.

    The paper's (15, 20) for 20 s runs; the last quarter ``(0.75·duration, duration)`` otherwise.
    The one place this rule is written: the CLI, its summary and the analyses call it.
    """
    if abs(duration - 20.0) < 1e-9:
        return PAPER_WINDOW
    return (0.75 * duration, duration)


def max_error(t: np.ndarray, e: np.ndarray, window=PAPER_WINDOW) -> np.ndarray:
    """The paper's "highest error" in ``window``: the signed value of largest magnitude, per column.

    Parameters
    ----------
    t : ndarray, shape (N,)
    e : ndarray, shape (N, k)
    window : (float, float) or None
        Time window [s]; None for the whole run.

    Returns
    -------
    ndarray, shape (k,)
    """
    e = np.asarray(e)
    w = e[window_mask(t, window)]
    idx = np.argmax(np.abs(w), axis=0)
    return w[idx, np.arange(w.shape[1])]


def iae(t: np.ndarray, e: np.ndarray, window=None) -> np.ndarray:
    """Integral of the absolute error ∫|e| dt over ``window`` (trapezoid on the samples), shape (k,)."""
    m = window_mask(t, window)
    return np.trapezoid(np.abs(np.asarray(e)[m]), np.asarray(t)[m], axis=0)


def reduction(reference, improved) -> np.ndarray:
    """Table 7's percentage reduction 100·(|ref| − |improved|)/|ref|."""
    reference = np.abs(np.asarray(reference, float))
    return 100.0 * (reference - np.abs(np.asarray(improved, float))) / reference


def mean_link2_speed(r, window: tuple[float, float]) -> float:
    """Mean link-2 speed θ̇2 [rad/s] of a run ``r`` (``r.t`` (N,) [s], ``r.x`` (N, 8)) over the samples in
    the closed ``window`` [s] (case 3's outcome)."""
    m = (r.t >= window[0]) & (r.t <= window[1])
    return float(np.mean(r.x[m, 3]))
