"""Margins of one broken loop: gain interval, phase and delay margins, sensitivity peaks.

The loop is given in state space, L(s) = k (sI − A)⁻¹ b (continuous) or L(z) = k (zI − A)⁻¹ b
(discrete, sample period h), closed by negative feedback: the closed loop is A − b k. Its
margins are what a gain g or a delay τ inserted at the break point may take before the closed
loop A − g b k (or the loop with L e^{−sτ}) loses stability.

Why the gain interval is checked by eigenvalues and not read from the phase crossovers alone:
the loops of this arm carry gains up to 1e6 A/rad and their transfer functions' coefficients
span many decades, so the polynomial crossover search of ``control.stability_margins`` (it
converts to a transfer function) can miss or invent a crossing, and with an open loop that is
itself unstable (an arm held against gravity) not every crossing bounds the stable gains. The
crossovers here give the candidate gains, the eigenvalues of A − g b k decide which bound the
interval around g = 1 (the definition itself). The phase and delay margins, and the peaks Ms and Mt,
come from the frequency response on a dense grid (:func:`frequency_response`, the transfer
function python-control's ``control.ss(A, b, k, 0, dt)`` evaluates), each crossover refined by
root finding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize_scalar

__all__ = ["GAIN_RANGE", "LoopMargins", "loop_margins", "disk_margin", "scan_gain_interval", "spectral_stable",
           "frequency_response"]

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


def scan_gain_interval(A, b, k, dt=None) -> tuple[float, float]:
    """(g_lo, g_hi) of the stable interval of A − g b k around g = 1 by brute force: a scan of
    :data:`GAIN_RANGE` (0.02 decade) bisected at each end (0 / inf beyond the scan). The slow
    reference of the crossover method (~0.2 s a loop); shapes as :func:`loop_margins`."""
    bk = np.outer(b, k)

    def stable(g):
        return _abscissa(A - g * bk, dt) < 0.0

    out = []
    for grid, beyond in ((np.geomspace(1.0, GAIN_RANGE[0], _N_GAIN // 2 + 1)[1:], 0.0),
                         (np.geomspace(1.0, GAIN_RANGE[1], _N_GAIN // 2 + 1)[1:], math.inf)):
        prev, found = 1.0, beyond
        for g in grid:
            if not stable(g):
                lo, hi = math.log(prev), math.log(g)
                for _ in range(50):
                    m = 0.5 * (lo + hi)
                    lo, hi = (m, hi) if stable(math.exp(m)) else (lo, m)
                found = math.exp(0.5 * (lo + hi))
                break
            prev = g
        out.append(found)
    return tuple(out)


def _gain_interval(A, b, k, dt, w, Lw, resp):
    """(g_lo, g_hi): the stable interval of A − g b k around g = 1 (0 / inf beyond :data:`GAIN_RANGE`).

    The closed loop with gain g has a pole on the stability boundary exactly where 1 + g L = 0, so
    the candidates are g = −1/L at the frequencies where L is real and negative (the phase
    crossovers, found as sign changes of Im L on the grid w and refined; ω = 0 and, for a discrete
    loop, the Nyquist frequency included). The nearest candidates below and above 1 at which the
    eigenvalues of A − g b k do change stability are the bounds; if the eigenvalues just inside a
    bound are not stable (a crossover the grid missed) the interval is found by :func:`scan_gain_interval`.
    """
    bk = np.outer(b, k)

    def stable(g):
        return _abscissa(A - g * bk, dt) < 0.0

    im = Lw.imag
    cands = []
    for i in np.flatnonzero(np.sign(im[:-1]) != np.sign(im[1:])):
        wr = brentq(lambda lw: float(resp(math.exp(lw))[0].imag), math.log(w[i]), math.log(w[i + 1]), xtol=1e-13)
        cands.append(complex(resp(math.exp(wr))[0]).real)
    ends = [1e-12 * w[0]] + ([math.pi / dt] if dt is not None else [])
    cands += [float(resp(np.array([we]))[0].real) for we in ends]
    gains = sorted({-1.0 / c for c in cands if c < 0.0 and np.isfinite(c)})
    eps = 1e-7
    hi = next((g for g in gains if g > 1.0 and not stable(g * (1 + eps))), math.inf)
    lo = next((g for g in reversed(gains) if g < 1.0 and not stable(g * (1 - eps))), 0.0)
    lo = 0.0 if lo < GAIN_RANGE[0] else lo
    hi = math.inf if hi > GAIN_RANGE[1] else hi
    inside = [g for g in ((lo * (1 + eps)) if lo > 0 else GAIN_RANGE[0],
                          (hi * (1 - eps)) if math.isfinite(hi) else GAIN_RANGE[1])]
    if all(stable(g) for g in inside):
        return lo, hi
    return scan_gain_interval(A, b, k, dt)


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

    def resp(w):
        return frequency_response(A, b, k, w, dt)

    w = _frequency_grid(A, dt)
    Lw = resp(w)
    g_lo, g_hi = _gain_interval(A, b, k, dt, w, Lw, resp)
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


def disk_margin(A: np.ndarray, B: np.ndarray, K: np.ndarray, dt: float | None = None) -> dict:
    """The balanced disk margin of all loops at once: L(s) = K (sI − A)⁻¹ B (m × m), closed by u = −L.

    α = 2 / max over ω of σ̄(S − T), S = (I + L)⁻¹, T = L S: every input may be multiplied at once by
    any complex factor in the disk through [(1 − α/2)/(1 + α/2), (1 + α/2)/(1 − α/2)] (the balanced
    disk, symmetric in dB) without losing stability. The bound treats the perturbation as a full
    m × m matrix, so for independent per-motor factors it is sufficient, not exact (conservative).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix with every loop open.
    B : ndarray, shape (n, m)
        Plant inputs (the currents).
    K : ndarray, shape (m, n)
        The controller's effective gain −∂u/∂ξ (closed loop A − B K).
    dt : float or None
        Sample period [s] of a discrete loop.

    Returns
    -------
    dict
        ``{"gain_db": (lower, upper) [dB], "phase_deg": ±2 atan(α/2) [deg], "delay_s": NaN (a disk
        margin has none), "crossover_hz": the frequency of the peak [Hz], "alpha": α}``; NaN
        everywhere for an unstable closed loop.
    """
    A, B, K = (np.asarray(a, float) for a in (A, B, K))
    nan = math.nan
    if not spectral_stable(A - B @ K, dt):
        return {"gain_db": (nan, nan), "phase_deg": nan, "delay_s": nan, "crossover_hz": nan, "alpha": nan}
    m = B.shape[1]
    eye = np.eye(m)

    def peak(w):
        w = np.atleast_1d(np.asarray(w, float))
        s = np.exp(1j * w * dt) if dt is not None else 1j * w
        X = np.linalg.solve(s[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B.astype(complex), (w.size,) + B.shape))
        L = K @ X
        D = np.linalg.solve(np.swapaxes(eye + L, -1, -2), np.swapaxes(eye - L, -1, -2))   # ((I − L)(I + L)⁻¹)ᵀ
        return np.linalg.svd(D, compute_uv=False)[:, 0]

    w = _frequency_grid(A, dt)
    v = peak(w)
    i = int(np.argmax(v))
    lo, hi = math.log(w[max(i - 1, 0)]), math.log(w[min(i + 1, w.size - 1)])
    r = minimize_scalar(lambda lw: -float(peak(math.exp(lw))[0]), bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-10})
    top, wp = (float(v[i]), float(w[i])) if v[i] >= -r.fun else (-float(r.fun), math.exp(float(r.x)))
    alpha = 2.0 / top
    if alpha >= 2.0 * (1.0 - 1e-9):        # the disk reaches 0 and ∞ (to rounding): any gain
        gain = (-math.inf, math.inf)
    else:
        g = 20.0 * math.log10((1.0 + alpha / 2.0) / (1.0 - alpha / 2.0))
        gain = (-g, g)
    return {"gain_db": gain, "phase_deg": math.degrees(2.0 * math.atan(alpha / 2.0)), "delay_s": nan,
            "crossover_hz": wp / (2.0 * math.pi), "alpha": alpha}
