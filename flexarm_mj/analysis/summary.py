"""The command line's summary, built by functions: the paper-style table, the engine differences,
the case-3 mean speed and the summary JSON of ``python -m flexarm_mj.run``.

Every function takes finished :class:`~flexarm_mj.model.result.SimResult` runs and returns data (dicts,
arrays) or the text lines the CLI prints; none runs physics or writes files.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexarm_mj.model.metrics import mean_link2_speed, metric_window
from flexarm_mj.names import ERROR_NAMES, POS
from flexarm_mj.model.result import SimResult

__all__ = ["angle_difference", "engine_difference", "run_entry", "table_lines",
           "case3_lines", "engine_difference_lines", "build_summary", "summary_units", "loop_settings"]


def summary_units() -> dict:
    """The units of the summary JSON's unsuffixed fields: per error of ``max_error`` (e1, e3, e5, e7
    angles [rad], e2, e4, e6, e8 rates [rad/s]), of ``iae_run`` and ``iae_window`` (∫|e| dt: [rad s]
    and [rad]), of ``params`` (:data:`flexarm_mj.sweep.units.UNITS`), and of a sampled run's
    ``loop`` (:func:`loop_settings`). Fields whose name ends in a unit (``_A``, ``_V``, ``_s``, …)
    carry it there."""
    from flexarm_mj.model.params import ArmParams
    from flexarm_mj.sweep.units import UNITS

    angle = {e: ("rad" if k in POS else "rad/s") for k, e in enumerate(ERROR_NAMES)}
    iae = {e: ("rad s" if k in POS else "rad") for k, e in enumerate(ERROR_NAMES)}
    return {"max_error": angle, "iae_run": iae, "iae_window": iae,
            "params": {k: UNITS[k] for k in ArmParams().as_dict()},
            "loop": {"rate": "Hz", "delay": "samples", "i_max": "A", "V_max": "V", "encoder_counts": "counts/rev",
                     "noise": "counts (σ)", "seed": "-", "velocity_cutoff": "Hz",
                     "drive": {"R": "Ω", "L": "H", "ke": "V s/rad", "i_max": "A", "V_max": "V", "mode": "-",
                               "bandwidth": "Hz", "lag": "-", "current_loop": "-"}}}


def loop_settings(r: SimResult) -> dict | None:
    """A sampled (lab) run's settings, as :func:`summary_units` names them: the loop's rate, its
    computation delay, the drive limits, the encoders (counts, noise σ, seed, velocity cutoff) and
    the drive; None for a continuous run."""
    info = r.info
    if not info.get("digital"):
        return None
    sensors = info.get("sensors") or {}
    return {"rate": info.get("rate"), "delay": int(bool(info.get("delay"))), "i_max": info.get("i_max"),
            "V_max": info.get("V_max"), "encoder_counts": sensors.get("counts"), "noise": sensors.get("noise"),
            "seed": sensors.get("seed"), "velocity_cutoff": sensors.get("velocity_cutoff"),
            "drive": info.get("drive")}


def angle_difference(a: SimResult, b: SimResult) -> np.ndarray:
    """|θ_a − θ_b| of θ1, θ2, θM1, θM2 on ``a``'s time grid (``b`` linearly interpolated).

    Returns
    -------
    ndarray, shape (N, 4)
        Absolute angle differences [rad] at ``a.t`` (exact when both runs share one grid).
    """
    bx = np.column_stack([np.interp(a.t, b.t, b.x[:, k]) for k in POS])
    return np.abs(a.x[:, POS] - bx)


def engine_difference(a: SimResult, m: SimResult, window: tuple[float, float]) -> dict:
    """Difference of two runs of one controller (analytic ``a`` minus MuJoCo ``m``).

    Returns
    -------
    dict
        ``controller``; ``max_abs_dtheta_rad``: list of 4, max |Δθ| of θ1, θ2, θM1, θM2 over the run
        [rad]; ``table_figure_difference``: list of 4, highest errors e1, e3, e5, e7 in ``window``,
        analytic − MuJoCo [rad].
    """
    d = angle_difference(a, m).max(axis=0)
    dm = a.max_error(window)[POS] - m.max_error(window)[POS]
    return {"controller": a.controller, "max_abs_dtheta_rad": list(d), "table_figure_difference": list(dm)}


def run_entry(r: SimResult, window: tuple[float, float], npz: str | None = None) -> dict:
    """One run's summary-JSON entry: highest errors in ``window`` [rad]; the IAE ∫|e| dt over the whole
    run (``iae_run``) and over ``window`` (``iae_window``, the sweep table's ``iae1..8``) [rad s, rad];
    peaks [A, N m] (and [V] for runs that carry voltages, e.g. the lab controller)."""
    entry = {"controller": r.controller, "engine": r.engine, "npz": npz,
             "max_error": dict(zip(ERROR_NAMES, r.max_error(window))),
             "iae_run": dict(zip(ERROR_NAMES, r.iae())),
             "iae_window": dict(zip(ERROR_NAMES, r.iae(window))),
             "peak_current_A": list(r.peak_current()), "peak_torque_Nm": list(r.peak_torque()),
             "wall_s": r.info.get("wall_s")}
    loop = loop_settings(r)
    if loop is not None:
        entry["loop"] = loop
    if getattr(r, "voltage", None) is not None and np.size(r.voltage):
        entry["peak_voltage_V"] = [float(v) if np.isfinite(v) else None for v in r.peak_voltage()]  # NaN: not modelled
    return entry


def _g(v: float, width: int) -> str:
    """``v`` in 3 significant digits, right-aligned (``-1.7e-05``, ``0.0306``, ``33.6``); — for NaN."""
    return f"{'—' if not np.isfinite(v) else f'{v:.3g}':>{width}}"


def table_lines(results: Sequence[SimResult], window: tuple[float, float]) -> list[str]:
    """The paper-style table the CLI prints, in 3 significant digits: e1, e3, e5, e7 in ``window``
    [rad], their IAE over the whole run [rad·s], peak |i| [A] and, for runs with voltages, peak |V|
    [V] per motor (— where not modelled)."""
    peak_v = [r.peak_voltage() if getattr(r, "voltage", None) is not None and np.size(r.voltage)
              else np.full(2, np.nan) for r in results]
    lines = [f"\nhighest error in t ∈ [{window[0]:g}, {window[1]:g}] s (e = x̃ − x) [rad], IAE over the whole run "
             "[rad·s], peaks over the run:",
             f"{'controller':10} {'engine':9} " + " ".join(f"{'e' + str(k + 1):>9}" for k in POS)
             + "  " + " ".join(f"{'IAE e' + str(k + 1):>8}" for k in POS)
             + f"  {'|i1| [A]':>9} {'|i2| [A]':>9}  {'|V1| [V]':>9} {'|V2| [V]':>9}"]
    for r, pv in zip(results, peak_v):
        me, ia, ip = r.max_error(window), r.iae(), r.peak_current()
        lines.append(f"{r.controller:10} {r.engine:9} " + " ".join(_g(me[k], 9) for k in POS) + "  "
                     + " ".join(_g(ia[k], 8) for k in POS) + f"  {_g(ip[0], 9)} {_g(ip[1], 9)}"
                     + f"  {_g(pv[0], 9)} {_g(pv[1], 9)}")
    return lines


def case3_lines(results: Sequence[SimResult], window: tuple[float, float]) -> tuple[list[str], list[float]]:
    """Case 3's note and the mean link-2 speed [rad/s] of each run in ``window``: (lines, speeds)."""
    lines = ["case3: link 2 has no reference (e3, e7 are −θ2, −θM2); mean link-2 speed in the window:"]
    speeds = [mean_link2_speed(r, window) for r in results]
    lines += [f"  {r.controller} {r.engine}: {w2:.4f} rad/s" for r, w2 in zip(results, speeds)]
    return lines, speeds


def engine_difference_lines(diffs: Sequence[dict]) -> list[str]:
    """The CLI's engine-difference block for the dicts of :func:`engine_difference`."""
    lines = ["\nanalytic − MuJoCo: max |Δ| of θ1, θ2, θM1, θM2 over the run and difference of the table figures"]
    for d in diffs:
        lines.append(f"{d['controller']:10} max|Δθ| " + " ".join(f"{v:9.2e}" for v in d["max_abs_dtheta_rad"])
                     + "   Δ figures " + " ".join(f"{v:9.2e}" for v in d["table_figure_difference"]))
    return lines


def build_summary(case: str, name: str, model: str, duration: float, params, results: Sequence[SimResult],
                  npz: Sequence[str] | None = None) -> tuple[dict, list[str]]:
    """The CLI's summary JSON dict and the lines it prints, from finished runs.

    Parameters
    ----------
    case, name, model : str
        Case name, output stem, model name ("corrected" or "printed").
    duration : float
        Simulated time [s]; the metric window is :func:`flexarm_mj.model.metrics.metric_window` of it.
    params : ArmParams
    results : sequence of SimResult
        In the order run (controllers outer, engines inner).
    npz : sequence of str, optional
        The file each run was saved to (same order).

    Returns
    -------
    (dict, list of str)
        Keys ``case, name, model, duration_s, window_s, params, runs, engine_difference, units``
        (:func:`summary_units`; the CLI adds ``files``); a sampled run's entry has ``loop``
        (:func:`loop_settings`); case 3 runs get ``mean_link2_speed_rad_s``. The engine differences are listed when
        every controller ran on both the analytic and the MuJoCo engine.
    """
    window = metric_window(duration)
    npz = list(npz) if npz is not None else [None] * len(results)
    summary = {"case": case, "name": name, "model": model, "duration_s": duration,
               "window_s": list(window), "params": params.as_dict(),
               "runs": [run_entry(r, window, p) for r, p in zip(results, npz)], "engine_difference": [],
               "units": summary_units()}
    lines = table_lines(results, window)
    if case == "case3":
        extra, speeds = case3_lines(results, window)
        lines += extra
        for entry, w2 in zip(summary["runs"], speeds):
            entry["mean_link2_speed_rad_s"] = w2
    controllers = list(dict.fromkeys(r.controller for r in results))
    engines = list(dict.fromkeys(r.engine for r in results))
    if len(engines) == 2:
        pairs = [(next(r for r in results if r.controller == c and r.engine == "analytic"),
                  next(r for r in results if r.controller == c and r.engine == "mujoco")) for c in controllers]
        summary["engine_difference"] = [engine_difference(a, m, window) for a, m in pairs]
        lines += engine_difference_lines(summary["engine_difference"])
    return summary, lines
