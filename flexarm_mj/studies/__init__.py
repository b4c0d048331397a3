"""Studies built on the library: the paper's reproduction (Tables 2–9, Eq. 18), the claims beyond
it, the Sommerfeld study and the lab report, each as functions returning data, with the text
templates of their reports (``*_text``). The scripts in ``experiments/`` only format them.

- :mod:`.eq18`: our LQR designs against the paper's Eq. 18 (gaps, signs, stability).
- :mod:`.reproduction`: the runs of the reproduction, Tables 2-6 rows, the Table 6 variant
  decision, the feedforward verdict, the PID balance, the Table 3 misprint.
- :mod:`.tables`: Tables 7-9, the Table 8 label match, peak currents, solver convergence.
- :mod:`.beyond`: the `gc`/`flat` claims, the energy-limited source, current saturation.
- :mod:`.lab`, :mod:`.lab_report`: the lab arm's runs, and the lab report's runs and verdict
  figures; :mod:`.lab_report_text` the report's template.
- :mod:`.sommerfeld`, :mod:`.sommerfeld_theory`, :mod:`.sommerfeld_report`: the Sommerfeld study,
  and its report's runs and verdict figures; :mod:`.sommerfeld_text` the report's template.

Submodules are imported on demand.
"""
