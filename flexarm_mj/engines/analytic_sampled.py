"""The analytic engine's sampled (digital) path: sample, hold, integrate the arm exactly enough, repeat.

Reached from :func:`flexarm_mj.engines.analytic.run` when the law is sampled
(:func:`flexarm_mj.control.digital.is_sampled`). Between samples the arm is integrated under the
drive's :class:`~flexarm_mj.control.drive.Hold` with the L-stable ROS2 W-method (default) or the
exponential Rosenbrock–Euler step.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.linalg import expm

from .. import dynamics
from ..cases import Case
from ..control.digital import schedule
from ..dynamics import ModelSpec
from ..params import ArmParams
from ..result import SimResult
from .base import BLOWUP, failure

__all__ = ["hold_jacobian", "expo_step", "ros2_step", "run_sampled"]

NAME = "analytic"
_MV = [5, 7]
_SEL = np.eye(8)[_MV]
_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


def hold_jacobian(x: np.ndarray, hold, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """∂f/∂x of the arm under a drive hold (8, 8): ∂f/∂x + ∂f/∂u ∂i/∂ω."""
    om = x[_MV]
    A, B = dynamics.jacobian(x, hold.current(om), params, model)
    d = hold.current_jacobian(om)
    return A + (B * d[None, :]) @ _SEL if np.any(d) else A


def expo_step(x: np.ndarray, hold, h: float, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """One exponential Rosenbrock–Euler step under a drive :class:`~flexarm_mj.control.drive.Hold` over h [s].

    x⁺ = x + h φ1(hJ) f(x) with the exact Jacobian J at x (one 9×9 ``expm``): exact for linear
    dynamics with a constant input. Accurate (≈2e-9 rad on case 2 at 1 kHz) but ~0.3 ms per step;
    the reference for :func:`ros2_step`.
    """
    f0 = dynamics.f(0.0, x, hold.current(x[_MV]), params, model)
    Mx = np.zeros((9, 9))
    Mx[:8, :8] = h * hold_jacobian(x, hold, params, model)
    Mx[:8, 8] = h * f0
    return x + expm(Mx)[:8, 8]


def ros2_step(x: np.ndarray, hold, h: float, Winv, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """One ROS2 step (Verwer et al. 1999; γ = 1 + 1/√2) with ``Winv`` = (I − γhJ)⁻¹ (8, 8).

    (I − γhJ) k1 = f(x);  (I − γhJ) k2 = f(x + h k1) − 2 k1;  x⁺ = x + h(3 k1 + k2)/2.
    Second order for any J (a W-method, so J may be a few samples old) and L-stable with the
    exact J: the passive mode bs/J = 2.55e6 1/s is damped, not resolved. The explicit 8×8 inverse
    (a matrix product per solve) is used because scipy's ``lu_solve`` costs ~0.2 ms per call here.
    """
    f = dynamics.f
    k1 = Winv @ f(0.0, x, hold.current(x[_MV]), params, model)
    y = x + h * k1
    k2 = Winv @ (f(0.0, y, hold.current(y[_MV]), params, model) - 2.0 * k1)
    return x + h * (1.5 * k1 + 0.5 * k2)


def run_sampled(case: Case, law, params: ArmParams, model: ModelSpec, duration: float, *, dt_out: float = 1e-3,
                progress=None, substeps: int = 1, scheme: str = "ros2", jac_every: int = 10) -> SimResult:
    """A sampled law on the analytic arm: sample, hold, integrate, repeat.

    The base step is min(control period, dt_out), split into ``substeps`` steps of ``scheme``:
    ``"ros2"`` (:func:`ros2_step`, its Jacobian refreshed every ``jac_every`` samples) or
    ``"expo"`` (:func:`expo_step`). Measured on case 2 (lab, ideal sensors, 1 kHz, first 1 s,
    against scipy Radau per hold at rtol 1e-9): ros2 3.1e-7 rad, 2 substeps 1.3e-7, expo 1.9e-9;
    ros2 is ~25× faster than expo. With a current-loop lag (:attr:`DriveParams.lag`) each step
    applies the exact mean of the lagged current over it (:meth:`Hold.over`). Outputs every ``dt_out``: the state, the present hold's current
    and voltage, the last measured state. Raises :class:`SimulationError` when |x| exceeds
    :data:`BLOWUP`.
    """
    sch = schedule(duration, law.period, dt_out)
    h = sch.step / substeps
    x = np.asarray(case.x0, float).copy()
    runner = law.start(x)
    n_out = sch.n_out
    T, X = np.empty(n_out), np.empty((n_out, 8))
    I, V, XH = np.empty((n_out, 2)), np.empty((n_out, 2)), np.empty((n_out, 8))
    t0 = time.perf_counter()
    nxt = 0.0
    hold = lu = last_dj = None
    for j in range(sch.n + 1):
        t = j * sch.step
        if j % sch.sample_every == 0 and j < sch.n:
            k = j // sch.sample_every
            hold = runner.sample(k, t, x)
            dj = hold.current_jacobian(x[_MV])      # a back-EMF term entering or leaving the Jacobian
            if scheme == "ros2" and (lu is None or k % jac_every == 0 or not np.array_equal(dj, last_dj)):
                lu = np.linalg.inv(np.eye(8) - _GAMMA * h * hold_jacobian(x, hold, params, model))
                last_dj = dj
        if j % sch.out_every == 0:
            o = j // sch.out_every
            T[o], X[o], XH[o] = t, x, runner.xhat
            I[o], V[o] = runner.outputs(x, (j % sch.sample_every or sch.sample_every) * sch.step)
            if progress is not None and t >= nxt:
                progress(min(t / duration, 1.0))
                nxt = t + 0.01 * duration
        if j == sch.n:
            break
        tau = (j % sch.sample_every) * sch.step          # time since the sample [s]
        for s in range(substeps):
            hs = hold if hold.lag is None else hold.over(tau + s * h, tau + (s + 1) * h)
            x = ros2_step(x, hs, h, lu, params, model) if scheme == "ros2" else expo_step(x, hs, h, params, model)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > BLOWUP:
            raise failure("sampled closed loop unstable: |x| exceeded the blow-up bound", t + sch.step, x)
    wall = time.perf_counter() - t0
    info = dict(law.setup())
    info.update({"solver": f"{scheme} between samples (analytic Jacobian)", "step": h, "substeps": substeps,
                 "jac_every": jac_every, "dt_out": dt_out, "wall_s": wall, "v_end_max": runner.v_end.tolist()})
    return SimResult(t=T, x=X, x_ref=law.reference.values(T), current=I, z=np.zeros((n_out, 0)), case=case.name,
                     controller=law.name, engine=NAME, model=model.name, params=params, info=info, voltage=V,
                     measured=XH)
