"""The exported C as a controller of the package's MuJoCo arm (software in the loop), through ``ctypes``.

:class:`CLab` compiles an export folder with the strict line (:data:`~flexarm_mj.export.cc.CFLAGS`)
and calls ``flexarm_lab_step`` once per sample. :func:`replay` feeds it a lab log's counts;
:func:`run_mujoco` closes the loop on the MuJoCo arm the compiled loop uses
(:class:`~flexarm_mj.engines.compiled_mujoco.CompiledMujocoLoop`'s arm, drive, constants and noise):
per sample the encoders read the true state (:func:`~flexarm_mj.hardware.sensors.measure_form`, the
same noise draws), the C turns the counts into set-points, the drive applies its limits at the true
motor speed (:func:`~flexarm_mj.hardware.drive.hold_form`) and its current loop over the hold, and
``mj_step`` advances the arm. Where no limit binds, every operation is the compiled loop's, so the
run is the built-in law's run bit for bit (``tests/test_export.py``).
"""

from __future__ import annotations

import ctypes
import tempfile
from collections import OrderedDict
from pathlib import Path

import numpy as np

from flexarm_mj.export.cc import compile_shared
from flexarm_mj.errors import ParameterError

__all__ = ["CLab", "c_controller", "CACHE_SIZE", "replay", "run_mujoco", "run_mujoco_native", "check_export"]

_I32 = ctypes.POINTER(ctypes.c_int32)
_F64 = ctypes.POINTER(ctypes.c_double)


def _load(sources, extra=()) -> ctypes.CDLL:
    """Compile ``sources`` (name → text; the first is compiled, the others are its headers) with the strict
    line and load the library. The folder of the sources and the shared object exists only for the
    compile: it is removed as soon as the library is loaded (the loaded code stays mapped), on every
    exit path of this function, so a run leaves no file behind however it ends later."""
    with tempfile.TemporaryDirectory(prefix="flexarm_lab_", ignore_cleanup_errors=True) as tmp:
        for name, text in sources.items():
            (Path(tmp) / name).write_text(text, encoding="utf-8")
        path = compile_shared([Path(tmp) / next(iter(sources))], Path(tmp) / "libflexarm_lab.so", extra)
        return ctypes.CDLL(str(path))


class CLab:
    """The compiled export in ``folder`` (``flexarm_lab.c``), one controller, reset at construction.

    ``lib`` is the loaded library (``extra``: additional compiler flags; :func:`_load`: no file is kept);
    ``library`` a library already loaded (then ``folder`` is not read). Each object has its own
    controller memory, so several can run the same library at once."""

    def __init__(self, folder=None, extra=(), library=None):
        if library is None:
            src = Path(folder) / "flexarm_lab.c"
            if not src.is_file():
                raise ParameterError(f"{src}: no exported controller there (python -m flexarm_mj export ... --out DIR)")
            library = _load({"flexarm_lab.c": src.read_text(encoding="utf-8"),
                             "flexarm_lab.h": (Path(folder) / "flexarm_lab.h").read_text(encoding="utf-8")}, extra)
        lib = self.lib = library
        lib.flexarm_lab_size.restype = ctypes.c_size_t
        lib.flexarm_lab_size.argtypes = []
        lib.flexarm_lab_reset.argtypes = [ctypes.c_void_p]
        lib.flexarm_lab_reset.restype = None
        lib.flexarm_lab_step.argtypes = [ctypes.c_void_p, _I32, _F64]
        lib.flexarm_lab_step.restype = None
        self.size = int(lib.flexarm_lab_size())
        self.mem = (ctypes.c_double * ((self.size + 7) // 8))()     # aligned for double
        self.counts = np.zeros(4, np.int32)
        self.cmd = np.zeros(2)
        self._pc, self._pi = self.counts.ctypes.data_as(_I32), self.cmd.ctypes.data_as(_F64)
        self.reset()

    def reset(self) -> None:
        self.lib.flexarm_lab_reset(self.mem)

    def step(self, counts) -> np.ndarray:
        """One sample: ``counts`` (4,) integers → the set-points (2,) [A] (a view, overwritten by the next call)."""
        self.counts[:] = counts
        self.lib.flexarm_lab_step(self.mem, self._pc, self._pi)
        return self.cmd


#: Libraries of :func:`c_controller` loaded in this process, by the hash of their source (at most
#: :data:`CACHE_SIZE`; nothing is cached on disk).
_LIBRARIES: "OrderedDict[str, ctypes.CDLL]" = OrderedDict()
CACHE_SIZE = 16


def c_controller(law, x0, n_samples: int) -> CLab:
    """The lab law ``law`` exported (:func:`~flexarm_mj.export.lab.counts_sample` from x0 (8,),
    :func:`~flexarm_mj.export.package.c_source` with a plan of ``n_samples`` rows: the files
    ``python -m flexarm_mj export`` writes), compiled with the system compiler and loaded: a fresh
    controller (option ``loop="c"`` of the sampled runs).

    The library is compiled once per process for each distinct source (a Monte-Carlo's runs of one
    design share it; :data:`CACHE_SIZE` kept, least recently used dropped) in a temporary folder
    removed right after loading (:func:`_load`). Raises :class:`ParameterError` when the law cannot
    be exported or there is no C compiler."""
    import hashlib

    from flexarm_mj.export.cc import CFLAGS, find_cc
    from flexarm_mj.export.lab import counts_sample
    from flexarm_mj.export.package import HEADER, c_source

    if find_cc() is None:
        raise ParameterError("loop='c' needs a C compiler (cc, gcc or clang) on PATH to build the exported controller")
    sample = counts_sample(law, x0)
    src = c_source(sample, max(1, int(n_samples)))
    key = hashlib.sha256("\0".join([src, HEADER, find_cc(), *CFLAGS]).encode()).hexdigest()
    lib = _LIBRARIES.pop(key, None)
    if lib is None:
        lib = _load({"flexarm_lab.c": src, "flexarm_lab.h": HEADER})
    _LIBRARIES[key] = lib
    while len(_LIBRARIES) > CACHE_SIZE:
        _LIBRARIES.popitem(last=False)
    return CLab(library=lib)


def replay(clab: CLab, counts: np.ndarray) -> np.ndarray:
    """The set-points (N, 2) [A] of ``clab`` fed the counts (N, 4) of a log from its reset."""
    counts = np.ascontiguousarray(counts, np.int32)
    if counts.ndim != 2 or counts.shape[1] != 4:
        raise ParameterError(f"replay needs counts of shape (N, 4), got {counts.shape}")
    clab.reset()
    out = np.empty((counts.shape[0], 2))
    step, mem, cmd = clab.lib.flexarm_lab_step, clab.mem, out.ctypes.data
    for k in range(counts.shape[0]):
        step(mem, counts[k].ctypes.data_as(_I32), ctypes.cast(cmd + 16 * k, _F64))
    return out


def _plant_functions(st, S):
    """The plant's side of a sample as SX functions: (qpos, qvel, noise) → (x (8), readings (4)) and
    (x, set-point, current at the sample, c) → (ctrl target i0, activation to start from, current at the
    next sample): the compiled loop's forms, with the law replaced by the set-point."""
    import casadi as ca

    from flexarm_mj.hardware.drive import hold_form
    from flexarm_mj.hardware.sensors import measure_form

    qp, qv, nz = ca.SX.sym("qpos", 4), ca.SX.sym("qvel", 4), ca.SX.sym("noise", 4)
    x = ca.mtimes(ca.DM(S), ca.vertcat(qp, qv))
    q = ca.SX.sym("q")
    _, pos, _ = measure_form(False, x, ca.SX.zeros(4), ca.SX.zeros(4), nz, ca.SX(1.0), q, 0.0, 0.0, ca)
    read = ca.Function("encoders", [qp, qv, nz, q], [x, pos])
    xs, iset, start = ca.SX.sym("x", 8), ca.SX.sym("iset", 2), ca.SX.sym("start", 2)
    names = ("R", "L", "ke", "V_max", "i_max", "Lw", "e", "lm0")
    k = {n: ca.SX.sym(n) for n in names}
    om = ca.vertcat(xs[5], xs[7])
    i0 = hold_form(st.step_limit, iset, om, start, k["R"], k["L"], k["ke"], k["V_max"], k["i_max"], k["Lw"], ca)
    jump = start - i0
    nxt = i0 + jump * k["e"]
    drive = ca.Function("drive", [xs, iset, start, ca.vertcat(*[k[n] for n in names])], [i0, i0 + jump * k["lm0"], nxt])
    return read, drive


def _mujoco_setup(law, params, x0, dt, integrator):
    """The MuJoCo arm and the compiled loop's set-up both SIL runs share: (period h [s], physics steps
    per sample, current loop simulated, the arm, the loop (it configures the arm; its constants and noise), its structure, the
    drive's constants R, L, ke, V_max, i_max, Lw, e and the first step's mean factor)."""
    from flexarm_mj.engines.compiled_mujoco import CompiledMujocoLoop
    from flexarm_mj.engines.mujoco import default_dt
    from flexarm_mj.engines.mujoco_arm import MujocoArm, prepare_arm

    h = law.period
    dt = default_dt(h) if dt is None else dt
    every = int(round(h / dt))
    d = law.drive
    lag = d.lag_mask is not None
    arm = prepare_arm(params, MujocoArm(params, current_loop=d.bandwidth) if lag else None)
    loop = CompiledMujocoLoop(arm, law, dt, every, x0, integrator)
    st, c = loop.st, loop.c
    cons = dict(zip(st.consts(), np.cumsum([0] + list(st.consts().values()))))
    kv = np.array([c[cons[n]] for n in ("R", "L", "ke", "V_max", "i_max", "Lw", "e")] + [c[cons["lm"]]])
    return h, every, lag, arm, loop, st, kv


def run_mujoco(clab: CLab, law, params, x0, duration: float, dt: float | None = None,
               integrator: str = "implicitfast") -> dict:
    """The C controller ``clab`` closing the loop on the MuJoCo arm for ``duration`` [s] (module docstring).

    ``law`` is the lab law the C was exported from (its drive, sensors and noise seed are the
    plant's here); ``params`` the plant's parameters. Returns ``{"t": sample times (ns + 1,),
    "x": states at them (ns + 1, 8), "i_set": the C's set-points (ns, 2), "i0": the drive's targets
    (ns, 2)}``.
    """
    import mujoco


    h, every, lag, arm, loop, st, kv = _mujoco_setup(law, params, x0, dt, integrator)
    if not loop.filtered and lag:
        raise ParameterError("run_mujoco needs the arm with the drive's current loop as actuator dynamics")
    read, drive = _plant_functions(st, np.asarray(arm.S, float))
    q = law.sensors.quantum
    ns = int(round(duration / h))
    W = loop.inputs.next(ns)                      # the noise columns, drawn as the compiled loop draws them
    m, dd = arm.model, arm.data
    X, ISET, I0 = np.empty((ns + 1, 8)), np.empty((ns, 2)), np.empty((ns, 2))
    start = np.zeros(2)
    clab.reset()
    for k in range(ns):
        x, pos = read(dd.qpos, dd.qvel, W[k, 10:14], q)
        X[k] = np.asarray(x).ravel()
        counts = np.rint(np.asarray(pos).ravel() / q)
        iset = clab.step(counts)
        ISET[k] = iset
        if lag:
            i0, act, nxt = drive(X[k], iset, start, kv)
            dd.ctrl[:] = np.asarray(i0).ravel()
            dd.act[:] = np.asarray(act).ravel()
            start = np.asarray(nxt).ravel()
        else:
            i0, _, _ = drive(X[k], iset, start, kv)
            dd.ctrl[:] = np.asarray(i0).ravel()
        I0[k] = dd.ctrl
        mujoco.mj_step(m, dd, every)
    X[ns] = arm.x()
    return {"t": np.arange(ns + 1) * h, "x": X, "i_set": ISET, "i0": I0}


_CALLBACK = r"""
#include <stdint.h>
#include "flexarm_lab.c"

%(read)s
%(drive)s
/* the harness's run state (the harness may hold globals; the exported controller holds none) */
static struct {
    const double *qpos, *qvel, *noise, *kv;
    double *ctrl, *act, *X, *iset, *i0;
    double q, start[2];
    long ns, every, j, k;
    int lag;
    double mem[256];                 /* 2 kB: the controller's memory (flexarm_lab_size() bytes, checked) */
} g;

int flexarm_sil_init(const double *qpos, const double *qvel, double *ctrl, double *act, const double *noise,
                     long ns, long every, double q, const double *kv, int lag, double *X, double *iset, double *i0)
{
    if (flexarm_lab_size() > sizeof g.mem) return 1;
    g.qpos = qpos; g.qvel = qvel; g.ctrl = ctrl; g.act = act; g.noise = noise; g.ns = ns; g.every = every;
    g.q = q; g.kv = kv; g.lag = lag; g.X = X; g.iset = iset; g.i0 = i0;
    g.start[0] = g.start[1] = 0.0; g.j = 0; g.k = 0;
    flexarm_lab_reset((flexarm_lab *)(void *)g.mem);
    return 0;
}

/* MuJoCo's control callback (mjfGeneric): a sample at every `every`-th physics step */
void flexarm_sil_control(const void *m, void *d)
{
    double pos[4], nxt[2], act[2];
    int32_t counts[4];
    int i;
    (void)m; (void)d;
    if (g.j++ %% g.every != 0 || g.k >= g.ns) return;
    flexarm_sil_read(g.qpos, g.qvel, g.noise + 4 * g.k, &g.q, g.X + 8 * g.k, pos);
    for (i = 0; i < 4; ++i)
        counts[i] = (int32_t)floor(pos[i] / g.q + 0.5);
    flexarm_lab_step((flexarm_lab *)(void *)g.mem, counts, g.iset + 2 * g.k);
    flexarm_sil_drive(g.X + 8 * g.k, g.iset + 2 * g.k, g.start, g.kv, g.i0 + 2 * g.k, act, nxt);
    for (i = 0; i < 2; ++i) {
        g.ctrl[i] = g.i0[2 * g.k + i];
        if (g.lag) { g.act[i] = act[i]; g.start[i] = nxt[i]; }
    }
    ++g.k;
}

long flexarm_sil_samples(void) { return g.k; }
"""


def run_mujoco_native(folder, law, params, x0, duration: float, dt: float | None = None,
                      integrator: str = "implicitfast") -> dict:
    """:func:`run_mujoco` with the whole loop in C: the export in ``folder`` compiled with the plant's side
    of a sample (the same SX forms, printed) into MuJoCo's control callback (``mjcb_control``, a ctypes
    function pointer, which the bindings install as the native pointer: declared with argument types
    a Python-side call could not convert MjModel/MjData to, it is still called by ``mj_step``), and the run one
    ``mj_step(m, d, nstep)`` call with no Python per sample. Same returns, plus "wall_s" of that call."""
    import time

    import mujoco

    from flexarm_mj.export.cprint import print_function

    src = Path(folder) / "flexarm_lab.c"
    if not src.is_file():
        raise ParameterError(f"{src}: no exported controller there (python -m flexarm_mj export ... --out DIR)")
    h, every, lag, arm, loop, st, kv = _mujoco_setup(law, params, x0, dt, integrator)
    read, drive = _plant_functions(st, np.asarray(arm.S, float))
    tmp = tempfile.TemporaryDirectory(prefix="flexarm_sil_")
    cb = Path(tmp.name) / "sil.c"
    cb.write_text(_CALLBACK % {"read": print_function(read, "flexarm_sil_read"),
                               "drive": print_function(drive, "flexarm_sil_drive")})
    lib = ctypes.CDLL(str(compile_shared([cb], Path(tmp.name) / "libsil.so", extra=("-I", str(Path(folder).resolve())))))
    ns = int(round(duration / h))
    noise = np.ascontiguousarray(loop.inputs.next(ns)[:, 10:14])
    m, dd = arm.model, arm.data
    X, ISET, I0 = np.zeros((ns + 1, 8)), np.zeros((ns, 2)), np.zeros((ns, 2))
    act = dd.act if lag else np.zeros(2)
    ptr = [a.ctypes.data_as(_F64) for a in (dd.qpos, dd.qvel, dd.ctrl, act, noise)]
    lib.flexarm_sil_init.restype = ctypes.c_int
    lib.flexarm_sil_samples.restype = ctypes.c_long
    if lib.flexarm_sil_init(*ptr, ctypes.c_long(ns), ctypes.c_long(every), ctypes.c_double(law.sensors.quantum),
                            kv.ctypes.data_as(_F64), ctypes.c_int(int(lag)),
                            *[a.ctypes.data_as(_F64) for a in (X, ISET, I0)]):
        raise ParameterError("the controller needs more memory than the harness holds")
    fn = ctypes.cast(lib.flexarm_sil_control, ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p))
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(fn)
    try:
        t0 = time.perf_counter()
        mujoco.mj_step(m, dd, ns * every)
        wall = time.perf_counter() - t0
    finally:
        mujoco.set_mjcb_control(previous)
    if lib.flexarm_sil_samples() != ns:
        raise ParameterError(f"the control callback took {lib.flexarm_sil_samples()} samples, not {ns}")
    X[ns] = arm.x()
    return {"t": np.arange(ns + 1) * h, "x": X, "i_set": ISET, "i0": I0, "wall_s": wall}


def check_export(sample, folder, n: int = 1000, exact: bool = True) -> str:
    """Compile the export in ``folder`` and compare ``n`` samples of it with the CasADi sample function
    bit for bit (counts along the plan's positions, ±3 counts of seeded jitter); returns one line.
    ``exact=False`` (a ``--float`` export) states the largest deviation instead of requiring none.

    Raises :class:`ParameterError` without a compiler, on a compile error or on a mismatch."""
    clab = CLab(folder)
    q = sample.law.sensors.quantum
    plan = sample.plan(0, n)
    rng = np.random.default_rng(0)
    counts = np.rint(plan[:, 0:8:2] / q) + rng.integers(-3, 4, (n, 4))
    got = replay(clab, counts)
    state, ref = sample.state0.copy(), np.empty((n, 2))
    for k in range(n):
        s2, i = sample.f(counts[k], state, plan[k], sample.c)
        state = np.asarray(s2).ravel()
        ref[k] = np.asarray(i).ravel()
    if not exact:
        return (f"checked: compiled with the strict line, flexarm_lab_size() = {clab.size} bytes; over {n} samples "
                f"the largest deviation from the double sample function is {np.abs(got - ref).max():.3g} A")
    if got.tobytes() != ref.tobytes():
        bad = int(np.flatnonzero(np.any(got != ref, axis=1))[0])
        raise ParameterError(f"the compiled C differs from the CasADi sample at sample {bad}: {got[bad]} vs {ref[bad]} A")
    return (f"checked: compiled with the strict line, flexarm_lab_size() = {clab.size} bytes, {n} samples equal to "
            "the CasADi sample function bit for bit")
