"""Lab logs of a plant and a drive that are not the package's engines (the adequacy test's test data).

The plant: the arm's equations of motion (:func:`flexarm_mj.model.dynamics.f`) integrated by
scipy.s LSODA (rtol 1e-9) over each 0.5 ms, with, as options,

- a PI current loop with back-EMF (Kp = L·ωc, Ki = R·ωc, ωc = 2π·``current_loop_hz``, the
  motor's back-EMF ke·θ̇M entering the armature, no feedforward, voltage limited to V_max) instead
  of the package's first-order lag; ``ke = 0`` gives exactly that lag, a check of this generator;
- Coulomb friction fc·tanh(ω/ω_ε) on the two link joints (ω_ε = 0.01 rad/s);
- a slower current loop (``pi200``: the PI loop at 200 Hz, its back-EMF response 10× the 2 kHz one's);
- ``delay`` extra samples of computation delay (the command logged at t_k reaches the drive at
  t_k+delay; the log does not say so).

The controller: 1 kHz, the feedforward of a reference run (the commands of a package lab log of
the same arm) plus a PD on the encoder angles towards that run's angles; encoders quantised at
2^18 counts with a seeded σ = 1 count. The log is written without ``known_params`` or
``delay_samples``: the recorder of such a lab knows nothing the identification is told.

Usage::

  python experiments/foreign_logs.py OUT_DIR     # the logs of tests/data/foreign_*.csv
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import flexarm_mj as fm
from flexarm_mj.ident.log import LabLog
from flexarm_mj.model.dynamics import f as arm_f, mass_matrix_inverse_used

#: PD gains of the tracking loop [A/rad], [A s/rad] (motor i on link angle i).
KP, KD = 30.0, 0.6
OMEGA_EPS = 0.01


def foreign_log(reference: LabLog, truth: fm.ArmParams, *, drive="pi", ke=None, fc=(0.0, 0.0), delay=0,
                noise=1.0, seed=7, source="", current_loop_hz=None):
    """A :class:`LabLog` of the foreign plant tracking the run ``reference`` (module docstring).

    ``current_loop_hz``: the drive's bandwidth (default the reference's), written to the header.
    """
    rng = np.random.default_rng(seed)
    rate, cpr = reference.rate, reference.counts_per_rev
    q = 2 * math.pi / cpr
    f_c = reference.current_loop_hz if current_loop_hz is None else current_loop_hz
    wc = 2 * math.pi * f_c
    R, L, Vmax = 1.0, 0.002, 48.0
    ke = truth.kt if ke is None else ke
    ref = reference.counts * q
    vref = np.gradient(ref, 1 / rate, axis=0)
    n = reference.t.size

    def rhs(t, z, cmd):
        x, i, integ = z[:8], z[8:10], z[10:12]
        if drive == "lag":
            di = wc * (cmd - i)
            dz = np.zeros(2)
        else:
            e = cmd - i
            V = np.clip(L * wc * e + R * wc * integ, -Vmax, Vmax)
            di = (V - R * i - ke * np.array([x[5], x[7]])) / L
            dz = e
        dx = arm_f(t, x, i, truth)
        if fc[0] or fc[1]:
            P = mass_matrix_inverse_used(x[2], truth)[0]
            tau = -np.array(fc) * np.tanh(np.array([x[1], x[3]]) / OMEGA_EPS)
            a = P @ tau
            dx[1] += a[0]
            dx[3] += a[1]
        return np.concatenate([dx, di, dz])

    z = np.zeros(12)
    x0 = np.zeros(8)
    x0[0::2] = ref[0]
    z[:8] = x0
    counts = np.zeros((n, 4), np.int64)
    logged = np.zeros((n, 2))
    pending = [np.zeros(2)] * delay
    prev = None
    for k in range(n):
        meas = np.round(z[[0, 2, 4, 6]] / q + rng.normal(0.0, noise, 4)).astype(np.int64)
        counts[k] = meas
        th = meas * q
        w = np.zeros(2) if prev is None else (th[:2] - prev[:2]) * rate
        prev = th
        c = reference.i_cmd[k] + KP * (ref[k, :2] - th[:2]) + KD * (vref[k, :2] - w)
        logged[k] = c
        pending.append(c)
        applied = pending.pop(0)
        if k < n - 1:
            sol = solve_ivp(rhs, (0.0, 1 / rate), z, method="LSODA", rtol=1e-9, atol=1e-12, args=(applied,))
            z = sol.y[:, -1]
    return LabLog(reference.t.copy(), counts, logged, cpr, rate, f_c, source=source,
                  case="case2", drive="lag", delay_samples=0, noise_counts=noise)


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description="Write the foreign-plant logs of tests/data (foreign_*.csv).")
    ap.add_argument("out_dir", nargs="?", default="tests/data", help="output folder (default tests/data)")
    out = Path(ap.parse_args(argv).out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_identify import QUICK_LOG, QUICK_TRUTH

    ref = fm.read_log(QUICK_LOG)
    kinds = {"lag": dict(drive="lag"), "pi": dict(drive="pi"), "friction": dict(drive="lag", fc=(0.4, 0.15)),
             "delay": dict(drive="lag", delay=1), "pi200": dict(drive="pi", current_loop_hz=200.0)}
    for name, kw in kinds.items():
        log = foreign_log(ref, QUICK_TRUTH, source=f"foreign plant (experiments/foreign_logs.py): {name}", **kw)
        fm.write_log(log, out / f"foreign_{name}.csv")
        print(name, flush=True)


if __name__ == "__main__":
    main()
