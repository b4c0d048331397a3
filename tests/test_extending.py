"""``docs/extending.md`` done as it says: a toy law with one declared option (``scale``), in one
file registered as a plugin through ``FLEXARM_MJ_PLUGINS``, runs on both engines on the fast path
(CVODES, no fallback), in ``fm.analyze``, in a sweep whose grid has the option and from the command
line with the option as a flag."""

import json
import os
import pathlib
import re
import sys

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.control import REGISTRY
from flexarm_mj.names import POS

#: The whole extension, as ``docs/extending.md`` writes it: the page's code block, a law with its
#: formula written once (``terms``), its option ``scale`` declared once and its registry entry.
DOC = pathlib.Path(__file__).resolve().parents[1] / "docs" / "extending.md"
TOY = re.search(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S).group(1)


@pytest.fixture
def toy(tmp_path, monkeypatch):
    (tmp_path / "my_laws.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(tmp_path))
    env = dict(os.environ, FLEXARM_MJ_PLUGINS="my_laws",
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("FLEXARM_MJ_PLUGINS", "my_laws")
    sys.modules.pop("my_laws", None)
    from flexarm_mj.control import registry

    registry.load_plugins()
    yield env
    REGISTRY.pop("toy", None)
    registry._PLUGINS_LOADED.discard("my_laws")
    sys.modules.pop("my_laws", None)


def test_a_registered_my_laws_runs_on_both_engines_on_the_fast_path(toy):
    assert "toy" in REGISTRY
    pd = fm.simulate("case1", "pd", duration=1.0)
    for engine in ("analytic", "mujoco"):
        r = fm.simulate("case1", "toy", engine=engine, duration=1.0)      # scale's default, 1: pd's gain
        assert r.controller == "toy" and r.info["method"] == "cvodes" and "fallback" not in r.info
        assert np.abs(r.x - pd.x)[:, POS].max() < 1e-7           # the same gain as pd, the same run
    ref = fm.simulate("case1", "toy", duration=1.0, method="radau", rtol=1e-10, atol=1e-10)
    assert np.abs(ref.x - pd.x)[:, POS].max() < 3e-8


def test_the_my_lawss_option_reaches_simulate_and_analyze(toy):
    """``scale=1.5`` reaches the compiled law (CVODES, no fallback, the same run as scipy's), and
    fm.analyze: the closed-loop poles move with it."""
    r = fm.simulate("case1", "toy", duration=1.0, scale=1.5)
    assert r.info["method"] == "cvodes" and "fallback" not in r.info
    ref = fm.simulate("case1", "toy", duration=1.0, scale=1.5, method="radau", rtol=1e-10, atol=1e-10)
    assert np.abs(r.x - ref.x)[:, POS].max() < 3e-8
    one = fm.simulate("case1", "toy", duration=1.0)
    assert np.abs(r.x - one.x)[:, POS].max() > 1e-4                # the option changed the run
    a1, a15 = fm.analyze("case1", "toy"), fm.analyze("case1", "toy", scale=1.5)
    assert np.allclose(np.sort_complex(a1.poles), np.sort_complex(fm.analyze("case1", "pd").poles))
    assert not np.allclose(np.sort_complex(a1.poles), np.sort_complex(a15.poles))
    with pytest.raises(fm.ParameterError, match="scale"):
        fm.simulate("case1", "toy", duration=0.1, scale=-1.0)      # its declared check
    with pytest.raises(fm.ParameterError, match="does not apply"):
        fm.simulate("case1", "pd", duration=0.1, scale=1.5)


def test_the_my_laws_in_a_sweep_and_on_the_command_line(toy, tmp_path, monkeypatch):
    """A sweep whose grid has the law's option, on a new cluster (its worker processes register
    the toy through FLEXARM_MJ_PLUGINS), and ``python -m flexarm_mj.run ... --scale 1.5``."""
    import subprocess

    from flexarm_mj.sweep import read_table, run

    monkeypatch.setenv("PYTHONPATH", toy["PYTHONPATH"])          # the workers find my_laws.py
    spec = {"case": "case1", "controller": "toy", "duration": 0.2, "grid": {"scale": [1.0, 1.5]}}
    run(spec, tmp_path / "sweep", workers=1, progress=False, log=False)
    t = read_table(tmp_path / "sweep")
    assert list(t["status"]) == ["ok", "ok"] and np.all(np.isfinite(t["e1"]))
    assert sorted(t["scale"]) == [1.0, 1.5] and t["e1"][0] != t["e1"][1]
    out = tmp_path / "cli"
    cmd = [sys.executable, "-m", "flexarm_mj.run", "case1", "--controller", "toy", "--scale", "1.5",
           "--duration", "0.2", "--out", str(out), "--quiet"]
    done = subprocess.run(cmd, env=toy, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(next(out.glob("*_summary.json")).read_text())
    assert [(r["controller"], r["engine"]) for r in summary["runs"]] == [("toy", "analytic"), ("toy", "mujoco")]
    assert any("scale_1.5" in p.name for p in out.iterdir())      # the option is in the output name
    bad = subprocess.run([*cmd[:6], "--scale=-1", *cmd[8:]], env=toy, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "scale" in bad.stderr and "Traceback" not in bad.stderr
