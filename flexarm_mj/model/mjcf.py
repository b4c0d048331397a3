"""MJCF generator: the arm (rotor bodies, spring-damper joints, DC motors) and its scene, from one
ArmParams, laid out as MuJoCo Menagerie keeps a model: the arm file holds the physics only (every
value from Table 1, cited in its default class), the scene file the simulator and viewer choices
(timestep, integrator, contact flag, floor, lights, camera); names are the API.

Its command line, ``python -m flexarm_mj.mjcf``, is :mod:`flexarm_mj.cli.mjcf`.
"""

from __future__ import annotations

import math
from pathlib import Path

from flexarm_mj.model import dynamics
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.fileio import staged_output
from flexarm_mj.model.params import ArmParams, load_params, variant
from flexarm_mj.model.statemap import GENERATED, JOINTS

__all__ = ["ACTUATORS", "TENDONS", "SITES", "CAMERAS", "EPS_MASS", "EPS_INERTIA", "BASE_MASS", "TIMESTEP",
           "INTEGRATOR", "arm_xml", "scene_xml", "write_models", "default_models_dir", "MODELS_DIR", "main"]

# Joint names (the API), re-exported from flexarm_mj.model.statemap: ``motorN_joint`` is the rotor angle
# θMN (motor 1 from the world, motor 2 relative to link 1, as the paper's θM2); ``linkN_joint`` is
# the spring deflection θN − θMN of the transmission (stiffness ks, damping bs), so the link angle
# is θN = q[motorN] + q[linkN].
#: Actuator names: ``ctrl`` is the motor current [A], ``gear`` = kt [N m/A].
ACTUATORS = ("motor1", "motor2")
#: Fixed tendons carrying the link friction ka on the link velocities θ̇N = q̇[motorN] + q̇[linkN].
TENDONS = ("link1_velocity", "link2_velocity")
#: Site names: the elbow (joint-2 axis, in link 2's plane) and the two point masses at the link tips.
SITES = ("elbow", "link1_tip", "link2_tip")
#: Camera names: ``overview`` (scene.xml, the whole arm) and ``elbow_closeup`` (arm file, body
#: ``rotor2``, ``mode="track"``: follows the elbow, so the short link 2 fills its view).
CAMERAS = ("overview", "elbow_closeup")
#: Simulator choices written into ``scene.xml`` (for the viewer; the engine sets its own): the
#: largest ``mj_step`` timestep found stable with the paper's LQR gains [s], and the integrator.
TIMESTEP = 2e-6
INTEGRATOR = "implicitfast"

#: MuJoCo rejects a moving body whose mass or inertia is below mjMINVAL = 1e-15. The rotor bodies
#: (whose inertia is the joint armature J) get this placeholder mass [kg] on the axis, and every
#: body gets :data:`EPS_INERTIA` [kg m^2] about its centre of mass. Their effect on the mass
#: matrix is below 1e-9 relative for every variant of the paper (checked by the tests).
EPS_MASS = 1e-14
EPS_INERTIA = 1e-14
#: The welded ``base`` body's placeholder mass [kg] (and inertia [kg m^2]), at the world origin.
#: MuJoCo needs none (the body has no joint); Drake's parser refuses a body without an inertial.
#: Why so small and there: MuJoCo expresses its com-based quantities about the subtree centre of
#: mass of the tree's root (the base), so any mass that shifts that centre changes the last bits of
#: every result (4e-12 relative with EPS_MASS at the base's origin, which the lab loop's encoder
#: quantisation turns into a one-count difference); a mass below rounding of the arm's total
#: (~1e-16 relative), at the origin, leaves that centre and so every MuJoCo result bit for bit.
BASE_MASS = 1e-20

#: The checkout's ``models/`` folder (the committed files; it exists only in a source checkout).
MODELS_DIR = Path(__file__).resolve().parents[2] / "models"

_HEADER = "Two-link flexible-joint arm driven by DC motors (Tusset et al., Robotics 2023, 12(2), 51)."


def _n(v: float) -> str:
    """Shortest round-trip text of a float ("450", "0.8", "1e-13")."""
    s = repr(float(v))
    return s[:-2] if s.endswith(".0") else s


def _v(*vals: float) -> str:
    return " ".join(_n(v) for v in vals)


def _g(*vals: float) -> str:
    """Drawing sizes and positions, rounded to 1 µm."""
    return " ".join(_n(round(v, 6)) for v in vals)


def base_height(p: ArmParams) -> float:
    """Height of the shoulder above the floor [m]: the arm hanging straight down clears it."""
    return round(p.L1 + p.L2 + 0.25, 6)


#: ArmParams fields the MJCF does not carry: the link joints' Coulomb friction, a smooth torque that
#: the engine adds to MuJoCo's passive forces (:func:`flexarm_mj.engines.mujoco_arm.coulomb_passive`).
_NOT_IN_MJCF = ("fc1", "fc2")


def _coulomb_note(p) -> str:
    if not (p.fc1 or p.fc2):
        return ""
    return (f"\n     Coulomb friction fc1={_n(p.fc1)}, fc2={_n(p.fc2)} N m is not in this file: flexarm_mj's MuJoCo engine"
            "\n     adds it as a passive force (mjcb_passive); MuJoCo alone simulates the arm without it.")


def arm_xml(params: ArmParams | None = None, rotor2: str = "armature", motor2=None) -> str:
    """MJCF text of the arm alone (Menagerie style), generated from ``params`` (default Table 1).

    Kinematic tree (all hinges about +y; angles from the upward vertical, +z)::

        world ─ base ─ rotor1 (motor1_joint: θM1, armature J, damping bv)
                        └ link1 (link1_joint: θ1 − θM1, stiffness ks, damping bs; tip mass M1 at L1)
                           └ rotor2 at the elbow (motor2_joint: θM2 rel. link 1, armature J, damping bv)
                              └ link2 (link2_joint: θ2 − θM2, stiffness ks, damping bs; tip mass M2 at L2)

    The rotor inertia is joint ``armature`` (kinetic energy ½J θ̇M², Spong's model, as the paper);
    the link friction ka acts on θ̇1 and θ̇2 through the fixed tendons :data:`TENDONS`; the motors are
    ``motor`` actuators of default class ``current_motor`` with ``gear`` = kt so that ``ctrl`` is the
    current [A] (not MuJoCo's native voltage-driven ``dcmotor``, see ``motor2``). The sites
    :data:`SITES` mark the elbow and the two point masses. The file holds no simulator choice
    (timestep, integrator, contact flag): those are in :func:`scene_xml`, and the MuJoCo engine sets
    its own. Its keyframes are written with :data:`flexarm_mj.model.statemap.GENERATED`.

    Parameters
    ----------
    params : ArmParams, optional
    rotor2 : {"armature", "body"}
        ``"armature"`` (default, the paper's model): J is armature on ``motor2_joint``, kinetic energy
        ½J θ̇M2². ``"body"``: rotor 2 is a real body on link 1 with inertia J about its axis, kinetic
        energy ½J (θ̇1 + θ̇M2)², the term Spong's model drops (for cross-validation only). Rotor 1
        turns about a fixed axis, so both readings agree for it.
    motor2 : DCMotorParams, optional
        If given (with L = 0), actuator ``motor2`` is MuJoCo's native ``dcmotor`` (ctrl = voltage
        [V], torque kt/R (V − ke ω)) instead of the current-driven motor (cross-check of case 3).

    Returns
    -------
    str
        The XML document (2-space indent, trailing newline).
    """
    if rotor2 not in ("armature", "body"):
        raise ParameterError(f"rotor2 must be 'armature' or 'body', got {rotor2!r}")
    p = params or ArmParams()
    L1, L2 = p.L1, p.L2
    z0 = base_height(p)
    # drawing sizes [m] (visual only, no mass)
    rod = round(0.02 * max(L1, 0.25), 6)
    rod2 = round(min(0.5 * rod, 0.25 * L2), 6)
    hub = round(2.2 * rod, 6)
    tip1 = round(0.04 + 0.04 * p.M1 ** (1 / 3), 6)
    tip2 = round(min(0.03 + 0.03 * p.M2 ** (1 / 3), 0.6 * L2), 6)
    disc_r = round(min(1.15 * L2, 0.15 * L1), 6)
    y2 = round(3.0 * hub, 6)            # link 2 sits in front of link 1 (−y, towards the camera)
    m2 = disc_r                         # rotor-2 marker length [m]: the radius of the link-2 disc
    # close-up distance [m]: the elbow camera (fovy 45 deg) sees ±1.5 (L2 + tip radius) around the elbow
    cam_d = round(1.5 * (max(L2, disc_r) + tip2) / math.tan(math.radians(22.5)), 6)
    x_home, u_home = dynamics.static_state(math.pi / 3, math.pi / 2, p)
    q_home = GENERATED.qpos(x_home)
    e = EPS_INERTIA
    if rotor2 == "body":
        rotor2_inertial = f'<inertial pos="0 0 0" mass="{_n(EPS_MASS)}" diaginertia="{_v(0.5 * p.J, p.J, 0.5 * p.J)}"/>'
        motor2_joint = '<joint name="motor2_joint" class="motor" armature="0"/>'
    else:
        rotor2_inertial = f'<inertial pos="0 0 0" mass="{_n(EPS_MASS)}" diaginertia="{_v(e, e, e)}"/>'
        motor2_joint = '<joint name="motor2_joint" class="motor"/>'
    return f"""<!-- {_HEADER}
     Generated by flexarm_mj.model.mjcf.arm_xml from ArmParams ({', '.join(f'{k}={_n(v)}' for k, v in p.as_dict().items() if k not in _NOT_IN_MJCF)}).{_coulomb_note(p)}
     Do not edit by hand: regenerate with `python -m flexarm_mj.mjcf`. See models/README.md. -->
<mujoco model="flexarm">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- Gravity g of Table 1 along -z; angles are measured from the upward vertical (Eq. 3).
       Simulator choices (timestep, integrator, contact flag) are in scene.xml. -->
  <option gravity="0 0 {_n(-p.g)}"/>

  <default>
    <default class="flexarm">
      <joint type="hinge" axis="0 1 0" limited="false"/>
      <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"/>
      <site type="sphere" size="{_n(rod)}" group="4" rgba="0.1 0.9 0.1 1"/>
      <!-- DC motor rotor, Table 1: rotor inertia J = {_n(p.J)} kg m^2 (armature), motor viscous
           friction bv = {_n(p.bv)} N m s/rad on the rotor velocity. -->
      <default class="motor">
        <joint armature="{_n(p.J)}" damping="{_n(p.bv)}"/>
        <geom type="cylinder" material="motor"/>
      </default>
      <!-- Elastic transmission, Table 1: stiffness ks = {_n(p.ks)} N m/rad and damping
           bs = {_n(p.bs)} N m s/rad on the deflection theta - theta_M (bs is implicit in MuJoCo). -->
      <default class="transmission">
        <joint stiffness="{_n(p.ks)}" damping="{_n(p.bs)}" springref="0"/>
        <geom material="link"/>
      </default>
      <!-- Link friction, Table 1: ka = {_n(p.ka)} N m s/rad on the link velocity (Eq. 8). -->
      <default class="link_friction">
        <tendon damping="{_n(p.ka)}"/>
      </default>
      <!-- Torque constant, Table 1: kt = {_n(p.kt)} N m/A, so ctrl is the motor current in A. -->
      <default class="current_motor">
        <motor gear="{_n(p.kt)}" ctrllimited="false"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="base" rgba="0.35 0.35 0.38 1"/>
    <material name="motor" rgba="0.15 0.15 0.17 1"/>
    <material name="marker" rgba="0.95 0.75 0.1 1"/>
    <material name="link" rgba="0.2 0.45 0.8 1"/>
    <material name="rotor" rgba="0.85 0.35 0.2 0.6"/>
    <material name="mass" rgba="0.8 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 {_n(z0)}" childclass="flexarm">
      <!-- Welded to the world (no joint): MuJoCo needs no inertial here, other parsers (Drake) do. A
           placeholder at the world origin, far below rounding of the arm's mass: MuJoCo's results stay bit for bit. -->
      <inertial pos="0 0 {_n(-z0)}" mass="{_n(BASE_MASS)}" diaginertia="{_v(BASE_MASS, BASE_MASS, BASE_MASS)}"/>
      <geom name="base_post" type="box" size="{_g(hub, hub, 0.5 * z0)}" pos="{_g(0, 3 * hub, -0.5 * z0)}" material="base"/>
      <geom name="motor1_housing" class="motor" size="{_g(hub, 1.2 * hub)}" pos="{_g(0, 1.5 * hub, 0)}" euler="1.5707963267948966 0 0"/>
      <body name="rotor1">
        <inertial pos="0 0 0" mass="{_n(EPS_MASS)}" diaginertia="{_v(e, e, e)}"/>
        <joint name="motor1_joint" class="motor"/>
        <!-- rotor markers (yellow bars, visual only) in front of the links, pointing away from the link: they turn with thetaM -->
        <geom name="rotor1_marker" type="box" size="{_g(0.25 * hub, 0.2 * hub, 0.9 * hub)}" pos="{_g(0, -(rod + 0.3 * hub), -1.0 * hub)}" material="marker"/>
        <body name="link1">
          <!-- Point mass M1 = {_n(p.M1)} kg at the tip of link 1 (L1 = {_n(L1)} m), Table 1. -->
          <inertial pos="0 0 {_n(L1)}" mass="{_n(p.M1)}" diaginertia="{_v(e, e, e)}"/>
          <joint name="link1_joint" class="transmission"/>
          <geom name="link1_rod" class="transmission" size="{_n(rod)}" fromto="0 0 0 0 0 {_n(L1)}"/>
          <geom name="link1_mass" type="sphere" size="{_n(tip1)}" pos="0 0 {_n(L1)}" material="mass"/>
          <site name="link1_tip" pos="0 0 {_n(L1)}"/>
          <body name="rotor2" pos="0 0 {_n(L1)}">
            {rotor2_inertial}
            {motor2_joint}
            <geom name="motor2_housing" class="motor" size="{_g(hub, 1.2 * hub)}" pos="0 0 0" euler="1.5707963267948966 0 0"/>
            <geom name="rotor2_marker" type="box" size="{_g(0.25 * m2, 0.2 * hub, 0.5 * m2)}" pos="{_g(0, -(y2 + 0.8 * hub), -0.55 * m2)}" material="marker"/>
            <!-- Viewer only: a camera that follows the elbow (world-fixed orientation, looking along +y)
                 and frames link 2 and its mass (close-up of the video, flexarm_mj.visuals.render). -->
            <camera name="elbow_closeup" mode="track" pos="{_g(0, -y2 - cam_d, 0)}" xyaxes="1 0 0 0 0 1" fovy="45"/>
            <body name="link2" pos="0 {_n(-y2)} 0">
              <!-- Point mass M2 = {_n(p.M2)} kg at L2 = {_n(L2)} m: the unbalanced rotor of Section 4.2. -->
              <inertial pos="0 0 {_n(L2)}" mass="{_n(p.M2)}" diaginertia="{_v(e, e, e)}"/>
              <joint name="link2_joint" class="transmission"/>
              <site name="elbow" pos="0 0 0"/>
              <site name="link2_tip" pos="0 0 {_n(L2)}"/>
              <geom name="link2_disc" type="cylinder" size="{_g(disc_r, 0.15 * hub)}" euler="1.5707963267948966 0 0" material="rotor"/>
              <geom name="link2_rod" class="transmission" size="{_n(rod2)}" fromto="{_g(0, -0.2 * hub, 0, 0, -0.2 * hub, L2)}"/>
              <geom name="link2_mass" type="sphere" size="{_n(tip2)}" pos="{_g(0, -0.2 * hub, L2)}" material="mass"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="link1_velocity" class="link_friction">
      <joint joint="motor1_joint" coef="1"/>
      <joint joint="link1_joint" coef="1"/>
    </fixed>
    <fixed name="link2_velocity" class="link_friction">
      <joint joint="motor2_joint" coef="1"/>
      <joint joint="link2_joint" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="motor1" joint="motor1_joint" class="current_motor"/>
    {_motor2(p, motor2)}
  </actuator>

  <!-- upright: all angles 0, no current. case1_hold: the static equilibrium at the case-1 set-point
       (theta1 = pi/3, theta2 = pi/2; motors ahead by the spring sag g/ks) with the holding currents. -->
  <keyframe>
    <key name="upright" qpos="0 0 0 0" ctrl="0 0"/>
    <key name="case1_hold" qpos="{_v(*q_home)}" ctrl="{_v(*u_home)}"/>
  </keyframe>
</mujoco>
"""


def _motor2(p: ArmParams, motor2) -> str:
    """The motor-2 actuator: current-driven (ctrl in A), or MuJoCo's native voltage-driven dcmotor."""
    if motor2 is None:
        return '<motor name="motor2" joint="motor2_joint" class="current_motor"/>'
    if motor2.L != 0:
        raise ParameterError("the native dcmotor variant is generated for L = 0 (quasi-static armature) only")
    # MuJoCo's dcmotor: tau = Kt/R (V - Ke omega); ctrl is the voltage [V] (cross-check of case 3)
    return (f'<dcmotor name="motor2" joint="motor2_joint" motorconst="{_n(p.kt)} {_n(motor2.ke)}" '
            f'resistance="{_n(motor2.R)}"/>')


def scene_xml(params: ArmParams | None = None, arm_file: str = "flexarm.xml") -> str:
    """MJCF text of the scene: includes ``arm_file`` and adds the simulator choices (:data:`TIMESTEP`,
    :data:`INTEGRATOR`, contacts off), floor, lights and the camera ``overview``.

    Parameters
    ----------
    params : ArmParams, optional
        Used only to frame the camera around the arm's reach L1 + L2.
    arm_file : str
        Path of the arm file as written in the ``<include>`` (relative to the scene file).
    """
    p = params or ArmParams()
    z0 = base_height(p)
    reach = p.L1 + p.L2
    # vertical field of view 45 deg: frame a disc of radius 1.15 * reach around the shoulder
    dist = round(1.15 * reach / math.tan(math.radians(22.5)), 4)
    return f"""<!-- Scene for the flexible-joint arm: floor, lights and the camera "overview".
     Generated by flexarm_mj.model.mjcf.scene_xml; open it with mujoco.viewer (see models/README.md). -->
<mujoco model="flexarm scene">
  <include file="{arm_file}"/>

  <!-- Simulator choices, for the viewer (the MuJoCo engine sets its own). The closed loop with the
       paper's LQR is very stiff (eigenvalues to about -2.9e6 1/s; bs/J = {_n(p.bs / p.J)} 1/s):
       {_n(TIMESTEP)} s is the largest mj_step timestep found stable with it
       (experiments/bench_engines.py). The arm has no collision geometry: contacts off. -->
  <option timestep="{_n(TIMESTEP)}" integrator="{INTEGRATOR}">
    <flag contact="disable"/>
  </option>

  <statistic center="0 0 {_n(z0)}" extent="{_n(round(1.2 * reach, 6))}"/>

  <visual>
    <global offwidth="1280" offheight="720" azimuth="90" elevation="-10"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 -2 {_n(round(z0 + 2.5, 6))}" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" size="{_n(round(2 * reach + 1, 6))} {_n(round(2 * reach + 1, 6))} 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <camera name="overview" pos="0 {_n(-dist)} {_n(z0)}" xyaxes="1 0 0 0 0 1" fovy="45"/>
  </worldbody>
</mujoco>
"""


def default_models_dir() -> Path:
    """Where ``python -m flexarm_mj.mjcf`` writes by default: the checkout's ``models/``
    (:data:`MODELS_DIR`) when the package runs from the repository, else ``./models``."""
    if (MODELS_DIR / "README.md").is_file() and (MODELS_DIR.parent / "pyproject.toml").is_file():
        return MODELS_DIR
    return Path.cwd() / "models"


def write_models(params: ArmParams | None = None, directory: str | Path | None = None) -> tuple[Path, Path]:
    """Write ``flexarm.xml`` and ``scene.xml`` for ``params`` into ``directory``, together
    (:func:`flexarm_mj.model.fileio.staged_output`: both new files, or the previous pair untouched).

    Parameters
    ----------
    params : ArmParams, optional
        Default Table 1.
    directory : path, optional
        Default :func:`default_models_dir`; created if missing.

    Returns
    -------
    (Path, Path)
        The arm file and the scene file.
    """
    directory = Path(directory) if directory is not None else default_models_dir()
    arm, scene = directory / "flexarm.xml", directory / "scene.xml"
    arm_text, scene_text = arm_xml(params), scene_xml(params)    # generate both before writing either
    directory.mkdir(parents=True, exist_ok=True)
    with staged_output(directory) as st:      # both moved into place together, or neither
        st.path(arm.name).write_text(arm_text, encoding="utf-8")
        st.path(scene.name).write_text(scene_text, encoding="utf-8")
    return arm, scene
