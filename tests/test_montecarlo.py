"""Monte-Carlo sweeps of the buildable arm: the design on nominal parameters, per-draw noise seeds,
the robustness report, bad Monte-Carlo specs, resume (a real Dask LocalCluster, no mocks)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

import flexarm_mj  # noqa: E402
from flexarm_mj.model.cases import get_case  # noqa: E402
from flexarm_mj.sweep import load_spec, parse_spec, read_table  # noqa: E402
from flexarm_mj.sweep.__main__ import main  # noqa: E402
from flexarm_mj.sweep.keys import METRICS  # noqa: E402
from flexarm_mj.sweep.montecarlo import NOISE_SEED, noise_seed, point_noise_seed  # noqa: E402
from flexarm_mj.sweep.robustness import REPORT_JSON, REPORT_MD, render, robustness  # noqa: E402
from flexarm_mj.sweep.runner import connect  # noqa: E402
from flexarm_mj.sweep.table import RESULTS  # noqa: E402
from flexarm_mj.sweep.worker import run_point  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "experiments" / "specs" / "lab_montecarlo_small.toml"
LAB = {"case": "case2", "controller": "lab", "duration": 0.3}
RANDOM = {"n": 3, "seed": 5, "ks": {"dist": "uniform_rel", "rel": 0.1}}
# Every lab spec here runs with noise = 1 count: a lab design takes seconds and depends on the noise,
# so the specs share two (cached per process): on the nominal arm and on point 1's drawn plant.
NOISY = {"noise": 1.0}


def test_every_draw_has_its_own_documented_noise_seed():
    spec = parse_spec(LAB | {"fixed": {"noise": 1.0, "design": "nominal"}, "grid": {"L2": [0.05, 0.06]},
                             "random": RANDOM})
    pts = spec.points()
    children = np.random.SeedSequence(5).spawn(3)        # the documented derivation
    want = [int(c.generate_state(1, np.uint32)[0]) for c in children]
    assert [p.inputs[NOISE_SEED] for p in pts] == want * 2           # per draw, shared by the grid points
    assert [p.settings["controller_options"]["seed"] for p in pts] == [float(s) for s in want * 2]
    assert len(set(want)) == 3 and want == [noise_seed(5, s) for s in range(3)]
    assert [p.key for p in pts] == [p.key for p in spec.points()]   # a rerun: the same points
    # the parameter draws are not the noise seeds' stream: ks from default_rng(5)
    ks = 450.0 * np.random.default_rng(5).uniform(0.9, 1.1, 3)
    np.testing.assert_array_equal([p.inputs["ks"] for p in pts[:3]], ks)
    # a seed given by the spec is used as it is: no derived seeds, no column
    fixed = parse_spec(LAB | {"fixed": {"noise": 1.0, "seed": 7}, "random": RANDOM})
    assert NOISE_SEED not in fixed.inputs and {p.settings["controller_options"]["seed"] for p in fixed.points()} == {7.0}
    # no noise at a point (a noise axis through 0): no seed, -1 in the column
    assert point_noise_seed(spec, {"noise": 0.0}, 4, 1) == -1 and point_noise_seed(spec, {"noise": 2.0}, 4, 1) == want[1]


def test_a_point_runs_the_plain_simulate_call_it_stands_for():
    """In this process: the worker's run of a Monte-Carlo point is simulate(plant drawn, design on the
    nominal parameters, the point's own noise seed), bit for bit."""
    p = parse_spec(LAB | {"fixed": {"noise": 1.0, "design": "nominal"}, "random": RANDOM}).points()[1]
    row = run_point(p.settings)
    nominal = get_case("case2").default_params()
    r = flexarm_mj.simulate("case2", "lab", params=nominal.replace(ks=p.inputs["ks"]), duration=0.3,
                            design_params=nominal, noise=1.0, seed=p.inputs[NOISE_SEED])
    assert row["status"] == "ok", row["message"]
    assert [row[f"e{k}"] for k in range(1, 9)] == list(r.max_error((0.225, 0.3)))
    assert [row["peak_V1"], row["peak_V2"]] == list(r.peak_voltage()) and row["V_max1"] == r.info["V_max"]
    other = flexarm_mj.simulate("case2", "lab", params=nominal.replace(ks=p.inputs["ks"]), duration=0.3, noise=1.0,
                                seed=p.inputs[NOISE_SEED])             # designed on its own plant instead
    assert list(other.max_error((0.225, 0.3))) != list(r.max_error((0.225, 0.3)))


def test_design_spelling_fills_design_params_and_keeps_other_keys():
    nominal = get_case("case2").default_params().as_dict()
    spec = parse_spec(LAB | {"fixed": NOISY | {"design": "nominal"}, "random": RANDOM})
    assert spec.design == nominal and all(p.settings["design"] == nominal for p in spec.points())
    plain = parse_spec(LAB | {"fixed": NOISY, "random": RANDOM})          # default: each controller's own design
    ks = plain.points()[1].inputs["ks"]       # off nominal (the design of the test above: already made)
    assert ks != nominal["ks"]
    table = parse_spec(LAB | {"fixed": NOISY, "design": {"ks": ks}, "random": RANDOM})
    assert table.design == nominal | {"ks": ks}
    assert plain.design is None and all("design" not in p.settings for p in plain.points())
    assert {p.key for p in plain.points()}.isdisjoint(p.key for p in spec.points())


BAD = {
    "unknown distribution": ('[random]\nn = 4\nks = { dist = "triangular", low = 400.0, high = 500.0 }\n', "distribution"),
    "uniform_rel rel >= 1": ('[random]\nn = 4\nks = { dist = "uniform_rel", rel = 1.5 }\n', "rel"),
    "uniform_rel of an engine option": ('[random]\nn = 4\ndt_out = { dist = "uniform_rel", rel = 0.1 }\n', "nominal"),
    "uniform_rel extra parameter": ('[random]\nn = 4\nks = { dist = "uniform_rel", rel = 0.1, low = 1.0 }\n', "exactly"),
    "normal sd <= 0": ('[random]\nn = 4\nks = { dist = "normal", mean = 450.0, sd = -1.0 }\n', "sd"),
    "negative n": ('[random]\nn = -5\nks = { dist = "uniform_rel", rel = 0.1 }\n', "n must"),
    "mismatch key that does not exist": ('[design]\nkss = 1.0\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n',
                                         "kss"),
    "design value out of range": ('[design]\nks = -1.0\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n',
                                  "ks"),
    "design spelled wrong": ('[fixed]\ndesign = "table1"\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n',
                             "nominal"),
    "design both ways": ('[fixed]\ndesign = "nominal"\n[design]\nks = 400.0\n[random]\nn = 2\n'
                         'ks = { dist = "uniform_rel", rel = 0.1 }\n', "both"),
    "design under grid": ('[grid]\ndesign = ["nominal"]\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n',
                          "[fixed]"),
    "negative noise": ('[fixed]\nnoise = -1.0\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n', "noise"),
    "unknown requirement": ('[requirements]\ne2_max = 1.0\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n',
                            "e2_max"),
    "yield above 1": ('[requirements]\nyield = 1.5\n[random]\nn = 2\nks = { dist = "uniform_rel", rel = 0.1 }\n', "yield"),
    "requirements without draws": ('[requirements]\ne1_max = 1e-4\n[grid]\nks = [400.0]\n', "Monte-Carlo"),
}
#: Bad on a controller without a design: the paper's printed gain.
NO_DESIGN = ('controller = "pd"\n[fixed]\ngain = "paper"\ndesign = "nominal"\n[random]\nn = 2\n'
             'ks = { dist = "uniform_rel", rel = 0.1 }\n', "no design")


@pytest.mark.parametrize("body, word", [*BAD.values(), NO_DESIGN], ids=[*BAD, "design on a controller without one"])
def test_bad_monte_carlo_spec_one_line_exit_2_nothing_written(tmp_path, capsys, body, word):
    spec = tmp_path / "spec.toml"
    head = 'case = "case2"\nduration = 0.3\n' + ('controller = "lab"\n' if "controller" not in body else "")
    spec.write_text(head + body)
    assert main([str(spec), "--workers", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexarm_mj.sweep: error: ") and err.count("\n") == 1, err
    assert word in err, err
    assert not (tmp_path / "o").exists()


def _table(status, e1, e3, peak_i=1.0, i_max=30.0):
    n = len(status)
    t = {"point": np.arange(n), "status": np.array(status, dtype=object)}
    t |= {m: np.full(n, np.nan) for m in METRICS}
    t |= {"e1": np.asarray(e1, float), "e3": np.asarray(e3, float), "peak_i1": np.full(n, peak_i),
          "peak_i2": np.full(n, 1.0), "i_max1": np.full(n, i_max), "i_max2": np.full(n, 30.0)}
    return t


def test_verdict_follows_the_computed_fractions():
    spec = parse_spec(LAB | {"fixed": NOISY, "random": RANDOM, "requirements": {"e3_max": 2e-5, "yield": 0.5}})
    rep = robustness(_table(["ok", "ok", "ok", "error"], [1e-5, -3e-5, 1e-5, np.nan], [1e-5, -1e-5, 3e-5, np.nan]),
                     spec)
    # e1 is not required; run 2 misses e3; run 3 failed: 2 of 4 inside
    assert rep["inside_requirements"] == 0.5 and rep["inside_limits"] == 0.75 and rep["inside_both"] == 0.5
    assert rep["verdict"] == "meets" and rep["quantities"]["e1"]["max"] == 3e-5
    assert rep["worst"]["e3"] == {"point": 2, "value": 3e-5}
    # the requirement stands in the table's limit columns: e3's, with the one ok run over it
    assert (rep["quantities"]["e3"]["requirement"], rep["quantities"]["e3"]["over_requirement"]) == (2e-5, 1)
    assert not {"limit", "at_limit", "requirement"} & set(rep["quantities"]["e1"])
    assert "at_limit" not in rep["quantities"]["e3"] and "over_requirement" not in rep["quantities"]["peak_i1"]
    strict = parse_spec(LAB | {"fixed": NOISY, "random": RANDOM, "requirements": {"e3_max": 2e-5}})
    assert robustness(_table(["ok"] * 3, [0.0] * 3, [1e-5, 1e-5, 3e-5]), strict)["verdict"] == "misses"
    # a run at its current limit was saturated: outside the limits
    at = robustness(_table(["ok"] * 2, [0.0] * 2, [0.0] * 2, peak_i=30.0), strict)
    assert at["inside_limits"] == 0.0 and at["quantities"]["peak_i1"]["at_limit"] == 2
    pd = parse_spec({"case": "case2", "controller": "pd", "random": RANDOM})
    free = _table(["ok"] * 2, [0.0] * 2, [0.0] * 2, i_max=np.nan) | {"i_max2": np.full(2, np.nan)}
    only = robustness(free, pd)
    assert only["verdict"] == "distributions only" and only["inside_both"] is None
    text = render(only, pd)
    assert "inside both: – (no limits" in text and "100.0%" not in text
    assert robustness(_table(["error"] * 2, [np.nan] * 2, [np.nan] * 2), pd)["verdict"] == "no run ok"


@pytest.fixture(scope="module")
def cluster():
    client, c = connect(workers=2)
    yield c, client
    client.close()
    c.close()


@pytest.mark.slow       # two sweeps of the lab loop on a 2-worker LocalCluster (~15 s here)
def test_small_monte_carlo_rows_report_figures_and_resume(cluster, tmp_path, capsys):
    out = tmp_path / "mc"
    assert main([str(SMALL), "--scheduler", cluster[0].scheduler_address, "--out", str(out), "--quiet"]) == 0
    spec = load_spec(SMALL)
    t = read_table(out)
    assert list(t["status"]) == ["ok"] * 4 and len(set(t[NOISE_SEED])) == 4
    assert np.isfinite(t["peak_V1"]).all() and set(t["V_max1"]) == {48.0} and set(t["i_max2"]) == {30.0}
    # a row is the plain simulate call (in a worker: the same BLAS configuration), bit for bit: plant
    # drawn, design on the nominal parameters, the point's own noise seed
    nominal = get_case("case2").default_params()
    plant = nominal.replace(ks=t["ks"][2], bs=t["bs"][2], M2=t["M2"][2])
    r = cluster[1].submit(flexarm_mj.simulate, "case2", "lab", params=plant, duration=0.3, design_params=nominal,
                          noise=1.0, seed=int(t[NOISE_SEED][2]), pure=False).result()
    w = (0.225, 0.3)
    assert [t["e1"][2], t["e3"][2]] == [r.max_error(w)[0], r.max_error(w)[2]]
    assert [t["peak_V1"][2], t["peak_V2"][2]] == list(r.peak_voltage())
    # the report: fields computed from the table, the verdict one of the computed keys
    rep = json.loads((out / REPORT_JSON).read_text())
    inside = np.mean((np.abs(t["e1"]) <= 5e-5) & (np.abs(t["e3"]) <= 5e-5))
    assert rep["runs"] == 4 and rep["inside_requirements"] == inside and rep["inside_limits"] == 1.0
    assert rep["verdict"] == ("meets" if inside >= 1.0 else "misses")
    assert rep["quantities"]["e3"]["max"] == np.abs(t["e3"]).max()
    assert rep["verdict_text"] in (out / REPORT_MD).read_text()
    for name in ("robustness_histograms.png", "robustness_ecdf.png"):
        assert (out / name).stat().st_size > 20_000
    # resume: half of the rows kept, the other half recomputed bit for bit
    import pyarrow.parquet as pq

    part = tmp_path / "part"
    part.mkdir()
    pq.write_table(pq.read_table(out / RESULTS).slice(0, 2), part / RESULTS)
    shutil.copy(out / "spec.json", part / "spec.json")          # the folder stays bound to its spec
    capsys.readouterr()
    assert main([str(SMALL), "--scheduler", cluster[0].scheduler_address, "--out", str(part), "--resume",
                 "--quiet", "--no-figures"]) == 0
    assert "resume: 2 of 4 points already stored; recomputing 2" in capsys.readouterr().out
    again = read_table(part)
    for col in t:
        if col != "wall_s":
            np.testing.assert_array_equal(again[col], t[col], err_msg=col)
    assert json.loads((part / REPORT_JSON).read_text())["inside_both"] == rep["inside_both"]
