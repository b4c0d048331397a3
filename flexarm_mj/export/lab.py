"""The lab law's one sample as a function of the encoder counts: the adapter between the law and the C.

The compiled loop's sample (:func:`~flexarm_mj.engines.compiled_loop.sample_terms`) takes the true
state and this sample's noise and quantises; a controller on an arm has the encoder registers
instead. :func:`counts_terms` is that sample from the controller's side, built from the same forms:

- the readings: :func:`~flexarm_mj.hardware.sensors.measure_form` on positions ``counts · q`` with
  zero noise. Its quantiser ⌊θ/q + ½⌋ q is the identity on a whole number of counts (θ/q is within
  an ulp of the integer), so the readings and the filtered velocities are, bit for bit, those of
  the simulated encoders that produced the counts;
- the law and the one-sample delay (the command computed now is applied at the next sample):
  :func:`~flexarm_mj.engines.compiled_loop.law_terms`, which ``sample_terms`` calls too;
- the limits: :func:`~flexarm_mj.hardware.drive.hold_form` — ±i_max, the back-EMF range
  (±V_max − ke ω)/R and, with the current loop simulated, the step the bridge can drive — with
  the controller's own estimates in place of what only the plant knows: ω is the velocity
  filter's motor speed (the drive's limit is at the true ω), and the current at the sample is the
  controller's model of its current loop, i⁺ = i0 + (i − i0) e^{−ωc h} from its own set-points
  (the plant's actual current follows the same formula, so this one is exact). Where no limit
  binds, the output is the law's command itself (``fmin``/``fmax`` return an argument unchanged),
  which is what the drive applies and what the log records as ``i1_cmd``, ``i2_cmd``
  (:func:`~flexarm_mj.ident.log.commanded_currents` recovers the drive's target i0 to rounding).
  Where a limit binds, the two differ by the limit's dependence on ω − ω̂; the lab design keeps
  every limit inside its budget, so on its runs none binds (the replay checks every sample).

The adapter's interface (what the generic packaging in :mod:`.package` relies on):

``counts_sample(law) -> Sample``: ``Sample.f`` an SX function ``(counts (4), state (n), plan (m),
c (nc)) → (state after (n), current_cmd (2))``; ``Sample.state0`` (n,) the state at the start of a
run; ``Sample.c`` (nc,) the constants; ``Sample.plan(k0, n)`` (n, m) the plan inputs of samples
k0 … k0 + n − 1, the last column 1 at sample 0 (the run's first) else 0; ``Sample.design`` a
JSON-able dict (gains, estimator, parameters). Nothing else about the law leaks into the C.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexarm_mj.engines.compiled_loop import Structure, compiled_unsupported, constants, law_terms, structure
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams
from flexarm_mj.hardware.drive import hold_form
from flexarm_mj.hardware.sensors import measure_form

__all__ = ["Sample", "counts_sample", "design_record", "form_record", "counts_terms", "exportable", "state_size"]


def exportable(law) -> str:
    """Why ``law`` cannot be exported ("" when it can): the compiled loop's conditions, and encoders."""
    why = compiled_unsupported(law)
    if why:
        return why
    if law.sensors.ideal:
        return "ideal sensors (encoder_counts=None) give the controller no counts to read"
    return ""


def _parts(st: Structure, c) -> dict:
    out, i = {}, 0
    for k, n in st.consts().items():
        out[k] = c[i:i + n] if n > 1 else c[i]
        i += n
    return out


def state_size(st: Structure) -> int:
    """The controller's carried state: readings (4), velocities (4), modelled current (2), the law's own
    state (the integral structure's ζ, or the static delay's z) and the pending command of the delay."""
    return 10 + st.nz + st.npend


def counts_terms(st: Structure, counts, acc, w, c, ca):
    """One sample on CasADi symbols from the counts: (state after, current_cmd (2) [A]).

    ``counts`` (4) the encoder readings θ1, θ2, θM1, θM2 [counts] as doubles, ``acc`` the state
    (:func:`state_size`), ``w`` = x*(t_k) (8), the held feedforward (2) [A], first-sample flag (1),
    ``c`` the compiled loop's constants (:func:`~flexarm_mj.engines.compiled_loop.constants`).
    """
    k = _parts(st, c)
    nz = st.nz
    prev, vel, start = acc[0:4], acc[4:8], acc[8:10]
    z, pend = acc[10:10 + nz], acc[10 + nz:10 + nz + st.npend]
    xs, uff, first = w[0:8], w[8:10], w[10]
    x = ca.vertcat(*[e for m in range(4) for e in (counts[m] * k["q"], 0.0)])    # velocities unused (not ideal)
    xhat, prev, vel = measure_form(False, x, prev, vel, ca.SX.zeros(4), first, k["q"], k["alpha"], k["gain"], ca)
    _, i_cmd, z, pend = law_terms(st, k, xs, uff, xhat, z, pend, ca)
    om_hat = ca.vertcat(xhat[5], xhat[7])
    i0 = hold_form(st.step_limit, i_cmd, om_hat, start, k["R"], k["L"], k["ke"], k["V_max"], k["i_max"], k["Lw"], ca)
    start = i0 + (start - i0) * k["e"] if st.lag else i0
    return ca.vertcat(prev, vel, start, z, pend), i0


@dataclass
class Sample:
    """The exported sample (module docstring: the adapter's interface)."""

    f: object
    state0: np.ndarray
    c: np.ndarray
    law: object
    design: dict

    n_plan = 11

    def plan(self, k0: int, n: int) -> np.ndarray:
        xs, uff = self.law.sample_inputs(k0, n)
        W = np.zeros((n, self.n_plan))
        W[:, 0:8], W[:, 8:10] = xs, uff
        if k0 == 0:
            W[0, 10] = 1.0
        return W


def counts_sample(law, x0=None) -> Sample:
    """The counts-input sample of the lab law ``law`` (:class:`~flexarm_mj.control.lab.LabLaw`), its
    velocity filter starting from x0's velocities (8,) (default rest).

    Raises :class:`ParameterError` when the law is not exportable (:func:`exportable` says why)."""
    import casadi as ca

    why = exportable(law)
    if why:
        raise ParameterError(f"cannot export controller {getattr(law, 'name', law)!r}: {why}")
    st = structure(law, 1)
    plan = getattr(law, "plan", None)                       # the arm parameters are not used by the sample
    c = constants(st, law, plan.params if plan is not None else ArmParams(), law.period)
    n = state_size(st)
    cs, acc = ca.SX.sym("counts", 4), ca.SX.sym("state", n)
    w, cc = ca.SX.sym("plan", Sample.n_plan), ca.SX.sym("c", c.size)
    acc2, i0 = counts_terms(st, cs, acc, w, cc, ca)
    f = ca.Function("flexarm_lab_sample", [cs, acc, w, cc], [acc2, i0], {"cse": True})
    state0 = np.zeros(n)
    if x0 is not None:
        state0[4:8] = np.asarray(x0, float)[1::2]
    design = design_record(law, st.form.kind == "integral") if hasattr(law, "lab_design") else form_record(law, st)
    return Sample(f, state0, c, law, design)


def form_record(law, st: Structure) -> dict:
    """A sampled law's design as a JSON-able dict from its one-sample form alone (a law that is not
    the lab law): rate, delay, the form's kind and gains, the drive and sensors."""
    return {"controller": getattr(law, "name", type(law).__name__), "rate_hz": 1.0 / law.period,
            "delay": bool(law.delay), "structure": st.form.kind,
            **{name: np.asarray(st.form.gains[name], float).tolist() for name, _ in st.form.sizes},
            "drive": law.drive.as_dict(), "sensors": law.sensors.as_dict()}


def design_record(law, observer: bool | None = None) -> dict:
    """The lab law's design as a JSON-able dict: rate, delay, the gains of its structure, the
    estimator, the design summary, the arm parameters it was designed on, the drive and sensors.

    The one format of ``design.json`` (written by the export and by ``calibrate``). ``observer``:
    the integral structure (Kalman filter and integrals); default read from the law.
    """
    if observer is None:
        observer = structure(law, 1).form.kind == "integral"
    d, s = law.drive, law.sensors
    alpha, _ = s.velocity_filter(law.period)
    if observer:
        ctl = law.lab_design.controller
        gains = {"structure": "integral", **{m: np.asarray(getattr(ctl, m), float).tolist()
                                             for m in ("Ac", "Bc", "Cc", "Dc", "Ew")},
                 "law": "nu = Cc zeta + Dc (x* - xhat); i = clip(u* + nu, +-i_max); "
                        "zeta+ = Ac zeta + Bc (x* - xhat) + Ew (i - u* - nu)"}
        estimator = {"kind": "steady-state Kalman filter on the ZOH model with the current loop, and "
                             "integrals of the link encoders' error (in zeta)", "counts_per_rev": s.counts}
    else:
        gains = {"structure": "static", "K": np.asarray(law.lab_design.K, float).tolist(),
                 "K_columns": ["e_th1", "e_dth1", "e_th2", "e_dth2", "e_thM1", "e_dthM1", "e_thM2", "e_dthM2"]
                 + (["z1", "z2"] if law.delay else [])}
        estimator = {"kind": "filtered difference", "velocity_cutoff_hz": s.velocity_cutoff, "alpha": alpha,
                     "counts_per_rev": s.counts}
    design = {"controller": "lab", "rate_hz": 1.0 / law.period, "delay": bool(law.delay), **gains,
              "estimator": estimator, "design": law.lab_design.summary(), "params": law.plan.params.as_dict(),
              "drive": d.as_dict(), "sensors": s.as_dict()}
    return design
