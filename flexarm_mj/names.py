"""Names shared by the whole package: state indices, case groups, the paper's sign, error labels.

State x (the paper's x1..x8), shape (8,)::

    index   0    1    2    3    4     5     6     7
    x       θ1   θ̇1   θ2   θ̇2   θM1   θ̇M1   θM2   θ̇M2      [rad, rad/s]
"""

from __future__ import annotations

__all__ = [
    "POS", "VEL", "LINK_POS", "MOTOR_POS", "STATE_NAMES", "ERROR_NAMES", "ERROR_LABELS", "PAPER_SIGN",
    "PAPER_GROUPS",
]

#: Positions θ1, θ2, θM1, θM2 (x1, x3, x5, x7) — the errors the paper tabulates.
POS = [0, 2, 4, 6]
#: Velocities θ̇1, θ̇2, θ̇M1, θ̇M2 (x2, x4, x6, x8).
VEL = [1, 3, 5, 7]
#: Link angles θ1, θ2 and motor angles θM1, θM2.
LINK_POS = [0, 2]
MOTOR_POS = [4, 6]
STATE_NAMES = ("θ1", "θ̇1", "θ2", "θ̇2", "θM1", "θ̇M1", "θM2", "θ̇M2")
#: e1..e8 with e = x̃ − x.
ERROR_NAMES = tuple(f"e{k}" for k in range(1, 9))
ERROR_LABELS = tuple(f"{e} {s}" for e, s in zip(ERROR_NAMES, STATE_NAMES))
#: The paper's tables hold x − x̃ although its text defines e = x̃ − x: paper figure = PAPER_SIGN · e.
PAPER_SIGN = -1.0
#: The (case, variant) groups of the paper's Section 4: case 1, then case 2 for every variant.
PAPER_GROUPS = (("case1", None), ("case2", "L2_0.05_M2_1"), ("case2", "L2_0.10_M2_1"),
                ("case2", "L2_0.10_M2_0.1"), ("case2", "L2_0.10_M2_0.05"), ("case2", "L2_0.05_M2_0.1"))
