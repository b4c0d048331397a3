"""Arm parameters: Table 1 of Tusset et al. (2023), the case-2 variants, TOML overrides, validation."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from .errors import ParameterError

__all__ = ["ArmParams", "ParameterError", "VARIANTS", "variant", "load_params"]


# Rules: "positive" (> 0), "nonnegative" (>= 0), "finite" (any finite real).
_RULES = {
    "M1": "positive", "M2": "positive", "L1": "positive", "L2": "positive",
    "g": "nonnegative", "kt": "positive", "ks": "positive", "bs": "nonnegative",
    "ka": "nonnegative", "bv": "nonnegative", "J": "positive",
}
_RULE_TEXT = {"positive": "must be a finite number > 0", "nonnegative": "must be a finite number >= 0",
              "finite": "must be a finite number"}


def check_number(kind: str, name: str, value, rule: str) -> float:
    """Validate one numeric parameter against ``rule`` ("positive", "nonnegative", "finite").

    Returns the value as float; raises :class:`ParameterError` naming ``kind`` ``name`` and the rule.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{kind} {name!r} {_RULE_TEXT[rule]}, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v) or (rule == "positive" and v <= 0) or (rule == "nonnegative" and v < 0):
        raise ParameterError(f"{kind} {name!r} {_RULE_TEXT[rule]}, got {value!r}")
    return v


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the two-link flexible-joint arm (defaults: the paper's Table 1).

    Both joints share one transmission (``ks``, ``bs``) and one motor type (``J``, ``bv``, ``kt``),
    as in the paper. Angles are measured from the upward vertical (potential energy of Eq. 3).

    Parameters
    ----------
    M1, M2 : float
        Point masses at the tips of link 1 and link 2 [kg].
    L1, L2 : float
        Link lengths [m].
    g : float
        Gravitational acceleration [m/s^2].
    kt : float
        Motor torque constant [N m/A].
    ks : float
        Transmission (joint) stiffness [N m/rad].
    bs : float
        Transmission (joint) damping [N m s/rad].
    ka : float
        Viscous friction on the absolute link velocities [N m s/rad] (Table 1 prints the unit
        N m/rad; Eq. 8 multiplies it by a velocity).
    bv : float
        Motor viscous friction [N m s/rad].
    J : float
        Rotor inertia of each motor [kg m^2].

    Examples
    --------
    >>> p = ArmParams().replace(L2=0.05)
    >>> p.L2
    0.05
    """

    M1: float = 1.0
    M2: float = 1.0
    L1: float = 0.8
    L2: float = 0.8
    g: float = 9.8
    kt: float = 0.8
    ks: float = 450.0
    bs: float = 510.0
    ka: float = 6.0
    bv: float = 0.02
    J: float = 0.0002

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_number("parameter", f.name, getattr(self, f.name), _RULES[f.name]))

    def replace(self, **changes: float) -> "ArmParams":
        """Return a copy with some parameters changed (validated; unknown names raise)."""
        _check_keys(changes)
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """All parameters as a plain ``{name: value}`` dict (SI units)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_toml(cls, path: str | Path, base: "ArmParams | None" = None) -> "ArmParams":
        """Read overrides from a TOML file.

        The file holds ``name = value`` pairs at top level or under a ``[params]`` table, and may
        name a case-2 variant with ``variant = "L2_0.05_M2_1"`` (applied first).
        """
        return load_params(path, base)


def _check_keys(changes: Mapping[str, Any]) -> None:
    known = set(_RULES)
    for key in changes:
        if key not in known:
            raise ParameterError(
                f"unknown parameter {key!r}; known parameters: {', '.join(sorted(known))}")


#: Case-2 variants (L2 [m], M2 [kg]) studied in Section 4.2. The paper labels the fourth one
#: inconsistently: Table 6 and Fig. 7 say L2 = 0.10 m, M2 = 0.05 kg, while the fourth column of
#: Tables 7 and 8 is headed L2 = 0.05 m, M2 = 0.1 kg. Both are kept.
VARIANTS: dict[str, dict[str, float]] = {
    "L2_0.05_M2_1": {"L2": 0.05, "M2": 1.0},     # Table 3 / Fig. 4
    "L2_0.10_M2_1": {"L2": 0.10, "M2": 1.0},     # Table 4 / Fig. 5
    "L2_0.10_M2_0.1": {"L2": 0.10, "M2": 0.1},   # Table 5 / Fig. 6
    "L2_0.10_M2_0.05": {"L2": 0.10, "M2": 0.05},  # Table 6 / Fig. 7
    "L2_0.05_M2_0.1": {"L2": 0.05, "M2": 0.1},   # heading of Tables 7-8, 4th column
}


def variant(name: str, base: ArmParams | None = None) -> ArmParams:
    """Parameters of a named case-2 variant (see ``VARIANTS``) applied to ``base`` (Table 1)."""
    if name not in VARIANTS:
        raise ParameterError(f"unknown variant {name!r}; known variants: {', '.join(VARIANTS)}")
    return (base or ArmParams()).replace(**VARIANTS[name])


def load_params(path: str | Path, base: ArmParams | None = None) -> ArmParams:
    """Load an :class:`ArmParams` from a TOML file (see :meth:`ArmParams.from_toml`)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"params file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"params file {str(path)!r} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"params file {str(path)!r} is not valid TOML: {exc}") from None
    table = dict(data.get("params", {})) if isinstance(data.get("params"), dict) else {}
    for k, v in data.items():
        if k not in ("params",):
            table[k] = v
    params = base or ArmParams()
    name = table.pop("variant", None)
    if name is not None:
        params = variant(str(name), params)
    try:
        return params.replace(**table)
    except ParameterError as exc:
        raise ParameterError(f"params file {str(path)!r}: {exc}") from None
