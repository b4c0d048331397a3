"""``controller="lab"``: a digital LQR designed within the drives' limits, with the ``flat`` feedforward.

The law, at each sample t_k (period h = 1/rate)::

    i_k = u*(t_k + h/2) + K (x*(t_k) − x̂_k)

x*(t) and u*(t) are the stable-inversion reference of :class:`~flexarm_mj.control.flat.FlatTracking`
(the link reference, its transmission torque τs*, the deflection δ with ks δ + bs δ̇ = τs*, the
motor angles θ* + δ and the feedforward current); at rest this is the ``gc`` shift θM* = θ* + g/ks
with the holding current g/kt. u* is taken at mid-interval, the second-order approximation of the
interval mean a zero-order hold should deliver. K is a discrete LQR on the zero-order-hold model
(``control.c2d``, ``control.dlqr``) of the arm linearised at the case-1 equilibrium; with a
one-sample delay the model is augmented with the held current and the feedforward shifted.

Design procedure (:func:`design_lab`, the search of :mod:`.lab_search`): Q = w·Q0, R = I, with
Q0 = diag(1e5, 1, 1e5, 1, 1e3, 0.01, 1e3, 0.01) (the soft design of FIELD-NOTES). The planned
current |u*(t)| and voltage R|u*| + ke|θ̇M*| over the horizon are computed first; the feedback's
worst case from the sensors is the ℓ1 gain of the sampled loop from reading errors to currents
times the encoders' error bound ε (:func:`~flexarm_mj.control.digital.noise_gain`,
:meth:`~flexarm_mj.hardware.sensors.Sensors.error_bound`) — the noise moves the arm, and the
controller answers that motion too. w is the largest value in [1e-3, 1e6] (bisection on log w)
for which planned + feedback ≤ (1 − margin) · limit for both i_max and V_max on both motors (with
the current loop simulated, ``DriveParams(lag=True)``, the default, the voltage bound also carries
L ωc times the ℓ1 bound of the sample-to-sample current step the sensors cause: the current loop's
L di/dt), and the loop is also stable (spectral radius < 1) on the ZOH models linearised at the
rest pose and with link 2 at 0, π, −π/2 (the design pose is π/2), and with M2, ks or bs off by
±10 % at θ2 = ±π/2: a high-gain design on one inertia M(θ2) or one stiffness oscillates at the
sample rate on another. If even w → 0 does not fit, :class:`ParameterError` names the limit and
the value it would need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from flexarm_mj.model import dynamics
from flexarm_mj.control.design import linearize
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.hardware.sensors import Sensors
from flexarm_mj.names import POS
from flexarm_mj.model.params import ArmParams
from flexarm_mj.control.digital import DigitalLoop, SampleForm
from flexarm_mj.control.flat import FlatTracking
from flexarm_mj.control.lab_search import Budget, LabDesign, LoopModel, search_weight

__all__ = ["Q0", "STRUCTURES", "command_form", "observer_form", "NUMPY_OPS", "DeflectionStep", "deflection_step", "Plan", "design_lab", "planned_design", "cached_designs", "adopt_designs", "LabLaw",
           "CHECK_POSES", "MISMATCH", "POSE_TOLERANCE", "visited_poses"]

#: The law's structures: "integral" (Kalman filter, link-error integrals, anti-windup;
#: :mod:`.lab_observer`), the default, and "static" (the filtered-difference LQR of this module).
STRUCTURES = ("integral", "static")

#: Relative state weights of the lab LQR (scaled by w).
Q0 = np.diag([1e5, 1.0, 1e5, 1.0, 1e3, 0.01, 1e3, 0.01])


@dataclass(frozen=True)
class DeflectionStep:
    """The planned transmission deflection, ks δ + bs δ̇ = τ, advanced exactly over one step h [s].

    δ(t + h) = φ δ(t) + b0 τ(t) + b1 τ(t + h) for τ linear over the step (the plan's grid), with
    φ = e^{−ks h/bs}; for τ held over the step (the case-3 law's sample) b0 + b1 = (1 − φ)/ks,
    :meth:`held`. The time constant bs/ks is 1.1 s at Table 1, so the deflection is a filter, not a
    static ratio.

    Attributes
    ----------
    ks : float
        Stiffness [N m/rad].
    phi : float
        e^{−ks h/bs}.
    b0, b1 : float
        Weights [rad/(N m)] of τ at the start and the end of the step (τ linear over it).
    """

    ks: float
    phi: float
    b0: float
    b1: float

    def held(self, d: float, tau: float) -> float:
        """δ [rad] one step after δ = d [rad] with τ [N m] held over the step."""
        return self.phi * d + (1.0 - self.phi) * tau / self.ks


def deflection_step(ks: float, bs: float, h: float) -> DeflectionStep:
    """The exact one-step discretisation of ks δ + bs δ̇ = τ (:class:`DeflectionStep`), ks [N m/rad],
    bs [N m s/rad] > 0, h [s] > 0."""
    a = ks / bs
    i1 = -np.expm1(-a * h) / a               # ∫0^h e^{−a s} ds
    i2 = 1.0 / a - i1 / (a * h)              # ∫0^h e^{−a (h − s)} s/h ds
    return DeflectionStep(ks, math.exp(-a * h), (i1 - i2) / bs, i2 / bs)


class Plan:
    """The planned motion: x*(t), the feedforward u*(t), from the flat inversion of ``reference``.

    The deflection obeys ks δ + bs δ̇ = τs*(t), δ(0) = τs*(0)/ks. It is integrated exactly for
    τs* piecewise linear on a grid of ``step`` (5e-4 s; error O(step² τ̈s*/ks), ≈5e-10 rad on case
    2; :func:`deflection_step`) by one linear recursion (``scipy.signal.lfilter``) and interpolated
    linearly; the grid is extended on demand.
    """

    def __init__(self, reference, params: ArmParams, horizon: float = 20.0, step: float = 5e-4):
        self.flat = FlatTracking("plan", np.zeros((2, 8)), reference, params)
        self.reference = reference
        self.params = params
        self.step = step
        self._t = self._d = None
        #: blocks of samples evaluated by the laws on this plan (:meth:`LabLaw.planned`)
        self.sampled: dict = {}
        self._extend(horizon)

    def _extend(self, T):
        p = self.params
        t = np.arange(0.0, T + 2 * self.step, self.step)
        tau = self.flat.link_torque(t)[3]
        ds = deflection_step(p.ks, p.bs, self.step)
        phi, b0, b1 = ds.phi, ds.b0, ds.b1
        d0 = tau[0] / p.ks
        # δ[n+1] = φ δ[n] + b0 τ[n] + b1 τ[n+1]
        d = np.empty_like(tau)
        for m in range(2):
            zi = lfilter_zi_state(phi, b1, b0, d0[m], tau[0, m])
            d[:, m] = lfilter([b1, b0], [1.0, -phi], tau[:, m], zi=zi)[0]
        self._t, self._d = t, d

    def delta(self, t) -> np.ndarray:
        """Deflection δ(t) (N, 2) [rad] at times t (N,) [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        if t.max() > self._t[-1]:
            self._extend(max(2.0 * self._t[-1], float(t.max()) + 1.0))
        return np.column_stack([np.interp(t, self._t, self._d[:, m]) for m in range(2)])

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """x*(t) (N, 8) [rad, rad/s] and u*(t) (N, 2) [A] at times t (N,) [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        return self.flat.full_reference(t, self.delta(t))


def lfilter_zi_state(phi, b1, b0, d0, tau0):
    """Initial filter state so that ``lfilter([b1, b0], [1, −φ])`` outputs δ[0] = d0 first."""
    # direct form II transposed: y[0] = b1 x[0] + zi  ⇒  zi = d0 − b1 τ[0]
    return np.array([d0 - b1 * tau0])


#: Poses (θ1, θ2) [rad] at which the design must also be stable: the rest pose and link 2 around
#: the circle at the case-1 link-1 angle (the cases visit all of them).
CHECK_POSES = ((0.0, 0.0), (np.pi / 3, 0.0), (np.pi / 3, np.pi), (np.pi / 3, -np.pi / 2), (np.pi / 3, np.pi / 2))


#: Parameters whose ±10 % error the design must tolerate (stable at the last two poses).
MISMATCH = ("M2", "ks", "bs")


def _zoh_model(params: ArmParams, period: float, delay: bool, pose=(np.pi / 3, np.pi / 2)):
    import control  # ~2 s at first import

    x_op, u_op = dynamics.static_state(pose[0], pose[1], params)
    A, B = linearize(params, x_op, u_op, include_gravity=True)
    sysd = control.c2d(control.ss(A, B, np.eye(8), np.zeros((8, 2))), period, "zoh")
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    if delay:
        Ad = np.block([[Ad, Bd], [np.zeros((2, 10))]])
        Bd = np.vstack([np.zeros((8, 2)), np.eye(2)])
    return Ad, Bd


def planned_design(params: ArmParams, reference, drive: DriveParams, sensors: Sensors, rate: float,
                   delay: bool = False, margin: float = 0.1, structure: str = "static"):
    """(:class:`Plan`, the design) for hashable settings, cached (the report reuses designs):
    :func:`design_lab` for ``structure="static"``, :func:`design_observer` for "integral".

    Both designs see the drive through its limits, armature (R, L, ke), current-loop lag
    (:attr:`~flexarm_mj.hardware.drive.DriveParams.lag_mask`, ``wc``) and ``step_volts`` only: a drive
    without a lag (voltage mode, or ``lag=False``) is designed as the current-mode drive without one,
    so both share one cached design (the same search inputs, the same design bit for bit)."""
    if drive.lag_mask is None:
        drive = drive.replace(mode="current", lag=False)
    return _planned_design(params, reference, drive, sensors, rate, delay, margin, structure)


#: The designs this process made or adopted, by their settings (least recently used first), at most
#: :data:`_DESIGNS_KEPT` of them.
_DESIGNS: dict = {}
_DESIGNS_KEPT = 32


def _planned_design(params, reference, drive, sensors, rate, delay, margin, structure):
    key = (params, reference, drive, sensors, rate, delay, margin, structure)
    hit = _DESIGNS.pop(key, None)
    if hit is None:
        plan = Plan(reference, params)
        hit = plan, (design_observer(params, plan, drive, sensors, rate, delay, margin) if structure == "integral"
                     else design_lab(params, plan, drive, sensors, rate, delay, margin))
        if len(_DESIGNS) >= _DESIGNS_KEPT:
            _DESIGNS.pop(next(iter(_DESIGNS)))
    _DESIGNS[key] = hit
    return hit


def cached_designs() -> list:
    """The designs :func:`planned_design` holds in this process, [(settings, (plan, design)), …]
    (picklable): a sweep's driver ships the design its spec check made to its workers
    (:func:`adopt_designs`), so that a Monte-Carlo designed once is designed once, not once more per
    worker (the integral design takes ~20 s of one core)."""
    return list(_DESIGNS.items())


def adopt_designs(items) -> None:
    """Hold the designs ``items`` (from :func:`cached_designs` of another process) as if made here.
    The caller vouches that they were made as this process would make them (the same package and
    one BLAS thread, :data:`flexarm_mj.sweep.runner.WORKER_ENV`: the thread count changes a design's
    last bits)."""
    for key, hit in items:
        _DESIGNS.pop(key, None)
        if len(_DESIGNS) >= _DESIGNS_KEPT:
            _DESIGNS.pop(next(iter(_DESIGNS)))
        _DESIGNS[key] = hit


def _budget(plan, drive, h, margin, horizon):
    t = np.arange(0.0, horizon + 0.5 * h, h) + 0.5 * h
    xs, uff = plan.at(t)
    return Budget(current=np.abs(uff), emf=drive.back_emf(np.abs(xs[:, [5, 7]])), R=drive.R, i_max=drive.i_max,
                  V_max=drive.V_max, margin=margin, step_volts=drive.step_volts, hint=" (or a longer start_time)")


def design_observer(params: ArmParams, plan: Plan, drive: DriveParams, sensors: Sensors, rate: float,
                    delay: bool = True, margin: float = 0.1, horizon: float = 20.0):
    """The ``structure="integral"`` design (:func:`flexarm_mj.control.lab_observer.search`): the
    targets of :data:`~flexarm_mj.control.targets.LAB_TARGETS` on the nominal model at the design
    pose and at the :data:`CHECK_POSES` the plan visits after its start (:func:`visited_poses`; the
    rest pose it starts from: stable), and at the corners of the ±20 % box on ks, bs, M2, ka, bv;
    the drive budget of :func:`design_lab`; an internal model of the plan's reference period when it
    has one (:func:`~flexarm_mj.control.lab_observer.harmonics_of`); the chatter target preferred
    (``chatter="prefer"``). Why only the visited poses: on case 1, which holds the design pose, the
    targets at poses it never reaches ((π/3, 0), (π/3, π), (π/3, −π/2)) and at its start pose were
    what bound the search (w = 10: PM 45.0° at (0, 0) with ρ = 10, 40.3° with ρ = 1), forcing the fast filter whose
    quantisation chatter is 3.4 V; docs/lab_integral.md has the measurement. Arguments as
    :func:`design_lab`."""
    from flexarm_mj.control.lab_observer import harmonics_of, search

    h = 1.0 / rate
    budget = _budget(plan, drive, h, margin, horizon)
    poses, start = visited_poses(plan, CHECK_POSES[:-1], h, horizon)
    return search(params, Q0, h, drive, delay, sensors, budget, poses=poses, stable_poses=start,
                  harmonics=harmonics_of(plan.reference), chatter="prefer")


#: How close [rad] (|Δθ1| + |Δθ2| with Δθ2 wrapped to (−π, π]) the plan's links must come to a check
#: pose for the pose to count as visited (:func:`visited_poses`).
POSE_TOLERANCE = 0.05


def visited_poses(plan: Plan, poses, h: float, horizon: float, tol: float = POSE_TOLERANCE) -> tuple[tuple, tuple]:
    """(the poses of ``poses`` the plan visits after its start blend, the rest pose it starts from
    when that is not one of them): the first must meet the loop targets, the second only be stable.

    The plan's link angles are sampled every h [s] over [start blend's end, horizon] (the blend's
    ``duration`` of a :class:`~flexarm_mj.model.cases.BlendedReference`, else 0); a pose (θ1, θ2)
    [rad] counts as visited within ``tol`` (:data:`POSE_TOLERANCE`). Case 2 (link 2 rotating)
    visits every pose around the circle at θ1 = π/3; case 1 holds the design pose and visits none
    of the others. The start pose (rest, where the blend leaves from) is passed through once: a loop
    there only needs to be stable (the start transient is measured in docs/lab_integral.md)."""
    ref = plan.reference
    t0 = float(getattr(ref, "duration", 0.0))
    xs, _ = plan.at(np.arange(t0, horizon + 0.5 * h, h))
    th1, th2 = xs[:, 0], xs[:, 2]
    visited = tuple(p for p in poses
                    if np.min(np.abs(th1 - p[0]) + np.abs(np.angle(np.exp(1j * (th2 - p[1]))))) <= tol)
    start = getattr(ref, "start", None)
    rest = () if start is None else ((float(start[0]), float(start[1])),)
    return visited, tuple(p for p in rest if p not in visited)


def design_lab(params: ArmParams, plan: Plan, drive: DriveParams, sensors: Sensors, rate: float,
               delay: bool = False, margin: float = 0.1, horizon: float = 20.0) -> LabDesign:
    """The largest LQR weight whose planned + worst-case feedback current fits the limits (module docstring).

    Parameters
    ----------
    params : ArmParams
        The model the controller is designed on.
    plan : Plan
    drive : DriveParams
    sensors : Sensors
    rate : float
        Sample rate [Hz].
    delay : bool
    margin : float
        Fraction of each limit kept free, in [0, 1).
    horizon : float
        Time span [s] over which the planned motion is checked.

    Raises
    ------
    ParameterError
        When the planned motion with the softest design does not fit: the message names the limit
        (i_max or V_max) and the value it would need.
    """
    h = 1.0 / rate
    budget = _budget(plan, drive, h, margin, horizon)
    budget.require()        # before the 18 models are built
    Ad, Bd = _zoh_model(params, h, delay)
    checks = [_zoh_model(params, h, delay, pose) for pose in CHECK_POSES]
    for name in MISMATCH:
        for f in (0.9, 1.1):
            pp = params.replace(**{name: f * getattr(params, name)})
            checks += [_zoh_model(pp, h, delay, pose) for pose in CHECK_POSES[-2:]]
    loop = LoopModel(Ad, Bd, Q0, tuple(checks), sensors, h, sensors.error_bound(h)[POS])
    return search_weight(loop, budget, rate)


def command_form(delay: bool, K, xs, uff, xhat, z, ns):
    """:meth:`LabLaw.command` on symbols (the compiled loop): (i_cmd (2,) [A], z after the sample).

    ``K`` is the gain as a symbol matrix (2, 8), with the delay (2, 10); ``xs`` = x*(t_k), ``uff`` the
    held feedforward, ``xhat``, ``z`` (the delayed current deviation) symbols; ``ns`` has ``mtimes``
    (CasADi). The same formula as :meth:`LabLaw.command`, which ``tests/test_compiled_loop.py`` checks.
    """
    if not delay:
        return uff + ns.mtimes(K, xs - xhat), z
    nu = ns.mtimes(K[:, :8], xs - xhat) - ns.mtimes(K[:, 8:], z)
    return uff + nu, nu


class _NumpyOps:
    """The few CasADi operations :func:`observer_form` uses, on numpy arrays."""

    mtimes = staticmethod(np.dot)
    fmin = staticmethod(np.minimum)
    fmax = staticmethod(np.maximum)

    @staticmethod
    def reshape(v, rows, cols):
        """CasADi's reshape: column-major."""
        return np.reshape(v, (rows, cols), order="F")


#: :func:`observer_form`'s operations on numpy (the Python loop).
NUMPY_OPS = _NumpyOps()


def observer_form(Ac, Bc, Cc, Dc, Ew, i_max, xs, uff, xhat, z, ns):
    """One sample of the ``structure="integral"`` law (:class:`~.lab_observer.Controller`): the
    contract shared by the Python loop (``ns`` = :data:`NUMPY_OPS`) and the compiled loops (``ns`` =
    casadi).

    Parameters
    ----------
    Ac (nz, nz), Bc (nz, 8), Cc (2, nz), Dc (2, 8), Ew (nz, 2)
        The controller's matrices.
    i_max : float
        The current limit [A] the delivered command is clipped to.
    xs : (8,)
        The plan x*(t_k) [rad, rad/s].
    uff : (2,)
        The held feedforward [A] (u* at mid-interval of the hold the command acts over).
    xhat : (8,)
        The measured state (only the four encoder angles are used: the rows of Bc, Dc on the
        velocities are zero).
    z : (nz,)
        The controller state ζ_k: the estimator's prior deviation and the two link-error integrals.

    Returns
    -------
    (i_cmd (2,) [A], ζ_{k+1} (nz,))
        i_cmd = clip(u* + ν, ±i_max), ν = Cc ζ + Dc e, e = x* − x̂; ζ_{k+1} = Ac ζ + Bc e + Ew (ν̄ − ν).
    """
    e = xs - xhat
    nu = ns.mtimes(Cc, z) + ns.mtimes(Dc, e)
    i_cmd = ns.fmin(ns.fmax(uff + nu, -i_max), i_max)
    z = ns.mtimes(Ac, z) + ns.mtimes(Bc, e) + ns.mtimes(Ew, i_cmd - uff - nu)
    return i_cmd, z


def _static_formula(form: SampleForm, k, xs, uff, xhat, z, ns):
    """The static structure's :class:`SampleForm` formula: :func:`command_form` with K (2, 8), or
    (2, 10) with the delay's state."""
    nk = dict(form.sizes)["K"] // 2
    return command_form(nk == 10, ns.reshape(k["K"], 2, nk), xs, uff, xhat, z, ns)


def _integral_formula(form: SampleForm, k, xs, uff, xhat, z, ns):
    """The integral structure's :class:`SampleForm` formula: :func:`observer_form` (Kalman filter,
    link-error integrals, anti-windup at the drive's ``i_max``)."""
    n = form.n_states
    return observer_form(ns.reshape(k["Ac"], n, n), ns.reshape(k["Bc"], n, 8), ns.reshape(k["Cc"], 2, n),
                         ns.reshape(k["Dc"], 2, 8), ns.reshape(k["Ew"], n, 2), k["i_max"], xs, uff, xhat, z, ns)


@dataclass
class LabLaw(DigitalLoop):
    """The lab controller in the digital loop (see the module docstring).

    Built by :func:`flexarm_mj.control.make_controller` ("lab"); ``design`` carries the margins.
    """

    plan: Plan | None = None
    lab_design: LabDesign | None = None
    name: str = "lab"
    #: "integral" (:mod:`.lab_observer`) or "static" (:func:`design_lab`), see :data:`STRUCTURES`.
    structure: str = "static"

    def __post_init__(self):
        super().__post_init__()
        self.name = "lab"
        self.design = self.lab_design
        self._block = (-1, None, None)

    _BLOCK = 4096
    #: Plan blocks kept per (period, delay): 64 blocks of 4096 samples, 262 s at 1 kHz (21 MB).
    _CACHED = 64

    def planned(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """x*(t_k) (8,) and the held feedforward (2,) [A] for the command computed at sample k.

        The plan is evaluated in vectorised blocks of samples (a Python loop per sample would cost
        more than MuJoCo's stepping), kept on the :class:`Plan` (the last :attr:`_CACHED` blocks):
        the laws of one cached design (:func:`planned_design`: every seed and every plant of a
        Monte-Carlo with the design on nominal parameters) evaluate it once.
        """
        b = k // self._BLOCK
        if self._block[0] != b:
            h = self.period
            key = (h, self.delay, b)
            cache = self.plan.sampled          # the plan is shared by its design's laws
            if key not in cache:
                t = (b * self._BLOCK + np.arange(self._BLOCK)) * h
                xs, _ = self.plan.at(t)
                _, uff = self.plan.at(t + (1.5 if self.delay else 0.5) * h)
                if len(cache) >= self._CACHED:
                    cache.pop(next(iter(cache)))
                cache[key] = (xs, uff)
            self._block = (b, *cache[key])
        j = k - b * self._BLOCK
        return self._block[1][j], self._block[2][j]

    def sample_inputs(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """x*(t_k) (n, 8) and the held feedforward (n, 2) [A] for samples k0 … k0 + n − 1: the values
        :meth:`planned` gives, from the same blocks (the compiled loop's inputs)."""
        xs, uff = np.empty((n, 8)), np.empty((n, 2))
        k = k0
        while k < k0 + n:
            b = k // self._BLOCK
            self.planned(k)
            j0, j1 = k - b * self._BLOCK, min(self._BLOCK, k0 + n - b * self._BLOCK)
            xs[k - k0:k - k0 + j1 - j0], uff[k - k0:k - k0 + j1 - j0] = self._block[1][j0:j1], self._block[2][j0:j1]
            k = b * self._BLOCK + j1
        return xs, uff

    def initial_state(self) -> np.ndarray:
        if self.structure == "integral":
            return np.zeros(self.lab_design.controller.n_states)
        return np.zeros(2 if self.delay else 0)

    def setup(self) -> dict:
        out = super().setup()
        out["design"] = self.lab_design.summary()
        out["structure"] = self.structure
        return out

    def sample_form(self) -> SampleForm | str:
        """The law's :class:`~flexarm_mj.control.digital.SampleForm`: :func:`observer_form` (integral
        structure) or :func:`command_form` (static) with this design's gains; a str when a subclass
        overrides :meth:`command`, :meth:`planned` or :meth:`start` (the form would not be its law)."""
        for name in ("command", "planned", "start"):
            if getattr(getattr(self, name, None), "__func__", None) is not getattr(LabLaw, name):
                return f"the law's {name}() is not LabLaw's (overridden): its compiled form would not be the law"
        if self.structure == "integral":
            c = self.lab_design.controller
            n = c.n_states
            return SampleForm("integral", n, (("Ac", n * n), ("Bc", n * 8), ("Cc", 2 * n), ("Dc", 16), ("Ew", n * 2)),
                              _integral_formula, {m: getattr(c, m) for m in ("Ac", "Bc", "Cc", "Dc", "Ew")})
        nk = 10 if self.delay else 8
        return SampleForm("static", 2 if self.delay else 0, (("K", 2 * nk),), _static_formula,
                          {"K": self.lab_design.K})

    def command(self, k, t, xhat, run):
        xs, uff = self.planned(k)
        if self.structure == "integral":
            c = self.lab_design.controller
            i_cmd, run.z = observer_form(c.Ac, c.Bc, c.Cc, c.Dc, c.Ew, self.drive.i_max, xs, uff, xhat, run.z, NUMPY_OPS)
            return i_cmd
        K = self.lab_design.K
        if not self.delay:
            return uff + K @ (xs - xhat)
        # delay: the command computed now is applied over [t + h, t + 2h); run.z = held-current deviation
        nu = K[:, :8] @ (xs - xhat) - K[:, 8:] @ run.z
        run.z = nu
        return uff + nu
