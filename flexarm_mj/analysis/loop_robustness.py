"""Margins and the least-damped mode as the plant's parameters move away from the design's.

The controller is built once on the nominal parameters (its gains, feedforward and plan stay
those of the nominal design, as on a real arm whose parameters are off); only the plant the loop
is linearised on changes. One row per (parameter, factor): :func:`robustness`.
"""

from __future__ import annotations

import math

from flexarm_mj.model.cases import Case, get_case
from flexarm_mj.control import check_compatible, make_controller
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams
from flexarm_mj.analysis.loop import LOOPS, analyze

__all__ = ["robustness", "least_damped", "table", "DEFAULT_PARAMETERS"]

#: The parameters varied by default, per case (case 2: also the link length).
DEFAULT_PARAMETERS = {"case1": ("ks", "bs", "M2"), "case2": ("ks", "bs", "M2", "L2")}


def least_damped(result) -> tuple[float, float]:
    """(frequency [Hz], damping ratio) of the least-damped oscillatory mode of the arm (a complex pole
    pair whose group is not "controller"); (NaN, NaN) when there is none."""
    modes = [m for m in result.modes if m.group != "controller" and abs(m.pole.imag) > 1e-9 * max(abs(m.pole), 1.0)]
    if not modes:
        return math.nan, math.nan
    m = min(modes, key=lambda m: m.damping)
    return m.frequency_hz, m.damping


def robustness(case: str | Case, controller: str = "pd", params: ArmParams | None = None, names=None,
               factors=(0.7, 1.0, 1.3), at=None, progress=None, **controller_options) -> list[dict]:
    """Margins per motor, the disk margin and the least-damped mode with each parameter of ``names``
    scaled by each of ``factors`` (one at a time), the controller designed on ``params``.

    Parameters
    ----------
    case : {"case1", "case2"} or Case
    controller : str
        A registered controller name, built on ``params`` (the lab law's design included:
        ``design_params=params``).
    params : ArmParams, optional
        The nominal parameters (default the case's).
    names : sequence of str, optional
        ArmParams fields to vary (default :data:`DEFAULT_PARAMETERS` of the case).
    factors : sequence of float
        Multipliers of each parameter (default ±30 % and nominal).
    at : optional
        Frozen times of case 2 (:func:`~.loop.analyze`).
    progress : callable, optional
        Called as ``progress(done, total, parameter, factor)`` after each analysis (the command
        line's progress lines).

    Returns
    -------
    list of dict
        One per (parameter, factor): ``parameter``, ``factor``, ``value``, ``stable``, ``margins``
        (as :attr:`LoopAnalysis.margins`), ``least_damped_hz`` [Hz], ``least_damped_ratio``; or
        ``error`` (the one-line reason) where the perturbed loop has no linear analysis.
    """
    case = get_case(case)
    params = params or case.default_params()
    names = tuple(names or DEFAULT_PARAMETERS.get(case.name, ("ks", "bs", "M2")))
    for n in names:
        if not hasattr(params, n):
            raise ParameterError(f"unknown parameter {n!r} to vary")
    entry = check_compatible(controller, case.name)
    opts = dict(controller_options)
    if entry.sampled:
        opts.setdefault("start_pose", tuple(float(a) for a in case.x0[0::2]))
        opts.setdefault("design_params", params)
    law = make_controller(controller, params, reference=case.reference, **opts)
    rows = []
    total = len(names) * len(factors)
    for n in names:
        for f in factors:
            value = f * getattr(params, n)
            row = {"parameter": n, "factor": float(f), "value": float(value)}
            try:
                r = analyze(case, law, params=params.replace(**{n: value}), at=at)
            except ParameterError as exc:
                row["error"] = " ".join(str(exc).split())
                rows.append(row)
                if progress is not None:
                    progress(len(rows), total, n, f)
                continue
            hz, zeta = least_damped(r)
            row.update(stable=r.stable, margins=r.margins, least_damped_hz=hz, least_damped_ratio=zeta,
                       sensitivity_peak={k: r.sensitivity_peak[k] for k in LOOPS})
            rows.append(row)
            if progress is not None:
                progress(len(rows), total, n, f)
    return rows


def table(rows: list[dict]) -> str:
    """The rows of :func:`robustness` as a Markdown table (upper gain margins and phase margins per motor)."""
    out = ["| parameter | factor | stable | motor1 GM upper [dB] | motor1 PM [deg] | motor2 GM upper [dB] | "
           "motor2 PM [deg] | disk α | least-damped mode [Hz], ζ |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['parameter']} | {r['factor']:g} | — | {r['error']} | | | | | |")
            continue
        m1, m2, d = r["margins"]["motor1"], r["margins"]["motor2"], r["margins"]["disk"]
        out.append(f"| {r['parameter']} | {r['factor']:g} | {'yes' if r['stable'] else 'NO'} | {m1['gain_db'][1]:.2f} "
                   f"| {m1['phase_deg']:.1f} | {m2['gain_db'][1]:.2f} | {m2['phase_deg']:.1f} | {d['alpha']:.3f} "
                   f"| {r['least_damped_hz']:.4g}, {r['least_damped_ratio']:.3f} |")
    return "\n".join(out)

