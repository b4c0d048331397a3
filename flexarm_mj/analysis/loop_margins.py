"""Margins of one broken loop: gain interval, phase and delay margins, sensitivity peaks.

The loop is given in state space, L(s) = k (sI − A)⁻¹ b (continuous) or L(z) = k (zI − A)⁻¹ b
(discrete, sample period h), closed by negative feedback: the closed loop is A − b k. Its
margins are what a gain g or a delay τ inserted at the break point may take before the closed
loop A − g b k (or the loop with L e^{−sτ}) loses stability.

Why the gain interval is found from eigenvalues and not from the phase crossovers alone: the
loops of this arm carry gains up to 1e6 A/rad and their transfer functions' coefficients span
many decades, so the polynomial crossover search of ``control.stability_margins`` can miss or
invent a crossing; the eigenvalues of A − g b k on a grid of g, bisected at each change of
stability, are the definition itself. The phase and delay margins, and the peaks Ms and Mt,
come from the frequency response on a dense grid (:func:`frequency_response`, the transfer
function python-control's ``control.ss(A, b, k, 0, dt)`` evaluates), each crossover refined by
root finding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar

__all__ = ["GAIN_RANGE", "LoopMargins", "loop_margins", "spectral_stable", "frequency_response"]

#: The gains g scanned for the gain interval: 1e-4 … 1e4 (±80 dB); a bound beyond is reported as
#: −inf / +inf dB (the loop tolerates any gain change in that direction the scan can see).
GAIN_RANGE = (1e-4, 1e4)
_N_GAIN = 401          # 0.02 decade between grid gains
_N_FREQ = 3000


def spectral_stable(A: np.ndarray, dt: float | None) -> bool:
    """True when every eigenvalue of A is in the open left half-plane (dt None) or inside the unit circle."""
    e = np.linalg.eigvals(A)
    return bool(np.all(e.real < 0.0)) if dt is None else bool(np.all(np.abs(e) < 1.0))


def _abscissa(A, dt):
    e = np.linalg.eigvals(A)
    return float(e.real.max()) if dt is None else float(np.abs(e).max() - 1.0)


@dataclass(frozen=True)
class LoopMargins:
    """The margins of one loop (see the module docstring for how the loop is closed).

    Attributes
    ----------
    gain_db : tuple of 2 floats
        (lower, upper) [dB]: the closed loop A − g b k is stable for 10^(lower/20) < g <
        10^(upper/20). −inf / +inf where stable to the end of :data:`GAIN_RANGE`.
    phase_deg : float
        The smallest phase margin over the gain crossovers [deg] (+inf when |L| never crosses 1).
    delay_s : float
        Delay margin [s]: the smallest delay τ at the break point that makes L e^{−sτ} reach −1
        (+inf without a gain crossover). For a discrete loop a continuous-time delay; whole
        samples: ``floor(delay_s / h)``.
    crossover_hz : float
        Gain-crossover frequency of the smallest phase margin [Hz] (NaN without one).
    sensitivity_peak : float
        Ms = max over frequency of |1/(1 + L)|.
    complementary_peak : float
        Mt = max over frequency of |L/(1 + L)|.
    stable : bool
        The closed loop A − b k itself is stable (if not, the margins are NaN).
    """

    gain_db: tuple
    phase_deg: float
    delay_s: float
    crossover_hz: float
    sensitivity_peak: float
    complementary_peak: float
    stable: bool

    def as_dict(self) -> dict:
        """``{"gain_db": (lower, upper), "phase_deg", "delay_s", "crossover_hz"}`` (plain floats)."""
        return {"gain_db": tuple(float(g) for g in self.gain_db), "phase_deg": float(self.phase_deg),
                "delay_s": float(self.delay_s), "crossover_hz": float(self.crossover_hz)}


def frequency_response(A, b, k, w, dt=None) -> np.ndarray:
    """L at the frequencies w (N,) [rad/s]: k (sI − A)⁻¹ b at s = jω, or at z = e^{jωh} (h = dt), shape (N,).

    One batched solve (python-control's ``StateSpace.__call__`` evaluates the same, point by point,
    ~10 ms a call on these loops; the root finding below calls it hundreds of times).
    """
    w = np.atleast_1d(np.asarray(w, float))
    s = np.exp(1j * w * dt) if dt is not None else 1j * w
    n = A.shape[0]
    M = s[:, None, None] * np.eye(n) - A
    rhs = np.broadcast_to(b.astype(complex), (w.size, n))[..., None]
    return (np.linalg.solve(M, rhs)[..., 0] @ k.astype(complex))


def _gain_interval(A, b, k, dt):
    """(g_lo, g_hi) of the stable interval of A − g b k around g = 1 (0 / inf beyond the scan)."""
    bk = np.outer(b, k)
    def margin(g):
        return _abscissa(A - g * bk, dt)

    def edge(g_in, g_out):            # bisection on log g between a stable and an unstable gain
        a, c = math.log(g_in), math.log(g_out)
        for _ in range(50):
            m = 0.5 * (a + c)
            if margin(math.exp(m)) < 0.0:
                a = m
            else:
                c = m
        return math.exp(0.5 * (a + c))

    up = np.geomspace(1.0, GAIN_RANGE[1], _N_GAIN // 2 + 1)[1:]
    down = np.geomspace(1.0, GAIN_RANGE[0], _N_GAIN // 2 + 1)[1:]
    out = []
    for grid, beyond in ((down, 0.0), (up, math.inf)):
        prev, found = 1.0, beyond
        for g in grid:
            if margin(g) >= 0.0:
                found = edge(prev, g)
                break
            prev = g
        out.append(found)
    return tuple(out)


def _frequency_grid(A, dt):
    if dt is not None:
        return np.geomspace(1e-3, math.pi / dt, _N_FREQ)
    e = np.abs(np.linalg.eigvals(A))
    e = e[e > 0]
    hi = 1e3 * (e.max() if e.size else 1.0)
    lo = 1e-3 * min(1.0, e.min() if e.size else 1.0)
    return np.geomspace(lo, hi, _N_FREQ)


def loop_margins(A: np.ndarray, b: np.ndarray, k: np.ndarray, dt: float | None = None) -> LoopMargins:
    """The margins of L = k (sI − A)⁻¹ b (or in z, sample period ``dt`` [s]) closed by negative feedback.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        The loop's state matrix with every other loop closed.
    b : ndarray, shape (n,)
        Input column of the broken channel (the plant input u_i).
    k : ndarray, shape (n,)
        Output row: the controller's effective gain on the state, −∂u_i/∂ξ, so that the closed
        loop is A − b k.
    dt : float or None
        Sample period [s] of a discrete loop; None for a continuous one.

    Returns
    -------
    LoopMargins
    """
    A = np.asarray(A, float)
    b = np.asarray(b, float).reshape(-1)
    k = np.asarray(k, float).reshape(-1)
    if not spectral_stable(A - np.outer(b, k), dt):
        nan = math.nan
        return LoopMargins((nan, nan), nan, nan, nan, nan, nan, False)
    g_lo, g_hi = _gain_interval(A, b, k, dt)

    def resp(w):
        return frequency_response(A, b, k, w, dt)

    w = _frequency_grid(A, dt)
    Lw = resp(w)
    mag = np.abs(Lw)
    logm = np.log(np.maximum(mag, 1e-300))
    pms, taus, wcs = [], [], []
    for i in np.flatnonzero(np.sign(logm[:-1]) != np.sign(logm[1:])):
        wc = brentq(lambda lw: math.log(abs(resp(math.exp(lw))[0])), math.log(w[i]), math.log(w[i + 1]), xtol=1e-12)
        wc = math.exp(wc)
        pm = float(np.angle(-resp(wc)[0]))              # φ + π wrapped into (−π, π]
        pms.append(math.degrees(pm))
        taus.append((pm if pm > 0 else pm + 2.0 * math.pi) / wc)
        wcs.append(wc)
    if pms:
        j = int(np.argmin(pms))
        phase, crossover, delay = pms[j], wcs[j] / (2.0 * math.pi), min(taus)
    else:
        phase, crossover, delay = math.inf, math.nan, math.inf

    def peak(fun):
        vals = fun(Lw)
        i = int(np.argmax(vals))
        lo, hi = math.log(w[max(i - 1, 0)]), math.log(w[min(i + 1, w.size - 1)])
        r = minimize_scalar(lambda lw: -float(fun(resp(math.exp(lw)))[0]), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-10})
        return max(float(vals[i]), -float(r.fun))

    Ms = peak(lambda x: np.abs(1.0 / (1.0 + x)))
    Mt = peak(lambda x: np.abs(x / (1.0 + x)))
    db = (20.0 * math.log10(g_lo) if g_lo > 0 else -math.inf, 20.0 * math.log10(g_hi) if math.isfinite(g_hi) else math.inf)
    return LoopMargins(db, phase, delay, crossover, Ms, Mt, True)
