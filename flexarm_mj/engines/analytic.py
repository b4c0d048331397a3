"""The analytic plant: the equations of :mod:`flexarm_mj.model.dynamics` (corrected or as printed).

It offers every capability but MuJoCo's own stepping:

- ``"ivp"``: the closed loop ``F(t, y)`` with ``y = [x (8), z (nz)]`` and its Jacobian (the
  model's analytic one chained with the law's), for scipy's ``solve_ivp``;
- ``"symbolic"``: :func:`flexarm_mj.model.symbolic.model_function`, the same formulas on CasADi symbols,
  for CVODES (rates integrated divided by :data:`RATE_SCALE`);
- ``"held"``: one step under a drive's :class:`~flexarm_mj.hardware.drive.Hold` between the samples of
  a digital law: the L-stable ROS2 W-method (default) or the exponential Rosenbrock–Euler step.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from flexarm_mj.model import dynamics
from flexarm_mj.model.dynamics import ModelSpec
from flexarm_mj.model.params import ArmParams
from flexarm_mj.model.symbolic import arm_jacobian
from flexarm_mj.engines.base import Option, Plant, one_of, positive_int
from flexarm_mj.engines.ros2 import ROS2_GAMMA, ros2_update
from flexarm_mj.hardware.drive import Hold, pi_response

__all__ = ["AnalyticPlant", "RATE_SCALE", "hold_jacobian", "expo_step", "ros2_step"]

#: Rates [rad/s] are integrated by CVODES as ``rate / RATE_SCALE``: their absolute tolerance is
#: RATE_SCALE × atol. With one tolerance for angles and rates some runs (``gc``, the Eq. 14
#: feedforward) took 10⁵ steps chasing rate errors of ~1e-10 rad/s in lightly damped fast modes.
RATE_SCALE = 100.0
_MV = [5, 7]
_SEL = np.eye(8)[_MV]


class AnalyticPlant(Plant):
    """The arm of :mod:`flexarm_mj.model.dynamics` with parameters ``params`` and model ``model``."""

    NAME = "analytic"
    MODELS = ("corrected", "printed")
    OPTIONS: dict = {}
    CAPABILITIES = ("ivp", "symbolic", "held")
    #: Default CVODES tolerances on the error coordinates (see ``docs/speed.md``): over the paper's
    #: runs the worst error against CVODES at 1e-12 stays below 3e-8 rad with margin.
    CVODES_TOL = 3e-11
    #: Options of the sampled stepper on this plant.
    HELD_OPTIONS = {
        "substeps": Option(1, positive_int, "integration steps per base step (sampled laws)"),
        "scheme": Option("ros2", one_of("ros2", "expo"), "between-sample integrator (sampled laws)"),
        "jac_every": Option(10, positive_int, "samples between Jacobian updates (sampled, ros2)"),
    }

    def __init__(self, params: ArmParams, model: ModelSpec):
        self.params, self.model = params, model

    # -- ivp ---------------------------------------------------------------------------------------
    def ivp_system(self, case, law):
        """``(y0, rhs, jac, x_of)``: the closed loop on ``y = [x, z]``; ``x_of(Y)`` maps rows of y to x."""
        ref, params, model = case.reference, self.params, self.model
        nz = law.n_states

        def rhs(t, y):
            x, z = y[:8], y[8:]
            xr = ref.value(t)
            dx = dynamics.f(t, x, law.current(t, x, z, xr), params, model)
            if nz:
                return np.concatenate([dx, law.state_derivative(t, x, z, xr)])
            return dx

        def jac(t, y):
            x, z = y[:8], y[8:]
            xr = ref.value(t)
            A, B = arm_jacobian(x, law.current(t, x, z, xr), params, model)
            du_dx, du_dz, dzd_dx, dzd_dz = law.jacobians(t, x, z, xr)
            Jm = np.zeros((8 + nz, 8 + nz))
            Jm[:8, :8] = A + B @ du_dx
            if nz:
                Jm[:8, 8:] = B @ du_dz
                Jm[8:, :8] = dzd_dx
                Jm[8:, 8:] = dzd_dz
            return Jm

        y0 = np.concatenate([np.asarray(case.x0, float), law.initial_state()])
        return y0, rhs, jac, lambda Y: Y[..., :8]

    # -- symbolic (CVODES) ---------------------------------------------------------------------------
    SYM = "SX"
    RATE_SCALE = RATE_SCALE
    SHORT_CIRCUIT = False
    CVODES_BUDGET = False           # CVODES' own step budget bounds the work (no evaluation count)
    CVODES_SOLVER = "cvodes"

    def cvodes_key(self):
        return ("analytic", self.model)

    def symbolic_rhs(self):
        """``(xdot(t, x, u, p), None)``: ẋ (8,) of the model on CasADi symbols."""
        from flexarm_mj.model import symbolic

        F = symbolic.model_function(self.model)
        return (lambda t, x, u, pa: F(x, u, pa)), None

    def cvodes_bind(self, context, duration, progress, budget) -> None:
        if progress is not None:
            progress(0.0)       # one call into C (~10 ms for 20 s): no finer progress to give

    def cvodes_stopped(self, context):
        return None

    def cvodes_unbind(self, context) -> None:
        pass

    def cvodes_finish(self, context, stats, grid, X) -> dict:
        return {}

    # -- held (sampled laws) ---------------------------------------------------------------------------
    def held_stepper(self, law, sch, options):
        return _HeldAnalytic(self, sch, pi_response(law, sch.step / options.get("substeps", 1)), **options)

    def compiled_unsupported(self, law, sch, options) -> str:
        """Why the sampled run has no compiled loop here ("" when it has one)."""
        from flexarm_mj.engines.compiled_loop import compiled_unsupported

        why = compiled_unsupported(law, options.get("scheme", "ros2"))
        if not why and sch.n % sch.sample_every:
            why = "the duration is not a whole number of control periods"
        return why

    def compiled_run(self, law, sch, x0, options, controller=None):
        """The compiled loop on this arm (:func:`~flexarm_mj.engines.compiled_loop.run_analytic`) and its info;
        ``controller`` (option ``loop="c"``, the exported C) in place of the law
        (:func:`~flexarm_mj.engines.compiled_loop.run_analytic_c`)."""
        from flexarm_mj.engines.compiled_loop import run_analytic, run_analytic_c

        substeps, jac_every = options.get("substeps", 1), options.get("jac_every", 10)
        if controller is None:
            run = run_analytic(self, law, sch, x0, substeps, jac_every)
        else:
            run = run_analytic_c(self, law, sch, x0, substeps, jac_every, controller)
        return run, {"solver": "ros2 between samples (analytic Jacobian, compiled"
                               + (", the exported C controller)" if controller is not None else ")"), "step": sch.step / substeps,
                     "substeps": substeps, "jac_every": jac_every}


class _HeldAnalytic:
    """The analytic arm advanced between samples (see :class:`~flexarm_mj.engines.sampled.SampledStepper`)."""

    def __init__(self, plant, sch, pi=None, substeps=1, scheme="ros2", jac_every=10):
        self.p, self.m = plant.params, plant.model
        #: the PI current loop's back-EMF response (DriveParams(current_loop="pi")), or None
        self.pi = pi
        self.sch, self.substeps, self.scheme, self.jac_every = sch, substeps, scheme, jac_every
        self.h = sch.step / substeps
        self.lu = self.last_dj = None
        self.x = None

    def start(self, x0):
        self.x = np.asarray(x0, float).copy()

    def state(self):
        return self.x

    def apply(self, k, hold):
        dj = hold.current_jacobian(self.x[_MV])      # a back-EMF term entering or leaving the Jacobian
        if self.scheme == "ros2" and (self.lu is None or k % self.jac_every == 0
                                      or not np.array_equal(dj, self.last_dj)):
            self.lu = np.linalg.inv(np.eye(8) - ROS2_GAMMA * self.h * hold_jacobian(self.x, hold, self.p, self.m))
            self.last_dj = dj
        self.hold = hold

    def advance(self, j, n):
        """``n`` base steps from base step ``j`` (within one sample)."""
        sch, h, hold = self.sch, self.h, self.hold
        for jj in range(j, j + n):
            tau = (jj % sch.sample_every) * sch.step          # time since the sample [s]
            for s in range(self.substeps):
                hs = hold if hold.lag is None else hold.over(tau + s * h, tau + (s + 1) * h)
                if self.pi is not None:       # + the PI loop's back-EMF response, ω held over the step
                    hs = Hold(self.pi.applied(hs.i0, self.x[_MV], hs.i_max), hs.slope, hs.i_max)
                self.x = (ros2_step(self.x, hs, h, self.lu, self.p, self.m) if self.scheme == "ros2"
                          else expo_step(self.x, hs, h, self.p, self.m))

    def info(self):
        return {"solver": f"{self.scheme} between samples (analytic Jacobian)", "step": self.h,
                "substeps": self.substeps, "jac_every": self.jac_every}


def hold_jacobian(x: np.ndarray, hold, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """∂f/∂x of the arm under a drive hold (8, 8): ∂f/∂x + ∂f/∂u ∂i/∂ω."""
    om = x[_MV]
    A, B = arm_jacobian(x, hold.current(om), params, model)
    d = hold.current_jacobian(om)
    return A + (B * d[None, :]) @ _SEL if np.any(d) else A


def expo_step(x: np.ndarray, hold, h: float, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """One exponential Rosenbrock–Euler step under a drive hold over h [s].

    x⁺ = x + h φ1(hJ) f(x) with the exact Jacobian J at x (one 9×9 ``expm``): exact for linear
    dynamics with a constant input; the reference for :func:`ros2_step` (see ``docs/speed.md``).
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
    return ros2_update(x, lambda y: f(0.0, y, hold.current(y[_MV]), params, model), h, lambda v: Winv @ v)

