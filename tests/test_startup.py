"""Start-up: an analytic run loads neither MuJoCo nor matplotlib (nor python-control or
scipy.signal, which pull matplotlib in), checked in a fresh process. The time it takes is a
benchmark (``experiments/bench_first_run.py``), not a test."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import flexarm_mj as fm
from flexarm_mj import engines

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
UNUSED = ("mujoco", "matplotlib", "control", "scipy.signal")


def loaded_after(*steps: str) -> list[list[str]]:
    """The modules of UNUSED loaded after each step of code, run in turn in one fresh process."""
    probe = "import sys\n" + "".join(
        f"{code}\nprint(sorted(m for m in {UNUSED!r} if m in sys.modules))\n" for code in steps)
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    return [eval(line) for line in p.stdout.strip().splitlines()[-len(steps):]]


@pytest.fixture(scope="module")
def probed():
    """One fresh process: an analytic run, then a MuJoCo run (what each has loaded by its end)."""
    return loaded_after("import flexarm_mj as fm\nr = fm.simulate('case1', 'pd', duration=0.5)\n"
                        "assert r.info['method'] == 'cvodes', r.info\n"
                        "fm.simulate('case1', 'pd', duration=0.1, method='cvodes', rtol=1e-8)",
                        "fm.simulate('case1', 'pd', engine='mujoco', duration=0.1)")


def test_an_analytic_run_loads_no_mujoco_nor_matplotlib(probed):
    assert probed[0] == []


def test_the_probe_sees_a_module_that_is_loaded(probed):
    # the same probe after a MuJoCo run in that process: it must report mujoco (else the test
    # above proves nothing)
    assert "mujoco" in probed[1]


def test_an_analytic_path_and_its_options_load_no_stepper_it_cannot_run(monkeypatch):
    """Every analytic path, with its options, is found and checked without loading ``mj_step``
    (whose module imports MuJoCo): a loader that raises stands in for it."""
    def refuse():
        raise AssertionError("the mj_step stepper was loaded for an analytic run")

    monkeypatch.setattr(engines, "_LOADED", {})
    monkeypatch.setitem(engines.STEPPERS, "mj_step", engines.StepperEntry("mj_step", refuse))
    assert "rtol" in engines.engine_options("analytic") and "dt" not in engines.engine_options("analytic")
    for m in engines.METHODS:
        engines.options_of("analytic", m)
    r = fm.simulate("case1", "pd", duration=0.05, method="cvodes", rtol=1e-8, atol=1e-8, dt_out=1e-3)
    assert r.info["method"] == "cvodes"
    with pytest.raises(AssertionError, match="mj_step stepper was loaded"):
        engines.options_of("mujoco", "mj_step")            # the stand-in is live: a load would be seen
