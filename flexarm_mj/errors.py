"""Every error the package raises on purpose, in one place (all exported from :mod:`flexarm_mj`).

=====================  ======================  ==============================================
class                  base                    raised for
=====================  ======================  ==============================================
``ParameterError``     ``ValueError``          bad input: a parameter, option, file or name
``DesignError``        ``RuntimeError``        an LQR design that fails its checks
``SimulationError``    ``RuntimeError``        a run that diverges or whose solver fails
``RenderUnavailable``  ``RuntimeError``        no OpenGL back end for off-screen rendering
=====================  ======================  ==============================================
"""

from __future__ import annotations

__all__ = ["ParameterError", "DesignError", "SimulationError", "RenderUnavailable"]


class ParameterError(ValueError):
    """An invalid parameter value, an unknown parameter, option or name, or a bad input file."""


class DesignError(RuntimeError):
    """An LQR design that fails its checks (Riccati residual or closed-loop stability)."""


class SimulationError(RuntimeError):
    """The integration failed or the state left the finite range (time and state in the message)."""


class RenderUnavailable(RuntimeError):
    """No working OpenGL backend for off-screen rendering."""
