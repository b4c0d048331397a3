"""MuJoCo engine: the generated MJCF, the qpos/qvel ↔ x map, mass matrix and dynamics, cross-validation against the analytic engine."""

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.cli import mjcf as mjcf_cli
from flexarm_mj.model import dynamics, mjcf
from flexarm_mj.model.symbolic import arm_jacobian
from flexarm_mj.model import statemap
from flexarm_mj.model.fileio import TMP_PREFIX
from flexarm_mj.names import POS
from flexarm_mj.model.statemap import GENERATED, StateMap
from flexarm_mj.model.cases import get_case
from flexarm_mj import engines
from flexarm_mj.engines import mujoco as mj
from flexarm_mj.engines import mujoco_arm as mja

RNG = np.random.default_rng(3)
P = fm.ArmParams()
PARAMS = [P, fm.variant("L2_0.05_M2_1"), fm.variant("L2_0.10_M2_0.05"), fm.variant("L2_0.05_M2_0.1")]


@pytest.fixture(scope="module")
def arm():
    return mja.MujocoArm(P)


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


# -- the model files --------------------------------------------------------------------------

def test_committed_models_equal_generator():
    assert sorted(f.name for f in mjcf.MODELS_DIR.glob("*.xml")) == ["flexarm.xml", "scene.xml"]
    assert (mjcf.MODELS_DIR / "flexarm.xml").read_text(encoding="utf-8") == mjcf.arm_xml(P)
    assert (mjcf.MODELS_DIR / "scene.xml").read_text(encoding="utf-8") == mjcf.scene_xml(P)


def _scene_model(p=P):
    return mujoco.MjModel.from_xml_string(mjcf.scene_xml(p), {"flexarm.xml": mjcf.arm_xml(p).encode()})


def test_scene_compiles_with_camera_and_offscreen_size():
    m = mujoco.MjModel.from_xml_path(str(mjcf.MODELS_DIR / "scene.xml"))
    assert m.camera("overview").id >= 0
    assert (m.vis.global_.offwidth, m.vis.global_.offheight) == (1280, 720)
    assert m.geom("floor").id >= 0
    # the arm file alone also compiles, with the API names
    a = mujoco.MjModel.from_xml_path(str(mjcf.MODELS_DIR / "flexarm.xml"))
    assert [a.joint(i).name for i in range(a.njnt)] == list(statemap.JOINTS)
    assert [a.actuator(i).name for i in range(a.nu)] == list(mjcf.ACTUATORS)
    assert sorted(a.site(i).name for i in range(a.nsite)) == sorted(mjcf.SITES)


def test_simulator_choices_only_in_the_scene():
    arm = ET.fromstring(mjcf.arm_xml(P))
    (opt,) = arm.findall("option")
    assert set(opt.attrib) == {"gravity"} and len(opt) == 0        # physics only: g of Table 1
    scene = ET.fromstring(mjcf.scene_xml(P))
    (sopt,) = scene.findall("option")
    assert float(sopt.get("timestep")) == mjcf.TIMESTEP and sopt.get("integrator") == mjcf.INTEGRATOR
    assert sopt.find("flag").get("contact") == "disable"
    # compiled: the arm alone has MuJoCo's defaults, the scene the declared choices, same gravity
    a = mujoco.MjModel.from_xml_string(mjcf.arm_xml(P))
    m = _scene_model()
    default = mujoco.MjModel.from_xml_string("<mujoco/>").opt
    assert a.opt.timestep == default.timestep and a.opt.integrator == default.integrator
    assert not a.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert m.opt.timestep == mjcf.TIMESTEP and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert np.array_equal(a.opt.gravity, m.opt.gravity) and a.opt.gravity[2] == -P.g


def test_current_motor_class_is_not_named_like_the_native_dcmotor():
    root = ET.fromstring(mjcf.arm_xml(P))
    classes = [d.get("class") for d in root.iter("default") if d.get("class")]
    assert "dcmotor" not in classes and "current_motor" in classes
    motors = root.find("actuator").findall("motor")
    assert [mo.get("class") for mo in motors] == ["current_motor", "current_motor"]
    # the native voltage-driven variant keeps MuJoCo's own dcmotor element for motor 2
    native = ET.fromstring(mjcf.arm_xml(P, motor2=fm.DCMotorParams()))
    assert native.find("actuator").find("dcmotor").get("name") == "motor2"


def test_write_models_cli_out_dir_atomic(tmp_path, capsys):
    out = tmp_path / "models"
    assert mjcf_cli.main(["--out", str(out)]) == 0
    assert (out / "flexarm.xml").read_text(encoding="utf-8") == mjcf.arm_xml(P)
    assert (out / "scene.xml").read_text(encoding="utf-8") == mjcf.scene_xml(P)
    assert not list(out.glob(TMP_PREFIX + "*"))
    assert str(out / "flexarm.xml") in capsys.readouterr().out
    v = tmp_path / "v"
    assert mjcf_cli.main(["--out", str(v), "--variant", "L2_0.05_M2_1"]) == 0
    assert (v / "flexarm.xml").read_text(encoding="utf-8") == mjcf.arm_xml(fm.variant("L2_0.05_M2_1"))
    # bad input: one line on stderr, exit 2, nothing written
    bad = tmp_path / "bad"
    for argv in (["--out", str(bad), "--variant", "nope"], ["--out", str(bad), "--bogus"],
                 ["--out", str(bad), "--params", str(tmp_path / "missing.toml")]):
        try:
            code = mjcf_cli.main(argv)
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, (argv, err)
    assert not bad.exists()


def test_default_models_dir(monkeypatch, tmp_path):
    assert mjcf.default_models_dir() == mjcf.MODELS_DIR           # run from the checkout
    assert (mjcf.MODELS_DIR / "README.md").is_file()
    monkeypatch.setattr(mjcf, "MODELS_DIR", tmp_path / "site-packages" / "models")   # as installed
    monkeypatch.chdir(tmp_path)
    assert mjcf.default_models_dir() == Path.cwd() / "models"


def test_xml_layout_menagerie_order():
    root = ET.fromstring(mjcf.arm_xml(P))
    order = [c.tag for c in root]
    assert order == ["compiler", "option", "default", "asset", "worldbody", "tendon", "actuator", "keyframe"]
    for text in (mjcf.arm_xml(P), mjcf.scene_xml(P)):                         # 2-space indent, no tabs
        assert "\t" not in text
        assert all((len(line) - len(line.lstrip(" "))) % 2 == 0 for line in text.splitlines() if line.lstrip().startswith("<"))


def test_steps_one_second_with_random_currents_without_warning():
    m = _scene_model()                                     # the scene's timestep and integrator
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    n_hold = int(round(0.01 / m.opt.timestep))            # new random currents every 10 ms
    for _ in range(int(round(1.0 / (n_hold * m.opt.timestep)))):
        d.ctrl[:] = rng.uniform(-20.0, 20.0, size=2)
        mujoco.mj_step(m, d, n_hold)
    assert d.time == pytest.approx(1.0)
    assert all(d.warning[i].number == 0 for i in range(len(d.warning)))
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert np.max(np.abs(d.qvel)) > 0.1  # it did move


@pytest.mark.parametrize("params", PARAMS[1:])
def test_params_change_the_compiled_model(params):
    a = mja.MujocoArm(params)
    m = a.model
    assert m.body("link2").mass[0] == pytest.approx(params.M2)
    assert m.body("link1").mass[0] == pytest.approx(params.M1)
    assert m.body("link2").ipos[2] == pytest.approx(params.L2)
    assert m.body("rotor2").pos[2] == pytest.approx(params.L1)
    assert m.actuator("motor1").gear[0] == params.kt and m.actuator("motor2").gear[0] == params.kt
    for k in (1, 2):
        assert m.joint(f"link{k}_joint").stiffness[0] == params.ks
        assert m.dof_damping[a.vadr[f"link{k}_joint"]] == params.bs
        assert m.dof_damping[a.vadr[f"motor{k}_joint"]] == params.bv
        assert m.dof_armature[a.vadr[f"motor{k}_joint"]] == params.J
        assert m.tendon_damping[m.tendon(f"link{k}_velocity").id] == params.ka
    assert m.opt.gravity[2] == -params.g
    # and the dynamics follow: mass matrix against the analytic one at a random state
    a.set_x(RNG.uniform(-2, 2, 8))
    mujoco.mj_forward(m, a.data)
    Mx = a.mass_matrix_x()
    assert _rel(Mx[:2, :2], dynamics.mass_matrix(a.x()[2], params)) < 1e-9
    assert _rel(Mx[:2, :2], dynamics.mass_matrix(a.x()[2], P)) > 1e-3   # differs from Table 1


# -- state map, mass matrix, accelerations ----------------------------------------------------

def test_x_qpos_qvel_round_trip(arm):
    X = RNG.uniform(-3, 3, size=(50, 8))
    q, v = mja.qpos_qvel_from_x(arm, X)
    assert q.shape == (50, 4) and v.shape == (50, 4)
    assert np.allclose(mja.x_from_qpos_qvel(arm, q, v), X, rtol=0, atol=1e-14)
    q2, v2 = RNG.uniform(-3, 3, size=(2, 4))
    x = mja.x_from_qpos_qvel(arm, q2, v2)
    qb, vb = mja.qpos_qvel_from_x(arm, x)
    assert np.allclose(qb, q2, atol=1e-14) and np.allclose(vb, v2, atol=1e-14)
    # the meaning: θ1 = motor + deflection, θM2 is the motor-2 joint itself
    assert x[0] == pytest.approx(q2[arm.qadr["motor1_joint"]] + q2[arm.qadr["link1_joint"]])
    assert x[6] == pytest.approx(q2[arm.qadr["motor2_joint"]])
    assert x[3] == pytest.approx(v2[arm.vadr["motor2_joint"]] + v2[arm.vadr["link2_joint"]])


def test_x_matches_the_geometry(arm):
    """Tip positions of MuJoCo's links (mass centres and sites) equal the paper's kinematics for the mapped θ1, θ2."""
    d = arm.data
    for _ in range(5):
        x = RNG.uniform(-3, 3, 8)
        arm.set_x(x)
        mujoco.mj_forward(arm.model, d)
        base = d.body("base").xpos
        th1, th12 = x[0], x[0] + x[2]
        tip1 = [P.L1 * math.sin(th1), P.L1 * math.cos(th1)]
        tip2 = [tip1[0] + P.L2 * math.sin(th12), tip1[1] + P.L2 * math.cos(th12)]
        for name, expected in (("link1", tip1), ("link2", tip2)):
            assert np.allclose((d.body(name).xipos - base)[[0, 2]], expected, atol=1e-12)
        for name, expected in (("link1_tip", tip1), ("elbow", tip1), ("link2_tip", tip2)):
            assert np.allclose((d.site(name).xpos - base)[[0, 2]], expected, atol=1e-12), name
        # the elbow site is the joint-2 axis in link 2's plane: the link-2 mass circles around it
        assert d.site("elbow").xpos[1] == pytest.approx(d.site("link2_tip").xpos[1])
        assert np.linalg.norm(d.site("link2_tip").xpos - d.site("elbow").xpos) == pytest.approx(P.L2)


def test_state_map_by_name_any_model():
    """One map for the arm, the scene and a model whose arm joints sit at other addresses."""
    arm = mja.MujocoArm(P)
    for m in (arm.model, _scene_model()):
        sm = StateMap.from_model(m)
        assert np.array_equal(sm.S, GENERATED.S) and np.array_equal(sm.S_inv, GENERATED.S_inv)
    # a free body declared before the arm shifts every address (qpos by 7, qvel by 6)
    extra = '<mujoco><worldbody><body name="box" pos="3 0 1"><freejoint/>' \
            '<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/><geom type="box" size=".1 .1 .1"/>' \
            '</body></worldbody><include file="flexarm.xml"/></mujoco>'
    m = mujoco.MjModel.from_xml_string(extra, {"flexarm.xml": mjcf.arm_xml(P).encode()})
    sm = StateMap.from_model(m)
    assert (m.nq, m.nv) == (11, 10) and sm.qadr["motor1_joint"] == 7 and sm.vadr["motor1_joint"] == 6
    rng = np.random.default_rng(11)               # its own draws: the module's RNG sequence stays as it was
    X = rng.uniform(-3, 3, size=(20, 8))
    q, v = sm.qpos_qvel(X)
    assert q.shape == (20, 11) and v.shape == (20, 10)
    assert np.allclose(sm.x(q, v), X, rtol=0, atol=1e-14)
    assert np.array_equal(q[:, :7], np.tile(m.qpos0[:7], (20, 1))) and not v[:, :6].any()
    assert np.allclose(sm.angles(q), X[:, POS], rtol=0, atol=1e-14)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q[0], v[0]
    mujoco.mj_forward(m, d)
    arm.set_x(X[0])
    mujoco.mj_forward(arm.model, arm.data)
    for name in mjcf.SITES:
        assert np.allclose(d.site(name).xpos, arm.data.site(name).xpos, atol=1e-12)
    with pytest.raises(fm.ParameterError, match="link2_joint"):
        StateMap({n: i for i, n in enumerate(statemap.JOINTS[:3])}, {n: i for i, n in enumerate(statemap.JOINTS[:3])}, 3, 3)


def test_keyframe_case1_hold_is_the_static_equilibrium():
    m = mujoco.MjModel.from_xml_string(mjcf.arm_xml(P))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("case1_hold").id)
    mujoco.mj_forward(m, d)
    x = StateMap.from_model(m).x(d.qpos, d.qvel)
    assert x[0] == pytest.approx(math.pi / 3, abs=1e-12) and x[2] == pytest.approx(math.pi / 2, abs=1e-12)
    assert np.max(np.abs(d.qacc)) < 1e-6          # held by the keyframe's currents (qacc ~ 1e2 without)
    d.ctrl[:] = 0
    mujoco.mj_forward(m, d)
    assert np.max(np.abs(d.qacc)) > 1.0


def test_forward_dynamics_do_not_depend_on_timestep_or_integrator():
    """``cvodes`` and ``radau`` use mj_forward only: qacc is bit-identical whatever timestep and integrator the model has."""
    a, b = mja.MujocoArm(P), mja.MujocoArm(P)
    b.model.opt.timestep, b.model.opt.integrator = 0.01, mujoco.mjtIntegrator.mjINT_EULER
    a.model.opt.timestep, a.model.opt.integrator = 2e-6, mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    rng = np.random.default_rng(12)
    for _ in range(10):
        x, u = rng.uniform(-3, 3, 8), rng.uniform(-1e3, 1e3, 2)
        q, v = a.statemap.qpos_qvel(x)
        assert np.array_equal(a.qacc(q, v, u), b.qacc(q, v, u))
    case = get_case("case1")
    ctrl = fm.make_controller("pd", P)
    for method in ("cvodes", "radau"):
        r1 = engines.run(case, ctrl, "mujoco", P, "corrected", 0.02, arm=a, method=method)    # the stiff start-up transient
        r2 = engines.run(case, ctrl, "mujoco", P, "corrected", 0.02, arm=b, method=method)
        assert np.array_equal(r1.x, r2.x)


@pytest.mark.parametrize("params", PARAMS)
def test_mass_matrix_equals_analytic(params):
    a = mja.MujocoArm(params)
    for _ in range(10):
        x = RNG.uniform(-3, 3, 8)
        a.set_x(x)
        mujoco.mj_forward(a.model, a.data)
        Mx = a.mass_matrix_x()
        assert _rel(Mx[:2, :2], dynamics.mass_matrix(x[2], params)) < 1e-9     # links: M(θ2)
        assert _rel(np.diag(Mx[2:, 2:]), np.full(2, params.J)) < 1e-9           # motors: J
        # off-diagonal (link-rotor) coupling: Spong's model has none; only the placeholder inertia
        assert np.max(np.abs(Mx[:2, 2:])) < 1e-9 * params.J
        assert np.max(np.abs(Mx[2, 3])) < 1e-9 * params.J


@pytest.mark.parametrize("params", PARAMS[:2])
def test_accelerations_equal_analytic(params):
    a = mja.MujocoArm(params)
    for _ in range(20):
        x = RNG.uniform(-3, 3, 8)
        u = RNG.uniform(-1e3, 1e3, 2)
        q, v = mja.qpos_qvel_from_x(a, x)
        qacc = a.qacc(q, v, u)
        xdot_mj = mja.x_from_qpos_qvel(a, v, qacc)       # the same linear map on (qvel, qacc)
        xdot = dynamics.f(0.0, x, u, params)
        assert np.allclose(xdot_mj, xdot, rtol=1e-8, atol=1e-8 * np.max(np.abs(xdot)))


def _jacobian_mismatch(arm, params, seed, n=20):
    """Worst ratio, over n random states and currents, of |MuJoCo's finite-difference ∂ẋ/∂x − the
    analytic one| to the tolerance 1e-6·|A| + 1e-7·max|A| (and the same for the exact ∂ẋ/∂u)."""
    rng = np.random.default_rng(seed)                # its own draws: independent of the test order
    worst = 0.0
    Jq = np.zeros((8, 8))
    Jq[:4, 4:] = np.eye(4)
    for _ in range(n):
        x, u = rng.uniform(-2, 2, 8), rng.uniform(-50, 50, 2)
        arm.set_x(x)
        arm.set_current(u)
        mujoco.mj_forward(arm.model, arm.data)
        qacc = arm.data.qacc.copy()
        D, B = arm.forward_jacobian()
        assert np.array_equal(arm.x(), x) and np.array_equal(arm.data.qacc, qacc)   # state restored
        A, Bx = arm_jacobian(x, u, params)
        Jq[4:] = D
        Ax = arm.S @ Jq @ arm.S_inv                   # ∂ẋ/∂x = S [[0, I], [D]] S⁻¹
        Bq = arm.S @ np.vstack([np.zeros((4, 2)), B])
        worst = max(worst, np.max(np.abs(Ax - A) / (1e-6 * np.abs(A) + 1e-7 * np.max(np.abs(A)))),
                    np.max(np.abs(Bq - Bx) / (1e-9 * np.abs(Bx) + 1e-9 * np.max(np.abs(Bx)))))
    return worst


def test_forward_jacobian_against_analytic(arm):
    assert _jacobian_mismatch(arm, P, seed=5) <= 1.0
    # the check has power: a MuJoCo arm with the link stiffness 1e-5 off fails it
    off = mja.MujocoArm(dataclasses.replace(P, ks=P.ks * (1 + 1e-5)))
    assert _jacobian_mismatch(off, P, seed=5) > 1.0


# -- closed loop against the analytic engine --------------------------------------------------

@pytest.mark.parametrize("case_name", ["case1", "case2"])
@pytest.mark.parametrize("ctrl_name", ["pd", "pd_ff", "pid_ff"])
@pytest.mark.parametrize("method", ["cvodes", "radau"])
def test_closed_loop_matches_analytic(case_name, ctrl_name, method):
    """Both stiff methods against a tight analytic reference (CVODES at 1e-12); the default (cvodes)
    within the engines' promise of 1e-7 rad over the whole run."""
    case = get_case(case_name)
    p = case.default_params()
    ctrl = fm.make_controller(ctrl_name, p)
    ra = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, 20.0, rtol=1e-12, atol=1e-12)
    rm = engines.run(case, ctrl, "mujoco", p, "corrected", 20.0, **({} if method == "cvodes" else {"method": method}))
    assert rm.engine == "mujoco" and rm.x.shape == ra.x.shape and np.array_equal(rm.t, ra.t)
    assert rm.info["method"] == method and "fallback" not in rm.info
    assert rm.current.shape == ra.current.shape and rm.z.shape == ra.z.shape
    dth = np.abs(rm.x - ra.x)[:, POS]
    assert dth.max() <= (1e-7 if method == "cvodes" else 1e-3)     # links and motors, whole run
    assert dth[rm.t >= 0.1].max() <= 1e-5        # after the start-up transient
    fa, fmj = ra.max_error((15, 20)), rm.max_error((15, 20))
    pos = POS
    assert np.all(np.abs(fmj[pos] - fa[pos]) <= 0.01 * np.abs(fa[pos]))   # table figures within 1 %
    assert np.allclose(rm.iae()[pos], ra.iae()[pos], rtol=1e-3)


def test_cvodes_solution_is_mujocos_not_the_analytic_models():
    """The fast path's Newton matrix is the analytic model's Jacobian, its right-hand side MuJoCo's:
    on an arm whose MuJoCo model differs (rotor 2 as a body on link 1) it follows MuJoCo (the Radau
    path on mj_forward) to ≤ 1e-7 rad, not the analytic engine (~4e-5 rad away)."""
    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    arm = mja.MujocoArm(p, xml=mjcf.arm_xml(p, rotor2="body"))
    rc = engines.run(case, ctrl, "mujoco", p, "corrected", 2.0, arm=arm)
    rr = engines.run(case, ctrl, "mujoco", p, "corrected", 2.0, arm=arm, method="radau")
    ra = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, 2.0, rtol=1e-12, atol=1e-12)
    assert rc.info["method"] == "cvodes" and rr.info["method"] == "radau"
    d_mujoco = np.abs(rc.x - rr.x)[:, POS].max()
    d_analytic = np.abs(rc.x - ra.x)[:, POS].max()
    assert d_mujoco <= 1e-7 and d_analytic >= 1e-5, (d_mujoco, d_analytic)


def test_a_law_without_a_symbolic_form_runs_on_radau_and_every_path_reports_progress():
    class Halved(fm.control.LawBase):       # a user's law with the numeric contract only
        name, n_states = "halved", 0

        def __init__(self, inner):
            self.inner = inner

        def current(self, t, x, z, xr):
            return 0.5 * self.inner.current(t, x, z, xr)

        def jacobians(self, t, x, z, xr):
            du, *rest = self.inner.jacobians(t, x, z, xr)
            return (0.5 * du, *rest)

    seen = []
    law = Halved(fm.make_controller("pd", get_case("case2").default_params()))
    with pytest.warns(UserWarning, match="halved"):
        r = fm.simulate("case2", law, engine="mujoco", duration=0.5, progress=seen.append)
    assert r.info["method"] == "radau" and "no symbolic form" in r.info["fallback"]
    assert seen[0] == 0.0 and seen[-1] == pytest.approx(1.0) and len(seen) >= 10   # Radau: every 1 % it reaches
    seen.clear()
    r = fm.simulate("case2", "pd", engine="mujoco", duration=0.5, progress=seen.append)
    assert r.info["method"] == "cvodes" and "fallback" not in r.info and r.info["nfev"] > 0
    # CVODES on MuJoCo reports when an evaluation lands in a new 1 % bin of the run: after the start
    # transient its steps grow to ~26 ms (5 % of this run), so the count follows the step sizes (55
    # with the hand-written Newton matrix, 40 with CasADi's, equal to ~1e-16): what is checked is that
    # reports arrive all through the run, no gap above the largest step
    assert seen[0] == 0.0 and seen[-1] == 1.0 and len(seen) >= 30 and seen == sorted(seen)
    assert np.max(np.diff(seen)) < 0.06


def test_start_up_transient_resolved_at_1us_sampling():
    """The ~1e6 A start: sampled every 1 µs, the default method stays within 1e-5 rad of the analytic one."""
    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    ra = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, 0.02, rtol=1e-9, atol=1e-11, dt_out=1e-6)
    rm = engines.run(case, ctrl, "mujoco", p, "corrected", 0.02, dt_out=1e-6)
    assert np.max(np.abs(rm.peak_current())) > 1e5          # the transient is there
    assert np.abs(rm.x - ra.x)[:, POS].max() <= 1e-5


def test_cvodes_runs_in_threads_equal_serial_runs():
    """Each thread binds its own cached integrator to its own arm: concurrent runs equal serial ones."""
    from concurrent.futures import ThreadPoolExecutor

    case = get_case("case2")
    points = [fm.variant("L2_0.05_M2_1"), fm.variant("L2_0.10_M2_0.05")]

    def one(p):
        return engines.run(case, fm.make_controller("pd", p), "mujoco", p, "corrected", 1.0).x

    serial = [one(p) for p in points]
    with ThreadPoolExecutor(2) as pool:
        threaded = list(pool.map(one, points))
    assert all(np.array_equal(a, b) for a, b in zip(serial, threaded))
    assert not np.array_equal(serial[0], serial[1])


def test_cvodes_giving_up_falls_back_to_radau(monkeypatch):
    """A CVODES failure that is not MuJoCo's (here: the right-hand side refusing from call 200 on,
    without a recorded reason) is a solver weakness: the run is redone on Radau, and says so."""
    from flexarm_mj.engines import mujoco_forward as mujoco_fast

    honest = mujoco_fast.MujocoForward.eval_buffer

    def flaky(self, arg, res):
        return 1 if self.n >= 200 else honest(self, arg, res)

    monkeypatch.setattr(mujoco_fast.MujocoForward, "eval_buffer", flaky)
    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    r = engines.run(case, ctrl, "mujoco", p, "corrected", 0.3)
    assert r.info["method"] == "radau" and "CVODES failed (CV_" in r.info["fallback"], r.info.get("fallback")
    monkeypatch.setattr(mujoco_fast.MujocoForward, "eval_buffer", honest)
    ref = engines.run(case, ctrl, "mujoco", p, "corrected", 0.3, method="radau")
    assert np.array_equal(r.x, ref.x)           # the very Radau run, from a clean arm


def test_mj_step_method_short_run():
    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    ra = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, 0.15, rtol=1e-8, atol=1e-10)
    rm = engines.run(case, ctrl, "mujoco", p, "corrected", 0.15, method="mj_step", dt=2e-6)
    assert rm.info["nsteps"] == 75000
    dth = np.abs(rm.x - ra.x)[:, POS]
    # first order: ~1e-3 rad in the transient at dt = 2e-6, small once it has settled
    assert dth.max() < 5e-3
    assert dth[rm.t >= 0.1].max() < 1e-5


# -- failures are errors, never silent resets -------------------------------------------------

def test_unstable_controller_raises(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    case = get_case("case1")
    good = fm.make_controller("pd", P)
    bad = fm.Controller(name="bad", K=-good.K)
    with pytest.raises(fm.SimulationError, match=r"t = .* s.*state x ="):
        engines.run(case, bad, "mujoco", P, "corrected", 2.0)
    with pytest.raises(fm.SimulationError, match=r"state x ="):
        engines.run(case, bad, "mujoco", P, "corrected", 0.05, method="mj_step")
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_too_large_step_raises_instead_of_resetting(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    for integrator in ("implicit", "implicitfast"):
        with pytest.raises(fm.SimulationError, match="MuJoCo run failed"):
            engines.run(case, ctrl, "mujoco", p, "corrected", 0.01, method="mj_step", dt=5e-6, integrator=integrator)


def test_printed_model_is_refused():
    case = get_case("case1")
    ctrl = fm.make_controller("pd", P)
    with pytest.raises(fm.ParameterError, match="printed"):
        engines.run(case, ctrl, "mujoco", P, "printed", 1.0)
    with pytest.raises(fm.ParameterError, match="method"):
        engines.run(case, ctrl, "mujoco", P, "corrected", 1.0, method="ode45")


def test_rotor2_as_a_real_body_adds_the_dropped_kinetic_energy():
    """Rotor 2 mounted on link 1 as a body: K gains ½J(θ̇1 + θ̇M2)² − ½Jθ̇M2² (Spong's model drops it)."""
    a = mja.MujocoArm(P, xml=mjcf.arm_xml(P, rotor2="body"))
    x = RNG.uniform(-2, 2, 8)
    a.set_x(x)
    mujoco.mj_forward(a.model, a.data)
    Mx = a.mass_matrix_x()
    expected = np.zeros((4, 4))
    expected[:2, :2] = dynamics.mass_matrix(x[2], P)
    expected[2, 2] = expected[3, 3] = P.J
    expected[0, 0] += P.J            # ½J θ̇1²
    expected[0, 3] = expected[3, 0] = P.J   # J θ̇1 θ̇M2
    assert _rel(Mx[:2, :2], expected[:2, :2]) < 1e-9
    assert np.allclose(Mx[:, 2:], expected[:, 2:], rtol=0, atol=1e-9 * P.J)
    # the default model (the paper's) has no such term
    b = mja.MujocoArm(P)
    b.set_x(x)
    mujoco.mj_forward(b.model, b.data)
    assert abs(b.mass_matrix_x()[0, 3]) < 1e-9 * P.J
    assert b.mass_matrix_x()[0, 0] == pytest.approx(Mx[0, 0] - P.J, rel=1e-9)


def test_simulate_engine_mujoco_same_result_type():
    ra = fm.simulate("case1", "pd", duration=2.0)
    rm = fm.simulate("case1", "pd", engine="mujoco", duration=2.0)
    assert isinstance(rm, fm.SimResult) and rm.engine == "mujoco"
    assert rm.meta().keys() == ra.meta().keys()
    assert np.abs(rm.x - ra.x)[:, POS].max() <= 1e-3
    with pytest.raises(fm.ParameterError, match="printed"):
        fm.simulate("case1", "pd", engine="mujoco", model="printed", duration=1.0)


# -- the link joints' Coulomb friction (mjcb_passive) ------------------------------------------

FRICTION = P.replace(fc1=0.4, fc2=0.15)


def test_coulomb_friction_accelerations_equal_analytic():
    from flexarm_mj.model.arm_terms import COULOMB_OMEGA_EPS

    a = mja.MujocoArm(FRICTION)
    plain = mja.MujocoArm(P)
    rng = np.random.default_rng(31)
    for k in range(20):
        x, u = rng.uniform(-2, 2, 8), rng.uniform(-50, 50, 2)
        if k % 2:
            x[[1, 3]] = rng.uniform(-2, 2, 2) * COULOMB_OMEGA_EPS        # the smooth part of tanh
        q, v = mja.qpos_qvel_from_x(a, x)
        xdot_mj = mja.x_from_qpos_qvel(a, v, a.qacc(q, v, u))
        xdot = dynamics.f(0.0, x, u, FRICTION)
        assert np.allclose(xdot_mj, xdot, rtol=1e-8, atol=1e-8 * np.max(np.abs(xdot)))
        links = [1, 3]                      # where the friction acts: the link accelerations
        tol = 1e-8 * np.max(np.abs(xdot[links]))
        assert np.allclose(xdot_mj[links], xdot[links], rtol=1e-8, atol=tol)
        # the friction acts on this arm only, and the test has power: without it they differ
        assert np.array_equal(plain.qacc(q, v, u), mja.MujocoArm(P).qacc(q, v, u))
        assert np.max(np.abs(xdot_mj[links] - dynamics.f(0.0, x, u, P)[links])) > 1e2 * tol


def test_coulomb_friction_closed_loop_engines_agree():
    case = get_case("case1")
    runs = {(eng, p.fc1): engines.run(case, fm.make_controller("pd", p), eng, p, "corrected", 0.3)
            for eng in ("analytic", "mujoco") for p in (P, FRICTION)}
    d = np.max(np.abs(runs["analytic", 0.4].x[:, POS] - runs["mujoco", 0.4].x[:, POS]))
    effect = np.max(np.abs(runs["analytic", 0.4].x[:, POS] - runs["analytic", 0.0].x[:, POS]))
    assert d < 1e-7 < 1e-2 * effect, (d, effect)


def test_coulomb_callback_lets_mujoco_compile_and_goes_with_the_last_arm():
    import gc

    a = mja.MujocoArm(FRICTION)
    assert mujoco.get_mjcb_passive() is not None
    mujoco.MjModel.from_xml_string(mjcf.arm_xml(P))      # MuJoCo's compiler runs with the callback set
    del a
    gc.collect()
    assert mujoco.get_mjcb_passive() is None
