"""The lab arm's analyses as data (issue 10): paper's PD vs lab, sensitivity, MuJoCo step convergence.

Every function returns plain rows (dicts of numbers and strings); ``experiments/lab_report.py``
turns them into ``renders/lab_report.md``.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..api import simulate
from ..cases import CASES
from ..control import make_controller
from ..control.digital import DigitalLoop
from ..control.drive import DriveParams
from ..errors import SimulationError
from ..names import PAPER_GROUPS, POS
from ..params import variant

__all__ = ["window_of", "run_metrics", "comparison", "paper_pd_digital", "sensitivity", "mujoco_convergence",
           "analytic_accuracy", "noise_repeatability", "BOUNDS"]

#: The bounds of issue 10's "Must show" [rad]: case 1 window errors; case 2 (default variant) max errors.
BOUNDS = {"case1": {"e1": 2e-3, "e3": 2e-3}, "case2": {"e1": 2e-3, "e3": 5e-3}}


def _params(case: str, var: str | None):
    return variant(var) if var else CASES[case].default_params()


def window_of(r) -> tuple[float, float]:
    """The paper's [15, 20] s for a 20 s run; the last quarter of a shorter or longer run."""
    T = float(r.t[-1])
    return (15.0, 20.0) if abs(T - 20.0) < 1e-9 else (0.75 * T, T)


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
                row["x"] = r.x
                row["load"] = os.getloadavg()[0]          # the machine is shared: wall times need it
                rows.append(row)
                if progress:
                    progress(f"  {case} {var or ''} {ctrl} {eng}: {time.perf_counter() - t0:.1f} s")
    return rows


def paper_pd_digital(groups=PAPER_GROUPS, rate: float = 1000.0, duration: float = 20.0, engine="analytic"):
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
        rows.append(row)
        if progress:
            progress(f"  sensitivity {what} = {value}: {time.perf_counter() - t0:.1f} s")
    return rows


def mujoco_convergence(dts=(1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5), duration: float = 20.0, substeps_ref: int = 4):
    """MuJoCo ``mj_step`` (implicitfast) at physics steps ``dts`` against the analytic engine.

    Case 2 (default variant), lab controller, ideal sensors. The reference is the analytic engine
    with ``substeps_ref`` ROS2 steps per sample. Rows: dt, max |Δθ| over the run (θ1, θ2, θM1, θM2),
    the relative difference of the [15, 20] figures e1, e3, the wall time.
    """
    ref = simulate("case2", "lab", duration=duration, encoder_counts=None, substeps=substeps_ref)
    me_ref = ref.max_error(window_of(ref))[POS]
    rows = []
    for dt in dts:
        r = simulate("case2", "lab", engine="mujoco", duration=duration, encoder_counts=None, dt=dt)
        d = np.abs(r.x[:, POS] - ref.x[:, POS]).max(axis=0)
        me = r.max_error(window_of(r))[POS]
        rows.append({"dt": dt, "max_dtheta": d.tolist(), "rel_window": (np.abs(me - me_ref) / np.abs(me_ref)).tolist(),
                     "window_e": me.tolist(), "wall_s": r.info["wall_s"], "steps_per_sample": round(1e-3 / dt),
                     "load": os.getloadavg()[0]})
    return {"reference": {"e_window": me_ref.tolist(), "wall_s": ref.info["wall_s"]}, "rows": rows}


def analytic_accuracy(duration: float = 5.0):
    """The analytic engine's between-sample schemes on case 2 (lab, ideal sensors) against ``expo``
    with 4 substeps (exact for the linear part; ≈2e-9 rad from scipy Radau at rtol 1e-9, see
    :func:`flexarm_mj.engines.analytic.run_sampled`)."""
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
