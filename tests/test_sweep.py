"""Sweeps on a real Dask LocalCluster (processes, no mocks): equality with serial runs, worker and
driver deaths, resume, failing points as rows, bad specs."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

import flexarm_mj  # noqa: E402
from flexarm_mj.model.cases import get_case  # noqa: E402
from flexarm_mj.errors import ParameterError  # noqa: E402
from flexarm_mj.model.metrics import metric_window  # noqa: E402
from flexarm_mj.sweep import map_tasks, parse_spec, read_table, run  # noqa: E402
from flexarm_mj.sweep.__main__ import main  # noqa: E402
from flexarm_mj.sweep.keys import METRICS  # noqa: E402
from flexarm_mj.sweep.runner import connect, dashboard_link  # noqa: E402
from flexarm_mj.sweep.tasks import TASK_MAX_S, batch_plan, deal  # noqa: E402
from flexarm_mj.sweep.table import CHUNKS, RESULTS, stored_rows  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = METRICS[:METRICS.index("wall_s")]   # the windowed errors, IAEs and peak currents
# Loose solver tolerances keep the runs short (~0.03 s); the sweep must reproduce them exactly all the same.
FAST = {"rtol": 1e-3, "atol": 1e-3, "dt_out": 0.01}
# 32 points of case 1 (0.5 s each): the worker-kill and driver-kill sweeps.
SPEC32 = """case = "case1"
controller = "pd"
duration = 0.5
batch = 2
[fixed]
rtol = 1e-3
atol = 1e-3
dt_out = 0.01
[grid]
L2 = [0.05, 0.1, 0.2, 0.4]
M2 = [0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2]
"""


@pytest.fixture(scope="module")
def cluster():
    client, c = connect(workers=2)      # the sweep's own LocalCluster (WORKER_ENV, WORKER_CONFIG)
    yield c, client
    client.close()
    c.close()


@pytest.fixture(scope="module")
def reference32(cluster, tmp_path_factory):
    """The undisturbed 32-point sweep."""
    out = tmp_path_factory.mktemp("ref32")
    (out / "spec.toml").write_text(SPEC32)
    run(out / "spec.toml", out / "run", scheduler=cluster[0].scheduler_address, progress=False, log=False)
    return read_table(out / "run")


def _same_figures(a: dict, b: dict) -> None:
    """Equal tables but for the wall times."""
    assert list(a) == list(b)
    for col in a:
        if col != "wall_s":
            np.testing.assert_array_equal(a[col], b[col], err_msg=col)


def test_grid_4x4_on_2_workers_equals_serial_simulate(cluster, tmp_path):
    L2, M2 = [0.05, 0.1, 0.2, 0.4], [0.05, 0.1, 0.5, 1.0]
    spec = {"case": "case2", "controller": "pd", "duration": 1.0, "fixed": FAST, "grid": {"L2": L2, "M2": M2}}
    rep = run(spec, tmp_path, scheduler=cluster[0].scheduler_address, progress=False, log=False)
    assert rep.total == rep.computed == 16 and rep.counts["ok"] == 16
    # batched (fewer tasks than points), every point in exactly one task, every worker used
    log = rep.timing["task_log"]
    assert 2 <= rep.tasks < 16 and sum(r["points"] for r in log) == 16 and len({r["pid"] for r in log}) == 2
    t = read_table(tmp_path)
    assert len(t["key"]) == 16 and len(set(t["key"])) == 16
    # The plain simulate calls run in worker processes: the BLAS thread count of a process changes
    # the last bits of a run (WORKER_ENV), so the reference is computed under the same configuration.
    window = (0.75, 1.0)
    base = get_case("case2").default_params()
    client = cluster[1]
    futures = [client.submit(flexarm_mj.simulate, "case2", "pd", params=base.replace(L2=t["L2"][row], M2=t["M2"][row]),
                             duration=1.0, pure=False, **FAST) for row in range(16)]
    for row, fut in enumerate(futures):
        r = fut.result()
        serial = np.concatenate([r.max_error(window), r.iae(window), r.peak_current()])
        swept = np.array([t[m][row] for m in FIGURES])
        np.testing.assert_allclose(swept, serial, rtol=1e-12, atol=1e-12)
    assert sorted({(a, b) for a, b in zip(t["L2"], t["M2"])}) == sorted((a, b) for a in L2 for b in M2)


@pytest.mark.parametrize("n, workers, point_s", [(32, 2, 0.014), (200, 2, 0.014), (16, 2, 0.003), (5, 2, 2.0),
                                                  (1000, 16, 0.15), (7, 3, float("nan")), (1, 4, 0.01)])
def test_batch_plan_covers_every_point_and_bounds_the_tasks(n, workers, point_s):
    sizes = batch_plan(n, workers, point_s)
    assert sum(sizes) == n and min(sizes) >= 1
    if not point_s > 0:
        assert sizes == [1] * n                       # unknown point time: one point per task
        return
    assert max(sizes) * point_s <= max(TASK_MAX_S, point_s)        # what a killed worker loses at most
    assert len(sizes) >= min(n, workers)                            # every worker gets work
    assert sizes == sorted(sizes, reverse=True)                     # large first, small at the end
    # rounds of one task per worker: every worker is dealt the same work at the start (two tasks
    # each, the scheduler's look-ahead) and the last round differs by at most one point
    rounds = [sizes[i:i + workers] for i in range(0, len(sizes), workers)]
    assert all(len(set(r)) == 1 for r in rounds[:-1]) and max(rounds[-1]) - min(rounds[-1]) <= 1
    assert batch_plan(n, workers, point_s, requested=3) == [3] * (n // 3) + ([n % 3] if n % 3 else [])


def test_deal_spreads_each_task_over_the_sweep():
    items = list(range(32))
    batches = deal(items, [8, 8, 8, 8])
    assert sorted(i for b in batches for i in b) == items                  # each point exactly once
    for b in batches:   # a task holds points from every quarter of the grid, not a block of neighbours
        assert {i // 8 for i in b} == {0, 1, 2, 3}
    assert deal(items, [8, 8, 8, 8]) == batches                            # deterministic
    with pytest.raises(ValueError):
        deal(items, [8, 8])


def test_dashboard_address_when_the_scheduler_has_bokeh(cluster):
    import importlib.util
    import urllib.request

    link = dashboard_link(cluster[1])
    if importlib.util.find_spec("bokeh") is None:     # an optional extra: flexarm_mj[dashboard]
        assert link == ""
    else:
        assert link.startswith("http://") and link.endswith("/status")
        with urllib.request.urlopen(link, timeout=10) as page:
            assert page.status == 200 and b"bokeh" in page.read().lower()


def test_map_tasks_returns_results_in_call_order(cluster):
    import operator

    seen = []
    calls = [(k, 4) for k in range(7)]
    out = map_tasks(operator.truediv, calls, scheduler=cluster[0].scheduler_address,
                    on_result=lambda k, args, res: seen.append((k, args, res)))
    assert out == [k / 4 for k in range(7)]
    assert seen == [(k, (k, 4), k / 4) for k in range(7)]
    assert map_tasks(operator.truediv, [], scheduler="tcp://unused:1") == []     # no call: no cluster


@pytest.mark.slow
def test_map_tasks_raises_a_calls_error(cluster):
    import operator

    with pytest.raises(ZeroDivisionError):
        map_tasks(operator.truediv, [(1, 2), (1, 0)], scheduler=cluster[0].scheduler_address)


def test_worker_killed_mid_sweep_completes_exactly_once(cluster, reference32, tmp_path):
    c, client = cluster
    (tmp_path / "spec.toml").write_text(SPEC32)
    pids = client.run(os.getpid)
    killed = []

    def kill_one(done, failed, total):
        if killed:
            return
        busy = {w: ts for w, ts in client.processing().items() if ts and w in pids}
        if busy:
            w = sorted(busy)[0]
            os.kill(pids[w], signal.SIGKILL)
            killed.append((w, len(busy[w])))

    rep = run(tmp_path / "spec.toml", tmp_path / "run", scheduler=c.scheduler_address, progress=kill_one, log=False)
    assert killed and killed[0][1] >= 1, "no worker was busy when the sweep ran"
    t = read_table(tmp_path / "run")
    assert rep.total == 32 and len(t["key"]) == 32 and len(set(t["key"])) == 32
    _same_figures(t, reference32)
    client.wait_for_workers(2, timeout=30)


def test_driver_sigkill_then_resume_recomputes_only_missing(cluster, reference32, tmp_path, capsys):
    c, _ = cluster
    spec, out = tmp_path / "spec.toml", tmp_path / "run"
    spec.write_text(SPEC32)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "flexarm_mj.sweep", str(spec), "--scheduler", c.scheduler_address,
                             "--out", str(out), "--quiet", "--no-figures"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / CHUNKS).is_dir() and stored_rows(out):
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / RESULTS).exists(), "the sweep finished before the driver was killed"
    stored = len(stored_rows(out))
    assert 0 < stored < 32
    assert main([str(spec), "--scheduler", c.scheduler_address, "--out", str(out), "--resume", "--quiet",
                 "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert f"resume: {stored} of 32 points already stored; recomputing {32 - stored}" in printed
    t = read_table(out)
    assert len(t["key"]) == 32 and len(set(t["key"])) == 32
    _same_figures(t, reference32)
    assert not (out / CHUNKS).exists()


@pytest.mark.parametrize("controller, case", [(name, case) for name, e in sorted(flexarm_mj.REGISTRY.items())
                                              for case in e.cases])
def test_every_registered_controller_runs_as_a_sweep_point(controller, case):
    """The sweep's task body on every (controller, case) of the registry: an ok row, the same
    figures as the plain simulate call (a point's settings must be what simulate accepts there)."""
    from flexarm_mj.sweep.worker import run_point

    spec = parse_spec({"case": case, "controller": controller, "duration": 0.05, "window": [0.0, 0.05],
                       "grid": {"M2": [get_case(case).default_params().M2]}})
    (point,) = spec.points()
    row = run_point(point.settings)
    assert row["status"] == "ok", row["message"]
    r = flexarm_mj.simulate(case, controller, duration=0.05)
    assert row["peak_i1"] == pytest.approx(float(r.peak_current()[0]), rel=1e-12, abs=1e-12)


def test_unstable_and_failing_points_are_rows_with_figures(cluster, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('case = "case1"\ncontroller = "pd"\nduration = 0.3\nnpz = true\n'
                    '[fixed]\nrtol = 1e-3\natol = 1e-3\ndt_out = 0.01\n[grid]\ngain = ["lqr", "paper"]\n'
                    'L2 = [0.1, 0.2]\nM2 = [0.5, 1.0]\n[random]\nn = 2\nseed = 3\n'
                    'ks = { dist = "normal", mean = 450.0, sd = 600.0 }\n')
    assert main([str(spec), "--scheduler", cluster[0].scheduler_address, "--out", str(tmp_path / "o"),
                 "--quiet"]) == 0
    t = read_table(tmp_path / "o")
    assert len(t["key"]) == 2 * 2 * 2 * 2
    draws = parse_spec(__import__("tomllib").loads(spec.read_text())).draws()["ks"]
    assert (draws < 0).any() and (draws > 0).any(), "seed 3 should draw both signs"
    bad_ks = t["ks"] <= 0
    assert set(t["status"][bad_ks]) == {"error"} and all("ks" in m for m in t["message"][bad_ks])
    paper = (t["gain"] == "paper") & ~bad_ks
    assert set(t["status"][paper]) == {"unstable"} and all("unstable" in m for m in t["message"][paper])
    assert set(t["status"][~paper & ~bad_ks]) == {"ok"}
    assert np.isnan(t["e3"][t["status"] != "ok"]).all() and np.isfinite(t["e3"][t["status"] == "ok"]).all()
    ok = t["status"] == "ok"
    assert sorted(p.stem for p in (tmp_path / "o" / "npz").glob("*.npz")) == sorted(t["key"][ok])
    r = flexarm_mj.SimResult.load(tmp_path / "o" / "npz" / f"{t['key'][ok][0]}.npz")
    np.testing.assert_array_equal(r.max_error(metric_window(0.3)), [t[f"e{k}"][ok][0] for k in range(1, 9)])
    for name in ("heatmap_e3_L2_M2.png", "histogram_e3.png"):
        assert (tmp_path / "o" / name).stat().st_size > 10_000


BAD_SPECS = {
    "unknown key": '[grid]\nfoo = [1.0]\n',
    "motor key for pd": '[grid]\n"motor.V" = [1.0]\n',
    "empty grid": '[grid]\n',
    "empty values": '[grid]\nL2 = []\n',
    "bad value": '[grid]\nL2 = [0.1, -1.0]\n',
    "bad distribution": '[random]\nn = 4\nks = { dist = "gauss", mean = 1.0, sd = 1.0 }\n',
    "bad parameters": '[random]\nn = 4\nks = { dist = "uniform", low = 2.0, high = 1.0 }\n',
    "n < 1": '[random]\nn = 0\nks = { dist = "uniform", low = 1.0, high = 2.0 }\n',
    "nothing to sweep": 'duration = 1.0\n',
    "unknown entry": 'durations = 1.0\n[grid]\nL2 = [0.1]\n',
    "window past the run": 'duration = 1.0\nwindow = [0.5, 2.0]\n[grid]\nL2 = [0.1]\n',
    "bad controller option": '[grid]\npoint = ["nowhere"]\n',
}


@pytest.mark.parametrize("body", BAD_SPECS.values(), ids=BAD_SPECS.keys())
def test_bad_spec_one_line_exit_2_nothing_written(tmp_path, capsys, body):
    spec = tmp_path / "spec.toml"
    spec.write_text('case = "case2"\ncontroller = "pd"\n' + body)
    assert main([str(spec), "--workers", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexarm_mj.sweep: error: ") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_scheduler_that_does_not_answer_exit_2_nothing_written(tmp_path, capsys):
    with socket.socket() as s:  # a port with a listener that never speaks Dask
        s.bind(("127.0.0.1", 0))
        s.listen()
        spec = tmp_path / "spec.toml"
        spec.write_text('case = "case1"\ncontroller = "pd"\nduration = 0.5\n[grid]\nL2 = [0.1]\n')
        t0 = time.monotonic()
        rc = main([str(spec), "--scheduler", f"tcp://127.0.0.1:{s.getsockname()[1]}", "--timeout", "1",
                   "--out", str(tmp_path / "o")])
    assert rc == 2 and time.monotonic() - t0 < 15
    err = capsys.readouterr().err
    assert "did not answer within 1 s" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_busy_output_folder_needs_resume(tmp_path):
    (tmp_path / RESULTS).write_bytes(b"")
    with pytest.raises(ParameterError, match="resume"):
        run({"case": "case1", "controller": "pd", "grid": {"L2": [0.1]}}, tmp_path, workers=1)


def test_keys_follow_settings_and_version(monkeypatch):
    base = {"case": "case3", "controller": "voltage", "duration": 1.0}
    a = parse_spec(base | {"grid": {"motor": {"V": [6, 12.0]}, "ks": [400]}}).points()
    b = parse_spec(base | {"grid": {"motor.V": [6.0, 12.0], "ks": [400.0]}}).points()
    assert [p.key for p in a] == [p.key for p in b] and len({p.key for p in a}) == 2
    assert a[0].settings["motor"]["V"] == 6.0 and a[0].inputs == {"motor.V": 6, "ks": 400}
    monkeypatch.setattr(flexarm_mj, "__version__", "9.9.9")
    assert parse_spec(base | {"grid": {"motor.V": [6.0, 12.0], "ks": [400.0]}}).points()[0].key != a[0].key


def test_monte_carlo_draws_are_seeded_and_shared_by_grid_points():
    spec = {"case": "case2", "controller": "pd", "grid": {"L2": [0.05, 0.1]},
            "random": {"n": 5, "seed": 7, "bs": {"dist": "loguniform", "low": 100.0, "high": 1000.0}}}
    p1, p2 = parse_spec(spec).points(), parse_spec(spec).points()
    assert [p.key for p in p1] == [p.key for p in p2] and len(p1) == 10
    bs = np.array([p.inputs["bs"] for p in p1]).reshape(2, 5)
    np.testing.assert_array_equal(bs[0], bs[1])
    assert ((bs >= 100) & (bs <= 1000)).all() and len(set(bs[0])) == 5
    other = parse_spec(spec | {"random": {**spec["random"], "seed": 8}}).points()
    assert other[0].inputs["bs"] != p1[0].inputs["bs"]


def test_a_short_sweep_runs_in_this_process_and_a_long_one_on_dask(tmp_path, monkeypatch):
    """No worker count asked for: the 16-point example (~1 s of work) runs here, without starting
    Dask (report.workers 0, every row ok); with the threshold below its work it goes to the cluster."""
    from flexarm_mj.sweep import runner
    from flexarm_mj.sweep.spec import load_spec

    spec = load_spec(ROOT / "experiments" / "specs" / "example.toml")
    started = []
    monkeypatch.setattr(runner, "_start", lambda *a: started.append(a) or (_ for _ in ()).throw(KeyboardInterrupt))
    rep = run(spec, tmp_path / "a", progress=False, log=False)
    assert started == [] and rep.workers == 0 and rep.counts == {"ok": 16, "unstable": 0, "error": 0}
    assert rep.point_s * 16 <= runner.IN_PROCESS_WORK_S
    monkeypatch.setattr(runner, "IN_PROCESS_WORK_S", 0.0)
    with pytest.raises(KeyboardInterrupt):
        run(spec, tmp_path / "b", progress=False, log=False)
    assert len(started) == 1
