"""The live viewer's closed loop: a law on a viewer's MuJoCo arm, advanced to a wall-clock time.

The loops are the engines' own: a continuous law runs the ``mj_step`` stepper's
:class:`~flexarm_mj.engines.mj_step.LawStepper` at the model's timestep; a sampled (digital) law
runs the sampled stepper's loop on the MuJoCo plant (its rate, its drive's hold, ``mj_step`` at the
engine's default physics step): the compiled law of :class:`~flexarm_mj.engines.compiled_mujoco.CompiledMujocoLoop`
where the law has one (``lab``), else
:class:`~flexarm_mj.engines.sampled.HeldLoop`. :attr:`LiveLoop.busy` is the wall time spent
stepping, so that the viewer can report the loop's real-time capacity beside the paced rate.
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from flexarm_mj.control.digital import is_sampled, schedule
from flexarm_mj.model.dynamics import CORRECTED
from flexarm_mj.engines.base import check_state
from flexarm_mj.errors import ParameterError
from flexarm_mj.engines.mj_step import LawStepper
from flexarm_mj.engines.mujoco import MujocoPlant
from flexarm_mj.engines.sampled import HeldLoop

__all__ = ["LiveLoop", "held_loop", "viewer_arm"]


def viewer_arm(params, law=None, loop: str = "auto"):
    """The viewer's compiled scene (``scene.xml`` including the arm file) for ``law``: with the drive's
    current loop as the actuators' filter dynamics when the law runs compiled (``loop`` not "python")
    with a lagging current loop (one ``mj_step`` call a sample, :mod:`.compiled_mujoco`), else with
    ``ctrl`` as the current."""
    from flexarm_mj.model.mjcf import arm_xml, scene_xml
    from flexarm_mj.engines.compiled_loop import compiled_unsupported
    from flexarm_mj.engines.mujoco_arm import MujocoArm

    bw = None
    if (law is not None and loop != "python" and is_sampled(law) and not compiled_unsupported(law)
            and law.drive.lag_mask is not None):
        bw = law.drive.bandwidth
    return MujocoArm(params, xml=scene_xml(params), assets={"flexarm.xml": arm_xml(params).encode()}, current_loop=bw)


def held_loop(arm, case, law, horizon: float = 3600.0, loop: str = "auto"):
    """A sampled law's loop on a compiled MuJoCo arm (the viewer's, as it is: not reset), ``horizon``
    [s] long, at the MuJoCo engine's default physics step for the law (``model.opt.timestep`` is set to
    it). ``loop`` is the sampled runs' option (:data:`~flexarm_mj.engines.sampled.LOOP`): "auto" the
    compiled law where there is one, else :class:`HeldLoop`; "compiled", "python" that one; "c" the
    compiled loop with the exported C controller in place of the law, its plan ``horizon`` long (after
    it the C holds its last row). Each has ``advance(n)``, ``chunk_steps`` and ``j``.
    :class:`ParameterError` when ``loop`` cannot run the law."""
    from flexarm_mj.engines.base import check_options
    from flexarm_mj.engines.sampled import LOOP, SampledStepper

    check_options("the live viewer's sampled loop", {"loop": LOOP}, {"loop": loop})
    why = SampledStepper().refused(law, {"loop": loop})
    if why:
        raise ParameterError(why)
    plant = MujocoPlant.on_arm(arm, CORRECTED)
    opts = {k: o.default_for(law) for k, o in MujocoPlant.HELD_OPTIONS.items()}
    sch = schedule(horizon, law.period, law.period, step=opts["dt"])       # nothing is recorded: visits per sample
    why = plant.compiled_unsupported(law, sch, opts)
    if why and loop in ("compiled", "c"):
        raise ParameterError(f"loop={loop!r} cannot run this: {why}")
    if loop != "python" and not why:
        from flexarm_mj.engines.compiled_mujoco import CompiledMujocoLoop

        controller = None
        if loop == "c":
            from flexarm_mj.export.sil import c_controller

            controller = c_controller(law, case.x0, sch.n // sch.sample_every)
        return CompiledMujocoLoop(arm, law, opts["dt"], sch.sample_every, case.x0, opts["integrator"], block=1024,
                                  controller=controller)
    return HeldLoop(plant.held_stepper(law, sch, opts), law, sch, case.x0)


class LiveLoop:
    """A closed loop on a viewer's ``(model, data)`` advanced to a wall-clock time, for any law.

    A continuous law runs :class:`LawStepper` at the model's timestep; a sampled (digital) law
    samples at its rate with the drive's hold in between (:func:`held_loop`: ``loop`` its option,
    ``horizon`` [s] its length; given for a continuous law, ``loop`` is refused).
    ``step(t_wall)`` advances until the simulated time reaches ``t_wall`` [s] or ``frame_budget``
    [s] of wall time is spent (a stiff law runs in slow motion rather than freezing the window) and
    returns the simulated time [s].
    """

    def __init__(self, arm, case, law, frame_budget: float = 1 / 30, loop: str | None = None,
                 horizon: float = 3600.0):
        self.arm, self.case, self.law, self.budget = arm, case, law, frame_budget
        if loop is not None and not is_sampled(law):
            raise ParameterError(f"option 'loop' is the sampled loop's (controller 'lab'); controller {law.name!r} "
                                 "is continuous and runs mj_step with the law before every step")
        self.busy = 0.0
        arm.set_x(np.asarray(case.x0, float))
        arm.data.time = 0.0
        mujoco.mj_forward(arm.model, arm.data)
        if is_sampled(law):
            self.loop = held_loop(arm, case, law, horizon, loop or "auto")
            self.chunk = self.loop.chunk_steps
            #: samples advanced between two looks at the wall clock (a compiled sample is cheap)
            self.per_look = 10 if hasattr(self.loop, "samples") else 1
            kind = ("python" if not hasattr(self.loop, "samples")
                    else "exported C" if self.loop.controller is not None else "compiled")
            self.label = f"{1.0 / law.period:g} Hz sampled ({kind}), mj_step {arm.model.opt.timestep:g} s"
        else:
            self.loop = LawStepper(arm, arm.data, case.reference, law, arm.model.opt.timestep, law.initial_state())
            self.chunk = 50           # physics steps between two looks at the wall clock
            self.per_look = 1
            self.label = f"mj_step {arm.model.opt.timestep:g} s"

    def step(self, t_wall: float) -> float:
        w0 = time.perf_counter()
        d = self.arm.data
        span = self.chunk * self.arm.model.opt.timestep          # simulated time of one chunk [s]
        while d.time < t_wall and time.perf_counter() - w0 < self.budget:
            n = max(1, min(self.per_look, math.ceil((t_wall - d.time) / span - 1e-9)))
            self.loop.advance(n * self.chunk)
            check_state(d.time, self.arm.x(), "mujoco")
        self.busy += time.perf_counter() - w0
        return d.time
