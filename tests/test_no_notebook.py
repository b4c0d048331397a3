"""The package, the docs, the README and pyproject.toml hold no lab notebook: no issue numbers, no
dates, no session history (measurements stay, as tables with the command that makes them)."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
FILES = [*ROOT.glob("flexarm_mj/**/*.py"), *ROOT.glob("docs/*.md"), ROOT / "README.md", ROOT / "pyproject.toml"]
NOTEBOOK = re.compile(r"\b[Ii]ssues? \d+|\b20\d\d-\d\d-\d\d\b|\(20\d\d-\d\d\)|\b(January|February|March|April|May|June|July|"
                      r"August|September|October|November|December) 20\d\d\b|\bthe lead\b|this session|previous session")


def test_no_lab_notebook():
    hits = [f"{p.relative_to(ROOT)}:{n}: {line.strip()[:80]}"
            for p in FILES if p.exists()
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if NOTEBOOK.search(line)]
    assert not hits, "lab notebook in the product:\n" + "\n".join(hits)


def test_the_pattern_catches_a_notebook_line():
    assert NOTEBOOK.search("# Speed (issue 14), measured 2026-12-13")
    assert not NOTEBOOK.search("Tusset et al. (2023), Table 2")
