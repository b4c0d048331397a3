"""Declared options: a default, a check and a one-line description with the unit, written once.

The engines declare their options (a plant's, a stepper's) and the control laws theirs
(:attr:`flexarm_mj.control.Entry.options`) with the same :class:`Option`; from the declarations
come the checks of :func:`flexarm_mj.simulate`, the command line's flags, help texts and
defaults, and the keys a sweep accepts. This module sits below both layers so that both use one
class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from flexarm_mj.errors import ParameterError

__all__ = ["Option", "positive_float", "optional_positive_float", "one_of", "positive_int", "optional_positive_int",
           "optional_callable"]


@dataclass(frozen=True)
class Option:
    """A declared option: its default, a check that returns the normalised value or raises
    :class:`ParameterError`, and a one-line description with the unit. A callable ``default``
    is called with the law (a default that depends on it, e.g. a physics step dividing the
    control period)."""

    default: Any
    check: Callable[[str, Any], Any]
    doc: str = ""
    computed: bool = False
    #: text → value for the command line and text files (``None``: by the default's type, see
    #: :meth:`from_text`).
    parse: Callable[[str], Any] | None = None

    def default_for(self, law):
        return self.default(law) if self.computed else self.default

    def takes_text(self) -> bool:
        """Whether a value can be written as text (a command-line flag): a ``parse``, or a default
        that is a bool, an int, a float or a str."""
        return self.parse is not None or (not self.computed and isinstance(self.default, (bool, int, float, str)))

    def from_text(self, name: str, text: str):
        """The checked value of ``text``: through ``parse``, or read as the default's type (an
        ``int``, a ``float``, a ``str``; a bool is "true"/"false"). :class:`ParameterError` names
        ``name`` when it cannot be read or fails the check."""
        if not self.takes_text():
            raise ParameterError(f"option {name!r} cannot be given as text")
        kind = self.parse or (_boolean if isinstance(self.default, bool) else type(self.default))
        try:
            value = kind(text)
        except (TypeError, ValueError):
            what = getattr(kind, "__name__", "value")
            raise ParameterError(f"option {name!r} must be a{'n' if what[0] in 'aeiou' else ''} {what}, "
                                 f"got {text!r}") from None
        return self.check(name, value)


def _boolean(text: str) -> bool:
    t = text.strip().lower()
    if t in ("true", "1", "yes", "on"):
        return True
    if t in ("false", "0", "no", "off"):
        return False
    raise ValueError(text)


def positive_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"option {name!r} must be a finite number > 0, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ParameterError(f"option {name!r} must be a finite number > 0, got {value!r}")
    return v


def optional_positive_float(name: str, value):
    return None if value is None else positive_float(name, value)


def one_of(*choices):
    def check(name: str, value):
        v = value.lower() if isinstance(value, str) else value
        if v not in choices:
            raise ParameterError(f"option {name!r} must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return v

    return check


def positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"option {name!r} must be an integer >= 1, got {value!r}")
    return int(value)


def optional_positive_int(name: str, value):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"option {name!r} must be an integer >= 1 or None, got {value!r}")
    return int(value)


def optional_callable(name: str, value):
    if value is not None and not callable(value):
        raise ParameterError(f"option {name!r} must be a callable or None, got {type(value).__name__}")
    return value


