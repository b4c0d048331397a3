"""The public entry point ``simulate``: case + controller + engine + model → :class:`SimResult`."""

from __future__ import annotations

import math

from .cases import Case, get_case
from .controllers import Controller, make_controller
from .dynamics import ModelSpec, resolve_model
from .params import ArmParams, ParameterError
from .result import SimResult

__all__ = ["simulate", "ENGINES"]

ENGINES = ("analytic", "mujoco")


def simulate(case: str | Case, controller: str | Controller = "pd", engine: str = "analytic",
             params: ArmParams | None = None, duration: float = 20.0,
             model: str | ModelSpec = "corrected", **options) -> SimResult:
    """Simulate one closed-loop run.

    Parameters
    ----------
    case : {"case1", "case2", "case3"} or Case
        Case 1: both links to fixed points; case 2: link 2 rotating (θ̃2 = sin t + t); case 3:
        link 1 fixed, link 2 spun by a voltage-driven motor (use controller ``"voltage"``).
    controller : {"pd", "pd_ff", "pid_ff", "gc", "flat", "voltage"} or controller object
        A name builds the paper's controller for ``model`` (see
        :func:`flexarm_mj.controllers.make_controller`); an object is used as is.
    engine : {"analytic", "mujoco"}
        ``"analytic"``: the equations of :mod:`flexarm_mj.dynamics` in scipy's Radau with the analytic
        Jacobian. ``"mujoco"``: the MJCF arm generated from ``params`` (:mod:`flexarm_mj.mjcf`),
        co-simulated with the same controller object (:mod:`flexarm_mj.engines.mujoco`); corrected
        model only.
    params : ArmParams, optional
        Plant parameters. Default: Table 1 for case 1, the variant L2 = 0.05 m, M2 = 1 kg for
        case 2 (Table 3).
    duration : float
        Simulated time [s], > 0.
    model : {"corrected", "printed"} or ModelSpec
        Equations to integrate (and to design the LQR on): the corrected physics (default) or
        the paper's Eqs. 12–13 as printed.
    **options
        Controller options when ``controller`` is a name (``gain``, ``point``, ``feedforward``,
        ``integral_sign``, ``design_params``, ``current_limit`` [A], ``motor``: DCMotorParams) and engine options (``rtol``, ``atol``,
        ``dt_out`` [s], ``method``, ``progress``: a callable receiving the fraction done).

    Returns
    -------
    SimResult
        ``t`` (N,), ``x`` (N, 8), ``x_ref`` (N, 8), ``current`` (N, 2), ``error`` (N, 8) =
        x_ref − x, ``max_error(window=(15, 20))``, ``iae(window=None)``, ``save(path)``.

    Examples
    --------
    >>> import flexarm_mj
    >>> r = flexarm_mj.simulate("case1", "pd", duration=2.0)
    >>> r.x.shape[1]
    8
    """
    case = get_case(case)
    spec = resolve_model(model)
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration <= 0:
        raise ParameterError(f"duration must be a finite number > 0 [s], got {duration!r}")
    if params is None:
        params = case.default_params()
    elif not isinstance(params, ArmParams):
        raise ParameterError(f"params must be an ArmParams, got {type(params).__name__}")
    ctrl_keys = {"gain", "point", "feedforward", "integral_sign", "design_params", "current_limit", "motor"}
    engine_keys = {"rtol", "atol", "dt_out", "method", "progress", "dt", "integrator", "arm"}
    unknown = set(options) - ctrl_keys - engine_keys
    if unknown:
        raise ParameterError(f"unknown option(s) {', '.join(sorted(unknown))}")
    if isinstance(controller, str) and (case.name == "case3") != (controller == "voltage"):
        raise ParameterError("case3 (energy-limited source) runs with controller 'voltage' only, and "
                             "controller 'voltage' with case3 only")
    if isinstance(controller, str):
        ctrl = make_controller(controller, params, spec, reference=case.reference,
                               **{k: v for k, v in options.items() if k in ctrl_keys})
    elif all(hasattr(controller, a) for a in ("current", "state_derivative", "jacobians", "n_states")):
        ctrl = controller
    else:
        raise ParameterError(f"controller must be a name or a controller object, got {type(controller).__name__}")
    eng_opts = {k: v for k, v in options.items() if k in engine_keys}
    if engine == "analytic":
        from .engines import analytic

        bad = set(eng_opts) - {"rtol", "atol", "dt_out", "method", "progress"}
        if bad:
            raise ParameterError(f"option(s) {', '.join(sorted(bad))} apply to engine='mujoco' only")
        return analytic.run(case, ctrl, params, spec, float(duration), **eng_opts)
    if engine == "mujoco":
        from .engines import mujoco as mj_engine

        return mj_engine.run(case, ctrl, params, spec, float(duration), **eng_opts)
    raise ParameterError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
