"""Speed and size of the exported lab controller (``python -m flexarm_mj export``).

Method: the case-2 controller (σ = 1 count in its design) is exported; a simulated 20 s case-2 lab
log (MuJoCo, σ = 1 count) gives 20 000 samples of counts. A C driver compiled with the strict line
(:data:`flexarm_mj.export.cc.CFLAGS`) beside ``flexarm_lab.c`` resets the controller and calls
``flexarm_lab_step`` on those counts in order, ``--passes`` times over (a reset before each pass),
timed with ``clock_gettime(CLOCK_MONOTONIC)`` around all the calls, best of ``--repeat``; the µs per
call is that time over the number of calls (the loop's own load of the counts included). The
driver's commands are checked equal to the ctypes replay's. Also: the same replay through ``ctypes``
from Python (one call per sample), ``flexarm_lab_size()``, and the code size (``size`` of the object:
machine code in .text, the constant tables in .rodata). Times in yardsticks too (10,000 ``mj_forward`` calls on
``models/flexarm.xml`` from Python, best of 3, :func:`bench_engines.yardstick_s`).

Usage: ``python experiments/bench_export.py [--passes 50] [--repeat 5]``. Say whether the machine
was shared (the load average is printed).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flexarm_mj as fm  # noqa: E402
from bench_engines import yardstick_s  # noqa: E402
from flexarm_mj.export.cc import CFLAGS, find_cc  # noqa: E402
from flexarm_mj.export.lab import counts_sample  # noqa: E402
from flexarm_mj.export.package import write_export  # noqa: E402
from flexarm_mj.engines.mujoco import default_dt  # noqa: E402
from flexarm_mj.engines.mujoco_arm import MujocoArm, prepare_arm  # noqa: E402
from flexarm_mj.export.sil import CLab, replay, run_mujoco_native  # noqa: E402
from flexarm_mj.ident.log import log_from_result  # noqa: E402
from flexarm_mj.model import metrics  # noqa: E402

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "flexarm_lab.h"

int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    long n = atol(argv[2]), passes = atol(argv[3]), repeat = atol(argv[4]), k, p, r;
    int32_t *counts = malloc(sizeof(int32_t) * 4 * n);
    double *out = malloc(sizeof(double) * 2 * n), best = 1e30;
    void *mem = malloc(flexarm_lab_size());
    if (argc < 6 || !f || fread(counts, sizeof(int32_t), 4 * n, f) != (size_t)(4 * n)) return 1;
    fclose(f);
    for (r = 0; r < repeat; ++r) {
        struct timespec a, b;
        double s;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (p = 0; p < passes; ++p) {
            flexarm_lab_reset(mem);
            for (k = 0; k < n; ++k)
                flexarm_lab_step(mem, counts + 4 * k, out + 2 * k);
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        s = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (s < best) best = s;
    }
    f = fopen(argv[5], "wb");
    fwrite(out, sizeof(double), 2 * n, f);
    fclose(f);
    printf("%.9g\n", best);
    return 0;
}
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--passes", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--float", action="store_true", dest="single",
                    help="also the single-precision export: its deviation from the double one over the same log and run")
    args = ap.parse_args(argv)
    cc = find_cc()
    if cc is None:
        print("no C compiler (cc, gcc, clang) on PATH: nothing to measure")
        return 0
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    case = fm.get_case("case2")
    p = case.default_params()
    law = fm.make_controller("lab", p, reference=case.reference, start_pose=tuple(case.x0[0::2]), noise=1.0)
    sample = counts_sample(law, case.x0)
    fm.simulate("case2", "lab", engine="mujoco", duration=0.05, noise=1.0)     # imports, caches
    yards = [yardstick_s()]
    t0 = time.perf_counter()
    builtin = fm.simulate("case2", "lab", engine="mujoco", duration=20.0, noise=1.0)
    t_builtin = time.perf_counter() - t0
    log = log_from_result(builtin)
    counts = np.ascontiguousarray(log.counts[:-1], np.int32)     # the 20 000 samples
    n = counts.shape[0]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_export(sample, d, 20000, "case2")
        (d / "drive.c").write_text(DRIVER)
        (d / "counts.bin").write_bytes(counts.tobytes())
        subprocess.run([cc, *CFLAGS, "-c", str(d / "flexarm_lab.c"), "-o", str(d / "lab.o")], check=True)
        size = subprocess.run(["size", "-A", str(d / "lab.o")], capture_output=True, text=True, check=True).stdout
        sec = {ln.split()[0]: int(ln.split()[1]) for ln in size.splitlines() if ln.startswith(".")}
        text, rodata = sec.get(".text", 0), sum(v for k, v in sec.items() if k.startswith(".rodata"))
        data, bss = sec.get(".data", 0), sec.get(".bss", 0)
        flags = [f for f in CFLAGS if f != "-pedantic"]
        subprocess.run([cc, *flags, str(d / "drive.c"), str(d / "lab.o"), "-o", str(d / "drive"), "-lm"], check=True)
        best = float(subprocess.run([str(d / "drive"), str(d / "counts.bin"), str(n), str(args.passes), str(args.repeat),
                                     str(d / "out.bin")], capture_output=True, text=True, check=True).stdout)
        native = np.frombuffer((d / "out.bin").read_bytes()).reshape(n, 2)
        clab = CLab(d)
        t0 = time.perf_counter()
        via_ctypes = replay(clab, counts)
        t_ctypes = time.perf_counter() - t0
        src_bytes = (d / "flexarm_lab.c").stat().st_size
        # the whole 20 s loop in C: the controller as MuJoCo's control callback, one mj_step call
        native_runs = [run_mujoco_native(d, law, p, case.x0, 20.0) for _ in range(args.repeat)]
        t_native = min(o["wall_s"] for o in native_runs)
        yards.append(yardstick_s())
        native_same = native_runs[0]["x"].tobytes() == builtin.x.tobytes()
        if args.single:
            fdir = d / "float"
            write_export(sample, fdir, 20000, "case2", "float")
            f_cmd = replay(CLab(fdir), counts)
            f_run = run_mujoco_native(fdir, law, p, case.x0, 20.0)
            q = law.sensors.quantum
            f_rows = [("--float replay of the log: max |Δi_cmd| against the double export", 
                       f"{np.abs(f_cmd - via_ctypes).max():.3g} A (RMS {np.sqrt(np.mean((f_cmd - via_ctypes) ** 2)):.3g} A)"),
                      ("--float closed loop (MuJoCo, callback), 20 s: max |Δθ| against the double run",
                       f"{np.abs(f_run['x'][:, 0::2] - builtin.x[:, 0::2]).max() / q:.3g} counts"),
                      ("--float closed loop: max |Δi_cmd| against the double run",
                       f"{np.abs(f_run['i_set'] - native_runs[0]['i_set']).max():.3g} A")]
            ef = metrics.max_error(f_run["t"], law.reference.values(f_run["t"]) - f_run["x"], (15.0, 20.0))
            eb = builtin.max_error((15.0, 20.0))
            f_rows.append(("--float [15, 20] figures e1, e3 (double: "
                           f"{eb[0]:.4g}, {eb[2]:.4g} rad)", f"{ef[0]:.4g}, {ef[2]:.4g} rad"))
    arm = prepare_arm(p, MujocoArm(p, current_loop=law.drive.bandwidth))
    t_bare = math.inf
    for _ in range(args.repeat):        # bare mj_step: the same 40 000 physics steps, no callback
        prepare_arm(p, arm)
        arm.model.opt.timestep = default_dt(law.period)
        arm.set_x(case.x0)
        t0 = time.perf_counter()
        mujoco.mj_step(arm.model, arm.data, 40000)
        t_bare = min(t_bare, time.perf_counter() - t0)
    yards.append(yardstick_s())
    yard = min(yards)
    same = native.tobytes() == via_ctypes.tobytes()
    dev = float(np.abs(via_ctypes - log.i_cmd[:-1]).max())
    us = best / (n * args.passes) * 1e6
    print(f"yardstick (10,000 mj_forward, best of 3, least of {len(yards)} measured through the run): {yard * 1e3:.1f} ms")
    print("| quantity | value |\n|---|---|")
    print(f"| flexarm_lab_step, native C loop over {n} samples × {args.passes} passes, best of {args.repeat} "
          f"| {us:.3f} µs per call ({best / args.passes / yard:.4f} yardsticks per 20 s replay) |")
    print(f"| the same replay through ctypes from Python (one call per sample) | {t_ctypes / n * 1e6:.2f} µs per call "
          f"({t_ctypes / yard:.3f} yardsticks) |")
    print(f"| 20 s case-2 run, the C as MuJoCo's control callback: one mj_step(40000) call, best of {args.repeat} "
          f"| {t_native / yard:.2f} yardsticks; states bit-identical to the built-in law's: {native_same} |")
    print(f"| bare mj_step(40000) on the same arm, no callback, best of {args.repeat} | {t_bare / yard:.2f} yardsticks |")
    print(f"| built-in compiled lab law, fm.simulate (mujoco, 20 s, once) | {t_builtin / yard:.2f} yardsticks |")
    print(f"| flexarm_lab_size() | {clab.size} bytes |")
    print(f"| object code (size of flexarm_lab.o) | .text {text} B, .rodata {rodata} B (the plan table {20000 * 11 * 8} B), .data {data} B, .bss {bss} B |")
    print(f"| flexarm_lab.c | {src_bytes / 1e6:.2f} MB of source |")
    print(f"| native and ctypes commands bit-identical | {same} |")
    print(f"| max deviation from the log's i_cmd over the {n} samples | {dev:.3g} A |")
    for name, v in (f_rows if args.single else []):
        print(f"| {name} | {v} |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
