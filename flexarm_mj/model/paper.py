"""The figures printed in Tusset et al. (2023), Tables 2-9, transcribed as data (errors as printed)."""

from __future__ import annotations

__all__ = ["ERRORS", "TABLE_CASE", "TABLE_ALT", "TABLE7", "TABLE8", "TABLE9", "CONTROLLER_LABELS"]

CONTROLLER_LABELS = {"pd": "PD", "pd_ff": "PD + Feedforward", "pid_ff": "PDI + Feedforward"}

#: Tables 2-6: "highest error value for t = [15:20] s" of e1, e3, e5, e7 per controller.
ERRORS = {
    "Table 2": {"pd": [0.02022, 0.005444, -0.01863, -0.002884],
                "pd_ff": [0.0202, 0.005422, -0.01861, -0.002804],
                "pid_ff": [0.01989, 0.000777, -0.01802, -0.00162]},
    "Table 3": {"pd": [0.01611, 0.009913, -0.01453, 0.02739],
                "pd_ff": [0.01609, 0.005553, -0.01452, 0.02735],
                "pid_ff": [0.0158, -0.002616, -0.01408, 0.0201]},
    "Table 4": {"pd": [0.01621, 0.009697, -0.01469, 0.02715],
                "pd_ff": [0.01619, 0.009421, -0.01463, 0.02699],
                "pid_ff": [0.01575, -0.002373, -0.01403, 0.01977]},
    "Table 5": {"pd": [0.009178, 0.01041, -0.007585, 0.02742],
                "pd_ff": [0.009169, 0.01031, -0.007575, 0.02735],
                "pid_ff": [0.0085555, -0.002513, -0.007162, 0.02022]},
    "Table 6": {"pd": [0.009184, 0.01031, -0.007565, 0.02743],
                "pd_ff": [0.009178, 0.01028, -0.007561, 0.02740],
                "pid_ff": [0.008543, 0.001494, -0.007164, 0.02023]},
}

#: (case, variant) each table's figure is for, as labelled in the table/figure captions.
TABLE_CASE = {
    "Table 2": ("case1", None),
    "Table 3": ("case2", "L2_0.05_M2_1"),
    "Table 4": ("case2", "L2_0.10_M2_1"),
    "Table 5": ("case2", "L2_0.10_M2_0.1"),
    "Table 6": ("case2", "L2_0.10_M2_0.05"),
}

#: A second candidate variant for a table whose caption the paper contradicts: Table 6 / Fig. 7 say
#: L2 = 0.10 m, M2 = 0.05 kg; Tables 7-8 head the same figures L2 = 0.05 m, M2 = 0.1 kg.
TABLE_ALT = {"Table 6": "L2_0.05_M2_0.1"}

#: Table 7: percentage reduction, columns as headed (L2, M2); "PD" = PD -> PD_f, "PID" = ? -> PID_f.
TABLE7 = {
    "columns": [("L2=0.05 m, M2=1 kg", "L2_0.05_M2_1"), ("L2=0.10 m, M2=1 kg", "L2_0.10_M2_1"),
                ("L2=0.10 m, M2=0.1 kg", "L2_0.10_M2_0.1"), ("L2=0.05 m, M2=0.1 kg", "L2_0.05_M2_0.1")],
    "PD": [[0.12, 0.43, 0.06, 0.14], [0.12, 2.84, 0.40, 0.58], [0.09, 0.96, 0.13, 0.25], [0.06, 0.29, 0.05, 0.10]],
    "PID": [[0.01, 0.73, 0.03, 0.26], [0.02, 0.75, 0.04, 0.27], [0.06, 0.75, 0.05, 0.26], [0.06, 0.85, 0.05, 0.26]],
}

#: Table 8: IAE of e1, e3, e5, e7, case 2; per column group (as headed) PD, PD_f, PID_f.
TABLE8 = {
    "columns": TABLE7["columns"],
    "pd": [[0.289, 0.367, 0.075, 0.398], [0.291, 0.363, 0.072, 0.394], [0.288, 0.242, 0.079, 0.273], [0.234, 0.257, 0.026, 0.261]],
    "pd_ff": [[0.289, 0.367, 0.075, 0.397], [0.292, 0.363, 0.073, 0.393], [0.289, 0.242, 0.080, 0.272], [0.288, 0.243, 0.080, 0.273]],
    "pid_ff": [[0.389, 0.378, 0.025, 0.389], [0.239, 0.374, 0.024, 0.385], [0.234, 0.257, 0.026, 0.260], [0.234, 0.257, 0.026, 0.261]],
}

#: Table 9: IAE of e1, e3, e5, e7, case 1 (two fixed points).
TABLE9 = {"pd": [5.252, 8.672, 5.143, 8.897], "pd_ff": [5.790, 10.680, 5.724, 10.741],
          "pid_ff": [5.906, 4.244, 1.134, 4.514]}
