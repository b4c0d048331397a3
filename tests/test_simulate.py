"""Public API and closed-loop behaviour: steady errors, the paper's Tables 2-3, results on disk."""

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model import dynamics as d

PAPER_T2_PD = np.array([0.02022, 0.005444, -0.01863, -0.002884])   # Table 2, PD column
PAPER_T3_PD = np.array([0.01611, 0.009913, -0.01453, 0.02739])     # Table 3, PD column


@pytest.fixture(scope="module")
def case1_pd():
    return fm.simulate("case1", "pd")


def test_result_fields(case1_pd):
    r = case1_pd
    N = r.t.size
    assert r.t.shape == (N,) and r.x.shape == (N, 8) and r.x_ref.shape == (N, 8)
    assert r.current.shape == (N, 2) and r.error.shape == (N, 8)
    assert np.allclose(r.error, r.x_ref - r.x)
    assert r.t[0] == 0.0 and np.isclose(r.t[-1], 20.0)
    assert r.max_error().shape == (8,) and r.iae().shape == (8,)
    assert np.all(r.iae() >= r.iae(window=(15, 20)))


def test_case1_pd_steady_error_is_spring_deflection(case1_pd):
    r = case1_pd
    k = np.searchsorted(r.t, 19.0)
    x = r.x[k]
    g = d.gravity(x[0], x[2], r.params)
    e = r.error[k]
    # e1 − e5 = (θM1 − θ1) = g1(x)/ks and e3 − e7 = g2(x)/ks, within 1 %
    assert abs((e[0] - e[4]) / (g[0] / r.params.ks) - 1) < 0.01
    assert abs((e[2] - e[6]) / (g[1] / r.params.ks) - 1) < 0.01
    assert abs(e[0]) > 0.01  # the sag is there: PD does not remove it


def test_table2_pd_row_reproduced_with_printed_model():
    r = fm.simulate("case1", "pd", model="printed")
    ours = -r.max_error()[[0, 2, 4, 6]]  # the paper's tables hold x − x_ref
    assert np.all(np.abs(ours / PAPER_T2_PD - 1) < 0.005), ours


def test_table3_pd_column_reproduced_with_printed_model():
    r = fm.simulate("case2", "pd", model="printed", params=fm.variant("L2_0.05_M2_1"))
    ours = -r.max_error()[[0, 2, 4, 6]]
    assert np.all(np.abs(ours / PAPER_T3_PD - 1) < 0.05), ours


def test_pid_integral_settles_current():
    r = fm.simulate("case1", "pid_ff")
    late = r.t > 15
    assert np.ptp(r.current[late], axis=0).max() < 1e-3 * np.abs(r.current[late]).max()


def test_feedforward_physical_is_holding_current():
    c = fm.make_controller("pd_ff", fm.ArmParams())
    x, u = d.static_state(np.pi / 3, np.pi / 2, fm.ArmParams())
    assert np.allclose(c.feedforward_current(x), d.gravity(x[0], x[2], fm.ArmParams()) / 0.8)


def test_controller_jacobian_matches_fd():
    for name, ff in [("pd_ff", "physical"), ("pid_ff", "eq14"), ("pd_ff", "eq14_minv")]:
        c = fm.make_controller(name, fm.ArmParams(), "printed", feedforward=ff)
        x = np.array([0.9, 0.1, 1.2, -0.3, 0.95, 0.0, 1.1, 0.2])
        xr = fm.get_case("case1").reference.value(0.0)
        z = np.array([3.0, -2.0])[:c.n_states]          # z has shape (nz,): the integral states, if any
        du_dx = c.jacobians(0, x, z, xr)[0]
        fd = np.column_stack([(c.current(0, x + e, z, xr) - c.current(0, x - e, z, xr)) / 2e-6
                              for e in np.eye(8) * 1e-6])
        assert np.allclose(du_dx, fd, rtol=1e-6, atol=1e-3)


def test_unstable_run_raises():
    with pytest.raises(fm.SimulationError, match="unstable"):
        fm.simulate("case1", "pd", gain="paper")   # Eq. 18 as printed on the corrected physics


def test_save_and_load(tmp_path, case1_pd):
    p = case1_pd.save(tmp_path / "run.npz")
    with np.load(p) as z:
        assert set(z.files) == set(fm.NPZ_KEYS)
    r2 = fm.SimResult.load(p)
    assert np.array_equal(r2.x, case1_pd.x) and r2.params == case1_pd.params
    assert not list(tmp_path.glob(".tmp-*"))


@pytest.mark.parametrize("kwargs,match", [
    (dict(case="case9"), "unknown case"),
    (dict(controller="lqg"), "unknown controller"),
    (dict(engine="ode45"), "unknown engine"),
    (dict(duration=-1.0), "duration"),
    (dict(duration=float("nan")), "duration"),
    (dict(model="ideal"), "unknown model"),
    (dict(bogus=1), "unknown option"),
])
def test_bad_arguments(kwargs, match):
    args = dict(case="case1", controller="pd", duration=0.1)
    args.update(kwargs)
    with pytest.raises(fm.ParameterError, match=match):
        fm.simulate(**args)


def test_reference_derivatives_are_consistent():
    ref = fm.get_case("case2").reference
    for t in [0.3, 2.0, 7.7]:
        for k in range(4):
            num = (ref.angles(t + 1e-6, k) - ref.angles(t - 1e-6, k)) / 2e-6
            assert np.allclose(num, ref.angles(t, k + 1), atol=1e-6)
        v = ref.value(t)
        assert np.allclose(v[0::2], ref.angles(t, 0)) and np.allclose(v[1::2], ref.angles(t, 1))
    assert np.allclose(ref.values(np.array([0.3, 2.0])), [ref.value(0.3), ref.value(2.0)])


def test_batch_currents_equal_pointwise():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(7, 8))
    Xr = rng.normal(size=(7, 8))
    for model in ("corrected", "printed"):
        for name, ff in [("pd", "physical"), ("pd_ff", "physical"), ("pd_ff", "eq14"), ("pid_ff", "eq14"),
                         ("pd_ff", "eq14_minv")]:
            c = fm.make_controller(name, fm.ArmParams(), model, **({} if name == "pd" else {"feedforward": ff}))
            Z = rng.normal(size=(7, c.n_states))
            U = c.currents(np.zeros(7), X, Z, Xr)
            for i in range(7):
                assert np.allclose(U[i], c.current(0.0, X[i], Z[i], Xr[i]), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", ["law", "engine_name", "t_end", "options", "plant", "stepper"])
@pytest.mark.parametrize("controller", ["lab", "pd"])
def test_an_unknown_option_is_named_before_any_design(name, controller):
    """An option no path accepts (one named like an internal argument among them) is a
    ParameterError naming it and listing what the call accepts, never a TypeError."""
    with pytest.raises(fm.ParameterError) as e:
        fm.simulate("case2", controller, duration=0.01, **{name: "lab"})
    msg = str(e.value)
    assert f"unknown option {name!r}" in msg and "dt_out" in msg and "point" in msg, msg
    assert ("encoder_counts" in msg) == (controller == "lab"), msg


def test_engines_run_takes_an_option_named_law():
    """engines.run's own arguments are positional only: ``law=`` is an option, refused as unknown."""
    from flexarm_mj import engines
    from flexarm_mj.control import make_controller
    case = fm.get_case("case1")
    law = make_controller("pd", case.default_params(), "corrected", reference=case.reference)
    with pytest.raises(fm.ParameterError, match="unknown option 'law'"):
        engines.run(case, law, "analytic", case.default_params(), "corrected", 0.1, law=1)
