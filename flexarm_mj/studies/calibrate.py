"""From a lab log to a verified lab controller: identify, re-design, analyse, Monte-Carlo, verdict.

:func:`calibrate` runs the steps of ``python -m flexarm_mj calibrate`` (``docs/identification.md``):

1. **identify** the free parameters (:func:`flexarm_mj.ident.identify`). A fit the model does not
   explain (:attr:`~flexarm_mj.ident.IdentResult.adequate` False) stops here: its estimates are
   no arm to design on.
2. **re-design** the lab controller on the estimates (``design_params``: the estimated arm; the
   structure of the design, ``integral`` by default), with the log's encoder noise σ.
3. **margins** of that one controller (:func:`flexarm_mj.analysis.loop.analyze`, frozen times of
   the case) on the estimated arm and on every corner of the 95 % box of the free parameters
   (2ⁿ corners for n free), each checked against
   :data:`~flexarm_mj.control.targets.LAB_TARGETS` (:func:`~flexarm_mj.analysis.loop_report.verdicts`).
4. **Monte-Carlo** over the identified uncertainty: ``draws`` plants with the free parameters
   drawn from the normal distribution of the fit (mean the estimates, covariance
   diag(se)·R·diag(se) from the standard errors and correlation), the controller fixed at the
   design of step 2; each run is the sweep's point (:func:`flexarm_mj.sweep.worker.run_point`), its
   noise seed :func:`flexarm_mj.sweep.montecarlo.noise_seed`, and the yield against the
   requirements the sweep's robustness report computes (:func:`flexarm_mj.sweep.robustness.robustness`).
   A draw with a parameter ≤ 0 is no arm; it is redrawn (the count is reported).

The verdict is computed from fields: ``meets`` when every margin at the estimate and the corners
meets its target and the Monte-Carlo yield meets the required one; otherwise ``misses``, with
each failure named.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.metrics import PAPER_WINDOW

__all__ = ["DEFAULT_DRAWS", "DEFAULT_REQUIREMENTS", "DEFAULT_SEED", "WINDOW", "Calibration", "calibrate",
           "design_controller", "box_corners", "draw_plants"]

#: Monte-Carlo runs by default: small, so that the command stays minutes (the predicted yield's
#: binomial standard error at 20 runs is up to 11 points; give ``draws`` for a finer figure).
DEFAULT_DRAWS = 20
#: The requirements of the Monte-Carlo's yield by default: max |e1|, |e3| over :data:`WINDOW`
#: ≤ 1e-4 rad (about 4 counts of the 262144-count encoders), in 90 % of the runs (and inside the
#: drive limits: the sweep's report counts a saturated run as a miss).
DEFAULT_REQUIREMENTS = {"e1_max": 1e-4, "e3_max": 1e-4, "yield": 0.9}
#: Seed of the Monte-Carlo's parameter draws (its noise seeds derive from it per draw).
DEFAULT_SEED = 0
#: The metric window of the runs [s] (the paper's).
WINDOW = PAPER_WINDOW
#: Redraws allowed per accepted draw before a covariance reaching ≤ 0 is refused.
_MAX_REDRAWS = 20


@dataclass
class Calibration:
    """What :func:`calibrate` computed.

    Attributes
    ----------
    ident : IdentResult
        The identification (step 1).
    case : str
    law : LabLaw or None
        The controller designed on the estimates (None when the fit did not explain the log).
    structure : str
    margins : list of dict
        ``where`` ("estimate" or "corner i"), ``params`` (the free parameters there, SI),
        ``stable``, ``margins`` (:attr:`LoopAnalysis.margins`), ``sensitivity_peak``,
        ``misses`` (the target sentences it misses; empty: meets), or ``error``.
    mc : dict
        The sweep's robustness fields over the Monte-Carlo table (:func:`robustness`), plus
        ``draws`` (the drawn free parameters per run), ``redrawn`` and ``engine``.
    table : dict
        The Monte-Carlo table ``{column: ndarray}`` (the sweep's row columns).
    requirements : dict
    seed : int
    noise : float
        Encoder noise σ the design was made for [counts] (the adequacy test's).
    """

    ident: object
    case: str
    law: object = None
    structure: str = "integral"
    margins: list = field(default_factory=list)
    mc: dict = field(default_factory=dict)
    table: dict = field(default_factory=dict)
    requirements: dict = field(default_factory=dict)
    seed: int = DEFAULT_SEED
    noise: float = 0.0

    @property
    def adequate(self) -> bool:
        return bool(self.ident.adequate)

    @property
    def failures(self) -> list[str]:
        """Every reason the verdict is ``misses`` (empty: it meets)."""
        out = []
        for m in self.margins:
            if "error" in m:
                out.append(f"{m['where']}: no linear analysis ({m['error']})")
            out += [f"{m['where']}: {s}" for s in m.get("misses", ())]
        if self.mc and self.mc.get("verdict") != "meets":
            out.append(f"Monte-Carlo: {self.mc.get('verdict_text')}")
        return out

    def verdict(self) -> str:
        """One line computed from the fields."""
        if not self.adequate:
            return self.ident.verdict()
        bad = self.failures
        n = len(self.margins)
        if not bad:
            return (f"meets: margins meet the lab targets at the estimate and the {n - 1} corners of the 95 % box; "
                    f"{self.mc['verdict_text']}")
        return f"misses: {len(bad)} failure(s); first: {bad[0]}"


def design_controller(case, params, noise: float, structure: str = "integral", **options):
    """The lab controller of ``case`` designed on ``params`` (the plant it is built on is ``params``
    too; a simulation on another plant passes ``design_params``), encoder noise σ ``noise`` [counts]."""
    from flexarm_mj.control import make_controller
    from flexarm_mj.model.cases import get_case

    case = get_case(case)
    return make_controller("lab", params, reference=case.reference, start_pose=tuple(float(a) for a in case.x0[0::2]),
                           noise=float(noise), structure=structure, design_params=params, **options)


def box_corners(ident) -> list[dict]:
    """The 2ⁿ corners of the 95 % box of the free parameters: ``{name: value}`` each [SI]."""
    lows_highs = [ident.ci95[k] for k in ident.free]
    return [dict(zip(ident.free, c)) for c in itertools.product(*lows_highs)]


def covariance(ident) -> np.ndarray:
    """Covariance (n, n) of the free parameters [SI²]: diag(se) · R · diag(se)."""
    se = np.array([ident.stderr[k] for k in ident.free], float)
    R = np.asarray(ident.correlation, float).reshape(len(se), len(se))
    return se[:, None] * R * se[None, :]


def draw_plants(ident, n: int, seed: int = DEFAULT_SEED) -> tuple[list[dict], int]:
    """``n`` draws of the free parameters from N(estimate, :func:`covariance`); (draws, redrawn).

    A draw with a parameter ≤ 0 is redrawn; more than ``20 n`` redraws is a
    :class:`ParameterError` (the uncertainty reaches non-physical values: the log does not pin the
    parameters)."""
    mean = np.array([ident.values[k] for k in ident.free], float)
    rng = np.random.default_rng(int(seed))
    out, redrawn = [], 0
    while len(out) < n:
        v = rng.multivariate_normal(mean, covariance(ident), method="eigh")
        if np.all(v > 0):
            out.append(dict(zip(ident.free, map(float, v))))
        else:
            redrawn += 1
            if redrawn > _MAX_REDRAWS * n:
                raise ParameterError("calibrate: the identified uncertainty reaches parameters ≤ 0 in most draws; "
                                     "the log does not pin them (no Monte-Carlo over it)")
    return out, redrawn


def _margin_row(case, law, params, where, values) -> dict:
    from flexarm_mj.analysis.loop import analyze
    from flexarm_mj.analysis.loop_report import verdicts

    row = {"where": where, "params": {k: float(v) for k, v in values.items()}}
    try:
        r = analyze(case, law, params=params)
    except ParameterError as exc:
        row["error"] = " ".join(str(exc).split())
        return row
    row.update(stable=bool(r.stable), margins=r.margins, sensitivity_peak=dict(r.sensitivity_peak),
               misses=verdicts(r))
    return row


class _MCSpec:
    """The fields of a sweep spec the robustness report reads, for the calibration's Monte-Carlo."""

    def __init__(self, case, design, n, noise, requirements):
        self.case, self.design, self.n, self.controller = case, design, n, "lab"
        self.random, self.grid = {}, {}
        self.fixed = {"noise": noise}
        self.derives_noise_seeds = True
        self.requirements = dict(requirements)
        self.window = WINDOW


def monte_carlo(case, ident, noise: float, structure: str, draws: int, seed: int, requirements: dict,
                engine: str = "analytic", progress=None) -> tuple[dict, dict]:
    """The Monte-Carlo of step 4: (robustness fields, table). See the module docstring."""
    from flexarm_mj import __version__
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.sweep.montecarlo import noise_seed
    from flexarm_mj.sweep.robustness import robustness
    from flexarm_mj.sweep.worker import run_point

    case = get_case(case)
    est = ident.params.as_dict()
    plants, redrawn = draw_plants(ident, draws, seed)
    rows = []
    for i, values in enumerate(plants):
        settings = {"version": __version__, "case": case.name, "controller": "lab", "engine": engine,
                    "model": "corrected", "duration": float(case.duration), "window": [float(w) for w in WINDOW],
                    "arm": {**est, **values},
                    "controller_options": {"noise": float(noise), "seed": noise_seed(seed, i), "structure": structure},
                    "motor": None, "engine_options": {}, "npz": False, "design": est}
        row = run_point(settings)
        row["point"] = i
        rows.append(row)
        if progress is not None:
            progress(f"Monte-Carlo run {i + 1}/{len(plants)}: {row['status']}, max |e1| {abs(row['e1']):.3g} rad, "
                     f"max |e3| {abs(row['e3']):.3g} rad")
    table = {c: np.array([r[c] for r in rows], dtype=object if c in ("status", "message") else float)
             for c in rows[0]}
    table["point"] = table["point"].astype(int)
    rep = robustness(table, _MCSpec(case.name, est, len(plants), noise, requirements))
    nominal = ", ".join(f"{k} = {ident.values[k]:.6g} ± {ident.stderr[k]:.3g}" for k in ident.free)
    rep["drawn"] = {"draws": [f"({', '.join(ident.free)}) normal, mean and covariance of the fit: {nominal}"],
                    "noise": f"sensor noise σ = {noise:g} counts, one noise seed per draw",
                    "design": "the controller designed on the estimates", "runs": f"{len(plants)} draws"}
    rep.update(draws=plants, redrawn=redrawn, engine=engine, seed=int(seed))
    return rep, table


def calibrate(log, free, params0=None, *, case: str | None = None, structure: str = "integral",
              draws: int = DEFAULT_DRAWS, requirements: dict | None = None, seed: int = DEFAULT_SEED,
              engine: str = "analytic", progress=None, **ident_options) -> Calibration:
    """Identify, re-design, analyse and Monte-Carlo (module docstring).

    Parameters
    ----------
    log : LabLog or str or PathLike
        The lab log (a path is read with :func:`flexarm_mj.ident.read_log`).
    free : sequence of str
        The parameters to identify.
    params0 : ArmParams, optional
        Known arm and starting point (:func:`flexarm_mj.ident.fit.start_params`).
    case : str, optional
        The case the controller is designed for (default the log's ``case``; required otherwise).
    structure : {"integral", "static"}
    draws : int
        Monte-Carlo runs (≥ 1), :data:`DEFAULT_DRAWS`.
    requirements : dict, optional
        ``e1_max``, ``e3_max`` [rad], ``yield`` (fraction); default :data:`DEFAULT_REQUIREMENTS`.
    seed : int
        Seed of the parameter draws.
    engine : {"analytic", "mujoco"}
        The plant of the Monte-Carlo runs.
    progress : callable(str), optional
    **ident_options
        Options of :func:`flexarm_mj.ident.identify` (``window``, ``delay``, ``noise``, ``drive``, ...).

    Returns
    -------
    Calibration
        ``law`` None, margins and Monte-Carlo empty, when the fit does not explain the log.
    """
    from flexarm_mj.ident import LabLog, identify, read_log

    if not isinstance(log, LabLog):
        log = read_log(log)
    case = case or log.case
    if not case:
        raise ParameterError("calibrate: the log does not name its case (no 'case' header key); give --case")
    if int(draws) < 1:
        raise ParameterError(f"calibrate: draws must be at least 1, got {draws!r}")
    say = progress or (lambda msg: None)
    req = dict(DEFAULT_REQUIREMENTS if requirements is None else requirements)
    say(f"step 1/4: identifying {', '.join(free)}")
    res = identify(log, free, params0, progress=progress, **ident_options)
    # the design's σ: the one the adequacy test used (given, the header's, or estimated from the residuals)
    noise = float(res.adequacy.sigma) if res.adequacy is not None else float(ident_options.get("noise") or 0.0)
    cal = Calibration(res, case, structure=structure, requirements=req, seed=int(seed), noise=noise)
    if not res.adequate:
        say("the model does not explain the log: stopping after the identification")
        return cal
    est = res.params
    say(f"step 2/4: designing the lab controller ({structure}) on the estimates, σ = {noise:.3g} counts")
    cal.law = design_controller(case, est, noise, structure)
    corners = box_corners(res)
    say(f"step 3/4: margins at the estimate and {len(corners)} corners of the 95 % box")
    cal.margins.append(_margin_row(case, cal.law, est, "estimate", {k: res.values[k] for k in res.free}))
    for i, c in enumerate(corners):
        cal.margins.append(_margin_row(case, cal.law, est.replace(**c), f"corner {i + 1}", c))
    say(f"step 4/4: Monte-Carlo, {int(draws)} plants drawn from the fit's covariance ({engine})")
    cal.mc, cal.table = monte_carlo(case, res, noise, structure, int(draws), seed, req, engine, progress)
    return cal


# -- report ----------------------------------------------------------------------------------------
def report_markdown(cal: Calibration) -> str:
    """``report.md`` of a calibration: the verdict first, then each step's figures."""
    from flexarm_mj.control.targets import LAB_TARGETS

    res = cal.ident
    lines = [f"# Calibration of {res.log_path or 'a lab log'}", "", f"**Verdict:** {cal.verdict()}", ""]
    lines += ["## 1. Identification", "", f"{res.verdict()}", "", "| parameter | estimate | standard error | 95 % interval |",
              "|---|---|---|---|"]
    for k in res.free:
        lo, hi = res.ci95[k]
        lines.append(f"| {k} | {res.values[k]:.8g} | {res.stderr[k]:.3g} | [{lo:.8g}, {hi:.8g}] |")
    lines += ["", "(the identification's own report: `identification.md`)", ""]
    t = LAB_TARGETS
    lines += ["## 2. Design", "", f"The lab controller ({cal.structure} structure) of {cal.case}, designed on the "
              f"estimated arm with encoder noise σ = {cal.noise:.3g} counts; gains, estimator and parameters in "
              "`design.json` (`run --controller lab --design-params design.json` runs it on another plant).", "",
              "## 3. Margins", "",
              f"Targets (per motor): phase ≥ {t.phase_margin_deg:g}°, gain ≥ {t.gain_margin_db:g} dB, delay ≥ "
              f"{t.delay_margin_samples:g} samples, Ms ≤ {t.ms_max:g}; disk α ≥ {t.disk_alpha:g}. The one "
              "controller, the plant at the estimate and at each corner of the 95 % box.", "",
              "| where | stable | PM motor1, motor2 [°] | delay margin [ms] | Ms | disk α | misses |", "|---|---|---|---|---|---|---|"]
    for m in cal.margins:
        if "error" in m:
            lines.append(f"| {m['where']} | – | – | – | – | – | {m['error']} |")
            continue
        g = m["margins"]
        pm = ", ".join(f"{g[x]['phase_deg']:.1f}" for x in ("motor1", "motor2"))
        dm = ", ".join(f"{1e3 * g[x]['delay_s']:.3g}" for x in ("motor1", "motor2"))
        ms = ", ".join(f"{m['sensitivity_peak'][x]:.2f}" for x in ("motor1", "motor2"))
        lines.append(f"| {m['where']} | {'yes' if m['stable'] else 'NO'} | {pm} | {dm} | {ms} | "
                     f"{g['disk']['alpha']:.3f} | {'; '.join(m['misses']) or 'none'} |")
    mc = cal.mc
    req = cal.requirements
    lines += ["", "## 4. Monte-Carlo over the identified uncertainty", "",
              f"{mc['drawn']['runs']} ({mc['engine']} engine, seed {mc['seed']}, {mc['redrawn']} draws with a "
              f"parameter ≤ 0 redrawn): {mc['drawn']['draws'][0]}; {mc['drawn']['noise']}; "
              f"{mc['drawn']['design']}.", "",
              "Requirements: " + ", ".join(f"{k} = {v:g}" + (" rad" if k != "yield" else "") for k, v in req.items())
              + f" (max |e| over [{WINDOW[0]:g}, {WINDOW[1]:g}] s; a run at a drive limit counts as a miss).", "",
              f"**Predicted yield:** {100 * (mc['inside_both'] or 0.0):.1f} % of {mc['runs']} runs "
              f"({mc['verdict_text']}).", "",
              "| quantity | p50 | p95 | max | requirement |", "|---|---|---|---|---|"]
    for col in ("e1", "e3", "peak_i1", "peak_i2"):
        q = mc["quantities"][col]
        if q.get("runs", 0):
            lines.append(f"| {q['what'].replace('|', chr(92) + '|')} [{q['unit']}] | {q['p50']:.3g} | {q['p95']:.3g} | {q['max']:.3g} | "
                         f"{q.get('requirement', q.get('limit', '–'))} |")
    if cal.failures:
        lines += ["", "## Failures", "", *[f"- {f}" for f in cal.failures]]
    return "\n".join(lines) + "\n"


def figure(cal: Calibration, path):
    """The Monte-Carlo's max |e1|, |e3| per run against the requirements (PNG at ``path``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flexarm_mj.model.fileio import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    q = 2 * np.pi / cal.ident.counts_per_rev if cal.ident.counts_per_rev else None
    for ax, col, key in zip(axes, ("e1", "e3"), ("e1_max", "e3_max")):
        v = np.abs(np.asarray(cal.table[col], float))
        ax.plot(np.arange(v.size), v, "o", ms=4)
        if key in cal.requirements:
            ax.axhline(cal.requirements[key], color="C3", ls="--", label="requirement")
            ax.legend(fontsize=8)
        ax.set_xlabel("Monte-Carlo run")
        ax.set_ylabel(f"max |{col}| over [{WINDOW[0]:g}, {WINDOW[1]:g}] s [rad]")
        if q:
            sec = ax.secondary_yaxis("right", functions=(lambda y: y / q, lambda c: c * q))
            sec.set_ylabel("[counts]")
    fig.suptitle(f"calibrate: the design on the estimates over {v.size} drawn plants "
                 f"(predicted yield {100 * (cal.mc['inside_both'] or 0.0):.0f} %)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def as_dict(cal: Calibration) -> dict:
    """``calibration.json``: the verdict and every step's fields (JSON-able)."""
    mc = dict(cal.mc)
    mc["per_run"] = {c: np.asarray(cal.table[c]).tolist() for c in ("e1", "e3", "peak_i1", "peak_i2", "status")
                     if c in cal.table}
    return {"verdict": cal.verdict(), "failures": cal.failures, "case": cal.case, "structure": cal.structure,
            "noise_counts": cal.noise, "requirements": cal.requirements, "margins": cal.margins,
            "monte_carlo": mc, "identification": cal.ident.as_dict()}
