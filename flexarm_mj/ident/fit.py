"""Identification of the arm's parameters from a lab log: output error over windows with free
initial states (multiple shooting), Levenberg–Marquardt on exact sensitivities, and intervals
that stay honest when the residuals are not white.

The problem: minimise Σ_w Σ_k |y_k − θ_k(s_w, p)/q|² over the free parameters p and each window's
initial state s_w (:data:`~flexarm_mj.ident.model.FREE_STATES`), y_k the four encoder counts, θ_k
the model's angles (:mod:`flexarm_mj.ident.model`) under the logged commands. The sensor model is
quantisation as noise of variance 1/12 count² plus the noise σ: equal weights on the four
encoders, the variance estimated from the residuals.

Why Levenberg–Marquardt on the block-arrow normal equations and not CasADi + IPOPT: the windows'
states enter only their own window, so the Gauss–Newton matrix is block-arrow: each step
eliminates the 6 states of each window (a 6×6 solve per window) and solves a (free × free)
system; the sensitivities come out of the same compiled evaluation as the residuals (one call
per iteration for all windows). An NLP solver would treat the n_w·6 + n_p unknowns as one sparse
problem and needs the same derivatives: no more information, more machinery, and its
multipliers do not give the covariance.

Intervals: the classic s²(JᵀJ)⁻¹ assumes white residuals; with quantisation alone the residuals
of a still encoder are a deterministic pattern, and a model error (an engine's step) is a
correlated one: such intervals are several times too narrow (measured in ``docs/identification.md``). The covariance used is the cluster-robust sandwich over windows
(each window's score after eliminating its states, Sred⁻¹ Σ_w g_w g_wᵀ Sred⁻¹ with the
n_w/(n_w − n_p) correction), never smaller than the classic one on the diagonal; 95 % intervals use
Student's t with n_w − n_p degrees of freedom. Each standard error is then combined with the
replay's own discretisation bias (:func:`_integration_bias`: one Gauss–Newton step at twice the
substeps, ×4/3 for a second-order method) as √(σ² + b²), so that no interval is narrower than the
model's own integration error.

Adequacy (:mod:`flexarm_mj.ident.adequacy`): every fit tests its residuals against the sensor
model (size and whiteness per encoder) and its convergence; a fit that fails is returned with
``adequate = False``, every parameter marked not identifiable and its intervals invalid.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.sensors import check_noise_counts
from flexarm_mj.model.forms import ARM_FIELDS, arm_vector
from flexarm_mj.model.params import ArmParams
from flexarm_mj.ident.adequacy import adequacy
from flexarm_mj.ident.model import COULOMB_FIELDS, REPLAY_FIELDS
from flexarm_mj.ident.log import DRIVE_MODELS, LabLog, read_log
from flexarm_mj.ident.result import IdentResult, identifiability

__all__ = ["identify", "check_setup", "start_params", "delayed_commands", "DEFAULT_FREE", "DEFAULT_WINDOW", "DEFAULT_SUBSTEPS"]

#: Parameters freed by default: those a lab knows only to 10–30 % (kt, L1, L2, M1 from data sheets).
DEFAULT_FREE = ("ks", "bs", "ka", "bv", "M2")
#: Window length [s]: long enough that 6 free states per window cost little information, short
#: enough that the open-loop replay of an inverted pendulum (time constant √(L1/g) ≈ 0.29 s) stays
#: near the record.
DEFAULT_WINDOW = 0.5
#: ROS2 steps per sample of the replay (its discretisation error: ``docs/identification.md``).
DEFAULT_SUBSTEPS = 2
_POS = [0, 2, 4, 6]
#: Largest step of one iteration in any log p (a factor e^0.5 ≈ 1.65).
MAX_LOG_STEP = 0.5
#: The coarse passes before the fit on all windows: (window length [s], windows used at most),
#: each run only when shorter than the final window.
COARSE_PASSES = ((0.05, 40), (0.15, 20))
#: Relative standard deviation beyond which a direction is not moved in a coarse pass.
COARSE_DROP_SD = 0.05
#: Step (in standard errors of the coarse pass) at which it hands over to all windows.
COARSE_TOL = 0.1


def _is_int(v) -> bool:
    """An integer, a NumPy one included (not a bool)."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v) -> bool:
    """A real number, a NumPy scalar included (not a bool)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _check_free(free) -> tuple:
    if isinstance(free, str):
        free = tuple(s.strip() for s in free.split(",") if s.strip())
    if not isinstance(free, (tuple, list)) or not all(isinstance(k, str) for k in free):
        raise ParameterError(f"identify: free must be parameter names (a comma-separated string or a list of "
                             f"strings), got {free!r}")
    free = tuple(free)
    if not free:
        raise ParameterError("identify: free must name at least one parameter")
    for k in free:
        if k not in REPLAY_FIELDS:
            raise ParameterError(f"identify: unknown parameter {k!r} in free; known: {', '.join(REPLAY_FIELDS)}")
        if k == "g":
            raise ParameterError("identify: g is not a property of the arm; it cannot be freed")
    if len(set(free)) != len(free):
        raise ParameterError(f"identify: a parameter appears twice in free {free}")
    return free


def _velocity(y: np.ndarray, rate: float) -> np.ndarray:
    """Rates (N, 4) [rad/s] of measured angles y (N, 4): a local quadratic fit over 41 samples."""
    from scipy.signal import savgol_filter

    n = y.shape[0]
    w = min(41, n if n % 2 else n - 1)
    if w < 5:
        return np.gradient(y, 1.0 / rate, axis=0)
    return savgol_filter(y, w, 2, deriv=1, delta=1.0 / rate, axis=0)


class _Problem:
    """Windows of one log (every ``stride``-th of the whole windows), their data and the compiled replay."""

    def __init__(self, log: LabLog, free: tuple, M: int, substeps: int, stride: int = 1, delay: int = 0, pi=None):
        from flexarm_mj.ident.model import COMPILE_ABOVE, applied_currents, initial_state_map, window_function    # CasADi: when fitting

        self.log, self.free, self.substeps, self.pi = log, free, substeps, pi
        self.q = log.quantum
        nw_all = log.t.size // M
        starts = np.arange(0, nw_all, stride) * M
        self.M, self.nw = M, starts.size
        rows = (starts[:, None] + np.arange(M)[None, :]).reshape(-1)          # samples used, window by window
        self.y = log.counts[rows].astype(float)                               # (nw·M, 4) counts
        ang_all = log.counts.astype(float) * self.q
        vel = _velocity(ang_all, log.rate)[rows]
        nx = 8 if pi is None else 12
        self.xm = np.zeros((rows.size, nx))
        self.xm[:, 0:8:2], self.xm[:, 1:8:2] = ang_all[rows], vel
        if pi is not None:                       # the PI drive's δ = 0, η = k θ̇M (initial_state_map)
            self.xm[:, 9], self.xm[:, 11] = pi[2] * vel[:, 2], pi[2] * vel[:, 3]
        self.nx = nx
        U = applied_currents(delayed_commands(log.i_cmd, delay), log.rate, log.current_loop_hz, substeps)[rows]
        self.U_flat = U.reshape(rows.size, 2 * substeps)
        self.period = 1.0 / log.rate
        self.F = window_function(free, substeps, self.period, M, self.nw, compiled=log.t.size > COMPILE_ABOVE, pi=pi)
        self.E = initial_state_map(pi)
        self.nd = 6 + len(free)
        # the steps of each window start at all its samples but the last
        k = np.arange(rows.size).reshape(self.nw, M)
        self.step_rows = k[:, :-1].reshape(-1)
        self.idx = [REPLAY_FIELDS.index(f) for f in free]

    def initial_states(self) -> np.ndarray:
        """Starting guesses s_w (nw, 6) from the measured angles and their smoothed rates."""
        x = self.xm[:: self.M]
        return x[:, [0, 1, 2, 3, 4, 6]].copy()

    def evaluate(self, s: np.ndarray, pvec: np.ndarray):
        """Residuals r (nw, M, 4) [counts] and Jacobians (nw, M·4, 6), (nw, M·4, n_p) per window."""
        from flexarm_mj.ident.model import call, w_inverses

        nw, M, nd, nx = self.nw, self.M, self.nd, self.nx
        x0 = s @ self.E.T                                        # (nw, nx)
        S0 = np.zeros((nx, nd))
        S0[:, :6] = self.E
        S0 = np.repeat(S0.reshape(-1, order="F")[:, None], nw, axis=1)
        xs = self.xm[self.step_rows]
        us = self.U_flat[self.step_rows]
        Wi = w_inverses(xs, us[:, :2], pvec, self.period / self.substeps, self.pi)
        W = Wi.transpose(0, 2, 1)                                 # column-major per sample
        X = np.empty((nw, M - 1, nx))
        S = np.empty((nw, M - 1, nd, nx))                        # [w, k, column, state]
        call(self.F, [x0, S0.T, us, W, pvec], [X, S])
        theta = np.empty((nw, M, 4))
        theta[:, 0] = x0[:, _POS]
        theta[:, 1:] = X[:, :, _POS]
        if not np.all(np.isfinite(theta)):
            return None
        r = self.y.reshape(nw, M, 4) - theta / self.q
        Jfull = np.zeros((nw, M, 4, nd))
        Jfull[:, 0, :, :6] = self.E[_POS][None]
        Jfull[:, 1:] = S[:, :, :, _POS].transpose(0, 1, 3, 2)
        Jfull /= self.q
        Jfull = Jfull.reshape(nw, M * 4, nd)
        return r, Jfull[:, :, :6], Jfull[:, :, 6:]


#: Drive models of the replay.
DRIVES = DRIVE_MODELS


def drive_model(drive: str, log: LabLog):
    """None (the lag drive) or the PI drive's (a, b, k) (:func:`~flexarm_mj.ident.model.pi_drive`) for ``log``."""
    if drive not in DRIVES:
        raise ParameterError(f"identify: drive must be one of {', '.join(DRIVES)}, got {drive!r}")
    if drive == "lag":
        return None
    if log.current_loop_hz <= 0:
        raise ParameterError("identify: drive 'pi' needs the log's current_loop_hz > 0 (the PI loop's bandwidth)")
    from flexarm_mj.hardware.drive import DriveParams
    from flexarm_mj.ident.model import pi_drive

    d = DriveParams()
    return pi_drive(d.R, d.L, d.ke, log.current_loop_hz)


def delayed_commands(i_cmd: np.ndarray, delay: int) -> np.ndarray:
    """The commands (N, 2) [A] the drive receives when the one logged at t_k reaches it at t_k+delay.

    Before the first logged command the drive is at rest (0 A): a log starts from rest.
    """
    c = np.asarray(i_cmd, float)
    if delay <= 0:
        return c
    out = np.zeros_like(c)
    out[delay:] = c[:-delay]
    return out


def _normal(r, Jx, Jp, prel):
    """Block-arrow normal equations with the parameter columns in relative units (× p)."""
    Jp = Jp * prel[None, None, :]
    rr = r.reshape(r.shape[0], -1)
    A = np.einsum("wki,wkj->wij", Jx, Jx)
    B = np.einsum("wki,wkj->wij", Jx, Jp)
    C = np.einsum("wki,wkj->ij", Jp, Jp)
    gx = np.einsum("wki,wk->wi", Jx, rr)
    gp = np.einsum("wki,wk->wi", Jp, rr)
    return A, B, C, gx, gp


def _reduced(A, B, C):
    """The Schur complement C − Σ_w Bᵀ A⁻¹ B: the information on the parameters after the windows' states."""
    return C - np.einsum("wji,wjk->ik", B, np.linalg.solve(A, B))


def _solve(A, B, C, gx, gp, lam, s2=None, drop_sd=None):
    """LM step (δs (nw, 6), δp_rel (n_p,)) with Marquardt damping λ·diag.

    With ``drop_sd``: the parameter step is restricted to the eigen-directions of the reduced
    information along which the relative standard deviation (residual variance ``s2``) is at most
    ``drop_sd``; a direction the data do not pin is not moved (a linearised step far from the
    minimum is noise along it).
    """
    dA = np.einsum("wii->wi", A)
    Al = A + lam * np.einsum("wi,ij->wij", dA + 1e-30, np.eye(A.shape[1]))
    Cl = C + lam * np.diag(np.diag(C) + 1e-30)
    AiB = np.linalg.solve(Al, B)
    Aig = np.linalg.solve(Al, gx[..., None])[..., 0]
    Sred = Cl - np.einsum("wji,wjk->ik", B, AiB)
    gred = gp.sum(0) - np.einsum("wji,wj->i", B, Aig)
    if drop_sd is None:            # least squares: a parameter set with an exact null direction stays solvable
        dp = np.linalg.lstsq(Sred, gred, rcond=1e-13)[0]
    else:
        lam_e, V = np.linalg.eigh(0.5 * (Sred + Sred.T))
        keep = lam_e > s2 / drop_sd ** 2
        dp = V[:, keep] @ ((V[:, keep].T @ gred) / lam_e[keep])
    ds = Aig - np.einsum("wij,j->wi", AiB, dp)
    return ds, dp


def start_params(log: LabLog, params0: ArmParams | None, free=()) -> tuple:
    """(params0, note, warning): the known arm and starting point, and what to tell the user.

    Without ``params0``: the log header's ``known_params`` over its case's nominal arm (else over
    Table 1); ``note`` says which. With ``params0``: kept, and ``warning`` is one line naming the
    fixed (not free) parameters on which it contradicts the header's ``known_params`` ("" if none).
    """
    from flexarm_mj.model.cases import get_case

    free = _check_free(free) if free else ()
    known = log.known_params or {}
    if params0 is None:
        base, what = ArmParams(), "Table 1"
        if log.case:
            try:
                base, what = get_case(log.case).default_params(), f"{log.case}'s nominal arm"
            except ParameterError:
                pass
        if known:
            try:
                return (base.replace(**known),
                        f"no --params: starting from the log header's known parameters (over {what})", "")
            except ParameterError as exc:
                raise ParameterError(f"identify: the log header's known_params are not a valid arm: {exc}") from None
        return base, f"no --params and no known parameters in the log header: starting from {what}", ""
    bad = [k for k, v in known.items() if k not in free and k != "g"
           and not math.isclose(getattr(params0, k), v, rel_tol=1e-9, abs_tol=0.0)]
    warning = ("warning: --params contradicts the log header's known parameters on fixed "
               + ", ".join(f"{k} ({getattr(params0, k):.6g} against {known[k]:.6g})" for k in bad)) if bad else ""
    return params0, "", warning


def _coulomb(coulomb, params0: ArmParams) -> tuple:
    """(fc1, fc2) [N m] of the replay: ``coulomb`` when given, else ``params0``'s."""
    if coulomb is None:
        return (params0.fc1, params0.fc2)
    try:
        c = tuple(float(v) for v in coulomb)
    except (TypeError, ValueError):
        raise ParameterError(f"identify: coulomb must be two numbers (fc1, fc2) [N m], got {coulomb!r}") from None
    if len(c) != 2 or not all(math.isfinite(v) and v >= 0 for v in c):
        raise ParameterError(f"identify: coulomb must be two finite numbers >= 0 (fc1, fc2) [N m], got {coulomb!r}")
    return c


def replay_vector(params0: ArmParams, coulomb=None) -> np.ndarray:
    """The replay's parameters (13,): the arm's vector (:data:`REPLAY_FIELDS`), its Coulomb friction
    fc1, fc2 [N m] replaced by ``coulomb`` when given."""
    c = _coulomb(coulomb, params0)
    return arm_vector(params0.replace(**dict(zip(COULOMB_FIELDS, c)))).astype(float)


def check_setup(log, free=DEFAULT_FREE, params0: ArmParams | None = None, *, window: float = DEFAULT_WINDOW,
                substeps: int = DEFAULT_SUBSTEPS, delay: int | None = None, noise: float | None = None,
                coulomb=None, drive: str | None = None):
    """Validate the inputs of :func:`identify` without fitting; returns (log, free, params0, samples per window).

    Raises :class:`ParameterError` for every case :func:`identify` refuses (so that a command line
    can refuse before it writes anything).
    """
    free = _check_free(free)
    if not isinstance(log, (LabLog, str, os.PathLike)):
        raise ParameterError(f"identify: log must be a LabLog or a log file path, got {type(log).__name__}")
    if not isinstance(log, LabLog):
        log = read_log(log)
    if params0 is None:
        params0 = start_params(log, None)[0]
    if not isinstance(params0, ArmParams):
        raise ParameterError(f"identify: params0 must be an ArmParams, got {type(params0).__name__}")
    if not _is_int(substeps) or substeps < 1:
        raise ParameterError(f"identify: substeps must be an integer >= 1, got {substeps!r}")
    if not _is_real(window) or not math.isfinite(window) or window <= 0:
        raise ParameterError(f"identify: window must be a finite number > 0 [s], got {window!r}")
    substeps, window = int(substeps), float(window)
    start = dict(zip(REPLAY_FIELDS, replay_vector(params0, coulomb)))
    zero = [k for k in free if start[k] == 0.0]
    if zero:
        raise ParameterError(f"identify: free parameter(s) {', '.join(zero)} start at 0 in params0 (or coulomb); give a starting "
                             "value of the expected size (the fit steps in log p: a parameter at 0 cannot move)")
    if delay is not None and (not _is_int(delay) or delay < 0):
        raise ParameterError(f"identify: delay must be an integer >= 0 [samples], got {delay!r}")
    if noise is not None and (not _is_real(noise) or not math.isfinite(noise) or noise < 0):
        raise ParameterError(f"identify: noise must be a finite number >= 0 [counts], got {noise!r}")
    if noise is not None:
        check_noise_counts("identify: noise", float(noise), log.counts_per_rev)
    drive_model(log.drive if drive is None else drive, log)
    if delay is not None and log.delay_samples and delay != log.delay_samples:
        raise ParameterError(f"identify: delay = {delay} samples contradicts the log's delay_samples = "
                             f"{log.delay_samples}")
    M = int(round(window * log.rate))
    if M < 10:
        raise ParameterError(f"identify: window = {window:g} s holds {M} samples at {log.rate:g} Hz; give >= 10")
    nw = log.t.size // M
    npf = len(free)
    if nw < npf + 2:
        raise ParameterError(f"identify: {nw} whole windows of {window:g} s in the {log.duration:g} s log "
                             f"{log.path or '(in memory)'!r}; the robust "
                             f"intervals of {npf} parameters need at least {npf + 2}: a longer log or shorter windows")
    return log, free, params0, M


def identify(log, free=DEFAULT_FREE, params0: ArmParams | None = None, *, window: float = DEFAULT_WINDOW,
             substeps: int = DEFAULT_SUBSTEPS, max_iter: int = 40, tol: float = 1e-3, delay: int | None = None,
             noise: float | None = None, coulomb=None, drive: str | None = None,
             progress=None) -> IdentResult:
    """Identify the free parameters of the arm from a lab log.

    Parameters
    ----------
    log : LabLog or str or PathLike
        The log (:func:`~flexarm_mj.ident.log.read_log` reads a path).
    free : sequence of str or str
        Parameters to identify (names of :class:`ArmParams`, or "ks,bs,..."); the others are held
        at ``params0`` (a lab knows kt, L1, L2, M1 from data sheets and drawings).
    params0 : ArmParams, optional
        Known parameters and the starting point of the free ones (default: the log header's
        ``known_params`` over its case's nominal arm, else Table 1: :func:`start_params`).
    window : float
        Length of each window [s] (default :data:`DEFAULT_WINDOW`); the log is cut into whole
        windows, each starting from its own free state.
    substeps : int
        ROS2 steps per sample of the replay (default :data:`DEFAULT_SUBSTEPS`).
    max_iter : int
        Levenberg–Marquardt iterations at most.
    tol : float
        Convergence: the undamped Gauss–Newton step of every parameter below ``tol`` times its
        standard error.
    delay : int, optional
        Computation delay [samples]: the command logged at t_k reaches the drive at t_k+delay
        (default the log's ``delay_samples``; another value than a declared one is refused).
    noise : float, optional
        Encoder noise σ [counts] of the adequacy test (default the log's ``noise_counts``; neither:
        estimated from the residuals, :mod:`~flexarm_mj.ident.adequacy`).
    coulomb : (float, float), optional
        Coulomb friction (fc1, fc2) [N m] on the link joints in the replay
        (:func:`~flexarm_mj.ident.model.replay_function`): known values, or the start of freed
        ``fc1``/``fc2``, in place of ``params0``'s (default: ``params0``'s ``fc1``, ``fc2``, 0 unless a
        ``--params`` file gives them; a freed one needs a start > 0). The estimate is in ``params``
        (ArmParams fields), ``values`` and ``coulomb`` of the result.
    drive : {"lag", "pi"}, optional
        The drive model of the replay (default the log's ``drive``): ``lag``, the first-order
        current loop of ``current_loop_hz``; ``pi``, a PI current loop of that bandwidth with the
        motor's back-EMF (Kp = L·ωc, Ki = R·ωc, no feedforward; R, L, ke of
        :class:`~flexarm_mj.hardware.drive.DriveParams`): :func:`~flexarm_mj.ident.model.pi_drive`.

    Returns
    -------
    IdentResult
        Estimates, intervals, correlation, identifiability with reasons, residuals, the adequacy
        test (``adequate``; when False nothing is identifiable and the intervals are invalid).

    Raises
    ------
    ParameterError
        A bad log (see :func:`read_log`), an unknown free parameter, a log shorter than a window,
        fewer windows than needed for the robust covariance (n_p + 2).

    ``progress`` (optional): called with one line of text at each pass and each accepted step
    (the command line's progress lines on stderr).
    """
    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    if not _is_int(max_iter) or max_iter < 1:
        raise ParameterError(f"identify: max_iter must be an integer >= 1, got {max_iter!r}")
    if not _is_real(tol) or not math.isfinite(tol) or tol <= 0:
        raise ParameterError(f"identify: tol must be a finite number > 0, got {tol!r}")
    max_iter, tol = int(max_iter), float(tol)
    log, free, params0, M = check_setup(log, free, params0, window=window, substeps=substeps, delay=delay, noise=noise,
                                        coulomb=coulomb, drive=drive)
    substeps, window = int(substeps), float(window)
    delay = log.delay_samples if delay is None else int(delay)
    noise = log.noise_counts if noise is None else float(noise)
    drive = log.drive if drive is None else drive
    pi = drive_model(drive, log)
    npf = len(free)
    p = replay_vector(params0, coulomb)
    it = 0
    history = []
    # continuation: short windows first (the replay of a far-off arm stays near the record over a
    # few tens of ms, so Gauss–Newton is nearly linear there), each pass on a subset of the log
    for w_s, n_win in COARSE_PASSES:
        Mc = int(round(w_s * log.rate))
        if Mc >= M or Mc < 10:
            continue
        stride = max(1, (log.t.size // Mc) // n_win)
        coarse = _Problem(log, free, Mc, substeps, stride, delay, pi)
        say(f"coarse pass: {coarse.nw} windows of {1e3 * Mc / log.rate:g} ms")
        p, _, _, _, n, _, h = _levenberg_marquardt(coarse, p, coarse.initial_states(), max_iter, COARSE_TOL,
                                                   COARSE_DROP_SD, say)
        it += n
        history += h
    prob = _Problem(log, free, M, substeps, 1, delay, pi)
    say(f"full pass: {prob.nw} windows of {1e3 * M / log.rate:g} ms")
    p, s, ev, cost, n, converged, h = _levenberg_marquardt(prob, p, prob.initial_states(), max_iter, tol, None, say)
    say("covariance and identifiability")
    it += n
    history += h
    r, Jx, Jp = ev
    out = _covariance(r, Jx, Jp, p[prob.idx], npf, prob)
    bias = _integration_bias(log, free, M, substeps, delay, p, s, pi)
    sd_rel = np.sqrt(out["stderr_rel"] ** 2 + bias ** 2)
    est = _to_params(p)
    rms = np.sqrt(np.mean(r.reshape(-1, 4) ** 2, axis=0))
    adq = adequacy(r.reshape(-1, 4), M, noise, converged)
    ident = identifiability(free, p[prob.idx], sd_rel, out["t95"], out["fisher_rel"])
    if not adq.ok:
        why = "the model does not explain the log: " + "; ".join(adq.failures)
        ident = ({k: False for k in free}, {k: why for k in free})
    return IdentResult(params=est, params0=params0, free=free, values=dict(zip(free, p[prob.idx].tolist())),
                       stderr={k: float(v) for k, v in zip(free, sd_rel * p[prob.idx])},
                       stderr_classic={k: float(v) for k, v in zip(free, out["stderr_cls"] * p[prob.idx])},
                       t95=out["t95"], correlation=out["correlation"], identifiable=ident[0], reasons=ident[1],
                       residual_rms_counts=rms, noise_variance_counts2=out["s2"], windows=prob.nw,
                       window_s=prob.M / log.rate, iterations=it, converged=converged, cost=cost,
                       cost_history=history, log_path=log.path, log_source=log.source, duration_s=log.duration,
                       counts_per_rev=log.counts_per_rev, rate=log.rate, substeps=substeps,
                       wall_s=time.perf_counter() - t0, window_states=s, fisher_rel=out["fisher_rel"],
                       trace={"t": log.t[:prob.nw * M], "counts": prob.y, "residual": r.reshape(-1, 4), "M": M},
                       adequacy=adq, integration_bias={k: float(v) for k, v in zip(free, bias * p[prob.idx])},
                       delay_samples=delay, drive=drive, coulomb={k: getattr(est, k) for k in COULOMB_FIELDS},
                       coulomb_start=dict(zip(COULOMB_FIELDS, _coulomb(coulomb, params0))))


def _integration_bias(log, free, M, substeps, delay, p, s, pi=None) -> np.ndarray:
    """The replay's discretisation bias of the estimates, relative (n_p,).

    One undamped Gauss–Newton step of the same fit replayed at 2·``substeps`` from the estimate
    (p, s) moves the parameters by δ ≈ e(h) − e(h/2) = ¾ e(h) for ROS2's second order: the bias of
    the estimate at ``substeps`` is e(h) ≈ (4/3) δ. Not finite (a replay that fails): infinite.
    """
    fine = _Problem(log, free, M, 2 * substeps, 1, delay, pi)
    ev = fine.evaluate(s, p)
    if ev is None:
        return np.full(len(free), math.inf)
    A, B, C, gx, gp = _normal(*ev, p[fine.idx])
    _, dp = _solve(A, B, C, gx, gp, 0.0)
    return np.abs(dp) * 4.0 / 3.0


def _levenberg_marquardt(prob, p, s, max_iter, tol, drop_sd=None, say=None):
    """Levenberg–Marquardt from (p, s); returns (p, s, evaluation, cost, iterations, converged, costs).

    The parameters are stepped in log p (positive by construction; the Jacobian columns × p),
    each step at most :data:`MAX_LOG_STEP` in any parameter (a factor e^0.5): a weak parameter
    nearly collinear with a strong one (bv with ka) cannot be thrown to 0 by one linearised step
    taken far from the minimum. ``drop_sd`` (the coarse passes): directions the windows do not pin to
    that relative standard deviation are not moved (:func:`_solve`).
    """
    ev = prob.evaluate(s, p)
    if ev is None:
        raise ParameterError(f"identify: the replay of the log {prob.log.path or '(in memory)'!r} from params0 is not "
                             "finite (a far-off start, or a reading out of line with its neighbours?)")
    cost = float(np.sum(ev[0] ** 2))
    lam, it, converged, history = 1e-6, 0, False, [cost]
    while it < max_iter:
        r, Jx, Jp = ev
        A, B, C, gx, gp = _normal(r, Jx, Jp, p[prob.idx])
        # converged when the undamped Gauss–Newton step is far below the parameters' own standard
        # errors (classic, relative units): what is left to gain is nothing the intervals can see
        dof = max(r.size - prob.nw * 6 - len(prob.idx), 1)
        sd = np.sqrt(np.maximum(np.diag(np.linalg.pinv(_reduced(A, B, C), hermitian=True)), 1e-300) * cost / dof)
        if float(np.max(np.abs(_solve(A, B, C, gx, gp, 0.0, cost / dof, drop_sd)[1]) / sd)) < tol:
            converged = True
            break
        it += 1
        while True:
            ds, dp = _solve(A, B, C, gx, gp, lam, cost / dof, drop_sd)
            big = float(np.max(np.abs(dp)))
            if big > MAX_LOG_STEP:          # a trust region in log p: the direction kept, the length cut
                ds, dp = ds * (MAX_LOG_STEP / big), dp * (MAX_LOG_STEP / big)
            p_new = p.copy()
            p_new[prob.idx] = p[prob.idx] * np.exp(dp)
            try:
                _to_params(p_new)
                ev_new = prob.evaluate(s + ds, p_new)
            except ParameterError:          # outside the plausible range of a parameter
                ev_new = None
            c_new = float(np.sum(ev_new[0] ** 2)) if ev_new is not None else math.inf
            if c_new <= cost or lam > 1e12:
                break
            lam *= 10.0
        if c_new > cost:            # no step lowers the cost although Gauss–Newton still moves: stuck
            break
        p, s, ev, cost = p_new, s + ds, ev_new, c_new
        history.append(cost)
        if say is not None:
            say(f"  step {it}: cost {cost:.4g}")
        lam = max(lam / 10.0, 1e-12)
    return p, s, ev, cost, it, converged, history


def _to_params(p: np.ndarray) -> ArmParams:
    return ArmParams(**{k: float(v) for k, v in zip(ARM_FIELDS, p[:len(ARM_FIELDS)])})


def _covariance(r, Jx, Jp, prel, npf, prob) -> dict:
    """Classic and cluster-robust covariance of the relative parameters (module docstring)."""
    A, B, C, gx, gp = _normal(r, Jx, Jp, prel)
    n_res = r.size
    n_par = prob.nw * 6 + npf
    s2 = float(np.sum(r ** 2)) / max(n_res - n_par, 1)
    AiB = np.linalg.solve(A, B)
    Aig = np.linalg.solve(A, gx[..., None])[..., 0]
    Sred = C - np.einsum("wji,wjk->ik", B, AiB)                   # information (relative units) / s²
    g = gp - np.einsum("wji,wj->wi", B, Aig)                      # per-window score after its states
    Sinv = np.linalg.pinv(Sred, rcond=1e-14, hermitian=True)
    cls = s2 * Sinv
    nw = prob.nw
    meat = np.einsum("wi,wj->ij", g, g) * nw / (nw - npf)
    rob = Sinv @ meat @ Sinv
    d_cls, d_rob = np.sqrt(np.maximum(np.diag(cls), 0)), np.sqrt(np.maximum(np.diag(rob), 0))
    scale = np.where(d_rob > 0, np.maximum(1.0, d_cls / np.where(d_rob > 0, d_rob, 1.0)), 1.0)
    cov = rob * np.outer(scale, scale)
    sd = np.sqrt(np.maximum(np.diag(cov), 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    from scipy.stats import t as student

    return {"s2": s2, "stderr_rel": sd, "stderr_cls": d_cls, "correlation": corr,
            "t95": float(student.ppf(0.975, nw - npf)), "fisher_rel": Sred / s2}
