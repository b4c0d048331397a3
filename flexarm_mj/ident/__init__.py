"""Identification of the arm from a lab log: the log format, the fit, its result and report.

:mod:`.log` (the lab log: write from a lab run, read validated), :mod:`.model` (the replay with
sensitivities), :mod:`.fit` (:func:`identify`), :mod:`.result` (:class:`IdentResult`,
identifiability), :mod:`.adequacy` (does the model explain the log: residuals against the sensor
model), :mod:`.report` (markdown and figure), :mod:`.excitation` (recording an
experiment). ``docs/identification.md`` documents the format and the method.
"""

from flexarm_mj.ident.fit import DEFAULT_FREE, identify
from flexarm_mj.ident.log import LOG_VERSION, LabLog, read_log, write_log
from flexarm_mj.ident.result import IdentResult

__all__ = ["identify", "DEFAULT_FREE", "LabLog", "read_log", "write_log", "LOG_VERSION", "IdentResult"]
