"""Is the model adequate to the log? The residuals of a fit compared with the sensor model.

The sensor model of the identification is quantisation (variance 1/12 count²) plus a white noise
σ [counts] on each encoder. A model that explains the log leaves residuals that look like it:

1. **Size**, per encoder: RMS / √(1/12 + σ²) at most :data:`RMS_LIMIT`. σ is the log's declared
   ``noise_counts`` when it has one; otherwise it is estimated from the residuals' first
   differences, σ̂² + 1/12 = median over encoders of mean(Δr²)/2 (a white residual's difference has
   twice its variance; a model error, smooth over a sample, barely enters Δr). Undeclared, this
   criterion tests that the residual is no larger than its sample-to-sample jitter explains.
2. **Whiteness**, per encoder: the Ljung–Box statistic Q over :data:`LB_LAGS` lags in each window
   (mean removed); the median Q over windows at most the χ²(:data:`LB_LAGS`) quantile
   :data:`LB_QUANTILE`. A missing drive dynamic, friction or delay leaves residuals correlated over
   many samples: Q in the hundreds where white noise gives ~10.
3. **Convergence**: a fit that did not converge is not a minimum; nothing it gives is valid.

An encoder fails criterion 1 or 2 only when its excess √(RMS² − 1/12 − σ²) is at least
:data:`MODEL_TOL_COUNTS`: a model error below half a count is below the encoder's resolution and
is caught by neither the intervals (they held on such logs) nor the user's controller; without
noise (σ = 0) quantisation itself is not white, and MuJoCo's difference from the analytic replay
(~0.4 counts RMS on θ1) would otherwise fail every noise-free log.

Thresholds: on the package's own MuJoCo logs (σ = 1 count) the ratios are 1.00–1.05 and the
median Q ≤ 17; the misfits of ``docs/identification.md`` (a PI drive, Coulomb friction, an extra
sample of delay) are measured there with the command that makes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Adequacy", "adequacy", "RMS_LIMIT", "MODEL_TOL_COUNTS", "LB_LAGS", "LB_QUANTILE", "QUANTISATION_VAR"]

#: Largest RMS of an encoder's residual over the sensor model's √(1/12 + σ²).
RMS_LIMIT = 1.25
#: Smallest excess RMS over the sensor model [counts] that fails an encoder (module docstring).
MODEL_TOL_COUNTS = 0.5
#: Lags of the Ljung–Box statistic.
LB_LAGS = 10
#: χ² quantile the median Ljung–Box Q over windows must not exceed.
LB_QUANTILE = 0.999
#: Variance of the quantisation error [counts²].
QUANTISATION_VAR = 1.0 / 12.0
_ENCODERS = ("θ1", "θ2", "θM1", "θM2")


@dataclass
class Adequacy:
    """The adequacy test of one fit (module docstring).

    Attributes
    ----------
    ok : bool
        The model explains the log (all three criteria hold).
    sigma : float
        σ used [counts]; ``sigma_declared``: from the log's header (else estimated).
    rms, expected : ndarray (4,), float
        Residual RMS per encoder [counts]; the sensor model's √(1/12 + σ²) [counts].
    ratio : ndarray (4,)
        rms / expected.
    lb_median : ndarray (4,)
        Median Ljung–Box Q over windows per encoder; ``lb_limit`` its bound.
    lb_reject : ndarray (4,)
        Fraction of windows whose Q exceeds the bound.
    converged : bool
    failures : list of str
        One line per failed criterion, with its figures.
    excess : ndarray (4,)
        √(RMS² − 1/12 − σ²) per encoder [counts]: the residual the sensor model does not explain.
    """

    ok: bool
    sigma: float
    sigma_declared: bool
    rms: np.ndarray
    expected: float
    ratio: np.ndarray
    lb_median: np.ndarray
    lb_limit: float
    lb_reject: np.ndarray
    converged: bool
    failures: list = field(default_factory=list)
    excess: np.ndarray | None = None

    def summary(self) -> str:
        """One line with the figures."""
        return (f"residual RMS {', '.join(f'{v:.3g}' for v in self.rms)} counts against "
                f"√(1/12 + σ²) = {self.expected:.3g} (σ = {self.sigma:.3g} counts, "
                f"{'declared' if self.sigma_declared else 'estimated'}; ratio ≤ {RMS_LIMIT:g}); Ljung–Box median Q "
                f"{', '.join(f'{v:.3g}' for v in self.lb_median)} against {self.lb_limit:.3g} "
                f"(χ²({LB_LAGS}) {LB_QUANTILE:g})")

    def as_dict(self) -> dict:
        return {"ok": self.ok, "sigma_counts": self.sigma, "sigma_declared": self.sigma_declared,
                "rms_counts": self.rms.tolist(), "expected_counts": self.expected, "ratio": self.ratio.tolist(),
                "rms_limit": RMS_LIMIT, "ljung_box_median": self.lb_median.tolist(), "ljung_box_limit": self.lb_limit,
                "ljung_box_lags": LB_LAGS, "ljung_box_reject_fraction": self.lb_reject.tolist(),
                "converged": self.converged, "failures": list(self.failures),
                "excess_counts": None if self.excess is None else self.excess.tolist(),
                "model_tol_counts": MODEL_TOL_COUNTS}


def ljung_box(x: np.ndarray, lags: int = LB_LAGS) -> np.ndarray:
    """Ljung–Box Q over ``lags`` lags of each column of each window: x (nw, M, m) → (nw, m)."""
    x = x - x.mean(axis=1, keepdims=True)
    M = x.shape[1]
    c0 = np.einsum("wkj,wkj->wj", x, x)
    q = np.zeros(c0.shape)
    for k in range(1, lags + 1):
        ck = np.einsum("wkj,wkj->wj", x[:, :-k], x[:, k:])
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = np.where(c0 > 0, ck / np.where(c0 > 0, c0, 1.0), 0.0)
        q += rho ** 2 / (M - k)
    return M * (M + 2) * q


def adequacy(residual: np.ndarray, M: int, noise_counts: float | None, converged: bool) -> Adequacy:
    """The adequacy test of a fit's residuals ``residual`` (nw·M, 4) [counts] in windows of M samples.

    ``noise_counts``: the declared σ [counts] (None: estimated from the residuals' differences).
    """
    from scipy.stats import chi2

    r = np.asarray(residual, float)
    nw = r.shape[0] // M
    R = r[: nw * M].reshape(nw, M, 4)
    rms = np.sqrt(np.mean(R ** 2, axis=(0, 1)))
    if noise_counts is None:
        jitter = np.mean(np.diff(R, axis=1) ** 2, axis=(0, 1)) / 2.0
        var = max(float(np.median(jitter)), QUANTISATION_VAR)
        sigma, declared = math.sqrt(var - QUANTISATION_VAR), False
    else:
        sigma, declared = float(noise_counts), True
        var = QUANTISATION_VAR + sigma ** 2
    expected = math.sqrt(var)
    ratio = rms / expected
    Q = ljung_box(R)
    lim = float(chi2.ppf(LB_QUANTILE, LB_LAGS))
    med = np.median(Q, axis=0)
    fails = []
    if not converged:
        fails.append("the fit did not converge")
    excess = np.sqrt(np.maximum(rms ** 2 - var, 0.0))
    real = ~(excess < MODEL_TOL_COUNTS)
    big = [j for j in range(4) if not ratio[j] <= RMS_LIMIT and real[j]]
    if big:
        fails.append("residual RMS " + ", ".join(f"{_ENCODERS[j]} {rms[j]:.3g}" for j in big)
                     + f" counts > {RMS_LIMIT:g} × √(1/12 + σ²) = {RMS_LIMIT * expected:.3g} (σ = {sigma:.3g} "
                     f"counts, {'declared' if declared else 'estimated'})")
    corr = [j for j in range(4) if not med[j] <= lim and real[j]]
    if corr:
        fails.append("residuals not white: Ljung–Box median Q " + ", ".join(f"{_ENCODERS[j]} {med[j]:.3g}" for j in corr)
                     + f" > {lim:.3g} (χ²({LB_LAGS}) {LB_QUANTILE:g} quantile), excess RMS "
                     + ", ".join(f"{excess[j]:.3g}" for j in corr) + " counts")
    return Adequacy(not fails, sigma, declared, rms, expected, ratio, med, lim, np.mean(Q > lim, axis=0), converged,
                    fails, excess)
