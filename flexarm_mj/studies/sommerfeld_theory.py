"""The Sommerfeld effect, in theory: the study's parameters, the linearised resonance of the regulated
arm and the classical quasi-static construction (used by :mod:`flexarm_mj.studies.sommerfeld`)."""

from __future__ import annotations

import math

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model.cases import get_case
from flexarm_mj.model.symbolic import arm_jacobian
from flexarm_mj.control import make_controller
from flexarm_mj.hardware.armature import steady_speed
from flexarm_mj.hardware.motor import DCMotorParams
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams, variant

__all__ = ["LIGHT_DAMPING", "light_params", "table1_params", "sweep_motor", "friction_only_speed", "resonance",
           "closed_loop_response", "quasi_static", "forced_state"]

#: The lightly damped transmission of the study [N m s/rad] (the rest Table 1, L2 = 0.05 m, M2 = 1 kg).
LIGHT_DAMPING = {"bs": 0.5, "ka": 0.05}
_LINK1 = math.pi / 3  # case 3's link-1 set-point [rad]


def table1_params() -> ArmParams:
    """Table 1 with the case-3 unbalance L2 = 0.05 m, M2 = 1 kg (friction-dominated: ka = 6 N m s/rad)."""
    return variant("L2_0.05_M2_1")


def light_params(**changes) -> ArmParams:
    """:func:`table1_params` with the lightly damped transmission :data:`LIGHT_DAMPING` (and ``changes``)."""
    return table1_params().replace(**{**LIGHT_DAMPING, **changes})


def sweep_motor(V_hi: float = 34.0, rate: float = 0.34, V_lo: float = 0.0, settle: float = 5.0,
                R: float = 1.0, ke: float = 0.8, L: float = 0.0, i_max: float = 40.0) -> DCMotorParams:
    """Motor 2 with an up-and-down voltage profile: V_lo for ``settle`` s, up to V_hi, back to V_lo.

    Parameters
    ----------
    V_hi, V_lo : float
        Top and bottom voltages [V] (V_max is set to max(|V_hi|, |V_lo|, 24 V)).
    rate : float
        Sweep rate [V/s], > 0 (each leg lasts (V_hi − V_lo)/rate s).
    settle : float
        Hold at V_lo before the sweep [s], >= 0 (link 1 settles on its set-point).
    R, ke, L, i_max : float
        Armature resistance [Ω], back-EMF constant [V s/rad], inductance [H], current limit [A].
    """
    for name, v in (("V_hi", V_hi), ("V_lo", V_lo), ("rate", rate), ("settle", settle)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"sweep {name} must be a finite number, got {v!r}")
    if rate <= 0 or settle < 0 or V_hi <= V_lo:
        raise ParameterError(f"sweep needs rate > 0 V/s, settle >= 0 s and V_hi > V_lo; got rate={rate!r}, "
                             f"settle={settle!r}, V_lo={V_lo!r}, V_hi={V_hi!r}")
    leg = (V_hi - V_lo) / rate
    pts = ((0.0, V_lo), (settle, V_lo), (settle + leg, V_hi), (settle + 2 * leg, V_lo))
    if settle == 0:
        pts = pts[1:]
    return DCMotorParams(R=R, ke=ke, L=L, i_max=i_max, V_max=max(abs(V_hi), abs(V_lo), 24.0), profile=pts)


def friction_only_speed(params: ArmParams, motor: DCMotorParams, V) -> np.ndarray:
    """Steady rotor speed when only friction loads it [rad/s]: kt(V − ke Ω)/R = (ka + bv) Ω, V [V] (N,)
    (:func:`flexarm_mj.hardware.steady_speed`: the Sommerfeld curve without the resonance)."""
    return steady_speed(params, motor, np.asarray(V, float))


def _closed_loop_matrices(params: ArmParams, motor: DCMotorParams, thetas, clamp_motor1: bool = False):
    """Closed-loop Jacobians (8, 8) at link 1's set-point with link 2 frozen at each θ2 [rad], with M⁻¹."""
    law = make_controller("voltage", params, motor=motor.replace(L=0.0))
    xr = get_case("case3").reference.value(0.0)
    out = []
    for theta2 in thetas:
        x, u = dynamics.static_state(_LINK1, theta2, params)
        A, B = arm_jacobian(x, u, params)
        du_dx = law.jacobians(0.0, x, np.zeros(0), xr)[0].copy()
        if clamp_motor1:  # motor 1 held still (no regulator): keep motor 2's circuit only
            du_dx[0] = 0.0
            A[[4, 5], :] = 0.0
        out.append((A + B @ du_dx, np.linalg.inv(dynamics.mass_matrix(theta2, params))))
    return out


def _link1_mode(Acl) -> complex:
    E, W = np.linalg.eig(Acl)
    share = np.abs(W[0]) / (np.abs(W[[0, 2, 4, 6]]).sum(0) + 1e-300)
    cand = np.flatnonzero((E.imag >= 0) & (np.abs(E) > 1e-3))
    if cand.size == 0:
        raise ParameterError("no link-1 mode in the linearised closed loop")
    return complex(E[cand[np.argmax(share[cand])]])  # the mode in which θ1 moves most (real if overdamped)


def resonance(params: ArmParams | None = None, motor: DCMotorParams | None = None, n_theta: int = 16) -> dict:
    """The link-1 mode of the regulated arm from the linearised closed loop.

    ``symbolic.arm_jacobian`` at the case-3 equilibrium (θ1 = π/3, link 2 at θ2, at rest) plus B·∂u/∂x
    of the case-3 controller (link 1: LQR + gravity compensation; motor 2: its armature circuit
    with L = 0) gives the closed-loop matrix; its link-1 eigenpair λ is taken for ``n_theta``
    angles θ2 over a turn (the coupling varies with θ2). The same with motor 1 clamped (no
    controller) shows what the regulator adds. An overdamped link 1 (Table 1's bs) gives a real
    λ (ζ = 1).

    Returns
    -------
    dict
        ``theta2`` (n,) [rad], ``omega`` (n,) |λ| [rad/s], ``zeta`` (n,) −Re λ/|λ| [-],
        ``omega_mean``, ``omega_min``, ``omega_max`` [rad/s], ``zeta_mean``,
        ``omega_clamped_mean`` [rad/s] (motor 1 held), ``omega_rigid`` √(ks/((M1+M2)L1²)) [rad/s].
    """
    params = params or light_params()
    motor = motor or sweep_motor()
    th = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    lam = np.array([_link1_mode(A) for A, _ in _closed_loop_matrices(params, motor, th)])
    lamc = np.array([_link1_mode(A) for A, _ in _closed_loop_matrices(params, motor, th, True)])
    w, wc = np.abs(lam), np.abs(lamc)
    return {"theta2": th, "omega": w, "zeta": -lam.real / w, "omega_mean": float(w.mean()),
            "omega_min": float(w.min()), "omega_max": float(w.max()), "zeta_mean": float((-lam.real / w).mean()),
            "omega_clamped_mean": float(wc.mean()),
            "omega_rigid": math.sqrt(params.ks / ((params.M1 + params.M2) * params.L1 ** 2))}


def closed_loop_response(params: ArmParams, motor: DCMotorParams, W, n_theta: int = 16) -> dict:
    """Steady response of the linearised regulated arm to the unbalance turning at Ω = W [rad/s] (n,).

    The unbalance's centrifugal torque on link 1, M2 L1 L2 Ω² sin θ2 (the Coriolis term of
    ``dynamics.coriolis`` at θ̇1 = 0), drives the closed loop of :func:`resonance`; H(jΩ) is its
    θ1 response per unit torque, averaged over the frozen angle θ2. The mean power it absorbs is
    ½ F0² Ω (−Im H), i.e. a drag torque ½ F0² (−Im H) on the rotor.

    Returns
    -------
    dict
        ``W`` (n,) [rad/s], ``drag`` (n,) [N m], ``amplitude`` (n,) [rad] (|H| F0).
    """
    W = np.asarray(W, float)
    drag = np.zeros_like(W)
    amp = np.zeros_like(W)
    th = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    F0 = -dynamics.coriolis(np.pi / 2, 0.0, W, params)[..., 0]  # M2 L1 L2 Ω²
    for Acl, Minv in _closed_loop_matrices(params, motor, th):
        b = np.zeros(8)
        b[[1, 3]] = Minv[:, 0]
        H = np.array([np.linalg.solve(1j * w * np.eye(8) - Acl, b)[0] for w in W])
        drag += 0.5 * F0 ** 2 * (-H.imag) / n_theta
        amp += np.abs(H) * F0 / n_theta
    return {"W": W, "drag": drag, "amplitude": amp}


def quasi_static(params: ArmParams | None = None, motor: DCMotorParams | None = None, V=None, W=None,
                 n_theta: int = 16) -> dict:
    """The quasi-static Sommerfeld construction.

    Steady rotation at Ω needs the motor torque kt(V − ke Ω)/R to equal the load
    (ka + bv) Ω + D(Ω), D the resonance's drag torque (:func:`closed_loop_response`). For each
    voltage the intersections of the motor line with the load curve are the steady speeds; one is
    stable where the load rises faster than the motor torque (d(load − motor)/dΩ > 0).

    Parameters
    ----------
    V : array_like (nv,), optional
        Voltages [V] (default 0 … V_max in 0.1 V).
    W : array_like (nw,), optional
        Speed grid [rad/s] (default 0.05 … 60 rad/s).

    Returns
    -------
    dict
        ``W`` (nw,), ``load`` (nw,) [N m], ``drag`` (nw,) [N m], ``amplitude`` (nw,) [rad];
        ``points``: arrays ``V`` [V], ``speed`` [rad/s], ``stable`` (bool) of every intersection;
        ``bistable`` (V_a, V_b) [V] where two stable speeds coexist (None if never).
    """
    params = params or light_params()
    motor = motor or sweep_motor()
    V = np.arange(0.0, motor.V_max + 1e-9, 0.1) if V is None else np.asarray(V, float)
    W = np.linspace(0.05, 60.0, 2400) if W is None else np.asarray(W, float)
    resp = closed_loop_response(params, motor, W, n_theta)
    load = (params.ka + params.bv) * W + resp["drag"]
    pv, ps, pst, nstable = [], [], [], []
    for v in V:
        g = params.kt * motor.current(v, W) - load
        k = np.flatnonzero(np.sign(g[:-1]) != np.sign(g[1:]))
        ws = W[k] - g[k] * (W[k + 1] - W[k]) / (g[k + 1] - g[k])
        st = g[k + 1] < g[k]
        pv += [v] * k.size
        ps += list(ws)
        pst += list(st)
        nstable.append(int(st.sum()))
    multi = V[np.array(nstable) >= 2]
    return {"W": W, "load": load, "drag": resp["drag"], "amplitude": resp["amplitude"],
            "points": {"V": np.array(pv), "speed": np.array(ps), "stable": np.array(pst, bool)},
            "bistable": (float(multi.min()), float(multi.max())) if multi.size else None}


def forced_state(params: ArmParams, motor: DCMotorParams, speed: float, n_theta: int = 16) -> np.ndarray:
    """The linearised steady state of the regulated arm with the rotor turning at ``speed`` [rad/s], at θ2 = 0.

    x* (the case-3 equilibrium at θ2 = 0) plus the closed loop's response Im X, X = (jΩ − A)⁻¹ b F0
    (averaged over the frozen θ2 as in :func:`closed_loop_response`), with θ̇2 = θ̇M2 = Ω: a state
    on the branch at that speed, from which a run starts without the start-up transient.

    Returns
    -------
    ndarray, shape (8,) [rad, rad/s]
    """
    F0 = -float(dynamics.coriolis(np.pi / 2, 0.0, speed, params)[..., 0])
    X = np.zeros(8, complex)
    th = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    for Acl, Minv in _closed_loop_matrices(params, motor, th):
        b = np.zeros(8)
        b[[1, 3]] = Minv[:, 0]
        X += np.linalg.solve(1j * speed * np.eye(8) - Acl, b) * F0 / n_theta
    x, _ = dynamics.static_state(_LINK1, 0.0, params)
    x = x + X.imag
    x[[3, 7]] = speed
    x[[2, 6]] = 0.0
    return x
