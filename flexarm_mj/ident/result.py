"""What an identification returns: estimates, intervals, correlation, what the log cannot pin and
why, and the files a lab keeps (a parameter file loadable with ``--params``, a report).

Identifiability (:func:`identifiability`) is decided from computed numbers only. A parameter is
not identifiable when

1. its 95 % interval is wider than its value (2·t·σ > |value|: the log cannot tell its size), or
2. it lies in a near-null direction of the Fisher matrix (relative units): an eigenvector of the
   information along which the relative standard deviation 1/√λ exceeds
   :data:`NULL_DIRECTION_SD` (or λ is below 1e-12 of the largest: singular to rounding), with a
   component ≥ :data:`NULL_COMPONENT` on that parameter. Such a direction is a combination the log
   cannot pin (kt·M2·L2 share one scale on a pose-holding log) even when each marginal interval
   looks finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.model.params import BOUNDS, ArmParams

__all__ = ["IdentResult", "identifiability", "unit", "NULL_DIRECTION_SD", "NULL_COMPONENT"]

#: Relative standard deviation along a Fisher eigenvector beyond which the direction is near-null
#: (the same size as criterion 1: 2 · 1.96 · 0.25 ≈ 1).
NULL_DIRECTION_SD = 0.25
#: Component of a parameter on a near-null direction for it to be flagged.
NULL_COMPONENT = 0.3


def unit(name: str) -> str:
    """The unit of a parameter of the replay (the arm's, or a Coulomb friction [N m])."""
    return BOUNDS[name][2] if name in BOUNDS else "N m"


def identifiability(free, values, sd_rel, t95, fisher_rel):
    """(identifiable, reasons): two dicts over ``free`` (criteria in the module docstring).

    ``sd_rel`` (n_p,) is the relative standard error, ``fisher_rel`` (n_p, n_p) the information in
    relative units, ``t95`` the two-sided 95 % quantile.
    """
    ok = {k: True for k in free}
    why = {k: "" for k in free}
    for i, k in enumerate(free):
        width = 2.0 * t95 * sd_rel[i]
        if not math.isfinite(width) or width > 1.0:
            ok[k] = False
            why[k] = (f"95 % interval ±{100 * t95 * sd_rel[i]:.3g} % of the value: wider than the value "
                      "(the log cannot tell its size)")
    lam, vec = np.linalg.eigh(0.5 * (fisher_rel + fisher_rel.T))
    top = max(float(lam.max()), 0.0)
    for j in range(lam.size):
        sd_dir = math.inf if lam[j] <= 0 else 1.0 / math.sqrt(lam[j])
        if sd_dir <= NULL_DIRECTION_SD and lam[j] > 1e-12 * top:
            continue
        members = [free[i] for i in range(len(free)) if abs(vec[i, j]) >= NULL_COMPONENT]
        comb = " ".join(f"{vec[i, j]:+.2f}·δ{free[i]}" for i in range(len(free)) if abs(vec[i, j]) >= 0.05)
        for k in members:
            others = [m for m in members if m != k]
            text = (f"in a near-null direction of the Fisher matrix ({comb}, relative σ along it "
                    f"{'∞' if not math.isfinite(sd_dir) else f'{sd_dir:.3g}'})"
                    + (f": shares one scale with {', '.join(others)}" if others else ""))
            ok[k] = False
            why[k] = f"{why[k]}; {text}" if why[k] else text
    return ok, why


@dataclass
class IdentResult:
    """The result of :func:`flexarm_mj.identify`.

    Attributes
    ----------
    params : ArmParams
        The identified arm (free parameters at their estimates, the others as given).
    params0 : ArmParams
        The starting point and the known parameters.
    free : tuple of str
    values, stderr, stderr_classic : dict
        Estimate, standard error (the robust one, never below the classic), classic standard
        error s²(JᵀJ)⁻¹, per free parameter [SI units].
    t95 : float
        Two-sided 95 % Student quantile (n_windows − n_free degrees of freedom).
    correlation : ndarray, shape (n_free, n_free)
    identifiable : dict of bool
    reasons : dict of str
        Why a parameter is not identifiable ("" when it is).
    residual_rms_counts : ndarray, shape (4,)
        RMS of the fit residuals of θ1, θ2, θM1, θM2 [counts].
    noise_variance_counts2 : float
        The residual variance s² [counts²] (1/12 for quantisation alone, + σ²).
    """

    params: ArmParams
    params0: ArmParams
    free: tuple
    values: dict
    stderr: dict
    stderr_classic: dict
    t95: float
    correlation: np.ndarray
    identifiable: dict
    reasons: dict
    residual_rms_counts: np.ndarray
    noise_variance_counts2: float
    windows: int
    window_s: float
    iterations: int
    converged: bool
    cost: float
    cost_history: list = field(default_factory=list)
    log_path: str = ""
    log_source: str = ""
    duration_s: float = 0.0
    counts_per_rev: int = 0
    rate: float = 0.0
    substeps: int = 0
    wall_s: float = 0.0
    window_states: np.ndarray | None = None
    fisher_rel: np.ndarray | None = None
    #: the fit over the log: ``t`` (n,) [s], ``counts`` (n, 4) measured, ``residual`` (n, 4) [counts], ``M`` samples per window
    trace: dict = field(default_factory=dict, repr=False)
    #: the adequacy test of the fit (:class:`~flexarm_mj.ident.adequacy.Adequacy`); None: not run
    adequacy: object = None
    #: the replay's discretisation bias per free parameter [SI units], included in ``stderr``
    integration_bias: dict = field(default_factory=dict)
    #: computation delay replayed [samples]
    delay_samples: int = 0
    #: drive model of the replay ("lag" or "pi")
    drive: str = "lag"
    #: Coulomb friction of the replay (fc1, fc2) [N m] (fixed or estimated; the same as ``params``')
    coulomb: dict = field(default_factory=dict)
    #: its starting (or known) values [N m]
    coulomb_start: dict = field(default_factory=dict)

    unit = staticmethod(lambda name: unit(name))

    @property
    def adequate(self) -> bool:
        """The model explains the log (the adequacy test passed, the fit converged): the intervals are valid."""
        return self.converged and (self.adequacy is None or self.adequacy.ok)

    @property
    def ci95(self) -> dict:
        """95 % interval (low, high) per free parameter [SI units]."""
        return {k: (self.values[k] - self.t95 * self.stderr[k], self.values[k] + self.t95 * self.stderr[k])
                for k in self.free}

    @property
    def relative_stderr(self) -> dict:
        return {k: self.stderr[k] / abs(self.values[k]) for k in self.free}

    @property
    def all_identifiable(self) -> bool:
        return all(self.identifiable.values())

    def verdict(self) -> str:
        """One line chosen from the computed fields."""
        bad = [k for k in self.free if not self.identifiable[k]]
        if not self.adequate:
            figures = ("; ".join(self.adequacy.failures) if self.adequacy is not None
                       else f"not converged after {self.iterations} iterations")
            return f"the model does not explain the log: {figures}; no parameter identified, intervals invalid"
        if bad:
            return (f"identified {len(self.free) - len(bad)} of {len(self.free)} parameters; not identifiable "
                    f"from this log: {', '.join(bad)}")
        worst = max(self.relative_stderr.values())
        return f"all {len(self.free)} free parameters identified (largest relative standard error {worst:.2g})"

    def to_toml(self) -> str:
        """The identified arm as a parameter file (every parameter; ``run --params`` loads it).

        Raises :class:`~flexarm_mj.errors.ParameterError` for a fit the model does not explain
        (:attr:`adequate` False): its estimates are no arm to run.
        """
        if not self.adequate:
            from flexarm_mj.errors import ParameterError

            raise ParameterError(f"no parameter file from this fit: {self.verdict()}")
        lines = ["# Arm parameters identified from a lab log by flexarm_mj.identify",
                 f"# log: {self.log_path or '(in memory)'} ({self.log_source})",
                 f"# verdict: {self.verdict()}",
                 "# free parameters: estimate ± standard error, 95 % interval, identifiable"]
        for k in self.free:
            lo, hi = self.ci95[k]
            lines.append(f"#   {k} = {self.values[k]:.10g} ± {self.stderr[k]:.3g} [{lo:.8g}, {hi:.8g}] "
                         f"{unit(k)}, identifiable = {str(self.identifiable[k]).lower()}")
        lines.append("[params]")
        for k, v in self.params.as_dict().items():
            lines.append(f"{k} = {v!r}")
        return "\n".join(lines) + "\n"

    def report(self) -> str:
        """A markdown report: estimates, intervals, correlations, what is not identifiable and why."""
        from flexarm_mj.ident.report import report_markdown

        return report_markdown(self)

    def figure(self, path):
        """Write the fit figure (measured vs replayed angles, residuals in counts) to ``path`` (PNG)."""
        from flexarm_mj.ident.report import fit_figure

        return fit_figure(self, path)

    def as_dict(self) -> dict:
        """JSON-serialisable summary."""
        return {"free": list(self.free), "values": self.values, "stderr": self.stderr,
                "stderr_classic": self.stderr_classic, "ci95": {k: list(v) for k, v in self.ci95.items()},
                "identifiable": self.identifiable, "reasons": self.reasons,
                "correlation": np.asarray(self.correlation).tolist(),
                "residual_rms_counts": np.asarray(self.residual_rms_counts).tolist(),
                "noise_variance_counts2": self.noise_variance_counts2, "windows": self.windows,
                "window_s": self.window_s, "iterations": self.iterations, "converged": self.converged,
                "params": self.params.as_dict(), "verdict": self.verdict(), "wall_s": self.wall_s,
                "adequate": self.adequate, "intervals_valid": self.adequate,
                "adequacy": None if self.adequacy is None else self.adequacy.as_dict(),
                "integration_bias": self.integration_bias, "delay_samples": self.delay_samples, "drive": self.drive,
                "coulomb": self.coulomb}
