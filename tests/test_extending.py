"""``docs/extending.md`` done as it says: a toy law in one file plus one registry entry runs on both
engines on the fast path, in a sweep and from the command line."""

import json
import os
import sys
import textwrap

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.control import REGISTRY
from flexarm_mj.names import POS

#: The whole extension: a law with its formula written once (``terms``) and its registry entry.
TOY = textwrap.dedent('''
    """A toy law: the pd gain without the paper's name, u = K (x_ref - x)."""
    import numpy as np

    from flexarm_mj.control import Entry, FormLaw, register
    from flexarm_mj.control.design import design_lqr


    class Toy(FormLaw):
        name, n_states = "toy", 0

        def __init__(self, K):
            self.K = np.asarray(K, float)

        def terms(self, t, x, z, xr, v, xp):          # v = K row by row; one formula for numbers and symbols
            u = tuple(sum(v[8 * i + j] * (xr[j] - x[j]) for j in range(8)) for i in range(2))
            return u, ()

        def form_values(self):
            return tuple(self.K.ravel())

        def form(self):
            return ("toy",), self.form_values()

        def jacobians(self, t, x, z, xr):
            return -self.K, np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))


    def make(K, design, params, spec, reference, **options):
        return Toy(K)


    register(Entry("toy", make, ("case1", "case2"), ("corrected",), summary="pd's gain, as a user's own law"))
''')


@pytest.fixture
def toy(tmp_path, monkeypatch):
    (tmp_path / "toy_law.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(tmp_path))
    env = dict(os.environ, FLEXARM_MJ_PLUGINS="toy_law",
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("FLEXARM_MJ_PLUGINS", "toy_law")
    sys.modules.pop("toy_law", None)
    from flexarm_mj.control import registry

    registry.load_plugins()
    yield env
    REGISTRY.pop("toy", None)
    registry._PLUGINS_LOADED.discard("toy_law")
    sys.modules.pop("toy_law", None)


def test_a_registered_toy_law_runs_on_both_engines_on_the_fast_path(toy):
    assert "toy" in REGISTRY
    pd = fm.simulate("case1", "pd", duration=1.0)
    for engine in ("analytic", "mujoco"):
        r = fm.simulate("case1", "toy", engine=engine, duration=1.0)
        assert r.controller == "toy" and r.info["method"] == "cvodes" and "fallback" not in r.info
        assert np.abs(r.x - pd.x)[:, POS].max() < 1e-7           # the same gain as pd, the same run
    ref = fm.simulate("case1", "toy", duration=1.0, method="radau", rtol=1e-10, atol=1e-10)
    assert np.abs(ref.x - pd.x)[:, POS].max() < 3e-8


def test_the_toy_law_in_a_sweep_and_on_the_command_line(toy, tmp_path, monkeypatch, capsys):
    """A sweep on a new cluster (its worker processes register the toy through FLEXARM_MJ_PLUGINS)
    and the command line's entry point."""
    from flexarm_mj.cli.run import main
    from flexarm_mj.sweep import read_table, run

    monkeypatch.setenv("PYTHONPATH", toy["PYTHONPATH"])          # the workers find toy_law.py
    spec = {"case": "case1", "controller": "toy", "duration": 0.2, "grid": {"ks": [400.0, 450.0]}}
    run(spec, tmp_path / "sweep", workers=1, progress=False, log=False)
    t = read_table(tmp_path / "sweep")
    assert list(t["status"]) == ["ok", "ok"] and np.all(np.isfinite(t["e1"]))
    out = tmp_path / "cli"
    assert main(["case1", "--controller", "toy", "--duration", "0.2", "--out", str(out), "--quiet"]) == 0, \
        capsys.readouterr().err
    summary = json.loads(next(out.glob("*_summary.json")).read_text())
    assert [(r["controller"], r["engine"]) for r in summary["runs"]] == [("toy", "analytic"), ("toy", "mujoco")]
