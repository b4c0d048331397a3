"""What each built-in controller is — its cases, models, options and one-line summary — without its code.

:data:`flexarm_mj.control.REGISTRY` builds its entries from :data:`CONTROLLERS` (one source of
truth), adding each law's factory. The command-line tools read this module to parse arguments
and print ``--help`` before NumPy's heavier neighbours (SciPy, CasADi, MuJoCo) load: importing
:mod:`flexarm_mj.control` costs the design code's SciPy imports. Controllers a user registers
(``FLEXARM_MJ_PLUGINS``) are known only to the registry.
"""

from __future__ import annotations

__all__ = ["CONTROLLERS", "LAB_OPTIONS", "PAPER_CASES"]

PAPER_CASES = ("case1", "case2")
#: Keyword options of ``make_controller("lab", ...)`` beyond the common ones.
LAB_OPTIONS = ("rate", "i_max", "V_max", "encoder_counts", "noise", "seed", "start_time", "delay", "structure", "drive",
               "margin", "start_pose", "motor", "velocity_cutoff")

#: Built-in controller name → the descriptive fields of its :class:`flexarm_mj.control.Entry`.
CONTROLLERS = {
    "pd": dict(cases=PAPER_CASES, models=("corrected", "printed"), paper=True,
               summary="the paper's PD: LQR state feedback"),
    "pd_ff": dict(cases=PAPER_CASES, models=("corrected", "printed"), options=("feedforward",), paper=True,
                  summary="PD + feedforward (Eq. 14; reading set by feedforward=)"),
    "pid_ff": dict(cases=PAPER_CASES, models=("corrected", "printed"), options=("feedforward", "integral_sign"),
                   paper=True, summary="PID + feedforward (the paper's integral gains)"),
    "gc": dict(cases=PAPER_CASES, models=("corrected",),
               summary="LQR with elastic-joint gravity compensation (no steady sag)"),
    "flat": dict(cases=PAPER_CASES, models=("corrected",), summary="stable-inversion tracking feedforward + LQR"),
    "voltage": dict(cases=("case3",), models=("corrected",), options=("motor",),
                    summary="case 3: link 1 regulated, motor 2 voltage-driven (energy-limited source)"),
    "lab": dict(cases=(*PAPER_CASES, "case3"), models=("corrected",), options=LAB_OPTIONS, sampled=True,
                summary="buildable: 1 kHz digital LQR within i_max/V_max, encoders, smooth start, flat feedforward "
                        "(case3: link 1 only, motor 2 on its voltage source)"),
}
