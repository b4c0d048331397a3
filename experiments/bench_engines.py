"""Benchmark the engines on the 20 s case-2 closed loop: accuracy vs wall time, sweep throughput, and (``--detail``) µs per step/evaluation vs the bare MuJoCo floor.

Usage: ``python experiments/bench_engines.py [--quiet-load 1.0 --max-wait 600] [--detail [--quick]] [--laws] [--out DIR]``.
Prints the issue-14 table (case 2, L2 = 0.05, M2 = 1, ``pd`` with the package's K, 20 s, 1 ms output;
the whole ``fm.simulate`` call and the engine paths; median of 21 runs for the CVODES rows, of 5 for
Radau and MuJoCo, all measured in this one process, with the load average before and after;
accuracy = max |Δθ| of θ1, θ2, θM1, θM2 against CVODES at 1e-12 in error coordinates) and the batched
sweep throughput, and writes ``renders/bench_engines.md``. ``--quiet-load``/``--max-wait``: wait
for a quiet machine before timing (the machine is shared).

The law rows (``flat``, ``voltage``, ``pd`` with ``current_limit``: Radau against CVODES, in
yardsticks of 10,000 ``mj_forward`` calls) follow the table; ``--laws`` runs them alone
(``renders/bench_engines_laws.md``).

``--detail`` adds the per-integrator MuJoCo study (``renders/bench_engines_detail.md``):
the reference there is the analytic engine's Radau at rtol 1e-8, atol 1e-10. The
plain ``mj_step`` loop (≈20 µs per step from Python, 1e7 steps at dt = 2e-6) is run over the full
20 s for implicitfast; the other integrators over [0, 1] s (they share the transient, which is where
the error is), with the 20 s wall time extrapolated and marked as such. ``--quick`` runs every
``mj_step`` row over [0, 1] s.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

import flexarm_mj as fm
from flexarm_mj.model.cases import get_case
from flexarm_mj import engines
from flexarm_mj.engines.analytic import AnalyticPlant
from flexarm_mj.engines.mujoco import MujocoPlant
from flexarm_mj.engines.mujoco_arm import INTEGRATORS, MujocoArm
from flexarm_mj.model.fileio import write_text

POS = [0, 2, 4, 6]
ROOT = Path(__file__).resolve().parent.parent
DURATION = 20.0


def _errors(r: fm.SimResult, ref: fm.SimResult):
    n = r.t.size
    d = np.abs(r.x - ref.x[:n])[:, POS]
    return d.max(), d[r.t >= 0.1].max()


def _floor_us(arm: MujocoArm, integrator: str, dt: float, n: int = 200_000):
    """Bare MuJoCo cost on the same model: (mj_step from a Python loop, mj_step(nstep) in C, mj_forward) [µs]."""
    m, d = arm.model, arm.data
    m.opt.integrator = INTEGRATORS[integrator]
    m.opt.timestep = dt
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    mujoco.mj_resetDataKeyframe(m, d, m.key("case1_hold").id)
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(n):
        step(m, d)
    py = (time.perf_counter() - t0) / n * 1e6
    mujoco.mj_resetDataKeyframe(m, d, m.key("case1_hold").id)
    t0 = time.perf_counter()
    step(m, d, n)
    c = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    fwd = mujoco.mj_forward
    for _ in range(n):
        fwd(m, d)
    f = (time.perf_counter() - t0) / n * 1e6
    if arm.warnings() or not np.all(np.isfinite(d.qpos)):
        raise RuntimeError(f"floor measurement of {integrator} at dt = {dt:g} went unstable: {arm.warnings()}")
    return py, c, f


def _eval_us(case, ctrl, params, n: int = 20_000):
    """Cost of one closed-loop RHS and Jacobian evaluation, MuJoCo vs analytic [µs]."""
    arm = MujocoArm(params)
    _, rhs, jac, _ = MujocoPlant(params, fm.CORRECTED, arm=arm).ivp_system(case, ctrl)
    q, v = arm.statemap.qpos_qvel(np.array(case.x0, float) + 0.01)
    y = np.concatenate([q, v, ctrl.initial_state()])
    out = {}
    for name, fn, k in (("mujoco rhs", rhs, n), ("mujoco jac", jac, n // 20)):
        t0 = time.perf_counter()
        for i in range(k):
            fn(1e-3 * i, y)
        out[name] = (time.perf_counter() - t0) / k * 1e6
    _, arhs, ajac, _ = AnalyticPlant(params, fm.CORRECTED).ivp_system(case, ctrl)
    ya = np.concatenate([np.array(case.x0, float) + 0.01, ctrl.initial_state()])
    for name, fn, k in (("analytic rhs", arhs, n), ("analytic jac", ajac, n // 20)):
        t0 = time.perf_counter()
        for i in range(k):
            fn(1e-3 * i, ya)
        out[name] = (time.perf_counter() - t0) / k * 1e6
    return out


def detail(args) -> None:
    """The per-integrator MuJoCo study, written to ``bench_engines_detail.md``."""
    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    t0 = time.perf_counter()
    ref = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-8, atol=1e-10, method="radau")
    ref_wall = time.perf_counter() - t0
    rows = []   # (engine, method, setting, err_run, err_after, wall_20s, note, us_per)

    def add(engine, method, setting, r, wall, note="", us=""):
        e_run, e_after = _errors(r, ref)
        rows.append((engine, method, setting, e_run, e_after, wall, note, us))
        print(f"{engine:8s} {method:28s} {setting:22s} run {e_run:.1e} after0.1 {e_after:.1e} wall {wall:8.2f} s {note}")

    rows.append(("analytic", "Radau (reference)", "rtol 1e-8, atol 1e-10", 0.0, 0.0, ref_wall, "reference", ""))
    for rtol, atol in ((1e-6, 1e-6), (1e-7, 1e-9)):
        t0 = time.perf_counter()
        r = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=rtol, atol=atol, method="radau")
        w = time.perf_counter() - t0
        add("analytic", "Radau", f"rtol {rtol:g}, atol {atol:g}", r, w,
            "default" if rtol == 1e-6 else "", f"{r.info['wall_s'] / r.info['nfev'] * 1e6:.0f} µs/nfev")
    arm = MujocoArm(p)
    for rtol, atol in ((1e-4, 1e-4), (1e-5, 1e-5), (1e-6, 1e-6), (1e-6, 1e-8), (1e-7, 1e-9)):
        t0 = time.perf_counter()
        r = engines.run(case, ctrl, "mujoco", p, "corrected", DURATION, rtol=rtol, atol=atol, arm=arm, method="radau")
        w = time.perf_counter() - t0
        add("mujoco", "radau: mj_forward in Radau", f"rtol {rtol:g}, atol {atol:g}", r, w,
            "former default" if (rtol, atol) == (1e-6, 1e-6) else "",
            f"{r.info['wall_s'] / r.info['nfev'] * 1e6:.0f} µs/nfev (nfev {r.info['nfev']}, njev {r.info['njev']})")
    step_us = float("nan")
    step_rows = [("implicitfast", 2e-6, not args.quick), ("implicit", 2e-6, False), ("euler", 2e-6, False),
                 ("rk4", 2e-6, False), ("implicitfast", 5e-6, False), ("implicit", 5e-6, False)]
    for integ, dt, full in step_rows:
        dur = DURATION if full else 1.0
        t0 = time.perf_counter()
        try:
            r = engines.run(case, ctrl, "mujoco", p, "corrected", dur, method="mj_step", dt=dt, integrator=integ, arm=arm)
        except fm.SimulationError as exc:
            w = time.perf_counter() - t0
            msg = str(exc).split(";")[0]
            rows.append(("mujoco", f"mj_step {integ}", f"dt {dt:g} s", np.nan, np.nan, np.nan,
                         f"unstable: {msg}", ""))
            print(f"mujoco   mj_step {integ} dt {dt:g}: {msg}")
            continue
        w = time.perf_counter() - t0
        us = f"{w / r.info['nsteps'] * 1e6:.1f} µs/step"
        if (integ, dt) == ("implicitfast", 2e-6):
            step_us = w / r.info["nsteps"] * 1e6
        if full:
            add("mujoco", f"mj_step {integ}", f"dt {dt:g} s", r, w, "20 s run", us)
        else:
            add("mujoco", f"mj_step {integ}", f"dt {dt:g} s", r, w * DURATION / dur,
                f"[0, {dur:g}] s run, wall ×{DURATION / dur:g}", us)
    # floors and per-evaluation costs
    # rk4 treats the transmission damping explicitly: bs/J * dt must stay below ~2.8, so dt = 1e-6
    floor_dt = {"implicitfast": 2e-6, "implicit": 2e-6, "euler": 2e-6, "rk4": 1e-6}
    floors = {integ: _floor_us(MujocoArm(p), integ, dt) for integ, dt in floor_dt.items()}
    ev = _eval_us(case, ctrl, p)
    # the start-up transient, sampled every 1 µs (1 ms sampling can miss the peak error)
    tr_ref = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, 0.2, rtol=1e-10, atol=1e-12, dt_out=1e-6, method="radau")
    transient = []
    for label, kw in (("radau rtol 1e-6, atol 1e-6", dict(method="radau")),
                      ("radau rtol 1e-5, atol 1e-5", dict(rtol=1e-5, atol=1e-5, method="radau")),
                      ("mj_step implicitfast dt 2e-6", dict(method="mj_step", dt=2e-6, dt_out=2e-6)),
                      ("mj_step euler dt 2e-6", dict(method="mj_step", dt=2e-6, integrator="euler", dt_out=2e-6))):
        kw.setdefault("dt_out", 1e-6)
        r = engines.run(case, ctrl, "mujoco", p, "corrected", 0.2, arm=arm, **kw)
        k = np.rint(r.t / 1e-6).astype(int)
        dth = np.abs(r.x - tr_ref.x[k])[:, POS]
        i = int(np.argmax(dth.max(1)))
        transient.append((label, dth.max(), r.t[i]))
        print(f"transient [0, 0.2] s {label}: max |Δθ| {dth.max():.2e} at t = {r.t[i]:.2e} s")

    hdr = ("| engine | method | setting | max \\|Δθ\\| run [rad] | max \\|Δθ\\| after 0.1 s [rad] | wall per 20 s [s] | "
           "sim s / wall s | cost | note |")
    lines = ["# Engine benchmark: case 2, pd, 20 s (L2 = 0.05 m, M2 = 1 kg)", "",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, MuJoCo {mujoco.__version__}. Generated by `experiments/bench_engines.py`"
             f"{' --quick' if args.quick else ''}. Errors: max over θ1, θ2, θM1, θM2 against the analytic engine at "
             "rtol 1e-8, atol 1e-10 (sampled every 1 ms). Targets: ≤ 1e-3 rad over the run, ≤ 1e-5 rad "
             "after 0.1 s, ≤ 1.0 s wall.", "", hdr, "|---|---|---|---|---|---|---|---|---|"]
    for engine, method, setting, e_run, e_after, wall, note, us in rows:
        if np.isnan(wall):
            lines.append(f"| {engine} | {method} | {setting} | — | — | — | — | — | {note} |")
            continue
        lines.append(f"| {engine} | {method} | {setting} | {e_run:.1e} | {e_after:.1e} | {wall:.2f} | "
                     f"{DURATION / wall:.1f} | {us} | {note} |")
    lines += ["", "## Per-step and per-evaluation cost against the bare MuJoCo floor (same model)", "",
              "| quantity | µs |", "|---|---|"]
    for integ, (py, c, f) in floors.items():
        lines.append(f"| bare `mj_step` ({integ}, dt {floor_dt[integ]:g}), Python loop / C loop (`nstep`) | "
                     f"{py:.2f} / {c:.2f} |")
    lines.append(f"| bare `mj_forward`, Python loop | {floors['implicitfast'][2]:.2f} |")
    for k, v in ev.items():
        lines.append(f"| closed-loop {k} (controller + state map + dynamics) | {v:.1f} |")
    lines += ["", "## The start-up transient, [0, 0.2] s sampled every 1 µs (reference: analytic rtol 1e-10, atol 1e-12)",
              "", "| method | max \\|Δθ\\| [rad] | at t [s] |", "|---|---|---|"]
    lines += [f"| {label} | {e:.1e} | {t:.2e} |" for label, e, t in transient]
    lines += ["", "The first table samples every 1 ms, which can straddle the peak of the start-up error; this "
              "table is the honest whole-run figure for the transient (it holds the maximum of every method)."]
    lines += ["", "The `radau` MuJoCo method (the former default) spends its time in scipy's Radau bookkeeping, not in MuJoCo: about "
              f"{ev['mujoco rhs']:.0f} µs per RHS evaluation (of which `mj_forward` ≈ "
              f"{floors['implicitfast'][2]:.1f} µs) and ~100 µs per evaluation of the whole integrator. "
              "The plain `mj_step` loop pays the controller call from Python every 2 µs of simulated time: "
              "1e7 steps per 20 s, i.e. the C floor alone would be "
              f"{floors['implicitfast'][1] * 1e7 / 1e6:.0f} s; the Python co-simulation loop costs "
              f"{step_us:.1f} µs per step, {step_us / floors['implicitfast'][0]:.1f}× the bare Python `mj_step` "
              "loop. The step cannot grow: at 5e-6 s the closed loop diverges (the LQR's velocity gains act "
              "explicitly through `ctrl`), and rk4 is unstable even open-loop at 2e-6 s (bs/J·dt = 5.1).", ""]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "bench_engines_detail.md", "\n".join(lines))
    print("\n".join(lines))


# --- the fast path against the package's other paths, one process, median of 5 ---------

#: Rows measured elsewhere (not re-measured here: JAX/diffrax and scikit-sundae are not
#: dependencies of the package), with the issue's numbers.
PEERS = [("diffrax 0.7.2 Kvaerno5 (JAX, jit; compile 3–4 s not counted), 1e-8/1e-6", "84 ms", "1.3e-7"),
         ("SUNDIALS CVODE (scikit-sundae) with the package's numpy RHS, error coordinates", "76 ms", "1.4e-8"),
         ("CasADi CVODES in x coordinates, 1e-8/1e-6", "49 ms", "2.5e-7")]


#: Repetitions of the fast rows (a median of 5 at ~10 ms moves by ±1 ms on the shared machine).
N_FAST = 21


def _once(fn):
    """(result, wall [s], CPU of this process [s], the integrator's own wall time [s]) of one call."""
    c0, t0 = time.process_time(), time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t0, time.process_time() - c0, r.info["wall_s"]


def _timed(fns, n=5):
    """Time the callables ``fns`` n times each, interleaved (one call of each in turn, so a change of
    the machine's load hits every row alike): per callable (last result, median wall [s], median CPU
    of this process [s], median integrator wall [s], fastest wall [s])."""
    out = [[] for _ in fns]
    for _ in range(n):
        for k, fn in enumerate(fns):
            out[k].append(_once(fn))
    return [(m[-1][0], *(float(np.median([x[i] for x in m])) for i in (1, 2, 3)), min(x[1] for x in m))
            for m in out]


def wait_quiet(max_load: float, max_wait: float) -> tuple[float, float, float]:
    """Wait (≤ ``max_wait`` [s]) until the 1-minute load average is below ``max_load``; returns the load."""
    t0 = time.monotonic()
    while os.getloadavg()[0] >= max_load and time.monotonic() - t0 < max_wait:
        print(f"load {os.getloadavg()[0]:.2f} >= {max_load}: waiting", flush=True)
        time.sleep(15)
    return os.getloadavg()


def _pool_chunk(args):
    """Worker of the process-pool sweep: runs a chunk of parameter sets (one batch on one thread)
    and returns only their [15, 20] s figures (shape (n, 8)) — what a sweep keeps."""
    from flexarm_mj.engines import cvodes

    case_name, ps = args
    case = get_case(case_name)
    law = fm.make_controller("pd")
    rs = cvodes.run_many(case, [law] * len(ps), ps, fm.CORRECTED, DURATION, threads=1)
    return np.array([r.max_error((15, 20)) for r in rs])


def _pool_sweep(pool, ps, workers):
    chunks = [ps[i::workers] for i in range(workers)]
    out = list(pool.map(_pool_chunk, [("case2", c) for c in chunks]))
    figs = np.empty((len(ps), 8))
    for i, f in enumerate(out):
        figs[i::workers] = f
    return figs


def _load(la) -> str:
    return " / ".join(f"{v:.1f}" for v in la)


def _dtheta(r, ref):
    return float(np.max(np.abs(r.x - ref.x)[:, POS]))


def issue14(n_sweep: int = 40, max_load: float = 1.0, max_wait: float = 0.0) -> list[str]:
    """The issue-14 table, one-time costs and the sweep throughput, as markdown lines (after waiting
    up to ``max_wait`` [s] for the 1-minute load average to fall below ``max_load``)."""
    t0 = time.perf_counter()
    import casadi

    import_s = time.perf_counter() - t0
    from flexarm_mj.engines import cvodes

    case = get_case("case2")
    p = case.default_params()
    ctrl = fm.make_controller("pd", p)
    cvodes.cache_clear()
    t0 = time.perf_counter()
    first = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION)
    first_wall, build_s = time.perf_counter() - t0, first.info["build_s"]
    ref = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-12, atol=1e-12, method="cvodes")
    wait_quiet(max_load, max_wait)
    rows = []   # (label, result, wall per run, CPU per run, integrator wall, fastest wall)

    def measure(specs, n):
        for _, fn in specs:      # warm-up: builds (cached), first-call costs
            fn()
        for (label, _), (r, w, c, wi, wmin) in zip(specs, _timed([fn for _, fn in specs], n)):
            rows.append((label, r, w, c, wi, wmin))
            print(f"{label:70s} {w * 1e3:8.1f} ms  cpu {c * 1e3:7.1f} ms  |Δθ| {_dtheta(r, ref):.1e}", flush=True)

    def previous_default():      # rates unscaled, 1e-10: the default before this benchmark's version
        scale, AnalyticPlant.RATE_SCALE = AnalyticPlant.RATE_SCALE, 1.0
        try:
            return engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-10, atol=1e-10)
        finally:
            AnalyticPlant.RATE_SCALE = scale

    load_before = os.getloadavg()
    measure([
        ("**`fm.simulate(\"case2\", \"pd\")`: the whole call (LQR design, checks, CVODES, currents, SimResult)**",
         lambda: fm.simulate("case2", "pd")),
        ("analytic engine, default: CVODES in error coordinates, rates scaled 1/100, rtol = atol = 3e-11",
         lambda: engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION)),
        ("analytic, CVODES in error coordinates, rates scaled 1/100, rtol = atol = 1e-9",
         lambda: engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-9, atol=1e-9)),
        ("analytic, previous default: CVODES in error coordinates, rates unscaled, rtol = atol = 1e-10",
         previous_default),
        ("analytic, CVODES in error coordinates, rates scaled 1/100, rtol = atol = 1e-12 (the reference)",
         lambda: engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-12, atol=1e-12)),
    ], N_FAST)
    arm = MujocoArm(p)
    measure([
        ("analytic, `method=\"radau\"`: scipy Radau, analytic Jacobian, rtol = atol = 1e-6",
         lambda: engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, method="radau")),
        ("MuJoCo, former default: mj_forward in scipy Radau, rtol = atol = 1e-6",
         lambda: engines.run(case, ctrl, "mujoco", p, "corrected", DURATION, arm=arm, method="radau")),
        ("**MuJoCo, default: mj_forward in CVODES, error coordinates, rtol = atol = 3e-10**",
         lambda: engines.run(case, ctrl, "mujoco", p, "corrected", DURATION, arm=arm)),
    ], 5)
    load_after = os.getloadavg()
    t0 = time.perf_counter()
    tight_radau = engines.run(case, ctrl, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-8, atol=1e-10, method="radau")
    radau_tight_wall = time.perf_counter() - t0

    # sweep: n_sweep parameter sets (L2, M2 grid around the variant), one structure, mapped on threads
    grid = [(L2, M2) for L2 in np.linspace(0.04, 0.10, 8) for M2 in np.linspace(0.1, 1.0, max(1, n_sweep // 8))]
    ps = [p.replace(L2=float(a), M2=float(b)) for a, b in grid][:n_sweep]
    laws = [ctrl] * len(ps)
    sweep = {}
    for threads in (1, 2):
        cvodes.run_many(case, laws, ps, fm.CORRECTED, DURATION, threads=threads)   # builds the map once
        t0, c0 = time.perf_counter(), time.process_time()
        batch = cvodes.run_many(case, laws, ps, fm.CORRECTED, DURATION, threads=threads)
        sweep[threads] = (len(ps) / (time.perf_counter() - t0), time.process_time() - c0)
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        _pool_sweep(pool, ps, 2)                 # warm-up: workers import, design K, build the integrator
        t0 = time.perf_counter()
        pool_figs = _pool_sweep(pool, ps, 2)
        pool_rate = len(ps) / (time.perf_counter() - t0)
    singles = [engines.run(case, ctrl, "analytic", q, fm.CORRECTED, DURATION) for q in ps[:5]]
    pool_same = max(float(np.max(np.abs(pool_figs[i] - s.max_error((15, 20)))[POS])) for i, s in enumerate(singles))
    same = max(_dtheta(a, b) for a, b in zip(singles, batch[:5]))
    t0 = time.perf_counter()
    serial = [engines.run(case, ctrl, "analytic", q, fm.CORRECTED, DURATION) for q in ps[:10]]
    serial_rate = len(serial) / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for q in ps[:5]:
        engines.run(case, ctrl, "analytic", q, fm.CORRECTED, DURATION, method="radau")
    radau_rate = 5 / (time.perf_counter() - t0)

    load = os.getloadavg()
    radau_row = next(r for r in rows if "radau" in r[0].lower() and "analytic" in r[0])
    lines = ["# Engine benchmark: case 2, `pd`, 20 s, 1 ms output (L2 = 0.05 m, M2 = 1 kg)", "",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, CasADi {casadi.__version__}, MuJoCo {mujoco.__version__}. Load average "
             f"(1 / 5 / 15 min) before the table {_load(load_before)}, after it {_load(load_after)}, at the end "
             f"{_load(load)} (the machine is shared with other jobs: the ratios were measured in this one run). "
             f"Generated by `experiments/bench_engines.py`. Median of {N_FAST} runs for the CVODES rows, of 5 for "
             "Radau and MuJoCo, the rows of each group measured in turn (one call of each, repeated); CPU = CPU "
             "time of this process (all its threads) per run. Accuracy = max |Δθ| "
             "over θ1, θ2, θM1, θM2 on the 1 ms grid against CVODES at rtol = atol = 1e-12 in error coordinates "
             f"(which agrees with scipy Radau at rtol 1e-8, atol 1e-10 to {_dtheta(tight_radau, ref):.1e} rad; that "
             f"Radau run took {radau_tight_wall:.1f} s).", "",
             "| solver | wall per run, median (fastest) [ms] | of which the integrator [ms] | CPU per run [ms] "
             "| accuracy max \\|Δθ\\| [rad] | wall vs Radau | CPU vs Radau |", "|---|---|---|---|---|---|---|"]
    for label, r, w, c, wi, wmin in rows:
        lines.append(f"| {label} | {w * 1e3:.1f} ({wmin * 1e3:.1f}) | {wi * 1e3:.1f} | {c * 1e3:.1f} | "
                     f"{_dtheta(r, ref):.1e} | {w / radau_row[2]:.3f} | {c / radau_row[3]:.3f} |")
    lines += ["", "Rows measured elsewhere (same loop; not dependencies of the package, not re-measured):", "",
              "| solver | wall | accuracy |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in PEERS]
    lines += ["", "## One-time costs (not in the rows above; cached in-process, nothing written to disk)", "",
              "| what | cost |", "|---|---|",
              f"| `import casadi` (first use of the fast path only) | {import_s * 1e3:.0f} ms |",
              f"| build the symbolic closed loop and the CVODES integrator (once per model, law kind, reference "
              f"kind, output grid, tolerances; gains and parameters are inputs) | {build_s * 1e3:.0f} ms |",
              f"| first default run in the process, build included | {first_wall * 1e3:.0f} ms |",
              "| CasADi 3.8.2 wheel / installed | 93 MB / 277 MB |", "",
              f"## Sweep throughput: {len(ps)} case-2 `pd` runs (L2 ∈ [0.04, 0.10] m, M2 ∈ [0.1, 1] kg), 20 s each", "",
              "| path | runs/s | CPU of this process per run [ms] |", "|---|---|---|",
              f"| `cvodes.run_many`, CVODES mapped on 2 threads (one process) | {sweep[2][0]:.1f} | "
              f"{sweep[2][1] / len(ps) * 1e3:.1f} |",
              f"| `cvodes.run_many` on 1 thread | {sweep[1][0]:.1f} | {sweep[1][1] / len(ps) * 1e3:.1f} |",
              f"| **2 worker processes, each `run_many` on 1 thread, returning the [15, 20] s figures** | "
              f"**{pool_rate:.1f}** | — |",
              f"| single default runs one after another | {serial_rate:.1f} | — |",
              f"| single `method=\"radau\"` runs one after another | {radau_rate:.1f} | — |", "",
              f"Batched runs against the same runs one at a time: max |Δθ| = {same:.1e} rad (the same compiled "
              f"integrator; the target is ≤ 1e-8); the process-pool figures against single runs' figures: "
              f"{pool_same:.1e} rad. Pool start-up, imports and builds are paid in a warm-up batch, not timed."]
    return lines


# --- the laws that moved from Radau to CVODES with their symbolic forms (contract item 9) ---------

#: Repetitions of each law row (Radau ≈ 1–3 s per 20 s run).
N_LAWS = 7
#: (label, case, controller, make_controller options) of the law rows.
LAW_ROWS = [("case 2, `flat`", "case2", "flat", {}),
            ("case 3, `voltage` (L = 0, ramp)", "case3", "voltage", {}),
            ("case 2, `pd`, `current_limit=30`", "case2", "pd", {"current_limit": 30.0})]


def yardstick_s(n: int = 10_000, repeats: int = 3) -> float:
    """The repository's time yardstick [s]: n ``mj_forward`` calls on ``models/flexarm.xml``, best of ``repeats``."""
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "flexarm.xml"))
    d = mujoco.MjData(m)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_forward(m, d)
        best = min(best, time.perf_counter() - t0)
    return best


def laws_table(max_load: float = 1.0, max_wait: float = 0.0, radau_check: bool = True) -> list[str]:
    """The law rows (:data:`LAW_ROWS`), 20 s each, as markdown lines: scipy Radau at its default
    tolerances (1e-6) against CVODES at its default, on the analytic engine, measured in this one
    process (interleaved, median of :data:`N_LAWS` runs each); accuracy = max |Δθ| over θ1, θ2,
    θM1, θM2 against CVODES at rtol = atol = 1e-12 (itself checked against Radau at 1e-10 when
    ``radau_check``); wall times also in yardsticks (:func:`yardstick_s`)."""
    wait_quiet(max_load, max_wait)
    load_before = os.getloadavg()
    yard = yardstick_s()
    out = []
    for label, case_name, name, opts in LAW_ROWS:
        case = get_case(case_name)
        p = case.default_params()
        law = fm.make_controller(name, p, reference=case.reference, **opts)

        def radau():
            return engines.run(case, law, "analytic", p, fm.CORRECTED, DURATION, method="radau")

        def fast():
            return engines.run(case, law, "analytic", p, fm.CORRECTED, DURATION)

        r_fast = fast()                                   # warm-up: builds the integrator (cached)
        assert r_fast.info["solver"] == "cvodes" and "fallback" not in r_fast.info, r_fast.info
        tight = engines.run(case, law, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-12, atol=1e-12, method="cvodes")
        (rr, wr, _, _, wr_min), (rf, wf, _, _, wf_min) = _timed([radau, fast], N_LAWS)
        check = float("nan")
        if radau_check:
            t0 = time.perf_counter()
            rt = engines.run(case, law, "analytic", p, fm.CORRECTED, DURATION, method="radau", rtol=1e-10, atol=1e-10)
            check, check_s = _dtheta(tight, rt), time.perf_counter() - t0
        row = (label, wr, wr_min, wf, wf_min, _dtheta(rr, tight), _dtheta(rf, tight), check, rf.info["nsteps"],
               rf.info["build_s"] if "build_s" in rf.info else 0.0)
        out.append(row)
        print(f"{label:40s} radau {wr:.3f} s  cvodes {wf * 1e3:.1f} ms  ratio {wr / wf:.0f}  "
              f"|Δθ| radau {row[5]:.1e} cvodes {row[6]:.1e}  tight vs radau 1e-10 {check:.1e}", flush=True)
    load_after = os.getloadavg()
    lines = ["## Laws that moved from Radau to CVODES (their formula written once, compiled)", "",
             f"20 s runs on the analytic engine, case default parameters, measured in one process (load average "
             f"1 / 5 / 15 min before {_load(load_before)}, after {_load(load_after)}; the machine is shared). "
             f"Median (fastest) of {N_LAWS} runs each, Radau and CVODES interleaved. Yardstick: 10,000 `mj_forward` "
             f"calls on `models/flexarm.xml`, best of 3 = {yard * 1e3:.1f} ms. Accuracy = max |Δθ| over θ1, θ2, "
             "θM1, θM2 on the 1 ms grid against CVODES at rtol = atol = 1e-12; the last column checks that "
             "reference against scipy Radau at rtol = atol = 1e-10.", "",
             "| run | Radau 1e-6 wall [s] | ÷ yardstick | CVODES default wall [ms] | ÷ yardstick | speed ratio | "
             "Radau \|Δθ\| [rad] | CVODES \|Δθ\| [rad] | CVODES steps | tight vs Radau 1e-10 [rad] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, wr, wr_min, wf, wf_min, er, ef, check, nsteps, _ in out:
        lines.append(f"| {label} | {wr:.2f} ({wr_min:.2f}) | {wr / yard:.1f} | {wf * 1e3:.1f} ({wf_min * 1e3:.1f}) | "
                     f"{wf / yard:.2f} | {wr / wf:.0f}× | {er:.1e} | {ef:.1e} | {nsteps} | {check:.1e} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detail", action="store_true", help="also run the per-integrator MuJoCo study (minutes)")
    ap.add_argument("--quick", action="store_true", help="with --detail: run every mj_step row over [0, 1] s only")
    ap.add_argument("--sweep", type=int, default=40, help="number of parameter sets in the sweep measurement")
    ap.add_argument("--out", default=str(ROOT / "renders"), help="output directory for bench_engines.md")
    ap.add_argument("--quiet-load", type=float, default=1.0,
                    help="wait until the 1-minute load average is below this before timing (see --max-wait)")
    ap.add_argument("--max-wait", type=float, default=0.0, help="longest wait for --quiet-load [s] (0: no wait)")
    ap.add_argument("--laws", action="store_true",
                    help="only the rows of the laws moved from Radau to CVODES (renders/bench_engines_laws.md)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.laws:
        lines = laws_table(args.quiet_load, args.max_wait)
        write_text(out / "bench_engines_laws.md", "\n".join(lines) + "\n")
        print("\n".join(lines))
        return 0
    lines = issue14(args.sweep, args.quiet_load, args.max_wait)
    lines += [""] + laws_table(args.quiet_load, 0.0)
    write_text(out / "bench_engines.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    if args.detail:
        detail(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
