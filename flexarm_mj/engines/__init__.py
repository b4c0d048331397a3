"""Engines: a plant (what is simulated) advanced by a stepper (how); contracts in :mod:`.base`.

:data:`PLANTS` maps an engine name to a loader of its plant class and :data:`STEPPERS` a
``method`` name to a :class:`StepperEntry`, the loader of its stepper and the plant capability it
needs (MuJoCo costs ~0.3 s to import, CasADi ~0.2 s: each is imported when first used, and an
engine's options are read without loading a stepper that cannot run on it). :func:`plan` resolves a run's path — plant, stepper, options — and
refuses, before any physics, every option that the path does not use; :func:`run` runs it.

``method`` (one meaning on both engines) names the stepper: ``"cvodes"`` (compiled, tracking-error
coordinates: every law with a symbolic form), ``"radau"``, ``"bdf"``, ``"lsoda"``, ``"rk45"``,
``"dop853"`` (scipy ``solve_ivp``: any law), ``"mj_step"`` (MuJoCo's own integrator, MuJoCo only)
and ``"sampled"`` (sample-and-hold: the sampled laws, and only them). Left out (None) it is
``"sampled"`` for a sampled law, else ``"cvodes"`` where the law has a symbolic form, else
``"radau"`` with a warning saying why; a run CVODES gives up on (:class:`~flexarm_mj.errors.StepBudgetExceeded`,
:class:`~flexarm_mj.errors.SolverFailed`) is then redone on Radau, saying why in ``info["fallback"]``
(asked for by name, CVODES's failure is raised instead). MuJoCo's own integrator is the option
``integrator``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Callable

from flexarm_mj.errors import ParameterError, SolverFailed, StepBudgetExceeded, raise_signalled, signal_mark
from flexarm_mj.engines.base import PROTOCOLS, Option, Stepper, check_options, finish

__all__ = ["PLANTS", "STEPPERS", "ENGINES", "METHODS", "plant_class", "stepper", "plan", "run", "Path",
           "option_paths", "options_of",
           "engine_options", "METHOD", "StepperEntry"]


def _analytic():
    from flexarm_mj.engines.analytic import AnalyticPlant

    return AnalyticPlant


def _mujoco():
    from flexarm_mj.engines.mujoco import MujocoPlant

    return MujocoPlant


@dataclass(frozen=True)
class StepperEntry:
    """A named stepper in :data:`STEPPERS`: ``load()`` builds it, ``needs`` is the plant capability
    it runs on (its ``NEEDS``, item 2 of the stepper contract).

    ``needs`` is declared here so that the paths of an engine, and their options, are known
    without importing a stepper that cannot run on it (``mj_step``'s module imports MuJoCo, which an
    analytic run never loads). A loaded stepper whose ``NEEDS`` differs is a ``TypeError``.
    """

    needs: str
    load: Callable[[], Stepper]

    def __call__(self) -> Stepper:
        st = self.load()
        if st.NEEDS != self.needs:
            raise TypeError(f"stepper {type(st).__name__} needs {st.NEEDS!r}, its STEPPERS entry says {self.needs!r}")
        return st


def _cvodes():
    from flexarm_mj.engines.cvodes import CvodesStepper

    return CvodesStepper()


def _scipy(name):
    def load():
        from flexarm_mj.engines.scipy_ivp import ScipyStepper

        return ScipyStepper(name)

    return load


def _mj_step():
    from flexarm_mj.engines.mj_step import MjStepStepper

    return MjStepStepper()


def _sampled():
    from flexarm_mj.engines.sampled import SampledStepper

    return SampledStepper()


#: Engine name → loader of its plant class.
PLANTS = {"analytic": _analytic, "mujoco": _mujoco}
#: ``method`` name → its :class:`StepperEntry` (the loader and the capability it needs).
STEPPERS = {"cvodes": StepperEntry("symbolic", _cvodes),
            **{n: StepperEntry("ivp", _scipy(n)) for n in ("radau", "bdf", "lsoda", "rk45", "dop853")},
            "mj_step": StepperEntry("mj_step", _mj_step), "sampled": StepperEntry("held", _sampled)}
ENGINES = tuple(PLANTS)
METHODS = tuple(STEPPERS)
#: The reference stepper: runs any continuous law (a law without a symbolic form runs here).
REFERENCE = "radau"
_LOADED: dict = {}


def _method(name, value):
    if value is not None:
        stepper(value)
    return value


#: The ``method`` option itself (None: chosen from the law, see the module docstring).
METHOD = Option(None, _method, "the stepper: " + ", ".join(STEPPERS) + ", or a Stepper class (None: sampled, cvodes "
                "or radau by the law)")


def plant_class(engine: str):
    """The plant class of ``engine``; :class:`ParameterError` if unknown."""
    if engine not in PLANTS:
        raise ParameterError(f"unknown engine {engine!r}; choose from {', '.join(PLANTS)}")
    return PLANTS[engine]()


def stepper(method):
    """The stepper ``method`` names: a key of :data:`STEPPERS`, a :class:`~flexarm_mj.engines.base.Stepper`
    subclass (built without arguments, once) or instance; :class:`ParameterError` otherwise."""
    if isinstance(method, Stepper):
        return _checked_stepper(method)
    if isinstance(method, type) and issubclass(method, Stepper):
        if method not in _LOADED:
            try:
                _LOADED[method] = _checked_stepper(method())
            except TypeError as exc:
                raise ParameterError(f"option 'method': stepper class {method.__name__} cannot be built without "
                                     f"arguments ({exc}); pass an instance") from None
        return _LOADED[method]
    key = method.lower() if isinstance(method, str) else method
    if not isinstance(key, str) or key not in STEPPERS:
        raise ParameterError(f"option 'method' must be one of {', '.join(map(repr, STEPPERS))} or a Stepper class, "
                             f"got {method!r}")
    if key not in _LOADED:
        _LOADED[key] = STEPPERS[key]()
    return _LOADED[key]


def _checked_stepper(st):
    if st.NEEDS not in PROTOCOLS:
        raise ParameterError(f"option 'method': stepper {type(st).__name__} needs capability {st.NEEDS!r}, "
                             f"not one of {', '.join(PROTOCOLS)}")
    return st


def options_of(engine: str, method: str) -> dict:
    """The options (name → :class:`~flexarm_mj.engines.base.Option`) that ``method`` accepts on ``engine``
    (none where the engine lacks the capability it needs: such a named stepper is not loaded)."""
    cls = plant_class(engine)
    key = method.lower() if isinstance(method, str) else method
    if isinstance(key, str) and key in STEPPERS and STEPPERS[key].needs not in cls.CAPABILITIES:
        return {}
    st = stepper(method)
    if st.NEEDS not in cls.CAPABILITIES:
        return {}
    return st.options(cls)


def engine_options(engine: str) -> dict:
    """Every option some method accepts on ``engine`` (name → Option; the first declaration's check)."""
    out: dict = {}
    for m in STEPPERS:
        for k, o in options_of(engine, m).items():
            out.setdefault(k, o)
    return {"method": METHOD, **out}


def option_paths() -> dict[str, list[str]]:
    """Every option name → the paths ``engine/method`` that accept it (for the messages)."""
    out: dict[str, list[str]] = {}
    for e in PLANTS:
        for m in STEPPERS:
            for k in options_of(e, m):
                out.setdefault(k, []).append(f"{e}/{m}")
    return out


@dataclass
class Path:
    """A resolved run: the plant class, the stepper, its checked options, why the method was chosen."""

    engine: str
    plant_class: type
    stepper: object
    options: dict
    plant_options: dict
    auto: bool
    note: str = ""


def plan(engine: str, law, case, model, options: dict) -> Path:
    """Resolve the path of a run and check every option where it applies (:class:`ParameterError`).

    ``options`` are the engine options the user gave (``method`` among them, or not).
    """
    from flexarm_mj.control.digital import is_sampled

    cls = plant_class(engine)
    if model.name not in cls.MODELS:
        raise ParameterError(f"engine {engine!r} simulates the {' or '.join(cls.MODELS)} model only, not "
                             f"{model.name!r}" + (getattr(cls, "MODEL_HINT", "")))
    options = dict(options)
    method = options.pop("method", None)
    sampled = is_sampled(law)
    note = ""
    if method is None:
        auto = True
        if sampled:
            method = "sampled"
        else:
            why = stepper("cvodes").unsupported(None, case, law)
            method = "cvodes" if not why else REFERENCE
            if why:
                note = why
    else:
        auto = False
    st = stepper(method)
    if st.NEEDS not in cls.CAPABILITIES:
        can = [m for m, entry in STEPPERS.items() if entry.needs in cls.CAPABILITIES]
        raise ParameterError(f"method {st.NAME!r} does not run on engine {engine!r} (its methods: {', '.join(can)})")
    if st.SAMPLED and not sampled:
        raise ParameterError(f"method 'sampled' runs sampled (digital) laws only; controller {law.name!r} is "
                             "continuous")
    if sampled and not st.SAMPLED:
        raise ParameterError(f"controller {law.name!r} is a sampled (digital) law: it runs on method 'sampled' "
                             f"(its own sample-and-hold stepper), not {st.NAME!r}")
    if not auto:
        why = st.unsupported(None, case, law)
        if why:
            raise ParameterError(f"method {st.NAME!r} cannot run this law: {why}")
    declared = st.options(cls)
    path_name = f"engine {engine!r} with method {st.NAME!r}"
    checked = check_options(path_name, declared, options, law, option_paths)
    why = st.refused(law, checked)
    if why:
        raise ParameterError(why)
    plant_opts = {k: checked.pop(k) for k in list(checked) if k in cls.OPTIONS}
    return Path(engine, cls, st, checked, plant_opts, auto, note)


def run(case, law, engine: str, params, model, duration: float, /, **options):
    """Run ``law`` on ``case`` with ``engine``'s plant for ``params`` and ``model`` (a ModelSpec or
    name) over [0, duration] [s]; ``options`` as :func:`flexarm_mj.simulate`'s engine options.
    The six arguments are positional only, so an option named like one of them (``law``) is an
    option, refused as unknown by :func:`plan`, never a Python ``TypeError``.
    Returns a :class:`~flexarm_mj.model.result.SimResult`."""
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.model.dynamics import resolve_model

    case, model = get_case(case), resolve_model(model)
    path = plan(engine, law, case, model, options)
    if path.note:
        warnings.warn(f"{path.note}: it runs on scipy Radau, ~10-60x slower than CVODES", stacklevel=3)
    plant = path.plant_class(params, model, **path.plant_options)
    st = path.stepper
    messages = plant.messages()
    t0 = time.perf_counter()
    fallback = path.note
    mark = signal_mark()
    with messages:
        try:
            traj = st.run(plant, case, law, duration, **path.options)
        except (StepBudgetExceeded, SolverFailed) as exc:
            raise_signalled(mark)     # a failure a signal caused is that signal: never a fallback
            if not path.auto:         # asked for CVODES by name: its failure is the answer
                raise
            fallback = str(exc)
            plant.reset()
            ref = stepper(REFERENCE)
            keep = {k: v for k, v in path.options.items() if k in ref.options(type(plant))}
            st = ref
            traj = st.run(plant, case, law, duration, **keep)
    traj.info.setdefault("wall_s", time.perf_counter() - t0)
    traj.info["method"] = st.NAME
    traj.info.update(plant.info())
    if fallback:
        traj.info["fallback"] = f"{fallback}: ran scipy Radau instead of CVODES"
    return finish(plant, case, law, traj)
