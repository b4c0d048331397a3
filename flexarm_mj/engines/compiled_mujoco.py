"""The lab loop on MuJoCo with the law compiled: one CasADi function of a sample between ``mj_step`` calls.

The sample — encoders, law, drive, the current loop's per-step means — is the function of
:func:`~flexarm_mj.engines.compiled_loop.sample_terms` (the analytic plant's compiled loop uses the
same one), evaluated in CasADi's virtual machine through a ``FunctionBuffer``: its inputs are bound
once to MuJoCo's own ``qpos``/``qvel`` memory and its first output to ``ctrl``, so a sample is one
call without argument conversion, two small copies (its inputs in, its record out: binding a new
buffer costs more than copying into a bound one) and its ``mj_step`` calls. MuJoCo's stepping
itself cannot move into the VM (it is C called from Python, and a CasADi callback into Python
would cost more than the law), so the floor of this loop is the Python call overhead of
``mj_step``: one call per physics step when the current loop's lag gives each step its own mean
current through ``ctrl``, one ``mj_step(nstep)`` call per sample when the arm carries the current
loop as its actuators' exact filter dynamics (``MujocoArm(current_loop=f)``: the activation starts
each hold at the first step's mean and decays as the later steps' means do, the same currents up
to rounding). ``docs/speed.md`` has the measured split.

:class:`CompiledMujocoLoop` serves the sampled stepper's runs (:meth:`run`) and the live viewer
(:meth:`advance`, the interface of :class:`~flexarm_mj.engines.sampled.HeldLoop`).
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

from flexarm_mj.errors import SimulationError
from flexarm_mj.hardware.drive import lag_mean
from flexarm_mj.engines.base import check_trajectory, failure
from flexarm_mj.engines.compiled_loop import (N_IN, SampleInputs, Structure, constants, initial_acc, sample_terms,
                                              sense_terms, structure)
from flexarm_mj.engines.mujoco_arm import INTEGRATORS, configure_drive

__all__ = ["CompiledMujocoLoop"]


@lru_cache(maxsize=32)
def _sample_function(st: Structure, S_bytes: bytes, filtered: bool = False, external: bool = False):
    """(qpos (4), qvel (4), acc, w (N_IN), c) → (ctrl of the first physics step (2), acc after,
    record: x (8), the later steps' ctrl (2·(every − 1)), x̂ (8), i0 (2), jump (2), i_cmd (2)).

    ``filtered`` (the actuators carry the current loop as exact filter dynamics): ctrl is the target
    i0 and a fourth output the activation to start the hold from, i0 + (start − i0)·m0 with m0 the
    first step's mean factor; MuJoCo's filter then gives every later step its mean too (the
    activation decays by e^{−ωc dt} a step, as the means do), so a sample is one ``mj_step(nstep)``."""
    import casadi as ca

    S = ca.DM(np.frombuffer(S_bytes).reshape(8, 8))
    qp, qv = ca.SX.sym("qpos", 4), ca.SX.sym("qvel", 4)
    acc = ca.SX.sym("acc", st.n_acc)
    w = ca.SX.sym("w", N_IN)
    c = ca.SX.sym("c", sum(st.consts().values()))
    x = ca.mtimes(S, ca.vertcat(qp, qv))
    icmd = ca.SX.sym("i_cmd", 2)
    acc2, i0, jump, xhat, i_law = sample_terms(st, x, acc, w, c, ca, i_cmd=icmd if external else None)
    lm_at = sum(n for k, n in st.consts().items() if k != "lm")
    ctrl = [i0 + jump * c[lm_at + s] if st.lag else i0 for s in range(st.every)]
    rec = ca.vertcat(x, *ctrl[1:], xhat, i0, jump, i_law)
    ins = [qp, qv, acc, w, c] + ([icmd] if external else [])
    if filtered:
        return ca.Function("lab_sample_filtered", ins, [i0, acc2, rec, ctrl[0]])
    return ca.Function("lab_sample", ins, [ctrl[0], acc2, rec])


@lru_cache(maxsize=32)
def _sense_function(st: Structure, S_bytes: bytes):
    """(qpos (4), qvel (4), acc, w (N_IN), c) → the encoders' readings (4) [rad]
    (:func:`~flexarm_mj.engines.compiled_loop.sense_terms`), for a controller outside the sample."""
    import casadi as ca

    S = ca.DM(np.frombuffer(S_bytes).reshape(8, 8))
    qp, qv, acc, w = ca.SX.sym("qpos", 4), ca.SX.sym("qvel", 4), ca.SX.sym("acc", st.n_acc), ca.SX.sym("w", N_IN)
    c = ca.SX.sym("c", sum(st.consts().values()))
    return ca.Function("lab_sense", [qp, qv, acc, w, c], [sense_terms(st, ca.mtimes(S, ca.vertcat(qp, qv)), acc, w, c, ca)])


class CompiledMujocoLoop:
    """The compiled lab law on a MuJoCo arm: ``every`` physics steps of ``dt`` [s] per sample.

    Sets the arm's timestep, integrator and actuators (:func:`~flexarm_mj.engines.mujoco.configure_drive`);
    starts from x0 at time 0. ``block`` samples of inputs (plan, noise) are made at a time.
    ``controller`` (option ``loop="c"``): an object with ``reset()`` and ``step(counts (4)) → set-points
    (2) [A]`` (the exported C) that replaces the law: at each sample the encoders' counts go to it and
    its set-points to the drive.
    """

    def __init__(self, arm, law, dt: float, every: int, x0, integrator: str = "implicitfast", block: int = 4096,
                 controller=None):
        if list(arm.ctrl_idx) != [0, 1] or arm.model.nu != 2:
            raise SimulationError("the compiled loop needs the arm's two motor actuators as ctrl[0:2]")
        self.arm, self.law, self.dt, self.every, self.block = arm, law, dt, every, block
        m = arm.model
        m.opt.timestep = dt
        m.opt.integrator = INTEGRATORS[integrator]
        configure_drive(arm, law.drive)
        self.st = st = structure(law, every, sparse=True)
        #: the arm's actuators carry the drive's current loop (MujocoArm(current_loop=bandwidth)):
        #: one mj_step(nstep) call a sample instead of one per physics step
        self.filtered = st.lag and getattr(arm, "current_loop", None) == law.drive.bandwidth
        if st.lag and not self.filtered and m.na:
            raise SimulationError("the arm's actuators have dynamics that are not this drive's current loop")
        S_bytes = np.ascontiguousarray(arm.S, float).tobytes()
        self.controller = controller
        self.f = _sample_function(st, S_bytes, self.filtered, controller is not None)
        c = constants(st, law, arm.params, dt)
        if st.lag:     # the means of the MuJoCo held stepper, formed as it forms them
            edges = dt * np.arange(every + 1)
            c[-every:] = lag_mean(2.0 * np.pi * law.drive.bandwidth, edges[:-1], edges[1:])
        self.c = c
        self.inputs = SampleInputs(law)
        self.n_rec = 8 + 2 * (every - 1) + 14
        arm.set_x(np.asarray(x0, float))
        arm.data.time = 0.0
        self.acc = [initial_acc(st, x0), np.zeros(st.n_acc)]
        self.w, self.r = np.zeros(N_IN), np.zeros(self.n_rec)   # copied in and out at each sample
        self.icmd, self.pos = np.zeros(2), np.zeros(4)
        d = arm.data
        self.bufs, self.sense = [], []
        for a, b in ((0, 1), (1, 0)):        # the carried state ping-pongs between two arrays
            buf, ev = self.f.buffer()
            buf.set_arg(0, memoryview(d.qpos))
            buf.set_arg(1, memoryview(d.qvel))
            buf.set_arg(2, memoryview(self.acc[a]))
            buf.set_arg(3, memoryview(self.w))
            buf.set_arg(4, memoryview(self.c))
            buf.set_res(2, memoryview(self.r))
            buf.set_res(0, memoryview(d.ctrl))
            buf.set_res(1, memoryview(self.acc[b]))
            if self.filtered:
                buf.set_res(3, memoryview(d.act))
            if controller is not None:
                buf.set_arg(5, memoryview(self.icmd))
                sb, sev = _sense_function(st, S_bytes).buffer()
                for i, v in enumerate((d.qpos, d.qvel, self.acc[a], self.w, self.c)):
                    sb.set_arg(i, memoryview(v))
                sb.set_res(0, memoryview(self.pos))
                self.sense.append((sb, sev))
            self.bufs.append((buf, ev))
        if controller is not None:
            controller.reset()
        self.k = 0                 # samples taken
        self.j = 0                 # physics steps taken (HeldLoop's counter)
        self.chunk_steps = every
        self._W, self._w0 = None, 0

    @property
    def v_end(self) -> np.ndarray:
        """max |V| [V] at the hold ends so far (:attr:`~flexarm_mj.control.digital.SampledRun.v_end`)."""
        return self.acc[self.k % 2][12:14].copy()

    def _inputs_for(self, k: int) -> np.ndarray:
        if self._W is None or k >= self._w0 + self._W.shape[0]:
            self._w0, self._W = k, self.inputs.next(self.block)
        return self._W

    def samples(self, n: int, rec: np.ndarray, check: bool = True) -> None:
        """``n`` samples, each followed by its physics steps; their records into ``rec`` (n, n_rec),
        checked (:meth:`_check`) unless ``check`` is False."""
        m, d = self.arm.model, self.arm.data
        ctrl, step, every, lag = d.ctrl, mujoco.mj_step, self.every, self.st.lag and not self.filtered
        done = 0
        while done < n:
            W = self._inputs_for(self.k)
            r0 = self.k - self._w0
            cnt = min(n - done, W.shape[0] - r0)
            k = self.k
            evs = (self.bufs[k % 2][1], self.bufs[(k + 1) % 2][1])
            w, r = self.w, self.r
            ctl = self.controller
            if ctl is not None:
                sns = (self.sense[k % 2][1], self.sense[(k + 1) % 2][1])
                icmd, pos, q = self.icmd, self.pos, self.law.sensors.quantum
            for i in range(cnt):
                w[:] = W[r0 + i]
                if ctl is not None:
                    sns[i % 2]()
                    icmd[:] = ctl.step(np.rint(pos / q))
                evs[i % 2]()
                rec[done + i] = r
                if lag and every > 1:
                    step(m, d)
                    for s in range(every - 1):
                        ctrl[:] = r[8 + 2 * s:10 + 2 * s]
                        step(m, d)
                else:
                    step(m, d, every)
            self.k += cnt
            self.j += cnt * every
            done += cnt
            if check:
                self._check(rec[done - cnt:done])

    def _check(self, rec) -> None:
        """The Python loop's guards, once per block: blow-up, a non-finite command, MuJoCo's warnings."""
        t = (self.k - rec.shape[0] + np.arange(rec.shape[0])) * self.every * self.dt
        X = rec[:, :8]
        icmd = rec[:, -2:]
        bad = np.flatnonzero(~(np.max(np.abs(X), axis=1) <= 1e6) | ~np.all(np.isfinite(icmd), axis=1))
        if bad.size:
            b = bad[0]
            if not np.max(np.abs(X[b])) <= 1e6:
                check_trajectory(t, X, "mujoco")
            raise SimulationError(f"the controller returned a non-finite current {icmd[b]} at t = {t[b]:.6g} s")
        warn = self.arm.warnings()
        if warn:
            raise failure(f"MuJoCo warnings {warn}", float(t[-1]), X[-1], "mujoco")

    def advance(self, n: int, engine: str = "mujoco") -> None:
        """``n`` physics steps (a multiple of :attr:`chunk_steps`), sampling where due (the live viewer)."""
        ns = n // self.every
        if not hasattr(self, "_rec") or self._rec.shape[0] < ns:
            self._rec = np.empty((max(ns, 1), self.n_rec))
        # the viewer checks the state at every look; the records and MuJoCo's warnings once a second
        self.samples(ns, self._rec, check=self.k // 1000 != (self.k + ns) // 1000)

    def run(self, ns: int) -> dict:
        """``ns`` samples from the start: {"rec": records (ns, n_rec), "x_end": the state after them}."""
        rec = np.empty((ns, self.n_rec))
        self.samples(ns, rec)
        return {"rec": rec, "x_end": self.arm.x().copy()}
