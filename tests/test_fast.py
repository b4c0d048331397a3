"""The fast path (issue 14): one definition of the model with two back ends, CVODES in error
coordinates as the analytic engine's default, Radau kept, fallback, batches."""

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model import dynamics as d
from flexarm_mj.model import symbolic as s
from flexarm_mj.model.arm_terms import COULOMB_OMEGA_EPS
from flexarm_mj.model.forms import ARM_FIELDS, arm_vector
from flexarm_mj.model.cases import get_case
from flexarm_mj import engines
from flexarm_mj.engines import analytic, cvodes

RNG = np.random.default_rng(20261214)
PARAMS = [fm.ArmParams(), fm.variant("L2_0.05_M2_1"), fm.variant("L2_0.10_M2_0.05")]
#: with the link joints' Coulomb friction (ω_ε = 0.01 rad/s)
FRICTION = fm.variant("L2_0.05_M2_1").replace(fc1=0.4, fc2=0.15)
MODELS = [d.CORRECTED, d.PRINTED, d.ModelSpec("mixed", inverse="printed", coriolis="physical")]
POS = [0, 2, 4, 6]


def _states(n):
    return RNG.uniform(-3, 3, (n, 8)) * np.array([1, 20, 1, 20, 1, 20, 1, 20]), RNG.normal(size=(n, 2)) * 20


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_numpy_and_casadi_models_agree_to_1e12(model):
    X, U = _states(200)
    for p in PARAMS + [FRICTION]:
        F = s.model_function(model)
        a = np.array([d.f(0.0, x, u, p, model) for x, u in zip(X, U)])
        b = np.array(F.map(len(X))(X.T, U.T, arm_vector(p))).T
        assert np.max(np.abs(a - b) / (1.0 + np.abs(a))) < 1e-12


def _printed_coriolis_k(P: np.ndarray, dq1: float, dq2: float) -> np.ndarray:
    """Printed Coriolis term of Eq. 12 divided by h = M2L1L2 sin θ2."""
    w = 2.0 * (2.0 * dq1 + dq2) * dq1
    return np.array([P[0, 1] * w - P[0, 0] * dq2 * dq2, P[1, 1] * w + P[1, 0] * dq2 * dq2])


def hand_jacobian(x, u, params, model):
    """The Jacobians of ``dynamics.f`` written by hand (an independent check of the automatic
    differentiation that ``symbolic.arm_jacobian`` returns).

    Returns
    -------
    A : ndarray, shape (8, 8)
        ∂f/∂x, gravity and Coriolis terms included.
    B : ndarray, shape (8, 2)
        ∂f/∂u.
    """
    p = params
    q1, dq1, q2, dq2, m1, dm1, m2, dm2 = x
    P, dP = d.mass_matrix_inverse_used(q2, p, model)
    h = p.M2 * p.L1 * p.L2 * np.sin(q2)
    dh = p.M2 * p.L1 * p.L2 * np.cos(q2)
    g = d.gravity(q1, q2, p)
    G = d.gravity_jacobian(q1, q2, p)
    r = d.spring_torque(x, p) - p.ka * np.array([dq1, dq2]) - g
    # dr/d(q1, q2), dr/d(dq1, dq2)
    dr_dq = -p.ks * np.eye(2) - G
    dr_ddq = -(p.bs + p.ka) * np.eye(2)
    if p.fc1 or p.fc2:                # the link joints' Coulomb friction −fc·tanh(θ̇/ω_ε), its slope by hand
        w = np.array([dq1, dq2]) / COULOMB_OMEGA_EPS
        fc = np.array([p.fc1, p.fc2])
        r = r - fc * np.tanh(w)
        dr_ddq = dr_ddq - np.diag(fc / COULOMB_OMEGA_EPS / np.cosh(w) ** 2)
    cor_dq2 = np.zeros(2)  # explicit θ2-dependence of the Coriolis part (beyond P)
    cor_ddq = np.zeros((2, 2))
    if model.coriolis == "physical":
        r = r - d.coriolis(q2, dq1, dq2, p)
        dr_dq[:, 1] -= dh * np.array([-(2.0 * dq1 * dq2 + dq2 * dq2), dq1 * dq1])
        dr_ddq = dr_ddq - np.array([[-2.0 * h * dq2, -2.0 * h * (dq1 + dq2)], [2.0 * h * dq1, 0.0]])
    else:
        k = _printed_coriolis_k(P, dq1, dq2)
        cor_dq2 = dh * k + h * _printed_coriolis_k(dP, dq1, dq2)
        w1 = 2.0 * (4.0 * dq1 + dq2)
        w2 = 2.0 * dq1
        cor_ddq = h * np.array([
            [P[0, 1] * w1, P[0, 1] * w2 - 2.0 * P[0, 0] * dq2],
            [P[1, 1] * w1, P[1, 1] * w2 + 2.0 * P[1, 0] * dq2],
        ])
    da_dq = P @ dr_dq
    da_dq[:, 1] += dP @ r + cor_dq2
    da_ddq = P @ dr_ddq + cor_ddq
    A = np.zeros((8, 8))
    A[0, 1] = A[2, 3] = A[4, 5] = A[6, 7] = 1.0
    for i, row in enumerate((1, 3)):
        A[row, 0] = da_dq[i, 0]
        A[row, 2] = da_dq[i, 1]
        A[row, 1] = da_ddq[i, 0]
        A[row, 3] = da_ddq[i, 1]
        A[row, 4] = P[i, 0] * p.ks
        A[row, 6] = P[i, 1] * p.ks
        A[row, 5] = P[i, 0] * p.bs
        A[row, 7] = P[i, 1] * p.bs
    s = model.motor_spring_sign
    for row, ql, dql, mm, dmm in ((5, 0, 1, 4, 5), (7, 2, 3, 6, 7)):
        A[row, ql] = s * p.ks / p.J
        A[row, dql] = p.bs / p.J
        A[row, mm] = -p.ks / p.J
        A[row, dmm] = -(p.bs + p.bv) / p.J
    B = np.zeros((8, 2))
    B[5, 0] = B[7, 1] = p.kt / p.J
    return A, B


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_the_jacobian_by_automatic_differentiation_equals_the_hand_written_one(model):
    # symbolic.arm_jacobian (CasADi AD of the single source) against hand_jacobian: an independent check
    X, U = _states(30)
    for p, rates in ((PARAMS[1], 1.0), (FRICTION, 1e-3)):    # friction: link rates ≤ 0.06 rad/s, its slope felt
        for xi, ui in zip(X, U):
            xi = xi * np.array([1, rates, 1, rates, 1, 1, 1, 1])
            A, B = hand_jacobian(xi, ui, p, model)
            Aa, Ba = s.arm_jacobian(xi, ui, p, model)
            assert np.allclose(Aa, A, rtol=1e-10, atol=1e-10 * np.abs(A).max())
            assert np.allclose(Ba, B, rtol=1e-12, atol=0)


@pytest.mark.parametrize("name,opts", [("pd", {}), ("pd_ff", {}), ("pd_ff", {"feedforward": "eq14"}),
                                       ("pd_ff", {"feedforward": "eq14_minv"}), ("pid_ff", {}), ("gc", {})])
@pytest.mark.parametrize("case_name", ["case1", "case2"])
def test_symbolic_laws_and_references_equal_the_numpy_ones(name, opts, case_name):
    case = get_case(case_name)
    p = case.default_params()
    models = [d.CORRECTED] + ([d.PRINTED] if name != "gc" else [])
    for model in models:
        law = fm.make_controller(name, p, model, reference=case.reference, **opts)
        lf, why = s.law_form(law)
        rf, why_r = s.reference_form(case.reference)
        assert lf is not None and rf is not None, why + why_r
        L, R = s.law_function(lf), s.reference_function(rf)
        for t in RNG.uniform(0, 20, 20):
            x = case.reference.value(t) + RNG.normal(size=8) * [0.1, 1, 0.1, 1, 0.1, 1, 0.1, 1]
            z = RNG.normal(size=law.n_states)
            xr, xrd = (np.array(v).ravel() for v in R(t, rf.values))
            assert np.allclose(xr, case.reference.value(t), rtol=0, atol=1e-14)
            acc = np.zeros(8)
            acc[0::2], acc[1::2] = case.reference.angles(t, 1), case.reference.angles(t, 2)
            assert np.allclose(xrd, acc, rtol=0, atol=1e-14)
            u, zd = (np.array(v).ravel() for v in L(t, x, z, xr, lf.values))
            u_np = law.current(t, x, z, xr)
            scale = np.abs(law.K).max() * np.abs(xr - x).max() + np.abs(u_np).max()
            assert np.max(np.abs(u - u_np)) <= 1e-12 * scale
            assert np.allclose(zd, law.state_derivative(t, x, z, xr), rtol=1e-12, atol=1e-12)


def test_fast_path_case2_pd_within_3e8_of_a_tight_reference():
    # tight reference: CVODES at 1e-12 in error coordinates (≈40 ms; it agrees with scipy Radau at
    # rtol 1e-10, atol 1e-12 to the figure given in docs/speed.md). The default path must be the
    # fast one and within 3e-8 rad on θ1, θ2, θM1, θM2; Radau's default is ~1.5e-7 away.
    case = get_case("case2")
    p = case.default_params()
    r = fm.simulate("case2", "pd")
    assert r.info["solver"] == "cvodes" and "fallback" not in r.info
    law = fm.make_controller("pd", p)
    tight = engines.run(case, law, "analytic", p, d.CORRECTED, 20.0, method="cvodes", rtol=1e-12, atol=1e-12)
    err = np.abs(r.x - tight.x)[:, POS].max()
    assert err <= 3e-8, err
    looser = engines.run(case, law, "analytic", p, d.CORRECTED, 20.0, method="cvodes", rtol=1e-7, atol=1e-7)
    assert np.abs(looser.x - tight.x)[:, POS].max() > 3e-8   # the check can fail


def test_radau_kept_as_the_reference_with_its_tolerances():
    r = fm.simulate("case1", "pd", duration=0.3, method="radau")
    assert r.info["solver"] == "scipy Radau" and r.info["rtol"] == 1e-6 and r.info["atol"] == 1e-6
    r2 = fm.simulate("case1", "pd", duration=0.3, method="radau", rtol=1e-7, atol=1e-9)
    assert (r2.info["rtol"], r2.info["atol"]) == (1e-7, 1e-9)
    f = fm.simulate("case1", "pd", duration=0.3)
    assert f.info["solver"] == "cvodes" and f.t.shape == r.t.shape
    assert np.abs(f.x - r2.x)[:, POS].max() < 1e-6


class _Toy:
    """A user law with the numeric contract only (no symbolic form): pd's currents, halved."""

    name, n_states = "toy", 0

    def __init__(self, inner):
        self.inner = inner

    def initial_state(self):
        return np.zeros(0)

    def current(self, t, x, z, xr):
        return 0.5 * self.inner.current(t, x, z, xr)

    def currents(self, t, X, Z, XR):
        return 0.5 * self.inner.currents(t, X, Z, XR)

    def state_derivative(self, t, x, z, xr):
        return np.zeros(0)

    def jacobians(self, t, x, z, xr):
        du, *rest = self.inner.jacobians(t, x, z, xr)
        return (0.5 * du, *rest)


def test_a_user_law_without_symbolic_form_runs_on_radau_with_a_warning():
    law = _Toy(fm.make_controller("pd", fm.ArmParams()))
    with pytest.warns(UserWarning, match="no symbolic form.*scipy Radau"):
        r = fm.simulate("case1", law, duration=0.05)
    assert r.info["method"] == "radau" and "no symbolic form" in r.info["fallback"]
    with pytest.raises(fm.ParameterError, match="method 'cvodes' cannot run this law"):
        fm.simulate("case1", law, duration=0.05, method="cvodes")
    with pytest.warns(UserWarning, match="toy"):      # a saturated user law has no form either
        r = fm.simulate("case1", fm.control.Saturated(law, 50.0), duration=0.05)
    assert "toy" in r.info["fallback"]


def test_method_option_is_checked():
    with pytest.raises(fm.ParameterError, match="method"):
        fm.simulate("case1", "pd", duration=0.1, method="idas")
    with pytest.raises(fm.ParameterError, match="option 'solver' is now 'method'"):
        fm.simulate("case1", "pd", duration=0.1, solver="radau")


def test_unstable_loop_fails_with_time_and_state():
    case = get_case("case1")
    p = case.default_params()
    law = fm.make_controller("pd", p)
    law.K = -law.K
    with pytest.raises(fm.SimulationError, match="t ="):
        engines.run(case, law, "analytic", p, d.CORRECTED, 2.0, method="cvodes")


def test_batch_equals_single_runs_and_reuses_the_compiled_loop():
    case = get_case("case2")
    ps = [fm.variant(v) for v in ("L2_0.05_M2_1", "L2_0.10_M2_0.1", "L2_0.05_M2_0.1")]
    laws = [fm.make_controller("pid_ff", p) for p in ps]
    batch = cvodes.run_many(case, laws, ps, d.CORRECTED, 2.0, threads=2)
    for law, p, b in zip(laws, ps, batch):
        one = engines.run(case, law, "analytic", p, d.CORRECTED, 2.0, method="cvodes")
        assert one.info["build_s"] == 0.0            # the same compiled integrator as the batch
        assert np.abs(one.x - b.x)[:, POS].max() <= 1e-8
        assert np.array_equal(one.current, b.current) or np.allclose(one.current, b.current, rtol=1e-9)


def test_a_run_bdf_handles_badly_falls_back_to_radau():
    # printed model, L2 = 0.05, M2 = 0.1: a lightly damped mode at ~-3.9e5 ± 4.9e6i 1/s, outside
    # the stability region of BDF orders 3-5; CVODES exhausts its step budget within 0.05 s
    case = get_case("case2")
    p = fm.variant("L2_0.05_M2_0.1")
    law = fm.make_controller("pd", p, "printed")
    with pytest.raises(fm.StepBudgetExceeded):
        engines.run(case, law, "analytic", p, d.PRINTED, 0.05, method="cvodes")
    r = engines.run(case, law, "analytic", p, d.PRINTED, 0.05)
    assert r.info["solver"] == "scipy Radau" and "steps" in r.info["fallback"]


def test_rates_scaled_tolerance_keeps_gc_cheap_and_accurate():
    # gc on case 2 (L2 = 0.05, M2 = 1): with one absolute tolerance on angles and rates CVODES took
    # ~2e5 steps (1.3 s) chasing rate errors of ~1e-10 rad/s; integrating the rates scaled by
    # 1/RATE_SCALE it takes ~2.5k at ≤ 3e-8 rad from a tight reference
    case = get_case("case2")
    p = case.default_params()
    law = fm.make_controller("gc", p, reference=case.reference)
    r = engines.run(case, law, "analytic", p, d.CORRECTED, 20.0, method="cvodes")
    assert r.info["atol_rates"] == pytest.approx(analytic.RATE_SCALE * r.info["atol"])
    tight = engines.run(case, law, "analytic", p, d.CORRECTED, 20.0, method="cvodes", rtol=1e-12, atol=1e-12)
    assert np.abs(r.x - tight.x)[:, POS].max() <= 3e-8
    assert r.info["nsteps"] < 10_000, r.info["nsteps"]


def test_reference_samples_are_cached_but_returned_as_copies():
    case = get_case("case2")
    grid = np.linspace(0.0, 2.0, 2001)
    a = cvodes.reference_samples(case.reference, grid)
    assert np.array_equal(a, case.reference.values(grid))
    a[:] = 0.0                                            # a user writing into r.x_ref
    assert np.array_equal(cvodes.reference_samples(case.reference, grid), case.reference.values(grid))


def test_lqr_design_leaves_no_blas_thread_spinning():
    # scipy's CARE solver hands 8x8 triangular solves to an OpenBLAS worker that then busy-waits
    # ~0.1 s (a core spinning after every design); design.lqr runs it on one BLAS thread
    import os
    import threading
    import time

    if not os.path.isdir("/proc/self/task"):
        pytest.skip("needs /proc (Linux)")
    me = threading.get_native_id()

    def others_ns():
        tot = 0
        for tid in os.listdir("/proc/self/task"):
            if int(tid) != me:
                try:
                    with open(f"/proc/self/task/{tid}/schedstat") as fh:
                        tot += int(fh.read().split()[0])
                except OSError:
                    pass
        return tot

    from flexarm_mj.control import design

    A, B = design.linearize(fm.variant("L2_0.05_M2_1"))
    time.sleep(0.15)                      # let any earlier BLAS worker fall asleep
    design.lqr(A, B)                      # the solve itself (design_lqr caches its designs)
    n0, t0 = others_ns(), time.perf_counter()
    while time.perf_counter() - t0 < 0.03:
        pass
    assert (others_ns() - n0) * 1e-9 < 0.005   # without the limit: ~0.02-0.03 s of the 0.03 s window


def test_lqr_designs_are_cached_as_independent_copies():
    from flexarm_mj.control import design

    a = design.design_lqr(fm.ArmParams(), "corrected", "printed_A_theta2_pi2")
    a.K[:] = 0.0                          # a caller writing into its design
    b = design.design_lqr(fm.ArmParams(), "corrected", "printed_A_theta2_pi2")
    A, B = design.linearize(fm.ArmParams(), *design.operating_point("printed_A_theta2_pi2", fm.ArmParams())[:2],
                            include_gravity=False)
    assert np.array_equal(b.K, design.lqr(A, B)[0])
    c = design.design_lqr(fm.ArmParams(), "corrected", "printed_A_theta2_pi2", Q=2.0 * design.PAPER_Q)
    assert not np.allclose(c.K, b.K)      # another Q is another design


def test_last_state_of_a_failed_run():
    """Where a failed CVODES run got to: the last sample before the solver's time, in plain coordinates."""

    class Buf:
        def __init__(self, tcur):
            self.tcur = tcur

        def stats(self):
            return {"tcur": self.tcur}

    case, grid = get_case("case2"), np.linspace(0.0, 1.0, 11)
    out, scale = np.arange(11 * 8, dtype=float).reshape(11, 8), np.full(8, 2.0)
    t, x = cvodes.last_state(Buf(0.55), out, case, grid, scale)
    assert t == 0.55
    np.testing.assert_array_equal(x, out[5] * 2.0 + case.reference.value(0.5))
    np.testing.assert_array_equal(cvodes.last_state(Buf(0.55), out, case, grid)[1], out[5] + case.reference.value(0.5))
    t, x = cvodes.last_state(Buf(float("nan")), out, case, grid)          # time unknown: the initial state
    assert np.isnan(t) and np.array_equal(x, np.asarray(case.x0, float))
