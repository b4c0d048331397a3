"""Small helpers shared by the report templates (``*_text`` modules and the experiment scripts).

A template formats computed fields only: :func:`word` turns a boolean computed by an analysis into
the report's wording, :func:`fmt` prints a number that may be missing.
"""

from __future__ import annotations

import math

__all__ = ["word", "fmt"]


def word(flag, yes: str, no: str) -> str:
    """``yes`` if ``flag`` is true, else ``no`` (a verdict's wording picked from a computed boolean)."""
    return yes if flag else no


def fmt(v, spec: str = ".3g") -> str:
    """``v`` formatted with the format ``spec``; "—" for None or a non-finite float; a tuple as "a–b"."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, tuple):
        return "–".join(format(x, spec) for x in v)
    return format(v, spec)
