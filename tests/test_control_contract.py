"""The ControlLaw contract (flexarm_mj.control.base, items 1-7) for every registered controller.

Runs over ``REGISTRY`` itself, so a new controller is covered as soon as it is registered: shapes,
finiteness, batch = pointwise, and every Jacobian against central finite differences.
"""

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.control import REGISTRY, ControlLaw, Saturated, make_controller
from flexarm_mj.hardware import DCMotorParams

RNG = np.random.default_rng(8)


def _variants():
    """(label, case, law) for every registered controller, each option value, and saturation."""
    out = []
    for name, e in REGISTRY.items():
        if e.sampled:            # digital laws have the sampled contract (test_sampled_contract)
            continue
        case = fm.get_case(e.cases[0])
        p = case.default_params()
        opts = [{}]
        if "feedforward" in e.options:
            opts = [{"feedforward": ff} for ff in fm.control.FEEDFORWARDS]
        if "motor" in e.options:
            opts = [{"motor": DCMotorParams()}, {"motor": DCMotorParams(L=0.01)}]
        for model in e.models:
            for o in opts:
                law = make_controller(name, p, model, reference=case.reference, **o)
                out.append((f"{name}-{model}-{'-'.join(f'{k}={v}' for k, v in o.items()) or 'default'}", case, law))
    return out


VARIANTS = _variants()


def _sample(case, law, k):
    """A state near the reference (so that currents are moderate), its z, t and x_ref."""
    t = float(RNG.uniform(0.3, 5.0))
    xr = case.reference.value(t)
    x = xr + RNG.normal(scale=[0.05, 0.2, 0.05, 0.2, 0.05, 0.2, 0.05, 0.2])
    z = law.initial_state() + RNG.normal(scale=0.01, size=law.n_states)
    if isinstance(law, fm.control.VoltageDrive) and law.n_states:
        z = np.array([2.0])          # inside the drive's current limit
    return t, x, z, xr


def _fd(fun, v, h):
    cols = []
    for k in range(v.size):
        e = np.zeros(v.size)
        e[k] = h * (1.0 + abs(v[k]))
        cols.append((fun(v + e) - fun(v - e)) / (2 * e[k]))
    return np.column_stack(cols) if cols else np.zeros((np.size(fun(v)), 0))


def _check_contract(case, law):
    assert isinstance(law, ControlLaw)
    assert isinstance(law.name, str) and law.name
    nz = law.n_states
    assert isinstance(nz, int) and nz >= 0
    z0 = law.initial_state()
    assert z0.shape == (nz,) and np.all(np.isfinite(z0))
    T, X, Z, XR = [], [], [], []
    for k in range(4):
        t, x, z, xr = _sample(case, law, k)
        u = law.current(t, x, z, xr)
        assert u.shape == (2,) and np.all(np.isfinite(u))
        zd = law.state_derivative(t, x, z, xr)
        assert np.shape(zd) == (nz,) and np.all(np.isfinite(zd))
        du_dx, du_dz, dzd_dx, dzd_dz = law.jacobians(t, x, z, xr)
        assert du_dx.shape == (2, 8) and du_dz.shape == (2, nz)
        assert dzd_dx.shape == (nz, 8) and dzd_dz.shape == (nz, nz)
        scale = 1.0 + np.abs(du_dx).max()
        fd = _fd(lambda v: law.current(t, v, z, xr), x, 1e-7)
        np.testing.assert_allclose(du_dx, fd, rtol=1e-5, atol=1e-6 * scale)
        if nz:
            np.testing.assert_allclose(du_dz, _fd(lambda v: law.current(t, x, v, xr), z, 1e-7),
                                       rtol=1e-5, atol=1e-6 * scale)
            np.testing.assert_allclose(dzd_dx, _fd(lambda v: law.state_derivative(t, v, z, xr), x, 1e-7),
                                       rtol=1e-5, atol=1e-8 * (1 + np.abs(dzd_dx).max()))
            np.testing.assert_allclose(dzd_dz, _fd(lambda v: law.state_derivative(t, x, v, xr), z, 1e-7),
                                       rtol=1e-5, atol=1e-8 * (1 + np.abs(dzd_dz).max()))
        T.append(t), X.append(x), Z.append(z), XR.append(xr)
    U = law.currents(np.array(T), np.array(X), np.array(Z).reshape(4, nz), np.array(XR))
    assert U.shape == (4, 2)
    for k in range(4):
        np.testing.assert_allclose(U[k], law.current(T[k], X[k], Z[k], XR[k]), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("label,case,law", VARIANTS, ids=[v[0] for v in VARIANTS])
def test_contract(label, case, law):
    _check_contract(case, law)


@pytest.mark.parametrize("label,case,law", VARIANTS[::2], ids=[v[0] for v in VARIANTS[::2]])
def test_contract_saturated(label, case, law):
    """Saturation: one motor clipped, one free, at each sample (limits set from the free current)."""
    t, x, z, xr = _sample(case, law, 0)
    u = np.abs(law.current(t, x, z, xr))
    sat = Saturated(law, np.maximum([0.5 * u[0], 2.0 * u[1]], 1e-3))
    _check_contract(case, sat)
    du_dx = sat.jacobians(t, x, z, xr)[0]
    if u[0] > 2e-3:
        assert np.all(du_dx[0] == 0.0)


SAMPLED = [n for n, e in REGISTRY.items() if e.sampled]


@pytest.mark.parametrize("name", SAMPLED)
def test_sampled_contract(name):
    """A sampled law (flexarm_mj.control.digital): a period, a reference, an initial state, and a
    ``SampledRun`` whose every sample returns a hold inside the drive's limits, for each case."""
    from flexarm_mj.control.digital import SampledRun, is_sampled

    for case_name in REGISTRY[name].cases:
        case = fm.get_case(case_name)
        law = make_controller(name, case.default_params(), reference=case.reference,
                              start_pose=tuple(case.x0[0::2]))
        assert is_sampled(law) and not isinstance(law, ControlLaw)
        assert law.period > 0 and np.all(np.isfinite(law.initial_state()))
        run = SampledRun(law, np.asarray(case.x0, float))
        for k in range(5):
            t = k * law.period
            x = case.reference.value(t) + RNG.normal(scale=0.01, size=8)
            hold = run.sample(k, t, x)
            i = hold.current(x[5::2])
            assert i.shape == (2,) and np.all(np.isfinite(i)) and np.all(np.abs(i) <= law.drive.i_max + 1e-12)


def test_registry_lists_every_controller_with_its_cases():
    assert set(REGISTRY) >= {"pd", "pd_ff", "pid_ff", "gc", "flat", "voltage"}
    assert fm.CONTROLLERS == ("pd", "pd_ff", "pid_ff")
    for name, e in REGISTRY.items():
        assert set(e.cases) <= set(fm.CASES) and e.cases
        assert set(e.models) <= {"corrected", "printed"} and e.models
        assert e.summary


def test_registry_refuses_incompatible_use():
    with pytest.raises(fm.ParameterError, match="case3"):
        fm.simulate("case3", "pd", duration=0.1)
    with pytest.raises(fm.ParameterError, match="voltage"):
        fm.simulate("case1", "voltage", duration=0.1)
    with pytest.raises(fm.ParameterError, match="corrected"):
        fm.simulate("case1", "gc", model="printed", duration=0.1)
    with pytest.raises(fm.ParameterError, match="does not apply"):
        make_controller("pd", feedforward="physical")


def test_a_broken_jacobian_fails_the_contract():
    """The contract check can fail: a law whose Jacobian misses the gravity feedforward term."""
    case = fm.get_case("case1")
    law = make_controller("pd_ff", case.default_params(), reference=case.reference)

    class Broken:
        name, n_states = "broken", 0
        initial_state = law.initial_state
        current, currents, state_derivative = law.current, law.currents, law.state_derivative

        def jacobians(self, t, x, z, xr):
            return (-law.K.copy(), np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0)))

    with pytest.raises(AssertionError):
        _check_contract(case, Broken())
