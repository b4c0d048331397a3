"""Linear loop analysis of a controller on a case: closed-loop poles and modes, margins per motor.

:func:`analyze` linearises the closed loop of a registered controller (or a law object) about the
case's operating point and reports the closed-loop poles, the modes, and for each motor the margins
of its loop broken at the plant input.

Sign convention: u = K e + …, e = x_ref − x (the package's). The law's own Jacobians (contract
item 7 of :mod:`flexarm_mj.control.base`) give the effective gain K_eff = −∂u/∂x and, for a law
with internal states z, ∂u/∂z, ∂ż/∂x, ∂ż/∂z; the arm's are ``symbolic.arm_jacobian`` at the
operating state with the law's current there.

How a loop is broken (continuous laws): with ξ = [x, z] the open loop from the plant inputs v (2)
[A] to the law's commands w (2) [A] is

    ξ̇ = A_o ξ + B_o v,   w = C_o ξ,   A_o = [[A, 0], [∂ż/∂x, ∂ż/∂z]],  B_o = [[B], [0]],
    C_o = [∂u/∂x, ∂u/∂z],

closed by v = w (A_cl = A_o + B_o C_o). The loop of motor i is broken at its plant input u_i with
the other motor's loop closed: A_i = A_o + B_o[:, j] C_o[j] (j ≠ i) and

    L_i(s) = K_i (sI − A_i)⁻¹ B_i,   K_i = −C_o[i],   B_i = B_o[:, i],

closed by negative feedback (A_i − B_i K_i = A_cl). A gain g on u_i multiplies L_i; a delay τ on
u_i multiplies it by e^{−sτ} (:mod:`.loop_margins`). ``margins["disk"]`` breaks both inputs at
once, L = −C_o (sI − A_o)⁻¹ B_o (2 × 2), and reports the balanced disk margin
(:func:`~.loop_margins.disk_margin`).

The sampled lab law (:class:`~flexarm_mj.control.lab.LabLaw`) is analysed as it runs: the zero-order
hold of the arm (``scipy.signal.cont2discrete``, "zoh"), with the drive's current loop (a first-order
lag of its bandwidth, when ``DriveParams.lag``) inside the hold, the optional one-sample delay
(the held command as a state) and the encoders' filtered-difference velocity estimate
(:func:`~flexarm_mj.control.digital.loop_matrix`): poles in z (``poles_z``; ``poles`` = ln(z)/h)
and the margins of the sampled loop broken at the command of motor i, L_i(z) = K_i (zI − A_i)⁻¹ B_i
built the same way from the open sampled loop.

Operating points:

- case 1: the closed-loop equilibrium the simulation settles to (Newton on f(x, u(x, z)) = 0,
  ż = 0 from the reference pose; a law without gravity compensation sags);
- case 2 (link 2 rotating): frozen-time linearisations at the times ``at`` (default four times over
  one period 2π s of the reference's sin t, after 15 s), about the state and current that track
  the reference exactly (the stable inversion of ``flat``, its deflection taken quasi-static; the
  arm's A depends on the link angles and rates only, not on the motor angles); the current there
  is what a saturated law is checked against; each is a :class:`LoopAnalysis` in ``frozen``, and
  the reported margins are the worst over them (a frozen-time analysis of a time-varying loop:
  indicative, not a proof).
- case 3 has no operating point (link 2 spins at the speed its voltage source settles to, motor 2
  has no feedback loop): :class:`~flexarm_mj.errors.ParameterError`.

A law saturated at the operating point has no loop there (its output does not move):
:class:`~flexarm_mj.errors.ParameterError` says which motor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model.cases import Case, RegulateLink1Reference, get_case
from flexarm_mj.control import REGISTRY, check_compatible, is_control_law, make_controller
from flexarm_mj.control.digital import is_sampled, loop_matrix
from flexarm_mj.control.flat import FlatTracking
from flexarm_mj.control.lab import LabLaw
from flexarm_mj.control.saturation import Saturated
from flexarm_mj.model.dynamics import ModelSpec, resolve_model
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams
from flexarm_mj.model.symbolic import arm_jacobian
from flexarm_mj.analysis.loop_margins import LoopMargins, disk_margin, loop_margins, spectral_stable

__all__ = ["LOOPS", "Mode", "LoopAnalysis", "analyze", "check_analysable", "modes_of", "state_group", "CASE2_TIMES", "registered"]

def check_analysable(case) -> None:
    """ParameterError when ``case`` has no operating point to linearise about (case 3), before any work."""
    case = get_case(case)
    if isinstance(case.reference, RegulateLink1Reference):
        raise ParameterError(f"{case.name} has no operating point to linearise about: link 2 spins at the speed its "
                             "voltage source settles to and motor 2 has no feedback loop (no linear margin)")


#: The loops, one per motor (the input broken).
LOOPS = ("motor1", "motor2")
#: Default frozen times of case 2 [s]: four over one period 2π of sin t, after the transient.
CASE2_TIMES = tuple(15.0 + 2.0 * math.pi * k / 4.0 for k in range(4))
_CASE1_TIME = 20.0           # case 1's reference is constant: any time after the start is the same


@dataclass(frozen=True)
class Mode:
    """One closed-loop mode (a real pole or a complex pair).

    Attributes
    ----------
    frequency_hz : float
        Natural frequency |s|/(2π) [Hz].
    damping : float
        Damping ratio −Re s/|s| (1 for a real stable pole, negative if unstable).
    group : str
        The state group dominating the eigenvector: "link" (θ), "motor" (θM), "deflection"
        (θM − θ, the motor against its link), or "controller" (the law's or the loop's own states:
        an integral, a filter, a held current, the current loop).
    pole : complex
        s [1/s] (Im ≥ 0).
    """

    frequency_hz: float
    damping: float
    group: str
    pole: complex


def state_group(right: np.ndarray, left: np.ndarray, pole: complex = 0.0) -> str:
    """The state group dominating a mode, from its right and left eigenvectors (n,), the arm's 8 states first.

    The participation factors |l_j r_j| (normalised to sum 1; unchanged by a scaling of the
    states, so radians, rad/s and amperes compare) are summed over the link states (θ, θ̇), the
    motor states (θM, θ̇M) and the rest (the law's or the loop's own states): "controller" when
    the rest holds half or more. Between link and motor, the mode is "deflection" when the motor
    and its link move against each other, ‖δ‖ = ‖r_θM − r_θ‖ (rates over |s|) above 1.25 times both
    ‖r_θ‖ and ‖r_θM‖ (2 for equal and opposite motion, 1 for one of them alone); otherwise the larger
    of the two participations ("link" or "motor").
    """
    r, l = np.asarray(right, complex), np.asarray(left, complex)
    p = np.abs(l * r)
    p = p / max(p.sum(), 1e-300)
    link, motor, rest = p[:4].sum(), p[4:8].sum(), p[8:].sum()
    if rest >= 0.5:
        return "controller"
    w = max(abs(pole), 1e-12)
    a = np.concatenate([r[[0, 2, 4, 6]], r[[1, 3, 5, 7]] / w])       # θ1, θ2, θM1, θM2, then their rates / |s|
    q, m = a[[0, 1, 4, 5]], a[[2, 3, 6, 7]]
    if np.linalg.norm(m - q) > 1.25 * max(np.linalg.norm(q), np.linalg.norm(m)):
        return "deflection"
    return "link" if link >= motor else "motor"


def modes_of(poles_s: np.ndarray, vectors: np.ndarray) -> tuple:
    """The :class:`Mode` of each real pole and each complex pair (Im ≥ 0), sorted by frequency.

    Parameters
    ----------
    poles_s : ndarray, shape (n,)
        Poles s [1/s].
    vectors : ndarray, shape (n, n)
        Their right eigenvectors (columns), the arm's state first.
    """
    try:
        left = np.linalg.inv(vectors).T
    except np.linalg.LinAlgError:       # a defective matrix: the right vectors alone
        left = np.conj(vectors)
    out = []
    for s, v, lv in zip(poles_s, vectors.T, left.T):
        if s.imag < -1e-9 * max(abs(s), 1.0):
            continue
        w = abs(s)
        out.append(Mode(float(w / (2.0 * math.pi)), float(-s.real / w) if w > 0 else 1.0, state_group(v, lv, s),
                        complex(s)))
    return tuple(sorted(out, key=lambda m: m.frequency_hz))


@dataclass(frozen=True)
class LoopAnalysis:
    """The linear analysis of one controller on one case (see the module docstring).

    Attributes
    ----------
    case, controller : str
    discrete : bool
        A sampled loop (poles in z) or a continuous one.
    period : float or None
        Sample period h [s] of a discrete loop.
    at : tuple of float
        The times [s] the loop was linearised at (case 1: one, the reference being constant).
    x_op : ndarray, shape (8,)
        The operating state of the reported poles [rad, rad/s].
    u_op : ndarray, shape (2,)
        The law's current there [A].
    poles : ndarray, shape (n,), complex
        Closed-loop poles s [1/s]; for a discrete loop s = ln(z)/h (principal branch).
    poles_z : ndarray, shape (n,), complex, or None
        Closed-loop poles z of a discrete loop (|z| < 1: stable).
    modes : tuple of Mode
    margins : dict
        ``{"motor1": {...}, "motor2": {...}, "disk": {...}}``, each ``{"gain_db": (lower, upper) [dB],
        "phase_deg" [deg], "delay_s" [s], "crossover_hz" [Hz]}`` (:class:`~.loop_margins.LoopMargins`);
        "motor1"/"motor2": the loop of that motor broken at its plant input, the other closed;
        "disk": both inputs perturbed at once, the balanced disk margin (conservative; also
        ``"alpha"``, no delay margin: NaN; :func:`~.loop_margins.disk_margin`). Case 2: the worst of
        each entry over ``frozen`` (the largest lower and smallest upper gain bound, the smallest
        phase and delay margins; crossover_hz is that of the smallest phase margin).
    sensitivity_peak, complementary_peak : dict
        Ms = max |1/(1 + L_i)| and Mt = max |L_i/(1 + L_i)| per loop (case 2: the largest).
    stable : bool
        Every closed-loop pole stable (at every frozen time).
    A_cl : ndarray, shape (n, n)
        The closed-loop matrix (continuous) or the sampled loop's map (discrete) of ``poles``.
    open_loops : dict
        ``{"motor1": (A_i (n, n), B_i (n,), K_i (n,)), ...}``: L_i = K_i (sI − A_i)⁻¹ B_i (or in z),
        for Bode plots.
    notes : tuple of str
        What the model of the loop includes and leaves out.
    frozen : tuple of LoopAnalysis
        Case 2: the analysis at each time of ``at`` (empty otherwise).
    """

    case: str
    controller: str
    discrete: bool
    period: float | None
    at: tuple
    x_op: np.ndarray
    u_op: np.ndarray
    poles: np.ndarray
    poles_z: np.ndarray | None
    modes: tuple
    margins: dict
    sensitivity_peak: dict
    complementary_peak: dict
    stable: bool
    A_cl: np.ndarray
    open_loops: dict
    notes: tuple = ()
    frozen: tuple = field(default=())

    def margins_of(self, loop: str) -> LoopMargins:
        """The :class:`~.loop_margins.LoopMargins` of ``loop`` ("motor1" or "motor2") as reported."""
        m = self.margins[loop]
        return LoopMargins(m["gain_db"], m["phase_deg"], m["delay_s"], m["crossover_hz"],
                           self.sensitivity_peak[loop], self.complementary_peak[loop], self.stable)


# -- the linear loops ------------------------------------------------------------------------------
def _open_loop_continuous(law, params, model, t, x, z, xr):
    """(A_o, B_o, C_o) of the continuous loop at (t, x, z) (module docstring)."""
    u = law.current(t, x, z, xr)
    A, B = arm_jacobian(x, u, params, model)
    du_dx, du_dz, dzd_dx, dzd_dz = (np.asarray(a, float) for a in law.jacobians(t, x, z, xr))
    nz = law.n_states
    A_o = np.zeros((8 + nz, 8 + nz))
    A_o[:8, :8] = A
    A_o[8:, :8], A_o[8:, 8:] = dzd_dx.reshape(nz, 8), dzd_dz.reshape(nz, nz)
    B_o = np.vstack([B, np.zeros((nz, 2))])
    C_o = np.hstack([du_dx.reshape(2, 8), du_dz.reshape(2, nz)])
    return A_o, B_o, C_o, u


def _unsaturated(law):
    """The law inside any :class:`Saturated` wrappers, and the tightest limit (2,) [A] (inf: none)."""
    limit = np.full(2, np.inf)
    while isinstance(law, Saturated):
        limit = np.minimum(limit, law.limit)
        law = law.inner
    return law, limit


def _check_unsaturated(name, u, limit):
    """:class:`ParameterError` when the current u (2,) [A] the loop needs reaches the limit (2,) [A]."""
    hit = np.flatnonzero(np.abs(u) >= limit)
    if hit.size:
        i = int(hit[0])
        raise ParameterError(
            f"controller {name!r} is saturated at the operating point: motor {i + 1} needs "
            f"{u[i]:.4g} A against the limit ±{limit[i]:.4g} A, so its loop is open there (no linear margin)")


def _equilibrium(law, params, model, t, x0, z0, xr, tol=1e-12, iterations=50):
    """The closed-loop equilibrium (x (8,), z (nz,)) near (x0, z0): Newton on [f(x, u), ż] = 0."""
    xi = np.concatenate([np.asarray(x0, float), np.asarray(z0, float)])
    scale = 1.0
    for _ in range(iterations):
        x, z = xi[:8], xi[8:]
        u = law.current(t, x, z, xr)
        F = np.concatenate([dynamics.f(t, x, u, params, model), np.asarray(law.state_derivative(t, x, z, xr), float)])
        A_o, B_o, C_o, _ = _open_loop_continuous(law, params, model, t, x, z, xr)
        step = np.linalg.solve(A_o + B_o @ C_o, F)
        xi = xi - step
        scale = max(np.linalg.norm(xi), 1.0)
        if np.linalg.norm(step) < tol * scale:
            return xi[:8], xi[8:]
    raise ParameterError(f"no closed-loop equilibrium of {law.name!r} near the reference (Newton did not "
                         f"converge: last step {np.linalg.norm(step):.3g})")


def _lab_loop(law: LabLaw, params, model, t):
    """(M, A_o, B_o, C_o, x_op, u_op, notes) of the sampled lab loop frozen at t (module docstring)."""
    from scipy.signal import cont2discrete     # loaded with the lab law (python-control's sample_system calls it)

    xs, uff = law.plan.at(np.array([t]))
    x_op, u_op = xs[0], uff[0]
    A, B = arm_jacobian(x_op, u_op, params, model)
    h = law.period
    drive = law.drive
    notes = ["zero-order hold of the arm linearised at the planned state x*(t)"]
    lag = bool(getattr(drive, "lag", False)) and drive.mode == "current"
    if lag:
        wc = 2.0 * math.pi * drive.bandwidth
        Ac = np.block([[A, B], [np.zeros((2, 8)), -wc * np.eye(2)]])
        Bc = np.vstack([np.zeros((8, 2)), wc * np.eye(2)])
        notes.append(f"the drive's current loop: a first-order lag of {drive.bandwidth:g} Hz inside the hold")
    else:
        Ac, Bc = A, B
        notes.append("an ideal current source (no current-loop lag)" if drive.mode == "current" else
                     "voltage mode analysed as an ideal current source (the back-EMF compensation's speed error left out)")
    n = Ac.shape[0]
    Ad, Bd, *_ = cont2discrete((Ac, Bc, np.eye(n), np.zeros((n, 2))), h, "zoh")
    if getattr(law, "structure", "static") == "integral":
        return _observer_loop(law, Ad, Bd, h, x_op, u_op, notes)
    K = np.asarray(law.lab_design.K, float)
    Kx = np.hstack([K[:, :8], np.zeros((2, n - 8))])
    if law.delay:
        Ad = np.block([[Ad, Bd], [np.zeros((2, n + 2))]])
        Bd = np.vstack([np.zeros((n, 2)), np.eye(2)])
        Kx = np.hstack([Kx, K[:, 8:]])
        notes.append("the one-sample computation delay (the held command as a state)")
    else:
        notes.append("no computation delay")
    sensors = law.sensors
    notes.append("ideal sensors" if sensors.ideal else
                 f"the encoders' filtered-difference velocity estimate ({sensors.velocity_cutoff:g} Hz; "
                 "quantisation and noise left out)")
    M = loop_matrix(Ad, Bd, Kx, sensors, h)
    A_o = loop_matrix(Ad, Bd, np.zeros_like(Kx), sensors, h)
    E = np.eye(Ad.shape[0])[:, :2]                 # puts the command rows u = C_o ξ in rows 0, 1
    C_o = (loop_matrix(Ad, E, Kx, sensors, h) - loop_matrix(Ad, E, np.zeros_like(Kx), sensors, h))[:2]
    B_o = np.vstack([Bd, np.zeros((M.shape[0] - Ad.shape[0], 2))])
    err = np.linalg.norm(A_o + B_o @ C_o - M) / max(np.linalg.norm(M), 1.0)
    assert err < 1e-9, f"open sampled loop does not close to loop_matrix (relative {err:.2e})"
    notes.append("the drive's current and voltage limits left out (a linear analysis)")
    return M, A_o, B_o, C_o, x_op, u_op, tuple(notes)


def _observer_loop(law, Ad, Bd, h, x_op, u_op, notes):
    """:func:`_lab_loop` for ``structure="integral"``: the controller's states (the Kalman filter's
    prior deviation, the link-error integrals) appended to the plant's (:func:`~flexarm_mj.control.lab_observer.closed_loop`)."""
    from flexarm_mj.control.lab_observer import closed_loop

    if law.delay:
        n = Ad.shape[0]
        Ad = np.block([[Ad, Bd], [np.zeros((2, n + 2))]])
        Bd = np.vstack([np.zeros((n, 2)), np.eye(2)])
        notes.append("the one-sample computation delay (the held command as a state)")
    else:
        notes.append("no computation delay")
    C = np.eye(Ad.shape[0])[[0, 2, 4, 6]]
    A_o, B_o, C_o = closed_loop(Ad, Bd, C, law.lab_design.controller)
    notes.append("the Kalman filter and the link-error integrals as controller states; the encoders read exactly "
                 "(quantisation and noise left out)")
    notes.append("the drive's current and voltage limits left out (a linear analysis; the anti-windup inactive)")
    return A_o + B_o @ C_o, A_o, B_o, C_o, x_op, u_op, tuple(notes)


def _one(case_name, law, A_cl, A_o, B_o, C_o, x_op, u_op, t, dt, notes):
    """A :class:`LoopAnalysis` of one linearisation."""
    e, V = np.linalg.eig(A_cl)
    if dt is None:
        poles, poles_z = e, None
    else:
        poles_z = e
        poles = np.log(e.astype(complex)) / dt
    margins, ms, mt, loops = {}, {}, {}, {}
    for i, name in enumerate(LOOPS):
        j = 1 - i
        A_i = A_o + np.outer(B_o[:, j], C_o[j])
        b, k = B_o[:, i], -C_o[i]
        lm = loop_margins(A_i, b, k, dt)
        margins[name], ms[name], mt[name] = lm.as_dict(), lm.sensitivity_peak, lm.complementary_peak
        loops[name] = (A_i, b, k)
    margins["disk"] = disk_margin(A_o, B_o, -C_o, dt)
    return LoopAnalysis(case=case_name, controller=law.name, discrete=dt is not None, period=dt, at=(float(t),),
                        x_op=np.asarray(x_op, float), u_op=np.asarray(u_op, float), poles=poles, poles_z=poles_z,
                        modes=modes_of(poles, V), margins=margins, sensitivity_peak=ms, complementary_peak=mt,
                        stable=spectral_stable(A_cl, dt), A_cl=A_cl, open_loops=loops, notes=tuple(notes))


def _worst(results: list) -> LoopAnalysis:
    """Case 2: the worst margins over the frozen times; poles and modes of the least stable time."""
    def abscissa(r):
        return float(np.max(np.abs(r.poles_z)) if r.discrete else np.max(r.poles.real))

    least = max(results, key=abscissa)
    margins, ms, mt = {}, {}, {}
    for name in LOOPS:
        ms_ = [r.margins[name] for r in results]
        jp = int(np.argmin([m["phase_deg"] for m in ms_]))
        margins[name] = {"gain_db": (max(m["gain_db"][0] for m in ms_), min(m["gain_db"][1] for m in ms_)),
                         "phase_deg": ms_[jp]["phase_deg"], "delay_s": min(m["delay_s"] for m in ms_),
                         "crossover_hz": ms_[jp]["crossover_hz"]}
        ms[name] = max(r.sensitivity_peak[name] for r in results)
        mt[name] = max(r.complementary_peak[name] for r in results)
    margins["disk"] = min((r.margins["disk"] for r in results), key=lambda d: d["alpha"])
    notes = least.notes + ("frozen-time linearisations along the reference; margins: the worst over the times",)
    return LoopAnalysis(case=least.case, controller=least.controller, discrete=least.discrete, period=least.period,
                        at=tuple(r.at[0] for r in results), x_op=least.x_op, u_op=least.u_op, poles=least.poles,
                        poles_z=least.poles_z, modes=least.modes, margins=margins, sensitivity_peak=ms,
                        complementary_peak=mt, stable=all(r.stable for r in results), A_cl=least.A_cl,
                        open_loops=least.open_loops, notes=notes, frozen=tuple(results))


def _build(case: Case, controller, params, spec, options):
    if isinstance(controller, str):
        entry = check_compatible(controller, case.name, spec.name)
        opts = dict(options)
        if entry.sampled:
            opts.setdefault("start_pose", tuple(float(a) for a in case.x0[0::2]))
        return make_controller(controller, params, spec, reference=case.reference, **opts)
    if options:
        raise ParameterError(f"controller option(s) {', '.join(sorted(options))} apply to a controller given by name only")
    if is_control_law(controller) or is_sampled(controller):
        return controller
    raise ParameterError(f"controller must be a name or a ControlLaw, got {type(controller).__name__}")


def analyze(case: str | Case, controller="pd", params: ArmParams | None = None, at=None,
            model: str | ModelSpec = "corrected", **controller_options) -> LoopAnalysis:
    """Closed-loop poles, modes and per-motor margins of ``controller`` on ``case`` (module docstring).

    Parameters
    ----------
    case : {"case1", "case2"} or Case
        Case 1 is analysed at its settled equilibrium; case 2 frozen at the times ``at``.
    controller : str or ControlLaw
        A name of :data:`flexarm_mj.control.REGISTRY` (built as :func:`flexarm_mj.simulate`
        builds it, with ``params`` and ``controller_options``) or a law object.
    params : ArmParams, optional
        Plant parameters (default the case's, as in :func:`flexarm_mj.simulate`).
    at : float or sequence of float, optional
        Case 2: the frozen times [s] (default :data:`CASE2_TIMES`). Case 1: the time [s] at
        which a (constant-reference) law is evaluated (default 20 s).
    model : "corrected", "printed" or ModelSpec
        The plant's equations (and the design model of a law built by name).
    **controller_options
        Options of :func:`flexarm_mj.control.make_controller` (e.g. ``gain``, ``rate``, ``delay``).

    Returns
    -------
    LoopAnalysis

    Raises
    ------
    ParameterError
        A bad input; case 3 (no operating point); a law saturated at the operating point; a
        sampled law other than the lab law (no linear model of it here); no equilibrium found.
    """
    case = get_case(case)
    spec = resolve_model(model)
    if params is None:
        params = case.default_params()
    elif not isinstance(params, ArmParams):
        raise ParameterError(f"params must be an ArmParams, got {type(params).__name__}")
    check_analysable(case)
    law = _build(case, controller, params, spec, controller_options)
    name = case.name
    # a constant reference (case 1) has one operating point; a moving one is frozen at times
    constant = not any(np.any(case.reference.angles(t, 1)) for t in (1.0, 2.7, 15.3))
    try:
        if at is not None and np.asarray(at).dtype.kind not in "iuf":     # a bool, a string, a complex
            raise TypeError
        times = tuple(float(t) for t in np.atleast_1d(np.asarray(
            at if at is not None else ((_CASE1_TIME,) if constant else CASE2_TIMES), float)))
    except (TypeError, ValueError):
        raise ParameterError(f"at must be a time or times [s], got {at!r}") from None
    if not times or not all(math.isfinite(t) and t >= 0 for t in times):
        raise ParameterError(f"at must be finite times >= 0 [s], got {at!r}")
    if is_sampled(law):
        if not isinstance(law, LabLaw):
            raise ParameterError(f"sampled law {law.name!r} ({type(law).__name__}) has no linear model here "
                                 "(the lab law's is built from its design; other sampled laws are not covered)")
        results = []
        for t in (times[:1] if constant else times):
            M, A_o, B_o, C_o, x_op, u_op, notes = _lab_loop(law, params, spec, t)
            results.append(_one(name, law, M, A_o, B_o, C_o, x_op, u_op, t, law.period, notes))
        return results[0] if constant else _worst(results)
    notes = ("continuous loop; the law's Jacobians (contract item 7) and symbolic.arm_jacobian",)
    if constant:
        t = times[0]
        xr = case.reference.value(t)
        x0, _ = dynamics.static_state(xr[0], xr[2], params, spec)
        inner, limit = _unsaturated(law)          # the equilibrium inside the limits is the inner law's
        x, z = _equilibrium(inner, params, spec, t, x0, inner.initial_state(), xr)
        _check_unsaturated(law.name, inner.current(t, x, z, xr), limit)
        A_o, B_o, C_o, u = _open_loop_continuous(law, params, spec, t, x, z, xr)
        return _one(name, law, A_o + B_o @ C_o, A_o, B_o, C_o, x, u, t, None,
                    notes + ("about the closed-loop equilibrium the simulation settles to",))
    results = []
    inner, limit = _unsaturated(law)
    track = FlatTracking("track", np.zeros((2, 8)), case.reference, params)
    for t in times:
        xr = case.reference.value(t)
        # the state and current that track the reference exactly, the deflection quasi-static
        x, u = (a[0] for a in track.full_reference(np.array([t]), track.link_torque(np.array([t]))[3] / params.ks))
        z = np.asarray(inner.initial_state(), float)
        _check_unsaturated(law.name, u, limit)
        A_o, B_o, C_o, _ = _open_loop_continuous(inner, params, spec, t, x, z, xr)
        results.append(_one(name, law, A_o + B_o @ C_o, A_o, B_o, C_o, x, u, t, None,
                            notes + ("frozen time, about the state and current that track the reference exactly "
                                     "(the deflection quasi-static)",)))
    return _worst(results)


def registered() -> tuple:
    """(name, case) of every registered controller and each case it runs with."""
    return tuple((n, c) for n, e in REGISTRY.items() for c in e.cases)
