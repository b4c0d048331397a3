"""fm.analyze: closed-loop poles, modes and per-motor margins, checked against independent linear algebra
and against the nonlinear simulation."""

import collections
import copy
import dataclasses
import math

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model import dynamics
from flexarm_mj.model.symbolic import arm_jacobian
from flexarm_mj.analysis.loop import LOOPS, registered
from flexarm_mj.analysis.loop_margins import disk_margin, loop_margins
from flexarm_mj.model.cases import get_case

POSE = (math.pi / 3, math.pi / 2, math.pi / 3, math.pi / 2)


def test_pd_case1_poles_are_eig_of_A_minus_BK_at_the_settled_equilibrium():
    r = fm.analyze("case1", "pd")
    law = fm.make_controller("pd", get_case("case1").default_params())
    xr = get_case("case1").reference.value(20.0)
    x = r.x_op
    # the equilibrium: f(x, u(x)) = 0 with the law's current (a PD sags under gravity)
    u = law.current(20.0, x, np.zeros(0), xr)
    p = get_case("case1").default_params()
    assert np.max(np.abs(dynamics.f(0.0, x, u, p))) < 1e-6
    assert abs(x[0] - xr[0]) > 1e-3                  # it did sag: not the reference itself
    A, B = arm_jacobian(x, u, p)
    want = np.linalg.eigvals(A - B @ law.K)
    got = r.poles
    assert got.shape == want.shape == (8,)
    # every pole matched to its nearest, to 1e-6 relative
    for w in want:
        assert np.min(np.abs(got - w)) <= 1e-6 * abs(w)
    assert r.stable and not r.discrete and r.poles_z is None
    assert {m.group for m in r.modes} <= {"link", "motor", "deflection", "controller"}
    assert all(m.frequency_hz >= 0 and -1 <= m.damping <= 1 for m in r.modes)


def test_pd_case1_settles_where_analyze_linearises():
    """The equilibrium is the one the simulation settles to (not the reference)."""
    r = fm.analyze("case1", "pd")
    res = fm.simulate("case1", "pd", duration=12.0, dt_out=0.5)
    assert np.max(np.abs(res.x[-1] - r.x_op)) < 1e-4


def test_margins_of_a_known_loop():
    """L(s) = 2/(s + 1)³: phase crossover at ω = √3 where |L| = 1/4, so the upper gain margin is 4 (12.04 dB)."""
    A = np.array([[-1.0, 1, 0], [0, -1, 1], [0, 0, -1]])
    b = np.array([0.0, 0, 1])
    k = np.array([2.0, 0, 0])
    m = loop_margins(A, b, k)
    assert m.gain_db[0] == -math.inf
    assert m.gain_db[1] == pytest.approx(20 * math.log10(4.0), abs=1e-6)
    wc = math.sqrt(2.0 ** (2 / 3) - 1)                 # |L(jw)| = 1
    pm = 180 - 3 * math.degrees(math.atan(wc))
    assert m.phase_deg == pytest.approx(pm, abs=1e-6)
    assert m.delay_s == pytest.approx(math.radians(pm) / wc, rel=1e-6)
    assert m.crossover_hz == pytest.approx(wc / (2 * math.pi), rel=1e-6)
    assert m.sensitivity_peak > 1 and m.complementary_peak > 0


@pytest.mark.slow
def test_lab_with_delay_and_velocity_filter():
    """With the one-sample delay the loop has the held command as states; stable, finite margins
    (slow: the delay design's search takes ~2 s)."""
    r = fm.analyze("case1", "lab", delay=True)
    assert np.all(np.abs(r.poles_z) < 1.0)
    assert any("computation delay (the held command" in n for n in r.notes)
    for name in LOOPS:
        assert 0 < r.margins[name]["gain_db"][1] < math.inf and r.margins[name]["delay_s"] > 0


def test_disk_margin_of_known_loops():
    """L = k/s: S − T = (s − k)/(s + k) has |·| = 1, so α = 2 (any gain, ±90°); two such loops,
    decoupled, the same; coupling them makes it smaller."""
    d = disk_margin(np.zeros((1, 1)), np.eye(1), np.array([[3.0]]))
    assert d["alpha"] == pytest.approx(2.0, rel=1e-9)
    assert d["gain_db"] == (-math.inf, math.inf) and d["phase_deg"] == pytest.approx(90.0)
    assert disk_margin(np.zeros((2, 2)), np.eye(2), np.diag([3.0, 5.0]))["alpha"] == pytest.approx(2.0, rel=1e-9)
    coupled = disk_margin(np.zeros((2, 2)), np.eye(2), np.array([[3.0, 2.5], [-2.5, 3.0]]))
    assert coupled["alpha"] < 1.9 and coupled["gain_db"][1] < math.inf


def _lab(**options):
    """The static lab law (the filtered-difference LQR, ``structure="static"``) at rest at the case-1
    pose (no start motion), limits raised so the run stays linear."""
    options.setdefault("structure", "static")
    case = get_case("case1")
    law = fm.make_controller("lab", case.default_params(), reference=case.reference, start_pose=POSE, **options)
    law.drive = law.drive.replace(i_max=1e4, V_max=1e6)     # the design (K) is kept
    return law


@pytest.mark.parametrize("structure", ["static", "integral"])
def test_lab_poles_inside_unit_circle_and_margins_positive_finite(structure):
    r = fm.analyze("case1", "lab", structure=structure)
    assert r.discrete and r.period == pytest.approx(1e-3)
    assert np.all(np.abs(r.poles_z) < 1.0)
    assert np.allclose(np.exp(r.poles * r.period), r.poles_z)
    for name in LOOPS:
        m = r.margins[name]
        lo, hi = m["gain_db"]
        assert 0 < hi < math.inf and lo < 0
        assert 0 < m["phase_deg"] < 180 and 0 < m["delay_s"] < math.inf and m["crossover_hz"] > 0
        assert 1 <= r.sensitivity_peak[name] < math.inf and 0 < r.complementary_peak[name] < math.inf
    assert any(("velocity estimate" if structure == "static" else "Kalman filter") in n for n in r.notes)


def test_lab_margins_agree_with_python_control_and_eigenvalues():
    """The phase margin equals the phase at an exact root of |L| = 1 on the same sampled loop, and
    python-control's (``stability_margins(method="frd")``) to its grid's accuracy; the gain bound is where the eigenvalues of A − g b k leave the unit circle.

    (python-control's default polynomial method gives gm 1.60 and pm 74.0° on motor 1's loop here,
    while A − 8 b k is stable: the coefficients of these loops span too many decades; its "frd"
    method misses the phase crossover at the Nyquist frequency. Hence the eigenvalue check.)
    """
    import control
    from scipy.optimize import brentq

    r = fm.analyze("case1", "lab", encoder_counts=None)
    for name in LOOPS:
        A, b, k = r.open_loops[name]
        L = control.ss(A, b[:, None], k[None, :], 0, r.period)
        _, pm, *_ = control.stability_margins(L, returnall=True, method="frd")
        # python-control's "frd" reads the crossover off its own frequency grid: 1.07e-3° off on the
        # 22-state integral loop; the exact root of |L(e^{jωh})| = 1 below agrees to 1e-9°.
        assert np.min(np.abs(np.atleast_1d(pm) - r.margins[name]["phase_deg"])) < 1e-2
        n, h = A.shape[0], r.period
        Lz = lambda w: k @ np.linalg.solve(np.exp(1j * w * h) * np.eye(n) - A, b)
        ws = np.logspace(-1, np.log10(np.pi / h), 4000)
        mag = np.array([abs(Lz(w)) for w in ws]) - 1
        roots = [brentq(lambda w: abs(Lz(w)) - 1, ws[i], ws[i + 1], xtol=1e-14)
                 for i in np.flatnonzero(np.diff(np.sign(mag)))]
        exact = [(180 + np.degrees(np.angle(Lz(w)))) % 360 for w in roots]
        assert np.min(np.abs(np.array(exact) - r.margins[name]["phase_deg"])) < 1e-6, (exact, r.margins[name])
        g = 10 ** (r.margins[name]["gain_db"][1] / 20)
        radius = [np.abs(np.linalg.eigvals(A - f * g * np.outer(b, k))).max() for f in (0.999, 1.001)]
        assert radius[0] < 1.0 < radius[1]


@pytest.mark.parametrize("motor", [1, 2])
def test_simulation_brackets_the_lab_gain_margin(motor):
    """Motor i's feedback current scaled by 0.95·GM stays stable, by 1.05·GM diverges.

    Why the lab loop: a continuous full-state LQR (pd) has no finite upper gain margin; the
    sampled lab loop has (its hold and current loop). Why ideal sensors here: with encoders the
    loop's growing mode at 1.05·GM (42 Hz) e-folds in 1.2 s under a quantisation chatter floor,
    5 s runs (that version is marked slow, below); without them it is the Nyquist-frequency mode,
    e-folding in 10 ms, and 0.95·GM decays as clearly. The drive's limits are raised (the design kept) so that
    the run is the linear loop the margin describes.
    """
    law = _lab(encoder_counts=None)
    r = fm.analyze("case1", law)
    gm = 10 ** (r.margins[f"motor{motor}"]["gain_db"][1] / 20)
    assert 1.5 < gm < 100
    x0 = r.x_op.copy()
    x0[0] += 1e-4
    x0[4] += 1e-4
    case = dataclasses.replace(get_case("case1"), x0=tuple(x0))
    i = motor - 1

    def scaled(g):
        s = copy.copy(law)

        def command(k, t, xhat, run):
            u = np.array(law.command(k, t, xhat, run), float)
            uff = law.planned(k)[1]
            u[i] = uff[i] + g * (u[i] - uff[i])          # the feedback part only: the loop's gain
            return u
        s.command = command
        return s

    rms = {}
    for f in (0.95, 1.05):
        res = fm.simulate(case, scaled(f * gm), duration=0.6, dt_out=0.001)
        v = res.x[-100:, [1, 3, 5, 7]]
        rms[f] = float(np.sqrt((v ** 2).mean()))
    assert rms[0.95] < 1e-4          # decayed from ~1e-2 rad/s
    assert rms[1.05] > 1.0           # grew


@pytest.mark.slow
@pytest.mark.parametrize("motor", [1, 2])
def test_simulation_brackets_the_lab_gain_margin_with_encoders(motor):
    """As the lab loop runs (encoders, 10 Hz velocity filter): 0.95·GM decays to the quantisation
    floor, 1.05·GM keeps growing (its 42 Hz mode e-folds in ~1.2 s, hence 5 s runs: slow)."""
    law = _lab()
    r = fm.analyze("case1", law)
    gm = 10 ** (r.margins[f"motor{motor}"]["gain_db"][1] / 20)
    x0 = r.x_op.copy()
    x0[0] += 1e-2
    x0[4] += 1e-2
    case = dataclasses.replace(get_case("case1"), x0=tuple(x0))
    i = motor - 1

    def scaled(g):
        s = copy.copy(law)

        def command(k, t, xhat, run):
            u = np.array(law.command(k, t, xhat, run), float)
            uff = law.planned(k)[1]
            u[i] = uff[i] + g * (u[i] - uff[i])
            return u
        s.command = command
        return s

    rms = {}
    for f in (0.95, 1.05):
        v = fm.simulate(case, scaled(f * gm), duration=5.0, dt_out=0.001).x[1:, [1, 3, 5, 7]]
        w = np.sqrt((v.reshape(10, -1, 4) ** 2).mean(axis=1)).max(axis=1)       # per 0.5 s window
        rms[f] = (w[0], w[-1])
    assert rms[0.95][1] < 0.1 * rms[0.95][0]
    assert rms[1.05][1] > 1.5 * rms[1.05][0]


@pytest.mark.parametrize("motor", [pytest.param(1, marks=pytest.mark.slow), 2])
def test_simulation_brackets_the_lab_delay_margin_in_whole_samples(motor):
    """floor(delay margin / h) extra samples of delay on motor i's feedback stay stable, ceil(...) grow.

    On a sampled loop a delay of n samples is z⁻ⁿ = e^{−jωnh} on the unit circle, so the
    continuous-time delay margin is exact for whole samples. Ideal sensors and raised limits as
    in the gain bracket (motor 1: 3.99 samples, its 4-sample run grows slowly and needs 1.5 s,
    marked slow; motor 2: 1.78).
    """
    law = _lab(encoder_counts=None)
    r = fm.analyze("case1", law)
    d = r.margins[f"motor{motor}"]["delay_s"] / r.period
    assert 1 < d < 10 and d % 1 > 0.05
    x0 = r.x_op.copy()
    x0[0] += 1e-4
    x0[4] += 1e-4
    case = dataclasses.replace(get_case("case1"), x0=tuple(x0))
    i = motor - 1

    def delayed(n):
        s = copy.copy(law)
        fifo = collections.deque([0.0] * n)

        def command(k, t, xhat, run):
            u = np.array(law.command(k, t, xhat, run), float)
            uff = law.planned(k)[1]
            fifo.append(u[i] - uff[i])          # the feedback part, n samples late
            u[i] = uff[i] + fifo.popleft()
            return u
        s.command = command
        return s

    rms = {}
    for n in (math.floor(d), math.ceil(d)):
        v = fm.simulate(case, delayed(n), duration=1.5 if motor == 1 else 0.6, dt_out=0.001).x[:, [1, 3, 5, 7]]
        rms[n] = (float(np.sqrt((v[:100] ** 2).mean())), float(np.sqrt((v[-100:] ** 2).mean())))
    first, last = rms[math.floor(d)]
    assert last < 1e-3 * first                  # decays
    first, last = rms[math.ceil(d)]
    assert last > 1.5 * first                   # grows


@pytest.mark.parametrize("name,case", registered())
def test_every_registered_controller_and_case(name, case):
    try:
        r = fm.analyze(case, name)
    except fm.ParameterError as exc:
        msg = str(exc)
        assert "\n" not in msg and len(msg) > 20
        return
    assert r.stable
    assert set(r.margins) == {*LOOPS, "disk"}
    assert 0 < r.margins["disk"]["alpha"] < math.inf
    for key, m in r.margins.items():
        assert set(m) == {"gain_db", "phase_deg", "delay_s", "crossover_hz"} | ({"alpha"} if key == "disk" else set())
        assert m["gain_db"][0] < 0 < m["gain_db"][1]
    if case == "case2":
        assert len(r.frozen) == len(r.at) > 1


def test_no_linear_analysis_is_a_parameter_error():
    with pytest.raises(fm.ParameterError, match="no operating point"):
        fm.analyze("case3", "voltage")
    with pytest.raises(fm.ParameterError, match="saturated at the operating point: motor 1"):
        fm.analyze("case1", "pd", current_limit=5.0)
    r = fm.analyze("case1", "pd", current_limit=50.0)     # unsaturated at its equilibrium: the pd's loop
    assert np.allclose(np.sort_complex(r.poles), np.sort_complex(fm.analyze("case1", "pd").poles))
    with pytest.raises(fm.ParameterError, match="at must be"):
        fm.analyze("case2", "pd", at=[-1.0])


def test_paper_gain_on_corrected_model_is_reported_unstable():
    r = fm.analyze("case1", "pd", gain="paper")
    assert not r.stable
    assert math.isnan(r.margins["motor1"]["phase_deg"])



def test_robustness_rows_vary_the_plant_not_the_design():
    from flexarm_mj.analysis.loop_robustness import robustness, table

    rows = robustness("case1", "pd", names=("M2",))
    assert [(r["parameter"], r["factor"]) for r in rows] == [("M2", 0.7), ("M2", 1.0), ("M2", 1.3)]
    nominal = fm.analyze("case1", "pd")
    assert rows[1]["margins"]["motor2"]["phase_deg"] == pytest.approx(nominal.margins["motor2"]["phase_deg"])
    # a heavier link 2 on the same gains: a slower least-damped mode
    assert rows[0]["least_damped_hz"] > rows[1]["least_damped_hz"] > rows[2]["least_damped_hz"]
    assert all(r["stable"] for r in rows)
    assert table(rows).count("\n") == 4
    with pytest.raises(fm.ParameterError, match="unknown parameter"):
        robustness("case1", "pd", names=("nope",))


def test_least_damped_mode_matches_a_small_step_response():
    """The lab loop's least-damped mode (27.7 Hz, ζ = 0.062 with the encoders' filter) is what a
    small step of link 2 rings at: a damped cosine fitted to θ̇2 over 30–400 ms agrees to 2 % in
    frequency and 10 % in damping (measured: 27.60 Hz, ζ 0.0618)."""
    from scipy.optimize import curve_fit

    from flexarm_mj.analysis.loop_robustness import least_damped

    law = _lab()
    r = fm.analyze("case1", law)
    hz, zeta = least_damped(r)
    x0 = r.x_op.copy()
    x0[2] += 1e-3
    x0[6] += 1e-3
    res = fm.simulate(dataclasses.replace(get_case("case1"), x0=tuple(x0)), law, duration=0.45, dt_out=5e-4)
    t, y = res.t, res.x[:, 3]
    m = (t > 0.03) & (t < 0.4)

    def ring(t, a, s, w, ph, c):
        return a * np.exp(-s * t) * np.cos(w * t + ph) + c

    w0 = 2 * np.pi * hz
    p, _ = curve_fit(ring, t[m], y[m], p0=[y[m].max(), zeta * w0, w0 * np.sqrt(1 - zeta ** 2), 0.0, 0.0], maxfev=20000)
    wn = math.hypot(p[1], p[2])
    assert wn / (2 * np.pi) == pytest.approx(hz, rel=0.02)
    assert p[1] / wn == pytest.approx(zeta, rel=0.10)


def test_margin_table_for_the_paper_report():
    from flexarm_mj.analysis.loop_report import margin_rows, margin_table

    rows = margin_rows([("pd", "case1")])
    assert [r["loop"] for r in rows] == list(LOOPS)
    assert rows[0]["phase_deg"] == pytest.approx(fm.analyze("case1", "pd").margins["motor1"]["phase_deg"])
    text = margin_table(rows)
    assert text.count("\n") == 3 and "| pd | case1 | motor2 | −inf / +inf |" in text


@pytest.mark.parametrize("name,case", [("pd", "case1"), ("lab", "case1"), ("pid_ff", "case2")])
def test_gain_bounds_equal_a_brute_force_eigenvalue_scan(name, case):
    """The bounds from the phase crossovers equal those of scanning g over ±80 dB (0.02 decade) and
    bisecting the eigenvalues of A − g b k (measured equal on every registered controller × case)."""
    from flexarm_mj.analysis.loop_margins import scan_gain_interval

    r = fm.analyze(case, name)
    for f in (r.frozen or (r,)):
        for loop, (A, b, k) in f.open_loops.items():
            lo, hi = scan_gain_interval(A, b, k, f.period)
            want = (20 * math.log10(lo) if lo > 0 else -math.inf, 20 * math.log10(hi) if math.isfinite(hi) else math.inf)
            got = f.margins[loop]["gain_db"]
            for g, w in zip(got, want):
                assert g == w or abs(g - w) < 1e-3
