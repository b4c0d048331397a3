"""Arm parameters: Table 1 of Tusset et al. (2023), the case-2 variants, TOML overrides, validation."""

from __future__ import annotations

import dataclasses
import math
import numbers
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from flexarm_mj.errors import ParameterError

__all__ = ["ArmParams", "VARIANTS", "BOUNDS", "DERIVED_BOUNDS", "variant", "load_params",
           "check_number"]


# Rules: "positive" (> 0), "nonnegative" (>= 0), "finite" (any finite real).
_RULES = {
    "M1": "positive", "M2": "positive", "L1": "positive", "L2": "positive",
    "g": "nonnegative", "kt": "positive", "ks": "positive", "bs": "nonnegative",
    "ka": "nonnegative", "bv": "nonnegative", "J": "positive", "fc1": "nonnegative", "fc2": "nonnegative",
}
_RULE_TEXT = {"positive": "must be a finite number > 0", "nonnegative": "must be a finite number >= 0",
              "finite": "must be a finite number"}

#: Plausibility bounds of every parameter (inclusive, SI units), documented in the README. They
#: are wide — from a desk-top arm to a crane — but refuse values that no arm has and that make the
#: equations or MuJoCo lose their meaning (under- or overflow, a mass matrix singular to rounding).
BOUNDS: dict[str, tuple[float, float, str]] = {
    "M1": (1e-4, 1e4, "kg"), "M2": (1e-4, 1e4, "kg"),
    "L1": (1e-3, 100.0, "m"), "L2": (1e-3, 100.0, "m"),
    "g": (0.0, 100.0, "m/s^2"), "kt": (1e-4, 1e3, "N m/A"),
    "ks": (1e-3, 1e9, "N m/rad"), "bs": (0.0, 1e7, "N m s/rad"),
    "ka": (0.0, 1e6, "N m s/rad"), "bv": (0.0, 1e4, "N m s/rad"),
    "J": (1e-8, 10.0, "kg m^2"),
    "fc1": (0.0, 1e4, "N m"), "fc2": (0.0, 1e4, "N m"),
}
#: Bounds on derived quantities: (description, function of the params, low, high, unit).
DERIVED_BOUNDS = (
    ("link-2 inertia M2·L2²", lambda p: p.M2 * p.L2 ** 2, 1e-9, 1e6, "kg m^2"),
    ("inertia ratio (M1+M2)L1²/(M2·L2²)", lambda p: (p.M1 + p.M2) * p.L1 ** 2 / (p.M2 * p.L2 ** 2), 0.0, 1e9, ""),
    ("transmission frequency sqrt(ks/J)", lambda p: math.sqrt(p.ks / p.J), 0.0, 1e8, "rad/s"),
)


def check_number(kind: str, name: str, value, rule: str, bounds: tuple | None = None) -> float:
    """Validate one numeric parameter against ``rule`` ("positive", "nonnegative", "finite") and
    optional plausibility ``bounds`` (low, high, unit).

    Returns the value as float; raises :class:`ParameterError` naming ``kind`` ``name`` and the rule.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or type(value).__name__ == "bool_":
        raise ParameterError(f"{kind} {name!r} {_RULE_TEXT[rule]}, got {value!r} ({type(value).__name__})")
    try:
        v = float(value)
    except OverflowError:
        raise ParameterError(f"{kind} {name!r} {_RULE_TEXT[rule]}, got an integer beyond the float range") from None
    if not math.isfinite(v) or (rule == "positive" and v <= 0) or (rule == "nonnegative" and v < 0):
        raise ParameterError(f"{kind} {name!r} {_RULE_TEXT[rule]}, got {value!r}")
    if bounds is not None and not bounds[0] <= v <= bounds[1]:
        raise ParameterError(f"{kind} {name!r} = {v:g} is outside the plausible range [{bounds[0]:g}, {bounds[1]:g}]"
                             f" {bounds[2]}".rstrip())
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
        Viscous friction of the link joints [N m s/rad]: ka·θ̇1 on link 1 and ka·θ̇2 on link 2, where
        θ̇2 is link 2's rate relative to link 1 (both engines; θ2 is a relative angle), so link 2's
        friction acts in its own joint. Table 1 prints the unit N m/rad; Eq. 8 multiplies it by a
        velocity.
    bv : float
        Motor viscous friction [N m s/rad].
    J : float
        Rotor inertia of each motor [kg m^2].
    fc1, fc2 : float
        Coulomb (dry) friction of the link joints [N m]: the smooth torque
        −fc·tanh(θ̇/ω_ε) on link 1 (θ̇1) and in joint 2 (θ̇2, relative, as ``ka``), ω_ε =
        :data:`~flexarm_mj.model.arm_terms.COULOMB_OMEGA_EPS` (:func:`~flexarm_mj.model.arm_terms.coulomb_terms`;
        both engines). Default 0: no friction (the paper's arm; the term is then skipped).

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
    fc1: float = 0.0
    fc2: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_number("parameter", f.name, getattr(self, f.name), _RULES[f.name],
                                                          BOUNDS[f.name]))
        for what, fun, lo, hi, unit in DERIVED_BOUNDS:
            v = fun(self)
            if not lo <= v <= hi:
                raise ParameterError(f"parameters give {what} = {v:.3g} {unit}, outside the range the equations "
                                     f"and MuJoCo represent [{lo:g}, {hi:g}]".replace("  ", " "))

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
    if not isinstance(name, str) or name not in VARIANTS:
        raise ParameterError(f"unknown variant {name!r}; known variants: {', '.join(VARIANTS)}")
    return (base or ArmParams()).replace(**VARIANTS[name])


#: Largest parameter file read [bytes]; a parameter file is a few lines.
MAX_PARAMS_FILE = 64 * 1024


def load_params(path: str | Path, base: ArmParams | None = None) -> ArmParams:
    """Load an :class:`ArmParams` from a TOML file (see :meth:`ArmParams.from_toml`).

    Every failure — missing, unreadable, too large (> 64 KiB), not UTF-8, not TOML, nested too
    deeply, a ``params`` key that is not a table, a value of the wrong type, an unknown name — is
    one :class:`ParameterError` naming the file.
    """
    path = Path(path)
    where = f"params file {str(path)!r}"
    if str(path) in ("", "."):
        raise ParameterError("params file name is empty")
    try:
        if path.is_dir():
            raise ParameterError(f"{where} is a folder, not a file")
        if path.exists() and not path.is_file():      # a FIFO would block the read, a device never end
            raise ParameterError(f"{where} is not a regular file (a FIFO, socket or device)")
        size = path.stat().st_size
        if size > MAX_PARAMS_FILE:
            raise ParameterError(f"{where} is {size} bytes; a parameter file is at most {MAX_PARAMS_FILE} bytes")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_PARAMS_FILE + 1)
        data = tomllib.loads(raw.decode("utf-8"))
    except ParameterError:
        raise
    except FileNotFoundError:
        raise ParameterError(f"{where} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{where} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"{where} is not UTF-8 text") from None
    except RecursionError:
        raise ParameterError(f"{where} is nested too deeply to be a parameter file") from None
    except (OSError, ValueError) as exc:   # permissions, name too long, ...; ValueError: embedded NUL
        raise ParameterError(f"{where} cannot be read: {exc}") from None
    table: dict[str, Any] = {}
    if "params" in data:
        if not isinstance(data["params"], dict):
            raise ParameterError(f"{where}: 'params' must be a table ([params]), got {type(data['params']).__name__}")
        table.update(data["params"])
    for k, v in data.items():
        if k == "params":
            continue
        if k in table:
            raise ParameterError(f"{where}: {k!r} is given both at top level and under [params]")
        table[k] = v
    params = base or ArmParams()
    name = table.pop("variant", None)
    try:
        if name is not None:
            if not isinstance(name, str):
                raise ParameterError(f"'variant' must be a string, got {name!r}")
            params = variant(name, params)
        for k, v in table.items():
            if isinstance(v, (dict, list)):
                raise ParameterError(f"{k!r} must be a number, got a {'table' if isinstance(v, dict) else 'list'}")
        return params.replace(**table)
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None
