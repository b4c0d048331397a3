"""The experiment scripts load and parse their options (a smoke check, not their results).

Each script is imported under its own module name (its ``main`` guard does not fire) and its
``main(["--help"])`` is called: a name a refactor removed from the package, or a module-level
computation that no longer works, fails here instead of when a user runs the script. One
subprocess for all of them (the scripts set thread variables and import the engines at load time).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "experiments").glob("*.py"))

CHECK = r"""
import contextlib, importlib.util, io, sys
bad = []
for path in sys.argv[1:]:
    name = "experiment_" + path.rsplit("/", 1)[-1][:-3]
    try:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        with contextlib.redirect_stdout(io.StringIO()) as out:
            try:
                mod.main(["--help"])
            except SystemExit as exc:
                if exc.code not in (0, None):
                    raise
        if "usage" not in out.getvalue():
            raise RuntimeError("--help printed no usage")
    except BaseException as exc:
        bad.append(f"{path}: {type(exc).__name__}: {exc}")
print("\n".join(bad))
sys.exit(1 if bad else 0)
"""


def test_every_experiment_loads_and_answers_help():
    assert len(SCRIPTS) >= 10
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-c", CHECK, *map(str, SCRIPTS)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]
