"""What every run shares: the plant and stepper contracts, declared options, the output grid, the
one blow-up guard, the one failure message, progress, budgets and the one place a
:class:`~flexarm_mj.model.result.SimResult` is assembled.

A run is a **plant** (what is simulated: the analytic equations, the MuJoCo arm) advanced by a
**stepper** (how: scipy ``solve_ivp``, CVODES, MuJoCo's ``mj_step``, sample-and-hold). Steppers are
written once and run any plant that offers what they need; :func:`flexarm_mj.engines.run`
dispatches through the tables :data:`flexarm_mj.engines.PLANTS` and
:data:`flexarm_mj.engines.STEPPERS`.

Contract of a plant class (:class:`Plant`):

1. ``NAME`` : str — the engine name, ``SimResult.engine``.
2. ``MODELS`` : tuple of str — the models it simulates ("corrected", "printed").
3. ``OPTIONS`` : dict[str, :class:`Option`] — options of the plant itself (every stepper accepts them).
4. ``CAPABILITIES`` : tuple of str — what it offers, each a declared protocol listing every member
   a stepper may use (:data:`PROTOCOLS`): ``"ivp"`` (:class:`IvpPlant`, for scipy ``solve_ivp``),
   ``"symbolic"`` (:class:`SymbolicPlant`, a CasADi form of its accelerations, for CVODES),
   ``"mj_step"`` (:class:`MjStepPlant`, MuJoCo's fixed-step integrator) and ``"held"``
   (:class:`HeldPlant`, advance under a drive's hold, for sampled laws). A plant class that
   declares a capability without one of its members is a ``TypeError`` when the class is defined.
5. ``Plant(params, model, **options)`` builds it, with attributes ``params`` and ``model``;
   ``offers(capability)`` says whether it has a capability. The hooks ``info()``, ``messages()``,
   ``check_warnings(t, x)`` and ``reset()`` have do-nothing defaults on :class:`Plant`.

Contract of a stepper (:class:`Stepper`):

1. ``NAME`` : str — the value of the ``method`` option that selects it (scipy's methods: one
   stepper each, in lower case).
2. ``NEEDS`` : str — the plant capability it runs on (its protocol: ``PROTOCOLS[NEEDS]``; the
   stepper uses no member of the plant beyond it and :class:`Plant`'s).
3. ``SAMPLED`` : bool — it runs sampled (digital) laws, and only those (the others run
   continuous laws only).
4. ``options(plant_class)`` → dict[str, :class:`Option`] — every option it accepts on that plant, with
   its default and check. An option that a run's path does not use is a
   :class:`~flexarm_mj.errors.ParameterError` naming the option and the path (checked before any
   physics by :func:`check_options`).
5. ``unsupported(plant, case, law)`` → str — why it cannot run this law ("" when it can).
6. ``run(plant, case, law, duration, **options)`` → :class:`Trajectory`; it raises
   :class:`~flexarm_mj.errors.SimulationError` through :func:`failure` / :func:`check_trajectory`
   and reports progress through :class:`Progress`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Protocol

import numpy as np

from flexarm_mj.errors import BudgetExceeded, ParameterError, SimulationError
from flexarm_mj.model.options import (Option, one_of, optional_callable, optional_positive_float,  # noqa: F401
                                       optional_positive_int, positive_float, positive_int)
from flexarm_mj.model.result import SimResult

__all__ = ["BLOWUP", "MAX_OUTPUT_BYTES", "check_options", "output_grid", "blowup_event", "Progress",
           "failure", "check_state", "check_trajectory", "evaluation_budget", "with_budget", "law_voltages", "Plant", "Stepper", "IvpPlant", "SymbolicPlant", "MjStepPlant", "HeldPlant", "PROTOCOLS",
           "protocol_members", "Trajectory", "finish", "DT_OUT", "PROGRESS"]

#: A state beyond this magnitude (rad, rad/s) is treated as a numerical blow-up.
BLOWUP = 1e6


#: Options every stepper has (one definition, one default each).
DT_OUT = Option(1e-3, positive_float, "output sample interval [s]")
PROGRESS = Option(None, optional_callable, "callable receiving the fraction of simulated time done")


#: Options of earlier releases that are now another option (a message, not an alias).
RENAMED = {"solver": "method"}


def check_options(path: str, declared: dict[str, Option], options: dict, law=None,
                  others: dict | Callable[[], dict] | None = None) -> dict:
    """Validate ``options`` against ``declared``; return every declared option with its value.

    ``path`` names the run's path (engine and method) in the message. ``others`` maps the name
    of every option some other path accepts to those paths: such an option given here is refused
    as not applying to this path (not as unknown). It may be a callable returning that dict, called
    only for such an option (it loads every plant and stepper, MuJoCo among them).
    """
    bad = sorted(set(options) - set(declared))
    if bad:
        k = bad[0]
        where = ((others() if callable(others) else others) or {}).get(k)
        if k in RENAMED:
            raise ParameterError(f"option {k!r} is now {RENAMED[k]!r} (e.g. method='radau'): the integration "
                                 "method has one name on both engines")
        if where:
            raise ParameterError(f"option {k!r} does not apply to {path} (it applies to {', '.join(where)})")
        raise ParameterError(f"unknown option {k!r}: not a controller option nor an option of {path} "
                             f"({', '.join(declared)})")
    return {k: (o.check(k, options[k]) if k in options else o.default_for(law)) for k, o in declared.items()}


#: Memory the sampled outputs of one run may take [bytes] (the solver holds ~3 copies of them).
MAX_OUTPUT_BYTES = 2 * 1024 ** 3
#: Floats stored per output sample (t, x, x_ref, current, z, and working copies).
_FLOATS_PER_SAMPLE = 3 * (1 + 8 + 8 + 2 + 4)


def output_grid(duration: float, dt_out: float) -> np.ndarray:
    """Sample times 0, dt_out, …, duration [s] (the last one exactly ``duration``).

    Raises :class:`ParameterError` before any physics if the grid holds no sample after t = 0, or
    if the outputs would need more than :data:`MAX_OUTPUT_BYTES` (the message says how much).
    """
    n_float = duration / dt_out + 1
    need = n_float * _FLOATS_PER_SAMPLE * 8
    if need > MAX_OUTPUT_BYTES:
        raise ParameterError(f"a {duration:g} s run sampled every {dt_out:g} s needs ~{need / 1024 ** 3:.3g} GiB for "
                             f"its outputs (limit {MAX_OUTPUT_BYTES / 1024 ** 3:g} GiB): shorten the run or raise dt_out")
    n = int(round(duration / dt_out)) + 1
    if n < 2:
        raise ParameterError(f"duration {duration:g} s is shorter than the output interval dt_out = {dt_out:g} s: "
                             "no sample after t = 0")
    return np.linspace(0.0, duration, n)


def evaluation_budget(duration: float) -> int:
    """Default cap on right-hand-side evaluations of one run: 5e5 + 5e4 per simulated second
    (~100× what a paper case needs), so that a run that would take for ever fails clearly."""
    return int(5e5 + 5e4 * duration)


def with_budget(rhs, max_evals: int):
    """Wrap ``rhs`` so that evaluation number ``max_evals + 1`` raises :class:`BudgetExceeded`."""
    count = [0]

    def wrapped(t, y):
        count[0] += 1
        if count[0] > max_evals:
            raise BudgetExceeded(t, np.array(y), max_evals)
        return rhs(t, y)

    return wrapped


def budget_message(n: int) -> str:
    return f"evaluation budget of {n} exceeded: the run would take too long (raise max_nfev if it is meant)"


def blowup_event(state_of: Callable[[np.ndarray], np.ndarray]):
    """A terminal solve_ivp event that fires when max |x| reaches :data:`BLOWUP` (x = ``state_of(y)``)."""

    def blowup(t, y):
        return BLOWUP - np.max(np.abs(state_of(y)))

    blowup.terminal = True
    return blowup


class Progress:
    """Calls ``callback(t / duration)`` at each 1 % of simulated time (nothing when it is None)."""

    def __init__(self, callback, duration: float):
        self.callback, self.duration, self.next = callback, duration, 0.0

    def at(self, t: float) -> None:
        if self.callback is not None and t >= self.next:
            self.callback(min(t / self.duration, 1.0))
            self.next = t + 0.01 * self.duration

    def wrap(self, rhs):
        """``rhs(t, y)`` reporting progress as it is called (identity without a callback)."""
        if self.callback is None:
            return rhs

        def wrapped(t, y):
            self.at(t)
            return rhs(t, y)

        return wrapped

    def done(self) -> None:
        if self.callback is not None:
            self.callback(1.0)


_LABELS = {"mujoco": "MuJoCo"}


def failure(what: str, t: float, x, engine: str | None = None) -> SimulationError:
    """The one failure message: ``[<engine> run failed: ]what at t = … s; state x = [...]``."""
    head = f"{_LABELS.get(engine, engine)} run failed: " if engine else ""
    return SimulationError(f"{head}{what} at t = {t:.6g} s; state x = {np.array2string(np.asarray(x), precision=4)}")


UNSTABLE = "closed loop unstable: |x| exceeded the blow-up bound"


def check_state(t: float, x: np.ndarray, engine: str) -> None:
    """The one blow-up guard on one state: :func:`failure` when x is non-finite or beyond :data:`BLOWUP`."""
    if not np.max(np.abs(x)) <= BLOWUP:          # also catches NaN
        raise failure(UNSTABLE, t, x, engine)


def check_trajectory(t: np.ndarray, X: np.ndarray, engine: str) -> None:
    """The blow-up guard over sampled states X (N, 8): the first bad sample is reported."""
    if not max(X.max(), -X.min()) < BLOWUP:       # one pass; NaN fails the comparison
        big = np.flatnonzero(~np.all(np.isfinite(X), axis=1) | (np.max(np.abs(X), axis=1) >= BLOWUP))
        raise failure(UNSTABLE, float(t[big[0]]), X[big[0]], engine)


def law_voltages(law, t: np.ndarray, X: np.ndarray, Z: np.ndarray, X_ref: np.ndarray) -> np.ndarray | None:
    """The motor terminal voltages of a continuous run, for ``SimResult.voltage``.

    Parameters
    ----------
    law : ControlLaw
        The run's law; only one with the optional ``voltages`` method (contract item 8 of
        :mod:`flexarm_mj.control.base`) has voltages.
    t : ndarray, shape (N,)
        Sample times [s].
    X, Z, X_ref : ndarray, shapes (N, 8), (N, nz), (N, 8)
        States [rad, rad/s], the law's internal states and the reference, at ``t``.

    Returns
    -------
    ndarray, shape (N, 2), or None
        Terminal voltages of motors 1, 2 [V] (NaN where the law does not model a motor's
        voltage); None when the law has no ``voltages``.
    """
    voltages = getattr(law, "voltages", None)
    if voltages is None:
        return None
    t = np.atleast_1d(np.asarray(t, float))
    return np.asarray(voltages(t, X, Z, X_ref), float).reshape(t.size, 2)


@dataclass
class Trajectory:
    """What a stepper returns: samples ``t`` (N,) [s], states ``X`` (N, 8), the law's internal
    states ``Z`` (N, nz) and ``info``; a sampled run also its currents, voltages, measured states
    and reference (a continuous run's are computed from the law by :func:`finish`)."""

    t: np.ndarray
    X: np.ndarray
    Z: np.ndarray
    info: dict
    x_ref: np.ndarray | None = None
    current: np.ndarray | None = None
    voltage: np.ndarray | None = None
    measured: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def finish(plant, case, law, traj: Trajectory) -> SimResult:
    """The one place a :class:`SimResult` is assembled from a stepper's :class:`Trajectory`."""
    x_ref = case.reference.values(traj.t) if traj.x_ref is None else traj.x_ref
    current = law.currents(traj.t, traj.X, traj.Z, x_ref) if traj.current is None else traj.current
    voltage = law_voltages(law, traj.t, traj.X, traj.Z, x_ref) if traj.voltage is None and traj.current is None \
        else traj.voltage
    return SimResult(t=traj.t, x=traj.X, x_ref=x_ref, current=current, z=traj.Z, case=case.name, controller=law.name,
                     engine=plant.NAME, model=plant.model.name, params=plant.params, info=traj.info,
                     voltage=voltage, measured=traj.measured)


class IvpPlant(Protocol):
    """Capability ``"ivp"``: the closed loop as an ODE for scipy ``solve_ivp`` (``method`` radau, bdf,
    lsoda, rk45, dop853)."""

    def ivp_system(self, case, law) -> tuple:
        """``(y0, rhs, jac, x_of)``: the initial integrated state y0 (n,), ``rhs(t, y)`` → dy/dt (n,),
        ``jac(t, y)`` → ∂rhs/∂y (n, n) (used by the implicit methods) and ``x_of(Y)`` mapping rows of y
        (..., n) to the arm state x (..., 8) [rad, rad/s]."""


class SymbolicPlant(Protocol):
    """Capability ``"symbolic"``: the accelerations as a CasADi expression, for CVODES
    (:mod:`flexarm_mj.engines.cvodes`)."""

    #: CasADi symbol class the closed loop is built on: ``"SX"`` (pure expressions) or ``"MX"``
    #: (needed around a callback such as MuJoCo's ``mj_forward``).
    SYM: ClassVar[str]
    #: Rates [rad/s] are integrated as ``rate / RATE_SCALE`` (their absolute tolerance is
    #: RATE_SCALE × atol).
    RATE_SCALE: ClassVar[float]
    #: Beyond the blow-up bound, evaluate only the frozen branch (True: the plant's form must not be
    #: called there, e.g. MuJoCo on a blown-up state).
    SHORT_CIRCUIT: ClassVar[bool]
    #: Default rtol = atol of CVODES on this plant's error coordinates (the accuracy its form supports).
    CVODES_TOL: ClassVar[float]
    #: True when the plant counts its evaluations, so that CVODES accepts the option ``max_nfev``.
    CVODES_BUDGET: ClassVar[bool]
    #: ``info["solver"]`` of a CVODES run on this plant.
    CVODES_SOLVER: ClassVar[str]

    def cvodes_key(self) -> tuple:
        """Hashable key of the plant's symbolic structure (the integrator cache's)."""

    def symbolic_rhs(self) -> tuple:
        """``(xdot, context)``: ``xdot(t, x, u, pa)`` → ẋ (8,) on CasADi symbols (pa: the 13 arm
        parameters of :data:`flexarm_mj.model.forms.ARM_FIELDS`); ``context`` lives as long as
        the integrator (None, or e.g. MuJoCo's callback)."""

    def cvodes_bind(self, context, duration: float, progress, budget) -> None:
        """Before a run of ``duration`` [s]: bind ``context`` to this plant, its progress callback and
        evaluation budget (None: the default)."""

    def cvodes_stopped(self, context):
        """The plant's own error if it stopped the run (e.g. its evaluation budget), else None."""

    def cvodes_unbind(self, context) -> None:
        """After the run, success or not."""

    def cvodes_finish(self, context, stats: dict, grid, X) -> dict:
        """Entries the plant adds to ``info`` from CVODES' ``stats``, the grid (N,) and states (N, 8)."""


class MjStepPlant(Protocol):
    """Capability ``"mj_step"``: MuJoCo's own stepping (:mod:`flexarm_mj.engines.mj_step`)."""

    #: The compiled :class:`~flexarm_mj.engines.mujoco_arm.MujocoArm` (model, data, state map S, ctrl_sel).
    arm: Any


class HeldPlant(Protocol):
    """Capability ``"held"``: advance under a drive's hold between the samples of a sampled law
    (:mod:`flexarm_mj.engines.sampled`)."""

    #: Options of the plant's between-sample integrator (name → :class:`Option`), accepted by the
    #: ``sampled`` stepper on this plant.
    HELD_OPTIONS: ClassVar[dict]

    def held_stepper(self, law, sch, options: dict):
        """The Python loop's held stepper: ``start(x0)``, ``state()``, ``apply(k, hold)``,
        ``advance(j, n)``, ``info()`` (optional ``check(t, x)``)."""

    def compiled_unsupported(self, law, sch, options: dict) -> str:
        """Why the run has no compiled loop on this plant ("" when it has one)."""

    def compiled_run(self, law, sch, x0, options: dict) -> tuple:
        """``(run, info)``: the compiled loop's records (see :mod:`flexarm_mj.engines.compiled_loop`)
        and its info entries."""


#: Capability name → its protocol.
PROTOCOLS = {"ivp": IvpPlant, "symbolic": SymbolicPlant, "mj_step": MjStepPlant, "held": HeldPlant}


def protocol_members(protocol) -> tuple:
    """Every member a protocol declares (its annotated attributes, then its methods), in order."""
    names = list(protocol.__dict__.get("__annotations__", {}))
    names += [k for k, v in vars(protocol).items() if callable(v) and not k.startswith("_")]
    return tuple(dict.fromkeys(names))


class Plant:
    """Base of the plants (contract in the module docstring)."""

    NAME = ""
    MODELS: tuple = ()
    OPTIONS: dict = {}
    CAPABILITIES: tuple = ()

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        for cap in cls.CAPABILITIES:
            if cap not in PROTOCOLS:
                raise TypeError(f"plant {cls.__name__}: unknown capability {cap!r} (known: {', '.join(PROTOCOLS)})")
            # instance attributes set in __init__ (e.g. ``arm``) are declared by annotation on the class
            missing = [m for m in protocol_members(PROTOCOLS[cap])
                       if not hasattr(cls, m) and m not in getattr(cls, "__annotations__", {})]
            if missing:
                raise TypeError(f"plant {cls.__name__} offers {cap!r} without {', '.join(missing)} "
                                f"(protocol {PROTOCOLS[cap].__name__})")

    def offers(self, capability: str) -> bool:
        return capability in self.CAPABILITIES

    def info(self) -> dict:
        """Entries the plant adds to every run's ``info``."""
        return {}

    def messages(self):
        """Context manager around a run (e.g. a plant's own warning text joining an error)."""
        return contextlib.nullcontext()

    def check_warnings(self, t: float, x) -> None:
        """Raise :func:`failure` if the plant warned during the run (t [s], x (8,) the last state)."""

    def reset(self) -> None:
        """Forget a failed run's state before a fallback reruns it."""


class Stepper:
    """Base of the steppers (contract in the module docstring)."""

    NAME = ""
    NEEDS = ""
    SAMPLED = False
    OPTIONS: dict = {}

    def options(self, plant_class) -> dict:
        return {**self.OPTIONS, **plant_class.OPTIONS}

    def unsupported(self, plant, case, law) -> str:
        return ""

    def refused(self, law, options: dict) -> str:
        """Why the checked ``options`` (every declared one, defaults filled in) cannot run ``law`` on
        this path, known before the run ("" when they can): :func:`flexarm_mj.engines.plan` raises it."""
        return ""

    def run(self, plant, case, law, duration: float, **options) -> Trajectory:
        raise NotImplementedError
