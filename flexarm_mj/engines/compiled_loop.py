"""The sample-and-hold lab loop compiled: sensors, law, drive and (analytic plant) the hold integration
run in CasADi's own virtual machine, without Python per sample.

What is compiled, and why this way:

- **One sample is a CasADi SX function** (:func:`sample_terms`): the encoders (quantisation, the
  noise σn of this sample, the filtered difference; :func:`~flexarm_mj.hardware.sensors.measure_form`),
  the law (its one-sample formula, :class:`~flexarm_mj.control.digital.SampleForm` from
  ``law.sample_form()``; the one-sample delay included), the
  drive (:func:`~flexarm_mj.hardware.drive.hold_form`: limits, the current loop's start) and the
  per-hold end voltage. Every number that varies between runs — the arm's parameters, the gain K,
  the drive's and sensors' constants, the current loop's exact step means — is an *input*, so a new
  design or parameter draw (a Monte-Carlo) costs no new function; the structure (model, sensors
  ideal or not, delay, lag, steps per sample) is the cache key.
- **Analytic plant**: a *chunk* of ``jac_every`` samples is unrolled into one function with the
  ROS2 W-method of :func:`~flexarm_mj.engines.analytic.ros2_step` between samples, its matrix
  (I − γhJ)⁻¹ formed at the chunk's first sample (an SX ``solve``, i.e. a symbolic QR, for the
  8 × 8 system) — the Python loop's own Jacobian schedule (``jac_every``), so the two loops take the
  same steps. ``mapaccum`` chains the chunks over the run: one call from Python runs every sample
  in the VM (``mapaccum`` over single samples would refresh J every sample, a different scheme; over
  chunks it is the same one). The per-sample inputs x*(t_k), u*(t_k + h/2) (the law's plan,
  :meth:`~flexarm_mj.control.lab.LabLaw.sample_inputs`) and the noise, drawn from the seed with the
  Python loop's generator in its order, are an input matrix computed up front in numpy.
- **No C compiler**: the VM interprets the SX algorithm; generating C would need a compiler on the
  user's machine at run time, which the package does not require.
- **MuJoCo** (:mod:`.compiled_mujoco`): the same sample function, called once per sample through a
  CasADi ``FunctionBuffer`` (a plain call from Python wraps its arguments at every call, several
  times the cost of the sample itself), between ``mj_step`` calls.

``docs/speed.md`` (the lab loop compiled) has the measured costs.

Results are bit-identical per seed (the VM is deterministic). Against the Python loop
(:class:`~flexarm_mj.engines.sampled.HeldLoop`, option ``loop="python"``) they differ only in the
order of floating-point operations (and at exact rounding ties of an encoder, measure zero): a
reading one count apart at some sample is possible, so the runs agree to within about a count, not
bit for bit; ``tests/test_compiled_loop.py`` checks the figures.

What runs compiled: a sampled law whose ``sample_form()`` gives a
:class:`~flexarm_mj.control.digital.SampleForm` (the loop composes it and knows nothing else of the
law: the ``lab`` law, :class:`~flexarm_mj.control.lab.LabLaw`, gives one, and so can a user's), with a
current-mode :class:`~flexarm_mj.hardware.drive.DriveParams` drive, on the analytic plant with
``scheme="ros2"`` and on the MuJoCo plant. Other sampled laws (a paper law in a :class:`~flexarm_mj.control.digital.DigitalLoop`,
the case-3 law with its voltage source, a voltage-mode drive) run the Python loop
(:func:`compiled_unsupported` says why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from flexarm_mj.control.digital import SampleForm, Schedule
from flexarm_mj.errors import SimulationError
from flexarm_mj.model.forms import ARM_FIELDS, arm_vector
from flexarm_mj.hardware.drive import DriveParams, hold_form, lag_mean
from flexarm_mj.hardware.sensors import Sensors, measure_form
from flexarm_mj.engines.ros2 import ROS2_GAMMA, ros2_update
from flexarm_mj.engines.base import check_trajectory

__all__ = ["compiled_unsupported", "Structure", "structure", "constants", "law_terms", "sample_terms", "SampleInputs",
           "run_analytic", "run_analytic_c", "sense_terms", "outputs", "initial_acc", "LOOP_NOTE"]

#: Rows of the per-sample input matrix: x*(t_k) (8), the held feedforward (2), σn (4), first sample (1).
N_IN = 15
#: ``info["loop"]`` of a compiled run: the value of the ``loop`` option that names this path (how
#: each plant runs it — CasADi's SX virtual machine; on the analytic plant ``mapaccum`` over chunks of
#: ``jac_every`` samples — is in its ``info["solver"]``).
LOOP_NOTE = "compiled"


def compiled_unsupported(law, scheme: str = "ros2") -> str:
    """Why ``law`` has no compiled loop ("" when it has one): the law gives no
    :class:`~flexarm_mj.control.digital.SampleForm` (its ``sample_form()`` says why), or the loop's
    drive, sensors or scheme are not the compiled ones."""
    current_loop = getattr(getattr(law, "drive", None), "current_loop", "lag")
    if current_loop != "lag":
        return f"the compiled loop simulates the current loop as the first-order lag only, not drive current_loop={current_loop!r}"
    form = law_form(law)
    if isinstance(form, str):
        return form
    if type(law.drive) is not DriveParams or law.drive.mode != "current":
        return "the compiled loop runs the current-mode drive only"
    if type(law.sensors) is not Sensors:
        return f"the compiled loop reads the package's Sensors only, not {type(law.sensors).__name__}"
    if scheme != "ros2":
        return f"the compiled loop integrates with ros2 only, not {scheme!r}"
    return ""


def law_form(law):
    """``law.sample_form()`` (:class:`~flexarm_mj.control.digital.SampleForm`, or a str: why none)."""
    get = getattr(law, "sample_form", None)
    if get is None:
        return f"controller {getattr(law, 'name', law)!r} ({type(law).__name__}) is not a sampled law with a one-sample form"
    return get()


@dataclass(frozen=True)
class Structure:
    """What a compiled function is built for (its cache key): everything else is an input."""

    ideal: bool               # ideal sensors (x̂ = x)
    delay: bool               # one-sample computation delay
    lag: bool                 # current loop simulated (DriveParams.lag_mask)
    step_limit: bool          # lag with L > 0: the bridge limits the command step
    every: int                # physics steps per sample
    substeps: int = 1         # integration steps per physics step (analytic)
    form: SampleForm | None = None   # the law's one-sample formula (its numbers excluded from the key)
    #: the law's gains' exact zeros, ((name, indices), …), left out of the function's arithmetic
    #: (:func:`gain_zeros`); () keeps every entry an input (the exported C's constants)
    zeros: tuple = ()

    @property
    def nz(self) -> int:
        """The law's own state (:attr:`SampleForm.n_states`)."""
        return self.form.n_states

    @property
    def npend(self) -> int:
        """The pending command of a one-sample delay."""
        return 2 if self.delay else 0

    @property
    def n_acc(self) -> int:
        """The law's carried state: readings (4), v̂ (4), current at the hold's end (2), its di/dt (2),
        max |V| at hold ends (2), the law's state (:attr:`nz`) and the pending command (:attr:`npend`)."""
        return 14 + self.nz + self.npend

    def consts(self) -> dict[str, int]:
        """Name → length of the constants vector's parts (matrices column-major)."""
        return {"p": len(ARM_FIELDS), **dict(self.form.sizes), "q": 1, "alpha": 1, "gain": 1, "R": 1, "L": 1, "ke": 1,
                "V_max": 1, "i_max": 1, "Lw": 1, "e": 1, "wc": 1, "gh": 1, "h": 1, "lm": self.every * self.substeps}


def structure(law, every: int, substeps: int = 1, sparse: bool = False) -> Structure:
    """The :class:`Structure` of ``law``'s loop with ``every`` physics steps per sample; ``sparse``: the
    gains' exact zeros too (:func:`gain_zeros`), a function per zero pattern."""
    d = law.drive
    lag = d.lag_mask is not None
    form = law_form(law)
    if isinstance(form, str):
        raise SimulationError(form)
    return Structure(law.sensors.ideal, bool(law.delay), lag, lag and d.step_volts > 0.0, int(every), int(substeps),
                     form, gain_zeros(form) if sparse else ())


def gain_zeros(form: SampleForm) -> tuple:
    """The entries of ``form``'s gains that are exactly 0.0: ((name, (index, …)), …), indices into
    the column-major vectors of :meth:`SampleForm.vectors`.

    The lab law's integral structure has 72 % zeros in Ac (the Kalman filter's prior and the
    integrals are block-structured; the velocities have no reading), 73 % in Bc. A compiled loop
    built with them as structural zeros (:func:`law_terms`) leaves their products out of the sums,
    which keep their order: the same floating-point result as the dense product (a product of an
    exact zero and a finite number is a zero, and adding it changes no sum but the sign of an exact
    zero; only a non-finite law state, i.e. a run already diverging, could tell them apart), in
    a third of the operations (``docs/speed.md``, the Monte-Carlo's cost). The pattern is part of the cache key, so a design with another
    pattern gets its own function; the numbers stay inputs."""
    return tuple((name, tuple(int(i) for i in np.flatnonzero(v == 0.0))) for name, v in form.vectors().items())


def constants(st: Structure, law, params, step: float) -> np.ndarray:
    """The constants vector of a run (layout :meth:`Structure.consts`); ``step`` = the physics step [s]."""
    d, s, h = law.drive, law.sensors, law.period
    alpha, gain = s.velocity_filter(h)
    wc = d.wc
    hs = step / st.substeps
    lm = [lag_mean(wc, j * step + k * hs, j * step + (k + 1) * hs) if st.lag else 0.0
          for j in range(st.every) for k in range(st.substeps)]      # = Hold.over's mean, as the Python loop forms it
    form = law_form(law)
    if form != st.form:
        raise SimulationError(f"the law's sample form {form!r} is not the structure's {st.form!r}")
    gains = form.vectors()
    parts = {"p": arm_vector(params), **gains,
             "q": s.quantum, "alpha": alpha, "gain": gain, "R": d.R, "L": d.L, "ke": d.ke,
             "V_max": d.V_max, "i_max": d.i_max, "Lw": d.L * wc if st.lag else 0.0,
             "e": math.exp(-wc * h), "wc": wc, "gh": ROS2_GAMMA * hs, "h": hs, "lm": lm}
    return np.concatenate([np.atleast_1d(np.asarray(parts[k], float)) for k in st.consts()])


def sense_terms(st: Structure, x, acc, w, c, ca):
    """The encoders' readings of one sample (4) [rad] on CasADi symbols, as :func:`sample_terms` forms
    them (its x̂'s positions): what an external controller (option ``loop="c"``) reads as counts · q."""
    k = _split(c, st.consts())
    xhat, _, _ = measure_form(st.ideal, x, acc[0:4], acc[4:8], w[10:14], w[14], k["q"], k["alpha"], k["gain"], ca)
    return xhat[0::2]


def _split(v, sizes: dict):
    out, i = {}, 0
    for k, n in sizes.items():
        out[k] = v[i:i + n] if n > 1 else v[i]
        i += n
    return out


def initial_acc(st: Structure, x0) -> np.ndarray:
    """The carried state at the start (x̂'s velocities start at x0's; no hold yet: current 0)."""
    acc = np.zeros(st.n_acc)
    acc[4:8] = np.asarray(x0, float)[1::2]
    return acc


def law_terms(st: Structure, k: dict, xs, uff, xhat, z, pend, ca):
    """The law's part of one sample on CasADi symbols: (the law's command, the command applied now,
    the law's state after, the pending command after). ``k`` the constants split by name
    (:meth:`Structure.consts`); the law's :class:`~flexarm_mj.control.digital.SampleForm` gives the
    command, then the one-sample delay applies the previous sample's command. The compiled loops and the
    exported controller (:mod:`flexarm_mj.export.lab`) share it."""
    if st.zeros:
        k = dict(k)
        for name, zeros in st.zeros:
            n, zero = dict(st.form.sizes)[name], set(zeros)
            keep = [i for i in range(n) if i not in zero]
            k[name] = ca.SX(ca.Sparsity.triplet(n, 1, keep, [0] * len(keep)), k[name][keep])
    i_law, z = st.form.terms(k, xs, uff, xhat, z, ca)
    i_cmd = i_law
    if st.delay:
        i_cmd, pend = pend, i_law
    return i_law, i_cmd, z, pend


def sample_terms(st: Structure, x, acc, w, c, ca, i_cmd=None):
    """One sample on CasADi symbols: (acc after it, i0 (2), jump (2), x̂ (8), the law's i_cmd (2)).

    ``x`` (8) the true state at the sample, ``acc`` the carried state (:attr:`Structure.n_acc`),
    ``w`` this sample's inputs (:data:`N_IN`), ``c`` the constants (:func:`constants`).
    The order is :meth:`~flexarm_mj.control.digital.SampledRun.sample`'s. ``i_cmd`` (2) [A], when
    given, is the command of a controller outside the function (the exported C, option
    ``loop="c"``): it replaces the law's part (:func:`law_terms`; the law's state in ``acc`` is
    then carried unchanged), every other operation is the same.
    """
    k = _split(c, st.consts())
    nz = st.nz
    prev, vel, start, dend, vend = acc[0:4], acc[4:8], acc[8:10], acc[10:12], acc[12:14]
    z, pend = acc[14:14 + nz], acc[14 + nz:14 + nz + st.npend]
    xs, uff, noise, first = w[0:8], w[8:10], w[10:14], w[14]
    om = ca.vertcat(x[5], x[7])
    # the previous hold's end voltage (none before the first sample): R i + L di/dt + ke ω
    v = ca.fabs(k["R"] * start + k["L"] * dend + k["ke"] * om)
    vend = ca.if_else(first, vend, ca.fmax(vend, v))
    xhat, prev, vel = measure_form(st.ideal, x, prev, vel, noise, first, k["q"], k["alpha"], k["gain"], ca)
    if i_cmd is None:
        i_law, i_cmd, z, pend = law_terms(st, k, xs, uff, xhat, z, pend, ca)
    else:
        i_law = i_cmd
    i0 = hold_form(st.step_limit, i_cmd, om, start, k["R"], k["L"], k["ke"], k["V_max"], k["i_max"], k["Lw"], ca)
    if st.lag:
        jump = start - i0
        start = i0 + jump * k["e"]
        dend = jump * (-k["wc"] * k["e"])
    else:
        jump = ca.SX.zeros(2)
        start, dend = i0, ca.SX.zeros(2)
    acc = ca.vertcat(prev, vel, start, dend, vend, z, pend)
    return acc, i0, jump, xhat, i_law


@dataclass
class SampleInputs:
    """The per-sample inputs of a run (:data:`N_IN` rows per sample), produced in blocks in order:
    the law's plan and the sensors' noise from their seeded generator, drawn as the Python loop draws."""

    law: object
    k: int = 0

    def __post_init__(self):
        s = self.law.sensors
        self.rng = np.random.default_rng(s.seed)
        self.sigma = s.noise

    def next(self, n: int) -> np.ndarray:
        """The next n samples' inputs (n, N_IN) (C order: CasADi's (N_IN, n)), row k = sample self.k + k."""
        xs, uff = self.law.sample_inputs(self.k, n)
        W = np.zeros((n, N_IN))
        W[:, 0:8], W[:, 8:10] = xs, uff
        if self.sigma > 0 and not self.law.sensors.ideal:
            W[:, 10:14] = self.sigma * self.rng.standard_normal((n, 4))
        if self.k == 0:
            W[0, 14] = 1.0
        self.k += n
        return W


# -- the analytic plant ----------------------------------------------------------------------------------

def _hold(st: Structure, x, i0, jump, F, p, h, lm, Winv):
    """The arm over one hold on symbols: ``st.every`` output steps of ``st.substeps`` ROS2 steps each,
    the current i0 (+ the lag's ``jump`` scaled by ``lm`` per substep), with the iteration matrix Winv.
    Returns (x at the hold's end, the states at each output step's start)."""
    import casadi as ca

    col = []
    for b in range(st.every):
        col.append(x)
        for s in range(st.substeps):
            u = i0 + jump * lm[b * st.substeps + s] if st.lag else i0
            x = ros2_update(x, lambda y, u=u: F(y, u, p), h, lambda v, W=Winv: ca.mtimes(W, v))
    return x, col


@lru_cache(maxsize=64)
def _chunk(st: Structure, model, n: int):
    """The SX function of ``n`` samples on the analytic arm: (x ++ acc, W (N_IN, n), c) →
    (x ++ acc at the end, Y (8·every + 14, n): the states at the chunk's physics steps, x̂, i0, jump, i_cmd)."""
    import casadi as ca

    from flexarm_mj.model.symbolic import model_function

    F = model_function(model)
    xa, ua, pa = ca.SX.sym("x", 8), ca.SX.sym("u", 2), ca.SX.sym("p", len(ARM_FIELDS))
    Jf = ca.Function("J", [xa, ua, pa], [ca.jacobian(F(xa, ua, pa), xa)])
    nc = sum(st.consts().values())
    s0 = ca.SX.sym("s", 8 + st.n_acc)
    W = ca.SX.sym("W", N_IN, n)
    c = ca.SX.sym("c", nc)
    k = _split(c, st.consts())
    p, gh, h, lm = k["p"], k["gh"], k["h"], k["lm"]
    x, acc = s0[:8], s0[8:]
    Y = []
    Winv = None
    for j in range(n):
        acc, i0, jump, xhat, i_law = sample_terms(st, x, acc, W[:, j], c, ca)
        if Winv is None:        # the Python loop's apply(): (I − γhJ)⁻¹ at the chunk's first sample
            Winv = ca.solve(ca.SX.eye(8) - gh * Jf(x, i0, p), ca.SX.eye(8))
        x, col = _hold(st, x, i0, jump, F, p, h, lm, Winv)
        Y.append(ca.vertcat(*col, xhat, i0, jump, i_law))
    return ca.Function(f"lab_chunk{n}", [s0, W, c], [ca.vertcat(x, acc), ca.horzcat(*Y)])


@lru_cache(maxsize=64)
def _chained(st: Structure, model, n: int, count: int):
    """``count`` chunks of ``n`` samples chained by ``mapaccum`` (one call runs them all in the VM),
    the constants shared by every chunk; called through a ``FunctionBuffer`` on numpy memory
    (CasADi is column-major: a (rows, m) input is a C-ordered numpy array of shape (m, rows))."""
    import casadi as ca

    f = _chunk(st, model, n)
    if count == 1:
        return f
    g = f.mapaccum(f"lab_chain{n}x{count}", count)
    s0, W, c = ca.MX.sym("s", f.size1_in(0)), ca.MX.sym("W", N_IN, n * count), ca.MX.sym("c", f.size1_in(2))
    S, Y = g(s0, W, ca.repmat(c, 1, count))
    return ca.Function(f"lab_run{n}x{count}", [s0, W, c], [S[:, -1], Y])


def _evaluate(f, s: np.ndarray, W: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f(s, W, c)`` on numpy memory, no conversions: (the carried state after, Y (m, rows))."""
    buf, ev = f.buffer()
    s_out = np.empty(f.nnz_out(0))
    Y = np.empty((W.shape[0], f.size1_out(1)))
    for i, a in enumerate((s, W, c)):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(s_out))
    buf.set_res(1, memoryview(Y))
    ev()
    return s_out, Y


#: Samples per call of the chained function (:func:`run_analytic`'s ``block``): CasADi's ``mapaccum``
#: takes superlinear time to build in the chunk count (measured at load 17: 3.2 s for 2000 chunks of
#: 10 samples, 0.19 s for 500, 0.14 s for 100), while evaluating 20,000 samples costs the same in
#: calls of 100 or 2000 chunks (a Python call per block is nothing beside it). 2000 samples (2 s at
#: 1 kHz) a call: a 20 s run is 10 calls of one function, built in a fraction of a second.
BLOCK = 2000


def run_analytic(plant, law, sch: Schedule, x0, substeps: int, jac_every: int, block: int = BLOCK) -> dict:
    """Run the compiled loop on the analytic arm over the schedule ``sch``.

    Returns ``{"X": states at every physics step (n + 1, 8), "Y": per-sample outputs (ns, 8·every + 14),
    "acc": the carried state at the end}``; raises :class:`SimulationError` (the Python loop's messages)
    at the first blown-up state or non-finite command.
    """
    st = structure(law, sch.sample_every, substeps, sparse=True)
    ns = sch.n // sch.sample_every
    c = constants(st, law, plant.params, sch.step)
    s = np.concatenate([np.asarray(x0, float), initial_acc(st, x0)])
    inputs = SampleInputs(law)
    block = max(jac_every, block // jac_every * jac_every)     # blocks start on a Jacobian refresh
    Ys, Xs = [], []
    done = 0
    while done < ns:
        m = min(block, ns - done)
        W = inputs.next(m)
        full, rest = divmod(m, jac_every)
        parts, row = [], 0
        for n, count in ((jac_every, full), (rest, 1 if rest else 0)):
            if count:
                s, Y = _evaluate(_chained(st, plant.model, n, count), s, W[row:row + n * count], c)
                parts.append(Y)
                row += n * count
        Yb = np.vstack(parts) if len(parts) > 1 else parts[0]
        Ys.append(Yb)
        Xs.append(Yb[:, :8 * st.every].reshape(-1, 8))
        _check(Xs[-1], Yb, st, sch, done * sch.sample_every, plant.NAME)
        done += m
    X = np.vstack(Xs + [s[None, :8]])
    check_trajectory(np.arange(X.shape[0]) * sch.step, X, plant.NAME)
    return {"X": X, "Y": np.vstack(Ys) if len(Ys) > 1 else Ys[0], "acc": s[8:], "structure": st, "base": 8 * st.every}


@lru_cache(maxsize=64)
def _c_sample(st: Structure, model, refresh: bool):
    """One sample of :func:`_chunk` with the command an input (option ``loop="c"``):
    (x ++ acc, w (N_IN), c, i_cmd (2), W⁻¹ (64)) → (x ++ acc after, its Y column, W⁻¹ (64)). ``refresh``: W⁻¹ = (I − γhJ)⁻¹ formed here (a chunk's
    first sample), else the input carried. The operations are :func:`_chunk`'s, so the runs agree bit for bit."""
    import casadi as ca

    from flexarm_mj.model.symbolic import model_function

    F = model_function(model)
    xa, ua, pa = ca.SX.sym("x", 8), ca.SX.sym("u", 2), ca.SX.sym("p", len(ARM_FIELDS))
    Jf = ca.Function("J", [xa, ua, pa], [ca.jacobian(F(xa, ua, pa), xa)])
    s0, w = ca.SX.sym("s", 8 + st.n_acc), ca.SX.sym("w", N_IN)
    c, icmd, wi = ca.SX.sym("c", sum(st.consts().values())), ca.SX.sym("i_cmd", 2), ca.SX.sym("Winv", 64)
    k = _split(c, st.consts())
    p, gh, h, lm = k["p"], k["gh"], k["h"], k["lm"]
    x, acc = s0[:8], s0[8:]
    acc, i0, jump, xhat, i_law = sample_terms(st, x, acc, w, c, ca, i_cmd=icmd)
    Winv = ca.solve(ca.SX.eye(8) - gh * Jf(x, i0, p), ca.SX.eye(8)) if refresh else ca.reshape(wi, 8, 8)
    x, col = _hold(st, x, i0, jump, F, p, h, lm, Winv)
    return ca.Function("lab_c_sample", [s0, w, c, icmd, wi],
                       [ca.vertcat(x, acc), ca.vertcat(*col, xhat, i0, jump, i_law), ca.reshape(Winv, 64, 1)])


@lru_cache(maxsize=64)
def _sense(st: Structure):
    """(x (8), acc, w (N_IN), c) → the encoders' readings (4) [rad] (:func:`sense_terms`)."""
    import casadi as ca

    x, acc, w = ca.SX.sym("x", 8), ca.SX.sym("acc", st.n_acc), ca.SX.sym("w", N_IN)
    c = ca.SX.sym("c", sum(st.consts().values()))
    return ca.Function("lab_sense", [x, acc, w, c], [sense_terms(st, x, acc, w, c, ca)])


def _bound(f, args, results):
    """``f``'s FunctionBuffer bound to numpy arrays ``args`` and ``results`` (its evaluate callable)."""
    buf, ev = f.buffer()
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, a in enumerate(results):
        buf.set_res(i, memoryview(a))
    return buf, ev


def run_analytic_c(plant, law, sch: Schedule, x0, substeps: int, jac_every: int, controller) -> dict:
    """:func:`run_analytic` with the command of ``controller`` (``reset()``; ``step(counts (4)) → set-points
    (2) [A]``: the exported C, option ``loop="c"``) in place of the law's, one sample a Python step:
    the encoders' readings as counts, the controller, then the drive and the hold integration of
    :func:`_chunk` (the same Jacobian schedule). Same returns."""
    st = structure(law, sch.sample_every, substeps)
    ns = sch.n // sch.sample_every
    c = constants(st, law, plant.params, sch.step)
    q = law.sensors.quantum
    s = [np.concatenate([np.asarray(x0, float), initial_acc(st, x0)]), np.empty(8 + st.n_acc)]
    w, icmd, pos = np.zeros(N_IN), np.zeros(2), np.zeros(4)
    wi = [np.zeros(64), np.zeros(64)]
    Y = np.empty((ns, 8 * st.every + 14))
    y = np.empty(Y.shape[1])
    sense = [_bound(_sense(st), (s[a][:8], s[a][8:], w, c), (pos,)) for a in (0, 1)]    # (buffer, evaluate):
    step = {(r, a): _bound(_c_sample(st, plant.model, r), (s[a], w, c, icmd, wi[a]), (s[1 - a], y, wi[1 - a]))
            for r in (True, False) for a in (0, 1)}                                       # the buffers kept alive
    inputs = SampleInputs(law)
    controller.reset()
    W = inputs.next(ns)
    for j in range(ns):
        a = j % 2
        w[:] = W[j]
        sense[a][1]()
        icmd[:] = controller.step(np.rint(pos / q))
        step[(j % jac_every == 0, a)][1]()
        Y[j] = y
    X = np.vstack([Y[:, :8 * st.every].reshape(-1, 8), s[ns % 2][None, :8]])
    _check(X[:-1], Y, st, sch, 0, plant.NAME)
    check_trajectory(np.arange(X.shape[0]) * sch.step, X, plant.NAME)
    return {"X": X, "Y": Y, "acc": s[ns % 2][8:].copy(), "structure": st, "base": 8 * st.every}


def _check(X, Y, st, sch, j0, engine):
    """The Python loop's guards on one block: the first blown-up state or non-finite command, in time order."""
    bad_x = np.flatnonzero(~(np.max(np.abs(X), axis=1) <= 1e6)) if X.size else np.array([], int)
    icmd = Y[:, -2:]
    bad_i = np.flatnonzero(~np.all(np.isfinite(icmd), axis=1)) * st.every
    jx = bad_x[0] if bad_x.size else None
    ji = bad_i[0] if bad_i.size else None
    if jx is not None and (ji is None or jx <= ji):
        check_trajectory((j0 + np.arange(X.shape[0])) * sch.step, X, engine)
    if ji is not None:
        raise SimulationError(f"the controller returned a non-finite current {icmd[ji // st.every]} at "
                              f"t = {(j0 + ji) * sch.step:.6g} s")


def outputs(run: dict, law, sch: Schedule):
    """The sampled stepper's records from a compiled run: (T, X, I, V, XH) at the output steps, as the
    Python loop records them (current and voltage just after a sample at a sample, else τ after it).

    ``run``: "structure", "Y" (per-sample records, x̂ at column "base" then i0, jump, i_cmd) and
    "X" (states at every physics step) or "X_samples" (at every sample, and the end)."""
    st, Y, base = run["structure"], run["Y"], run["base"]
    d = law.drive
    e = st.every
    j = np.arange(sch.n_out) * sch.out_every
    k = np.minimum(j // e, Y.shape[0] - 1)          # the hold in force at step j (the last at j = n)
    xhat, i0, jump = Y[k, base:base + 8], Y[k, base + 8:base + 10], Y[k, base + 10:base + 12]
    Xo = run["X"][j] if "X" in run else run["X_samples"][j // e]     # MuJoCo: outputs on samples only
    om = Xo[:, [5, 7]]
    at_sample = (j % e == 0) & (j < sch.n)
    tau = np.where(at_sample, 0.0, np.where(j % e == 0, e, j % e) * sch.step)
    if st.lag:
        wc = d.wc
        ex = np.where(at_sample, 1.0, np.exp(-wc * tau))[:, None]
        I = i0 + jump * ex
        di = jump * np.where(at_sample, -wc, -wc * ex[:, 0])[:, None]
        V = d.voltage(I, om, di)
    else:
        I = i0.copy()
        V = d.voltage(I, om, 0.0)
    return j * sch.step, Xo, I, V, xhat
