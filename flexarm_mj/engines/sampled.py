"""The sample-and-hold stepper: a sampled (digital) law on any plant that can advance under a held input.

At each sample time t_k = k/rate the law reads its sensors at the true state and its drive turns
the command into a :class:`~flexarm_mj.hardware.drive.Hold` (:mod:`flexarm_mj.control.digital`);
between samples the plant advances under that hold (``plant.held_stepper``): the analytic plant
with the L-stable ROS2 step (or the exponential Euler step), the MuJoCo plant with plain ``mj_step``
(the drive as MuJoCo's actuator). The loop — sample, hold, advance, record — is written once here,
in :class:`HeldLoop`, for the runs and for the live viewer.

Option ``loop``: ``"compiled"`` runs the loop without Python per sample where the law and the plant
have a compiled form (:mod:`flexarm_mj.engines.compiled_loop`: the ``lab`` law on both plants),
``"python"`` runs :class:`HeldLoop` (the reference the compiled loop is tested against; every
sampled law), ``"auto"`` (default) the compiled loop where there is one, else the Python loop.
``"c"`` (software in the loop) runs the compiled loop with the law replaced by the exported C
controller (:func:`flexarm_mj.export.sil.c_controller`: generated, compiled with the system
compiler and loaded through ``ctypes``), called once per sample with the encoders' counts; where no
drive limit binds the run is the compiled loop's bit for bit. ``info["loop"]`` says which ran.
"""

from __future__ import annotations

import math
import time

import numpy as np

from flexarm_mj.control.digital import is_sampled, schedule
from flexarm_mj.errors import ParameterError
from flexarm_mj.engines.base import DT_OUT, PROGRESS, Option, Progress, Stepper, Trajectory, check_state, one_of

__all__ = ["SampledStepper", "HeldLoop", "LOOP"]

#: Which loop runs the samples (the module docstring).
LOOP = Option("auto", one_of("auto", "compiled", "python", "c"),
              "sample loop: compiled (CasADi VM, no Python per sample), python (the reference loop), auto, "
              "c (the exported C controller through ctypes; needs a C compiler)")


#: What runs a law that ``loop`` cannot (the refusals' last words).
_ALTERNATIVE = {"compiled": "loop='python' runs it",
                "c": "loop='python' or the default 'auto' runs the built-in law; the C export covers 'lab' on "
                     "cases 1 and 2, docs/export.md"}


class HeldLoop:
    """One sampled run's loop state: the law's run (sensors, internal state, command), the plant's
    held stepper and the base-step counter of the :class:`~flexarm_mj.control.digital.Schedule`."""

    def __init__(self, held, law, sch, x0):
        self.held, self.law, self.sch = held, law, sch
        x0 = np.asarray(x0, float)
        held.start(x0)
        self.runner = law.start(x0)
        # the PI current loop's back-EMF response the plant advances: the run's outputs add it
        self.runner.pi = getattr(held, "pi", None)
        self.j = 0
        #: base steps taken between two visits of the loop (every sample and output falls on one)
        self.chunk_steps = int(math.gcd(sch.sample_every, sch.out_every))

    def tick(self, engine: str, record=None) -> None:
        """One visit of the loop at base step ``j``: the true state (the blow-up guard on it), a
        new sample and hold when one is due, ``record(j, t, x)`` when given, then
        :attr:`chunk_steps` base steps of the plant under the hold (none at the schedule's end)."""
        sch, held = self.sch, self.held
        x = held.state()
        t = self.j * sch.step
        check_state(t, x, engine)
        if self.j % sch.sample_every == 0 and self.j < sch.n:
            k = self.j // sch.sample_every
            held.apply(k, self.runner.sample(k, t, x))
        if record is not None:
            record(self.j, t, x)
        if self.j < sch.n:
            held.advance(self.j, self.chunk_steps)
            self.j += self.chunk_steps

    def advance(self, n: int, engine: str = "mujoco") -> None:
        """``n`` base steps (a multiple of :attr:`chunk_steps`), sampling where due."""
        for _ in range(n // self.chunk_steps):
            self.tick(engine)


class SampledStepper(Stepper):
    """Sample, hold, advance, repeat (the module docstring); options: ``dt_out``, ``progress`` and
    the plant's ``HELD_OPTIONS``."""

    NAME = "sampled"
    NEEDS = "held"
    SAMPLED = True
    OPTIONS = {"dt_out": DT_OUT, "progress": PROGRESS, "loop": LOOP}

    def options(self, plant_class) -> dict:
        return {**self.OPTIONS, **plant_class.HELD_OPTIONS, **plant_class.OPTIONS}

    def unsupported(self, plant, case, law) -> str:
        return "" if is_sampled(law) else f"controller {law.name!r} is not a sampled (digital) law"

    def refused(self, law, options: dict) -> str:
        """``loop="compiled"`` or ``"c"`` asked for a law that has no compiled (exportable) form: refused
        before the run, by :func:`flexarm_mj.engines.plan` (a sweep's spec, the viewer: before any point
        or window). The run checks the rest (the schedule, the arm) itself."""
        loop = options.get("loop", "auto")
        if loop not in ("compiled", "c"):
            return ""
        from flexarm_mj.engines.compiled_loop import compiled_unsupported

        why = compiled_unsupported(law, options.get("scheme", "ros2"))
        if not why and loop == "c":
            from flexarm_mj.export.lab import exportable

            why = exportable(law)
        return f"loop={loop!r} cannot run this: {why} ({_ALTERNATIVE[loop]})" if why else ""

    def run(self, plant, case, law, duration, *, dt_out=DT_OUT.default, progress=None, arm=None, loop="auto",
            **held_options) -> Trajectory:
        sch = schedule(duration, law.period, dt_out, step=held_options.get("dt"))
        if loop == "c":
            return self._compiled(plant, case, law, sch, dt_out, progress, held_options, c_loop=True)
        if loop != "python":
            why = plant.compiled_unsupported(law, sch, held_options)
            if why and loop == "compiled":
                raise ParameterError(f"loop='compiled' cannot run this: {why} ({_ALTERNATIVE['compiled']})")
            if not why:
                return self._compiled(plant, case, law, sch, dt_out, progress, held_options)
        held = plant.held_stepper(law, sch, held_options)
        loop = HeldLoop(held, law, sch, case.x0)
        runner = loop.runner
        n_out = sch.n_out
        T, X = np.empty(n_out), np.empty((n_out, 8))
        I, V, XH = np.empty((n_out, 2)), np.empty((n_out, 2)), np.empty((n_out, 8))
        report = Progress(progress, duration)
        check = getattr(held, "check", None)

        def record(j, t, x):
            if j % sch.out_every:
                return
            o = j // sch.out_every
            T[o], X[o], XH[o] = t, x, runner.xhat
            I[o], V[o] = runner.outputs(x, (j % sch.sample_every or sch.sample_every) * sch.step)
            if check is not None:
                check(t, x)
            report.at(t)

        t0 = time.perf_counter()
        while loop.j < sch.n:
            loop.tick(plant.NAME, record)
        loop.tick(plant.NAME, record)            # the last sample of the outputs
        plant.check_warnings(T[-1], X[-1])
        info = dict(law.setup())
        info.update(held.info())
        info.update({"dt_out": dt_out, "wall_s": time.perf_counter() - t0, "v_end_max": runner.v_end.tolist(),
                     "loop": "python"})
        if runner.pi is not None:     # the PI loop's set-points (its currents carry the back-EMF response)
            info["drive_commands"] = runner.targets
        return Trajectory(T, X, np.zeros((n_out, 0)), info, x_ref=law.reference.values(T), current=I, voltage=V,
                          measured=XH)

    def _compiled(self, plant, case, law, sch, dt_out, progress, held_options, c_loop=False) -> Trajectory:
        """The compiled loop (:mod:`.compiled_loop`) on ``plant``: the records the Python loop makes;
        ``c_loop``: with the exported C controller in place of the law (option ``loop="c"``)."""
        from flexarm_mj.engines.compiled_loop import LOOP_NOTE, outputs

        controller = None
        if c_loop:
            from flexarm_mj.export.sil import c_controller

            why = plant.compiled_unsupported(law, sch, held_options)
            if why:
                raise ParameterError(f"loop='c' cannot run this: {why} ({_ALTERNATIVE['c']})")
            controller = c_controller(law, case.x0, sch.n // sch.sample_every)
        report = Progress(progress, sch.n * sch.step)
        report.at(0.0)
        t0 = time.perf_counter()
        run, held_info = plant.compiled_run(law, sch, case.x0, held_options, controller=controller)
        T, X, I, V, XH = outputs(run, law, sch)
        report.done()
        info = dict(law.setup())
        info.update(held_info)
        info.update({"dt_out": dt_out, "wall_s": time.perf_counter() - t0, "v_end_max": run["acc"][12:14].tolist(),
                     "loop": "c" if c_loop else LOOP_NOTE})
        return Trajectory(T, X, np.zeros((T.size, 0)), info, x_ref=law.reference.values(T), current=I, voltage=V,
                          measured=XH)
