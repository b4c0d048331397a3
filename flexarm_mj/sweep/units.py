"""Units of the sweepable settings, for axis labels and reports (one table for the figures and the
robustness report)."""

from __future__ import annotations

__all__ = ["UNITS", "label"]

#: Units of the sweepable settings (axis labels).
UNITS = {"M1": "kg", "M2": "kg", "L1": "m", "L2": "m", "g": "m/s²", "kt": "N m/A", "ks": "N m/rad",
         "bs": "N m s/rad", "ka": "N m s/rad", "bv": "N m s/rad", "J": "kg m²", "fc1": "N m", "fc2": "N m",
         "current_limit": "A",
         "motor.R": "Ω", "motor.L": "H", "motor.ke": "V s/rad", "motor.V": "V", "motor.ramp": "s",
         "motor.V_max": "V", "motor.i_max": "A", "dt_out": "s", "dt": "s", "rtol": "1", "atol": "rad, rad/s",
         "noise": "counts", "rate": "Hz", "i_max": "A", "V_max": "V", "start_time": "s", "velocity_cutoff": "Hz"}


def label(key: str) -> str:
    """Axis label of a setting with its unit, e.g. ``"L2 [m]"``."""
    return f"{key} [{UNITS[key]}]" if key in UNITS else key
