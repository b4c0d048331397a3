"""A point's full settings and its content key (the workers' side is :mod:`flexarm_mj.sweep.worker`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

__all__ = ["point_settings", "point_key", "METRICS"]

#: The metric columns of a row, with units: signed highest error in the window (as
#: SimResult.max_error), IAE over the window, peak currents over the run, wall time of the run,
#: then the drive columns: peak |V| per motor over the run [V] (NaN without a voltage trace) and the
#: drive limits of the run, i_max [A] and V_max [V] per motor (NaN for a run without a drive: the
#: continuous laws).
METRICS = ([f"e{k}" for k in range(1, 9)] + [f"iae{k}" for k in range(1, 9)] + ["peak_i1", "peak_i2", "wall_s"]
           + ["peak_V1", "peak_V2", "i_max1", "i_max2", "V_max1", "V_max2"])


def _plain(v):
    """A JSON-exact value: numbers as Python floats (ints too, so 400 and 400.0 hash alike)."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    return v


def point_settings(spec, values: dict, kinds: dict | None = None) -> dict:
    """Everything a point's run depends on, as a JSON-serialisable dict.

    Parameters
    ----------
    spec : SweepSpec
    values : dict
        The point's fixed, grid and drawn values, keyed as in the spec.
    kinds : dict, optional
        Key → :meth:`SweepSpec.kind`, filled in as keys are met (:meth:`SweepSpec.points` passes one
        dict for all its points: asking the kind builds the key lists, ~0.6 ms each time).

    Returns
    -------
    dict
        ``version``, ``case``, ``controller``, ``engine``, ``model``, ``duration`` [s], ``window``
        [s], ``arm`` (every ArmParams field, SI), ``controller_options``, ``motor`` (every
        DCMotorParams field where motor 2 runs from a voltage source, see
        :func:`flexarm_mj.control.motor_applies`; else None), ``engine_options`` (the engine options the spec
        sets; the others keep their defaults), ``npz``.
    """
    from flexarm_mj import __version__, engines
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.control import motor_applies
    from flexarm_mj.hardware import DCMotorParams

    if kinds is None:
        kinds = {}
    for k in values:         # the kinds known already (a sweep's points share their keys) are not asked again
        if k not in kinds:
            kinds[k] = spec.kind(k)
    arm = get_case(spec.case).default_params().as_dict()
    arm.update({k: _plain(v) for k, v in values.items() if kinds[k] == "arm"})
    motor = None
    if motor_applies(spec.controller, spec.case):
        motor = dataclasses.asdict(DCMotorParams())
        motor.update({k.split(".", 1)[1]: _plain(v) for k, v in values.items() if kinds[k] == "motor"})
    declared = engines.engine_options(spec.engine)
    eng = {k: _plain(v) for k, v in values.items() if kinds[k] == "engine"}
    for k, v in eng.items():     # an integer option (e.g. substeps) stays an integer for its check
        d = declared[k].default
        if isinstance(d, int) and not isinstance(d, bool) and isinstance(v, float) and v.is_integer():
            eng[k] = int(v)
    ctrl = {k: _plain(v) for k, v in sorted(values.items()) if kinds[k] == "controller"}
    return {"version": __version__, "case": spec.case, "controller": spec.controller, "engine": spec.engine,
            "model": spec.model, "duration": float(spec.duration), "window": [float(w) for w in spec.window],
            "arm": arm, "controller_options": ctrl, "motor": motor, "engine_options": eng, "npz": spec.npz}


def point_key(settings: dict) -> str:
    """Content hash of a point's settings: the first 20 hex digits of SHA-256 of their sorted JSON."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:20]
