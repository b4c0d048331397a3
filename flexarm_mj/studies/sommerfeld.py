"""The Sommerfeld effect of the voltage-driven unbalanced link (case 3): sweeps, branches, theory.

Motor 2 is a DC motor driven by a voltage V(t) (:class:`~flexarm_mj.hardware.motor.DCMotorParams`
with a piecewise-linear ``profile``), link 1 is regulated at θ̃1 = π/3 by the case-3 controller
(:class:`~flexarm_mj.control.voltage.VoltageDrive`). The unbalance M2·L2 turning at Ω shakes
link 1; near the resonance of the regulated link 1 the rotor's power goes into vibration rather
than speed (capture), and the speed–voltage curve has two stable branches (hysteresis, jumps).

- :func:`run_sweep` — a slow up-then-down voltage sweep on either engine.
- :func:`bin_branches` — per voltage bin and branch: mean rotor speed over whole turns, link-1
  vibration amplitude, mean current, electrical power and where it goes.
- :func:`capture` — the capture interval, the jump voltages, the stall speed.
- :func:`resonance` — the link-1 mode of the linearised closed loop (``symbolic.arm_jacobian`` and
  the controller's Jacobian), for the controller's motor 1 and for a clamped motor 1.
- :func:`quasi_static` — the classical construction: the motor's torque–speed line against
  friction + the drag torque of the linear resonance; the intersections and their stability.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.api import simulate
from flexarm_mj.hardware.motor import DCMotorParams
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams
from flexarm_mj.model.result import SimResult
from flexarm_mj.studies.sommerfeld_theory import (LIGHT_DAMPING, closed_loop_response, friction_only_speed, light_params,
                                forced_state, quasi_static, resonance, sweep_motor,
                                table1_params)

__all__ = ["Sweep", "run_sweep", "Branch", "Branches", "bin_branches", "speed_at", "capture", "summarise",
           "sweep_summary"]

@dataclass
class Sweep:
    """An up-and-down sweep: the run, its motor, the applied voltage per sample and the turning time."""

    result: SimResult
    motor: DCMotorParams
    V: np.ndarray          #: (N,) applied voltage [V]
    t_top: float           #: time at the top of the sweep [s]
    settle: float          #: samples before this time are not binned [s]


def run_sweep(params: ArmParams | None = None, motor: DCMotorParams | None = None, engine: str = "analytic",
              dt_out: float = 2e-3, progress=None, rtol: float = 1e-5, atol: float = 1e-5, **options) -> Sweep:
    """Simulate case 3 through ``motor``'s up-and-down profile (default :func:`sweep_motor`).

    Parameters
    ----------
    params : ArmParams, optional
        Default :func:`light_params`.
    motor : DCMotorParams with a profile whose maximum is its turning point
    engine : {"analytic", "mujoco"}
    dt_out : float
        Output sample interval [s] (≥ ~20 samples per turn at 40 rad/s with the default).
    progress : callable, optional
        Receives the fraction of simulated time done.
    rtol, atol : float
        Solver tolerances (relative; absolute [rad, rad/s]). 1e-5 halves the cost of the engines'
        default 1e-6 and moves the binned branches by ~1e-6 (relative) on a capture sweep.
    **options
        Further engine options (``method``, …).
    """
    params = params or light_params()
    motor = motor or sweep_motor()
    if not isinstance(motor, DCMotorParams) or motor.profile is None:
        raise ParameterError("run_sweep needs a DCMotorParams with a voltage profile (see sweep_motor)")
    ts, vs = np.array(motor.profile).T
    top = int(np.argmax(vs))
    settle = float(ts[1]) if ts.size > 2 and vs[1] == vs[0] else float(ts[0])
    r = simulate("case3", "voltage", engine=engine, params=params, duration=float(ts[-1]), motor=motor,
                 dt_out=dt_out, progress=progress, rtol=rtol, atol=atol, **options)
    return Sweep(result=r, motor=motor, V=motor.voltages(r.t), t_top=float(ts[top]), settle=settle)


@dataclass
class Branch:
    """One branch binned by voltage; every array has shape (nb,) (NaN where a bin has no sample).

    Every mean is taken over whole turns of motor 2: those inside the bin, or, when the bin holds
    fewer than two turn starts, the one whole turn around the bin's middle sample (then ``voltage``
    may differ from the bin centre). At the paper's gravity a slow rotor's speed varies within a
    turn, so only whole turns give its mean.
    """

    voltage: np.ndarray      #: mean applied voltage over the averaging span [V]
    speed: np.ndarray        #: mean rotor speed [rad/s]
    turns: np.ndarray        #: whole turns averaged over [-]
    amplitude: np.ndarray    #: link-1 vibration amplitude, half the peak-to-peak of θ1 [rad]
    current: np.ndarray      #: mean armature current i2 [A]
    p_elec: np.ndarray       #: mean electrical power V·i2 [W]
    p_ohm: np.ndarray        #: mean resistive loss R·i2² [W]
    p_shaft: np.ndarray      #: mean shaft power of motor 2, kt·i2·θ̇M2 [W]
    p_friction: np.ndarray   #: mean power into friction, ka(θ̇1² + θ̇2²) + bv(θ̇M1² + θ̇M2²) [W]
    p_damping: np.ndarray    #: mean power into transmission damping, bs Σ(θ̇M − θ̇)² [W]
    p_motor1: np.ndarray     #: mean shaft power of motor 1 (the regulator), kt·i1·θ̇M1 [W]


@dataclass
class Branches:
    """Up and down branches on common voltage bins (centres ``V`` [V], width ``width`` [V])."""

    V: np.ndarray
    width: float
    up: Branch
    down: Branch
    engine: str = ""
    info: dict = field(default_factory=dict)


_NB = 11  # fields of a Branch


def _bin(t, x, i, V, params: ArmParams, motor: DCMotorParams, mask, lap) -> list:
    """Means of one bin over whole turns of motor 2 (``lap`` = turn number of every sample)."""
    idx = np.flatnonzero(mask)
    if idx.size < 3:
        return [np.nan] * _NB
    cross = idx[np.flatnonzero(np.diff(lap[idx]) != 0) + 1]
    if cross.size >= 2:  # the whole turns inside the bin
        a, b = cross[0], cross[-1]
    else:  # fewer: the one whole turn around the bin's middle sample
        mid = idx[idx.size // 2]
        allc = np.flatnonzero(np.diff(lap) != 0) + 1
        k = np.searchsorted(allc, mid)
        if k == 0 or k >= allc.size:
            return [np.nan] * _NB
        a, b = allc[k - 1], allc[k]
    s = np.arange(a, b + 1)
    tt = t[s]
    dur = tt[-1] - tt[0]
    if dur <= 0:
        return [np.nan] * _NB
    mean = (lambda y: float(np.trapezoid(y, tt) / dur))
    p = params
    xs, i1, i2 = x[s], i[s, 0], i[s, 1]
    dq, dm = xs[:, [1, 3]], xs[:, [5, 7]]
    dth = x[b, 6] - x[a, 6]
    return [mean(V[s]), float(dth / dur), float(dth / (2 * np.pi)), float(0.5 * np.ptp(x[idx, 0])), mean(i2),
            mean(V[s] * i2), mean(motor.R * i2 ** 2), mean(p.kt * i2 * dm[:, 1]),
            mean(p.ka * (dq ** 2).sum(1) + p.bv * (dm ** 2).sum(1)), mean(p.bs * ((dm - dq) ** 2).sum(1)),
            mean(p.kt * i1 * dm[:, 0])]


def bin_branches(sweep: Sweep, width: float = 0.5, V_range: tuple | None = None) -> Branches:
    """Bin a sweep into up and down branches on voltage bins of ``width`` [V].

    Samples before ``sweep.settle`` are dropped; samples up to ``sweep.t_top`` form the up branch,
    the later ones the down branch. ``V_range`` (V_a, V_b) [V] defaults to the profile's range.
    """
    if not (isinstance(width, (int, float)) and math.isfinite(width) and width > 0):
        raise ParameterError(f"bin width must be a finite number > 0 [V], got {width!r}")
    r, m = sweep.result, sweep.motor
    vs = np.array(m.profile)[:, 1]
    lo, hi = V_range or (float(vs.min()), float(vs.max()))
    edges = np.arange(lo, hi + 1e-9, width)
    centres = 0.5 * (edges[:-1] + edges[1:])
    t, x, i, V = r.t, r.x, r.current, sweep.V
    lap = np.floor(x[:, 6] / (2 * np.pi))
    live = t >= sweep.settle
    out = {}
    for name, leg in (("up", live & (t <= sweep.t_top)), ("down", live & (t > sweep.t_top))):
        rows = [_bin(t, x, i, V, r.params, m, leg & (V >= a) & (V < b), lap) for a, b in zip(edges[:-1], edges[1:])]
        cols = np.array(rows, float).T
        out[name] = Branch(*cols)
    return Branches(V=centres, width=float(width), up=out["up"], down=out["down"], engine=r.engine,
                    info={"wall_s": r.info.get("wall_s"), "rate_V_per_s": float(np.max(np.abs(np.diff(vs) / np.diff(
                        np.array(m.profile)[:, 0]))))})


def speed_at(branch: Branch, V) -> np.ndarray:
    """A branch's mean speed interpolated at voltages ``V`` (n,) [V] from its span voltages [rad/s].

    NaN outside the voltages the branch covers.
    """
    ok = np.isfinite(branch.voltage) & np.isfinite(branch.speed)
    if ok.sum() < 2:
        return np.full(np.shape(V), np.nan)
    order = np.argsort(branch.voltage[ok])
    vv, ww = branch.voltage[ok][order], branch.speed[ok][order]
    return np.interp(V, vv, ww, left=np.nan, right=np.nan)


def capture(br: Branches, threshold: float = 0.10, differ: float = 0.01, stall_slope: float = 0.5) -> dict:
    """The capture interval, the jump voltages and the stall speed of binned branches.

    Parameters
    ----------
    threshold : float
        The capture interval is the longest run of bins where down ≥ (1 + threshold) × up speed.
    differ : float
        Bins where the branches differ by more than this fraction are listed as ``differ_mask``.
    stall_slope : float
        The up branch stalls where its slope dΩ/dV falls below this fraction of its slope at the
        lowest quarter of the voltages (below the up jump).

    Both branches are compared at the bin centres (:func:`speed_at`).

    Returns
    -------
    dict
        ``up``, ``down`` (nb,) speeds at the bin centres [rad/s]; ``interval`` (V_a, V_b) [V] (bin edges; None if empty), ``width`` [V], ``max_ratio`` (down/up),
        ``differ_mask`` (nb,) bool (branches differ by > ``differ``), ``resolved`` (nb,) bool (both
        branches' averaging spans centred within one bin width of the bin: a turn is short against
        the sweep), ``lowest_resolved_V`` [V], ``max_rel_diff`` (over resolved bins), ``jump_up_V`` / ``jump_down_V`` [V] (largest
        speed step of each branch, with ``jump_up`` / ``jump_down`` [rad/s]; None without capture), ``stall_speed``
        [rad/s] (mean up speed over the stall bins), ``stall_V`` (V_a, V_b) [V], ``peak_amplitude_V`` [V].
    """
    V = br.V
    up, dn = speed_at(br.up, V), speed_at(br.down, V)
    ok = np.isfinite(up) & np.isfinite(dn) & (np.abs(up) > 1e-9)
    resolved = ok & (np.abs(br.up.voltage - V) <= br.width) & (np.abs(br.down.voltage - V) <= br.width)
    ratio = np.where(ok, dn / np.where(ok, up, 1.0), np.nan)
    cap = ok & (ratio >= 1 + threshold)
    best, cur, best_span = 0, 0, None
    for k, c in enumerate(cap):
        cur = cur + 1 if c else 0
        if cur > best:
            best, best_span = cur, (k - cur + 1, k)
    h = br.width / 2
    interval = None if best_span is None else (float(V[best_span[0]] - h), float(V[best_span[1]] + h))
    rel = np.where(ok, np.abs(ratio - 1), np.nan)
    dup, ddn = np.diff(up), np.diff(dn)
    ju = int(np.nanargmax(dup)) if interval is not None and np.any(np.isfinite(dup)) else None
    jd = int(np.nanargmax(ddn)) if interval is not None and np.any(np.isfinite(ddn)) else None
    out = {"up": up, "down": dn, "interval": interval, "width": 0.0 if interval is None else interval[1] - interval[0],
           "max_ratio": float(np.nanmax(ratio)) if np.any(ok) else np.nan, "differ_mask": ok & (rel > differ),
           "resolved": resolved, "lowest_resolved_V": float(V[resolved].min()) if resolved.any() else None,
           "max_rel_diff": float(np.max(rel[resolved])) if resolved.any() else np.nan,
           "jump_up_V": None if ju is None else float(V[ju] + h), "jump_up": None if ju is None else float(dup[ju]),
           "jump_down_V": None if jd is None else float(V[jd] + h),
           "jump_down": None if jd is None else float(ddn[jd]),
           "peak_amplitude_V": float(V[np.nanargmax(br.up.amplitude)]) if np.any(np.isfinite(br.up.amplitude))
           else None}
    stall = None
    if ju is not None:
        slope = np.gradient(up, V)
        below = np.flatnonzero(np.isfinite(slope) & (np.arange(V.size) <= ju))
        if below.size >= 8:
            ref = float(np.nanmedian(slope[below[: max(2, below.size // 4)]]))
            sb = below[slope[below] < stall_slope * ref]
            sb = sb[sb > below.size // 4]
            if sb.size:
                stall = sb
    out["stall_speed"] = None if stall is None else float(np.mean(up[stall]))
    out["stall_V"] = None if stall is None else (float(V[stall[0]] - h), float(V[stall[-1]] + h))
    return out




def summarise(sweep: Sweep, width: float = 0.5) -> dict:
    """Scalars of one sweep for maps: capture, jumps, hysteresis width, stall speed, peak amplitude.

    Returns
    -------
    dict
        ``capture_V`` (V_a, V_b) or None [V], ``capture_width`` [V] (down ≥ 10 % faster),
        ``hysteresis_V`` = jump_up_V − jump_down_V [V] (0 without capture), ``jump_up_V``,
        ``jump_down_V`` [V], ``stall_speed`` [rad/s], ``peak_amplitude`` [rad], ``max_ratio`` [-],
        ``wall_s`` [s] of the simulation.
    """
    br = bin_branches(sweep, width)
    c = capture(br)
    hyst = (c["jump_up_V"] - c["jump_down_V"]) if c["interval"] is not None else 0.0
    return {"capture_V": c["interval"], "capture_width": c["width"], "hysteresis_V": float(hyst),
            "jump_up_V": c["jump_up_V"], "jump_down_V": c["jump_down_V"], "stall_speed": c["stall_speed"],
            "peak_amplitude": float(np.nanmax(br.up.amplitude)), "max_ratio": c["max_ratio"],
            "wall_s": sweep.result.info.get("wall_s")}


def sweep_summary(params: ArmParams, motor: DCMotorParams, width: float = 0.5, engine: str = "analytic") -> dict:
    """:func:`run_sweep` then :func:`summarise` (a picklable unit of work for a process pool)."""
    return summarise(run_sweep(params, motor, engine=engine), width)
