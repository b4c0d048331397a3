"""The public entry point ``simulate``: case + controller + engine + model → :class:`SimResult`."""

from __future__ import annotations

import math
import numbers

from flexarm_mj import engines
from flexarm_mj.model.cases import Case, get_case
from flexarm_mj.control import REGISTRY, check_compatible, is_control_law, make_controller
from flexarm_mj.control.digital import is_sampled
from flexarm_mj.model.dynamics import ModelSpec, resolve_model
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams
from flexarm_mj.model.result import SimResult

__all__ = ["simulate", "ENGINES", "split_options"]

#: Engine names (see :mod:`flexarm_mj.engines`).
ENGINES = engines.ENGINES
_COMMON_CONTROLLER_OPTIONS = {"gain", "point", "design_params", "current_limit"}


def _controller_options() -> set:
    """Every controller option name (the registry may grow: :func:`flexarm_mj.control.register`)."""
    return _COMMON_CONTROLLER_OPTIONS | {o for e in REGISTRY.values() for o in e.options}


def split_options(options: dict) -> tuple[dict, dict]:
    """``simulate``'s keyword options split into (controller options, engine options)."""
    names = _controller_options()
    ctrl = {k: v for k, v in options.items() if k in names}
    return ctrl, {k: v for k, v in options.items() if k not in names}


def _check_sampled_schedule(controller: str, engine: str, duration: float, ctrl_opts: dict, eng_opts: dict):
    """Refuse a sampled run whose rate, output interval, physics step and duration do not fit one
    another (:func:`~flexarm_mj.control.digital.schedule`) before the controller is designed: the
    lab design search takes seconds to a minute, the refusal no time. Options of a wrong type are
    left to the controller's and the engine's own checks."""
    from flexarm_mj.control.digital import check_rate, schedule
    from flexarm_mj.control.registry import LAB_RATE
    from flexarm_mj.engines.base import DT_OUT

    rate = ctrl_opts.get("rate", LAB_RATE if controller == "lab" else None)
    if rate is None:
        return
    period = 1.0 / check_rate(rate)
    dt_out, dt = eng_opts.get("dt_out", DT_OUT.default), eng_opts.get("dt")
    if not all(v is None or (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v > 0)
               for v in (dt_out, dt)):
        return
    if dt is None and engine == "mujoco":
        from flexarm_mj.engines.mujoco import default_dt

        dt = default_dt(period)
    schedule(duration, period, float(dt_out), step=dt)


def _check_values(eng_opts: dict, engine: str) -> None:
    """Each engine option's value through its declared check before any design (a bad ``loop`` or
    ``dt`` is refused at once, not after a lab design's seconds), where every path of ``engine``
    that accepts the option declares it with the same :class:`~flexarm_mj.model.options.Option`;
    an option declared differently per path is left to :func:`flexarm_mj.engines.plan`."""
    if not eng_opts:
        return
    decl: dict = {}
    for m in engines.STEPPERS:
        for k, o in engines.options_of(engine, m).items():
            decl.setdefault(k, {})[id(o)] = o
    for k, v in eng_opts.items():
        found = decl.get(k, {})
        if len(found) == 1:
            next(iter(found.values())).check(k, v)


def _refuse_unknown(eng_opts: dict, controller, engine: str) -> None:
    """Refuse, before any design, an option no controller and no path of any engine accepts.

    Such a name (``law``, ``t_end``, a typo) would otherwise reach the design or collide with an
    internal argument; the message names it and what this call accepts. An option another path
    accepts is left to :func:`flexarm_mj.engines.plan`, which says where it applies.
    """
    from flexarm_mj.engines.base import RENAMED       # a renamed option gets its own message (plan)

    unknown = sorted(k for k in eng_opts if k not in engines.engine_options(engine) and k not in RENAMED)
    if not unknown:
        return
    paths = engines.option_paths()          # loads every plant: only on this error path
    unknown = [k for k in unknown if k not in paths]
    if not unknown:
        return
    if isinstance(controller, str) and controller in REGISTRY:
        ctrl = sorted(_COMMON_CONTROLLER_OPTIONS | set(REGISTRY[controller].options))
        what = f"controller {controller!r}"
    else:
        ctrl, what = [], "a controller object"
    k = unknown[0]
    raise ParameterError(f"unknown option {k!r}: simulate with {what} on engine {engine!r} accepts "
                         + (f"the controller options {', '.join(ctrl)} and " if ctrl else "")
                         + f"the engine options {', '.join(sorted(engines.engine_options(engine)))}")


def simulate(case: str | Case, controller="pd", engine: str = "analytic",
             params: ArmParams | None = None, duration: float = 20.0,
             model: str | ModelSpec = "corrected", **options) -> SimResult:
    """Simulate one closed-loop run.

    Parameters
    ----------
    case : {"case1", "case2", "case3"} or Case
        Case 1: both links to fixed points; case 2: link 2 rotating (θ̃2 = sin t + t); case 3:
        link 1 fixed, link 2 spun by a voltage-driven motor (use controller ``"voltage"``).
    controller : str or ControlLaw
        A name of :data:`flexarm_mj.control.REGISTRY` (``"pd"``, ``"pd_ff"``, ``"pid_ff"``,
        ``"gc"``, ``"flat"``, ``"voltage"``) builds that controller for ``model`` (see
        :func:`flexarm_mj.control.make_controller`); an object satisfying
        :class:`flexarm_mj.control.ControlLaw` is used as is.
    engine : {"analytic", "mujoco"}
        The plant: ``"analytic"``, the equations of :mod:`flexarm_mj.model.dynamics`; ``"mujoco"``, the
        MJCF arm generated from ``params`` (:mod:`flexarm_mj.model.mjcf`), co-simulated with the same
        controller object; corrected model only. How it is advanced is the option ``method``
        (:mod:`flexarm_mj.engines`): by default CVODES on the compiled closed loop in
        tracking-error coordinates for a law with a symbolic form (every registered continuous
        law), the law's own sample-and-hold stepper for a sampled law (``lab``), scipy Radau
        (with a warning) for a user law without a symbolic form.
    params : ArmParams, optional
        Plant parameters. Default: Table 1 for case 1, the variant L2 = 0.05 m, M2 = 1 kg for
        case 2 (Table 3).
    duration : float
        Simulated time [s], > 0.
    model : {"corrected", "printed"} or ModelSpec
        Equations to integrate (and to design the LQR on): the corrected physics (default) or
        the paper's Eqs. 12–13 as printed.
    **options
        Controller and engine options. For ``controller="lab"`` (a digital loop, run sample by
        sample on both engines; cases 1, 2 and 3): ``rate`` [Hz] (1000), ``i_max`` [A] (30), ``V_max`` [V] (48),
        ``encoder_counts`` (2**18 per revolution; None: ideal sensors), ``noise`` [counts, σ] (0), ``seed``
        (0), ``velocity_cutoff`` [Hz] (10: the encoders' velocity filter), ``start_time`` [s] (3: quintic
        blend from the rest pose), ``delay`` (False; not on case 3), ``drive`` (DriveParams: by default
        its 2 kHz current loop through 2 mH is simulated, ``lag=True``, the voltage includes L di/dt and
        the design budgets it; ``DriveParams(lag=False)`` is an ideal current loop), ``margin`` (0.1).
        On case 3 motor 1 is the lab drive and motor 2 runs on the voltage source ``motor``
        (DCMotorParams; its V_max, i_max); ``i_max``/``V_max`` then set motor 1's drive. MuJoCo's ``dt`` is
        the physics step (default: the largest period/n <= 5e-4 s; it must divide the control period).
        The result's ``voltage`` (N, 2) [V] and ``measured`` (N, 8) are filled, ``info`` carries the
        setup and the design's margins. Otherwise: controller options when ``controller``
        is a name (``gain``, ``point``, ``design_params``, ``current_limit`` [A], and per controller ``feedforward``, ``integral_sign``, ``motor``:
        DCMotorParams) and the options of the run's path (``flexarm_mj.engines.options_of(engine,
        method)``): ``method``; ``dt_out`` [s] and ``progress`` everywhere; ``rtol``, ``atol`` on
        cvodes and the scipy methods; ``max_nfev`` on the scipy methods and MuJoCo's cvodes;
        ``dt`` [s], ``integrator`` (MuJoCo's) on mj_step and MuJoCo's sampled loop, ``step_tol``
        on mj_step; ``substeps``, ``scheme``, ``jac_every`` on the analytic sampled loop; ``arm``
        on MuJoCo. An option the path does not use is a ParameterError naming it and the path.

    Returns
    -------
    SimResult
        ``t`` (N,), ``x`` (N, 8), ``x_ref`` (N, 8), ``current`` (N, 2), ``error`` (N, 8) =
        x_ref − x, ``max_error(window=(15, 20))``, ``iae(window=None)``, ``save(path)``.

    Raises
    ------
    ParameterError
        Bad input, found before any physics runs.
    SimulationError
        The run diverged or the solver failed (time and state in the message).

    Examples
    --------
    >>> import flexarm_mj
    >>> r = flexarm_mj.simulate("case1", "pd", duration=2.0)
    >>> r.x.shape[1]
    8
    """
    case = get_case(case)
    spec = resolve_model(model)
    if not isinstance(engine, str):
        raise ParameterError(f"engine must be a name ({', '.join(ENGINES)}), got {engine!r}")
    # numpy scalars (np.int64, np.float32) are numbers too; arrays, bools and strings are not
    if isinstance(duration, bool) or not isinstance(duration, numbers.Real) or type(duration).__name__ == "bool_" \
            or not math.isfinite(duration) or duration <= 0:
        raise ParameterError(f"duration must be a finite number > 0 [s], got {duration!r}")
    if params is None:
        params = case.default_params()
    elif not isinstance(params, ArmParams):
        raise ParameterError(f"params must be an ArmParams, got {type(params).__name__}")
    ctrl_opts, eng_opts = split_options(options)
    engines.plant_class(engine)            # an unknown engine is refused before any design
    _refuse_unknown(eng_opts, controller, engine)
    _check_values(eng_opts, engine)
    if isinstance(controller, str):
        entry = check_compatible(controller, case.name, spec.name)
        if entry.sampled:
            ctrl_opts.setdefault("start_pose", tuple(float(a) for a in case.x0[0::2]))
            _check_sampled_schedule(controller, engine, float(duration), ctrl_opts, eng_opts)
        law = make_controller(controller, params, spec, reference=case.reference, **ctrl_opts)
    elif is_control_law(controller) or is_sampled(controller):
        if ctrl_opts:
            raise ParameterError(f"controller option(s) {', '.join(sorted(ctrl_opts))} apply to a controller "
                                 "given by name only")
        law = controller
    else:
        raise ParameterError(f"controller must be a name or a ControlLaw, got {type(controller).__name__}")
    return engines.run(case, law, engine, params, spec, float(duration), **eng_opts)
