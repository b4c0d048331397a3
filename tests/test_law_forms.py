"""Each law's and reference's formula written once (contract item 9): the compiled form equals the
numeric law, every registered continuous law has one on its cases, the compiled runs agree with
scipy Radau, and a law without a form still runs."""

import ast
import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model import symbolic as s
from flexarm_mj.model.cases import BlendedReference, get_case
from flexarm_mj import engines
from flexarm_mj.control import REGISTRY, LawBase, Saturated, make_controller
from flexarm_mj.hardware import DCMotorParams

RNG = np.random.default_rng(20261220)
POS = [0, 2, 4, 6]
MOTORS = [DCMotorParams(), DCMotorParams(L=0.01), DCMotorParams(ramp=0.0, i_max=3.0),
          DCMotorParams(L=1e-3, i_max=3.0, profile=((0.0, 0.0), (1.0, 10.0), (3.0, -5.0), (4.0, -5.0)))]


def _variants():
    """(label, case, law) for every registered continuous law × case × model × option value."""
    out = []
    for name, e in REGISTRY.items():
        if e.sampled:
            continue
        opts = [{}]
        if "feedforward" in e.options:
            opts = [{"feedforward": ff} for ff in fm.control.FEEDFORWARDS]
        if "motor" in e.options:
            opts = [{"motor": m} for m in MOTORS]
        for case_name in e.cases:
            case = get_case(case_name)
            for model in e.models:
                for o in opts:
                    law = make_controller(name, case.default_params(), model, reference=case.reference, **o)
                    out.append((f"{name}-{case_name}-{model}-{len(out)}", case, law))
    return out


VARIANTS = _variants()


def _samples(case, law, n=12):
    """Random times and states around the reference; z around z(0) (the armature current spread
    over both sides of the drive's limit, so that the clip and the hold are exercised)."""
    T = RNG.uniform(0.0, 6.0, n)
    XR = case.reference.values(T)
    X = XR + RNG.normal(size=(n, 8)) * [0.2, 2, 0.2, 2, 0.2, 2, 0.2, 2]
    Z = law.initial_state() + RNG.normal(size=(n, law.n_states)) * 0.05
    inner = getattr(law, "inner", law)
    if isinstance(inner, fm.control.VoltageDrive) and law.n_states:
        Z = RNG.uniform(-2.0, 2.0, (n, 1)) * inner.motor.i_max
        Z[:2] = [[inner.motor.i_max], [-inner.motor.i_max]]       # at the limit: held or released
    return T, X, Z, XR


def _check_form(case, law):
    lf, why = s.law_form(law)
    assert lf is not None, why
    L = s.law_function(lf)
    T, X, Z, XR = _samples(case, law)
    U, ZD = (np.array(a).T for a in L.map(T.size)(T[None, :], X.T, Z.T, XR.T, lf.values))
    U_np = np.array([law.current(t, x, z, xr) for t, x, z, xr in zip(T, X, Z, XR)])
    ZD_np = np.array([law.state_derivative(t, x, z, xr) for t, x, z, xr in zip(T, X, Z, XR)]).reshape(T.size, -1)
    scale = 1.0 + np.abs(U_np).max() + np.abs(getattr(law, "inner", law).K).max() * np.abs(XR - X).max()
    assert np.max(np.abs(U - U_np)) <= 1e-12 * scale, np.max(np.abs(U - U_np))
    if law.n_states:
        assert np.max(np.abs(ZD - ZD_np)) <= 1e-12 * (1.0 + np.abs(ZD_np).max())
    np.testing.assert_allclose(law.currents(T, X, Z, XR), U_np, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("label,case,law", VARIANTS, ids=[v[0] for v in VARIANTS])
def test_symbolic_form_equals_the_numeric_law(label, case, law):
    _check_form(case, law)
    u = np.abs(law.currents(*_samples(case, law)))
    _check_form(case, Saturated(law, np.maximum(np.median(u, axis=0), 1e-3)))   # clipped about half the time


def test_the_comparison_can_fail():
    case = get_case("case2")
    law = make_controller("flat", case.default_params(), reference=case.reference)

    class Wrong(type(law)):
        def terms(self, t, x, z, xr, v, xp):
            u, zd = super().terms(t, x, z, xr, v, xp)
            if xp is s.CASADI:                    # a second formula that differs from the numeric one
                u = (u[0] * (1 + 1e-9), u[1])
            return u, zd

    with pytest.raises(AssertionError):
        _check_form(case, Wrong(law.name, law.K, law.reference, law.params))


REFERENCES = [get_case(c).reference for c in ("case1", "case2", "case3")]
REFERENCES += [BlendedReference(r, (0.1, -0.2, 0.3, 0.4), 2.0) for r in REFERENCES]


@pytest.mark.parametrize("ref", REFERENCES, ids=lambda r: repr(r)[:40])
def test_reference_form_and_its_ad_derivatives_equal_the_written_ones(ref):
    rf, why = s.reference_form(ref)
    assert rf is not None, why
    R = s.reference_function(rf)
    t, v = ca.SX.sym("t"), ca.SX.sym("v", rf.values.size)
    a = ca.vertcat(*(ca.SX(e) for e in ref.angle_terms(t, 0, v, s.CASADI)))
    ders = [a]
    for _ in range(3):
        ders.append(ca.jacobian(ders[-1], t))
    D = ca.Function("d", [t, v], ders)
    for ti in (0.0, 0.7, 1.3, 2.5, 5.1):          # inside and after the blend, and at its start
        xr, xrd = (np.array(m).ravel() for m in R(ti, rf.values))
        np.testing.assert_allclose(xr, ref.value(ti), rtol=0, atol=1e-14)
        acc = np.empty(8)
        acc[0::2], acc[1::2] = ref.angles(ti, 1), ref.angles(ti, 2)
        np.testing.assert_allclose(xrd, acc, rtol=0, atol=1e-13)
        for k, dk in enumerate(D(ti, rf.values)):     # the hand-written orders 0..3 (flat reads them)
            if k == 3 and ti == 0.0:                  # the blend's jerk jumps at its start
                continue
            np.testing.assert_allclose(np.array(dk).ravel(), ref.angles(ti, k), rtol=0, atol=1e-12)


def test_every_registered_law_has_a_form_on_its_cases():
    for name, e in REGISTRY.items():
        if e.sampled:
            continue
        for case_name in e.cases:
            case = get_case(case_name)
            law = make_controller(name, case.default_params(), reference=case.reference)
            assert engines.stepper("cvodes").unsupported(None, case, law) == "", (name, case_name)
            assert engines.stepper("cvodes").unsupported(None, case, Saturated(law, 25.0)) == "", (name, case_name)


def _near_reference(case, law):
    """The case started at rest on its reference's static state (flat: on its full reference, 0.002 rad
    off): the Radau references below then cost ~1 s, where a start from x0 = 0 costs ~5 s each."""
    if isinstance(law, fm.control.FlatTracking):
        x0 = law.full_reference(0.0, law.initial_state())[0] + 0.002
    else:
        xr = case.reference.value(0.0)
        x0 = fm.model.dynamics.static_state(xr[0], xr[2], case.default_params())[0] + xr * [0, 1, 0, 1, 0, 1, 0, 1]
    return dataclasses.replace(case, x0=tuple(x0))


RUNS = [("flat", "case2", {}, None),
        ("voltage", "case3", {"motor": DCMotorParams(ramp=0.1)}, None),
        ("voltage", "case3", {"motor": DCMotorParams(L=1e-3, i_max=10.0, ramp=0.1)}, None),   # held at the limit
        ("voltage", "case3", {"motor": DCMotorParams(profile=((0.0, 0.0), (0.1, 20.0), (0.15, -10.0)))}, None),
        ("pd", "case2", {}, (30.0, 6.0))]                                          # motor 2 clipped at times


@pytest.mark.parametrize("name,case_name,opts,limit", RUNS, ids=[f"{r[0]}-{i}" for i, r in enumerate(RUNS)])
def test_compiled_runs_agree_with_radau(name, case_name, opts, limit):
    case = get_case(case_name)
    p = case.default_params()
    law = make_controller(name, p, reference=case.reference, current_limit=limit, **opts)
    case = _near_reference(case, law)
    fast = engines.run(case, law, "analytic", p, fm.CORRECTED, 0.2)
    assert fast.info["solver"] == "cvodes" and "fallback" not in fast.info
    ref = engines.run(case, law, "analytic", p, fm.CORRECTED, 0.2, method="radau", rtol=1e-10, atol=1e-10)
    assert np.abs(fast.x - ref.x)[:, POS].max() <= 3e-8
    if limit is not None:
        assert np.any(np.abs(fast.current[:, 1]) >= limit[1] - 1e-12)
    if name == "voltage":          # SimResult.voltage on the CVODES path too (a sample may switch the hold)
        assert np.mean(np.isclose(fast.voltage[:, 1], ref.voltage[:, 1], rtol=1e-6, atol=1e-6)) > 0.99
        if law.motor.L > 0:
            assert np.any(np.abs(fast.current[:, 1]) >= law.motor.i_max - 1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("name,case_name,opts,limit", RUNS, ids=[f"{r[0]}-{i}" for i, r in enumerate(RUNS)])
def test_compiled_runs_from_the_case_start_agree_with_radau(name, case_name, opts, limit):
    """The same over 2 s from the case's own x(0) (the full start-up transient; Radau ~5-20 s each)."""
    case = get_case(case_name)
    p = case.default_params()
    law = make_controller(name, p, reference=case.reference, current_limit=limit, **opts)
    fast = engines.run(case, law, "analytic", p, fm.CORRECTED, 2.0)
    ref = engines.run(case, law, "analytic", p, fm.CORRECTED, 2.0, method="radau", rtol=1e-10, atol=1e-10)
    assert "fallback" not in fast.info and np.abs(fast.x - ref.x)[:, POS].max() <= 3e-8


class Toy(LawBase):
    """A user's law without a symbolic form: PD on the link angles."""

    name, n_states = "toy", 0

    def current(self, t, x, z, xr):
        return 40.0 * (xr - x)[[0, 2]] + 5.0 * (xr - x)[[1, 3]]

    def jacobians(self, t, x, z, xr):
        du = np.zeros((2, 8))
        du[0, 0] = du[1, 2] = -40.0
        du[0, 1] = du[1, 3] = -5.0
        return du, np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))


def test_a_law_without_a_form_runs_on_radau_and_says_why():
    case = get_case("case1")
    why = engines.stepper("cvodes").unsupported(None, case, Toy())
    assert "'toy'" in why and "Toy" in why and "no symbolic form" in why and "terms" in why
    assert "its law 'toy'" in engines.stepper("cvodes").unsupported(None, case, Saturated(Toy(), 20.0))
    with pytest.warns(UserWarning, match="toy"):
        r = engines.run(case, Toy(), "analytic", case.default_params(), fm.CORRECTED, 0.05)
    assert r.info["solver"] == "scipy Radau" and r.info["fallback"].startswith(why)
    assert np.all(np.isfinite(r.x))


def test_symbolic_does_not_import_control():
    tree = ast.parse((Path(s.__file__)).read_text(encoding="utf-8"))
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in names if "control" in m], names


def test_no_registered_law_falls_back_on_either_engine():
    """Every registered continuous law, on every case it runs with, on both engines: CVODES, no
    ``info["fallback"]`` (the lab law runs on its own sampled stepper)."""
    for name, entry in REGISTRY.items():
        for case_name in entry.cases:
            for engine in ("analytic", "mujoco"):
                r = fm.simulate(case_name, name, engine=engine, duration=0.05)
                want = "sampled" if entry.sampled else "cvodes"
                assert r.info["method"] == want and "fallback" not in r.info, (name, case_name, engine, r.info)
