"""A newcomer's first hour (issue 22): commands that leave each other's outputs in place, README
statements checked against the code and runs, the example sweep spec, the MJCF in other parsers."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.cli import run

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir() if p.is_file()}


def test_two_commands_into_one_folder_leave_the_first_in_place(tmp_path):
    """Two controllers, one folder: the second command adds its files and touches none of the first's."""
    common = ["case1", "--engine", "analytic", "--duration", "0.3", "--rerun", "--quiet", "--out", str(tmp_path)]
    assert run.main([*common, "--controller", "pd"]) == 0
    first = _digests(tmp_path)
    assert {"case1_T0.3_corrected_pd_analytic.npz", "case1_T0.3_corrected_pd_analytic_summary.json",
            "case1_T0.3_corrected_pd_analytic.rrd"} <= set(first)
    assert run.main([*common, "--controller", "gc"]) == 0
    second = _digests(tmp_path)
    assert {k: second[k] for k in first} == first            # every earlier file still there, byte for byte
    new = set(second) - set(first)
    assert {"case1_T0.3_corrected_gc_analytic.npz", "case1_T0.3_corrected_gc_analytic_summary.json",
            "case1_T0.3_corrected_gc_analytic.rrd"} <= new
    s1 = json.loads((tmp_path / "case1_T0.3_corrected_pd_analytic_summary.json").read_text())
    s2 = json.loads((tmp_path / "case1_T0.3_corrected_gc_analytic_summary.json").read_text())
    assert [r["controller"] for r in s1["runs"]] == ["pd"] and [r["controller"] for r in s2["runs"]] == ["gc"]


@pytest.mark.parametrize("extra", [[], ["--noise", "1"], ["--seed", "3"], ["--rate", "500"], ["--delay"],
                                   ["--duration", "5"], ["--engine", "mujoco"], ["--ideal-current-loop"],
                                   ["--encoder-counts", "none"]])
def test_output_names_differ_with_every_physics_setting(extra):
    """Each flag that changes a run changes the output stem (the default stem is the README's)."""
    def stem(argv):
        args = run.build_parser().parse_args(argv)
        changes = {k: getattr(args, k) for k in ("L2", "M2") if getattr(args, k) is not None}
        return run.run_stem(run.output_name(args, fm.get_case(args.case), changes), args)

    base = stem(["case2", "--controller", "lab"])
    assert base == "case2_L2_0.05_M2_1_corrected_lab"
    if extra:
        assert stem(["case2", "--controller", "lab", *extra]) != base


def test_readme_table_of_outputs_matches_the_names():
    """The README's command → files table names the files :func:`run.output_name` gives."""
    for argv, stem in [(["case2", "--render"], "case2_L2_0.05_M2_1_corrected_all"),
                       (["case2", "--controller", "lab", "--rerun"], "case2_L2_0.05_M2_1_corrected_lab"),
                       (["case1", "--controller", "pd", "--engine", "analytic"], "case1_corrected_pd_analytic")]:
        args = run.build_parser().parse_args(argv)
        assert run.run_stem(run.output_name(args, fm.get_case(args.case), {}), args) == stem
        assert f"{stem}_summary.json" in README, stem


def test_paper_report_opens_with_a_summary_and_states_its_sign():
    """reproduce_paper's report on a store of synthetic runs (no physics): the summary comes first,
    its counts follow the data, and every table of figures says it is in the paper's sign x − x̃."""
    import importlib.util

    from flexarm_mj.model import paper
    from flexarm_mj.studies import eq18, reproduction as R
    from flexarm_mj.names import POS

    spec = importlib.util.spec_from_file_location("reproduce_paper", ROOT / "experiments" / "reproduce_paper.py")
    rp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rp)
    rng = np.random.default_rng(0)
    runs = R.Runs()
    for job in R.all_jobs():
        runs.results[job] = {"job": job, "max": rng.uniform(-0.03, 0.03, 8), "iae": rng.uniform(0.1, 1, 8),
                             "iae15": rng.uniform(0.01, 0.1, 8), "ipk": rng.uniform(1, 2, 2), "tpk": rng.uniform(1, 2, 2)}
    exact = 0
    for table, (case, var) in paper.TABLE_CASE.items():     # the printed PD rows reproduce the paper exactly
        runs.results[(case, var, "pd", "printed", "physical", None)]["max"][POS] = -np.array(paper.ERRORS[table]["pd"])
        exact += 4
    md, _ = rp.report(runs, eq18.eq18_comparison(n_scan=3))
    sections = re.findall(r"^## (.+)$", md, flags=re.M)
    assert sections[0] == "Summary"
    n = int(re.search(r"\*\*Tables 2–6\*\* \((\d+) figures", md).group(1))
    within1 = int(re.search(r"reproduce (\d+) within 1 %", md).group(1))
    assert n == 3 * 4 * len(paper.TABLE_CASE) and exact <= within1 < n
    for table in paper.TABLE_CASE:
        head = md.index(f"## {table}: highest error")
        assert "paper's sign, x − x̃" in md[head:head + 300]


def test_the_mjcf_loads_in_drake_with_the_same_mass_matrix_and_gravity():
    """pydrake's Parser loads ``models/flexarm.xml`` unmodified (the welded base has an inertial) and
    its mass matrix and gravity forces equal MuJoCo's at random states (Drake ignores the tendons,
    springs and sites, which carry no inertia). Drake is not a dependency: skipped without it."""
    pydrake = pytest.importorskip("pydrake", reason="pydrake (pip install drake) is not installed; "
                                                    "Drake is not a dependency of flexarm_mj")
    del pydrake
    import mujoco
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    path = ROOT / "models" / "flexarm.xml"
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(path))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    names = ("motor1_joint", "link1_joint", "motor2_joint", "link2_joint")
    joints = {plant.get_joint(j).name(): plant.get_joint(j) for j in plant.GetJointIndices()}
    assert plant.num_velocities() == 4 and set(names) <= set(joints)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    dof = [int(m.joint(n).dofadr[0]) for n in names]
    v = [joints[n].velocity_start() for n in names]
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-3, 3, 4)
        d.qpos[:] = 0.0
        for n, qi in zip(names, q):
            joints[n].set_angle(ctx, qi)
            d.qpos[m.joint(n).qposadr[0]] = qi
        mujoco.mj_forward(m, d)
        F = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, F)
        Mm, Md = F[np.ix_(dof, dof)], plant.CalcMassMatrix(ctx)[np.ix_(v, v)]
        assert np.max(np.abs(Md - Mm)) <= 1e-12 * np.max(np.abs(Mm))
        gm, gd = -d.qfrc_bias[dof], plant.CalcGravityGeneralizedForces(ctx)[v]
        assert np.max(np.abs(gd - gm)) <= 1e-12 * np.max(np.abs(gm))


def test_the_base_inertial_leaves_mujoco_bit_for_bit():
    """The welded base's placeholder inertial (for Drake) changes no MuJoCo result: accelerations and
    bias forces at random states equal, bit for bit, those of the model without it."""
    import mujoco

    from flexarm_mj.model import mjcf

    xml = mjcf.arm_xml(fm.variant("L2_0.05_M2_1"))
    line = next(ln for ln in xml.splitlines() if "<inertial" in ln and f'mass="{mjcf.BASE_MASS:g}"' in ln)
    bare = xml.replace(line + "\n", "")
    assert bare != xml and bare.count("<inertial") == xml.count("<inertial") - 1
    a, b = mujoco.MjModel.from_xml_string(xml), mujoco.MjModel.from_xml_string(bare)
    da, db = mujoco.MjData(a), mujoco.MjData(b)
    rng = np.random.default_rng(2)
    for _ in range(100):
        q, v, u = rng.uniform(-3, 3, a.nq), rng.uniform(-5, 5, a.nv), rng.uniform(-10, 10, a.nu)
        for m, d in ((a, da), (b, db)):
            d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
            mujoco.mj_forward(m, d)
        assert np.array_equal(da.qacc, db.qacc) and np.array_equal(da.qfrc_bias, db.qfrc_bias)


def _num(text: str) -> float:
    return float(text.replace("−", "-"))


def test_the_readme_sweep_example_spec_loads():
    """The README's ``python -m flexarm_mj.sweep experiments/specs/example.toml`` names a spec that
    exists and is valid (16 points: a 2 × 2 grid × 4 draws)."""
    from flexarm_mj.sweep.spec import load_spec

    assert "python -m flexarm_mj.sweep experiments/specs/example.toml" in README
    assert "python -m flexarm_mj.sweep spec.toml" not in README
    spec = load_spec(ROOT / "experiments" / "specs" / "example.toml")
    assert spec.case == "case2" and spec.controller == "pd" and spec.n == 4
    assert {k: len(v) for k, v in spec.grid.items()} == {"L2": 2, "M2": 2}


def test_no_stale_statement_is_left():
    """Statements issue 22 found stale are gone from the README, docs and generators."""
    texts = {p: p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
                                        ROOT / "experiments" / "cross_validate.py",
                                        ROOT / "flexarm_mj" / "analysis" / "validation.py", ROOT / "pyproject.toml"]}
    for p, t in texts.items():
        for stale in ("24.8 V", "17.7 V", "−24.8 … −8.8 A", "Radau (default)", "0.01–0.1 × real time",
                      "stays under 60 s", "metric window (bottom)"):
            assert stale not in t, (p.name, stale)


def test_seeing_a_run_numbers_match_fresh_runs():
    """docs/seeing_a_run.md quotes case-2 pd and case-3 figures: each one equals a fresh run's."""
    from flexarm_mj.analysis.summary import angle_difference
    from flexarm_mj.model.metrics import mean_link2_speed

    doc = (ROOT / "docs" / "seeing_a_run.md").read_text()
    a, m = (fm.simulate("case2", "pd", engine=g) for g in ("analytic", "mujoco"))
    w = (a.t >= 15) & (a.t <= 20)
    assert re.search(r"max \|e\| = ([\d.]+) rad in \[15, 20\] s", doc).group(1) == f"{np.abs(a.error[w][:, [0, 2, 4, 6]]).max():.3g}"
    assert re.search(r"at most ([\d.]+) nrad over the run", doc).group(1) == f"{angle_difference(a, m).max() * 1e9:.2g}"
    lo, hi = re.search(r"i in \[([−\d.]+), ([−\d.]+)\] A in \[15, 20\] s", doc).groups()
    assert (lo, hi) == (f"{a.current[w].min():.1f}".replace("-", "−"), f"{a.current[w].max():.1f}")
    assert re.search(r"start-up\s+peak of i1 is ([\d.e+]+) A", doc).group(1) == f"{np.abs(a.current[:, 0]).max():.3g}".replace("+0", "")
    c = fm.simulate("case3", "voltage")
    assert re.search(r"in the figures panel: ([\d.]+) rad/s", doc).group(1) == f"{mean_link2_speed(c, (15, 20)):.4g}"
    s_lo, s_hi = re.search(r"swings between ([\d.]+) and\s+([\d.]+) rad/s", doc).groups()
    assert (s_lo, s_hi) == (f"{c.x[w][:, 3].min():.2f}", f"{c.x[w][:, 3].max():.2f}")
    j = int(np.nanargmax(np.abs(c.voltage[:, 1])))
    assert re.search(r"up to (\d+) V at t = ([\d.]+) s", doc).groups() == (f"{c.voltage[j, 1]:.0f}", f"{c.t[j]:.3g}")


def _lab_paragraph() -> str:
    text = re.sub(r"\s+", " ", README)
    return text[text.index("What `python -m flexarm_mj.run case2 --controller lab --rerun` gives"):]


def _lab_counts(para: str) -> tuple[float, float, float]:
    """(|e1|, |e3|, tolerance) in encoder counts, as the README's lab paragraph states them."""
    e1, e3 = (_num(v) for v in re.search(r"\|e1\| ≈ ([\d.]+) count and \|e3\| ≈ ([\d.]+) count", para).groups())
    tol = _num(re.search(r"within ±([\d.]+) count on any CPU, BLAS kernel or engine", para).group(1))
    return e1, e3, tol


def _lab_tolerances(para: str) -> tuple[float, float]:
    """(volts, amperes): how closely the README's peaks and current range hold across CPUs and engines."""
    v, a = re.search(r"these voltages hold to ±([\d.]+) V and these currents to ±([\d.]+) A", para).groups()
    return _num(v), _num(a)


def _check_lab_counts(r, para: str) -> None:
    from flexarm_mj.hardware.sensors import Sensors

    count = 2 * np.pi / Sensors().counts
    assert re.search(r"one count is 2π/2\^(\d+)", para).group(1) == f"{int(np.log2(Sensors().counts))}"
    e1, e3, tol = _lab_counts(para)
    me = np.abs(r.max_error((15, 20))) / count
    assert abs(me[0] - e1) <= tol and abs(me[2] - e3) <= tol, (me[[0, 2]], e1, e3, tol)


def _check_lab_drive(r, para: str) -> None:
    """Peaks |V|, |i| and the i1 range in [15, 20] s within the README's stated tolerances."""
    tv, ta = _lab_tolerances(para)
    w = (r.t >= 15) & (r.t <= 20)
    pv = [_num(v) for v in re.search(r"peak \|V\| ([\d.]+) V and ([\d.]+) V", para).groups()]
    pi = [_num(v) for v in re.search(r"peak \|i\| ([\d.]+) A and\s+([\d.]+) A", para).groups()]
    lo, hi = (_num(v) for v in re.search(r"i1 stays in ([−\d.]+) … ([−\d.]+) A", para).groups())
    assert np.all(np.abs(r.peak_voltage() - pv) <= tv), (r.peak_voltage(), pv, tv)
    assert np.all(np.abs(r.peak_current() - pi) <= ta), (r.peak_current(), pi, ta)
    assert abs(r.current[w, 0].min() - lo) <= ta and abs(r.current[w, 0].max() - hi) <= ta, (lo, hi, ta)


def test_readme_lab_numbers_match_a_fresh_lab_run():
    """The README's lab paragraph against a fresh 20 s case-2 lab run on the analytic engine (the
    compiled loop, ~2 s): peak |V|, peak |i| and the i1 range within the volts and amperes the README
    states, the link errors |e1|, |e3| and the whole run's max |e1| in encoder counts within its count
    tolerance (quantised: a last-bit change in the design moves a reading by a count; the tolerances
    hold under any ``OPENBLAS_CORETYPE`` and on MuJoCo), e5 to the digits printed. The figures are
    read from the README, so a new design's numbers need only the README changed."""
    from flexarm_mj.hardware.sensors import Sensors

    para = _lab_paragraph()
    r = fm.simulate("case2", "lab", loop="compiled")
    _check_lab_drive(r, para)
    _check_lab_counts(r, para)
    me = r.max_error((15, 20))
    assert _num(re.search(r"e5 = ([\d.]+) rad", para).group(1)) == float(f"{me[4]:.3g}")
    run = _num(re.search(r"max \|e1\| over the whole run is ([\d.]+) count", para).group(1))
    tol = _lab_counts(para)[2]
    assert abs(np.abs(r.error[:, 0]).max() / (2 * np.pi / Sensors().counts) - run) <= tol


def test_readme_lab_counts_fail_when_off_by_more_than_the_tolerance():
    """The count check can fail: the stated e1 moved by just over the tolerance is rejected."""
    para = _lab_paragraph()
    e1, e3, tol = _lab_counts(para)

    class Fake:
        def max_error(self, window):
            from flexarm_mj.hardware.sensors import Sensors
            c = 2 * np.pi / Sensors().counts
            return np.array([e1 + 1.01 * tol, 0, e3, 0, 0, 0, 0, 0]) * c

    with pytest.raises(AssertionError):
        _check_lab_counts(Fake(), para)


@pytest.mark.slow
def test_readme_lab_counts_hold_on_mujoco():
    """MuJoCo's lab run (its sampled loop, ~4 s) keeps |e1|, |e3|, the peaks and the i1 range inside
    the README's tolerances."""
    para = _lab_paragraph()
    m = fm.simulate("case2", "lab", engine="mujoco")
    _check_lab_counts(m, para)
    _check_lab_drive(m, para)


def test_sweep_figures_say_what_was_drawn(monkeypatch, tmp_path):
    """The heatmap's title gives the runs per cell (draws × other axes); the histogram's count axis
    has whole-number ticks only."""
    from flexarm_mj.sweep import figures as F

    figs = []
    monkeypatch.setattr(F, "save_figure", lambda fig, path: figs.append(fig) or path)
    rng = np.random.default_rng(0)
    n = 3
    table = {"L2": np.repeat([0.05, 0.1, 0.05, 0.1], n), "M2": np.repeat([0.1, 0.1, 1.0, 1.0], n),
             "status": np.array(["ok"] * 4 * n, dtype=object), "e3": rng.uniform(0.01, 0.02, 4 * n)}
    F.heatmap(table, "e3", "L2", "M2", tmp_path / "h.png", "t")
    assert f"{n} per cell (random draws × other axes)" in figs[-1].axes[0].get_title()
    F.histogram(table, "e3", tmp_path / "hist.png")
    ax = figs[-1].axes[0]
    figs[-1].canvas.draw()
    ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] <= t <= ax.get_ylim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks)


def test_cli_table_in_significant_digits_with_peak_voltage():
    """The table the CLI prints: 3 significant digits (a 1e-5 rad error reads 1.2e-05, not 0.00001),
    peak |V| per motor (— where a motor's voltage is not modelled)."""
    import dataclasses

    from flexarm_mj.analysis.summary import table_lines

    r = fm.simulate("case3", "voltage", duration=0.4)
    small = dataclasses.replace(r, x=r.x_ref - 1e-4 * r.error)
    lines = table_lines([r, small], (0.3, 0.4))
    assert "|V1| [V]" in lines[1] and "|V2| [V]" in lines[1] and "IAE over the whole run" in lines[0]
    row, row_small = lines[2].split(), lines[3].split()
    me = small.max_error((0.3, 0.4))
    assert row_small[2] == f"{me[0]:.3g}" and "e-" in row_small[2]
    assert row[-2] == "—" and row[-1] == f"{r.peak_voltage()[1]:.3g}"


def test_the_readme_commands_write_distinct_files():
    """Every ``run …`` command of the README's command table has its own summary/recording stem, and
    no two of them write a run file (npz, mp4) of the same name: run in order, none replaces another's."""
    import shlex

    from flexarm_mj.control import default_controllers

    rows = re.findall(r"^\| `run (case\d[^`]*)` \|", README, flags=re.M)
    rows = [r for r in rows if "…" not in r]
    assert len(rows) >= 6
    stems, files = [], []
    for row in rows:
        args = run.build_parser().parse_args(shlex.split(row))
        case = fm.get_case(args.case)
        changes = {k: getattr(args, k) for k in ("L2", "M2") if getattr(args, k) is not None}
        name = run.output_name(args, case, changes)
        stems.append(run.run_stem(name, args))
        ctrls = default_controllers(args.case) if args.controller == "all" else [args.controller]
        engines = ["analytic", "mujoco"] if args.engine == "both" else [args.engine]
        if args.model == "printed":
            engines = ["analytic"]
        files += [f"{name}_{c}_{g}.npz" for c in ctrls for g in engines]
        files += [f"{name}_{c}.mp4" for c in ctrls if args.render]
    assert len(set(stems)) == len(stems), stems
    assert len(set(files)) == len(files), sorted(f for f in files if files.count(f) > 1)


def test_two_params_files_of_one_name_keep_both_outputs(tmp_path):
    """Two ``identified.toml`` with other values write under other names (a digest of the values
    beside the file's name), both kept in one folder; the same values, spelt otherwise, give the
    same name."""
    (tmp_path / "a").mkdir(), (tmp_path / "b").mkdir(), (tmp_path / "c").mkdir()
    (tmp_path / "a" / "identified.toml").write_text("ks = 450.0\nbs = 510.0\n")
    (tmp_path / "b" / "identified.toml").write_text("ks = 451.0\nbs = 510.0\n")
    (tmp_path / "c" / "identified.toml").write_text("[params]\nbs = 510\nks = 4.5e2\n")

    def stem(folder):
        args = run.build_parser().parse_args(["case1", "--controller", "pd", "--engine", "analytic",
                                              "--params", str(tmp_path / folder / "identified.toml")])
        return run.run_stem(run.output_name(args, fm.get_case(args.case), {}), args)

    a, b, c = stem("a"), stem("b"), stem("c")
    assert a != b and a == c
    assert re.fullmatch(r"case1_identified_[0-9a-f]{6}_corrected_pd_analytic", a), a
    out = tmp_path / "out"
    common = ["case1", "--controller", "pd", "--engine", "analytic", "--duration", "0.2", "--quiet", "--out", str(out)]
    for folder in ("a", "b"):
        assert run.main([*common, "--params", str(tmp_path / folder / "identified.toml")]) == 0
    names = {p.name for p in out.iterdir()}
    assert {f"{stem(f).replace('_corrected', '_T0.2_corrected')}_summary.json" for f in ("a", "b")} <= names, names


def test_summary_json_carries_units_and_the_lab_settings():
    """Every unsuffixed field of the summary JSON has a unit in ``units`` (errors, IAE, params, the
    lab loop's settings), and a lab run's ``loop`` holds the settings it ran with."""
    from flexarm_mj.analysis.summary import build_summary

    r = fm.simulate("case1", "lab", duration=0.2, rate=500, noise=1, seed=3, i_max=28,
                    structure="static")     # (at 500 Hz no integral design meets the 3-sample delay margin)
    s, _ = build_summary("case1", "x", "corrected", 0.2, fm.get_case("case1").default_params(), [r])
    u = s["units"]
    entry = s["runs"][0]
    for key in ("max_error", "iae_run", "iae_window"):
        assert set(u[key]) == set(entry[key]) and {u[key]["e1"], u[key]["e2"]} <= {"rad", "rad/s", "rad s"}
    assert u["max_error"]["e1"] == "rad" and u["max_error"]["e2"] == "rad/s" and u["iae_run"]["e1"] == "rad s"
    assert set(u["params"]) == set(s["params"])
    loop = entry["loop"]
    assert set(u["loop"]) == set(loop) and set(u["loop"]["drive"]) == set(loop["drive"])
    assert (loop["rate"], loop["seed"], loop["noise"], loop["i_max"], loop["delay"]) == (500.0, 3, 1.0, 28.0, 0)
    assert "loop" not in s["runs"][0] or r.info["digital"]
    pd, _ = build_summary("case1", "x", "corrected", 0.2, fm.get_case("case1").default_params(),
                          [fm.simulate("case1", "pd", duration=0.2)])
    assert "loop" not in pd["runs"][0]


def test_an_explicit_scipy_method_runs_without_the_jac_warning():
    """``method="rk45"`` (no Jacobian) passes none to scipy, so scipy says nothing about one (scipy
    warns when the solver is built: two output samples are enough; rk45 on the stiff arm takes
    ~6000 evaluations per ms)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = fm.simulate("case3", "voltage", duration=0.002, method="rk45")
    assert r.t[-1] == pytest.approx(0.002)


def test_pictures_read_as_a_person_reads_them(monkeypatch, tmp_path):
    """A heatmap of a 3 % spread is coloured by the deviation (%), not min..max of the values; the
    requirement is a histogram bin edge; a far drive limit is named in the title, not drawn."""
    import matplotlib.pyplot as plt

    from flexarm_mj.sweep import figures as F
    from flexarm_mj.sweep import robustness_figures as RF

    figs = []
    monkeypatch.setattr(F, "save_figure", lambda fig, path: figs.append(fig) or path)
    table = {"L2": np.array([0.05, 0.1, 0.05, 0.1]), "M2": np.array([0.1, 0.1, 1.0, 1.0]),
             "status": np.array(["ok"] * 4, dtype=object), "e3": np.array([0.0114, 0.0116, 0.0117, 0.01172])}
    F.heatmap(table, "e3", "L2", "M2", tmp_path / "h.png")
    cbar = figs[-1].axes[1]
    assert "above the smallest cell (0.0114) [%]" in cbar.get_ylabel()
    assert cbar.get_ylim()[1] == pytest.approx(100 * (0.01172 / 0.0114 - 1))
    wide = dict(table, e3=np.array([0.001, 0.01, 0.02, 0.04]))
    F.heatmap(wide, "e3", "L2", "M2", tmp_path / "h2.png")
    assert "above the smallest" not in figs[-1].axes[1].get_ylabel()
    v = np.linspace(28.0, 76.0, 16)
    edges = RF._bins(v, 50.0)
    assert np.any(np.isclose(edges, 50.0)) and 10 <= len(edges) - 1 <= 41
    fig, ax = plt.subplots()
    note = RF._marks(ax, np.array([17.2, 18.8]), None, 30.0, "A")
    assert "drive limit 30 A (right of the axis" in note and not ax.lines
    note = RF._marks(ax, v, 50.0, None, "µrad")
    assert f"{int((v <= 50).sum())} of 16 within" in note and len(ax.lines) == 1
    plt.close(fig)


@pytest.mark.slow                      # ~7 s: the 16 runs and four figures
def test_the_readme_sweep_row_names_every_file_the_example_sweep_writes(tmp_path):
    """The README's example-sweep row lists exactly the files the sweep writes into its folder (the
    example's ks draws make it a Monte-Carlo, so the robustness report and figures are among them)."""
    from flexarm_mj.sweep.__main__ import main as sweep_main

    row = re.search(r"^\| `python -m flexarm_mj\.sweep experiments/specs/example\.toml --out sweeps/example` "
                    r"\| (?P<files>[^|]*) \|", README, flags=re.M)
    assert row, "no example-sweep row in the README's table"
    named = set()
    for item in re.findall(r"`([^`]+)`", row["files"]):
        item = item.removeprefix("sweeps/example/")
        stem, _, rest = item.partition("/")
        named |= {stem} | ({Path(stem).stem + rest} if rest else set())   # robustness.json/.md
    out = tmp_path / "example"
    assert sweep_main([str(ROOT / "experiments/specs/example.toml"), "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == named


def test_robustness_figures_read_with_a_constant_or_an_absent_quantity(monkeypatch):
    """A quantity that is the same in every run gets an axis ±5 % around its value (no offset label);
    one with no values gets no 0 … 1 scale; no axis carries more than 6 x labels (µrad labels collide)."""
    import matplotlib.pyplot as plt

    from flexarm_mj.sweep import robustness_figures as RF
    from flexarm_mj.sweep.robustness import QUANTITIES
    from flexarm_mj.sweep.spec import load_spec

    figs = []
    monkeypatch.setattr(RF, "save_figure", lambda fig, path: figs.append(fig) or path)
    spec = load_spec(ROOT / "experiments/specs/example.toml")
    rng = np.random.default_rng(0)
    n = 16
    table = {"status": np.array(["ok"] * n, dtype=object)}
    for col, _, unit, lim_col in QUANTITIES:
        table[col] = rng.uniform(0.0100, 0.0118, n) if unit == "rad" else np.full(n, np.nan)
        if lim_col is not None:
            table[lim_col] = np.full(n, np.nan)
    const = next(col for col, _, unit, _ in QUANTITIES if unit != "rad")
    table[const] = np.full(n, 1.48e6)
    for draw in (RF.histograms, RF.ecdfs):
        draw(table, spec, "unused.png")
        fig = figs[-1]
        fig.canvas.draw()
        by_col = {ax.get_title().split(":")[0]: ax for ax in fig.axes if ax.get_title()}
        ax = by_col[const]
        assert ax.get_xlim() == pytest.approx((1.48e6 * 0.95, 1.48e6 * 1.05))
        assert ax.xaxis.get_major_formatter().get_offset() in ("", "1e6")
        empty = [a for a in fig.axes if not a.get_title()]
        assert empty and all(not a.get_xticks().size for a in empty)
        for a in fig.axes:
            lo, hi = a.get_xlim()
            assert sum(lo <= t <= hi for t in a.get_xticks()) <= 6
        plt.close(fig)
