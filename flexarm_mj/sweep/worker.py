"""What a sweep's Dask workers run: one point (:func:`run_point`), a task of points
(:func:`run_batch`, the function the runner submits) and the start-up probe that sizes the tasks
(:func:`warm_up`). Each point is a plain ``simulate`` call from its settings
(:func:`flexarm_mj.sweep.keys.point_settings`), turned into a table row.
"""

from __future__ import annotations

import time


from flexarm_mj.sweep.keys import METRICS, point_key

__all__ = ["run_point", "run_batch", "warm_up"]


def run_point(settings: dict, npz_dir: str | None = None) -> dict:
    """Run one point; return its metrics, ``status`` and ``message`` (never raises for a bad run).

    ``status`` is ``"ok"``, ``"unstable"`` (SimulationError: the run diverged or the solver failed)
    or ``"error"`` (any other exception, e.g. a drawn parameter out of its range; message kept).
    Metrics of a failed point are NaN; ``wall_s`` [s] is always the time spent (the run and its
    metrics). The run is a plain :func:`flexarm_mj.simulate` call: on the analytic engine its
    default path (CVODES on the compiled closed loop), the fastest per core (``docs/sweeps.md``).
    """
    from flexarm_mj.model import metrics
    from flexarm_mj import simulate
    from flexarm_mj.hardware import DCMotorParams
    from flexarm_mj.errors import SimulationError
    from flexarm_mj.model.params import ArmParams

    row = {m: float("nan") for m in METRICS}
    t0 = time.perf_counter()
    try:
        opts = _integers(settings["controller"], settings["controller_options"]) | dict(settings["engine_options"])
        if settings["motor"] is not None:
            opts["motor"] = DCMotorParams(**settings["motor"])
        if settings.get("design") is not None:      # the spec's design parameters (docs/sweeps.md)
            opts["design_params"] = ArmParams(**settings["design"])
        r = simulate(settings["case"], settings["controller"], settings["engine"],
                     params=ArmParams(**settings["arm"]), duration=settings["duration"], model=settings["model"],
                     **opts)
        # SimResult.max_error and .iae on the window's samples only: the same arithmetic on the
        # same numbers (bit for bit), without forming the error over the whole run twice
        m = metrics.window_mask(r.t, tuple(settings["window"]))
        t_w, e_w = r.t[m], r.x_ref[m] - r.x[m]
        row.update(zip(METRICS[:8], map(float, metrics.max_error(t_w, e_w, None))))
        row.update(zip(METRICS[8:16], map(float, metrics.iae(t_w, e_w, None))))
        row.update(zip(("peak_i1", "peak_i2"), map(float, r.peak_current())))
        row.update(_drive_columns(r))
        if npz_dir is not None and settings.get("npz"):
            from pathlib import Path

            r.save(Path(npz_dir) / f"{point_key(settings)}.npz")
        row["status"], row["message"] = "ok", ""
    except SimulationError as exc:
        row["status"], row["message"] = "unstable", str(exc).splitlines()[0] if str(exc) else "unstable"
    except Exception as exc:  # noqa: BLE001 - a failing point is a row, never a crashed sweep
        row["status"], row["message"] = "error", f"{type(exc).__name__}: {exc}".splitlines()[0]
    row["wall_s"] = time.perf_counter() - t0
    return row


def _drive_columns(r) -> dict:
    """peak |V| per motor [V] and the run's drive limits i_max [A], V_max [V] per motor (from
    ``SimResult.info``, where a sampled run records its drive; NaN where the run has none)."""
    import numpy as np

    nan2 = (float("nan"), float("nan"))
    peak_v = r.peak_voltage()
    out = dict(zip(("peak_V1", "peak_V2"), nan2 if peak_v is None else map(float, peak_v)))
    for name in ("i_max", "V_max"):
        lim = r.info.get(name)
        vals = nan2 if lim is None else np.broadcast_to(np.asarray(lim, float), (2,))
        out.update({f"{name}1": float(vals[0]), f"{name}2": float(vals[1])})
    return out


def _integers(controller: str, options: dict) -> dict:
    """The controller options with an integer default (e.g. the ``lab`` noise ``seed``) back as
    integers: the settings hold every number as a float (so that 400 and 400.0 are one key). The
    defaults are the options' declarations (:attr:`flexarm_mj.control.Entry.options`)."""
    from flexarm_mj.control import REGISTRY

    out = dict(options)
    entry = REGISTRY.get(controller)
    if entry is None:
        return out
    for k, v in out.items():
        d = entry.options[k].default if k in entry.options else None
        if isinstance(d, int) and not isinstance(d, bool) and isinstance(v, float) and v.is_integer():
            out[k] = int(v)
    return out


def run_batch(items: list, npz_dir: str | None = None) -> dict:
    """Run several points in one Dask task: ``items`` = [(key, settings), …].

    Returns
    -------
    dict
        ``rows`` ([row with ``key``, …], in the order of ``items``); the task's timing on its
        worker: ``start``, ``end`` (``time.time()`` [s], to line up with the driver's clock on one
        machine), ``compute_s`` (Σ of the points' ``wall_s`` [s]) and ``pid``.
    """
    import os

    start = time.time()
    rows = [{"key": key, **run_point(settings, npz_dir)} for key, settings in items]
    return {"rows": rows, "start": start, "end": time.time(), "compute_s": sum(r["wall_s"] for r in rows),
            "pid": os.getpid()}


def warm_up(engine: str, candidates: list | None = None, designs: list | None = None) -> dict:
    """Prepare a worker: import the package, python-control and the engine (a 10 ms case-1 run),
    adopt the driver's lab ``designs`` (:func:`flexarm_mj.control.lab.cached_designs`: the sweep's
    design, made once by the spec check), then time one of the sweep's points.

    ``candidates`` are points' settings, tried in order until one runs ``ok``: its first run pays
    the one-time costs (e.g. building the CVODES integrator of the sweep's structure), its second
    run is timed. If none is ok, the slowest of their (failed) runs is the time.

    Returns
    -------
    dict
        ``version`` (the worker's package version) and ``point_s`` (the time of one point [s], NaN
        without candidates): the driver sizes the tasks with it.
    """
    from flexarm_mj import __version__, simulate

    if engine != "analytic":
        from flexarm_mj import engines

        engines.plant_class(engine)
    simulate("case1", "pd", duration=0.01, dt_out=0.005)
    if designs:
        from flexarm_mj.control.lab import adopt_designs

        adopt_designs(designs)
    point_s, walls = float("nan"), []
    for settings in candidates or []:
        row = run_point(settings)
        walls.append(row["wall_s"])
        if row["status"] == "ok":
            point_s = run_point(settings)["wall_s"] if row["wall_s"] < 2.0 else row["wall_s"]
            break
    else:
        point_s = max(walls, default=float("nan"))
    return {"version": __version__, "point_s": point_s}
