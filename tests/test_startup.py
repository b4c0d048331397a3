"""Start-up: an analytic run loads neither MuJoCo nor matplotlib (nor python-control or
scipy.signal, which pull matplotlib in), checked in a fresh process. The time it takes is a
benchmark (``experiments/bench_first_run.py``), not a test."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
UNUSED = ("mujoco", "matplotlib", "control", "scipy.signal")


def loaded_after(code: str) -> list[str]:
    probe = f"import sys\n{code}\nprint(sorted(m for m in {UNUSED!r} if m in sys.modules))"
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    return eval(p.stdout.strip().splitlines()[-1])


def test_an_analytic_run_loads_no_mujoco_nor_matplotlib():
    assert loaded_after("import flexarm_mj as fm\nr = fm.simulate('case1', 'pd', duration=0.5)\n"
                        "assert r.info['method'] == 'cvodes', r.info") == []


def test_the_probe_sees_a_module_that_is_loaded():
    # the same probe after a MuJoCo run: it must report mujoco (else the test above proves nothing)
    assert "mujoco" in loaded_after("import flexarm_mj as fm\nfm.simulate('case1', 'pd', engine='mujoco', duration=0.1)")
