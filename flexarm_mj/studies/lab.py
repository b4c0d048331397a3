"""The lab arm's analyses as data: paper's PD vs lab, case 3, sensitivity, the MuJoCo step's
figures against an accurate analytic reference, the current-loop lag.

Every function returns plain rows (dicts of numbers and strings); ``experiments/lab_report.py``
turns them into ``renders/lab_report.md``.
"""

from __future__ import annotations

import os
import time

import numpy as np

from flexarm_mj.api import simulate
from flexarm_mj.model.cases import CASES
from flexarm_mj.control import make_controller
from flexarm_mj.control.digital import DigitalLoop
from flexarm_mj.control.registry import LAB_RATE
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.errors import ParameterError, SimulationError
from flexarm_mj.names import PAPER_GROUPS, POS
from flexarm_mj.model.metrics import metric_window
from flexarm_mj.model.params import variant

__all__ = ["window_of", "run_metrics", "comparison", "paper_pd_digital", "sensitivity",
           "analytic_accuracy", "noise_repeatability", "figure_agreement", "lag_effect", "lag_eigenvalues",
           "chatter", "cutoff_sweep", "LAG_SETTINGS", "design_settings", "lab_speed",
           "case3_comparison", "BOUNDS"]

#: The lab arm's required accuracy [rad]: case 1 window errors; case 2 (default variant) max errors.
BOUNDS = {"case1": {"e1": 2e-3, "e3": 2e-3}, "case2": {"e1": 2e-3, "e3": 5e-3}}


def _params(case: str, var: str | None):
    return variant(var) if var else CASES[case].default_params()


def window_of(r) -> tuple[float, float]:
    """The paper's [15, 20] s for a 20 s run; the last quarter of a shorter or longer run."""
    return metric_window(float(r.t[-1]))


def run_metrics(r, window=None, drive: DriveParams | None = None) -> dict:
    """Figures of one run: max errors in ``window`` (signed) and over the run after t = 0, IAE,
    peak |i| [A], peak |V| [V] and electrical energy ∫V·i dt [J] per motor.

    A run without voltages (a continuous paper controller) gets V = R i + ke θ̇M of ``drive``
    (default :class:`DriveParams`): the voltage such a drive would need.
    """
    drive = drive or DriveParams()
    window = window or window_of(r)
    V = r.voltage if r.voltage is not None else drive.voltage(r.current, r.x[:, [5, 7]])
    me = r.max_error(window)
    return {"e_window": me[POS].tolist(), "e_max": np.abs(r.error[:, POS]).max(axis=0).tolist(),
            "iae": r.iae()[POS].tolist(), "peak_i": r.peak_current().tolist(),
            "peak_V": np.abs(V).max(axis=0).tolist(),
            "energy_J": np.trapezoid(V * r.current, r.t, axis=0).tolist(), "wall_s": r.info.get("wall_s")}


def comparison(groups=PAPER_GROUPS, engines=("analytic", "mujoco"), duration: float = 20.0, progress=print):
    """The paper's PD (continuous, unlimited) against the lab controller for every case/variant and engine."""
    rows = []
    for case, var in groups:
        p = _params(case, var)
        for ctrl in ("pd", "lab"):
            for eng in engines:
                t0 = time.perf_counter()
                r = simulate(case, ctrl, engine=eng, params=p, duration=duration)
                row = {"case": case, "variant": var or "Table 1", "controller": ctrl, "engine": eng,
                       **run_metrics(r)}
                if ctrl == "lab":
                    row["design"] = r.info["design"]
                    row["v_end_max"] = r.info["v_end_max"]
                    row["structure"], row["delay"] = r.info["structure"], r.info["delay"]
                row["x"] = r.x
                row["load"] = os.getloadavg()[0]          # the machine is shared: wall times need it
                rows.append(row)
                if progress:
                    progress(f"  {case} {var or ''} {ctrl} {eng}: {time.perf_counter() - t0:.1f} s")
    return rows


def design_settings(case: str = "case2", structures=("integral", "static")) -> dict:
    """What the lab law of ``case`` is, per structure, read off the law ``make_controller`` builds with the
    defaults (a design, no simulation): ``{"default": the structure the registry picks when none is
    given, "start_time": the smooth start [s], "laws": {structure: settings}}``.

    ``settings``: the law's ``setup()`` (``structure``, ``delay``, ``rate``, ``sensors``, ``drive``,
    ``design``: the design's summary) and, for "integral", ``targets`` (the search's
    :data:`~flexarm_mj.control.targets.LAB_TARGETS` as a dict), ``box`` (parameter names),
    ``box_fraction``, ``harmonics`` (the internal model's angular frequencies [rad/s]; empty without
    a periodic reference) and ``n_states`` (the controller's states); for "static" ``check_poses``
    and ``mismatch`` (the parameters whose ±10 % the design is checked on).
    """
    from dataclasses import asdict

    from flexarm_mj.control.lab import CHECK_POSES, MISMATCH
    from flexarm_mj.control.lab_observer import BOX, BOX_FRACTION, harmonics_of
    from flexarm_mj.control.registry import REGISTRY
    from flexarm_mj.control.targets import LAB_TARGETS

    c = CASES[case]
    default = make_controller("lab", c.default_params(), reference=c.reference).structure
    out = {}
    for structure in structures:
        law = make_controller("lab", c.default_params(), reference=c.reference, structure=structure)
        s = dict(law.setup())
        if structure == "integral":
            s.update(targets=asdict(LAB_TARGETS), box=list(BOX), box_fraction=BOX_FRACTION,
                     harmonics=list(harmonics_of(c.reference)), n_states=law.lab_design.controller.n_states)
        else:
            s.update(check_poses=[list(p) for p in CHECK_POSES], mismatch=list(MISMATCH))
        out[structure] = s
    return {"case": case, "default": default, "start_time": REGISTRY["lab"].options["start_time"].default, "laws": out}


def lab_speed(case: str = "case2", engines=("analytic", "mujoco"), duration: float = 20.0, repeat: int = 2,
              yardstick=None) -> list:
    """The wall time of a ``duration`` s lab run of ``case`` (defaults, compiled loops) per engine in
    yardsticks: best of ``repeat`` runs after one warm-up run (the design and the loop's build
    paid there), divided by the mean of ``yardstick()`` [s] measured just before and just after.

    Returns rows ``engine``, ``duration`` [s], ``wall_s`` (best) [s], ``yardstick_s`` [s], ``yardsticks`` (their ratio),
    ``load`` (1-minute load average before, after).
    """
    if yardstick is None:
        raise ParameterError("lab_speed needs yardstick (a callable returning the yardstick's time [s])")
    rows = []
    for eng in engines:
        simulate(case, "lab", engine=eng, duration=duration)          # warm-up: design, build
        load0, y0 = os.getloadavg()[0], yardstick()
        best = min(simulate(case, "lab", engine=eng, duration=duration).info["wall_s"] for _ in range(repeat))
        y1, load1 = yardstick(), os.getloadavg()[0]
        y = 0.5 * (y0 + y1)
        rows.append({"engine": eng, "duration": duration, "wall_s": best, "yardstick_s": y, "yardsticks": best / y,
                     "load": (load0, load1)})
    return rows


def paper_pd_digital(groups=PAPER_GROUPS, rate: float = LAB_RATE, duration: float = 20.0, engine="analytic"):
    """The paper's PD (Eq. 18-style LQR gains) inside the 1 kHz loop with the lab drives and encoders.

    Returns rows with ``"outcome"``: "diverged" (with the time) or "ran" and its figures.
    """
    rows = []
    for case, var in groups:
        p = _params(case, var)
        loop = DigitalLoop(make_controller("pd", p), CASES[case].reference, rate=rate)
        try:
            r = simulate(case, loop, engine=engine, params=p, duration=duration)
        except SimulationError as exc:
            msg = str(exc)
            t_fail = float(msg.split("at t = ")[1].split(" s")[0]) if "at t = " in msg else float("nan")
            rows.append({"case": case, "variant": var or "Table 1", "outcome": "diverged", "t_fail": t_fail})
            continue
        at_limit = float(np.mean(np.any(np.abs(r.current) >= 0.999 * loop.drive.i_max, axis=1)))
        rows.append({"case": case, "variant": var or "Table 1", "outcome": "ran", "at_limit": at_limit,
                     **run_metrics(r)})
    return rows


def sensitivity(engine: str = "mujoco", duration: float = 20.0, rates=(250.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0),
                counts=(2 ** 12, 2 ** 14, 2 ** 16, 2 ** 18, 2 ** 20, None), noises=(0.5, 1.0, 2.0),
                mismatch=(("M2", 0.9), ("M2", 1.1), ("ks", 0.9), ("ks", 1.1), ("bs", 0.9), ("bs", 1.1)),
                seed: int = 1, progress=print):
    """Case 2 (L2 = 0.05, M2 = 1) with the lab controller, one setting changed at a time.

    Mismatch: the controller is designed on the nominal parameters (``design_params``) and the
    plant has one parameter scaled. A setting whose design is infeasible is a row with ``"error"``.
    """
    nominal = CASES["case2"].default_params()
    settings = [("rate [Hz]", v, {"rate": v}) for v in rates]
    settings += [("encoder [counts/rev]", "ideal" if v is None else v, {"encoder_counts": v}) for v in counts]
    settings += [("noise [counts σ]", v, {"noise": v, "seed": seed}) for v in noises]
    settings += [(f"plant {n} × design", f, {"plant": (n, f)}) for n, f in mismatch]
    rows = []
    for what, value, opts in settings:
        opts = dict(opts)
        p = nominal
        if "plant" in opts:
            n, f = opts.pop("plant")
            p = nominal.replace(**{n: f * getattr(nominal, n)})
            opts["design_params"] = nominal
        t0 = time.perf_counter()
        row = {"what": what, "value": value}
        try:
            r = simulate("case2", "lab", engine=engine, params=p, duration=duration, **opts)
        except Exception as exc:     # a design error is a result of the sweep, reported in the row
            row["error"] = f"{type(exc).__name__}: {exc}"
        else:
            row.update(run_metrics(r))
            row["w"] = r.info["design"]["w"]
            row["limited_by"] = r.info["design"]["limited_by"]
            row["design"] = r.info["design"]
        rows.append(row)
        if progress:
            progress(f"  sensitivity {what} = {value}: {time.perf_counter() - t0:.1f} s")
    return rows


def analytic_accuracy(duration: float = 5.0):
    """The analytic engine's between-sample schemes on case 2 (lab, ideal sensors) against ``expo``
    with 4 substeps (exact for the linear part; ≈2e-9 rad from scipy Radau at rtol 1e-9, see
    :class:`flexarm_mj.engines.sampled.SampledStepper`)."""
    ref = simulate("case2", "lab", duration=duration, encoder_counts=None, scheme="expo", substeps=4)
    rows = []
    for scheme, sub in (("ros2", 1), ("ros2", 2), ("ros2", 4), ("expo", 1)):
        r = simulate("case2", "lab", duration=duration, encoder_counts=None, scheme=scheme, substeps=sub)
        rows.append({"scheme": scheme, "substeps": sub, "max_dtheta": float(np.abs(r.x[:, POS] - ref.x[:, POS]).max()),
                     "wall_s": r.info["wall_s"]})
    return {"reference_wall_s": ref.info["wall_s"], "rows": rows}


def noise_repeatability(noise: float = 1.0, seed: int = 42, duration: float = 20.0, engine: str = "mujoco"):
    """Two runs with the same seed (bit-identical?) and one with another seed."""
    a, b, c = (simulate("case2", "lab", engine=engine, duration=duration, noise=noise, seed=s)
               for s in (seed, seed, seed + 1))
    return {"noise": noise, "seed": seed, "identical": bool(np.array_equal(a.x, b.x) and np.array_equal(a.measured, b.measured)
                                                          and np.array_equal(a.current, b.current)),
            "other_seed_differs": bool(not np.array_equal(a.measured, c.measured)),
            "e_window": run_metrics(a)["e_window"], "e_window_other_seed": run_metrics(c)["e_window"]}


def figure_agreement(case: str = "case2", dts=(1e-3, 5e-4, 2.5e-4, 1.25e-4, 1e-4, 5e-5, 2.5e-5, 1e-5),
                     duration: float = 20.0, substeps=(8, 16), yardstick=None):
    """The [15, 20] figures e1, e3 of MuJoCo ``mj_step`` at physics steps ``dts`` against an accurate
    analytic reference (ideal sensors, lab, the case's default parameters).

    Reference: the analytic engine with ROS2 at ``substeps`` (n, 2n) steps per sample and the
    Jacobian refreshed every sample, Richardson-extrapolated for its second order:
    F = F_2n + (F_2n − F_n)/3; ``ref_error`` is |F − F_2n|/|F| (its own remaining error). For MuJoCo
    (first order) the two smallest steps give the extrapolated limit F_mj = F_a + (F_a − F_b)·a/(b − a)
    (a < b): if the difference were MuJoCo's step error, F_mj ≈ F; a true model difference would
    stay in F_mj − F. ``yardstick`` (a callable returning the yardstick's time [s], or None) is
    measured before and after the MuJoCo rows: each row's ``yardstick_s`` is their mean (None without).
    """
    P = [0, 2]
    n, n2 = substeps
    rn, r2 = (simulate(case, "lab", duration=duration, encoder_counts=None, substeps=k, jac_every=1)
              for k in (n, n2))
    fn, f2 = (r.max_error(window_of(r))[P] for r in (rn, r2))
    ref = f2 + (f2 - fn) / 3.0
    rows = []
    y0 = yardstick() if yardstick else None
    for dt in dts:
        r = simulate(case, "lab", engine="mujoco", duration=duration, encoder_counts=None, dt=dt)
        f = r.max_error(window_of(r))[P]
        rows.append({"dt": dt, "fig": f.tolist(), "rel": (np.abs(f - ref) / np.abs(ref)).tolist(),
                     "max_dtheta": float(np.abs(r.x[:, POS] - r2.x[:, POS]).max()), "wall_s": r.info["wall_s"],
                     "load": os.getloadavg()[0], "steps_per_sample": round(1e-3 / dt)})
    y = 0.5 * (y0 + yardstick()) if yardstick else None
    for row in rows:
        row["yardstick_s"] = y
    a, b = sorted(rows, key=lambda r: r["dt"])[:2]
    fa, fb = np.array(a["fig"]), np.array(b["fig"])
    mj_limit = fa + (fa - fb) * a["dt"] / (b["dt"] - a["dt"])
    return {"case": case, "reference": ref.tolist(), "ref_error": (np.abs(ref - f2) / np.abs(ref)).tolist(),
            "ref_wall_s": [rn.info["wall_s"], r2.info["wall_s"]], "substeps": list(substeps), "rows": rows,
            "mujoco_limit": mj_limit.tolist(), "limit_rel": (np.abs(mj_limit - ref) / np.abs(ref)).tolist()}


def lag_eigenvalues(case: str = "case2", bandwidth: float = 2000.0):
    """The default lab design's sampled loop (encoders) with and without a first-order current loop
    of ``bandwidth`` [Hz] in the ZOH model: the largest |z| at the design pose and θ2 = 0, π.

    The lagged model has the actual currents as 2 more states, ZOH of the augmented continuous
    model (input: the commanded current); K is the design's, unchanged.
    """
    import math

    from scipy.linalg import expm

    from flexarm_mj.model import dynamics
    from flexarm_mj.control.digital import loop_matrix
    from flexarm_mj.control.design import linearize

    c = CASES[case]
    p = c.default_params()
    law = make_controller("lab", p, reference=c.reference, start_pose=tuple(c.x0[0::2]), structure="static")
    K, h, s = law.lab_design.K, law.period, law.sensors
    wc = 2 * math.pi * bandwidth
    rows = []
    for pose in ((math.pi / 3, math.pi / 2), (math.pi / 3, 0.0), (math.pi / 3, math.pi)):
        x, u = dynamics.static_state(*pose, p)
        A, B = linearize(p, x, u)
        M = np.zeros((10, 10))
        M[:8, :8], M[:8, 8:] = A * h, B * h
        E = expm(M)
        Ac = np.zeros((12, 12))
        Ac[:8, :8], Ac[:8, 8:10] = A * h, B * h
        Ac[8:10, 8:10], Ac[8:10, 10:] = -wc * h * np.eye(2), wc * h * np.eye(2)
        E2 = expm(Ac)
        z0 = np.sort(np.abs(np.linalg.eigvals(loop_matrix(E[:8, :8], E[:8, 8:], K, s, h))))[::-1]
        z1 = np.sort(np.abs(np.linalg.eigvals(loop_matrix(E2[:10, :10], E2[:10, 10:], np.hstack([K, np.zeros((2, 2))]),
                                                          s, h))))[::-1]
        rows.append({"pose": pose, "no_lag": z0[:4].tolist(), "lag": z1[:4].tolist()})
    return {"case": case, "structure": "static", "w": law.lab_design.w, "rows": rows}


#: The settings of :func:`lag_effect`: (key, structure, design's current loop, plant's current loop,
#: velocity filter [Hz]; None: the sensors' default). The report's labels are made from these fields.
#: "before": the static design as first built (an ideal current loop, 300 Hz); "same": that design on
#: a plant with the current loop; "lag300": the lag-aware static design at 300 Hz; "static": the
#: static structure as it stays selectable; "ideal": the static design for an ideal current loop;
#: "default": the default law (``structure=None``: the registry's default), on cases 1 and 2.
LAG_SETTINGS = (("before", "static", False, False, 300.0),
                ("same", "static", False, True, 300.0),
                ("lag300", "static", True, True, 300.0),
                ("static", "static", True, True, None),
                ("ideal", "static", False, False, None),
                ("default", None, True, True, None))


def chatter(r, K, window=None) -> dict:
    """The per-sample command step of a run in ``window`` (default :func:`window_of`) [A], per motor:
    RMS and max of Δi, the RMS sample-to-sample step of the applied voltage ``dv_rms_V`` [V] (the
    loop target's measure, ``LAB_TARGETS.chatter_rms_volts``), and the RMS step the encoder error
    alone feeds through the state-feedback gain K's velocity and position columns (−K_v Δη_v,
    −K_p Δη_p; η = measured − true state; None when ``K`` is None: a law with no gain on x̂'s rates).
    Over the whole run: ``v_needed``, the largest R i + L ωc Δi + ke ω a 2 kHz current loop through
    2 mH needs for these steps [V], and ``at_V_limit``, the fraction of outputs with a motor at ±V_max."""
    w = window or window_of(r)
    m = (r.t >= w[0]) & (r.t < w[1])
    di = np.diff(r.current[m], axis=0)

    def rms(a):
        return np.sqrt((a ** 2).mean(axis=0)).tolist()

    vel = pos = None
    if K is not None:
        eta = (r.measured - r.x)[m]
        vel = rms(np.diff(eta[:, 1::2] @ K[:, 1::2].T, axis=0))
        pos = rms(np.diff(eta[:, 0::2] @ K[:, 0::2].T, axis=0))

    d = DriveParams()
    i, om = r.current, r.x[:, [5, 7]]          # a 2 kHz loop settles within the sample (80 µs ≪ 1 ms)
    # the terminal voltage R i + L di/dt + ke ω with each sample's step Δi taken at the loop's rate ωc Δi
    need = d.terminal_voltage(i[1:], om[1:], 2.0 * np.pi * d.bandwidth * np.diff(i, axis=0))
    return {"step_rms_A": rms(di), "max_step_A": np.abs(di).max(axis=0).tolist(), "vel_share_A": vel,
            "pos_share_A": pos, "dv_rms_V": rms(np.diff(r.voltage[m], axis=0)), "v_needed": np.abs(need).max(axis=0).tolist(),
            "at_V_limit": float(np.mean(np.abs(r.voltage).max(axis=1) >= 0.999 * d.V_max))}


def lag_effect(cases=("case1", "case2", "case3"), duration: float = 20.0, engines=("analytic", "mujoco"),
               settings=LAG_SETTINGS):
    """The command chatter and the current loop (2 kHz first-order lag, L = 2 mH), default encoders.

    Per case and engine, the :data:`LAG_SETTINGS`: the static design as first built (for an ideal
    current loop, 300 Hz velocity filter), alone and on a plant that simulates the current loop (whose
    drive cuts the steps its bridge cannot drive: it saturates at V_max); the lag-aware static design
    (its voltage budget holds L ωc × the sensors' per-sample current step) at 300 Hz and at the default
    cutoff; the static design for an ideal current loop; the default law (cases 1 and 2: case 3's lab
    law is static only). Figures, peaks (V incl. L di/dt), :func:`chatter`.

    Each row: ``key``, ``structure`` (the law's), ``delay``, ``design_lag``, ``plant_lag``, ``cutoff``
    (the sensors' velocity filter [Hz]), ``w``, ``limited_by``, ``design`` (the design's summary) and
    the figures.
    """
    rows = []
    for case in cases:
        c = CASES[case]
        p = c.default_params()
        for key, structure, design_lag, plant_lag, fc in settings:
            if structure is None and case == "case3":
                continue
            for eng in engines:
                law = make_controller("lab", p, reference=c.reference, start_pose=tuple(c.x0[0::2]), structure=structure,
                                      drive=DriveParams(lag=design_lag), velocity_cutoff=fc)
                if plant_lag != design_lag:
                    d = DriveParams(lag=plant_lag)
                    law.drive = d if case != "case3" else type(law.drive)(d, law.drive.motor)
                r = simulate(case, law, engine=eng, params=p, duration=duration)
                g = law.lab_design
                static = r.info.get("structure", "static") == "static"
                row = {"case": case, "key": key, "structure": r.info.get("structure", "static"), "delay": law.delay,
                       "design_lag": design_lag, "plant_lag": plant_lag, "cutoff": law.sensors.velocity_cutoff,
                       "engine": eng, "w": g.w, "limited_by": g.limited_by, "design": g.summary(),
                       **run_metrics(r), **chatter(r, g.K if static else None),
                       "v_end_max": r.info["v_end_max"], "margins": g.margins()}
                if case == "case3":
                    row.update(case3_figures(r))
                if case == "case2" and eng == "mujoco":       # for the report's figure: 0.1 s of the window
                    m = (r.t >= 0.75 * duration) & (r.t <= 0.75 * duration + 0.1)
                    row["series"] = {"t": r.t[m], "i": r.current[m], "V": r.voltage[m], "x": r.x[m]}
                rows.append(row)
    return rows


def cutoff_sweep(case: str = "case2", cutoffs=(300.0, 100.0, 50.0, 20.0, 10.0, 5.0), noises=(1.0, 2.0),
                 duration: float = 20.0, engine: str = "analytic"):
    """The velocity filter's cutoff [Hz] chosen by numbers: per cutoff, the default (lag-aware) design's w,
    a noiseless run's chatter, peak V and errors, and whether σ = ``noises`` counts are feasible on
    cases 1 and 2 (the w found, or the limit it would need)."""
    from flexarm_mj.errors import ParameterError

    rows = []
    for fc in cutoffs:
        c = CASES[case]
        p = c.default_params()
        law = make_controller("lab", p, reference=c.reference, start_pose=tuple(c.x0[0::2]), velocity_cutoff=fc,
                              structure="static")
        r = simulate(case, law, engine=engine, params=p, duration=duration)
        row = {"cutoff": fc, "w": law.lab_design.w, "limited_by": law.lab_design.limited_by, **run_metrics(r),
               **chatter(r, law.lab_design.K), "v_end_max": r.info["v_end_max"], "noise": {}}
        for other in ("case1", "case2"):
            co = CASES[other]
            for nz in noises:
                try:
                    d = make_controller("lab", co.default_params(), reference=co.reference, velocity_cutoff=fc,
                                        structure="static",
                                        noise=nz).lab_design
                    row["noise"][f"{other} σ={nz:g}"] = f"w = {d.w:.3g}"
                except ParameterError as exc:
                    need = str(exc).split("so ")[1].split(" with")[0] if "so " in str(exc) else str(exc)
                    row["noise"][f"{other} σ={nz:g}"] = f"infeasible ({need})"
        rows.append(row)
    return rows


def case3_figures(r) -> dict:
    """Case-3 figures of a run: link-1 vibration in the window (max |e1|, peak-to-peak θ1 [rad]) and the
    mean rotor and link-2 speeds there [rad/s]."""
    w = window_of(r)
    m = (r.t >= w[0]) & (r.t <= w[1])
    th1 = r.x[m, 0]
    return {"e1_window": float(np.abs(r.error[m, 0]).max()), "theta1_pp": float(th1.max() - th1.min()),
            "rotor_speed": float(r.x[m, 7].mean()), "link2_speed": float(r.x[m, 3].mean())}


def case3_comparison(engines=("analytic", "mujoco"), duration: float = 20.0, params=None, motor=None,
                     lab_options=None):
    """Case 3: the paper's case-3 controller (``voltage``: continuous, unlimited link-1 LQR) against the
    lab (1 kHz, encoders, 30 A / 48 V on motor 1), motor 2 on the same voltage source, both engines.

    ``params``, ``motor`` (DCMotorParams) and ``lab_options`` (e.g. ``{"i_max": 40.0}``) change the
    setting; a lab design that cannot be built is a row with ``"error"``.
    """
    from flexarm_mj.hardware.motor import DCMotorParams
    from flexarm_mj.errors import ParameterError

    motor = motor or DCMotorParams()
    rows = []
    for ctrl in ("voltage", "lab"):
        for eng in engines:
            opts = {"motor": motor, **((lab_options or {}) if ctrl == "lab" else {})}
            try:
                r = simulate("case3", ctrl, engine=eng, duration=duration, params=params, **opts)
            except ParameterError as exc:
                rows.append({"controller": ctrl, "engine": eng, "error": str(exc)})
                continue
            row = {"controller": ctrl, "engine": eng, **run_metrics(r), **case3_figures(r),
                   "voltage_recorded": r.voltage is not None, "load": os.getloadavg()[0]}
            if ctrl == "lab":
                row["design"] = r.info["design"]
                row["v_end_max"] = r.info["v_end_max"]
            else:       # motor 2 is on its source (V ≤ V(t)); motor 1's is what a drive would need
                row["peak_V"][1] = float(np.abs(motor.voltages(r.t)).max())
            rows.append(row)
    return rows
