"""The Sommerfeld effect of the voltage-driven unbalanced link (issue 12): profiles, branches, theory.

Default tests are cheap consequences of the claims; the full 200 s up-and-down sweeps on both
engines are ``slow`` (run with ``-m slow``).
"""

import math

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.cli import run
from flexarm_mj.studies import sommerfeld as S
from flexarm_mj.studies import sommerfeld_theory as ST
from flexarm_mj.model.cases import Case, RegulateLink1Reference
from flexarm_mj.hardware.motor import DCMotorParams

# ---------------------------------------------------------------- voltage profiles


def test_profile_interpolates_holds_and_matches_vectorised():
    m = DCMotorParams(profile=((1.0, 2.0), (3.0, 10.0), (5.0, -4.0)), V_max=10.0)
    assert m.voltage(0.0) == 2.0 and m.voltage(1.0) == 2.0 and m.voltage(9.0) == -4.0
    assert m.voltage(2.0) == pytest.approx(6.0) and m.voltage(4.0) == pytest.approx(3.0)
    t = np.linspace(-1.0, 7.0, 97)
    assert np.allclose(m.voltages(t), [m.voltage(float(ti)) for ti in t], rtol=0, atol=1e-12)
    # no profile: the ramp as before, clipped to V_max
    r = DCMotorParams(V=30.0, ramp=2.0, V_max=12.0)
    assert r.voltage(0.5) == 7.5 and r.voltage(5.0) == 12.0
    assert np.allclose(r.voltages([0.5, 5.0]), [7.5, 12.0])
    assert isinstance(m.profile, tuple) and m.replace(R=2.0).profile == m.profile


@pytest.mark.parametrize("profile, match", [
    (((0, 0),), "at least two"),
    (((0, 0), (0, 5)), "strictly increasing"),
    (((2, 0), (1, 5)), "strictly increasing"),
    (((0, 0), (math.nan, 5)), "finite"),
    (((0, 0), (1, math.inf)), "finite"),
    (((0, 0), (1, 25)), "exceeds V_max"),
    (((0, 0), (1, -25)), "exceeds V_max"),
    (((-1, 0), (1, 5)), ">= 0"),
    (((0, 0), (1, 2, 3)), "pair"),
    (((0, 0), ("1", 2)), "pair"),
    (((0, 0), (True, 2)), "pair"),
    (5, "sequence"),
])
def test_bad_profiles_raise_parameter_error(profile, match):
    with pytest.raises(fm.ParameterError, match=match):
        DCMotorParams(profile=profile)


@pytest.mark.parametrize("args", [
    ["case3", "--voltage-profile", "0:0,60:34"],                  # beyond the default V_max = 24 V
    ["case3", "--voltage-profile", "0:0,60:x"],
    ["case3", "--voltage-profile", "5:0,2:10"],
    ["case3", "--voltage-profile", "0:0"],
    ["case3", "--voltage-profile", "0:0,1:nan"],
    ["case3", "--voltage-profile", "0:0,60:34", "--v-max", "-3"],
    ["case2", "--voltage-profile", "0:0,60:10"],                  # case 2 has no voltage-driven motor
])
def test_cli_bad_profile_exit_2_one_line_nothing_written(tmp_path, capsys, args):
    out = tmp_path / "out"
    code = run.main([*args, "--engine", "analytic", "--out", str(out), "--quiet", "--duration", "0.1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("flexarm_mj.run: error:"), err
    assert not out.exists()


def test_cli_profile_reaches_the_motor(tmp_path, monkeypatch):
    seen = {}

    def fake(case, ctrl, **kw):
        seen.update(kw)
        raise fm.SimulationError("stop here")

    monkeypatch.setattr(fm, "simulate", fake)
    code = run.main(["case3", "--voltage-profile", "0:0,10:30", "--v-max", "30", "--engine", "analytic",
                     "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 1 and seen["motor"].profile == ((0.0, 0.0), (10.0, 30.0)) and seen["motor"].V_max == 30.0


# ---------------------------------------------------------------- Table 1 damping: no capture


def test_table1_damping_branches_coincide_and_follow_friction():
    """Friction-dominated (ka = 6): the up and down branches agree within 1 % and the speed is the
    friction-only kt(V − keΩ)/R = (ka + bv)Ω, on every bin the rotor resolves (a turn short
    against the sweep)."""
    p = ST.table1_params()
    sw = S.run_sweep(p, ST.sweep_motor(V_hi=34.0, rate=1.0, settle=2.0))
    br = S.bin_branches(sw, width=1.0)
    c = S.capture(br)
    assert c["interval"] is None and c["jump_up_V"] is None
    assert c["lowest_resolved_V"] is not None and c["lowest_resolved_V"] <= 15.0
    assert c["max_rel_diff"] < 0.01
    for b in (br.up, br.down):
        ok = c["resolved"] & np.isfinite(b.speed)
        w0 = ST.friction_only_speed(p, sw.motor, b.voltage[ok])
        assert ok.sum() >= 12 and np.max(np.abs(b.speed[ok] / w0 - 1)) < 0.01
        assert np.nanmax(b.amplitude[ok]) < 0.01  # link 1 stays put


# ---------------------------------------------------------------- the lightly damped arm


def test_resonance_of_regulated_link1_from_the_closed_loop():
    res = ST.resonance()
    # the regulator stiffens link 1: its mode is well above the clamped-motor one (≈ √(ks/I))
    assert res["omega_clamped_mean"] == pytest.approx(res["omega_rigid"], rel=0.05)
    assert res["omega_mean"] > 1.25 * res["omega_clamped_mean"]
    assert 0 < res["zeta_mean"] < 0.1 and res["omega_min"] <= res["omega_mean"] <= res["omega_max"]


def _hold(p, V, speed, duration=3.0):
    """A run at constant V from the linearised branch state at ``speed``; mean speed and amplitude after 1 s."""
    m = DCMotorParams(V=V, ramp=0.0, V_max=34.0, i_max=40.0)
    case = Case("case3", "held voltage", RegulateLink1Reference(math.pi / 3), x0=tuple(ST.forced_state(p, m, speed)))
    r = fm.simulate(case, "voltage", params=p, motor=m, duration=duration, dt_out=2e-3, rtol=1e-5, atol=1e-5)
    k = r.t >= 1.0
    return ((r.x[k, 6][-1] - r.x[k, 6][0]) / (r.t[k][-1] - r.t[k][0]), 0.5 * np.ptp(r.x[k, 0]))


def test_light_damping_two_stable_speeds_at_one_voltage():
    """The cheap consequence of hysteresis: at 27.5 and 29 V (1.5 V apart) a rotor started on the
    captured branch stays near the resonance with link 1 vibrating hard, one started above it stays
    ≥ 10 % faster with a calm link 1; the captured speed is within 10 % of the linearised resonance."""
    p = ST.light_params()
    res = ST.resonance(p)
    for V in (27.5, 29.0):
        w_lo, a_lo = _hold(p, V, 25.8)
        w_hi, a_hi = _hold(p, V, 31.0)
        assert w_hi >= 1.10 * w_lo, (V, w_lo, w_hi)
        assert a_lo > 2.0 * a_hi, (V, a_lo, a_hi)
        assert abs(w_lo / res["omega_mean"] - 1) < 0.10, (V, w_lo, res["omega_mean"])


def test_quasi_static_construction_is_bistable_near_the_resonance():
    p = ST.light_params()
    q = ST.quasi_static(p, V=np.arange(20.0, 34.01, 0.25), W=np.linspace(1.0, 50.0, 981), n_theta=8)
    res = ST.resonance(p)
    assert q["bistable"] is not None and q["bistable"][1] - q["bistable"][0] >= 1.0
    pts = q["points"]
    unstable = pts["speed"][~pts["stable"]]
    assert unstable.size and np.all(np.abs(unstable / res["omega_mean"] - 1) < 0.15)
    # below the resonance one stable speed, a little under the friction-only one (the drag adds)
    w = ST.friction_only_speed(p, ST.sweep_motor(), 20.0)
    first = pts["speed"][pts["V"] == 20.0]
    assert first.size == 1 and 0.9 * w < first[0] < w


def test_table1_damping_has_no_bistability_in_theory():
    p = ST.table1_params()
    q = ST.quasi_static(p, V=np.arange(0.0, 34.01, 0.5), W=np.linspace(0.05, 10.0, 996), n_theta=8)
    assert q["bistable"] is None
    pts = q["points"]
    w0 = ST.friction_only_speed(p, ST.sweep_motor(), pts["V"])
    assert np.allclose(pts["speed"][pts["V"] > 0], w0[pts["V"] > 0], rtol=0.01)


def test_sweep_helpers_reject_bad_input():
    with pytest.raises(fm.ParameterError):
        ST.sweep_motor(rate=0.0)
    with pytest.raises(fm.ParameterError):
        ST.sweep_motor(V_hi=1.0, V_lo=2.0)
    with pytest.raises(fm.ParameterError, match="profile"):
        S.run_sweep(ST.light_params(), DCMotorParams())


# ---------------------------------------------------------------- the full sweeps (slow)


@pytest.fixture(scope="module")
def light_sweep():
    return S.run_sweep(ST.light_params(), ST.sweep_motor())  # 0 → 34 → 0 V at 0.34 V/s, 205 s


@pytest.mark.slow
def test_light_damping_full_sweep_must_show(light_sweep):
    br = S.bin_branches(light_sweep, 0.5)
    c = S.capture(br)
    res = ST.resonance(light_sweep.result.params)
    assert c["interval"] is not None and c["width"] >= 1.0                # down ≥ 10 % faster over ≥ 1 V
    a, b = c["interval"]
    assert a <= c["peak_amplitude_V"] <= b                                 # vibration peaks in the capture
    assert abs(res["omega_mean"] / c["stall_speed"] - 1) < 0.10            # resonance ≈ stall speed
    assert c["jump_down_V"] < c["jump_up_V"]                               # hysteresis
    below = (br.V < a - 2.0) & (br.V >= 5.0)  # under 5 V a turn lasts ≥ 1 s: gravity's within-turn swing
    assert np.nanmax(np.abs(c["down"][below] / c["up"][below] - 1)[c["resolved"][below]]) < 0.01


@pytest.mark.slow
def test_mujoco_branches_match_analytic(light_sweep):
    mj = S.run_sweep(ST.light_params(), light_sweep.motor, engine="mujoco")
    ca, cm = S.capture(S.bin_branches(light_sweep, 0.5)), S.capture(S.bin_branches(mj, 0.5))
    V = S.bin_branches(light_sweep, 0.5).V
    outside = (V < ca["jump_down_V"] - 0.5) | (V > ca["jump_up_V"] + 0.5) | \
              ((V > ca["jump_down_V"] + 0.5) & (V < ca["jump_up_V"] - 0.5))
    for br in ("up", "down"):
        ok = outside & np.isfinite(ca[br]) & np.isfinite(cm[br])
        assert ok.sum() > 40 and np.max(np.abs(cm[br][ok] / ca[br][ok] - 1)) < 0.01


@pytest.mark.parametrize("L", [0.0, 1e-3])
def test_voltage_drive_batch_currents_equal_pointwise(L):
    m = DCMotorParams(L=L, i_max=5.0, V_max=30.0, profile=((0, 0), (2, 30), (4, 10)))
    law = fm.make_controller("voltage", ST.light_params(), motor=m)
    rng = np.random.default_rng(12)
    t = np.array([0.0, 0.5, 1.7, 3.1, 9.0])
    X = rng.normal(size=(5, 8)) * [0.1, 1, 3, 30, 0.1, 1, 3, 30] + [1, 0, 0, 0, 1, 0, 0, 0]
    Z = rng.normal(size=(5, law.n_states)) * 4
    Xr = fm.get_case("case3").reference.values(t)
    U = law.currents(t, X, Z, Xr)
    assert U.shape == (5, 2)
    assert np.allclose(U, [law.current(ti, xi, zi, xr) for ti, xi, zi, xr in zip(t, X, Z, Xr)], rtol=1e-12, atol=1e-9)


def test_cli_help_lists_the_profile_flags():
    text = run.build_parser().format_help()
    assert "--voltage-profile" in text and "--v-max" in text
