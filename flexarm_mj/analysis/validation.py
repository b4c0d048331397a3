"""Cross-validation of the engines and models, as functions returning data: the analytic vs MuJoCo
difference per case and controller, MuJoCo's mass matrix against the analytic one, the rotor-2 term
Spong's model drops (armature vs a real body), a passive swing, and MuJoCo's native ``dcmotor``.

Angles in rad, energies in J, wall times in s; Δθ arrays are over θ1, θ2, θM1, θM2 (shape (4,)).
The reference run is the analytic engine at :data:`REF_TOL`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from flexarm_mj.model import dynamics, mjcf
from flexarm_mj.model.cases import Case, ConstantReference, get_case
from flexarm_mj.control import Controller, make_controller
from flexarm_mj.control.voltage import NativeVoltageDrive
from flexarm_mj.hardware.motor import DCMotorParams
from flexarm_mj.model.dynamics import CORRECTED
from flexarm_mj import engines
from flexarm_mj.engines.mujoco_arm import MujocoArm
from flexarm_mj.errors import ParameterError, SimulationError
from flexarm_mj.model.metrics import PAPER_WINDOW, metric_window
from flexarm_mj.names import POS
from flexarm_mj.model.params import VARIANTS, ArmParams, variant
from flexarm_mj.model.result import SimResult
from flexarm_mj.analysis.summary import angle_difference

__all__ = ["REF_TOL", "AFTER_S", "engine_difference", "variant_differences", "mass_matrix_check", "rotor_term",
           "rotor2_body_check", "passive_swing", "PASSIVE_MUJOCO", "solver_of", "native_dcmotor_check", "figure_rel_difference"]

#: Tolerances of the analytic reference run.
REF_TOL = {"rtol": 1e-8, "atol": 1e-10}
#: The start-up transient [s]: differences are also reported after it.
AFTER_S = 0.1


def solver_of(r: SimResult) -> str:
    """How run ``r`` was integrated, from its own ``info``: e.g. "cvodes, rtol 3e-11, atol 3e-11"."""
    info = r.info
    parts = [str(info.get("solver", info.get("method", "?")))]
    parts += [f"{k} {info[k]:g}" for k in ("rtol", "atol", "dt") if isinstance(info.get(k), (int, float))]
    return ", ".join(parts)


def figure_rel_difference(a: SimResult, b: SimResult, window=PAPER_WINDOW) -> np.ndarray:
    """|b − a| / |a| of the highest errors e1, e3, e5, e7 in ``window``, shape (4,)."""
    fa, fb = a.max_error(window)[POS], b.max_error(window)[POS]
    return np.abs(fb - fa) / np.abs(fa)


def engine_difference(case_name: str, ctrl_name: str, params: ArmParams | None = None,
                      duration: float = 20.0) -> dict:
    """Run one configuration on both engines (default tolerances) and on a tight analytic reference.

    Returns
    -------
    dict
        ``ref``, ``analytic``, ``mujoco`` (SimResult); max |Δθ| arrays (4,) [rad]: ``d_run``, ``d_late``
        (MuJoCo − analytic over the run and in the metric window, [15, 20] s for 20 s runs), ``d_ref_run``, ``d_ref_late``, ``d_ref_after``
        (MuJoCo − reference over the run, [15, 20] s, after :data:`AFTER_S`), ``d_an_ref_run``,
        ``d_an_ref_after`` (analytic − reference); ``figures_rel`` (4,), ``iae_rel`` (float): relative
        difference MuJoCo vs analytic of the [15, 20] figures and (max) of the IAE e1, e3, e5, e7.
    """
    case = get_case(case_name)
    p = params or case.default_params()
    ctrl = make_controller(ctrl_name, p)
    ref = engines.run(case, ctrl, "analytic", p, CORRECTED, duration, **REF_TOL)
    ra = engines.run(case, ctrl, "analytic", p, CORRECTED, duration)
    rm = engines.run(case, ctrl, "mujoco", p, "corrected", duration)
    window = metric_window(duration)
    late, after = rm.t >= window[0], rm.t >= AFTER_S
    d, dr, da = angle_difference(rm, ra), angle_difference(rm, ref), angle_difference(ra, ref)
    ia, im = ra.iae()[POS], rm.iae()[POS]
    return {"ref": ref, "analytic": ra, "mujoco": rm, "d_run": d.max(0), "d_late": d[late].max(0),
            "d_ref_run": dr.max(0), "d_ref_late": dr[late].max(0), "d_ref_after": dr[after].max(0),
            "d_an_ref_run": da.max(0), "d_an_ref_after": da[after].max(0),
            "figures_rel": figure_rel_difference(ra, rm, window), "iae_rel": float(np.max(np.abs(im - ia) / np.abs(ia)))}


def variant_differences(controllers=("pd", "pd_ff", "pid_ff"), variants=tuple(VARIANTS),
                        duration: float = 20.0) -> list[dict]:
    """Case 2 for every variant and controller, MuJoCo vs analytic (default tolerances).

    Returns
    -------
    list of dict
        ``variant, controller``; ``d_run``, ``d_after`` max |Δθ| [rad] over the run and after
        :data:`AFTER_S`; ``figures_rel`` max relative difference of the [15, 20] figures; ``wall_mujoco`` [s].
    """
    case2 = get_case("case2")
    rows = []
    for var in variants:
        p = variant(var)
        for c in controllers:
            ctrl = make_controller(c, p)
            ra = engines.run(case2, ctrl, "analytic", p, CORRECTED, duration)
            rm = engines.run(case2, ctrl, "mujoco", p, "corrected", duration)
            d = angle_difference(rm, ra)
            rows.append({"variant": var, "controller": c, "d_run": float(d.max()),
                         "d_after": float(d[rm.t >= AFTER_S].max()),
                         "figures_rel": float(figure_rel_difference(ra, rm, metric_window(duration)).max()),
                         "wall_mujoco": rm.info["wall_s"]})
    return rows


def mass_matrix_check(n: int = 200, seed: int = 0) -> list[dict]:
    """MuJoCo's ``mj_fullM`` (mapped to x coordinates) against M(θ2) and J at ``n`` random states.

    Returns
    -------
    list of dict
        Per parameter set (Table 1 and every variant): ``label``; ``links_rel`` max relative difference of
        the links block; ``motors_rel`` of the motor diagonal vs J; ``coupling_abs`` max |link–rotor
        coupling| [kg m²]; ``body_extra`` max |ΔM| / max |M| with rotor 2 as a real body.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for label, p in [("Table 1", ArmParams())] + [(k, variant(k)) for k in VARIANTS]:
        arm = MujocoArm(p)
        body = MujocoArm(p, xml=mjcf.arm_xml(p, rotor2="body"))
        e_l = e_m = e_c = extra = 0.0
        for _ in range(n):
            x = rng.uniform(-np.pi, np.pi, 8)
            for a in (arm, body):
                a.set_x(x)
                mujoco.mj_forward(a.model, a.data)
            Mx = arm.mass_matrix_x()
            M = dynamics.mass_matrix(x[2], p)
            e_l = max(e_l, np.max(np.abs(Mx[:2, :2] - M)) / np.max(np.abs(M)))
            e_m = max(e_m, np.max(np.abs(np.diag(Mx[2:, 2:]) - p.J)) / p.J)
            e_c = max(e_c, np.max(np.abs(Mx[:2, 2:])), abs(Mx[2, 3]))
            extra = max(extra, np.max(np.abs(body.mass_matrix_x() - Mx)) / np.max(np.abs(M)))
        rows.append({"label": label, "links_rel": float(e_l), "motors_rel": float(e_m), "coupling_abs": float(e_c),
                     "body_extra": float(extra)})
    return rows


def rotor_term(result: SimResult, params: ArmParams) -> dict:
    """Kinetic energy Spong's model drops along a run: ΔK = ½J(θ̇1+θ̇M2)² − ½Jθ̇M2² [J].

    Returns
    -------
    dict
        ``dK_max``, ``dK_after``: max |ΔK| over the run and after :data:`AFTER_S` [J]; ``K_max``, ``K_after``:
        the same for the total kinetic energy (every 10th sample) [J].
    """
    x, J = result.x, params.J
    dK = 0.5 * J * ((x[:, 1] + x[:, 7]) ** 2 - x[:, 7] ** 2)
    xs = x[::10]
    qd = xs[:, [1, 3]]
    M = dynamics.mass_matrix(xs[:, 2], params)
    K = 0.5 * np.einsum("ni,nij,nj->n", qd, M, qd) + 0.5 * J * (xs[:, 5] ** 2 + xs[:, 7] ** 2)
    after = result.t >= AFTER_S
    return {"dK_max": float(np.max(np.abs(dK))), "dK_after": float(np.max(np.abs(dK[after]))),
            "K_max": float(np.max(K)), "K_after": float(np.max(K[result.t[::10] >= AFTER_S]))}


def rotor2_body_check(case_name: str, armature_run: SimResult, duration: float = 20.0) -> dict:
    """Re-run a MuJoCo ``pd`` run with rotor 2 as a real body on link 1 and compare.

    Returns
    -------
    dict
        ``body`` (SimResult); ``d_run``, ``d_after``: max |Δθ| body vs armature [rad] over the run and after
        :data:`AFTER_S`; ``figures_rel``: max relative change of the [15, 20] figures; plus
        :func:`rotor_term` of the armature run.
    """
    p = armature_run.params
    case = get_case(case_name)
    ctrl = make_controller("pd", p)
    body_arm = MujocoArm(p, xml=mjcf.arm_xml(p, rotor2="body"))
    rb = engines.run(case, ctrl, "mujoco", p, "corrected", duration, arm=body_arm)
    d = angle_difference(rb, armature_run)
    return {"body": rb, "d_run": float(d.max()), "d_after": float(d[rb.t >= AFTER_S].max()),
            "figures_rel": float(figure_rel_difference(armature_run, rb, metric_window(duration)).max()),
            **rotor_term(armature_run, p)}


#: The passive swing's MuJoCo run (its label in the report and the figure: scipy Radau, asked for by name).
PASSIVE_MUJOCO = "MuJoCo Radau (rtol 1e-6)"
#: The passive swing's initial state x0 [rad, rad/s].
PASSIVE_X0 = (0.6, 0.0, -0.9, 0.0, 0.62, 0.0, -0.88, 0.0)


def passive_swing(duration: float = 2.0, dts=(2e-6, 1e-5, 1e-4)) -> dict:
    """Zero current from :data:`PASSIVE_X0`: analytic (tight reference) vs the engines.

    Returns
    -------
    dict
        ``ref`` (SimResult); ``runs``: label -> SimResult or the SimulationError raised; ``energy``: (N,) total
        energy along the reference [J]; ``monotone``: energy never rises (by more than 1e-9 J); ``dmax``: label
        -> max |Δθ| vs the reference [rad] (NaN for a run that raised).
    """
    p = ArmParams()
    case = Case("passive", "2 s passive swing, zero current", ConstantReference(0.0, 0.0), duration, PASSIVE_X0)
    zero = Controller(name="passive", K=np.zeros((2, 8)))
    ref = engines.run(case, zero, "analytic", p, CORRECTED, duration, method="radau", **REF_TOL)
    runs = {"analytic Radau (rtol 1e-6)": engines.run(case, zero, "analytic", p, CORRECTED, duration, method="radau"),
            PASSIVE_MUJOCO: engines.run(case, zero, "mujoco", p, "corrected", duration, method="radau")}
    for dt in dts:
        label = f"MuJoCo mj_step implicitfast dt={dt:g}"
        try:
            runs[label] = engines.run(case, zero, "mujoco", p, "corrected", duration, method="mj_step", dt=dt,
                                        dt_out=max(1e-3, dt))
        except SimulationError as exc:
            runs[label] = exc
    energy = np.array([dynamics.energy(xi, p) for xi in ref.x])
    dmax = {}
    for label, r in runs.items():
        if isinstance(r, SimResult):
            k = np.rint(r.t / (ref.t[1] - ref.t[0])).astype(int)
            dmax[label] = float(np.max(np.abs(r.x[:, POS] - ref.x[k][:, POS])))
        else:
            dmax[label] = float("nan")
    return {"ref": ref, "runs": runs, "energy": energy, "monotone": bool(np.all(np.diff(energy) <= 1e-9)),
            "dmax": dmax}


def native_dcmotor_check(params: ArmParams | None = None, motor: DCMotorParams | None = None,
                         duration: float = 20.0) -> dict:
    """Case 3 on MuJoCo twice: motor 2 co-simulated (our circuit, ctrl = current) and as MuJoCo's
    native ``dcmotor`` (ctrl = voltage). Where the models match — L = 0 and no current limit
    (MuJoCo's dcmotor has no drive current limit in this form) — the runs must agree.

    Returns
    -------
    dict
        ``{"cosim": SimResult, "native": SimResult, "max_dtheta": (4,) rad, "mean_speed": (2,) rad/s}``.
    """
    params = params or ArmParams()
    motor = (motor or DCMotorParams()).replace(i_max=1e12)
    if motor.L != 0:
        raise ParameterError("the native dcmotor cross-check needs L = 0")
    case = get_case("case3")
    base = make_controller("voltage", params, motor=motor)
    cosim = engines.run(case, base, "mujoco", params, "corrected", duration)
    native_ctrl = NativeVoltageDrive("voltage", base.K, motor, params, base.design)
    arm = MujocoArm(params, xml=mjcf.arm_xml(params, motor2=motor))
    native = engines.run(case, native_ctrl, "mujoco", params, "corrected", duration, arm=arm, method="radau")
    # the native run's "current" column holds the voltage; report the armature current instead
    native.current[:, 1] = motor.current(motor.voltages(native.t), native.x[:, 7])
    late = cosim.t >= 0.5 * duration
    return {"cosim": cosim, "native": native, "max_dtheta": np.max(np.abs(cosim.x[:, POS] - native.x[:, POS]), axis=0),
            "mean_speed": np.array([cosim.x[late, 3].mean(), native.x[late, 3].mean()])}
