"""Every name and number has one owner: no ordinary module lists in ``__all__`` a name it imports
(a re-export; the package faces ``__init__`` are the exception), and the paper's metric window and
the output interval are spelled only where they are defined."""

from __future__ import annotations

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODULES = sorted(p for p in ROOT.glob("flexarm_mj/**/*.py") if p.name not in ("__init__.py", "__main__.py"))


def reexports(source: str) -> list[str]:
    tree = ast.parse(source)
    imported, listed = set(), []
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            imported |= {a.asname or a.name for a in node.names}
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            listed = list(ast.literal_eval(node.value))
    return [n for n in listed if n in imported]


def test_no_module_reexports_a_name():
    bad = {str(p.relative_to(ROOT)): r for p in MODULES if (r := reexports(p.read_text(encoding="utf-8")))}
    assert not bad, bad


def test_the_reexport_check_can_fail():
    assert reexports("from a import b, c\n__all__ = ['b', 'd']\ndef d(): pass\n") == ["b"]


OWNED = {  # pattern -> the one module allowed to spell it
    r"\(15\.0, 20\.0\)": "flexarm_mj/model/metrics.py",
    r"dt_out(: float)? ?= ?1e-3\b": None,                      # DT_OUT (engines/base.py) owns it as an Option
    r"^def x_from_qpos_qvel\b": "flexarm_mj/engines/mujoco_arm.py",
}


def test_numbers_and_helpers_are_spelled_by_their_owner_only():
    hits = []
    for pat, owner in OWNED.items():
        rx = re.compile(pat, re.M)
        for p in MODULES:
            rel = str(p.relative_to(ROOT))
            if rel != owner and rx.search(p.read_text(encoding="utf-8")):
                hits.append(f"{rel}: {pat}")
    assert not hits, hits


def test_one_xp_namespace_for_physics_and_laws():
    import inspect
    import math

    import numpy as np

    from flexarm_mj.model import arm_terms
    from flexarm_mj.model.forms import MATH, NUMPY
    from flexarm_mj.model.symbolic import CASADI

    assert vars(MATH).keys() == vars(NUMPY).keys() == vars(CASADI).keys()
    with_xp = [n for n in arm_terms.__all__ if callable(getattr(arm_terms, n))
               and "xp" in inspect.signature(getattr(arm_terms, n)).parameters]
    assert len(with_xp) >= 10
    for name in with_xp:
        assert inspect.signature(getattr(arm_terms, name)).parameters["xp"].default in (MATH, NUMPY), name
    a = np.array([-2.0, -0.0, 0.0, 0.5, np.nan])
    for f in ("sign", "tanh"):
        assert np.array_equal([getattr(MATH, f)(float(v)) for v in a], getattr(NUMPY, f)(a), equal_nan=True), f
        assert np.allclose([float(getattr(CASADI, f)(float(v))) for v in a[:4]], getattr(NUMPY, f)(a[:4]), rtol=0,
                           atol=1e-15), f
    assert MATH.sign(math.nan) != MATH.sign(math.nan)
