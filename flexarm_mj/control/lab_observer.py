"""The ``structure="integral"`` lab law: a steady-state Kalman filter, integrals of the link errors, an
LQR on both, anti-windup at the current limit; and its design search with the loop targets as constraints.

Why this structure: the filtered-difference law (``structure="static"``) compares a lagged velocity
estimate with the plan and has no integral action, so a mismatch in ks, bs, M2, ka, bv, J or gravity
leaves the nominal feedforward's error in place, and its high gains leave under 10° of phase margin.
Here the controller estimates the deviation from the plan from the encoder readings alone, and
integrates the link encoders' error against the plan.

The design model (:func:`design_model`) is the zero-order hold at the sample period of the arm
linearised at a pose, with the drive's current loop (a first-order lag of ωc, when the drive
simulates it) inside the hold and, with a one-sample computation delay, the held command as a state:
ξ_{k+1} = A ξ_k + B ν_k, readings r_k = C ξ_k + η_k (the four encoder angles), ξ the deviation
from the plan (x − x*, current deviation, held command).

The law at sample k, with e_k = x*(t_k) − x̂_k (only its four angle entries are used, r_k = −e_k[POS])::

    m_k     = p_k + L (r_k − C p_k)              # the filtered (a-posteriori) deviation
    ν_k     = −Kx m_k − Kq q_k                    # the command's deviation from the feedforward
    ν̄_k     = clip(u*_k + ν_k, ±i_max) − u*_k      # what the drive can deliver
    p_{k+1} = A m_k + B ν̄_k                       # the estimator is fed the delivered command
    q_{k+1} = q_k + h S r_k − β Kq⁻¹ (ν̄_k − ν_k)   # link-error integrals, back-calculated at the limit

S picks the link angles θ1, θ2 of the readings: the integrals act on the link encoders' error against
the plan (the integration filters the quantisation; a filtered estimate m would carry the model
mismatch's bias into the steady state, its θ̂ − θ* driven to zero rather than the link's), and the
command sees the readings only through the filter and the integrals, never as a raw difference
with the plan. L is the steady-state (current-form) Kalman gain of the model
with process noise ρ·B Bᵀ (an input disturbance: what a parameter mismatch looks like to the
controller) and measurement noise q²/12 + (σq)² per encoder (quantisation plus the declared noise);
[Kx, Kq] is the discrete LQR of the model augmented with the integrals, Q = w·blkdiag(Q0, held
states 1e-6, Qi), R = I. In the linear form of :class:`Controller` the law is one map
(ζ = [p, q], input e (8), output ν (2)), which is what the Python loop, the compiled loops and the
loop analysis all run.

The design search (:func:`search`): over a grid of (w, ρ), the largest w — then the largest ρ at it —
whose loop meets every target of :data:`~flexarm_mj.control.targets.LAB_TARGETS` per motor (phase,
gain on each finite side, delay in samples, Ms, disk α) on the nominal model at the design pose,
at the other :data:`~flexarm_mj.control.lab.CHECK_POSES` the plan visits (the rest pose it starts
from: stable; :func:`~flexarm_mj.control.lab.visited_poses`) and at the corners of the uncertainty box
(:data:`BOX`: ±20 % on ks, bs, M2, ka, bv), and whose planned plus worst-case sensor-driven current
and voltage fit the drive's limits (the same :class:`~flexarm_mj.control.lab_search.Budget` as the
static design), and whose RMS voltage step from the encoders' quantisation and noise (white,
variance q²/12 + (σq)², through the loop and the current loop's L ωc; :func:`chatter_rms`) is
within ``chatter_rms_volts``. No feasible point: :class:`~flexarm_mj.errors.ParameterError` naming the first
target missed and the best value reached for it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from flexarm_mj.control.digital import impulse_sums
from flexarm_mj.control.lab_search import HELD_WEIGHT, Budget
from flexarm_mj.control.targets import LAB_TARGETS, LoopTargets
from flexarm_mj.errors import DesignError, ParameterError
from flexarm_mj.model import dynamics
from flexarm_mj.control.design import linearize
from flexarm_mj.names import POS

__all__ = ["BOX", "BOX_FRACTION", "INTEGRAL_WEIGHT", "BACK_CALCULATION", "W_GRID", "RHO_GRID", "Controller",
           "ObserverDesign", "HARMONICS", "harmonics_of", "internal_model", "design_model", "make_controller", "closed_loop", "loop_margins_of", "search",
           "corners"]

#: Parameters of the declared uncertainty box, and its half-width (relative).
BOX = ("ks", "bs", "M2", "ka", "bv")
BOX_FRACTION = 0.2
#: Weight of the link-error integrals relative to Q0's link-angle weight [1/s²]: (2π·5 Hz)² (a slower integral,
#: (2π·0.5 Hz)², lets the search take a larger w but leaves 5× the error of an M2 or ka mismatch on case 2).
INTEGRAL_WEIGHT = (2.0 * math.pi * 5.0) ** 2
#: Back-calculation gain β of the integrals at the current limit (per sample).
BACK_CALCULATION = 0.5
#: The design grid: LQR weights w (Q = w·Q0) and input-noise intensities ρ [A²] of the Kalman filter.
W_GRID = tuple(10.0 ** (k / 4.0) for k in range(-16, 13))
RHO_GRID = tuple(10.0 ** k for k in range(-4, 5))
#: Link-angle states of the arm's 8.
_LINKS = (0, 2)


def design_model(params, period: float, drive, delay: bool, pose=(math.pi / 3, math.pi / 2)):
    """(A (n, n), B (n, 2), C (4, n)): the ZOH model of the arm at ``pose`` (θ1, θ2) [rad] with the
    drive's current loop (when ``drive.lag_mask`` is set: the actual currents as 2 states) and the
    held command of a one-sample delay (2 states), period [s]. C reads θ1, θ2, θM1, θM2."""
    x_op, u_op = dynamics.static_state(pose[0], pose[1], params)
    A, B = linearize(params, x_op, u_op, include_gravity=True)
    if drive.mode == "current" and drive.lag_mask is not None:
        wc = drive.wc
        A = np.block([[A, B], [np.zeros((2, 8)), -wc * np.eye(2)]])
        B = np.vstack([np.zeros((8, 2)), wc * np.eye(2)])
    n = A.shape[0]
    E = expm(np.block([[A, B], [np.zeros((2, n + 2))]]) * period)
    Ad, Bd = E[:n, :n], E[:n, n:]
    if delay:
        Ad = np.block([[Ad, Bd], [np.zeros((2, n + 2))]])
        Bd = np.vstack([np.zeros((n, 2)), np.eye(2)])
    C = np.eye(Ad.shape[0])[list(POS)]
    return Ad, Bd, C


@dataclass(frozen=True)
class Controller:
    """The law as one linear map with an anti-windup input (module docstring), sample period h.

    ζ_{k+1} = Ac ζ_k + Bc e_k + Ew (ν̄_k − ν_k),   ν_k = Cc ζ_k + Dc e_k,

    e_k = x*(t_k) − x̂_k (8,) [rad, rad/s], ν (2,) [A] the command's deviation from the
    feedforward, ν̄ the deviation actually delivered (clipped at ±i_max).

    Attributes
    ----------
    Ac : ndarray, shape (nz, nz)
    Bc : ndarray, shape (nz, 8)
    Cc : ndarray, shape (2, nz)
    Dc : ndarray, shape (2, 8)
    Ew : ndarray, shape (nz, 2)
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Ew: np.ndarray

    @property
    def n_states(self) -> int:
        return self.Ac.shape[0]


def _lqr(A, B, Q):
    try:
        P = solve_discrete_are(A, B, Q, np.eye(B.shape[1]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"the lab DARE failed: {exc}") from None
    return np.linalg.solve(np.eye(B.shape[1]) + B.T @ P @ B, B.T @ P @ A)


def _kalman(A, B, C, rho, meas_var):
    """Current-form steady-state Kalman gain L (n, p) for process noise ρ B Bᵀ (+1e-12 I) and
    measurement variance ``meas_var`` per reading."""
    n, p = A.shape[0], C.shape[0]
    W = rho * B @ B.T + 1e-12 * np.eye(n)
    V = meas_var * np.eye(p)
    try:
        P = solve_discrete_are(A.T, C.T, W, V)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"the lab Kalman DARE failed: {exc}") from None
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + V)


#: How many harmonics of a periodic reference's fundamental the internal model holds: 1, 2 and 3 ω0.
#: The torques a mismatch in M2 or ka leaves on case 2 are periodic (gravity at θ1 + t + sin t, ka·θ̇,
#: M2·θ̈), most of their error in the first three harmonics (docs/lab_integral.md has the measurement).
HARMONICS = 3


def harmonics_of(reference, count: int = HARMONICS) -> tuple:
    """(ω0, 2 ω0, …, count·ω0) [rad/s] for a reference with a ``period`` (ω0 = 2π/period); () without one."""
    T = getattr(reference, "period", None)
    if T is None:
        return ()
    return tuple(2.0 * math.pi * (k + 1) / T for k in range(count))


def internal_model(harmonics, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ar (nr, nr), Br (nr, 2)): the link-error integrals and, per angular frequency ω of
    ``harmonics`` [rad/s] and per link, a resonator (c, s) rotating by ω h per sample and driven by
    h·(link error); nr = 2 + 4·len(harmonics). Their poles at z = 1 and z = e^(±jωh) put zeros of
    the error's response to any disturbance there (the internal-model principle): a constant and
    those harmonics are rejected whatever the plant, as long as the loop is stable."""
    nr = 2 + 4 * len(harmonics)
    Ar, Br = np.eye(nr), np.zeros((nr, 2))
    Br[:2] = period * np.eye(2)
    for k, om in enumerate(harmonics):
        c, s = math.cos(om * period), math.sin(om * period)
        for link in range(2):
            i = 2 + 4 * k + 2 * link
            Ar[i:i + 2, i:i + 2] = [[c, -s], [s, c]]
            Br[i, link] = period
    return Ar, Br


def make_controller(A, B, C, Q0, w: float, rho: float, meas_var: float, period: float,
                    harmonics=()) -> tuple[Controller, np.ndarray]:
    """The :class:`Controller` for weights (w, ρ) on the model (A, B, C) and the LQR gain [Kx, Kq] (2, n + nr),
    with the :func:`internal_model` of ``harmonics`` [rad/s] (none: the integrals alone)."""
    K = _lqr_gain(A, B, Q0, w, period, harmonics)
    return _assemble(A, B, C, K, _kalman(A, B, C, rho, meas_var), period, harmonics), K


def _lqr_gain(A, B, Q0, w: float, period: float, harmonics=()) -> np.ndarray:
    """The LQR gain [Kx, Kq] (2, n + nr) of the model augmented with the :func:`internal_model`, Q = w·(…)."""
    n = A.shape[0]
    S = np.eye(n)[list(_LINKS)]
    Ar, Br = internal_model(harmonics, period)
    nr = Ar.shape[0]
    Aq = np.block([[A, np.zeros((n, nr))], [Br @ S, Ar]])
    Bq = np.vstack([B, np.zeros((nr, 2))])
    Q = np.zeros((n + nr, n + nr))
    n0 = Q0.shape[0]
    Q[:n0, :n0] = w * Q0
    Q[n0:n, n0:n] = HELD_WEIGHT * np.eye(n - n0)
    Q[n:, n:] = w * INTEGRAL_WEIGHT * np.diag(Q0)[list(_LINKS)][0] * np.eye(nr)
    return _lqr(Aq, Bq, Q)


def _assemble(A, B, C, K, L, period: float, harmonics=()) -> Controller:
    """The :class:`Controller` of LQR gain K (2, n + nr) and Kalman gain L (n, 4) on the model (A, B, C)."""
    n = A.shape[0]
    Ar, Br = internal_model(harmonics, period)
    nr = Ar.shape[0]
    Kx, Kq = K[:, :n], K[:, n:]
    IL = np.eye(n) - L @ C
    # ν = −Kx (IL p + L r) − Kq q,  r = −e[POS]
    Cc = np.hstack([-Kx @ IL, -Kq])
    Dr = -Kx @ L                                  # on r (2, 4)
    Ac = np.block([[A @ IL + B @ Cc[:, :n], B @ Cc[:, n:]],
                   [np.zeros((nr, n)), Ar]])
    Br4 = np.vstack([A @ L + B @ Dr, Br @ np.eye(C.shape[0])[:2]])     # q is driven by the link readings' error
    Bc, Dc = np.zeros((n + nr, 8)), np.zeros((2, 8))
    Bc[:, list(POS)], Dc[:, list(POS)] = -Br4, -Dr
    Ew = np.vstack([B, -BACK_CALCULATION * np.linalg.pinv(Kq)])
    return Controller(Ac, Bc, Cc, Dc, Ew)


def closed_loop(A, B, C, ctl: Controller):
    """(A_o, B_o, C_o): the open sampled loop broken at the commands, ξ = [plant (n), controller (nz)];
    closed by v = w: A_o + B_o C_o. The readings are exact (quantisation left out)."""
    n, nz = A.shape[0], ctl.n_states
    P = np.eye(A.shape[0])[:8]                    # e = −(x − x*) = −P ξ
    A_o = np.block([[A, np.zeros((n, nz))], [-ctl.Bc @ P, ctl.Ac]])
    B_o = np.vstack([B, np.zeros((nz, 2))])
    C_o = np.hstack([-ctl.Dc @ P, ctl.Cc])
    return A_o, B_o, C_o


def noise_bounds(A, B, C, ctl: Controller, eps: np.ndarray, n_steps: int = 12000) -> tuple[np.ndarray, np.ndarray]:
    """ℓ1 bounds (2,) [A] of the command and of its sample-to-sample step from reading errors |η| ≤ eps (4,) [rad]."""
    A_o, B_o, C_o = closed_loop(A, B, C, ctl)
    M = A_o + B_o @ C_o
    # r = C ξ + η enters as e[POS] = −r: the controller sees −η
    D = -ctl.Dc[:, list(POS)]
    G = np.vstack([B @ D, -ctl.Bc[:, list(POS)]])
    with np.errstate(over="ignore", invalid="ignore"):
        fb, st = impulse_sums(np.abs(D), D, C_o, G, M, n_steps, (False, True))
        return fb @ eps, st @ eps


def chatter_rms(A, B, C, ctl: Controller, var: float) -> np.ndarray:
    """RMS (2,) [A] of the sample-to-sample command step Δν_k = ν_k − ν_k−1 for white reading errors of
    variance ``var`` [rad²] on the four encoders (the stationary covariance of the closed loop,
    a discrete Lyapunov equation). Times L ωc it is the RMS voltage step of the current loop."""
    from scipy.linalg import solve_discrete_lyapunov

    A_o, B_o, C_o = closed_loop(A, B, C, ctl)
    M = A_o + B_o @ C_o
    D = -ctl.Dc[:, list(POS)]
    G = np.vstack([B @ D, -ctl.Bc[:, list(POS)]])
    V = var * np.eye(G.shape[1])
    P = solve_discrete_lyapunov(M, G @ V @ G.T)
    # Δν_k = C_o (M − I) ξ_k−1 + (C_o G − D) η_k−1 + D η_k
    E = C_o @ (M - np.eye(M.shape[0]))
    F = C_o @ G - D
    cov = E @ P @ E.T + F @ V @ F.T + D @ V @ D.T
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


def loop_margins_of(A, B, C, ctl: Controller, period: float) -> dict:
    """Per-motor margins (``"motor1"``, ``"motor2"``: phase_deg, gain_db, delay_samples, ms) and
    ``"alpha"`` (disk) of the loop, or ``{"stable": False}``: :func:`fast_margins` on a grid of
    :data:`FINE_GRID` frequencies (the loop analysis, :func:`flexarm_mj.analysis.loop.analyze`,
    refines each crossover by root finding; the two agree to ~1e-5 relative on these loops)."""
    return fast_margins(A, B, C, ctl, period, FINE_GRID)


#: Frequencies of :func:`fast_margins`' grid (log-spaced from 1e-3 rad/s to the Nyquist frequency).
FAST_GRID = 400
#: The grid of :func:`loop_margins_of`.
FINE_GRID = 3000


def _refined(resp, w, vals_fn, idx, n=24):
    """Frequencies and responses refined on n points inside each grid interval [w[i], w[i+1]] of idx."""
    if not len(idx):
        return np.empty(0), np.empty(0, complex)
    ws = np.concatenate([np.geomspace(w[i], w[i + 1], n) for i in idx])
    return ws, resp(ws)


def _resolvent(A, B, z) -> np.ndarray:
    """(z I − A)⁻¹ B for every z (nz,): shape (nz, n, m)."""
    M = z[:, None, None] * np.eye(A.shape[0]) - A
    return np.linalg.solve(M, np.broadcast_to(B.astype(complex), (z.size,) + B.shape))


def _memo_at(cache: dict, w: np.ndarray, compute) -> np.ndarray:
    """``compute(w)`` (nw, ...) per frequency, the rows of the frequencies already in ``cache`` (by
    value) taken from it and the others computed in one call and kept (each row depends on its own
    frequency only: the same numbers as one call on all of w)."""
    keys = w.tolist()
    miss = [v for v in dict.fromkeys(keys) if v not in cache]
    if miss:
        cache.update(zip(miss, compute(np.array(miss))))
    return np.array([cache[v] for v in keys])


class PlantResponse:
    """The frequency response C (z I − A)⁻¹ B (4 readings × 2 commands) of one design model, kept per
    frequency grid: the search evaluates many controllers on the same models, and the plant's part of
    the loop does not depend on the controller."""

    def __init__(self, A, B, C, period: float):
        self.A, self.B, self.C, self.period = A, B, C, period
        self._grids = {}

    def at(self, w: np.ndarray) -> np.ndarray:
        """Response (nw, 4, 2) at angular frequencies w (nw,) [rad/s]."""
        return self.C @ _resolvent(self.A, self.B, np.exp(1j * w * self.period))

    def at_cached(self, w: np.ndarray) -> np.ndarray:
        """:meth:`at`, each frequency's response kept (by its value) for the next controller: the
        search refines around crossovers that fall in the same grid intervals candidate after candidate."""
        if not hasattr(self, "_at"):
            self._at = {}
        return _memo_at(self._at, w, self.at)

    def on_grid(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(w (n,), response (n, 4, 2)) on the log grid from 1e-3 rad/s to the Nyquist frequency."""
        if n not in self._grids:
            w = np.geomspace(1e-3, math.pi / self.period, n)
            self._grids[n] = (w, self.at(w))
        return self._grids[n]


def controller_response(ctl: Controller, w: np.ndarray, period: float) -> np.ndarray:
    """K(z) (nw, 2, 4) = Dc + Cc (z I − Ac)⁻¹ Bc on the readings at w [rad/s]: the controller's part of
    :func:`_return_ratios`, the same on every model of a search (computed once per controller there)."""
    pos = list(POS)
    z = np.exp(1j * w * period)
    return ctl.Dc[:, pos] + ctl.Cc @ _resolvent(ctl.Ac, ctl.Bc[:, pos], z)


def _return_ratios(P: np.ndarray, ctl: Controller, w: np.ndarray, period: float, K: np.ndarray = None) -> np.ndarray:
    """The loop's return ratio Lm (nw, 2, 2) at w [rad/s] from the plant response P (nw, 4, 2):
    Lm = K(z) P(z), K(z) = Dc + Cc (z I − Ac)⁻¹ Bc on the readings (the controller sees −r); the loop
    closes as v = w in :func:`closed_loop`, i.e. the broken-loop gain is −C_o (z I − A_o)⁻¹ B_o = Lm.
    ``K``: :func:`controller_response` at w, when already computed."""
    if K is None:
        K = controller_response(ctl, w, period)
    return K @ P


def _siso(Lm: np.ndarray, i: int) -> np.ndarray:
    """Motor i's loop gain (nw,) with the other motor's loop closed: the loop broken at command i."""
    j = 1 - i
    return Lm[:, i, i] - Lm[:, i, j] * Lm[:, j, i] / (1.0 + Lm[:, j, j])


def fast_margins(A, B, C, ctl: Controller, period: float, n_grid: int = 0, plant: PlantResponse = None,
                 responses: dict = None) -> dict:
    """:func:`loop_margins_of` evaluated on a coarse grid of :data:`FAST_GRID` frequencies refined
    around each crossover and peak (the search's evaluator, several times faster; crossovers
    interpolated inside the refined intervals, each candidate gain bound confirmed by the
    eigenvalues of A − g b k). The design's nominal margins are re-evaluated with :func:`loop_margins_of`.
    ``plant``: the model's :class:`PlantResponse`, reused across controllers (built when None);
    ``responses``: a dict kept by the caller for one controller and period, where its
    :func:`controller_response` on each grid size is kept across the models it is evaluated on."""
    A_o, B_o, C_o = closed_loop(A, B, C, ctl)
    if np.max(np.abs(np.linalg.eigvals(A_o + B_o @ C_o))) >= 1.0:
        return {"stable": False}
    plant = plant or PlantResponse(A, B, C, period)
    w0, P0 = plant.on_grid(n_grid or FAST_GRID)
    if responses is None:
        Lm0 = _return_ratios(P0, ctl, w0, period)
    else:
        if n_grid not in responses:
            responses[n_grid] = controller_response(ctl, w0, period)
        Lm0 = _return_ratios(P0, ctl, w0, period, responses[n_grid])
    out = {"stable": True}
    k_at = {} if responses is None else responses.setdefault("at", {})

    def loop_at(w):            # _return_ratios(plant.at(w), ctl, w, period), the responses kept per frequency
        return _memo_at(k_at, w, lambda v: controller_response(ctl, v, period)) @ plant.at_cached(w)

    for i in range(2):
        j = 1 - i
        Ai = A_o + np.outer(B_o[:, j], C_o[j])
        b, k = B_o[:, i], -C_o[i]

        def resp(w, i=i):
            return _siso(loop_at(w), i)

        L0 = _siso(Lm0, i)
        lg0 = np.log(np.maximum(np.abs(L0), 1e-300))
        idx_m = np.flatnonzero(np.sign(lg0[:-1]) != np.sign(lg0[1:]))
        idx_p = np.flatnonzero(np.sign(L0.imag[:-1]) != np.sign(L0.imag[1:]))
        s0 = np.abs(1.0 + L0)
        im = int(np.argmin(s0))
        idx_s = [max(im - 1, 0), min(im, w0.size - 2)]
        ws, Ls = _refined(resp, w0, None, sorted(set(idx_m) | set(idx_p) | set(idx_s)))
        w = np.concatenate([w0, ws])
        order = np.argsort(w, kind="stable")
        w, L = w[order], np.concatenate([L0, Ls])[order]
        lg = np.log(np.maximum(np.abs(L), 1e-300))
        pm, dm = math.inf, math.inf
        for n in np.flatnonzero(np.sign(lg[:-1]) != np.sign(lg[1:])):
            t = lg[n] / (lg[n] - lg[n + 1])
            wc = math.exp(math.log(w[n]) + t * (math.log(w[n + 1]) - math.log(w[n])))
            Lc = L[n] + t * (L[n + 1] - L[n])
            ph = float(np.angle(-Lc))
            pm = min(pm, math.degrees(ph))
            dm = min(dm, (ph if ph > 0 else ph + 2.0 * math.pi) / wc / period)
        imL = L.imag
        cands = [L[n].real - L[n].imag * (L[n + 1].real - L[n].real) / (L[n + 1].imag - L[n].imag)
                 for n in np.flatnonzero(np.sign(imL[:-1]) != np.sign(imL[1:]))] + [L[0].real, L[-1].real]
        gains = sorted({-1.0 / c for c in cands if c < 0.0 and np.isfinite(c)})
        bk = np.outer(b, k)

        def stable(g, Ai=Ai, bk=bk):
            return np.max(np.abs(np.linalg.eigvals(Ai - g * bk))) < 1.0

        hi = next((g for g in gains if g > 1.0 and not stable(g * 1.001)), math.inf)
        lo = next((g for g in reversed(gains) if g < 1.0 and not stable(g * 0.999)), 0.0)
        gdb = (20.0 * math.log10(lo) if lo > 1e-4 else -math.inf, 20.0 * math.log10(hi) if hi < 1e4 else math.inf)
        out[f"motor{i + 1}"] = {"phase_deg": pm, "gain_db": gdb, "delay_samples": dm,
                                "ms": float(np.max(1.0 / np.abs(1.0 + L)))}
    I2 = np.eye(2)

    def disk(Lm):
        D = np.linalg.solve(np.swapaxes(I2 + Lm, -1, -2), np.swapaxes(I2 - Lm, -1, -2))
        return np.linalg.svd(D, compute_uv=False)[:, 0]

    v0 = disk(Lm0)
    i0 = int(np.argmax(v0))
    wr = np.geomspace(w0[max(i0 - 1, 0)], w0[min(i0 + 1, w0.size - 1)], 48)
    out["alpha"] = float(2.0 / max(v0.max(), disk(loop_at(wr)).max()))
    return out


#: Target names, their unit and whether larger is better.
_TARGETS = (("phase_deg", "phase_margin_deg", "deg", True), ("gain_db", "gain_margin_db", "dB", True),
            ("delay_samples", "delay_margin_samples", "samples", True), ("ms", "ms_max", "", False))


def shortfalls(m: dict, targets: LoopTargets = LAB_TARGETS) -> list:
    """[(target name, value reached, target)] of every missed target in margins ``m`` (:func:`loop_margins_of`)."""
    if not m.get("stable", False):
        return [("stability", math.nan, math.nan)]
    out = []
    for motor in ("motor1", "motor2"):
        r = m[motor]
        for key, attr, unit, up in _TARGETS:
            tgt = getattr(targets, attr)
            if key == "gain_db":
                lo, hi = r["gain_db"]
                v = min(-lo if math.isfinite(lo) else math.inf, hi)
            else:
                v = r[key]
            if not math.isfinite(v) and v > 0:
                continue
            if (v < tgt) if up else (v > tgt):
                out.append((f"{motor} {attr}", v, tgt))
    if m["alpha"] < targets.disk_alpha:
        out.append(("disk_alpha", m["alpha"], targets.disk_alpha))
    return out


def corners(params, names=BOX, fraction=BOX_FRACTION):
    """The 2^len(names) parameter sets at the corners of the box ±fraction around ``params``."""
    return [params.replace(**{n: (1.0 + s * fraction) * getattr(params, n) for n, s in zip(names, signs)})
            for signs in itertools.product((-1.0, 1.0), repeat=len(names))]


@dataclass(frozen=True)
class ObserverDesign:
    """An integral-structure lab design.

    Attributes
    ----------
    controller : Controller
    K : ndarray, shape (2, n + 2)
        The LQR gain on [ξ, q].
    w, rho : float
        The weights found.
    loop_margins : dict
        The nominal loop margins at the design pose (:func:`loop_margins_of`).
    worst : dict
        The worst value of each target over every checked model (nominal poses and the box's corners).
    chatter : ndarray, shape (2,)
        Predicted RMS voltage step per motor from the encoders [V] (:func:`chatter_rms` × L ωc).
    feedback_bound, current_bound, voltage_bound : ndarray, shape (2,)
        As :class:`~flexarm_mj.control.lab_search.LabDesign`.
    planned_current, planned_voltage : ndarray, shape (2,)
    margin : float
    i_max, V_max : float
    limited_by : str
        Why the next larger w of the grid fails (the first miss at its largest ρ): a target name,
        "i_max", "V_max", or "w_max" (the top of the grid is feasible).
    """

    controller: Controller
    K: np.ndarray
    w: float
    rho: float
    loop_margins: dict
    worst: dict
    chatter: np.ndarray
    feedback_bound: np.ndarray
    current_bound: np.ndarray
    voltage_bound: np.ndarray
    planned_current: np.ndarray
    planned_voltage: np.ndarray
    margin: float
    i_max: float
    V_max: float
    limited_by: str
    #: Whether the predicted chatter is within the target (None: the search did not ask).
    chatter_met: bool | None = None

    def margins(self) -> dict:
        """Free fraction of each drive limit per motor: 1 − bound/limit (as ``LabDesign.margins``)."""
        return {"current": (1.0 - self.current_bound / self.i_max).tolist(),
                "voltage": (1.0 - self.voltage_bound / self.V_max).tolist()}

    def summary(self) -> dict:
        return {"structure": "integral", "w": self.w, "rho": self.rho, "limited_by": self.limited_by,
                "chatter_met": self.chatter_met,
                "margin_required": self.margin, "worst": dict(self.worst), "chatter_rms_V": self.chatter.tolist(),
                "planned_current_A": self.planned_current.tolist(), "planned_voltage_V": self.planned_voltage.tolist(),
                "feedback_bound_A": self.feedback_bound.tolist(), "current_bound_A": self.current_bound.tolist(),
                "voltage_bound_V": self.voltage_bound.tolist(), "margins": self.margins()}


def _worst_of(ms: list) -> dict:
    out = {}
    for m in ms:
        if not m.get("stable"):
            return {"stable": False}
        for motor in ("motor1", "motor2"):
            r = m[motor]
            g = min(-r["gain_db"][0], r["gain_db"][1])
            for key, v in (("phase_deg", r["phase_deg"]), ("gain_db", g), ("delay_samples", r["delay_samples"]),
                           ("ms", -r["ms"])):
                out[key] = min(out.get(key, math.inf), v)
        out["alpha"] = min(out.get("alpha", math.inf), m["alpha"])
    out["ms"] = -out["ms"]
    out["stable"] = True
    return out


def search(params, Q0, period: float, drive, delay: bool, sensors, budget: Budget, targets: LoopTargets = LAB_TARGETS,
           poses=(), box=BOX, fraction=BOX_FRACTION, w_grid=W_GRID, rho_grid=RHO_GRID,
           chatter=False, harmonics=(), stable_poses=()) -> ObserverDesign:
    """The design search of the module docstring.

    ``poses``: further (θ1, θ2) at which the nominal loop must meet the targets (the design pose is
    (π/3, π/2)); ``stable_poses``: (θ1, θ2) at which it must only be stable (spectral radius < 1: a
    pose the arm passes through at the start and does not return to); ``box``, ``fraction``: the uncertainty box whose corners must meet them.
    ``harmonics``: angular frequencies [rad/s] of the controller's :func:`internal_model` beside the
    integrals (:func:`harmonics_of` a reference).
    ``chatter``: the predicted RMS voltage step (:func:`chatter_rms`) against
    ``targets.chatter_rms_volts``: False ignores it (the design reports its value, ``chatter_rms_V``),
    True requires it, "prefer" takes the largest point meeting it and every other target, or, when no
    point of the grid does, the point the search takes with False (the chatter falls with ρ, the
    margins at poses far from the design pose with it; docs/lab_integral.md has the trade-off).
    ``chatter_met`` in the design says which.

    Raises
    ------
    ParameterError
        No (w, ρ) meets every target: names the first target missed by the best point and the value it reached.
    """
    budget.require()
    q = sensors.quantum
    meas_var = max(q * q * (1.0 / 12.0 + sensors.noise ** 2), 1e-30)
    eps = sensors.error_bound(period)[list(POS)]
    A, B, C = design_model(params, period, drive, delay)
    models = [(A, B, C)]
    models += [design_model(params, period, drive, delay, p) for p in poses]
    models += [design_model(pp, period, drive, delay) for pp in corners(params, box, fraction)]
    plants = [PlantResponse(*M, period) for M in models]
    passing = [design_model(params, period, drive, delay, p) for p in stable_poses]
    cap_i, cap_v = budget.caps
    best = None                       # (checks passed, −number of misses, first miss)
    fallback = None                   # chatter="prefer": the first point meeting every other target
    if chatter not in (False, True, "prefer"):
        raise ParameterError(f"chatter must be False, True or 'prefer', got {chatter!r}")
    limited = "w_max"
    # the LQR gain depends on w only and the Kalman gain on ρ only: each DARE solved once
    gains = {}

    def gain(kind, v):
        if (kind, v) not in gains:
            try:
                gains[kind, v] = (_lqr_gain(A, B, Q0, v, period, harmonics) if kind == "w"
                                  else _kalman(A, B, C, v, meas_var))
            except DesignError:
                gains[kind, v] = None
        return gains[kind, v]

    for w in sorted(w_grid, reverse=True):
        w_miss = None
        for rho in sorted(rho_grid, reverse=True):
            K, L = gain("w", w), gain("rho", rho)
            if K is None or L is None:
                continue
            ctl = _assemble(A, B, C, K, L, period, harmonics)
            responses = {}                 # K(z) of ctl on the grid: one for all the models
            # the drive budget first: a few times cheaper than the margins, and where the encoders'
            # noise is the limit (σ ≥ 0.5 count on case 1) most of the grid misses it
            fb, step = noise_bounds(A, B, C, ctl, eps)
            i_b, v_b = budget.bounds(fb, step if budget.step_volts else None)
            passed = 0
            miss = []
            if np.any(i_b > cap_i):
                miss = [("i_max", float(np.max(i_b)), cap_i)]
            elif np.any(v_b > cap_v):
                miss = [("V_max", float(np.max(v_b)), cap_v)]
            if not miss:
                passed = 1
                m0 = fast_margins(A, B, C, ctl, period, plant=plants[0], responses=responses)
                miss = shortfalls(m0, targets)
            if not miss and (chatter is True or (chatter == "prefer" and fallback)) and budget.step_volts:
                chat = float(np.max(budget.step_volts * chatter_rms(A, B, C, ctl, meas_var)))
                if chat > targets.chatter_rms_volts:
                    miss = [("chatter_rms_volts", chat, targets.chatter_rms_volts)]
            if not miss:
                ms = [m0]
                for M, plant in zip(models[1:], plants[1:]):
                    passed += 1
                    ms.append(fast_margins(*M, ctl, period, plant=plant, responses=responses))
                    miss = shortfalls(ms[-1], targets)
                    if miss:
                        break
            for M in passing if not miss else ():
                passed += 1
                A_o, B_o, C_o = closed_loop(*M, ctl)
                if np.max(np.abs(np.linalg.eigvals(A_o + B_o @ C_o))) >= 1.0:
                    miss = [("stability", math.nan, math.nan)]
                    break
            if not miss:       # the nominal margins once more with the refined evaluator
                passed += 1
                m0 = fast_margins(A, B, C, ctl, period, FINE_GRID, plants[0])
                miss = shortfalls(m0, targets)
            if not miss:
                chat = budget.step_volts * chatter_rms(A, B, C, ctl, meas_var)
                met = bool(np.max(chat) <= targets.chatter_rms_volts) if chatter else None
                design = ObserverDesign(ctl, K, float(w), float(rho), m0, _worst_of(ms), chat, fb, i_b, v_b,
                                        budget.planned_current, budget.planned_voltage, budget.margin, budget.i_max,
                                        budget.V_max, limited, met)
                if chatter != "prefer" or met or not budget.step_volts:
                    return design
                fallback = fallback or design
                miss = [("chatter_rms_volts", float(np.max(chat)), targets.chatter_rms_volts)]
            key = (passed, -len(miss))
            if best is None or key > best[0]:
                best = (key, miss[0], w, rho)
            w_miss = w_miss or miss[0][0]
        limited = w_miss                       # what the next smaller w must improve on
    if fallback is not None:
        return fallback
    (name, value, tgt), w, rho = best[1], best[2], best[3]
    if name == "stability":
        raise ParameterError(f"no lab design meets the loop targets on every checked model: the point that passed "
                             f"the most checks (w = {w:.3g}, rho = {rho:.3g}) is unstable on one of them")
    raise ParameterError(f"no lab design meets the loop target {name} (target {tgt:.4g}) on every checked model: "
                         f"the best value reached is {value:.4g} (w = {w:.3g}, rho = {rho:.3g}, the point that "
                         f"passed the most checks)")
