"""The package's structure: no import cycle, no private name across modules, no arrow upward.

Imports are read from the source (every ``import``, module-level or inside a function), so a cycle
hidden by a function-level import is found too. Modules are split by concept, not by length: there
is no line cap. The layers, from the bottom up, are :data:`LAYERS`; a module may import its own
layer and the layers below, never one above (every module must belong to a layer).
"""

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "flexarm_mj"
#: The layers of the package, bottom up: (name, module prefixes). The most specific prefix wins.
LAYERS = (
    ("foundation", ("errors", "names", "model.paper", "model.fileio", "model.budgets",
                    "cli.boundary", "control.targets")),
    ("model", ("model",)),
    ("forms", ("model.symbolic", "control.design")),
    ("hardware", ("hardware",)),
    ("control", ("control",)),
    ("engines", ("engines", "export")),  # the controller as C (printer, counts-input sample, ctypes): loop="c" runs it
    ("api", ("api",)),
    ("identification", ("ident",)),     # the lab log, the fit and its report (the face exports them)
    ("linear analysis", ("analysis.loop", "analysis.loop_margins")),    # below the face, which exports analyze
    ("package face", ("",)),
    ("batch", ("sweep",)),
    ("presentation", ("visuals",)),
    ("analysis", ("analysis", "studies")),
    ("command line", ("cli", "run", "view", "mjcf", "__main__", "sweep.__main__")),
)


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


@functools.lru_cache(maxsize=None)
def _parse(text: str) -> tuple:
    """The import and attribute nodes of a source text's syntax tree (in ``ast.walk`` order: what the
    checks read), parsed and walked once per text (keyed by the text, so a planted or edited module
    is read anew; only these nodes are kept, not whole trees)."""
    return tuple(n for n in ast.walk(ast.parse(text)) if isinstance(n, (ast.Import, ast.ImportFrom, ast.Attribute)))


def _nodes(path: Path) -> tuple:
    return _parse(path.read_text(encoding="utf-8"))


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(mod: str):
    """(imported module, imported names) pairs of ``mod`` inside flexarm_mj."""
    path = MODULES[mod]
    is_pkg = path.name == "__init__.py"
    for node in _nodes(path):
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
        for node in _nodes(path):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                    and isinstance(node.value, ast.Name) and node.value.id in aliases):
                bad.append(f"{m} uses {node.value.id}.{node.attr}")
    assert not bad, "; ".join(bad)


def layer_of(mod: str) -> int:
    """Index in :data:`LAYERS` of a module ``flexarm_mj.<rest>``: its most specific (longest) prefix."""
    rest = mod[len("flexarm_mj."):] if mod.startswith("flexarm_mj.") else ""
    best, where = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (p == "" and rest == "") or (p and (rest == p or rest.startswith(p + "."))):
                if len(p) > best:
                    best, where = len(p), i
    return where


def test_every_module_has_a_layer():
    missing = [m for m in MODULES if layer_of(m) is None]
    assert not missing, f"modules in no layer of LAYERS: {missing}"


def test_no_arrow_upward():
    up = []
    for m in MODULES:
        lm = layer_of(m)
        if lm is None:
            continue
        for target, names, alias in _imports(m):
            if target not in MODULES or target == m or (target == "flexarm_mj" and not names and alias is None):
                continue      # `from . import dynamics` imports the submodule (its own entry), not the face
            lt = layer_of(target)
            if lt is not None and lt > lm:
                up.append(f"{m} ({LAYERS[lm][0]}) imports {target} ({LAYERS[lt][0]})")
    assert not up, "arrows upward: " + "; ".join(up)


def test_the_checks_can_fail(tmp_path, monkeypatch):
    """A planted cycle, a planted private import, a planted upward arrow and a module in no layer are found."""
    pkg = tmp_path / "flexarm_mj"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "errors.py").write_text("from .b import thing\n")            # foundation -> model layer: upward
    (pkg / "b.py").write_text("def f():\n    from .errors import _hidden\n")
    (pkg / "dynamics.py").write_text("from . import engines\n")       # model -> engines: upward
    (pkg / "engines.py").write_text("")
    me = __import__(__name__)
    monkeypatch.setattr(me, "ROOT", pkg)
    monkeypatch.setattr(me, "MODULES", _modules())
    monkeypatch.setattr(me, "LAYERS", LAYERS[:1] + (("model", ("b", "dynamics")),) + LAYERS[2:])
    with pytest.raises(pytest.fail.Exception, match="cycle"):
        test_no_import_cycle()
    with pytest.raises(AssertionError, match="_hidden"):
        test_no_private_name_across_modules()
    with pytest.raises(AssertionError, match=r"flexarm_mj\.errors \(foundation\) imports flexarm_mj\.b"):
        test_no_arrow_upward()
    with pytest.raises(AssertionError, match=r"flexarm_mj\.dynamics \(model\) imports flexarm_mj\.engines"):
        test_no_arrow_upward()
    (pkg / "stray.py").write_text("")
    monkeypatch.setattr(me, "MODULES", _modules())
    monkeypatch.setattr(me, "LAYERS", tuple(x for x in me.LAYERS if x[0] != "package face"))   # no catch-all
    with pytest.raises(AssertionError, match="stray"):
        test_every_module_has_a_layer()


def test_the_root_holds_few_modules_and_no_module_shadows_a_public_name():
    """At most 8 modules directly in ``flexarm_mj/``, and no module named as a public name of the face
    (``import flexarm_mj.<name>`` would rebind ``flexarm_mj.<name>`` to the module)."""
    import flexarm_mj

    root = sorted(p.stem for p in ROOT.glob("*.py"))
    assert len(root) <= 8, f"{len(root)} modules at the root: {root}"
    subs = {p.stem for p in ROOT.glob("*.py")} | {p.name for p in ROOT.iterdir() if (p / "__init__.py").exists()}
    shadowed = sorted(subs & set(flexarm_mj.__all__))
    assert not shadowed, f"modules named as public names: {shadowed}"
