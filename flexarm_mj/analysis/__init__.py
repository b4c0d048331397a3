"""Analyses as functions returning data (the scripts in ``experiments/`` only format them).

- :mod:`.eq18`: our LQR designs against the paper's Eq. 18 (gaps, signs, stability).
- :mod:`.reproduction`: the runs of the reproduction (:class:`~.reproduction.Runs`), Tables 2-6 rows,
  the Table 6 variant decision, the feedforward verdict, the PID balance, the Table 3 misprint.
- :mod:`.tables`: Tables 7-9, the Table 8 label match, peak currents, solver convergence.
- :mod:`.validation`: analytic vs MuJoCo, mass matrix, rotor-2 term, passive swing, native dcmotor.
- :mod:`.beyond`: the `gc`/`flat` claims, the energy-limited source, current saturation.
- :mod:`.summary`: the CLI's table lines and summary JSON.
- :mod:`.lab`, :mod:`.lab_report`: the lab arm's runs, and the lab report's runs and verdict figures;
  :mod:`.lab_report_text` the report's template.
- :mod:`.sommerfeld`, :mod:`.sommerfeld_theory`, :mod:`.sommerfeld_report`: the Sommerfeld study, and
  its report's runs and verdict figures; :mod:`.sommerfeld_text` the report's template.
- :mod:`.report`: the templates' small formatting helpers.

Submodules are imported on demand (``validation`` imports MuJoCo).
"""
