"""Analytic engine: the closed loop integrated by scipy's Radau with the analytic Jacobian."""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from .. import dynamics
from ..cases import Case
from ..controllers import Controller
from ..dynamics import ModelSpec
from ..params import ArmParams
from ..result import SimResult

__all__ = ["SimulationError", "closed_loop", "run"]


class SimulationError(RuntimeError):
    """The integration failed or the state left the finite range."""


def closed_loop(case: Case, controller: Controller, params: ArmParams, model: ModelSpec):
    """Closed-loop right-hand side ``F(t, y)`` and Jacobian ``dF/dy`` with ``y = [x (8), z (nz)]``."""
    ref = case.reference

    def rhs(t, y):
        x, z = y[:8], y[8:]
        xr = ref.value(t)
        u = controller.current(t, x, z, xr)
        dx = dynamics.f(t, x, u, params, model)
        if controller.n_states:
            return np.concatenate([dx, controller.state_derivative(t, x, z, xr)])
        return dx

    def jac(t, y):
        x, z = y[:8], y[8:]
        xr = ref.value(t)
        u = controller.current(t, x, z, xr)
        A, B = dynamics.jacobian(x, u, params, model)
        du_dx, du_dz, dzd_dx, dzd_dz = controller.jacobians(t, x, z, xr)
        n = 8 + controller.n_states
        Jm = np.zeros((n, n))
        Jm[:8, :8] = A + B @ du_dx
        if controller.n_states:
            Jm[:8, 8:] = B @ du_dz
            Jm[8:, :8] = dzd_dx
            Jm[8:, 8:] = dzd_dz
        return Jm

    return rhs, jac


def _with_progress(rhs, duration, progress):
    """Wrap ``rhs`` so that ``progress(t / duration)`` is called at each 1 % of simulated time."""
    nxt = [0.0]

    def wrapped(t, y):
        if t >= nxt[0]:
            progress(min(t / duration, 1.0))
            nxt[0] = t + 0.01 * duration
        return rhs(t, y)

    return wrapped


#: A state beyond this magnitude (rad, rad/s) is treated as a numerical blow-up.
BLOWUP = 1e6


def run(case: Case, controller: Controller, params: ArmParams, model: ModelSpec, duration: float,
        *, rtol: float = 1e-6, atol: float = 1e-6, dt_out: float = 1e-3, method: str = "Radau",
        progress=None) -> SimResult:
    """Integrate the closed loop from ``case.x0`` over [0, duration] and sample it every ``dt_out``.

    Raises
    ------
    SimulationError
        If the solver fails or the state becomes non-finite (the time and state are in the message).
    """
    rhs, jac = closed_loop(case, controller, params, model)
    if progress is not None:
        rhs = _with_progress(rhs, duration, progress)
    y0 = np.concatenate([np.asarray(case.x0, float), controller.initial_state()])
    n_out = int(round(duration / dt_out)) + 1
    t_eval = np.linspace(0.0, duration, n_out)
    def blowup(t, y):
        return BLOWUP - np.max(np.abs(y[:8]))

    blowup.terminal = True
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, duration), y0, method=method, jac=jac if method in ("Radau", "BDF", "LSODA") else None,
                    t_eval=t_eval, rtol=rtol, atol=atol, events=blowup)
    wall = time.perf_counter() - t0
    if sol.status == 1:
        te, ye = float(sol.t_events[0][0]), sol.y_events[0][0][:8]
        raise SimulationError(f"closed loop unstable: |x| exceeded {BLOWUP:g} at t = {te:.6g} s; "
                              f"state x = {np.array2string(ye, precision=4)}")
    if sol.status != 0 or not np.all(np.isfinite(sol.y)):
        t_fail = float(sol.t[-1]) if sol.t.size else 0.0
        state = sol.y[:8, -1] if sol.y.size else y0[:8]
        raise SimulationError(f"analytic integration failed at t = {t_fail:.6g} s ({sol.message}); "
                              f"state x = {np.array2string(state, precision=4)}")
    Y = sol.y.T
    x, z = Y[:, :8], Y[:, 8:]
    x_ref = case.reference.values(sol.t)
    current = controller.currents(sol.t, x, z, x_ref)
    info = {"solver": method, "rtol": rtol, "atol": atol, "dt_out": dt_out, "wall_s": wall,
            "nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu)}
    return SimResult(t=sol.t, x=x, x_ref=x_ref, current=current, z=z, case=case.name,
                     controller=controller.name, engine="analytic", model=model.name, params=params, info=info)
