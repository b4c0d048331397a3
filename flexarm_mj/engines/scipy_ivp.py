"""The scipy stepper: ``scipy.integrate.solve_ivp`` on a plant's closed loop, the independent reference.

One stepper per scipy method (``method="radau"``, ``"bdf"``, ``"lsoda"``, ``"rk45"``, ``"dop853"``);
the implicit ones get the plant's closed-loop Jacobian. Any law runs here: it needs only the
numeric contract of :mod:`flexarm_mj.control.base`. About 80 % of a Radau run is scipy's own
Python (``docs/speed.md``); it is the reference the compiled stepper is checked against.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from flexarm_mj.errors import BudgetExceeded
from flexarm_mj.engines.base import (DT_OUT, PROGRESS, UNSTABLE, Option, Progress, Stepper, Trajectory, blowup_event,
                   budget_message, evaluation_budget, failure, optional_positive_float, optional_positive_int,
                   output_grid, with_budget)

__all__ = ["ScipyStepper", "METHODS", "DEFAULT_TOL"]

#: scipy's solve_ivp methods, by the name of the ``method`` option.
METHODS = {"radau": "Radau", "bdf": "BDF", "lsoda": "LSODA", "rk45": "RK45", "dop853": "DOP853"}
_IMPLICIT = ("Radau", "BDF", "LSODA")
#: Default rtol = atol of the scipy stepper: the paper's [15, 20] s figures do not change from
#: 1e-5 to 1e-8 (``docs/speed.md``).
DEFAULT_TOL = 1e-6


class ScipyStepper(Stepper):
    """``solve_ivp`` with one scipy method on the plant's ``ivp_system``."""

    NEEDS = "ivp"
    OPTIONS = {
        "rtol": Option(None, optional_positive_float, f"relative tolerance (None: {DEFAULT_TOL:g})"),
        "atol": Option(None, optional_positive_float, f"absolute tolerance [rad, rad/s] (None: {DEFAULT_TOL:g})"),
        "dt_out": DT_OUT,
        "progress": PROGRESS,
        "max_nfev": Option(None, optional_positive_int, "cap on right-hand-side evaluations (default 5e5 + 5e4 "
                           "per simulated second)"),
    }

    def __init__(self, name: str):
        self.NAME = name
        self.scipy_method = METHODS[name]

    def run(self, plant, case, law, duration, *, rtol=None, atol=None, dt_out=DT_OUT.default, progress=None, max_nfev=None,
            **_plant_options) -> Trajectory:
        rtol = DEFAULT_TOL if rtol is None else rtol
        atol = DEFAULT_TOL if atol is None else atol
        method = self.scipy_method
        y0, rhs, jac, x_of = plant.ivp_system(case, law)
        budget = max_nfev or evaluation_budget(duration)
        rhs = with_budget(Progress(progress, duration).wrap(rhs), budget)
        t_eval = output_grid(duration, dt_out)
        t0 = time.perf_counter()
        try:
            # jac only where it applies: solve_ivp warns about any jac (even None) on an explicit method
            extra = {"jac": jac} if method in _IMPLICIT else {}
            sol = solve_ivp(rhs, (0.0, duration), y0, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
                            events=blowup_event(x_of), **extra)
        except BudgetExceeded as exc:
            raise failure(budget_message(exc.n), float(exc.t), x_of(exc.y), plant.NAME) from None
        wall = time.perf_counter() - t0
        if sol.status == 1:
            raise failure(UNSTABLE, float(sol.t_events[0][0]), x_of(sol.y_events[0][0]), plant.NAME)
        Y = sol.y.T
        if sol.status != 0 or not np.all(np.isfinite(Y)):
            t_fail = float(sol.t[-1]) if sol.t.size else 0.0
            raise failure(f"scipy {method} failed ({sol.message})", t_fail, x_of(Y[-1] if Y.size else y0), plant.NAME)
        X = x_of(Y)
        plant.check_warnings(float(sol.t[-1]), X[-1])
        info = {"solver": f"scipy {method}", "rtol": rtol, "atol": atol, "dt_out": dt_out, "wall_s": wall,
                "nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu)}
        return Trajectory(sol.t, X, Y[:, 8:], info)
