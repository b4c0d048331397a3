"""The lab report's data: every run behind ``renders/lab_report.md`` and the figures its verdicts are chosen from.

:func:`run_all` runs the analyses of :mod:`.lab` (≈ 100 simulations, minutes); :func:`findings`
derives from them every number and every yes/no a sentence or a verdict of the report depends on
(cheap, no simulation), so the report text (:mod:`.lab_report_text`) only formats fields. The
split lets the verdict logic be tested on small hand-made rows. :data:`SECTIONS` names the report's
sections and the parts of :func:`run_all` each is made from, so a few sections can be run and
checked alone (``experiments/lab_report.py --sections … --duration …``).
"""

from __future__ import annotations

import numpy as np

from flexarm_mj.model.cases import CASES
from flexarm_mj.control import make_controller
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.errors import ParameterError
from flexarm_mj.names import POS
from flexarm_mj.studies import lab as L

__all__ = ["LIGHT_CASE3", "SECTIONS", "PARTS", "SPEED_TARGETS", "SPEED_DURATION", "parts_of", "picked_by", "run_all", "findings", "row", "must_show", "digital_summary", "sensitivity_summary",
           "case3_summary", "step_convergence", "chatter_summary", "cutoff_summary", "lag_shift",
           "noise_designs"]

#: The Sommerfeld study's light damping and motor-2 source for the second case-3 table: arm changes
#: (bs, ka [N m s/rad]) and ``DCMotorParams`` fields (12 V after a 5 s ramp, ±48 V, ±20 A).
LIGHT_CASE3 = {"arm": {"bs": 0.5, "ka": 0.05}, "motor": {"V": 12.0, "ramp": 5.0, "V_max": 48.0, "i_max": 20.0}}


def noise_designs(cases=("case1", "case2"), noise: float = 1.0) -> dict:
    """Is a lab design feasible with encoder noise σ = ``noise`` counts on each case (defaults)?

    Returns ``{case: (feasible, text)}``: the text is ``"w = …"`` (the design's weight) or the
    :class:`ParameterError` message naming why no design exists.
    """
    out = {}
    for cname in cases:
        try:
            law = make_controller("lab", CASES[cname].default_params(), reference=CASES[cname].reference, noise=noise)
            out[cname] = (True, f"w = {law.lab_design.w:.3g}")
        except ParameterError as exc:
            out[cname] = (False, str(exc))
    return out


#: The report's sections in order, each with the :func:`run_all` parts it is made from ("must_show"
#: shows the rows of whichever parts were run, and ``speed`` of its own).
SECTIONS = {"setup": ("settings",), "must_show": ("speed", "noise_design"), "comparison": ("comparison",),
            "digital": ("digital", "comparison"), "sensitivity": ("sensitivity",), "case3": ("case3", "case3_light"),
            "steps": ("agreement", "agreement_case1"), "chatter": ("lag", "lag_eigenvalues", "cutoff"),
            "accuracy": ("accuracy", "repeatability")}
#: Every part of :func:`run_all`, in the order it runs them.
PARTS = ("settings", "comparison", "digital", "agreement", "agreement_case1", "case3", "case3_light",
         "lag_eigenvalues", "lag", "cutoff", "noise_design", "accuracy", "repeatability", "sensitivity", "speed")
#: The time targets of a :data:`SPEED_DURATION` s case-2 lab run, compiled loops [yardsticks], per engine.
SPEED_TARGETS = {"analytic": 5.0, "mujoco": 8.0}
#: The simulated time the speed targets are set for [s] (a shorter run is timed but not judged).
SPEED_DURATION = 20.0


def parts_of(sections=None) -> tuple:
    """The :data:`PARTS` the ``sections`` (names of :data:`SECTIONS`; None: all) are made from, in run order.

    Raises
    ------
    ParameterError
        A name that is not a section (the message lists them).
    """
    if sections is None:
        return PARTS
    bad = [n for n in sections if n not in SECTIONS]
    if bad:
        raise ParameterError(f"unknown lab-report section(s) {', '.join(bad)}: choose from {', '.join(SECTIONS)}")
    need = {p for n in sections for p in SECTIONS[n]}
    return tuple(p for p in PARTS if p in need)


def run_all(duration: float = 20.0, progress=print, parts=None, yardstick=None) -> dict:
    """Every run of the lab report (or those of ``parts``).

    Parameters
    ----------
    duration : float
        Simulated time of each closed-loop run [s] (the report's windows are the paper's [15, 20] at
        20 s, the last quarter of a shorter run: :func:`~flexarm_mj.model.metrics.metric_window`).
    progress : callable or None
        Receives one line per stage (and the analyses' per-run lines).
    parts : sequence of str, optional
        The :data:`PARTS` to run (default: all; :func:`parts_of` gives a section's).
    yardstick : callable, optional
        Returns the time yardstick [s] (10,000 ``mj_forward`` calls); needed by ``speed`` and used by
        ``agreement`` (its rows' ``yardstick_s``).

    Returns
    -------
    dict
        ``duration`` and, per part run: ``settings`` (:func:`.lab.design_settings` of case 2),
        ``comparison``, ``digital``, ``agreement`` (case 2), ``agreement_case1``, ``case3``,
        ``case3_light`` (at :data:`LIGHT_CASE3`; lab rows once more with i_max = 40 A, marked by an
        ``i_max`` field [A]), ``lag_eigenvalues`` (case 1, case 2), ``lag``, ``cutoff``,
        ``noise_design`` (:func:`noise_designs`), ``accuracy``, ``repeatability``, ``sensitivity``,
        ``speed`` (:func:`.lab.lab_speed`): the rows of the functions of :mod:`.lab` of the same names
        (units there).
    """
    from flexarm_mj.hardware.motor import DCMotorParams

    parts = PARTS if parts is None else tuple(parts)
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise ParameterError(f"unknown lab-report part(s) {', '.join(bad)}: choose from {', '.join(PARTS)}")
    say = progress or (lambda *a, **k: None)
    T = duration
    out = {"duration": T}

    def want(name, line=None):
        if name in parts and line:
            say(line, flush=True)
        return name in parts

    if want("settings", "the lab law's settings (designs, no simulation) ..."):
        out["settings"] = L.design_settings("case2")
    if want("comparison", "comparison (paper's PD vs lab, every case and variant, both engines) ..."):
        out["comparison"] = L.comparison(duration=T)
    if want("digital", "paper's PD in the digital loop ..."):
        out["digital"] = L.paper_pd_digital(duration=T)
    if want("agreement", "MuJoCo step against an accurate analytic reference (figures) ..."):
        out["agreement"] = L.figure_agreement("case2", duration=T, yardstick=yardstick)
    if want("agreement_case1"):
        out["agreement_case1"] = L.figure_agreement("case1", dts=(5e-4, 1e-4, 2.5e-5), duration=T, substeps=(4, 8))
    if want("case3", "case 3 ..."):
        out["case3"] = L.case3_comparison(duration=T)
    if want("case3_light"):
        somm_p = CASES["case3"].default_params().replace(**LIGHT_CASE3["arm"])
        somm_m = DCMotorParams(**LIGHT_CASE3["motor"])
        c3s = L.case3_comparison(duration=T, params=somm_p, motor=somm_m, engines=("mujoco",))
        c3s += [dict(r, i_max=40.0) for r in L.case3_comparison(duration=T, params=somm_p, motor=somm_m,
                                                                   lab_options={"i_max": 40.0})
                if r["controller"] == "lab"]
        out["case3_light"] = c3s
    if want("lag_eigenvalues", "current-loop lag ..."):
        out["lag_eigenvalues"] = [L.lag_eigenvalues(c) for c in ("case1", "case2")]
    if want("lag", "command chatter (static settings and the default law) ..."):
        out["lag"] = L.lag_effect(duration=T)
    if want("cutoff", "velocity-filter cutoff ..."):
        out["cutoff"] = L.cutoff_sweep(duration=T)
    if want("noise_design"):
        out["noise_design"] = noise_designs()
    if want("accuracy", "analytic scheme accuracy ..."):
        out["accuracy"] = L.analytic_accuracy()
    if want("repeatability", "noise repeatability ..."):
        out["repeatability"] = L.noise_repeatability(duration=T)
    if want("sensitivity", "sensitivity ..."):
        out["sensitivity"] = L.sensitivity(duration=T)
    if want("speed", "speed (case-2 lab runs in yardsticks) ..."):
        out["speed"] = L.lab_speed(duration=T, yardstick=yardstick)
    return out


def row(comp: list, case: str, var: str, ctrl: str, eng: str) -> dict:
    """The :func:`.lab.comparison` row of (case, variant, controller, engine) (StopIteration if none)."""
    return next(r for r in comp if r["case"] == case and r["variant"] == var and r["controller"] == ctrl
                and r["engine"] == eng)


def _check(value, bound) -> dict:
    return {"value": value, "bound": bound, "ok": bool(abs(value) <= bound)}


def _rel_check(value, bound, judged: bool) -> dict:
    return dict(_check(value, bound), judged=bool(judged))


def must_show(data: dict, drive: DriveParams | None = None, mujoco_dt: float | None = None, targets=None) -> dict:
    """The checks of the report's "Must show" table, each ``{"value", "bound", "ok"}`` (ok: |value| ≤ bound),
    for the parts present in ``data``.

    Parameters
    ----------
    data : dict
        :func:`run_all`'s result (any of ``comparison``, ``agreement``, ``case3``, ``lag``, ``speed``).
    drive : DriveParams, optional
        The limits i_max [A], V_max [V] (default ``DriveParams()``).
    mujoco_dt : float, optional
        MuJoCo's default physics step [s] (the ``agreement`` row it picks; default
        ``engines.mujoco.default_dt(1e-3)``).
    targets : LoopTargets, optional
        The chatter bound ``chatter_rms_volts`` [V] (default ``LAB_TARGETS``).

    Returns
    -------
    dict
        With ``comparison``: ``current``, ``voltage`` (worst lab run [A], [V]), ``pd_peak_i`` [A]; per
        engine ``engines[eng]``: ``case1_window`` (e1, e3 in the window [rad]), ``case2_max`` (max |e1|,
        |e3| over the run [rad]), ``case2_vs_pd`` (``value`` = |lab|, ``pd`` = |PD| [rad], ``better``).
        With ``agreement``: ``max_dtheta`` [rad], ``rel`` (e1, e3 figures, relative; ``judged``: the
        reference's own error ``ref_error`` is within the bound, else the figures are too small for a
        relative comparison to measure anything), ``agree_row`` (the default-dt row). With ``case3``:
        ``case3`` (one per lab row: ``row``, ``ok`` within 30 A / 48 V and 20 A / 24 V). With ``lag``:
        ``chatter`` ({(case, engine): RMS ΔV1 of the default law [V] against the target, with
        ``static`` and ``before``, the same of the static law and of the static design as first built})
        and ``step_i`` (``default``, ``static``, ``before``: the case-2 MuJoCo rows). With ``speed``:
        ``speed`` ({engine: yardsticks against :data:`SPEED_TARGETS`, with ``wall_s``, ``yardstick_s``,
        ``load``, ``duration``, ``judged``: the run is the targets' :data:`SPEED_DURATION`}).
    """
    from flexarm_mj.control.targets import LAB_TARGETS

    d = drive or DriveParams()
    tg = targets or LAB_TARGETS
    out = {}
    comp = data.get("comparison")
    if comp:
        lab_rows = [r for r in comp if r["controller"] == "lab"]
        worst_i = max(max(r["peak_i"]) for r in lab_rows)
        worst_v = max(max(max(r["peak_V"]), max(r["v_end_max"])) for r in lab_rows)
        out.update(current=_check(worst_i, d.i_max), voltage=_check(worst_v, d.V_max),
                   pd_peak_i=max(max(r["peak_i"]) for r in comp if r["controller"] == "pd"), engines={})
        for eng in ("analytic", "mujoco"):
            r1 = row(comp, "case1", "Table 1", "lab", eng)
            r2 = row(comp, "case2", "L2_0.05_M2_1", "lab", eng)
            pd = row(comp, "case2", "L2_0.05_M2_1", "pd", eng)
            out["engines"][eng] = {
                "case1_window": [_check(r1["e_window"][k], 2e-3) for k in (0, 1)],
                "case2_max": [_check(r2["e_max"][k], b) for k, b in ((0, 2e-3), (1, 5e-3))],
                "case2_vs_pd": [{"value": abs(r2["e_window"][k]), "pd": abs(pd["e_window"][k]),
                                 "better": bool(abs(r2["e_window"][k]) < abs(pd["e_window"][k]))} for k in (0, 1)]}
    if "agreement" in data:
        agree, dt = data["agreement"], mujoco_dt
        if dt is None:
            from flexarm_mj.engines.mujoco import default_dt

            dt = default_dt(1e-3)
        c4 = next(r for r in agree["rows"] if abs(r["dt"] - dt) < 1e-12)
        ref_err = max(agree["ref_error"])
        out.update(max_dtheta=_check(c4["max_dtheta"], 1e-3), agree_row=c4, ref_error=ref_err,
                   rel=[_rel_check(v, 0.02, ref_err <= 0.02) for v in c4["rel"][:2]])
    if "case3" in data:
        out["case3"] = [{"row": r, "ok": bool(max(r["peak_i"][0] / 30.0, r["peak_V"][0] / 48.0, r["peak_i"][1] / 20.0,
                                                   r["peak_V"][1] / 24.0) <= 1)}
                        for r in data["case3"] if r["controller"] == "lab"]
    if "lag" in data:
        lag = data["lag"]

        def pick(case, key, eng):
            return next(r for r in lag if r["case"] == case and r["key"] == key and r["engine"] == eng)

        out["chatter"] = {}
        for case in ("case1", "case2"):
            for eng in ("analytic", "mujoco"):
                v = pick(case, "default", eng)["dv_rms_V"][0]
                out["chatter"][case, eng] = dict(_check(v, tg.chatter_rms_volts),
                                                 static=pick(case, "static", eng)["dv_rms_V"][0],
                                                 before=pick(case, "before", eng)["dv_rms_V"][0])
        out["step_i"] = {k: pick("case2", k, "mujoco") for k in ("default", "static", "before")}
    if "speed" in data:
        out["speed"] = {r["engine"]: dict(_check(r["yardsticks"], SPEED_TARGETS[r["engine"]]), wall_s=r["wall_s"],
                                          yardstick_s=r["yardstick_s"], load=r["load"], duration=r["duration"],
                                          judged=abs(r["duration"] - SPEED_DURATION) < 1e-9)
                        for r in data["speed"]}
    return out


def picked_by(design: dict) -> str:
    """What chose a lab design's w, from its summary (``.info["design"]``), in a few words.

    ``limited_by`` is what the next larger w of the grid misses first (at its largest ρ for the
    integral structure: "next larger w: … first"); with the chatter target preferred (``chatter_met`` not None) the pick is
    the largest w that meets it as well (``chatter_met`` True), or, when no point does, the largest
    meeting the others (False), so ``limited_by`` alone would not name the reason.
    """
    met = design.get("chatter_met")
    nxt = design["limited_by"]
    if met is None:
        return nxt
    if met:
        return f"the chatter target, preferred and met (next larger w: {nxt} first)"
    return f"the margins and the budget, the chatter target met nowhere (next larger w: {nxt} first)"


def digital_summary(digital: list, comp: list) -> dict:
    """The paper's PD in the 1 kHz loop: how many diverged, and how those that ran compare.

    Returns
    -------
    dict
        ``pd`` (per ``digital`` row: the continuous PD's [15, 20] errors [rad] of the same
        case/variant, analytic), ``diverged`` (count), ``ran`` (the rows that ran), ``worse`` (how
        many of them have |e3| in [15, 20] above the continuous PD's), ``lab_best`` (the lab
        controller's largest |e1|, |e3| over those cases, both engines [rad]), ``all_above`` (every run's |e1|,
        |e3| above ``lab_best``), ``at_limit`` (min, max share of samples with a motor at ±i_max).
    """
    pd = [row(comp, r["case"], r["variant"], "pd", "analytic")["e_window"] for r in digital]
    ran = [r for r in digital if r["outcome"] == "ran"]
    out = {"pd": pd, "diverged": sum(r["outcome"] == "diverged" for r in digital), "ran": ran, "worse": 0,
           "lab_best": None, "all_above": False, "at_limit": None}
    if ran:
        out["worse"] = sum(abs(r["e_window"][1]) > abs(row(comp, r["case"], r["variant"], "pd", "analytic")
                                                       ["e_window"][1]) for r in ran)
        lab_best = max(max(abs(v) for v in row(comp, r["case"], r["variant"], "lab", eng)["e_window"][:2])
                       for r in ran for eng in ("analytic", "mujoco"))
        out.update(lab_best=lab_best, all_above=all(max(abs(v) for v in r["e_window"][:2]) > lab_best for r in ran),
                   at_limit=(min(r["at_limit"] for r in ran), max(r["at_limit"] for r in ran)))
    return out


def sensitivity_summary(sens: list, bounds=(2e-3, 5e-3)) -> dict:
    """Which sensitivity settings keep case 2 inside the Must-show bounds (max |e1|, |e3| [rad]).

    Returns ``ok`` (rows with a design), ``bad`` (those outside the bounds), ``infeasible`` (count).
    """
    ok = [r for r in sens if "error" not in r]
    bad = [r for r in ok if r["e_max"][0] > bounds[0] or r["e_max"][1] > bounds[1]]
    return {"ok": ok, "bad": bad, "infeasible": len(sens) - len(ok)}


def case3_summary(c3: list) -> dict:
    """Case 3, the paper's ``voltage`` controller against the lab design.

    Returns ``design`` (the lab row's design), ``closer`` (how many times smaller the lab design's
    max |e1| in [15, 20] is), ``lab_peak_i``, ``voltage_peak_i`` [A], ``lab_speed``,
    ``voltage_speed`` (first rows' mean rotor speed [rad/s]) and ``speed_rel`` (|lab/voltage − 1|).
    """
    vl = [r for r in c3 if r["controller"] == "voltage"]
    lb = [r for r in c3 if r["controller"] == "lab"]
    return {"design": lb[0]["design"], "closer": min(v["e1_window"] for v in vl) / max(b["e1_window"] for b in lb),
            "lab_peak_i": max(b["peak_i"][0] for b in lb), "voltage_peak_i": max(v["peak_i"][0] for v in vl),
            "lab_speed": lb[0]["rotor_speed"], "voltage_speed": vl[0]["rotor_speed"],
            "speed_rel": abs(lb[0]["rotor_speed"] / vl[0]["rotor_speed"] - 1)}


def step_convergence(agree: dict, agree1: dict, small_dt: float = 2.5e-4, rel: float = 0.02,
                     wall: float = SPEED_TARGETS["mujoco"]) -> dict:
    """Is MuJoCo's difference from the analytic reference its first-order step error?

    Parameters
    ----------
    agree, agree1 : dict
        :func:`.lab.figure_agreement` of case 2 and of case 1.
    small_dt : float
        Steps ≤ this [s] enter the order estimate.
    rel, wall : float
        The relative bound on the figures and the time bound [yardsticks] (a row's ``wall_s`` over
        its ``yardstick_s``).

    Returns
    -------
    dict
        ``judged`` (the reference's own error ``ref_error`` is within ``rel``: below that the figures
        are too small for any relative comparison to measure the step), ``scale`` (the larger |figure|
        of the reference [rad]), ``ratios`` (difference ratio / step ratio of consecutive small steps;
        1 for first order), ``first_order`` (their median within 0.7–1.4), ``limit_ok`` (MuJoCo's
        dt → 0 limit within ``rel`` of the reference), ``slope`` (2,) the first-order constants [rad/s]
        from the smallest step, ``need`` (2,) the step [s] for ``rel``, ``yardsticks`` (per row, or None
        without a yardstick), ``meet`` (the largest step meeting ``rel`` on both, or None;
        ``meet_fast``: within ``wall``), ``best_fast`` (the most accurate row within ``wall``, or None),
        ``case1_max_diff`` [rad], ``case1_shrinks`` (the case-1 figure e1 is smaller at the smallest
        step than at the largest).
    """
    ref = agree["reference"]
    rows_dt = sorted(agree["rows"], key=lambda r: -r["dt"])
    diffs = [np.abs(np.array(r["fig"]) - ref) for r in rows_dt]
    small = [k for k in range(len(rows_dt) - 1) if rows_dt[k]["dt"] <= small_dt + 1e-12]
    ratios = [float(np.mean(diffs[k] / np.maximum(diffs[k + 1], 1e-300)) / (rows_dt[k]["dt"] / rows_dt[k + 1]["dt"]))
              for k in small]
    meet = [r for r in rows_dt if max(r["rel"]) <= rel]
    ys = [r["wall_s"] / r["yardstick_s"] if r.get("yardstick_s") else None for r in rows_dt]
    fast = [r for r, y in zip(rows_dt, ys) if y is not None and y <= wall]
    slope = diffs[-1] / rows_dt[-1]["dt"]          # the first-order constant, from the smallest step
    return {"judged": max(agree["ref_error"]) <= rel, "scale": float(np.max(np.abs(ref))),
            "ratios": ratios, "first_order": bool(ratios) and 0.7 < float(np.median(ratios)) < 1.4,
            "limit_ok": max(agree["limit_rel"]) < rel, "slope": slope,
            "need": rel * np.abs(ref) / np.maximum(slope, 1e-300), "yardsticks": dict(zip((r["dt"] for r in rows_dt), ys)),
            "meet": meet[0] if meet else None, "meet_fast": bool(meet) and meet[0] in fast,
            "best_fast": min(fast, key=lambda r: max(r["rel"])) if fast else None,
            "case1_max_diff": max(max(abs(f - g) for f, g in zip(r["fig"], agree1["reference"]))
                                  for r in agree1["rows"]),
            "case1_shrinks": abs(agree1["rows"][-1]["fig"][0]) < abs(agree1["rows"][0]["fig"][0])}


def _peak_v(r) -> float:
    return max(max(r["peak_V"]), max(r["v_end_max"]))


def chatter_summary(lag: list, i_max: float = 30.0, V_max: float = 48.0) -> dict:
    """The command chatter, case 2 on the analytic engine: the static design as first built, the same
    on a lagging plant, the static structure as it stays, and the default law.

    Returns
    -------
    dict
        ``before``, ``same``, ``static``, ``default`` (the :func:`.lab.lag_effect` rows of those keys),
        ``velocity_cause`` (the θ̇ columns feed more of the first design's step than the θ columns),
        ``reduction`` (RMS current step before / static), ``dv_reduction`` (RMS voltage step before /
        default), ``peak_V`` (per ``lag`` row: max |V| over samples and hold ends [V];
        ``static_peak_V``, ``default_peak_V`` those of the two rows), ``limits_kept`` (every run of
        the static structure and of the default law within ``i_max`` [A] and ``V_max`` [V]).
    """
    def pick(key):
        return next(r for r in lag if r["case"] == "case2" and r["key"] == key and r["engine"] == "analytic")

    b2, s2, st, de = pick("before"), pick("same"), pick("static"), pick("default")
    kept = [r for r in lag if r["key"] in ("static", "default")]
    return {"before": b2, "same": s2, "static": st, "default": de,
            "velocity_cause": b2["vel_share_A"][0] > b2["pos_share_A"][0],
            "reduction": b2["step_rms_A"][0] / st["step_rms_A"][0],
            "dv_reduction": b2["dv_rms_V"][0] / de["dv_rms_V"][0], "peak_V": [_peak_v(r) for r in lag],
            "static_peak_V": _peak_v(st), "default_peak_V": _peak_v(de),
            "limits_kept": all(_peak_v(r) <= V_max + 1e-9 and max(r["peak_i"]) <= i_max + 1e-9 for r in kept)}


def cutoff_summary(sweep: list) -> dict:
    """The velocity-filter cutoff sweep: ``best`` (the row of the stiffest design, largest w),
    ``feasible`` (cutoffs [Hz] where σ = 1 count has a design on every case)."""
    return {"best": max(sweep, key=lambda r: r["w"]),
            "feasible": [r["cutoff"] for r in sweep if all(v.startswith("w") for k, v in r["noise"].items()
                                                           if "σ=1" in k)]}


def lag_shift(lag_eig: list) -> float:
    """The largest move of the 4 largest |z| when the current loop's lag enters the ZOH model [-]."""
    return max(max(abs(a - b) for a, b in zip(r["no_lag"], r["lag"])) for e in lag_eig for r in e["rows"])


def findings(data: dict) -> dict:
    """Everything the report's sentences and verdicts are chosen from (no simulation), for the parts
    present in ``data``.

    Returns ``must_show`` (always) and, when their parts were run, ``digital``, ``sensitivity``,
    ``case3``, ``steps``, ``chatter``, ``cutoff``, ``lag_shift`` (the functions above) and
    ``engine_dtheta`` (per analytic lab row of the comparison: max |Δθ| analytic − MuJoCo over the
    run [rad]).
    """
    out = {"must_show": must_show(data)}
    comp = data.get("comparison")
    if comp:
        lab_an = [r for r in comp if r["controller"] == "lab" and r["engine"] == "analytic"]
        out["engine_dtheta"] = [float(np.abs(r["x"][:, POS] - row(comp, r["case"], r["variant"], "lab", "mujoco")
                                             ["x"][:, POS]).max()) for r in lab_an]
        if "digital" in data:
            out["digital"] = digital_summary(data["digital"], comp)
    for key, part, fn in (("sensitivity", "sensitivity", sensitivity_summary), ("case3", "case3", case3_summary),
                          ("chatter", "lag", chatter_summary), ("cutoff", "cutoff", cutoff_summary),
                          ("lag_shift", "lag_eigenvalues", lag_shift)):
        if part in data:
            out[key] = fn(data[part])
    if "agreement" in data and "agreement_case1" in data:
        out["steps"] = step_convergence(data["agreement"], data["agreement_case1"])
    return out
