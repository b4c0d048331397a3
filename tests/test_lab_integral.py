"""The lab law's default structure: Kalman filter, link-error integrals, anti-windup, one sample of delay;
its design search with the loop targets as constraints."""

import math

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.control import make_controller
from flexarm_mj.control.lab import Q0, planned_design
from flexarm_mj.control import lab_observer as lo
from flexarm_mj.control.targets import LAB_TARGETS, LoopTargets
from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.hardware.sensors import Sensors
from flexarm_mj.model.cases import get_case

Q = 2.0 * math.pi / 2 ** 18          # one count of the default encoder [rad]


def _counts(r, lo_t=15.0):
    m = r.t >= lo_t
    e = np.abs(r.x[:, [0, 2]] - r.x_ref[:, [0, 2]])
    return e[m].max(axis=0) / Q, e.max(axis=0) / Q


def test_delay_and_structure_defaults():
    case = get_case("case1")
    law = make_controller("lab", case.default_params(), reference=case.reference)
    assert law.structure == "integral" and law.delay is True
    static = make_controller("lab", case.default_params(), reference=case.reference, structure="static")
    assert static.structure == "static" and static.delay is False
    with pytest.raises(ParameterError, match="structure"):
        make_controller("lab", case.default_params(), reference=case.reference, structure="pid")
    with pytest.raises(ParameterError, match="case 3|cases 1 and 2"):
        fm.simulate("case3", "lab", duration=0.01, structure="integral")


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_default_design_meets_the_targets_on_nominal(case):
    """fm.analyze of the default lab law (a separate linearisation at the plan, not the design model)."""
    a = fm.analyze(case, "lab")
    assert a.stable
    h = a.period
    for k in ("motor1", "motor2"):
        m = a.margins[k]
        assert m["phase_deg"] >= LAB_TARGETS.phase_margin_deg, (k, m)
        lo_db, hi_db = m["gain_db"]
        assert -lo_db >= LAB_TARGETS.gain_margin_db and hi_db >= LAB_TARGETS.gain_margin_db, (k, m)
        assert m["delay_s"] / h >= LAB_TARGETS.delay_margin_samples, (k, m)
        assert a.sensitivity_peak[k] <= LAB_TARGETS.ms_max, (k, a.sensitivity_peak)
    assert a.margins["disk"]["alpha"] >= LAB_TARGETS.disk_alpha
    # the controller's states are in the loop: 8 arm + 2 current loop + 2 held + 12 + 2 controller
    assert a.A_cl.shape[0] == 12 + law_states(case)


def law_states(case):
    c = get_case(case)
    return make_controller("lab", c.default_params(), reference=c.reference).lab_design.controller.n_states


def test_integral_action_removes_the_steady_error_of_a_mismatch():
    """Designed on nominal, run on a plant with ks, M2, ka, bv off by 20 %: the integral law settles
    within a count; the static law (no integral action) keeps an error many counts large."""
    case = get_case("case1")
    D = case.default_params()
    P = D.replace(ks=0.8 * D.ks, M2=1.2 * D.M2, ka=1.2 * D.ka, bv=0.8 * D.bv)
    r = fm.simulate("case1", "lab", params=P, design_params=D)
    late, whole = _counts(r)
    assert np.all(late <= 1.0), late
    s = fm.simulate("case1", "lab", params=P, design_params=D, structure="static", delay=True)
    assert np.max(_counts(s)[0]) > 5.0, _counts(s)[0]


def test_the_internal_model_zeroes_the_error_response_at_the_reference_harmonics():
    """With the resonators at 1, 2, 3 ω0 of case 2's 2π-periodic reference, the link errors' response
    to a torque disturbance at the commands has zeros at those frequencies (internal-model principle),
    on the nominal model and at a corner of the box; without them (the integrals alone) it does not."""
    case = get_case("case2")
    p = case.default_params()
    drive, h = DriveParams(), 1e-3
    harm = lo.harmonics_of(case.reference)
    assert harm == pytest.approx((1.0, 2.0, 3.0))
    assert lo.harmonics_of(get_case("case1").reference) == ()

    def gains(ctl, A, B, C):
        A_o, B_o, C_o = lo.closed_loop(A, B, C, ctl)
        M = A_o + B_o @ C_o
        links = np.eye(M.shape[0])[[0, 2]]
        return [np.abs(links @ np.linalg.solve(np.exp(1j * om * h) * np.eye(M.shape[0]) - M, B_o)).max() for om in harm]

    A, B, C = lo.design_model(p, h, drive, True)
    corner = lo.design_model(p.replace(ka=1.2 * p.ka, M2=0.8 * p.M2), h, drive, True)
    with_im, _ = lo.make_controller(A, B, C, Q0, 10.0, 10.0, 1e-10, h, harm)
    without, _ = lo.make_controller(A, B, C, Q0, 10.0, 10.0, 1e-10, h)
    assert with_im.n_states == without.n_states + 12
    for model in ((A, B, C), corner):
        g_im, g_no = gains(with_im, *model), gains(without, *model)
        assert max(g_im) < 1e-9 * min(g_no), (g_im, g_no)


def test_a_mismatch_on_the_rotating_link_leaves_no_periodic_error():
    """Case 2 designed on nominal, run with ka and M2 20 % high (a periodic torque on link 2: the
    integrals alone leave 2.0 counts there, 9 with σ = 1 count of noise): both links within 1.2 counts
    over [15, 20] s (0.85 and 0.51 here; a count's worth of quantisation left)."""
    case = get_case("case2")
    D = case.default_params()
    r = fm.simulate("case2", "lab", params=D.replace(ka=1.2 * D.ka, M2=1.2 * D.M2), design_params=D)
    late, _ = _counts(r)
    assert np.all(late <= 1.2), late


def test_compiled_and_python_loops_agree():
    kw = dict(duration=4.0, noise=1.0, seed=3)
    a = fm.simulate("case2", "lab", loop="compiled", **kw)
    b = fm.simulate("case2", "lab", loop="python", **kw)
    assert a.info["loop"] != b.info["loop"]
    assert np.max(np.abs(a.x[:, 0::2] - b.x[:, 0::2])) <= 2 * Q
    assert np.max(np.abs(a.current - b.current)) <= 0.05 * np.max(np.abs(b.current)) + 1e-6


def test_unmeetable_target_names_it_and_the_best_value():
    case = get_case("case2")
    p = case.default_params()
    law = make_controller("lab", p, reference=case.reference)
    from flexarm_mj.control.lab import _budget
    budget = _budget(law.plan, law.drive, law.period, 0.1, 20.0)
    with pytest.raises(ParameterError, match=r"phase_margin_deg \(target 89\).*best value reached is"):
        lo.search(p, Q0, law.period, law.drive, True, law.sensors, budget, LoopTargets(phase_margin_deg=89.0),
                  box=(), w_grid=(1.0,), rho_grid=(10.0,))


@pytest.mark.slow
def test_plants_within_ten_percent_meet_fifty_microradians():
    """40 plants with ks, bs, M2 uniform ±10 % (seeded), σ = 1 count, design on nominal: every run's
    max |e1|, |e3| over [15, 20] ≤ 50 µrad and no saturation (the 1000-run study: docs/lab_integral.md)."""
    D = get_case("case2").default_params()
    rng = np.random.default_rng(11)
    for j in range(40):
        f = rng.uniform(0.9, 1.1, 3)
        P = D.replace(ks=f[0] * D.ks, bs=f[1] * D.bs, M2=f[2] * D.M2)
        r = fm.simulate("case2", "lab", params=P, design_params=D, noise=1.0, seed=j)
        late = np.abs(r.x[:, [0, 2]] - r.x_ref[:, [0, 2]])[r.t >= 15.0].max(axis=0)
        assert np.all(late <= 5e-5), (j, f, late)
        assert np.max(np.abs(r.current)) < 30.0 and np.max(np.abs(r.voltage)) < 48.0


def test_the_search_checks_the_poses_the_plan_visits_and_the_start_pose_for_stability():
    """Case 1 holds the design pose after its start blend: none of the other check poses is visited,
    and the rest pose (0, 0) it starts from is checked for stability only; case 2's rotating link 2
    visits every pose at θ1 = π/3 around the circle (the targets are required there)."""
    from flexarm_mj.control.lab import CHECK_POSES, Plan, visited_poses
    from flexarm_mj.model.cases import BlendedReference

    p = get_case("case1").default_params()
    plans = {c: Plan(BlendedReference(get_case(c).reference, (0.0,) * 4, 3.0), p, horizon=20.0) for c in ("case1", "case2")}
    assert visited_poses(plans["case1"], CHECK_POSES[:-1], 1e-3, 20.0) == ((), ((0.0, 0.0),))
    assert visited_poses(plans["case2"], CHECK_POSES[:-1], 1e-3, 20.0) == (CHECK_POSES[1:-1], ((0.0, 0.0),))


def test_a_start_pose_where_the_loop_is_unstable_rejects_the_point():
    """w = 1000, ρ = 1 on case 1 is stable at the design pose (spectral radius 0.9991) and unstable at
    the rest pose (0, 0) (1.010): with every target waived and an unbounded drive, the search takes it
    without ``stable_poses`` and refuses it with (0, 0) there."""
    from flexarm_mj.control.lab_search import Budget

    p = get_case("case1").default_params()
    free = LoopTargets(phase_margin_deg=-math.inf, gain_margin_db=-math.inf, delay_margin_samples=-math.inf,
                       ms_max=math.inf, disk_alpha=-math.inf)
    budget = Budget(current=np.zeros((1, 2)), emf=np.zeros((1, 2)), R=1.0, i_max=1e9, V_max=1e9, margin=0.1)
    kw = dict(box=(), w_grid=(1e3,), rho_grid=(1.0,))
    d = lo.search(p, Q0, 1e-3, DriveParams(), True, Sensors(), budget, free, **kw)
    assert d.w == 1e3
    with pytest.raises(ParameterError, match="unstable"):
        lo.search(p, Q0, 1e-3, DriveParams(), True, Sensors(), budget, free, stable_poses=((0.0, 0.0),), **kw)


def test_a_design_shipped_from_another_process_is_used_as_made_here(monkeypatch):
    from flexarm_mj.control import lab
    from flexarm_mj.sweep.worker import warm_up

    case = get_case("case2")
    args = (case.default_params(), case.reference, DriveParams(), Sensors(), 1000.0, True, 0.1, "integral")
    monkeypatch.setattr(lab, "_DESIGNS", {})
    monkeypatch.setattr(lab, "design_observer", lambda *a: "made")
    assert planned_design(*args)[1] == "made"
    (key, (plan, _)), = lab.cached_designs()
    monkeypatch.setattr(lab, "_DESIGNS", {})

    def no_design(*a):
        raise AssertionError("designed again")

    monkeypatch.setattr(lab, "design_observer", no_design)
    warm_up("analytic", None, [(key, (plan, "shipped"))])            # what a sweep's worker is given
    assert planned_design(*args)[1] == "shipped"
