"""Budgets on the numbers that can make a loop endless, one place for the API and the command line.

Each bound is checked where the number is used (the sample rate where a digital law is made, the
physics step count where a run's schedule is laid out), so ``fm.simulate`` refuses what the
command line refuses, with the same message. This module imports nothing of the package's heavy
parts: the command line reads the bounds for ``--help`` and for its early checks.
"""

from __future__ import annotations

__all__ = ["MAX_RATE", "MAX_PHYSICS_STEPS", "rate_problem", "steps_problem"]

#: Highest sample rate [Hz] of a digital law: 20× the drives' 2 kHz current loop. The lab design's
#: cost grows with the rate (a 1 MHz design ran for minutes) and a law sampled far above its current
#: loop changes nothing the loop can follow.
MAX_RATE = 40_000.0
#: Most physics steps one run may take (duration / step): 1e8 steps are minutes of bare ``mj_step``;
#: a 1e-9 s step over 20 s (2e10 steps) would run for days.
MAX_PHYSICS_STEPS = 1e8


def rate_problem(rate: float, name: str = "rate") -> str:
    """Why ``rate`` [Hz] is over budget ("" when it is not)."""
    return f"{name} must be at most {MAX_RATE:g} Hz, got {rate:g}" if rate > MAX_RATE else ""


def steps_problem(duration: float, step: float, how: str = "") -> str:
    """Why ``duration / step`` physics steps are over budget ("" when they are not); ``how`` names
    the remedy in the caller's terms."""
    steps = duration / step
    if steps <= MAX_PHYSICS_STEPS:
        return ""
    return (f"duration {duration:g} s at a physics step of {step:g} s is {steps:.3g} physics steps; at most "
            f"{MAX_PHYSICS_STEPS:.0e}" + (f" ({how})" if how else ""))
