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

Design procedure (:func:`design_lab`): Q = w·Q0, R = I, with Q0 = diag(1e5, 1, 1e5, 1, 1e3, 0.01,
1e3, 0.01) (the soft design of FIELD-NOTES). The planned current |u*(t)| and voltage
R|u*| + ke|θ̇M*| over the horizon are computed first; the feedback's worst case from the sensors is
the ℓ1 gain of the sampled loop from reading errors to currents times the encoders' error bound ε
(:func:`noise_gain`, :meth:`Sensors.error_bound`) — the noise moves the arm, and the controller
answers that motion too. w is the largest value
in [1e-3, 1e6] (bisection on log w) for which planned + feedback ≤ (1 − margin) · limit for both
i_max and V_max on both motors (with the current loop simulated, ``DriveParams(lag=True)``, the
default, the voltage bound also carries L ωc times the ℓ1 bound of the sample-to-sample current
step the sensors cause: the current loop's L di/dt), and the loop is also stable (spectral radius < 1) on the ZOH
models linearised at the rest pose and with link 2 at 0, π, −π/2 (the design pose is π/2), and
with M2, ks or bs off by ±10 % at θ2 = ±π/2: a high-gain design on one inertia M(θ2) or one
stiffness oscillates at the sample rate on another. If even w → 0 does not fit, :class:`ParameterError` names the limit
and the value it would need.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.signal import lfilter

from .. import dynamics
from ..design import linearize
from ..errors import DesignError, ParameterError
from ..names import POS
from ..params import ArmParams
from .digital import DigitalLoop, loop_matrix, noise_gain
from ..hardware.drive import DriveParams
from .flat import FlatTracking
from ..hardware.sensors import Sensors

__all__ = ["Q0", "LabDesign", "Plan", "design_lab", "planned_design", "LabLaw", "W_RANGE", "CHECK_POSES"]

#: Relative state weights of the lab LQR (scaled by w).
Q0 = np.diag([1e5, 1.0, 1e5, 1.0, 1e3, 0.01, 1e3, 0.01])
#: Search range of the scalar weight w.
W_RANGE = (1e-3, 1e6)


class Plan:
    """The planned motion: x*(t), the feedforward u*(t), from the flat inversion of ``reference``.

    The deflection obeys ks δ + bs δ̇ = τs*(t), δ(0) = τs*(0)/ks. It is integrated exactly for
    τs* piecewise linear on a grid of ``step`` (5e-4 s; error O(step² τ̈s*/ks), ≈5e-10 rad on case 2) by one linear recursion (``scipy.signal.lfilter``) and interpolated linearly; the grid
    is extended on demand.
    """

    def __init__(self, reference, params: ArmParams, horizon: float = 20.0, step: float = 5e-4):
        self.flat = FlatTracking("plan", np.zeros((2, 8)), reference, params)
        self.params = params
        self.step = step
        self._t = self._d = None
        self._extend(horizon)

    def _extend(self, T):
        p = self.params
        t = np.arange(0.0, T + 2 * self.step, self.step)
        tau = self.flat.link_torque(t)[3]
        a = p.ks / p.bs
        phi = np.exp(-a * self.step)
        i1 = -np.expm1(-a * self.step) / a
        i2 = 1.0 / a - i1 / (a * self.step)
        b1, b0 = i2 / p.bs, (i1 - i2) / p.bs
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


@dataclass(frozen=True)
class LabDesign:
    """A lab design and its margins.

    Attributes
    ----------
    K : ndarray, shape (2, 8) or (2, 10)
        Gain [A/rad, A s/rad] (with delay: also on the held current [A/A]).
    w : float
        The weight found (Q = w·Q0).
    eig : ndarray
        Closed-loop eigenvalues of the discrete design (|z| < 1).
    planned_current, planned_voltage : ndarray, shape (2,)
        max over the horizon of |u*| [A] and R|u*| + ke|θ̇M*| [V].
    feedback_bound : ndarray, shape (2,)
        ℓ1 gain × ε [A]: the sensors' worst-case share of the current (:func:`noise_gain`).
    current_bound, voltage_bound : ndarray, shape (2,)
        planned + feedback [A], and its voltage [V].
    margin : float
        Required fraction of each limit left free.
    limited_by : str
        "i_max", "V_max", "stability" (a larger w is unstable at one of :data:`CHECK_POSES`) or
        "w_max" (the upper end of the weight range).
    """

    K: np.ndarray
    w: float
    eig: np.ndarray
    planned_current: np.ndarray
    planned_voltage: np.ndarray
    feedback_bound: np.ndarray
    current_bound: np.ndarray
    voltage_bound: np.ndarray
    margin: float
    limited_by: str
    i_max: float
    V_max: float

    def margins(self) -> dict:
        """Free fraction of each limit per motor: 1 − bound/limit."""
        return {"current": (1.0 - self.current_bound / self.i_max).tolist(),
                "voltage": (1.0 - self.voltage_bound / self.V_max).tolist()}

    def summary(self) -> dict:
        return {"w": self.w, "limited_by": self.limited_by, "margin_required": self.margin,
                "planned_current_A": self.planned_current.tolist(), "planned_voltage_V": self.planned_voltage.tolist(),
                "feedback_bound_A": self.feedback_bound.tolist(), "current_bound_A": self.current_bound.tolist(),
                "voltage_bound_V": self.voltage_bound.tolist(), "margins": self.margins(),
                "max_abs_eig": float(np.max(np.abs(self.eig)))}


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


def _dlqr(Ad, Bd, w, delay):
    """Discrete LQR (scipy's DARE; python-control's ``dlqr`` gives the same K): K (2, n), eig (n,)."""
    Q = w * Q0
    if delay:
        Q = np.block([[Q, np.zeros((8, 2))], [np.zeros((2, 8)), 1e-6 * np.eye(2)]])
    try:
        P = solve_discrete_are(Ad, Bd, Q, np.eye(2))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"the lab DARE at w = {w:g} failed: {exc}") from None
    K = np.linalg.solve(np.eye(2) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    E = np.linalg.eigvals(Ad - Bd @ K)
    if not np.all(np.isfinite(K)) or not np.all(np.abs(E) < 1):
        raise ParameterError(f"the lab LQR at w = {w:g} is not stable (max |z| = {np.max(np.abs(E)):.4g})")
    return K, np.asarray(E)


@functools.lru_cache(maxsize=32)
def planned_design(params: ArmParams, reference, drive: DriveParams, sensors: Sensors, rate: float,
                   delay: bool = False, margin: float = 0.1) -> tuple[Plan, LabDesign]:
    """(:class:`Plan`, :func:`design_lab`) for hashable settings, cached (the report reuses designs)."""
    plan = Plan(reference, params)
    return plan, design_lab(params, plan, drive, sensors, rate, delay, margin)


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
    t = np.arange(0.0, horizon + 0.5 * h, h) + 0.5 * h
    xs, uff = plan.at(t)
    om = np.abs(xs[:, [5, 7]])
    uff = np.abs(uff)
    planned_i = uff.max(axis=0)
    planned_v = (drive.R * uff + drive.ke * om).max(axis=0)
    eps = sensors.error_bound(h)
    Ad, Bd = _zoh_model(params, h, delay)
    checks = [_zoh_model(params, h, delay, pose) for pose in CHECK_POSES]
    for name in MISMATCH:
        for f in (0.9, 1.1):
            pp = params.replace(**{name: f * getattr(params, name)})
            checks += [_zoh_model(pp, h, delay, pose) for pose in CHECK_POSES[-2:]]
    cap_i, cap_v = (1.0 - margin) * drive.i_max, (1.0 - margin) * drive.V_max

    slew = drive.L * 2.0 * np.pi * drive.bandwidth if drive.lag_mask is not None else 0.0

    def bounds(K):
        fb = noise_gain(Ad, Bd, K, sensors, h) @ eps[POS]
        i_b = planned_i + fb
        v_b = (drive.R * (uff + fb) + drive.ke * om).max(axis=0)
        if slew:        # a simulated current loop: each sample's step Δi needs L ωc Δi more volts
            v_b = v_b + slew * (noise_gain(Ad, Bd, K, sensors, h, increment=True) @ eps[POS])
        return fb, i_b, v_b

    def robust(K):
        return all(np.max(np.abs(np.linalg.eigvals(loop_matrix(A_, B_, K, sensors, h)))) < 1.0 for A_, B_ in checks)

    def status(w):
        """(feasible, K, E, reason): reason is None, "stability", "i_max" or "V_max"."""
        K, E = _dlqr(Ad, Bd, w, delay)
        fb, i_b, v_b = bounds(K)
        if np.any(i_b > cap_i):
            return False, K, E, "i_max"
        if np.any(v_b > cap_v):
            return False, K, E, "V_max"
        if not robust(K):
            return False, K, E, "stability"
        return True, K, E, None

    for name, need, cap, lim, unit in (("i_max", planned_i, cap_i, drive.i_max, "A"),
                                       ("V_max", planned_v, cap_v, drive.V_max, "V")):
        if np.any(need > cap):
            m = int(np.argmax(need))
            raise ParameterError(
                f"{name} = {lim:g} {unit} cannot carry the planned motion: motor {m + 1} needs {need[m]:.4g} {unit} "
                f"before any feedback, so {name} >= {need[m] / (1.0 - margin):.4g} {unit} with the "
                f"{margin:.0%} margin (or a longer start_time)")
    grid = np.arange(np.log10(W_RANGE[0]), np.log10(W_RANGE[1]) + 1e-9, 0.5)
    results = [None] * len(grid)
    for n in range(len(grid) - 1, -1, -1):       # from the stiffest design down to the first that fits
        results[n] = status(10 ** grid[n])
        if results[n][0]:
            break
    ok = [bool(r and r[0]) for r in results]
    if not any(ok):
        stable = [(g, r) for g, r in zip(grid, results) if r[3] != "stability" and robust(r[1])]
        if not stable:
            raise ParameterError(f"no weight w in [{W_RANGE[0]:g}, {W_RANGE[1]:g}] gives a loop stable at every "
                                 f"checked pose at rate {rate:g} Hz (raise the rate)")
        # the limit that fails with the least demanding stable design
        best = min(stable, key=lambda gr: np.max(bounds(gr[1][1])[1] / cap_i))
        fb, i_b, v_b = bounds(best[1][1])
        name, need, lim, unit = (("i_max", i_b, drive.i_max, "A") if best[1][3] == "i_max"
                                 else ("V_max", v_b, drive.V_max, "V"))
        m = int(np.argmax(need))
        raise ParameterError(
            f"{name} = {lim:g} {unit} is too small for the sensors' error with every stable design: motor {m + 1} "
            f"needs {need[m]:.4g} {unit}, so {name} >= {need[m] / (1.0 - margin):.4g} {unit} with the "
            f"{margin:.0%} margin (or a finer encoder / less noise)")
    top = max(i for i, o in enumerate(ok) if o)
    if top == len(grid) - 1:
        w, (_, K, E, _) = 10 ** grid[top], results[top]
        limited = "w_max"
    else:
        lo, hi = grid[top], grid[top + 1]
        limited = results[top + 1][3]
        while hi - lo > 0.02:
            mid = 0.5 * (lo + hi)
            r = status(10 ** mid)
            if r[0]:
                lo = mid
            else:
                hi, limited = mid, r[3]
        w = 10 ** lo
        _, K, E, _ = status(w)
    fb, i_b, v_b = bounds(K)
    return LabDesign(K=K, w=float(w), eig=E, planned_current=planned_i, planned_voltage=planned_v,
                     feedback_bound=fb, current_bound=i_b, voltage_bound=v_b, margin=margin, limited_by=limited,
                     i_max=drive.i_max, V_max=drive.V_max)


@dataclass
class LabLaw(DigitalLoop):
    """The lab controller in the digital loop (see the module docstring).

    Built by :func:`flexarm_mj.control.make_controller` ("lab"); ``design`` carries the margins.
    """

    plan: Plan | None = None
    lab_design: LabDesign | None = None
    name: str = "lab"

    def __post_init__(self):
        super().__post_init__()
        self.name = "lab"
        self.design = self.lab_design
        self._block = (-1, None, None)

    _BLOCK = 4096

    def planned(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """x*(t_k) (8,) and the held feedforward (2,) [A] for the command computed at sample k.

        The plan is evaluated in vectorised blocks of samples (a Python loop per sample would cost
        more than MuJoCo's stepping).
        """
        b = k // self._BLOCK
        if self._block[0] != b:
            h = self.period
            t = (b * self._BLOCK + np.arange(self._BLOCK)) * h
            xs, _ = self.plan.at(t)
            _, uff = self.plan.at(t + (1.5 if self.delay else 0.5) * h)
            self._block = (b, xs, uff)
        j = k - b * self._BLOCK
        return self._block[1][j], self._block[2][j]

    def initial_state(self) -> np.ndarray:
        return np.zeros(2 if self.delay else 0)

    def setup(self) -> dict:
        out = super().setup()
        out["design"] = self.lab_design.summary()
        return out

    def command(self, k, t, xhat, run):
        K = self.lab_design.K
        xs, uff = self.planned(k)
        if not self.delay:
            return uff + K @ (xs - xhat)
        # delay: the command computed now is applied over [t + h, t + 2h); run.z = held-current deviation
        nu = K[:, :8] @ (xs - xhat) - K[:, 8:] @ run.z
        run.z = nu
        return uff + nu
