"""The live viewer's closed loop: a law on a viewer's MuJoCo arm, advanced to a wall-clock time.

The loops are the engines' own: a continuous law runs the ``mj_step`` stepper's
:class:`~flexarm_mj.engines.mj_step.LawStepper` at the model's timestep; a sampled (digital) law
runs the sampled stepper's :class:`~flexarm_mj.engines.sampled.HeldLoop` on the MuJoCo plant's
held stepper (its rate, its drive's hold, ``mj_step`` at the engine's default physics step).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from ..control.digital import is_sampled, schedule
from ..dynamics import CORRECTED
from .base import check_state
from .mj_step import LawStepper
from .mujoco import MujocoPlant
from .sampled import HeldLoop

__all__ = ["LiveLoop", "held_loop"]


def held_loop(arm, case, law, horizon: float = 3600.0) -> HeldLoop:
    """A sampled law's loop on a compiled MuJoCo arm (the viewer's, as it is: not reset), ``horizon``
    [s] long, at the MuJoCo engine's default physics step for the law (``model.opt.timestep`` is set to it)."""
    plant = MujocoPlant.on_arm(arm, CORRECTED)
    opts = {k: o.default_for(law) for k, o in MujocoPlant.HELD_OPTIONS.items()}
    sch = schedule(horizon, law.period, opts["dt"], step=opts["dt"])
    return HeldLoop(plant.held_stepper(law, sch, opts), law, sch, case.x0)


class LiveLoop:
    """A closed loop on a viewer's ``(model, data)`` advanced to a wall-clock time, for any law.

    A continuous law runs :class:`LawStepper` at the model's timestep; a sampled (digital) law
    samples at its rate with the drive's hold in between (:func:`held_loop`).
    ``step(t_wall)`` advances until the simulated time reaches ``t_wall`` [s] or ``frame_budget``
    [s] of wall time is spent (a stiff law runs in slow motion rather than freezing the window) and
    returns the simulated time [s].
    """

    def __init__(self, arm, case, law, frame_budget: float = 1 / 30):
        self.arm, self.case, self.law, self.budget = arm, case, law, frame_budget
        arm.set_x(np.asarray(case.x0, float))
        arm.data.time = 0.0
        mujoco.mj_forward(arm.model, arm.data)
        if is_sampled(law):
            self.loop = held_loop(arm, case, law)
            self.chunk = self.loop.chunk_steps
            self.label = f"{1.0 / law.period:g} Hz sampled, mj_step {arm.model.opt.timestep:g} s"
        else:
            self.loop = LawStepper(arm, arm.data, case.reference, law, arm.model.opt.timestep, law.initial_state())
            self.chunk = 50           # physics steps between two looks at the wall clock
            self.label = f"mj_step {arm.model.opt.timestep:g} s"

    def step(self, t_wall: float) -> float:
        w0 = time.perf_counter()
        d = self.arm.data
        while d.time < t_wall and time.perf_counter() - w0 < self.budget:
            self.loop.advance(self.chunk)
            check_state(d.time, self.arm.x(), "mujoco")
        return d.time
