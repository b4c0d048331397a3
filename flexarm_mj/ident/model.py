"""The model a lab log is fitted to: the analytic arm replayed under the logged commands, with
exact sensitivities, over windows that each start from a free state.

One sample of the replay is ``substeps`` ROS2 steps (the analytic engine's L-stable W-method,
:func:`flexarm_mj.engines.analytic.ros2_step`; its W from the Jacobian at the measured state of each
sample, an input of the map: ROS2 is second order for any W) of
:func:`flexarm_mj.model.symbolic.model_function` under the current the drive delivers: the command held
over the sample (zero-order hold) reached through the drive's first-order current loop, applied as
its exact mean over each step (:func:`applied_currents`), as the engines apply it. The
sensitivities of the four encoder angles to the window's initial state and to the free
parameters are propagated with the state (forward sensitivities of the discrete map, built by
CasADi's automatic differentiation), so the Gauss–Newton Jacobian is exact for the discretised
model, not a finite difference.

Why a fixed-step discrete map and not CVODES: the map and its derivatives are one CasADi
expression graph evaluated for all windows in one call (``Function.map``), compiled to C once,
with no per-window solver set-up; its discretisation error is far below the intervals at 2
substeps per 1 ms sample (measured in ``docs/identification.md``). CVODES with forward
sensitivities was not tried.

Why the rotor rates are not free: a rotor rate that differs from its link's relaxes at
bs/J = 2.55e6 1/s and moves the rotor angle by Δω·J/bs (4e-7 s × Δω): invisible to the
encoders. Each window's free state is θ1, θ̇1, θ2, θ̇2, θM1, θM2 with θ̇Mi = θ̇i at its start.
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from flexarm_mj.engines.ros2 import ROS2_GAMMA, ros2_update
from flexarm_mj.model.dynamics import CORRECTED
from flexarm_mj.model.forms import ARM_FIELDS
from flexarm_mj.hardware.drive import lag_mean, pi_coefficients, pi_rates
from flexarm_mj.model.symbolic import model_function

__all__ = ["FREE_STATES", "pi_drive", "augmented", "COULOMB_FIELDS", "REPLAY_FIELDS", "replay_function", "window_function", "sample_function", "jacobian_function", "w_inverses", "call", "COMPILE_ABOVE", "applied_currents", "initial_state_map", "GAMMA"]

#: ROS2's γ = 1 + 1/√2 (L-stable).
GAMMA = ROS2_GAMMA
#: Names of a window's free initial state.
FREE_STATES = ("θ1", "θ̇1", "θ2", "θ̇2", "θM1", "θM2")


#: Coulomb friction of the link joints 1, 2 [N m]: the ArmParams fields of
#: :func:`flexarm_mj.model.arm_terms.coulomb_terms` (the replay is the engines' model, friction included).
COULOMB_FIELDS = ("fc1", "fc2")
#: The replay's parameter vector: the arm's (:data:`~flexarm_mj.model.forms.ARM_FIELDS`, Coulomb friction included).
REPLAY_FIELDS = ARM_FIELDS


def replay_function() -> ca.Function:
    """CasADi ``f(x (8), u (2), p (13)) → ẋ (8)``: the analytic arm, its link joints' Coulomb friction
    included (:func:`flexarm_mj.model.symbolic.model_function` of the corrected model; the friction
    −fc·tanh(θ̇/ω_ε) and ω_ε = :data:`~flexarm_mj.model.arm_terms.COULOMB_OMEGA_EPS` are
    :mod:`flexarm_mj.model.arm_terms`')."""
    return model_function(CORRECTED)


def pi_drive(R: float, L: float, ke: float, current_loop_hz: float) -> tuple:
    """(a, b, k) of the PI current loop's response to back-EMF (Kp = L·ωc, Ki = R·ωc, no feedforward),
    ωc = 2π·``current_loop_hz``: :func:`~flexarm_mj.hardware.drive.pi_coefficients`, the simulated
    lab arm's formula (``DriveParams(current_loop="pi")``).

    The loop gives i = ωc/(s + ωc)·c + δ with δ = −ke·s/((Ls + R)(s + ωc))·θ̇M: the first-order lag of
    the command (:func:`applied_currents`) plus the states δ and η = δ' + k θ̇M of
    :func:`~flexarm_mj.hardware.drive.pi_rates`.
    """
    if not current_loop_hz > 0:
        raise ValueError("pi_drive needs a current-loop bandwidth > 0")
    return pi_coefficients(R, L, ke, 2.0 * math.pi * current_loop_hz)


def _state_size(pi) -> int:
    return 8 if pi is None else 12


def augmented(f, pi):
    """The right-hand side ``(x, u, p) → ẋ`` of the replay: the arm (8 states), or with the PI drive's
    back-EMF response δ, η per motor (12: x, δ1, η1, δ2, η2; :func:`pi_drive`), δ added to the current."""
    if pi is None:
        return f
    def rhs(x, u, p):
        d = ca.vertcat(x[8], x[10])
        xd = f(x[:8], u + d, p)
        extra = []
        for i, w in ((8, x[5]), (10, x[7])):
            extra += list(pi_rates(x[i], x[i + 1], w, pi))
        return ca.vertcat(xd, *extra)
    return rhs


def initial_state_map(pi=None) -> np.ndarray:
    """E (n, 6): the full initial state x0 = E s of a window's free state s (θ̇Mi = θ̇i).

    With the PI drive (n = 12): δ = 0 and η = k θ̇Mi at the start (δ' = 0; δ relaxes in L/R = 2 ms).
    """
    E = np.zeros((_state_size(pi), 6))
    for j, rows in enumerate(((0,), (1, 5), (2,), (3, 7), (4,), (6,))):
        for r in rows:
            E[r, j] = 1.0
    if pi is not None:
        E[9, 1] = pi[2]
        E[11, 3] = pi[2]
    return E


def applied_currents(i_cmd: np.ndarray, rate: float, current_loop_hz: float, substeps: int) -> np.ndarray:
    """The mean current over each step (N, substeps, 2) [A] of the commands i_cmd (N, 2) [A].

    Over sample k the drive's current is i(τ) = c_k + (a_k − c_k) e^{−ωc τ} from a_0 = 0 (a drive
    starts at rest), a_k+1 = c_k + (a_k − c_k) e^{−ωc/rate}; step j of the sample applies its mean
    over [j h, (j+1) h], h = 1/(rate·substeps) (:func:`~flexarm_mj.hardware.drive.lag_mean`).
    ``current_loop_hz`` = 0: the command itself.
    """
    c = np.asarray(i_cmd, float)
    n = c.shape[0]
    if current_loop_hz <= 0:
        return np.repeat(c[:, None, :], substeps, axis=1)
    wc = 2.0 * math.pi * current_loop_hz
    period = 1.0 / rate
    E = math.exp(-wc * period)
    a = np.empty_like(c)
    a[0] = 0.0
    for k in range(n - 1):              # a recursion of two floats per sample (E ≈ 3.5e-6: it forgets at once)
        a[k + 1] = c[k] + (a[k] - c[k]) * E
    h = period / substeps
    means = np.array([lag_mean(wc, j * h, (j + 1) * h) for j in range(substeps)])
    return c[:, None, :] + (a - c)[:, None, :] * means[None, :, None]


#: CasADi options of the per-sample map: compiled to C (once per process and structure; the cost and
#: the gain are in ``docs/identification.md``). Without a C compiler CasADi's virtual machine is used
#: (:func:`_step_function`), and for logs shorter than :data:`COMPILE_ABOVE`.


#: Samples of a log above which the per-sample map is compiled: below it the compilation costs more
#: than it saves over a fit's evaluations (``docs/identification.md``).
COMPILE_ABOVE = 5000


@lru_cache(maxsize=16)
def jacobian_function(pi=None) -> ca.Function:
    """CasADi ``fx(x (n), u (2), p (13)) → ∂f/∂x (n, n)`` of the replay's model (by AD; n = 8, or 12 with the PI drive)."""
    f = augmented(replay_function(), pi)
    n = _state_size(pi)
    x, u, p = ca.SX.sym("x", n), ca.SX.sym("u", 2), ca.SX.sym("p", len(REPLAY_FIELDS))
    return ca.Function("fx", [x, u, p], [ca.densify(ca.jacobian(f(x, u, p), x))])


@lru_cache(maxsize=16)
def _jacobian_map(n: int, pi=None) -> ca.Function:
    return jacobian_function(pi).map("ident_fx", "serial", n, [2], [])


def call(F: ca.Function, inputs, outputs) -> None:
    """Evaluate ``F`` copy-free: ``inputs``/``outputs`` are numpy arrays whose C order is CasADi's
    column-major order of each argument (a CasADi (r, c) argument is a numpy (c, r) array);
    converting CasADi's outputs to numpy instead costs more than the evaluation here."""
    keep = [np.ascontiguousarray(a, dtype=float) for a in inputs]
    buf, trigger = F.buffer()
    for i, a in enumerate(keep):
        buf.set_arg(i, memoryview(a.reshape(-1)))
    for i, a in enumerate(outputs):
        buf.set_res(i, memoryview(a.reshape(-1)))
    trigger()


def w_inverses(x: np.ndarray, u: np.ndarray, params_vec: np.ndarray, h: float, pi=None) -> np.ndarray:
    """(I − γ h J)⁻¹ (K, n, n) at the states x (K, n) and currents u (K, 2) (the W of ROS2)."""
    n, nx = x.shape
    J = np.empty((n, nx, nx))                 # column-major per sample: J[k].T is ∂f/∂x
    call(_jacobian_map(n, pi), [x, u, params_vec], [J])
    return np.linalg.inv(np.eye(nx)[None] - GAMMA * h * J.transpose(0, 2, 1))


@lru_cache(maxsize=16)
def sample_function(free: tuple, substeps: int, period: float, compiled: bool = True, pi=None) -> ca.Function:
    """The compiled map of one sample with its sensitivities (cached per free set, substeps and period).

    ``(x (8), S (8·nd), u (2·substeps), W (64), p (13)) → (x⁺, S⁺)``, nd = 6 + len(free): S is the
    sensitivity of x to [free state, free parameters] (column-major 8 × nd); ``W`` is the ROS2
    matrix (I − γhJ)⁻¹ (column-major): any J keeps ROS2 second order (a W-method), so W is an input,
    computed from the measured states, and is not differentiated. ``compiled``: compiled to C
    (:func:`_compile`), else CasADi's virtual machine. ``pi``: the PI drive's (a, b, k)
    (:func:`pi_drive`): 12 states (x, δ1, η1, δ2, η2) instead of 8, W (144).
    """
    f = augmented(replay_function(), pi)
    nx = _state_size(pi)
    npf = len(free)
    nd = 6 + npf
    idx = [REPLAY_FIELDS.index(k) for k in free]
    x = ca.SX.sym("x", nx)
    S = ca.SX.sym("S", nx, nd)
    u = ca.SX.sym("u", 2 * substeps)
    Wv = ca.SX.sym("W", nx * nx)
    p = ca.SX.sym("p", len(REPLAY_FIELDS))
    Wi = ca.reshape(Wv, nx, nx)
    h = period / substeps
    xs = x
    for j in range(substeps):
        uj = u[2 * j:2 * j + 2]
        xs = ros2_update(xs, lambda y, u=uj: f(y, u, p), h, lambda v: ca.mtimes(Wi, v))
    Jx = ca.jacobian(xs, x)
    Sn = ca.mtimes(Jx, S)
    if npf:
        Jp = ca.jacobian(xs, p)[:, idx]
        Sn[:, 6:] = Sn[:, 6:] + Jp
    return _step_function([x, ca.reshape(S, -1, 1), u, Wv, p], [ca.densify(xs), ca.densify(ca.reshape(Sn, -1, 1))],
                          compiled)


def window_function(free: tuple, substeps: int, period: float, n_samples: int, n_windows: int,
                    compiled: bool = True, pi=None) -> ca.Function:
    """CasADi function of ``n_windows`` windows of ``n_samples`` samples, mapped in one call.

    Inputs (per window, columns side by side): ``x0`` (8), ``S0`` (8·nd): the sensitivity of x0,
    ``U`` (2·substeps × (n_samples − 1)) the applied currents [A] of each step, ``W``
    (64 × (n_samples − 1)) the ROS2 matrices of each sample; shared by all windows: ``p`` (13) the
    arm and its Coulomb friction (:data:`REPLAY_FIELDS`). Outputs: ``X`` (8 × (n_samples − 1)) the states
    after each sample and ``S`` (8·nd × (n_samples − 1)) their sensitivities
    (:func:`sample_function`, compiled once; the maps around it cost milliseconds).
    """
    step = sample_function(free, substeps, period, compiled, pi)
    nx = _state_size(pi)
    nd = 6 + len(free)
    n = n_samples - 1
    acc = step.mapaccum("ident_acc", n, [0, 1], [0, 1])
    X0, S0 = ca.MX.sym("x0", nx), ca.MX.sym("S0", nx * nd)
    U, W, P = ca.MX.sym("U", 2 * substeps, n), ca.MX.sym("W", nx * nx, n), ca.MX.sym("p", len(REPLAY_FIELDS))
    Xo, So = acc(X0, S0, U, W, ca.repmat(P, 1, n))
    win = ca.Function("ident_window", [X0, S0, U, W, P], [ca.densify(Xo), ca.densify(So)])
    return win.map("ident_windows", "thread", n_windows, [4], [])


@lru_cache(maxsize=1)
def _jit_dir() -> str:
    """This process's folder for the generated C, its object and library: ``flexarm_ident_jit_<uid>/
    <pid>-*`` in the system's temporary folder, removed at exit (an ``atexit`` hook, which the
    command lines run before their ``os._exit``), so no compile cache is kept; the folders of
    processes that died without their hook (SIGKILL) are removed by the next one (~600 kB each)."""
    import atexit
    import os
    import shutil
    import tempfile

    root = os.path.join(tempfile.gettempdir(), f"flexarm_ident_jit_{os.getuid() if hasattr(os, 'getuid') else 0}")
    os.makedirs(root, mode=0o700, exist_ok=True)
    for name in os.listdir(root):            # left by a process that is gone
        pid = name.split("-", 1)[0]
        if "-" in name and pid.isdigit() and not os.path.exists(f"/proc/{pid}"):
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)
    d = tempfile.mkdtemp(prefix=f"{os.getpid()}-", dir=root)
    atexit.register(shutil.rmtree, d, True)
    return d


#: The C compiler and its flags for the per-sample map (the flags CasADi's shell JIT used).
CC, CFLAGS = "cc", ("-O1", "-fPIC")


def _compile(f: ca.Function) -> ca.Function | None:
    """``f`` compiled to C in :func:`_jit_dir` and loaded (``ca.external``), or None without a C compiler.

    Why not CasADi's own JIT: it runs the compiler through ``system()``, which ignores SIGINT in
    the caller while the compiler runs (a Ctrl-C to the process is lost) and turns a compiler
    killed by a signal into an error that read as "no compiler" (a silent fallback). Here the
    compiler is a child of Python's ``subprocess``: a signal interrupts the command as anywhere
    else, and a compiler that died of a signal re-raises it (never a fallback).
    """
    import os
    import shutil
    import signal
    import subprocess

    from flexarm_mj.errors import signal_exception

    if shutil.which(CC) is None:
        return None
    d = _jit_dir()
    name = f"{f.name()}_{len(os.listdir(d))}"
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(f)
    gen.generate(d + os.sep)
    lib = os.path.join(d, f"{name}.so")
    proc = subprocess.run([CC, *CFLAGS, "-shared", os.path.join(d, f"{name}.c"), "-o", lib],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if proc.returncode < 0 and -proc.returncode in (signal.SIGINT, signal.SIGTERM):
        raise signal_exception(-proc.returncode)
    if proc.returncode != 0:
        return None
    return ca.external(f.name(), lib)


def _step_function(inputs, outputs, compiled: bool) -> ca.Function:
    f = ca.Function("ident_sample", inputs, outputs)
    if not compiled:
        return f
    return _compile(f) or f       # no C compiler: CasADi's virtual machine (same numbers, slower)
