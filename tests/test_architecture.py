"""The package's structure: no import cycle, no private name across modules, modules of a readable size.

Imports are read from the source (every ``import``, module-level or inside a function), so a cycle
hidden by a function-level import is found too.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "flexarm_mj"
MAX_LINES = 400


def _modules():
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(mod: str):
    """(imported module, imported names) pairs of ``mod`` inside flexarm_mj."""
    path = MODULES[mod]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "flexarm_mj":
                    yield a.name, [], a.asname or a.name
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(mod, is_pkg, node)
            if target.split(".")[0] != "flexarm_mj":
                continue
            names = [a.name for a in node.names]
            for a in node.names:   # `from . import dynamics` imports a module
                sub = f"{target}.{a.name}"
                if sub in MODULES:
                    yield sub, [], a.asname or a.name
            yield target, [n for n in names if f"{target}.{n}" not in MODULES], None


def _graph():
    g = {m: set() for m in MODULES}
    for m in MODULES:
        for target, _, _ in _imports(m):
            if target in MODULES and target != m:
                g[m].add(target)
    return g


def test_no_import_cycle():
    g = _graph()
    # edges from a package's __init__ to its own submodules are how packages re-export: an edge
    # submodule -> its parent package is the implicit one Python adds; neither makes a cycle of
    # code dependencies, so only edges between different branches of the tree count.
    def real(a, b):
        return not (b.startswith(a + ".") or a.startswith(b + "."))

    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(g[m]):
            if not real(m, n):
                continue
            if state.get(n) == 1:
                cyc = stack[stack.index(n):] + [n]
                pytest.fail("import cycle: " + " -> ".join(cyc))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)


def test_no_private_name_across_modules():
    bad = []
    for m, path in MODULES.items():
        aliases = set()
        for target, names, alias in _imports(m):
            bad += [f"{m} imports {target}.{n}" for n in names if n.startswith("_") and not n.startswith("__")]
            if alias and target in MODULES:
                aliases.add(alias.split(".")[0] if "." not in alias else alias)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and node.value.id in aliases):
                bad.append(f"{m} uses {node.value.id}.{node.attr}")
    assert not bad, "; ".join(bad)


def test_modules_of_readable_size():
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_the_checks_can_fail(tmp_path, monkeypatch):
    """A planted cycle and a planted private import are found."""
    pkg = tmp_path / "flexarm_mj"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import thing\n")
    (pkg / "b.py").write_text("def f():\n    from .a import _hidden\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", pkg)
    monkeypatch.setattr(__import__(__name__), "MODULES", _modules())
    with pytest.raises(pytest.fail.Exception, match="cycle"):
        test_no_import_cycle()
    with pytest.raises(AssertionError, match="_hidden"):
        test_no_private_name_across_modules()
