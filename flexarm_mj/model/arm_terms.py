"""The formulas of the arm, each written once over a namespace ``xp``.

``xp`` is one of the namespaces the control laws get too (:mod:`flexarm_mj.model.forms`):
:data:`~flexarm_mj.model.forms.MATH` (floats: the fused fast path of
:func:`flexarm_mj.model.dynamics.f`), :data:`~flexarm_mj.model.forms.NUMPY` (arrays: the vectorised
primitives of :mod:`flexarm_mj.model.dynamics`, the numeric control laws) or
:data:`flexarm_mj.model.symbolic.CASADI` (symbols: the compiled back end). ``p`` is anything with the attributes of
:class:`~flexarm_mj.model.params.ArmParams` (floats, or symbols). Every function returns a tuple of
entries, elementwise over any batch shape of its arguments; the state and the symbols are as
documented in :mod:`flexarm_mj.model.dynamics`.
"""

from __future__ import annotations

from flexarm_mj.model.forms import MATH, NUMPY

__all__ = ["COULOMB_OMEGA_EPS", "has_coulomb", "coulomb_terms", "mass_terms", "inverse_terms", "coriolis_terms", "coriolis_rate_terms", "gravity_terms",
           "gravity_rate_terms", "gravity_setpoint_terms", "deflection_rate", "link_torque_terms",
           "link_torque_rate_terms", "state_derivative_terms"]


#: Velocity scale ω_ε [rad/s] of the smooth Coulomb friction −fc·tanh(θ̇/ω_ε) of the link joints
#: (:func:`coulomb_terms`): the torque reaches 76 % of fc at ω_ε and 99.9 % at 4 ω_ε. Small beside
#: the runs' link rates (rad/s), large enough that the slope fc/ω_ε stays a finite damping for the
#: implicit integrators.
COULOMB_OMEGA_EPS = 0.01


def has_coulomb(p) -> bool:
    """Whether :func:`coulomb_terms` can be non-zero: fc1 or fc2 non-zero, or either a symbol.

    The numeric paths skip the term when both are the float 0 (the default), so that a run without
    friction does exactly the arithmetic it did before friction existed (no ±0 added).
    """
    a, b = p.fc1, p.fc2
    return not (isinstance(a, (int, float)) and isinstance(b, (int, float)) and a == 0 and b == 0)


def coulomb_terms(dq1, dq2, p, xp=NUMPY):
    """Entries (τf1, τf2) of the Coulomb friction of the link joints [N m], elementwise in ``xp``.

    τfi = −fci·tanh(θ̇i/ω_ε) (ω_ε = :data:`COULOMB_OMEGA_EPS`), θ̇2 relative to link 1 as for ``ka``:
    a generalized force on (θ1, θ2), added to the link rows beside −ka θ̇. Its power
    τf·θ̇ ≤ 0 is dissipated (:func:`flexarm_mj.model.dynamics.dissipation`).
    """
    return -p.fc1 * xp.tanh(dq1 / COULOMB_OMEGA_EPS), -p.fc2 * xp.tanh(dq2 / COULOMB_OMEGA_EPS)


def mass_terms(theta2, p, xp=NUMPY):
    """Entries (m11, m12, m22) of the mass matrix M(θ2) [kg m^2] (m21 = m12), elementwise in ``xp``."""
    a = p.M2 * p.L1 * p.L2 * xp.cos(theta2)
    m22 = p.M2 * p.L2 * p.L2
    return (p.M1 + p.M2) * p.L1 * p.L1 + m22 + 2.0 * a, m22 + a, m22


def inverse_terms(theta2, p, model, xp=NUMPY):
    """Entries (p11, p12, p21, p22) of the matrix P the model multiplies forces by [1/(kg m^2)].

    P = M⁻¹ for ``model.inverse == "true"``; the printed model negates its diagonal (Eq. 12).
    """
    m11, m12, m22 = mass_terms(theta2, p, xp)
    det = m11 * m22 - m12 * m12
    p11, p12, p22 = m22 / det, -m12 / det, m11 / det
    if model.inverse == "printed":
        p11, p22 = -p11, -p22
    return p11, p12, p12, p22


def coriolis_terms(theta2, dq1, dq2, p, xp=NUMPY):
    """Entries (c1, c2) of the Coriolis/centrifugal vector [N m], elementwise in ``xp``."""
    h = p.M2 * p.L1 * p.L2 * xp.sin(theta2)
    return -h * (2.0 * dq1 * dq2 + dq2 * dq2), h * dq1 * dq1


def gravity_terms(q1, q2, p, xp=NUMPY):
    """Entries (g1, g2) of the gravity vector g = ∂V/∂θ [N m], elementwise in ``xp``."""
    s12 = p.M2 * p.g * p.L2 * xp.sin(q1 + q2)
    return -(p.M1 + p.M2) * p.g * p.L1 * xp.sin(q1) - s12, -s12


def coriolis_rate_terms(theta2, dq1, dq2, ddq1, ddq2, p, xp=NUMPY):
    """Entries of dc/dt along a motion with accelerations (ddq1, ddq2) [N m/s], elementwise in ``xp``."""
    hh = p.M2 * p.L1 * p.L2
    h, dh = hh * xp.sin(theta2), hh * xp.cos(theta2) * dq2
    return (-dh * (2.0 * dq1 * dq2 + dq2 * dq2) - 2.0 * h * (ddq1 * dq2 + dq1 * ddq2 + dq2 * ddq2),
            dh * dq1 * dq1 + 2.0 * h * dq1 * ddq1)


def gravity_rate_terms(q1, q2, dq1, dq2, p, xp=NUMPY):
    """Entries of dg/dt = (∂g/∂θ) θ̇ along a motion [N m/s], elementwise in ``xp``."""
    c12 = -p.M2 * p.g * p.L2 * xp.cos(q1 + q2) * (dq1 + dq2)
    return -(p.M1 + p.M2) * p.g * p.L1 * xp.cos(q1) * dq1 + c12, c12


def gravity_setpoint_terms(q1, dq1, q2, dq2, p, xp=NUMPY):
    """Motor set-points that hold the links at θ* against gravity, followed along a motion θ*(t).

    θM* = θ* + g(θ*)/ks and θ̇M* = θ̇* + (∂g/∂θ θ̇*)/ks: the static deflection (the link rows of
    the corrected model at rest read ks(θM − θ) = g), so that (θ*, θM*) is an exact equilibrium
    at a constant θ*. Used by the ``gc`` and ``voltage`` laws and by
    :func:`flexarm_mj.model.dynamics.static_state`.

    Returns
    -------
    tuple
        (θM1*, θ̇M1*, θM2*, θ̇M2*, g1, g2) [rad, rad/s, rad, rad/s, N m, N m].
    """
    g1, g2 = gravity_terms(q1, q2, p, xp)
    r1, r2 = gravity_rate_terms(q1, q2, dq1, dq2, p, xp)
    return q1 + g1 / p.ks, dq1 + r1 / p.ks, q2 + g2 / p.ks, dq2 + r2 / p.ks, g1, g2


def deflection_rate(tau, delta, p):
    """δ̇ of a transmission deflection δ = θM − θ [rad] that delivers the torque τ [N m]: ks δ + bs δ̇ = τ.

    Returns (τ − ks δ)/bs [rad/s], elementwise (arithmetic only, any namespace). Applied to
    (dτ/dt, δ̇) it gives δ̈. Needs bs > 0.
    """
    return (tau - p.ks * delta) / p.bs


def link_torque_terms(q1, q2, dq1, dq2, ddq1, ddq2, p, xp=NUMPY):
    """Entries (τ1, τ2) of the transmission torque τs = M(θ) θ̈ + c(θ, θ̇) + ka θ̇ + g(θ) that
    produces a link motion [N m] (the link rows of the corrected model), elementwise in ``xp``."""
    m11, m12, m22 = mass_terms(q2, p, xp)
    c1, c2 = coriolis_terms(q2, dq1, dq2, p, xp)
    g1, g2 = gravity_terms(q1, q2, p, xp)
    return m11 * ddq1 + m12 * ddq2 + c1 + p.ka * dq1 + g1, m12 * ddq1 + m22 * ddq2 + c2 + p.ka * dq2 + g2


def link_torque_rate_terms(q1, q2, dq1, dq2, ddq1, ddq2, d3q1, d3q2, p, xp=NUMPY):
    """Entries of dτs/dt of :func:`link_torque_terms` along the motion (d3q: the jerk [rad/s³]) [N m/s]."""
    m11, m12, m22 = mass_terms(q2, p, xp)
    da = -p.M2 * p.L1 * p.L2 * xp.sin(q2) * dq2          # d/dt of the cos θ2 part of M
    dc1, dc2 = coriolis_rate_terms(q2, dq1, dq2, ddq1, ddq2, p, xp)
    r1, r2 = gravity_rate_terms(q1, q2, dq1, dq2, p, xp)
    return (2.0 * da * ddq1 + da * ddq2 + m11 * d3q1 + m12 * d3q2 + dc1 + p.ka * ddq1 + r1,
            da * ddq1 + m12 * d3q1 + m22 * d3q2 + dc2 + p.ka * ddq2 + r2)


def state_derivative_terms(x, u, p, model, xp=MATH):
    """The eight entries of ẋ = f(x, u) (see :func:`f`), written once over the namespace ``xp``.

    ``x`` is a sequence of 8 scalars (floats or symbols) [rad, rad/s], ``u`` of 2 currents [A];
    returns a tuple of 8 [rad/s, rad/s²]. :func:`f` evaluates it with ``math``;
    :func:`flexarm_mj.model.symbolic.model_function` with ``casadi`` symbols. The Coulomb friction
    of the link joints (:func:`coulomb_terms`) is a force of the link rows like ka θ̇, so the printed
    model gets it through its P too; skipped for fc1 = fc2 = 0 (:func:`has_coulomb`).
    """
    q1, dq1, q2, dq2, m1, dm1, m2, dm2 = (x[i] for i in range(8))
    ks, bs = p.ks, p.bs
    g1, g2 = gravity_terms(q1, q2, p, xp)
    r1 = ks * (m1 - q1) + bs * (dm1 - dq1) - p.ka * dq1 - g1
    r2 = ks * (m2 - q2) + bs * (dm2 - dq2) - p.ka * dq2 - g2
    if has_coulomb(p):
        f1, f2 = coulomb_terms(dq1, dq2, p, xp)
        r1, r2 = r1 + f1, r2 + f2
    if model.coriolis == "physical":
        c1, c2 = coriolis_terms(q2, dq1, dq2, p, xp)
        r1, r2 = r1 - c1, r2 - c2
    p11, p12, p21, p22 = inverse_terms(q2, p, model, xp)
    a1 = p11 * r1 + p12 * r2
    a2 = p21 * r1 + p22 * r2
    if model.coriolis == "printed":
        h = p.M2 * p.L1 * p.L2 * xp.sin(q2)
        w = 2.0 * (2.0 * dq1 + dq2) * dq1
        a1 = a1 + h * (p12 * w - p11 * dq2 * dq2)
        a2 = a2 + h * (p22 * w + p21 * dq2 * dq2)
    s = model.motor_spring_sign
    am1 = (p.kt * u[0] - p.bv * dm1 - (ks * (m1 - s * q1) + bs * (dm1 - dq1))) / p.J
    am2 = (p.kt * u[1] - p.bv * dm2 - (ks * (m2 - s * q2) + bs * (dm2 - dq2))) / p.J
    return dq1, a1, dq2, a2, dm1, am1, dm2, am2
