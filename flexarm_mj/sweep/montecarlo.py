"""The Monte-Carlo entries of a sweep spec beyond the drawn parameters (``docs/sweeps.md``).

- ``design = "nominal"`` under ``[fixed]``, or a top-level ``[design]`` table of ArmParams fields:
  the controller is designed on those parameters (``design_params`` of
  :func:`flexarm_mj.control.make_controller`) while the plant of each point varies. Without them
  each controller keeps its own default (the ``lab`` controller designs on the point's own
  parameters; the continuous laws on Table 1).
- per-point noise seeds: when the sensor ``noise`` [counts, σ] of the ``lab`` controller is set
  (``[fixed]`` or ``[grid]``) and its ``seed`` is not, each point with noise > 0 gets its own seed
  (:func:`noise_seed`), so that n draws are n noise realisations and a rerun is bit-identical.
- ``[requirements]``: the error specifications the robustness report checks
  (:mod:`flexarm_mj.sweep.robustness`).
- ``dist = "uniform_rel"``: a uniform draw of ±``rel`` around the case's nominal value.

Why the seed is derived from the draw index rather than stored: the spec stays the only input (a
1000-draw spec needs no list of 1000 seeds), and the derivation is numpy's own stream splitting,
so the noise stream of draw s is statistically independent of the parameter draws and of every
other draw's noise.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from flexarm_mj.errors import ParameterError

__all__ = ["DESIGN_NOMINAL", "NOISE_SEED", "REQUIREMENTS", "noise_seed", "parse_design", "check_design_applies",
           "parse_requirements", "derives_noise_seeds", "point_noise_seed", "relative_nominal"]

#: The value of ``design`` under ``[fixed]``: design on the case's default parameters.
DESIGN_NOMINAL = "nominal"
#: Name of the table column holding each point's derived noise seed (−1: the point has no noise).
NOISE_SEED = "noise_seed"
#: Keys of ``[requirements]`` and their units: the largest |e1|, |e3| over the metric window a run
#: may have [rad], and the fraction of runs that must meet them and stay inside the drive limits.
REQUIREMENTS = {"e1_max": "rad", "e3_max": "rad", "yield": "1"}


def noise_seed(seed: int, draw: int) -> int:
    """The noise seed of draw ``draw`` of a spec whose ``[random]`` seed is ``seed``.

    ``numpy.random.SeedSequence(seed, spawn_key=(draw,)).generate_state(1)[0]``: the state of the
    ``draw``-th child of ``SeedSequence(seed)`` (what ``SeedSequence(seed).spawn(n)[draw]`` gives),
    an integer in [0, 2³²). The parameter draws come from ``default_rng(seed)``, i.e. the parent
    sequence itself, so the two never share a stream.

    Parameters
    ----------
    seed : int
        The spec's ``[random] seed`` (0 without ``[random]``), ≥ 0.
    draw : int
        The Monte-Carlo draw (the table's ``sample``); without ``[random]`` the point's index.

    Returns
    -------
    int
        The seed given to the ``lab`` controller's sensors (``seed=``).
    """
    return int(np.random.SeedSequence(int(seed), spawn_key=(int(draw),)).generate_state(1, np.uint32)[0])


def derives_noise_seeds(fixed: dict, grid: dict) -> bool:
    """Whether the points get derived noise seeds: ``noise`` is set and the controller's ``seed`` is not."""
    return ("noise" in fixed or "noise" in grid) and "seed" not in fixed and "seed" not in grid


def point_noise_seed(spec, values: dict, index: int, sample: int) -> int:
    """The derived seed of one point (−1 when its noise is 0: its seed changes nothing)."""
    noise = values.get("noise", 0.0)
    if not (isinstance(noise, (int, float)) and noise > 0):
        return -1
    return noise_seed(spec.seed, sample if sample >= 0 else index)


def _arm_fields() -> list[str]:
    from flexarm_mj.model.params import ArmParams

    return [f.name for f in fields(ArmParams)]


def parse_design(data: dict, fixed: dict, case: str, controller: str, grid: dict) -> dict | None:
    """The design parameters of every point (an ArmParams dict, SI), or None (each controller's default).

    Pops ``design`` from ``fixed``. ``design = "nominal"``: the case's default parameters; a
    ``[design]`` table: those with the listed fields replaced. Raises :class:`ParameterError` for
    any other value, an unknown or out-of-range field, both spellings at once, ``design`` under
    ``[grid]``/``[random]``, or a controller that is not designed on parameters (``gain = "paper"``:
    the paper's printed K).
    """
    from flexarm_mj.model.cases import get_case

    if "design" in grid or "design" in data.get("random", {}):
        raise ParameterError("'design' is one setting of every point: give it under [fixed] (or as a [design] "
                             "table), not under [grid] or [random]")
    value = fixed.pop("design", None)
    table = data.get("design")
    if value is None and table is None:
        return None
    if value is not None and table is not None:
        raise ParameterError("give either design = \"nominal\" under [fixed] or a [design] table, not both")
    if value is not None and value != DESIGN_NOMINAL:
        raise ParameterError(f"[fixed] design must be {DESIGN_NOMINAL!r} (the case's default parameters) or "
                             f"absent (give other design parameters as a [design] table), got {value!r}")
    changes = {}
    if table is not None:
        if not isinstance(table, dict) or not table:
            raise ParameterError(f"[design] must be a table of ArmParams fields, e.g. [design] ks = 450.0; got "
                                 f"{table!r}")
        known = _arm_fields()
        for k, v in table.items():
            if k not in known:
                raise ParameterError(f"unknown [design] key {k!r}; the design parameters are ArmParams fields: "
                                     f"{', '.join(known)}")
        changes = dict(table)
    gains = [fixed["gain"]] if "gain" in fixed else list(grid.get("gain", []))
    if "paper" in gains:
        raise ParameterError(f"design applies to a controller designed on parameters; controller {controller!r} "
                             "with gain = 'paper' runs the paper's printed K (Eq. 18), which has no design")
    try:
        params = get_case(case).default_params().replace(**changes)
    except ParameterError as exc:
        raise ParameterError(f"[design]: {exc}") from None
    return params.as_dict()


def check_design_applies(spec) -> None:
    """Build the controller once on the design parameters (a design its procedure refuses is bad input)."""
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.control import make_controller
    from flexarm_mj.model.params import ArmParams

    if spec.design is None:
        return
    case = get_case(spec.case)
    opts = {k: v for k, v in spec.fixed.items() if spec.kind(k) == "controller"}
    try:
        make_controller(spec.controller, case.default_params(), spec.model, reference=case.reference,
                        design_params=ArmParams(**spec.design), **opts)
    except ParameterError as exc:
        raise ParameterError(f"the design parameters: {exc}") from None


def parse_requirements(data: dict, monte_carlo: bool) -> dict:
    """The ``[requirements]`` table, validated: ``{"e1_max": rad, "e3_max": rad, "yield": fraction}``.

    Each key is optional (an absent error bound is not checked; ``yield`` defaults to 1: every run).
    Only a Monte-Carlo spec (``[random]``) writes the robustness report, so elsewhere the table is
    an error.
    """
    from flexarm_mj.model.params import check_number

    table = data.get("requirements")
    if table is None:
        return {}
    if not monte_carlo:
        raise ParameterError("[requirements] apply to the robustness report of a Monte-Carlo spec: add [random]")
    if not isinstance(table, dict) or not table:
        raise ParameterError(f"[requirements] must be a table of {', '.join(REQUIREMENTS)}, got {table!r}")
    out = {}
    for k, v in table.items():
        if k not in REQUIREMENTS:
            raise ParameterError(f"unknown [requirements] key {k!r}; known: {', '.join(REQUIREMENTS)} "
                                 f"(e1_max, e3_max in rad; yield a fraction in (0, 1])")
        out[k] = check_number("requirement", k, v, "positive")
    if out.get("yield", 1.0) > 1.0:
        raise ParameterError(f"[requirements] yield is a fraction of the runs in (0, 1], got {out['yield']!r}")
    return out


def relative_nominal(key: str, case: str) -> float:
    """The nominal value a ``uniform_rel`` draw of ``key`` spreads around: the case's default
    parameter (an ArmParams field) or the default motor field (``motor.<field>``)."""
    import dataclasses

    from flexarm_mj.model.cases import get_case
    from flexarm_mj.hardware import DCMotorParams

    if key in _arm_fields():
        return float(getattr(get_case(case).default_params(), key))
    if key.startswith("motor.") and key[6:] in {f.name for f in dataclasses.fields(DCMotorParams)}:
        return float(getattr(DCMotorParams(), key[6:]))
    raise ParameterError(f"[random] {key!r}: uniform_rel spreads around a nominal parameter (ArmParams or motor "
                         "fields); give this key low and high with dist = 'uniform'")
