"""Engines: the closed loop integrated on the analytic model or on MuJoCo (see :mod:`.base`).

:data:`ENGINES` maps an engine name to its module path; a module is imported when first used
(MuJoCo costs ~0.3 s to import).
"""

from __future__ import annotations

import importlib

__all__ = ["ENGINES", "load"]

ENGINES = {"analytic": "flexarm_mj.engines.analytic", "mujoco": "flexarm_mj.engines.mujoco"}


def load(name: str):
    """The engine module for ``name`` (see :mod:`flexarm_mj.engines.base` for its contract)."""
    from ..errors import ParameterError

    if name not in ENGINES:
        raise ParameterError(f"unknown engine {name!r}; choose from {', '.join(ENGINES)}")
    return importlib.import_module(ENGINES[name])
