"""Physics invariants of the analytic model: mass matrix, energy, Jacobian, static deflection."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexarm_mj as fm
from flexarm_mj.model import dynamics as d
from flexarm_mj.model.symbolic import arm_jacobian

RNG = np.random.default_rng(20231251)
P = fm.ArmParams()
MODELS = [d.CORRECTED, d.PRINTED, d.ModelSpec("mixed", inverse="printed", coriolis="physical")]


def random_states(n, scale=2.0):
    return RNG.uniform(-scale, scale, size=(n, 8))


@pytest.mark.parametrize("params", [P, fm.variant("L2_0.05_M2_1"), fm.variant("L2_0.10_M2_0.05")])
def test_mass_matrix_spd(params):
    for th2 in RNG.uniform(-np.pi, np.pi, 200):
        M = d.mass_matrix(th2, params)
        assert np.allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_mass_matrix_matches_kinetic_energy():
    # T from the tip velocities of Eqs. 1-2 (with p_y1 = L1 cos θ1) against ½ q̇ᵀ M q̇
    for q1, q2, w1, w2 in RNG.uniform(-3, 3, (50, 4)):
        v1 = P.L1 * w1
        vx2 = P.L1 * np.cos(q1) * w1 + P.L2 * np.cos(q1 + q2) * (w1 + w2)
        vy2 = -P.L1 * np.sin(q1) * w1 - P.L2 * np.sin(q1 + q2) * (w1 + w2)
        T = 0.5 * P.M1 * v1 ** 2 + 0.5 * P.M2 * (vx2 ** 2 + vy2 ** 2)
        dq = np.array([w1, w2])
        assert np.isclose(T, 0.5 * dq @ d.mass_matrix(q2, P) @ dq, rtol=1e-12)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_jacobian_equals_finite_differences(model):
    for x in random_states(20):
        u = RNG.normal(size=2) * 10
        A, B = arm_jacobian(x, u, P, model)
        An = np.zeros((8, 8))
        for j in range(8):
            h = 1e-6 * max(1.0, abs(x[j]))
            e = np.zeros(8)
            e[j] = h
            An[:, j] = (d.f(0, x + e, u, P, model) - d.f(0, x - e, u, P, model)) / (2 * h)
        scale = np.abs(An) + np.abs(A).max(axis=1, keepdims=True) * 1e-9 + 1e-6
        assert np.max(np.abs(A - An) / scale) < 1e-5
        Bn = np.column_stack([(d.f(0, x, u + e, P, model) - d.f(0, x, u - e, P, model)) / 2e-6
                              for e in np.eye(2) * 1e-6])
        assert np.allclose(B, Bn, rtol=1e-6)


def test_jacobian_detects_a_wrong_term():
    # the check above can fail: a Jacobian with the gravity Jacobian dropped differs from FD
    x = np.array([0.7, 0, 1.1, 0, 0.7, 0, 1.1, 0])
    A, _ = arm_jacobian(x, np.zeros(2), P.replace(g=0.0))
    An = np.column_stack([(d.f(0, x + e, np.zeros(2), P) - d.f(0, x - e, np.zeros(2), P)) / 2e-6
                          for e in np.eye(8) * 1e-6])
    assert np.max(np.abs(A - An)) > 1.0


def _passive(params, x0, T):
    def rhs(t, x):
        return d.f(t, x, np.zeros(2), params)

    def jac(t, x):
        return arm_jacobian(x, np.zeros(2), params)[0]

    return solve_ivp(rhs, (0, T), x0, method="Radau", jac=jac, rtol=1e-10, atol=1e-12, dense_output=False,
                     t_eval=np.linspace(0, T, 501))


def test_energy_conserved_without_damping_and_input():
    # Table 1 values with bs = ka = bv = 0 and no current: the undamped motor-spring mode is at
    # sqrt(ks/J) = 1500 rad/s, so a high-order explicit solver is the efficient one here.
    # T = 1 s: ~240 periods of the spring mode and a link swing of ~2.8 rad (checked below); the
    # drift allowed is 2e-8 of E over 1 s, the rate the former 1e-7 over 5 s allowed (the
    # integrator's own drift is ~4e-10 here); a term that does not conserve energy (the printed
    # model below) drifts by > 1e-3 within 0.05 s.
    T = 1.0
    p = P.replace(bs=0.0, ka=0.0, bv=0.0)
    x0 = np.array([0.5, 0.3, -0.4, 0.8, 0.55, 0.0, -0.35, 0.2])
    sol = solve_ivp(lambda t, x: d.f(t, x, np.zeros(2), p), (0, T), x0, method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=np.linspace(0, T, 501))
    assert sol.success
    E = np.array([d.energy(x, p) for x in sol.y.T])
    assert np.max(np.abs(E - E[0])) < 2e-8 * T * abs(E[0])
    assert np.ptp(sol.y[0]) > 0.1 and np.ptp(sol.y[4] - sol.y[0]) > 1e-3  # links swing, springs work
    # the printed model does not conserve this energy (its slips are not a mechanical system)
    solp = solve_ivp(lambda t, x: d.f(t, x, np.zeros(2), p, d.PRINTED), (0, 0.05), x0, method="DOP853",
                     rtol=1e-10, atol=1e-12)
    assert abs(d.energy(solp.y[:, -1], p) - E[0]) > 1e-3 * abs(E[0])


def test_energy_decays_with_damping():
    x0 = np.array([0.5, 0.3, -0.4, 0.8, 0.55, 0.0, -0.35, 0.2])
    p = P.replace(ks=5.0, bs=0.05, J=0.01)
    sol = _passive(p, x0, 5.0)
    E = np.array([d.energy(x, p) for x in sol.y.T])
    assert np.all(np.diff(E) <= 1e-9 * max(1.0, abs(E[0])))
    assert E[-1] < E[0] - 1e-3


@pytest.mark.parametrize("q", [(np.pi / 3, np.pi / 2), (0.3, -1.0), (2.0, 0.4)])
def test_static_deflection_is_gravity_over_ks(q):
    # the equilibrium of the full model with motors held at θM: the link settles where
    # ks (θM − θ) = g(θ): integrate the damped passive links with motors clamped (J huge, held)
    x, u = d.static_state(*q, P)
    assert np.allclose(d.f(0, x, u, P), 0.0, atol=1e-9)
    g = d.gravity(*q, P)
    assert np.allclose(x[[4, 6]] - x[[0, 2]], g / P.ks, rtol=1e-12)
    # independent check: clamp the motors at θM and let the damped links settle from a push
    x0 = x.copy()
    x0[0] += 0.01
    x0[1] = 0.3

    def rhs(t, y):
        dy = d.f(t, y, np.zeros(2), P)
        dy[4:] = 0.0
        return dy

    sol = solve_ivp(rhs, (0, 40), x0, method="Radau", rtol=1e-11, atol=1e-13)
    xe = sol.y[:, -1]
    ge = d.gravity(xe[0], xe[2], P)
    assert np.allclose(xe[[4, 6]] - xe[[0, 2]], ge / P.ks, rtol=1e-6, atol=1e-12)


def test_printed_model_reverses_the_motor_spring():
    x = np.array([0.2, 0, 0.1, 0, 0, 0, 0, 0])
    fc = d.f(0, x, np.zeros(2), P, d.CORRECTED)
    fp = d.f(0, x, np.zeros(2), P, d.PRINTED)
    assert fc[5] > 0 and fp[5] < 0   # +ks x1 / J against −ks x1 / J


def test_unknown_model_rejected():
    with pytest.raises(fm.ParameterError, match="unknown model"):
        d.resolve_model("ideal")


def _f_from_primitives(x, u, p, model):
    """ẋ assembled from the vectorised primitives (the reference the fused ``f`` is checked against)."""
    q, dq, qm, dqm = x[[0, 2]], x[[1, 3]], x[[4, 6]], x[[5, 7]]
    P, _ = d.mass_matrix_inverse_used(q[1], p, model)
    r = d.spring_torque(x, p) - p.ka * dq - d.gravity(q[0], q[1], p)
    if model.coriolis == "physical":
        acc = P @ (r - d.coriolis(q[1], dq[0], dq[1], p))
    else:
        h = p.M2 * p.L1 * p.L2 * np.sin(q[1])
        w = 2.0 * (2.0 * dq[0] + dq[1]) * dq[0]
        acc = P @ r + h * np.array([P[0, 1] * w - P[0, 0] * dq[1] ** 2, P[1, 1] * w + P[1, 0] * dq[1] ** 2])
    s = model.motor_spring_sign
    tm = p.ks * (qm - s * q) + p.bs * (dqm - dq)
    accm = (p.kt * u - p.bv * dqm - tm) / p.J
    return np.array([dq[0], acc[0], dq[1], acc[1], dqm[0], accm[0], dqm[1], accm[1]])


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_fused_f_equals_the_primitives(model):
    for x in random_states(50):
        u = RNG.normal(scale=5.0, size=2)
        np.testing.assert_allclose(d.f(0.0, x, u, P, model), _f_from_primitives(x, u, P, model),
                                   rtol=1e-11, atol=1e-9)


def test_primitives_vectorised_equal_scalar():
    q = RNG.uniform(-3, 3, (6, 2))
    dq, ddq, d3q = (RNG.normal(size=(6, 2)) for _ in range(3))
    batch = {"M": d.mass_matrix(q[:, 1], P), "dM": d.mass_matrix_d2(q[:, 1], P), "g": d.gravity(q[:, 0], q[:, 1], P),
             "G": d.gravity_jacobian(q[:, 0], q[:, 1], P), "c": d.coriolis(q[:, 1], dq[:, 0], dq[:, 1], P),
             "tau": d.link_torque(q, dq, ddq, P), "dtau": d.link_torque_rate(q, dq, ddq, d3q, P)}
    assert batch["M"].shape == (6, 2, 2) and batch["tau"].shape == (6, 2)
    for i in range(6):
        np.testing.assert_allclose(batch["M"][i], d.mass_matrix(q[i, 1], P), rtol=1e-15)
        np.testing.assert_allclose(batch["G"][i], d.gravity_jacobian(q[i, 0], q[i, 1], P), rtol=1e-15)
        np.testing.assert_allclose(batch["tau"][i], d.link_torque(q[i], dq[i], ddq[i], P), rtol=1e-14)
        np.testing.assert_allclose(batch["dtau"][i], d.link_torque_rate(q[i], dq[i], ddq[i], d3q[i], P), rtol=1e-14)


def test_derivative_primitives_against_finite_differences():
    h = 1e-6
    for q1, q2 in RNG.uniform(-3, 3, (10, 2)):
        np.testing.assert_allclose(d.mass_matrix_d2(q2, P), (d.mass_matrix(q2 + h, P) - d.mass_matrix(q2 - h, P)) / (2 * h),
                                   atol=1e-8)
        np.testing.assert_allclose(d.mass_matrix_d2(q2, P, 2),
                                   (d.mass_matrix_d2(q2 + h, P) - d.mass_matrix_d2(q2 - h, P)) / (2 * h), atol=1e-8)
        G = np.column_stack([(d.gravity(q1 + h, q2, P) - d.gravity(q1 - h, q2, P)) / (2 * h),
                             (d.gravity(q1, q2 + h, P) - d.gravity(q1, q2 - h, P)) / (2 * h)])
        np.testing.assert_allclose(d.gravity_jacobian(q1, q2, P), G, atol=1e-7)
        gV = [(d.potential(q1 + h, q2, P) - d.potential(q1 - h, q2, P)) / (2 * h),
              (d.potential(q1, q2 + h, P) - d.potential(q1, q2 - h, P)) / (2 * h)]
        np.testing.assert_allclose(d.gravity(q1, q2, P), gV, atol=1e-7)


def test_link_torque_rate_is_the_time_derivative_along_a_motion():
    """d/dt τs(q(t), q̇(t), q̈(t)) by finite differences on q(t) = a sin(ωt) + b t² (+ coriolis_rate)."""
    a, w, b = np.array([0.7, 1.3]), np.array([1.1, 2.3]), np.array([0.2, -0.4])

    def motion(t):
        q = a * np.sin(w * t) + b * t * t
        dq = a * w * np.cos(w * t) + 2 * b * t
        ddq = -a * w * w * np.sin(w * t) + 2 * b
        d3q = -a * w ** 3 * np.cos(w * t)
        return q, dq, ddq, d3q

    for t in (0.3, 1.7, 4.2):
        h = 1e-5
        fd = (d.link_torque(*motion(t + h)[:3], P) - d.link_torque(*motion(t - h)[:3], P)) / (2 * h)
        np.testing.assert_allclose(d.link_torque_rate(*motion(t), P), fd, rtol=1e-7, atol=1e-6)


def test_link_torque_is_the_link_rows_of_f():
    """Inverse dynamics: with θ̈ from f, τs(q, q̇, θ̈) equals the transmission torque of the state."""
    for x in random_states(20):
        dx = d.f(0.0, x, np.zeros(2), P)
        np.testing.assert_allclose(d.link_torque(x[[0, 2]], x[[1, 3]], dx[[1, 3]], P), d.spring_torque(x, P),
                                   rtol=1e-10, atol=1e-8)


FRICTION = P.replace(fc1=0.4, fc2=0.15)


@pytest.mark.parametrize("model", MODELS[:2], ids=lambda m: m.name)
def test_jacobian_with_coulomb_friction_equals_finite_differences(model):
    # link rates of the size of ω_ε, where the friction's slope fc/ω_ε (40 N m s/rad) is felt
    from flexarm_mj.model.arm_terms import COULOMB_OMEGA_EPS

    for x in random_states(10):
        x[[1, 3]] = RNG.uniform(-2, 2, 2) * COULOMB_OMEGA_EPS
        u = RNG.normal(size=2) * 10
        A, _ = arm_jacobian(x, u, FRICTION, model)
        An = np.column_stack([(d.f(0, x + e, u, FRICTION, model) - d.f(0, x - e, u, FRICTION, model)) / 2e-8
                              for e in np.eye(8) * 1e-8])
        scale = np.abs(An) + np.abs(A).max(axis=1, keepdims=True) * 1e-9 + 1e-6
        assert np.max(np.abs(A - An) / scale) < 1e-5
        # the friction is in it: the Jacobian without friction misses by > 100 times the tolerance
        A0, _ = arm_jacobian(x, u, P, model)
        assert np.max(np.abs(A0 - An) / scale) > 1e-3


def test_energy_balance_closes_with_coulomb_friction():
    # E(t) + ∫D dt = E(0) with no current (dynamics.dissipation: dampers and the Coulomb friction);
    # the friction removes a good share of the energy here, so a balance without it does not close
    p = P.replace(ks=5.0, bs=0.05, J=0.01, fc1=0.4, fc2=0.15)
    x0 = np.array([0.5, 0.3, -0.4, 0.8, 0.55, 0.0, -0.35, 0.2])

    def rhs(t, y):
        return np.append(d.f(t, y[:8], np.zeros(2), p), d.dissipation(y[:8], p))

    sol = solve_ivp(rhs, (0, 1.0), np.append(x0, 0.0), method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=np.linspace(0, 1.0, 201))       # not stiff: spring 22 rad/s, friction slope/M 62 1/s
    assert sol.success
    E = np.array([d.energy(y[:8], p) for y in sol.y.T])
    D = sol.y[8]
    assert np.max(np.abs(E + D - E[0])) < 1e-7 * abs(E[0])
    # the friction's own share of D, as the same balance without it, misses by far more
    p0 = p.replace(fc1=0.0, fc2=0.0)
    D0 = np.concatenate([[0.0], np.cumsum(np.diff(sol.t) * 0.5 * np.add(*[
        np.array([d.dissipation(y[:8], p0) for y in sol.y.T])[k:len(sol.t) - 1 + k] for k in (0, 1)]))])
    assert np.max(np.abs(E + D0 - E[0])) > 1e-2 * abs(E[0])


def test_zero_coulomb_friction_skips_the_term():
    # fc = 0 (the default): f and the Jacobian are those of the arm before friction existed, bit for
    # bit (no ±0 added); fc > 0 changes them
    x = np.array([0.5, -0.3, -0.4, 0.0, 0.55, 0.1, -0.35, 0.2])
    u = np.array([1.0, -2.0])
    assert np.array_equal(d.f(0, x, u, P), d.f(0, x, u, P.replace(fc1=0.0, fc2=0.0)))
    assert not np.array_equal(d.f(0, x, u, P), d.f(0, x, u, FRICTION))
    from flexarm_mj.model.arm_terms import has_coulomb

    assert not has_coulomb(P) and has_coulomb(FRICTION) and has_coulomb(P.replace(fc2=1e-9))
