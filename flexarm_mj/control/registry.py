"""One registry of the controllers: name → factory, the cases and models it runs with, its options.

``make_controller``, :func:`flexarm_mj.simulate`, :func:`flexarm_mj.analyze`, the sweeps and the
command line all consult :data:`REGISTRY`; a new controller is one :class:`Entry` here (and is
then covered by the contract test). Its options are declared once, as :class:`Option` (default,
check, a one-line doc with the unit): ``make_controller`` checks them and fills their defaults,
and the command line makes a ``--name`` flag of each (:func:`flexarm_mj.cli.flags.add_law_flags`).

The factories import their law's module when called, so importing this module (the command
line's parser and ``--help``) loads no design code (SciPy, python-control, CasADi).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.drive import DriveParams, SplitDrive
from flexarm_mj.hardware.motor import DCMotorParams
from flexarm_mj.hardware.sensors import DEFAULT_COUNTS, Sensors
from flexarm_mj.model.options import Option, one_of

if TYPE_CHECKING:
    from flexarm_mj.model.dynamics import ModelSpec
    from flexarm_mj.model.params import ArmParams

__all__ = ["Entry", "REGISTRY", "PAPER_CASES", "LAB_RATE", "register", "load_plugins", "PAPER_CONTROLLERS", "EXTRA_CONTROLLERS", "make_controller", "check_compatible",
           "default_controllers", "motor_applies"]


@dataclass(frozen=True)
class Entry:
    """A registered controller.

    Attributes
    ----------
    name : str
    factory : callable
        ``factory(K, design, params, spec, reference, **options)`` → a control law; ``options``
        holds every declared option, given or default (checked by :func:`make_controller`).
    cases : tuple of str
        Cases it runs with.
    models : tuple of str
        Models ("corrected", "printed") it is designed for.
    options : dict[str, Option]
        Its keyword options beyond the common ones of :func:`make_controller`, each an
        :class:`~flexarm_mj.model.options.Option` (default, check, one-line doc with the unit).
    paper : bool
        One of the paper's three controllers.
    summary : str
        One line for ``--help`` and the docs.
    sampled : bool
        A digital (sampled) law: the engines run it sample by sample (see
        :mod:`flexarm_mj.control.digital`).
    """

    name: str
    factory: Callable
    cases: tuple
    models: tuple
    options: dict = field(default_factory=dict)
    paper: bool = False
    summary: str = ""
    sampled: bool = False

    def __post_init__(self):
        if not isinstance(self.options, dict) or not all(
                isinstance(k, str) and isinstance(o, Option) for k, o in self.options.items()):
            raise ParameterError(f"Entry {self.name!r}: options must be a dict of name → Option, "
                                 f"got {self.options!r}")


def motor_applies(controller: str, case: str) -> bool:
    """Whether ``controller``'s ``motor`` option (motor 2's voltage source, a DCMotorParams) applies on ``case``.

    It does on a case whose reference regulates link 1 only (case 3, where motor 2 runs from its
    voltage source); elsewhere a controller that declares it (``lab``) refuses it.
    """
    from flexarm_mj.model.cases import RegulateLink1Reference, get_case

    return "motor" in REGISTRY[controller].options and isinstance(get_case(case).reference, RegulateLink1Reference)


def _integral_sign(K, integral_sign):
    if integral_sign == "auto":
        return np.sign(np.mean(np.diag(K[:, [0, 2]])))
    if integral_sign in ("+", "-"):
        return 1.0 if integral_sign == "+" else -1.0
    raise ParameterError(f"integral_sign must be 'auto', '+' or '-', got {integral_sign!r}")


def _pd(K, design, params, spec, reference):
    from flexarm_mj.control.linear import Controller

    return Controller(name="pd", K=K, params=params, model=spec, design=design)


def _pd_ff(K, design, params, spec, reference, feedforward):
    from flexarm_mj.control.linear import Controller

    return Controller(name="pd_ff", K=K, feedforward=feedforward, params=params, model=spec, design=design)


def _pid_ff(K, design, params, spec, reference, feedforward, integral_sign):
    from flexarm_mj.control.design import PAPER_KI
    from flexarm_mj.control.linear import Controller

    return Controller(name="pid_ff", K=K, Ki=_integral_sign(K, integral_sign) * PAPER_KI, feedforward=feedforward,
                      params=params, model=spec, design=design)


def _gc(K, design, params, spec, reference):
    from flexarm_mj.control.gc import GravityCompensation

    return GravityCompensation("gc", K, params, design)


def _flat(K, design, params, spec, reference):
    from flexarm_mj.control.flat import FlatTracking

    if reference is None:
        raise ParameterError("controller 'flat' needs the case reference (reference=...)")
    return FlatTracking("flat", K, reference, params, design)


def _voltage(K, design, params, spec, reference, motor):
    from flexarm_mj.control.voltage import VoltageDrive

    return VoltageDrive("voltage", K, motor or DCMotorParams(), params, design)


#: The lab controller's sample rate [Hz] (the default of its option ``rate``).
LAB_RATE = 1000.0


def _lab(K, design, params, spec, reference, rate, i_max, V_max, encoder_counts, noise, seed, start_time, delay,
         drive, design_params, margin, start_pose, motor, velocity_cutoff, structure):
    """The lab controller (:mod:`flexarm_mj.control.lab`; case 3: :mod:`flexarm_mj.control.lab_case3`, motor 2
    on the voltage source ``motor``): options in SI units (rate [Hz], limits [A], [V]).

    ``structure``: "integral" (the default on cases 1 and 2: Kalman filter, link-error integrals,
    :mod:`flexarm_mj.control.lab_observer`) or "static" (the filtered-difference LQR; case 3's only
    structure). ``delay`` (one sample of computation delay): default True with "integral", False
    with "static" (the static design as it was)."""
    from flexarm_mj.control.lab import STRUCTURES, LabLaw, planned_design     # scipy.signal, python-control: ~0.7 s
    from flexarm_mj.control.lab_case3 import LabCase3Law, design_link1
    from flexarm_mj.model.cases import BlendedReference, RegulateLink1Reference

    if reference is None:
        raise ParameterError("controller 'lab' needs the case reference (reference=...)")
    drive = drive or DriveParams()
    changes = {k: v for k, v in (("i_max", i_max), ("V_max", V_max)) if v is not None}
    drive = drive.replace(**changes) if changes else drive
    sensors = Sensors(counts=encoder_counts, noise=noise, seed=seed)
    if velocity_cutoff is not None:
        sensors = sensors.replace(velocity_cutoff=velocity_cutoff)
    ref = BlendedReference(reference, tuple(float(a) for a in start_pose), start_time)
    if isinstance(reference, RegulateLink1Reference):         # case 3: motor 2 is the voltage source
        if structure == "integral":
            raise ParameterError("structure 'integral' applies to cases 1 and 2 only (case 3's lab law is 'static')")
        delay = bool(delay)
        split = SplitDrive(drive, motor or DCMotorParams())
        lab_design = design_link1(design_params or params, ref, drive, split.motor, sensors.replace(seed=0), rate,
                                  float(margin))
        return LabCase3Law(law=None, reference=ref, rate=rate, drive=split, sensors=sensors, delay=delay,
                           params=design_params or params, lab_design=lab_design)
    if motor is not None:
        raise ParameterError("option 'motor' (motor 2's voltage source) applies to case3 only")
    structure = structure or STRUCTURES[0]
    delay = (structure == "integral") if delay is None else bool(delay)
    # the design does not depend on the noise seed: one cached design serves every seed; nor on the
    # current loop's model: it models the loop's command response, the lag, which the PI loop shares
    plan, lab_design = planned_design(design_params or params, ref, drive.replace(current_loop="lag"),
                                      sensors.replace(seed=0), rate,
                                      bool(delay), float(margin), structure)
    return LabLaw(law=None, reference=ref, rate=rate, drive=drive, sensors=sensors, delay=delay, plan=plan,
                  lab_design=lab_design, structure=structure)


def _by_factory(name, value):
    """The check of an option whose value the factory (or the class it builds) checks itself,
    with the one message of that check."""
    return value


def _instance(cls):
    """None (the class's defaults) or an instance of ``cls``."""
    def check(name, value):
        if value is not None and not isinstance(value, cls):
            raise ParameterError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")
        return value

    return check


def _rate(name, value):
    from flexarm_mj.control.digital import check_rate

    return check_rate(value)


def _structure(name, value):
    from flexarm_mj.control.lab import STRUCTURES

    if value is not None and value not in STRUCTURES:
        raise ParameterError(f"structure must be one of {', '.join(STRUCTURES)}, got {value!r}")
    return value


def _delay(name, value):
    if value is not None and not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"delay must be True or False, got {value!r}")
    return value


def _margin(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < 1:
        raise ParameterError(f"margin must be a number in [0, 1), got {value!r}")
    return value


def _feedforward(name, value):
    from flexarm_mj.control.linear import FEEDFORWARDS

    return one_of(*FEEDFORWARDS)(name, value)


PAPER_CASES = ("case1", "case2")
_FEEDFORWARD = Option("physical", _feedforward, "reading of the Eq. 14 feedforward: physical, eq14 or eq14_minv")
_MOTOR = Option(None, _instance(DCMotorParams), "motor 2's voltage source (DCMotorParams; None: its defaults)")
_LAB_OPTIONS = {
    "rate": Option(LAB_RATE, _rate, "sample rate [Hz]"),
    "i_max": Option(None, _by_factory, "drive current limit [A] (None: the drive's, 30)"),
    "V_max": Option(None, _by_factory, "drive voltage limit [V] (None: the drive's, 48)"),
    "encoder_counts": Option(DEFAULT_COUNTS, _by_factory, "encoder counts per revolution (None: ideal sensors)"),
    "noise": Option(0.0, _by_factory, "encoder noise σ [counts]"),
    "seed": Option(0, _by_factory, "noise seed"),
    "start_time": Option(3.0, _by_factory, "smooth start: blend from rest into the reference [s]"),
    "delay": Option(None, _delay, "one sample of computation delay (None: True with 'integral')"),
    "structure": Option(None, _structure, "'integral' or 'static' (None: integral on cases 1, 2)"),
    "drive": Option(None, _instance(DriveParams), "the drives (DriveParams; None: its defaults, the current loop simulated)"),
    "margin": Option(0.1, _margin, "the design's margin to the limits, in [0, 1)"),
    "start_pose": Option((0.0, 0.0, 0.0, 0.0), _by_factory, "the rest pose the smooth start leaves [rad]"),
    "motor": _MOTOR,
    "velocity_cutoff": Option(None, _by_factory, "cutoff of the encoders' velocity filter [Hz] (None: 10)"),
}

#: Every controller, by name.
REGISTRY: dict[str, Entry] = {e.name: e for e in (
    Entry("pd", _pd, PAPER_CASES, ("corrected", "printed"), paper=True, summary="the paper's PD: LQR state feedback"),
    Entry("pd_ff", _pd_ff, PAPER_CASES, ("corrected", "printed"), {"feedforward": _FEEDFORWARD}, paper=True,
          summary="PD + feedforward (Eq. 14; reading set by feedforward=)"),
    Entry("pid_ff", _pid_ff, PAPER_CASES, ("corrected", "printed"),
          {"feedforward": _FEEDFORWARD,
           "integral_sign": Option("auto", one_of("auto", "+", "-"), "sign of the paper's integral gains: auto, + or -")},
          paper=True, summary="PID + feedforward (the paper's integral gains)"),
    Entry("gc", _gc, PAPER_CASES, ("corrected",), summary="LQR with elastic-joint gravity compensation (no steady sag)"),
    Entry("flat", _flat, PAPER_CASES, ("corrected",), summary="stable-inversion tracking feedforward + LQR"),
    Entry("voltage", _voltage, ("case3",), ("corrected",), {"motor": _MOTOR},
          summary="case 3: link 1 regulated, motor 2 voltage-driven (energy-limited source)"),
    Entry("lab", _lab, (*PAPER_CASES, "case3"), ("corrected",), _LAB_OPTIONS, sampled=True,
          summary="buildable: 1 kHz digital LQR within i_max/V_max, encoders, smooth start, flat feedforward "
                  "(case3: link 1 only, motor 2 on its voltage source)"),
)}
PAPER_CONTROLLERS = tuple(n for n, e in REGISTRY.items() if e.paper)


_PLUGINS_LOADED: set = set()


def load_plugins() -> None:
    """Import the modules named in ``FLEXARM_MJ_PLUGINS`` (comma-separated), once each: laws of a
    user's own that :func:`register` themselves, in every process that looks a controller up (the
    command line, a sweep's workers). :class:`ParameterError` names a module that cannot be imported."""
    import importlib
    import os

    for name in filter(None, (s.strip() for s in os.environ.get("FLEXARM_MJ_PLUGINS", "").split(","))):
        if name in _PLUGINS_LOADED:
            continue
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise ParameterError(f"FLEXARM_MJ_PLUGINS names {name!r}, which cannot be imported: {exc}") from None
        _PLUGINS_LOADED.add(name)


def register(entry: Entry) -> Entry:
    """Add a controller of your own to :data:`REGISTRY` (``docs/extending.md``); returns ``entry``.

    From then on it is a name like any other: ``simulate``, the command line (``--controller``),
    sweeps and the contract tests see it. For processes the package starts itself (the sweep's
    Dask workers, the command line), put the module that calls ``register`` in the environment
    variable ``FLEXARM_MJ_PLUGINS`` (comma-separated module names, see :func:`load_plugins`).

    Raises
    ------
    ParameterError
        ``entry`` is not an :class:`Entry`, or its name is registered already.
    """
    if not isinstance(entry, Entry):
        raise ParameterError(f"register needs an Entry, got {type(entry).__name__}")
    if entry.name in REGISTRY:
        raise ParameterError(f"controller {entry.name!r} is registered already")
    REGISTRY[entry.name] = entry
    return entry
EXTRA_CONTROLLERS = tuple(n for n, e in REGISTRY.items() if not e.paper)
_COMMON = ("gain", "point", "design_params", "reference", "current_limit")


def default_controllers(case: str) -> list[str]:
    """The controllers run when the user names none: the paper's three, or those of a case they don't cover."""
    load_plugins()
    paper = [n for n in PAPER_CONTROLLERS if case in REGISTRY[n].cases]
    return paper or [n for n, e in REGISTRY.items() if case in e.cases and not e.sampled]


def check_compatible(name: str, case: str | None = None, model: str | None = None) -> Entry:
    """The :class:`Entry` of ``name``; :class:`ParameterError` if unknown or not for ``case``/``model``."""
    load_plugins()
    if not isinstance(name, str) or name not in REGISTRY:
        raise ParameterError(f"unknown controller {name!r}; choose from {', '.join(REGISTRY)}")
    e = REGISTRY[name]
    if case is not None and case not in e.cases:
        users = [n for n, x in REGISTRY.items() if case in x.cases]
        raise ParameterError(f"controller {name!r} runs with {' or '.join(e.cases)} only; {case} runs with "
                             f"{', '.join(users)}")
    if model is not None and model not in e.models:
        raise ParameterError(f"controller {name!r} is built on the {' or '.join(e.models)} model only, not {model!r}")
    return e


def make_controller(name: str, params: ArmParams | None = None, model: str | ModelSpec = "corrected",
                    *, gain: str = "lqr", point: str = "printed_A_theta2_pi2",
                    design_params: ArmParams | None = None, reference=None, current_limit=None, **options):
    """Build a registered controller (see :data:`REGISTRY`).

    Parameters
    ----------
    name : str
        A key of :data:`REGISTRY`: the paper's ``pd``, ``pd_ff``, ``pid_ff``; beyond it ``gc``
        (gravity compensation), ``flat`` (stable-inversion tracking), ``voltage`` (case 3), ``lab``
        (the buildable digital controller; its options: ``rate`` [Hz], ``i_max`` [A], ``V_max``
        [V], ``encoder_counts`` (None: ideal sensors), ``noise`` [counts σ], ``seed``,
        ``velocity_cutoff`` [Hz] (the encoders' velocity filter, default 10), ``start_time`` [s],
        ``delay``, ``drive`` (DriveParams; its current loop is simulated unless ``lag=False``),
        ``margin``, ``start_pose``; on case 3 also ``motor``, motor 2's voltage source).
    params : ArmParams, optional
        Plant parameters (used by feedforwards). Default Table 1.
    model : "corrected", "printed" or ModelSpec
        Model the LQR is designed on and whose p_ij the Eq. 14 feedforward uses.
    gain : {"lqr", "paper"}
        ``"lqr"``: design K with :func:`flexarm_mj.control.design.design_lqr` (checked). ``"paper"``:
        Eq. 18 as printed, in the paper's own law U = K e with e = x_ref − x (K = PAPER_K); it
        stabilises the printed model only (see ``docs/errata.md``). Beyond-the-paper controllers
        take ``"lqr"`` only.
    point : str
        Linearisation point (see :data:`flexarm_mj.control.design.OPERATING_POINTS`).
    design_params : ArmParams, optional
        Parameters the LQR is designed with (default Table 1, as the paper reports one K).
    reference : Reference, optional
        The case's reference (``flat`` differentiates the link reference).
    current_limit : float or (2,) array, optional
        Clip the currents to ±limit [A] (:class:`~flexarm_mj.control.saturation.Saturated`).
    **options
        Per-controller options (:attr:`Entry.options`, each checked and defaulted by its
        declaration): ``feedforward`` ({"physical", "eq14",
        "eq14_minv"}), ``integral_sign`` ({"auto", "+", "-"}), ``motor`` (DCMotorParams).
    """
    from flexarm_mj.control.design import PAPER_K, design_lqr
    from flexarm_mj.control.saturation import Saturated
    from flexarm_mj.model.dynamics import resolve_model
    from flexarm_mj.model.params import ArmParams

    spec = resolve_model(model)
    entry = check_compatible(name)
    if spec.name not in entry.models:
        raise ParameterError(f"controller {name!r} is built on the {' or '.join(entry.models)} model only")
    for key in options:
        if key not in entry.options:
            other = [n for n, e in REGISTRY.items() if key in e.options]
            raise ParameterError(f"option {key!r} does not apply to controller {name!r}"
                                 + (f" (it applies to {', '.join(other)})" if other else ""))
    # every declared option reaches the factory: the given ones checked, the others at their default
    options = {k: (o.check(k, options[k]) if k in options else o.default) for k, o in entry.options.items()}
    params = params or ArmParams()
    if entry.sampled:
        if current_limit is not None:
            raise ParameterError(f"controller {name!r} has its own drive limits: use i_max= (not current_limit=)")
        if gain != "lqr":
            raise ParameterError(f"controller {name!r} is designed by its own procedure (gain='lqr' only)")
        return entry.factory(None, None, params, spec, reference, design_params=design_params, **options)
    if gain == "lqr":
        design = design_lqr(design_params or ArmParams(), spec, point)
        K = design.K
    elif gain == "paper":
        if not entry.paper:
            raise ParameterError(f"controller {name!r} is built with the LQR gain (gain='lqr')")
        design, K = None, PAPER_K.astype(float)
    else:
        raise ParameterError(f"unknown gain {gain!r}; choose 'lqr' or 'paper'")
    ctrl = entry.factory(K, design, params, spec, reference, **options)
    return Saturated(ctrl, current_limit) if current_limit is not None else ctrl
