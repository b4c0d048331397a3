"""The sweep specification: a TOML file → a validated :class:`SweepSpec` → the list of points.

Spec format (see ``docs/sweeps.md``)::

    case = "case2"          # any case of flexarm_mj.CASES
    controller = "pd"       # any controller of flexarm_mj.control.REGISTRY
    engine = "analytic"     # or "mujoco"
    model = "corrected"
    duration = 20.0         # simulated time per point [s]
    window = [15.0, 20.0]   # metric window [s] (default: [15, 20] for 20 s runs, else the last quarter)
    batch = 0               # points per Dask task (0: automatic)
    npz = false             # also store each point's SimResult as DIR/npz/<key>.npz
    [fixed]                 # settings applied to every point
    dt_out = 0.002
    [grid]                  # full factorial over the listed values
    L2 = [0.05, 0.10]
    M2 = [0.1, 1.0]
    [random]                # optional Monte-Carlo: n draws added to each grid point
    n = 100
    seed = 1
    ks = { dist = "uniform", low = 400.0, high = 500.0 }
    bs = { dist = "normal", mean = 510.0, sd = 10.0 }

Keys of ``[fixed]``, ``[grid]`` and ``[random]`` (one naming, checked before anything runs):

- an :class:`~flexarm_mj.model.params.ArmParams` field (``M1 M2 L1 L2 g kt ks bs ka bv J fc1 fc2``, SI units);
- a controller option: ``gain``, ``point``, ``current_limit`` [A] and the controller's own
  (:attr:`flexarm_mj.control.registry.Entry.options`, each an Option with its default and its unit
  in its doc, e.g. ``feedforward``, ``integral_sign``; a plugin law's own too);
- a motor field of the ``voltage`` controller as ``motor.<field>`` (a
  :class:`~flexarm_mj.hardware.motor.DCMotorParams` field: ``motor.V`` [V], ``motor.R`` [Ω], …);
  in TOML write ``"motor.V" = [...]`` or the dotted key ``motor.V = [...]``;
- an engine option (``rtol``, ``atol``, ``dt_out`` [s], ``method``; MuJoCo also ``dt`` [s] …).

The arm of a point is the case's default parameters (``Case.default_params``: Table 1, or the
L2 = 0.05 m, M2 = 1 kg variant for cases 2–3 — what :func:`flexarm_mj.simulate` uses) with the
point's ArmParams fields replaced.

Monte-Carlo entries (:mod:`flexarm_mj.sweep.montecarlo`): ``design = "nominal"`` under
``[fixed]`` or a ``[design]`` table (the parameters the controller is designed on), derived noise
seeds when ``noise`` is set without ``seed``, ``[requirements]`` (``e1_max``, ``e3_max`` [rad],
``yield``) for the robustness report, and ``dist = "uniform_rel"`` (``rel``: ±rel around the
nominal value).
"""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.metrics import PAPER_WINDOW
from flexarm_mj.sweep.montecarlo import check_design_applies, parse_design, parse_requirements, relative_nominal

__all__ = ["SweepSpec", "Point", "DISTRIBUTIONS", "MAX_POINTS", "load_spec", "parse_spec"]

#: Distributions of ``[random]`` and their parameters.
#: ``uniform_rel``: nominal × U(1 − rel, 1 + rel), 0 < rel < 1, the nominal being the case's default
#: parameter (:func:`flexarm_mj.sweep.montecarlo.relative_nominal`).
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "sd"), "loguniform": ("low", "high"),
                 "uniform_rel": ("rel",)}
_TOP = {"case", "controller", "engine", "model", "duration", "window", "batch", "npz", "fixed", "grid", "random",
        "design", "requirements"}
_COMMON_CONTROLLER = ("gain", "point", "current_limit")
_NOT_SWEPT_ENGINE = ("progress", "arm")
_DRAWABLE = ("current_limit", "rtol", "atol", "dt_out", "dt")


@dataclass(frozen=True)
class Point:
    """One run of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (grid point × n + sample).
    sample : int
        Monte-Carlo draw (0 … n−1), −1 without ``[random]``.
    inputs : dict
        The swept values, named as in the spec (the table's input columns).
    settings : dict
        Everything the run depends on (JSON-serialisable; the key hashes it).
    key : str
        Content hash of ``settings`` (package version included).
    """

    index: int
    sample: int
    inputs: dict
    settings: dict
    key: str


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep (build it with :func:`load_spec` or :func:`parse_spec`)."""

    case: str
    controller: str
    engine: str = "analytic"
    model: str = "corrected"
    duration: float = 20.0
    window: tuple = PAPER_WINDOW
    batch: int = 0
    npz: bool = False
    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    n: int = 0
    seed: int = 0
    design: dict | None = None
    requirements: dict = field(default_factory=dict)

    @property
    def inputs(self) -> list[str]:
        """Names of the input columns: the grid keys, the random keys, then ``noise_seed`` when the
        points get derived noise seeds (:mod:`flexarm_mj.sweep.montecarlo`)."""
        from flexarm_mj.sweep.montecarlo import NOISE_SEED

        return list(self.grid) + list(self.random) + ([NOISE_SEED] if self.derives_noise_seeds else [])

    @property
    def derives_noise_seeds(self) -> bool:
        """Whether each point with sensor noise gets its own seed (``noise`` set, ``seed`` not)."""
        from flexarm_mj.sweep.montecarlo import derives_noise_seeds

        return derives_noise_seeds(self.fixed, self.grid)

    @property
    def monte_carlo(self) -> bool:
        """A spec with ``[random]`` draws (the sweep then writes the robustness report)."""
        return self.n > 0

    @property
    def size(self) -> int:
        """Number of points: grid points × max(n, 1)."""
        return math.prod(len(v) for v in self.grid.values()) * max(self.n, 1)

    def kind(self, key: str) -> str:
        """Kind of a key: "arm", "controller", "motor" or "engine" (ParameterError if unknown)."""
        return classify(key, self.controller, self.engine, self.case)

    def points(self) -> list[Point]:
        """Every point, in table order (the grid in the spec's key order, the draws fastest)."""
        from flexarm_mj.sweep.keys import point_key, point_settings
        from flexarm_mj.sweep.montecarlo import NOISE_SEED, point_noise_seed

        draws = self.draws()
        out, kinds = [], {}
        combos = list(itertools.product(*self.grid.values())) if self.grid else [()]
        samples = range(self.n) if self.n else [-1]
        for combo in combos:
            for s in samples:
                inputs = dict(zip(self.grid, combo))
                inputs.update({k: float(v[s]) for k, v in draws.items()})
                values = {**self.fixed, **inputs}
                if self.derives_noise_seeds:
                    inputs[NOISE_SEED] = point_noise_seed(self, values, len(out), s)
                    if inputs[NOISE_SEED] >= 0:
                        values["seed"] = inputs[NOISE_SEED]
                settings = point_settings(self, values, kinds)
                if self.design is not None:     # only then: the keys of other sweeps stay as they were
                    settings["design"] = dict(self.design)
                out.append(Point(len(out), s, inputs, settings, point_key(settings)))
        return out

    def draws(self) -> dict[str, np.ndarray]:
        """The Monte-Carlo draws, ``{key: (n,) array}``, from ``default_rng(seed)`` in key order.

        The same n draws are used at every grid point (common random numbers).
        """
        rng = np.random.default_rng(self.seed)
        out = {}
        for key, d in self.random.items():
            if d["dist"] == "uniform":
                out[key] = rng.uniform(d["low"], d["high"], self.n)
            elif d["dist"] == "normal":
                out[key] = rng.normal(d["mean"], d["sd"], self.n)
            elif d["dist"] == "uniform_rel":
                out[key] = d["nominal"] * rng.uniform(1.0 - d["rel"], 1.0 + d["rel"], self.n)
            else:
                out[key] = np.exp(rng.uniform(math.log(d["low"]), math.log(d["high"]), self.n))
        return out


def classify(key: str, controller: str, engine: str, case: str) -> str:
    """Kind of a sweep key ("arm", "controller", "motor", "engine"); ParameterError if unknown."""
    from flexarm_mj import engines
    from flexarm_mj.control import REGISTRY, motor_applies
    from flexarm_mj.hardware import DCMotorParams
    from flexarm_mj.model.params import ArmParams

    arm = [f.name for f in fields(ArmParams)]
    ctrl = list(_COMMON_CONTROLLER) + [o for o in REGISTRY[controller].options if o != "motor"]
    motor = [f"motor.{f.name}" for f in fields(DCMotorParams)] if motor_applies(controller, case) else []
    eng = [o for o in engines.engine_options(engine) if o not in _NOT_SWEPT_ENGINE]
    for kind, names in (("arm", arm), ("controller", ctrl), ("motor", motor), ("engine", eng)):
        if key in names:
            return kind
    hint = (" (motor fields: motor 2's voltage source, on case3 with controller 'voltage' or 'lab')"
            if key.startswith("motor.") else "")
    raise ParameterError(f"unknown sweep key {key!r}{hint}; known: {', '.join(arm + ctrl + motor + eng)}")


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec from a TOML file (ParameterError on any problem; a FIFO,
    device or file over :data:`flexarm_mj.model.fileio.INPUT_MAX_BYTES` is refused unread)."""
    from flexarm_mj.model.fileio import check_input_file

    path = Path(path)
    if path.exists():
        check_input_file(path, "spec file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"spec file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"spec file {str(path)!r} cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"spec file {str(path)!r} is not valid TOML: {exc}") from None
    try:
        return parse_spec(data)
    except ParameterError as exc:
        raise ParameterError(f"spec {str(path)!r}: {exc}") from None


def _flatten(table: dict, what: str, is_leaf) -> dict:
    """``{"motor": {"V": x}}`` (a TOML dotted key) → ``{"motor.V": x}``."""
    if not isinstance(table, dict):
        raise ParameterError(f"[{what}] must be a table, got {table!r}")
    out = {}
    for k, v in table.items():
        items = ({f"{k}.{k2}": v2 for k2, v2 in _flatten(v, what, is_leaf).items()}
                 if isinstance(v, dict) and not is_leaf(v) else {k: v})
        for key, val in items.items():
            if key in out:      # "motor.V" quoted and motor.V dotted: one would silently replace the other
                raise ParameterError(f"[{what}] gives {key!r} twice (a quoted and a dotted key?)")
            out[key] = val
    return out


def _number(what: str, v, rule: str = "finite") -> float:
    from flexarm_mj.model.params import check_number

    return check_number("sweep setting", what, v, rule)


def parse_spec(data: dict) -> SweepSpec:
    """Validate a spec given as a dict (the parsed TOML); return the :class:`SweepSpec`."""
    from flexarm_mj import engines
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.control import check_compatible
    from flexarm_mj.model.dynamics import resolve_model
    from flexarm_mj.model.metrics import metric_window

    unknown = sorted(set(data) - _TOP)
    if unknown:
        raise ParameterError(f"unknown spec entry {unknown[0]!r}; known: {', '.join(sorted(_TOP))}")
    for req in ("case", "controller"):
        if req not in data:
            raise ParameterError(f"the spec needs {req!r}")
    for k in ("case", "controller", "engine", "model"):
        if k in data and not isinstance(data[k], str):
            raise ParameterError(f"{k} must be a name (a string), got {data[k]!r}")
    case = get_case(data["case"])
    engine = data.get("engine", "analytic")
    plant = engines.plant_class(engine)
    model = resolve_model(data.get("model", "corrected")).name
    if model not in plant.MODELS:
        raise ParameterError(f"engine {engine!r} integrates the {' or '.join(plant.MODELS)} model only")
    controller = data["controller"]
    check_compatible(controller, case.name, model)
    duration = _number("duration", data.get("duration", case.duration), "positive")
    window = data.get("window", list(metric_window(duration)))
    if not (isinstance(window, list) and len(window) == 2):
        raise ParameterError(f"window must be [start, end] in s, got {window!r}")
    window = tuple(_number("window", w, "nonnegative") for w in window)
    if not window[0] <= window[1] <= duration:
        raise ParameterError(f"window must satisfy 0 <= start <= end <= duration = {duration:g} s, got "
                             f"{list(window)}")
    batch = data.get("batch", 0)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 0:
        raise ParameterError(f"batch must be an integer >= 0 (0: automatic), got {batch!r}")
    npz = data.get("npz", False)
    if not isinstance(npz, bool):
        raise ParameterError(f"npz must be true or false, got {npz!r}")
    fixed = _flatten(data.get("fixed", {}), "fixed", lambda v: False)
    grid = _flatten(data.get("grid", {}), "grid", lambda v: False)
    design = parse_design(data, fixed, case.name, controller, grid)
    rnd = _flatten(data.get("random", {}), "random", lambda v: "dist" in v)
    if "grid" in data and not grid:
        raise ParameterError("[grid] is empty: list at least one key with values")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ParameterError(f"grid {k!r} must be a non-empty list of values, got {v!r}")
        if len(set(map(repr, v))) != len(v):
            raise ParameterError(f"grid {k!r} lists a value twice: {v!r}")
    n, seed, dists = 0, 0, {}
    if "random" in data:
        n, seed = rnd.pop("n", None), rnd.pop("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"[random] n must be an integer >= 1, got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ParameterError(f"[random] seed must be an integer >= 0, got {seed!r}")
        if not rnd:
            raise ParameterError("[random] lists no key to draw")
        dists = {k: _distribution(k, d) for k, d in rnd.items()}
        for k, d in dists.items():
            if d["dist"] == "uniform_rel":
                d["nominal"] = relative_nominal(k, case.name)
    if not grid and not dists:
        raise ParameterError("nothing to sweep: give a [grid] or a [random] table")
    both = sorted((set(grid) & set(dists)) | (set(fixed) & (set(grid) | set(dists))))
    if both:
        raise ParameterError(f"key {both[0]!r} is given in more than one of [fixed], [grid], [random]")
    requirements = parse_requirements(data, bool(dists))
    spec = SweepSpec(case.name, controller, engine, model, duration, window, batch, npz, fixed, grid, dists,
                     n, seed, design, requirements)
    if spec.size > MAX_POINTS:      # counted, not enumerated
        raise ParameterError(f"the spec has {spec.size:.4g} points; a sweep holds at most {MAX_POINTS} (split it)")
    _check_output_budget(spec)
    for key in list(fixed) + list(grid) + list(dists):
        kind = spec.kind(key)
        if key in dists and kind not in ("arm", "motor") and key not in _DRAWABLE:
            raise ParameterError(f"[random] {key!r}: only numeric settings can be drawn (ArmParams and motor "
                                 f"fields, {', '.join(_DRAWABLE)})")
    _check_values(spec)
    check_design_applies(spec)
    return spec


#: Most points of one sweep: a table of 1e5 rows is ~50 MB; a grid of 1e6 points took minutes just to enumerate.
MAX_POINTS = 100_000


def _check_output_budget(spec: SweepSpec) -> None:
    """Every point's output grid within the budget a single run has (as ``python -m flexarm_mj.run``
    refuses up front): ``duration = 1e7`` or ``dt_out = 1e-12`` is a ParameterError, not a table of
    ``error`` rows."""
    from flexarm_mj.engines.base import output_grid

    values = spec.fixed.get("dt_out", spec.grid.get("dt_out"))
    dts = (values if isinstance(values, list) else [values]) if values is not None else [1e-3]
    if "dt_out" in spec.random:
        dts = [spec.random["dt_out"].get("low", spec.random["dt_out"].get("mean"))]
    for dt in dts:
        if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0:
            output_grid(spec.duration, float(dt))


def _distribution(key: str, d) -> dict:
    if not isinstance(d, dict) or "dist" not in d:
        raise ParameterError(f"[random] {key!r} must be {{ dist = ..., ... }}, got {d!r}")
    name = d["dist"]
    if name not in DISTRIBUTIONS:
        raise ParameterError(f"[random] {key!r}: unknown distribution {name!r}; choose from "
                             f"{', '.join(DISTRIBUTIONS)}")
    need = set(DISTRIBUTIONS[name])
    if set(d) - {"dist"} != need:
        raise ParameterError(f"[random] {key!r}: distribution {name!r} takes exactly "
                             f"{', '.join(DISTRIBUTIONS[name])}, got {', '.join(sorted(set(d) - {'dist'}))}")
    out = {"dist": name} | {p: _number(f"{key}.{p}", d[p]) for p in DISTRIBUTIONS[name]}
    if name == "uniform_rel" and not 0 < out["rel"] < 1:
        raise ParameterError(f"[random] {key!r}: rel must be in (0, 1) (a fraction of the nominal), got {out['rel']!r}")
    if name == "normal" and not out["sd"] > 0:
        raise ParameterError(f"[random] {key!r}: sd must be > 0, got {out['sd']!r}")
    if name in ("uniform", "loguniform") and not out["low"] < out["high"]:
        raise ParameterError(f"[random] {key!r}: low must be < high, got {out['low']!r}, {out['high']!r}")
    if name == "uniform" and not math.isfinite(out["high"] - out["low"]):
        raise ParameterError(f"[random] {key!r}: high − low overflows ({out['low']!r} … {out['high']!r})")
    if name == "loguniform" and not out["low"] > 0:
        raise ParameterError(f"[random] {key!r}: loguniform needs low > 0, got {out['low']!r}")
    return out


def _check_values(spec: SweepSpec) -> None:
    """Check every fixed and grid value where it applies (params, motor, engine option, controller).

    Values drawn in ``[random]`` are not checked here: a draw outside a parameter's range becomes a
    row with status ``error``.
    """
    from flexarm_mj import engines
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.control import make_controller
    from flexarm_mj.model.dynamics import resolve_model
    from flexarm_mj.hardware import DCMotorParams
    from flexarm_mj.model.params import ArmParams
    from threadpoolctl import threadpool_limits

    eng = engines.engine_options(spec.engine)
    values = {k: [v] for k, v in spec.fixed.items()} | dict(spec.grid)
    ctrl_axes = {}
    for key, vals in values.items():
        kind = spec.kind(key)
        for v in vals:
            where = f"[grid] {key!r}" if key in spec.grid else f"[fixed] {key!r}"
            try:
                if kind == "arm":
                    ArmParams().replace(**{key: v})
                elif kind == "motor":
                    DCMotorParams(**{key.split(".", 1)[1]: v})
                elif kind == "engine":
                    eng[key].check(key, v)
            except ParameterError as exc:
                raise ParameterError(f"{where}: {exc}") from None
        if kind == "controller":
            ctrl_axes[key] = vals
    case = get_case(spec.case)
    for combo in itertools.product(*ctrl_axes.values()):
        opts = dict(zip(ctrl_axes, combo))
        try:    # with the workers' one BLAS thread: a lab design made here is theirs bit for bit (the
            with threadpool_limits(limits=1):     # runner ships it to them, flexarm_mj.sweep.worker.warm_up)
                law = make_controller(spec.controller, case.default_params(), spec.model, reference=case.reference,
                                      **opts)
        except ParameterError as exc:
            raise ParameterError(f"controller options {opts}: {exc}") from None
        # the engine options where the run's path uses them (an option of another method is refused)
        eng_opts = {k: v[0] for k, v in values.items() if spec.kind(k) == "engine"}
        engines.plan(spec.engine, law, case, resolve_model(spec.model), eng_opts)
