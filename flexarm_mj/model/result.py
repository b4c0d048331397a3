"""The result of a simulation (same type for every engine), its metrics, and its .npz file format."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexarm_mj.model import metrics
from flexarm_mj.model.fileio import atomic_path
from flexarm_mj.model.params import ArmParams

__all__ = ["SimResult", "NPZ_KEYS"]

#: Keys of the ``.npz`` written by :meth:`SimResult.save` (SI units, angles in rad).
NPZ_KEYS = {
    "t": "(N,) time [s]",
    "x": "(N, 8) state x1..x8 [rad, rad/s]",
    "x_ref": "(N, 8) reference x̃1..x̃8 [rad, rad/s]",
    "error": "(N, 8) e = x_ref − x [rad, rad/s]",
    "current": "(N, 2) motor currents i1, i2 [A]",
    "torque": "(N, 2) motor torques kt·i [N m]",
    "z": "(N, nz) controller internal states (PID: integral currents [A])",
    "meta": "JSON string: case, controller, engine, model, params, info",
    # sampled (digital) runs; shape (0, k) for continuous runs; files written before them load with None
    "voltage": ("(N, 2) motor terminal voltages [V], NaN where not modelled "
                "(sampled and voltage-driven runs; (0, 2) otherwise)"),
    "measured": "(N, 8) the state the digital controller last measured (encoders, velocity estimate) "
                "[rad, rad/s] (sampled runs; (0, 8) otherwise)",
}


@dataclass
class SimResult:
    """Sampled closed-loop response.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    x : ndarray, shape (N, 8)
        State [θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2] [rad, rad/s].
    x_ref : ndarray, shape (N, 8)
        Reference x̃ [rad, rad/s].
    current : ndarray, shape (N, 2)
        Motor currents [A].
    z : ndarray, shape (N, nz)
        Controller internal states.
    case, controller, engine, model : str
    params : ArmParams
    info : dict
        Engine details (solver, tolerances, wall time, evaluations); for a sampled (digital) run
        also the setup: ``rate`` [Hz], ``i_max`` [A], ``V_max`` [V], ``drive``, ``sensors``,
        ``delay``, the design's margins and the engine's method.
    voltage : ndarray, shape (N, 2), optional
        Motor terminal voltages [V] (sampled runs and voltage-driven laws, e.g. case 3's ``voltage``:
        NaN for a motor fed by an ideal current source; None otherwise).
    measured : ndarray, shape (N, 8), optional
        The state the digital controller last measured [rad, rad/s] (sampled runs; None otherwise).
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    current: np.ndarray
    z: np.ndarray
    case: str
    controller: str
    engine: str
    model: str
    params: ArmParams
    info: dict = field(default_factory=dict)
    voltage: np.ndarray | None = None
    measured: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """e = x_ref − x, shape (N, 8) (the sign the paper's text states)."""
        return self.x_ref - self.x

    @property
    def torque(self) -> np.ndarray:
        """Motor torques kt·i, shape (N, 2) [N m]."""
        return self.params.kt * self.current

    def max_error(self, window=metrics.PAPER_WINDOW) -> np.ndarray:
        """Signed error of largest magnitude in ``window`` per state, shape (8,) (Tables 2–6)."""
        return metrics.max_error(self.t, self.error, window)

    def iae(self, window=None) -> np.ndarray:
        """∫|e| dt over ``window`` (None: whole run), shape (8,) (Tables 8–9)."""
        return metrics.iae(self.t, self.error, window)

    def peak_current(self) -> np.ndarray:
        """max |i| per motor over the run, shape (2,) [A]."""
        return np.max(np.abs(self.current), axis=0)

    def peak_torque(self) -> np.ndarray:
        """max |kt·i| per motor over the run, shape (2,) [N m]."""
        return np.max(np.abs(self.torque), axis=0)

    def peak_voltage(self) -> np.ndarray | None:
        """max |V| per motor over the run, shape (2,) [V] (None when the run has no voltages)."""
        return None if self.voltage is None else np.max(np.abs(self.voltage), axis=0)

    def electrical_energy(self) -> np.ndarray | None:
        """∫ V·i dt per motor over the run, shape (2,) [J] (None when the run has no voltages)."""
        if self.voltage is None:
            return None
        return np.trapezoid(self.voltage * self.current, self.t, axis=0)

    def meta(self) -> dict:
        """Run description as a JSON-serialisable dict."""
        return {"case": self.case, "controller": self.controller, "engine": self.engine,
                "model": self.model, "params": self.params.as_dict(), "info": self.info}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the result to ``path`` (.npz, keys :data:`NPZ_KEYS`) atomically; returns the path."""
        from flexarm_mj.errors import ParameterError

        path = Path(path)
        if path.is_dir():           # never a file beside it under another name
            raise ParameterError(f"{str(path)!r} is a folder: give the .npz file's path")
        if path.suffix != ".npz":
            path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
        extra = {k: (np.zeros((0, n)) if getattr(self, k) is None else getattr(self, k))
                 for k, n in (("voltage", 2), ("measured", 8))}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, t=self.t, x=self.x, x_ref=self.x_ref, error=self.error,
                                current=self.current, torque=self.torque, z=self.z,
                                meta=np.array(json.dumps(self.meta(), default=_json_default)), **extra)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SimResult":
        """Read a result written by :meth:`save`.

        Raises :class:`flexarm_mj.errors.ParameterError` naming the file when it is missing, a
        folder, not a readable .npz of a result (truncated, foreign, pickled data) or its contents
        do not make a result."""
        from flexarm_mj.errors import ParameterError
        from flexarm_mj.model.fileio import check_input_file

        check_input_file(path, "result file", max_bytes=1 << 40)
        try:
            with np.load(path, allow_pickle=False) as d:
                meta = json.loads(str(d["meta"]))
                return cls(t=d["t"], x=d["x"], x_ref=d["x_ref"], current=d["current"], z=d["z"],
                           case=meta["case"], controller=meta["controller"], engine=meta["engine"],
                           model=meta["model"], params=ArmParams(**meta["params"]), info=meta["info"],
                           voltage=d["voltage"] if "voltage" in d and d["voltage"].size else None,
                           measured=d["measured"] if "measured" in d and d["measured"].size else None)
        except ParameterError as exc:
            raise ParameterError(f"result file {str(path)!r}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - BadZipFile, ValueError (pickled), KeyError, TypeError, ...
            raise ParameterError(f"result file {str(path)!r} is not a saved SimResult "
                                 f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return float(obj)
