"""LQR design: the solve is checked (residual, float64 eigenvalues), refuses bad designs, matches Eq. 18."""

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.control import design as D


@pytest.mark.parametrize("model", ["corrected", "printed"])
@pytest.mark.parametrize("point", D.OPERATING_POINTS)
def test_lqr_residual_and_stability(model, point):
    d = fm.design_lqr(model=model, point=point)
    A, B, K, S = d.A, d.B, d.K, d.S
    res = A.T @ S + S @ A - S @ B @ np.linalg.solve(D.PAPER_R, B.T @ S) + D.PAPER_Q
    assert np.linalg.norm(res) / np.linalg.norm(D.PAPER_Q) < 1e-6
    assert np.allclose(S, S.T, rtol=1e-8, atol=1e-6 * np.abs(S).max())
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0)


def test_lqr_refuses_uncontrollable_unstable():
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(fm.DesignError):
        fm.lqr(A, B, np.eye(2), np.eye(1))


def test_lqr_refuses_bad_residual(monkeypatch):
    import scipy.linalg

    d = fm.design_lqr(model="corrected")

    def wrong(A, B, Q, R):
        return np.eye(A.shape[0])

    monkeypatch.setattr(scipy.linalg, "solve_continuous_are", wrong)
    with pytest.raises(fm.DesignError, match="residual"):
        fm.lqr(d.A, d.B)


def test_sign_convention_u_equals_minus_Kx():
    # the corrected model is stabilised by negative position feedback
    d = fm.design_lqr(model="corrected")
    assert d.K[0, 0] > 0 and d.K[1, 2] > 0


@pytest.mark.parametrize("point", ["printed_A_theta2_pi2", "printed_A"])
def test_printed_model_reproduces_eq18_main_entries(point):
    K = fm.design_lqr(model="printed", point=point).K  # same sign as the paper's (U = K e)
    main = [(0, 0), (0, 4), (0, 5), (1, 2), (1, 6), (1, 7)]
    for i, j in main:
        assert abs(K[i, j] / D.PAPER_K[i, j] - 1) < 0.01, (i, j, K[i, j], D.PAPER_K[i, j])
    assert np.all(np.sign(K) == np.sign(D.PAPER_K))


def test_paper_gain_unstable_on_corrected_physics():
    d = fm.design_lqr(model="corrected", point="case1_ref")
    E = np.linalg.eigvals(d.A - d.B @ D.PAPER_K)
    assert E.real.max() > 0


def test_linearize_includes_gravity():
    x, u, _ = D.operating_point("case1_ref", fm.ArmParams())
    A1, _ = D.linearize(fm.ArmParams(), x, u, include_gravity=True)
    A0, _ = D.linearize(fm.ArmParams(), x, u, include_gravity=False)
    assert abs(A1[1, 0] - A0[1, 0]) > 1.0
