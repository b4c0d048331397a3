"""The Sommerfeld report's data: the sweeps, the theory, the maps and the numbers its verdicts are chosen from.

:func:`study` runs everything behind ``renders/sommerfeld.md`` (minutes); :func:`verdict_numbers`,
:func:`power_rows` and :func:`map_summary` derive, without simulating, every number and every
yes/no the report's sentences depend on, so the report text (:mod:`.sommerfeld_text`) only formats
fields. The maps' sweeps run on the sweep package's Dask cluster (:func:`flexarm_mj.sweep.map_tasks`):
each is a voltage ramp whose result is a summary of its binned branches, not a sweep table row.
"""

from __future__ import annotations

import math
import time

import numpy as np

from flexarm_mj.studies import sommerfeld as S
from flexarm_mj.studies import sommerfeld_theory as ST

__all__ = ["WIDTH", "MAP_BS", "MAP_KA", "MAP_M2", "MAP_RATE", "MAP_V", "MAP_RATE_BSKA", "POWER_V", "map_jobs",
           "map_job", "theory_map", "run_maps", "study", "verdict_numbers", "power_rows", "map_summary"]

WIDTH = 0.5            #: voltage bin of the light-damping branches [V]
MAP_BS = (0.25, 0.5, 1.0)     #: transmission damping bs of the (bs, ka) map [N m s/rad]
MAP_KA = (0.02, 0.05, 0.2)    #: link friction ka of the (bs, ka) map [N m s/rad]
MAP_M2 = (0.5, 1.0, 2.0)      #: link-2 mass M2 of the (M2, rate) map [kg]
MAP_RATE = (0.25, 0.5, 1.0)   #: sweep rates of the (M2, rate) map [V/s]
MAP_V = (15.0, 40.0)          #: swept voltages of the map runs, bottom and top [V]
MAP_RATE_BSKA = 0.5           #: sweep rate of the (bs, ka) map [V/s]
#: Voltages [V] whose nearest bins the power table lists.
POWER_V = (15.25, 22.25, 26.25, 29.25, 31.25, 33.25)


def map_jobs() -> list[tuple]:
    """The maps' sweeps as ``(kind, a, b)``: ("bska", bs, ka) over the (bs, ka) grid, then ("m2rate", M2, rate)."""
    return [("bska", bs, ka) for bs in MAP_BS for ka in MAP_KA] + [("m2rate", M2, r) for M2 in MAP_M2
                                                                   for r in MAP_RATE]


def map_job(kind: str, a: float, b: float) -> dict:
    """One map sweep (:func:`.sommerfeld.sweep_summary` at :data:`WIDTH`) and its wall time ``job_wall_s`` [s].

    ``kind`` "bska": ``a`` = bs, ``b`` = ka [N m s/rad] at :data:`MAP_RATE_BSKA`; "m2rate": ``a`` =
    M2 [kg], ``b`` = the rate [V/s]; both between the voltages :data:`MAP_V`.
    """
    if kind == "bska":
        p, m = ST.light_params(bs=a, ka=b), ST.sweep_motor(V_hi=MAP_V[1], V_lo=MAP_V[0], rate=MAP_RATE_BSKA)
    else:
        p, m = ST.light_params(M2=a), ST.sweep_motor(V_hi=MAP_V[1], V_lo=MAP_V[0], rate=b)
    t0 = time.perf_counter()
    out = S.sweep_summary(p, m, WIDTH)
    out["job_wall_s"] = time.perf_counter() - t0
    return out


def theory_map(bs=None, ka=None, V_hi: float = 60.0) -> tuple:
    """The quasi-static bistable width over a (bs, ka) grid: ``(bs (nb,), ka (nk,), width (nb, nk) [V])``.

    The width is that of :func:`.sommerfeld_theory.quasi_static`'s bistable interval plus one 0.25 V step
    (0 where none is predicted); defaults: 8 log-spaced values each over 0.1–3 and 0.01–1 N m s/rad.
    """
    th_bs = np.geomspace(0.1, 3.0, 8) if bs is None else np.asarray(bs, float)
    th_ka = np.geomspace(0.01, 1.0, 8) if ka is None else np.asarray(ka, float)
    m = ST.sweep_motor(V_hi=V_hi)
    V, W = np.arange(0.0, V_hi + 0.01, 0.25), np.linspace(0.5, 70.0, 700)
    theory = np.zeros((th_bs.size, th_ka.size))
    for i, b in enumerate(th_bs):
        for j, k in enumerate(th_ka):
            q = ST.quasi_static(ST.light_params(bs=b, ka=k), m, V=V, W=W, n_theta=8)
            theory[i, j] = 0.0 if q["bistable"] is None else q["bistable"][1] - q["bistable"][0] + 0.25
    return th_bs, th_ka, theory


def run_maps(workers: int = 2, progress=None) -> tuple:
    """The simulated maps (one Dask task per sweep, :func:`flexarm_mj.sweep.map_tasks`) and :func:`theory_map`.

    Returns ``(results, theory)``: ``results`` maps each :func:`map_jobs` key to its
    :func:`map_job` summary, in job order; ``theory`` is :func:`theory_map`'s triple.
    ``progress(k, n, key, summary)`` is called per finished sweep, in job order.
    """
    from flexarm_mj.sweep import map_tasks

    jobs = map_jobs()
    done = None if progress is None else (lambda k, key, out: progress(k, len(jobs), key, out))
    outs = map_tasks(map_job, jobs, workers=workers, on_result=done)
    return dict(zip(jobs, outs)), theory_map()


def study(mujoco: bool = True, maps: bool = True, workers: int = 2, say=print) -> dict:
    """Every computation of the Sommerfeld report.

    Returns
    -------
    dict
        ``light``, ``table1`` (ArmParams), ``motor`` (the 0 → 34 → 0 V profile at 0.34 V/s);
        ``sweep``, ``branches`` (:data:`WIDTH` bins), ``capture`` of the light arm (analytic);
        ``sweep1``, ``branches1`` (1 V bins), ``capture1`` at Table 1 damping; ``resonance``,
        ``quasi``, ``quasi1`` (theory, light and Table 1); ``mujoco_sweep``, ``mujoco``,
        ``mujoco_capture`` (None without ``mujoco``); ``maps`` (:func:`run_maps`, None without
        ``maps``); ``workers``.
    """
    light, table1 = ST.light_params(), ST.table1_params()
    motor = ST.sweep_motor()  # 0 → 34 → 0 V at 0.34 V/s after 5 s at 0 V
    say("light sweep (analytic) ...")
    sw = S.run_sweep(light, motor)
    br = S.bin_branches(sw, WIDTH)
    c = S.capture(br)
    from flexarm_mj.analysis.report import fmt

    say(f"  {sw.result.info['wall_s']:.1f} s wall; capture {fmt(c['interval'])} V")
    say("Table-1 sweep (analytic) ...")
    sw1 = S.run_sweep(table1, motor)
    br1 = S.bin_branches(sw1, 1.0)
    out = {"light": light, "table1": table1, "motor": motor, "sweep": sw, "branches": br, "capture": c,
           "sweep1": sw1, "branches1": br1, "capture1": S.capture(br1), "resonance": ST.resonance(light, motor),
           "quasi": ST.quasi_static(light, motor), "quasi1": ST.quasi_static(table1, motor, V=np.arange(0.0, 34.01, 0.5)),
           "mujoco_sweep": None, "mujoco": None, "mujoco_capture": None, "maps": None, "workers": workers}
    if mujoco:
        say("light sweep (MuJoCo) ...")
        mjs = S.run_sweep(light, motor, engine="mujoco")
        out.update(mujoco_sweep=mjs, mujoco=S.bin_branches(mjs, WIDTH))
        out["mujoco_capture"] = S.capture(out["mujoco"])
        say(f"  {mjs.result.info['wall_s']:.1f} s wall")
    if maps:
        say("maps ...")

        def line(k, n, key, o):
            kind, a, b = key
            say(f"  map {k + 1}/{n} {kind} ({a:g}, {b:g}): capture {fmt(o['capture_V'])} V, "
                f"hysteresis {o['hysteresis_V']:.2f} V ({o['job_wall_s']:.0f} s)")

        out["maps"] = run_maps(workers, progress=line)
    return out


def verdict_numbers(s: dict) -> dict:
    """The numbers behind the verdicts, from :func:`study`'s result.

    Returns
    -------
    dict
        ``t1_friction`` (largest |Ω / friction-only Ω − 1| over Table 1's resolved bins, both
        branches [-]; ``t1_matches``: below 1 %), ``t1_coincide`` (Table 1's branches within 1 % of
        each other), ``capture_ok`` (a light-damping capture ≥ 1 V wide), ``capture_wide`` (its width
        ≥ 1 V), ``peak_inside`` (the link-1 vibration peaks inside it), ``resonance_error``
        (|resonance / stall speed − 1|, NaN without a stall; ``resonance_within``: below 10 %), ``quasi_error`` (largest relative error of the quasi-static stable speed
        against the up branch between 5 V and 2 V below the capture; NaN if no such bin),
        ``mujoco_error`` (largest relative difference MuJoCo − analytic of both branches outside
        ±1 V of the jumps, above 1 V; None without MuJoCo; ``mujoco_within``: below 1 %).
    """
    table1, motor, br, br1, c, c1 = (s[k] for k in ("table1", "motor", "branches", "branches1", "capture",
                                                    "capture1"))
    q, mj, cm = s["quasi"], s["mujoco"], s["mujoco_capture"]
    res_t1 = c1["resolved"]
    t1_fric = max(float(np.max(np.abs(b.speed[res_t1 & np.isfinite(b.speed)]
                                      / ST.friction_only_speed(table1, motor, b.voltage[res_t1 & np.isfinite(b.speed)])
                                      - 1))) for b in (br1.up, br1.down))
    cap_ok = c["interval"] is not None and c["width"] >= 1.0
    peak_in = cap_ok and c["interval"][0] <= c["peak_amplitude_V"] <= c["interval"][1]
    res_err = abs(s["resonance"]["omega_mean"] / c["stall_speed"] - 1) if c["stall_speed"] else math.nan
    below = br.V < (c["interval"][0] - 2.0 if cap_ok else np.inf)
    qs_err = np.nan
    if np.any(below):
        pts = q["points"]
        pred = np.array([pts["speed"][pts["stable"] & np.isclose(pts["V"], v, atol=0.051)].min()
                         if np.any(pts["stable"] & np.isclose(pts["V"], v, atol=0.051)) else np.nan for v in br.V])
        sel = below & (br.V > 5.0) & np.isfinite(pred)
        qs_err = float(np.max(np.abs(pred[sel] / c["up"][sel] - 1)))
    mj_err = None
    if mj is not None:
        win = np.zeros(br.V.size, bool)
        for jv in (c["jump_up_V"], c["jump_down_V"]):
            if jv is not None:
                win |= np.abs(br.V - jv) <= 1.0
        errs = []
        for name in ("up", "down"):
            ok = ~win & np.isfinite(c[name]) & np.isfinite(cm[name]) & (br.V > 1.0)
            errs.append(float(np.max(np.abs(cm[name][ok] / c[name][ok] - 1))))
        mj_err = max(errs)
    return {"t1_friction": t1_fric, "t1_matches": t1_fric < 0.01, "t1_coincide": bool(c1["max_rel_diff"] < 0.01),
            "capture_ok": cap_ok, "capture_wide": c["width"] >= 1.0, "peak_inside": peak_in,
            "resonance_error": res_err, "resonance_within": res_err < 0.1, "quasi_error": qs_err,
            "mujoco_error": mj_err, "mujoco_within": mj_err is not None and mj_err < 0.01}


def power_rows(br, voltages=POWER_V, capture_V: float = 29.25) -> dict:
    """Where the power goes, per branch at the bins nearest ``voltages`` [V].

    Returns ``rows`` (``V`` [V], ``branch``, and the :class:`.sommerfeld.Branch` fields at that bin)
    and, at the bin nearest ``capture_V``: ``V``, ``share_up_pct``, ``share_down_pct`` (transmission
    damping / shaft power [%]), ``current_ratio`` (up / down), ``slower`` (1 − up / down speed [-]).
    """
    rows = []
    names = ("speed", "amplitude", "current", "p_elec", "p_ohm", "p_shaft", "p_friction", "p_damping", "p_motor1")
    for v in voltages:
        k = int(np.argmin(np.abs(br.V - v)))
        for name, b in (("up", br.up), ("down", br.down)):
            rows.append({"V": br.V[k], "branch": name, **{f: getattr(b, f)[k] for f in names}})
    k = int(np.argmin(np.abs(br.V - capture_V)))
    return {"rows": rows, "V": br.V[k], "share_up_pct": 100 * (br.up.p_damping[k] / br.up.p_shaft[k]),
            "share_down_pct": 100 * br.down.p_damping[k] / br.down.p_shaft[k],
            "current_ratio": br.up.current[k] / br.down.current[k], "slower": 1 - br.up.speed[k] / br.down.speed[k]}


def map_summary(res_map: dict) -> dict:
    """The maps' extremes: ``zero_bs`` (bs values [N m s/rad] with a cell without capture, sorted),
    ``widest_bska`` / ``widest_m2rate`` / ``narrowest_m2rate`` as ``(key, hysteresis [V])`` (the
    first such key in job order on a tie)."""
    hb = {k: v["hysteresis_V"] for k, v in res_map.items() if k[0] == "bska"}
    hm = {k: v["hysteresis_V"] for k, v in res_map.items() if k[0] == "m2rate"}
    wb, wm, nm = max(hb, key=hb.get), max(hm, key=hm.get), min(hm, key=hm.get)
    return {"zero_bs": sorted({k[1] for k, v in hb.items() if v == 0.0}), "widest_bska": (wb, hb[wb]),
            "widest_m2rate": (wm, hm[wm]), "narrowest_m2rate": (nm, hm[nm])}
