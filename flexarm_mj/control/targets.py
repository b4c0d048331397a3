"""The loop targets a buildable design must meet, per motor: the one place they are written.

The lab design search (:mod:`flexarm_mj.control.lab_search`) uses them as constraints, and the loop
report (:mod:`flexarm_mj.analysis.loop_report`) names every margin below them. Sign and units:
margins are distances from instability, so a value at or above its target passes, except the
peak sensitivity ``Ms``, which passes at or below its target.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LoopTargets", "LAB_TARGETS"]


@dataclass(frozen=True)
class LoopTargets:
    """Per-motor loop targets.

    Attributes
    ----------
    phase_margin_deg : float
        Phase margin [deg], at least.
    gain_margin_db : float
        Gain margin on each finite side [dB], at least.
    delay_margin_samples : float
        Delay margin [samples of the controller's period], at least.
    ms_max : float
        Peak of the sensitivity |S| [-], at most.
    disk_alpha : float
        Disk margin α [-], at least.
    chatter_rms_volts : float
        RMS of the sample-to-sample voltage step that the encoders' quantisation and noise cause
        through the loop and the current loop (L ωc Δi) [V], at most (a drive that steps tens of
        volts every sample heats and rings; the filtered-difference design steps ~6 V).
    """

    phase_margin_deg: float = 45.0
    gain_margin_db: float = 6.0
    delay_margin_samples: float = 3.0
    ms_max: float = 2.0
    disk_alpha: float = 0.5
    chatter_rms_volts: float = 1.5


#: The targets of the lab design.
LAB_TARGETS = LoopTargets()
