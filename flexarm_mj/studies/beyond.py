"""Beyond the paper, as functions returning data: every controller on every case, the `gc` and `flat`
claims, the energy-limited source (case 3) over several loads, and current saturation.

Errors e = x̃ − x [rad]; highest error in [15, 20] s (signed), IAE over the run [rad s], currents [A],
speeds [rad/s].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexarm_mj.api import simulate
from flexarm_mj.errors import SimulationError
from flexarm_mj.hardware import DCMotorParams
from flexarm_mj.hardware import steady_speed as motor_steady_speed
from flexarm_mj.names import PAPER_GROUPS
from flexarm_mj.model.params import VARIANTS, ArmParams, variant
from flexarm_mj.model.metrics import mean_link2_speed

__all__ = ["CONTROLLERS", "LOADS", "FLAT_REQUIRED", "GC_BOUND", "SPEED_WINDOW", "controller_runs", "controller_rows",
           "gc_sag", "flat_improvement", "steady_speed", "source_runs", "speed_trends", "saturation_runs",
           "holding_current"]

CONTROLLERS = ("pd", "pd_ff", "pid_ff", "gc", "flat")
#: (L2 [m], M2 [kg]) of the case-3 load sweep.
LOADS = ((0.10, 0.05), (0.10, 0.5), (0.10, 1.0), (0.05, 1.0), (0.20, 1.0))
#: `flat` must beat `pid_ff` on case 2 by at least this factor (e1 and e3, every variant).
FLAT_REQUIRED = 100.0
#: `gc` removes the gravity sag if case 1's |e1| and |e3| are at most this [rad].
GC_BOUND = 1e-5
#: Window [s] of case 3's mean speed in the report.
SPEED_WINDOW = (10.0, 20.0)


def controller_runs(engines: Sequence[str], groups=PAPER_GROUPS, controllers=CONTROLLERS,
                    progress=None) -> dict:
    """Run every (case, variant) × controller × engine at default settings (corrected physics).

    Returns
    -------
    dict
        ``(case, variant, controller, engine)`` -> SimResult. ``progress(case, variant)`` after each group.
    """
    res = {}
    for case, var in groups:
        params = variant(var) if var else ArmParams()
        for c in controllers:
            for eng in engines:
                res[(case, var, c, eng)] = simulate(case, c, engine=eng, params=params)
        if progress:
            progress(case, var)
    return res


def controller_rows(res: dict) -> list[dict]:
    """Per run of :func:`controller_runs`: ``case, variant, controller, engine, e1, e3`` [rad],
    ``iae1, iae3`` [rad s], ``ipk1, ipk2`` [A]."""
    rows = []
    for (case, var, c, eng), r in res.items():
        me, ia, ip = r.max_error(), r.iae(), r.peak_current()
        rows.append({"case": case, "variant": var, "controller": c, "engine": eng, "e1": me[0], "e3": me[2],
                     "iae1": ia[0], "iae3": ia[2], "ipk1": ip[0], "ipk2": ip[1]})
    return rows


def gc_sag(res: dict, engine: str) -> dict:
    """Case 1's |e1|, |e3| [rad] with `gc` and with `pd` on ``engine`` (the gravity sag and its removal);
    ``gone``: both `gc` errors at most :data:`GC_BOUND`."""
    gc, pd = res[("case1", None, "gc", engine)].max_error(), res[("case1", None, "pd", engine)].max_error()
    return {"gc_e1": abs(gc[0]), "gc_e3": abs(gc[2]), "pd_e1": abs(pd[0]), "pd_e3": abs(pd[2]),
            "gone": bool(abs(gc[0]) <= GC_BOUND and abs(gc[2]) <= GC_BOUND)}


def flat_improvement(res: dict, engine: str, variants=tuple(VARIANTS)) -> dict:
    """`flat` against `pid_ff` on case 2: ``ratios`` per variant (the smaller of |e1| and |e3| ratios),
    ``min_ratio``, ``meets``: min_ratio ≥ :data:`FLAT_REQUIRED`."""
    ratios = {}
    for var in variants:
        f = res[("case2", var, "flat", engine)].max_error()
        p = res[("case2", var, "pid_ff", engine)].max_error()
        ratios[var] = min(abs(p[0]) / max(abs(f[0]), 1e-300), abs(p[2]) / max(abs(f[2]), 1e-300))
    m = min(ratios.values())
    return {"ratios": ratios, "min_ratio": m, "meets": bool(m >= FLAT_REQUIRED)}


def steady_speed(params: ArmParams | None = None, motor: DCMotorParams | None = None) -> float:
    """Light-load steady speed kt·V / (R(ka + bv) + kt·ke) of the voltage-driven link 2 [rad/s] under
    the source's final voltage ``motor.V`` (:func:`flexarm_mj.hardware.steady_speed`)."""
    p, m = params or ArmParams(), motor or DCMotorParams()
    return motor_steady_speed(p, m, m.V)


def source_runs(engines: Sequence[str], loads=LOADS) -> dict:
    """Case 3 (`voltage`) for each (L2, M2) load and engine.

    Returns
    -------
    dict
        ``(L2, M2, engine)`` -> ``{"result", "mean_speed", "speed_min", "speed_max"`` (θ̇2 in
        :data:`SPEED_WINDOW`) ``, "e1"`` max |e1| in [15, 20] s ``, "ipk"`` (2,) ``}``.
    """
    out = {}
    for L2, M2 in loads:
        p = ArmParams().replace(L2=L2, M2=M2)
        for eng in engines:
            r = simulate("case3", "voltage", engine=eng, params=p)
            late = r.t >= SPEED_WINDOW[0]
            out[(L2, M2, eng)] = {"result": r, "mean_speed": mean_link2_speed(r, SPEED_WINDOW),
                                  "speed_min": float(r.x[late, 3].min()), "speed_max": float(r.x[late, 3].max()),
                                  "e1": r.max_error()[0], "ipk": r.peak_current()}
    return out


def speed_trends(src: dict, engine: str) -> dict:
    """Mean speeds at L2 = 0.1 m over M2 = 0.05, 0.5, 1 kg (``by_M2``, ``falls_with_M2``: strictly
    decreasing) and at M2 = 1 kg over L2 = 0.05, 0.1, 0.2 m (``by_L2``)."""
    byM = [src[(0.10, M2, engine)]["mean_speed"] for M2 in (0.05, 0.5, 1.0)]
    byL = [src[(L2, 1.0, engine)]["mean_speed"] for L2 in (0.05, 0.10, 0.20)]
    return {"by_M2": byM, "by_L2": byL, "falls_with_M2": all(a > b for a, b in zip(byM, byM[1:]))}


def saturation_runs(limits=(10.0, 30.0, 100.0), controllers=("pd", "gc"), engine: str = "analytic") -> list[dict]:
    """Case 1 with currents clipped to ±limit [A].

    Returns
    -------
    list of dict
        ``limit, controller, engine`` and either ``error`` (the SimulationError message) or ``result``,
        ``e1, e3`` [rad], ``iae1`` [rad s], ``ipk`` (2,) [A].
    """
    rows = []
    for lim in limits:
        for c in controllers:
            row = {"limit": lim, "controller": c, "engine": engine}
            try:
                r = simulate("case1", c, engine=engine, current_limit=lim)
            except SimulationError as exc:
                rows.append({**row, "error": str(exc)})
                continue
            me = r.max_error()
            rows.append({**row, "result": r, "e1": me[0], "e3": me[2], "iae1": r.iae()[0], "ipk": r.peak_current()})
    return rows


def holding_current(params: ArmParams | None = None) -> float:
    """|g1|/kt at the case-1 reference [A]: the motor-1 current that holds the pose."""
    from flexarm_mj.model.dynamics import gravity

    p = params or ArmParams()
    return float(abs(gravity(np.pi / 3, np.pi / 2, p)[0]) / p.kt)
