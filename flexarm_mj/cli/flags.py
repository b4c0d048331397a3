"""Argument types and option groups of the command line (``python -m flexarm_mj.run``).

Each converter turns a bad value into one ``argparse`` error line (exit 2); the lab group's flags
are checked against the lab controller before any run (:func:`check_lab`). Nothing here imports
more than the standard library at module level: the parsers are built before the package's
heavy parts load (:func:`controllers` reads the registry, whose factories import their laws when called).
"""

from __future__ import annotations

import argparse
import math

from flexarm_mj.model.budgets import MAX_PHYSICS_STEPS, MAX_RATE, rate_problem, steps_problem
from flexarm_mj.errors import CliError

__all__ = ["positive_float", "nonnegative_float", "integer", "encoder_counts", "parse_voltage_profile", "LAB_FLAGS",
           "lab_options", "engine_options", "add_lab_flags", "check_lab", "controllers", "check_budget",
           "HANDWRITTEN", "add_law_flags", "law_options", "check_law_flags", "load_design_params"]


def controllers() -> dict:
    """Controller name → its :class:`~flexarm_mj.control.Entry` (``summary``, ``cases``, ``options``,
    ...) for a parser's choices, help and flags: the registry, with a user's controllers
    (``FLEXARM_MJ_PLUGINS``) loaded. Its factories are lazy: this loads no law's code."""
    from flexarm_mj.control.registry import REGISTRY, load_plugins

    load_plugins()
    return dict(REGISTRY)


def positive_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {text!r}")
        return v

    return conv


def parse_voltage_profile(text: str) -> tuple:
    """``"t0:V0,t1:V1,..."`` → ((t0, V0), (t1, V1), ...) [s, V] (checked later against V_max)."""
    pts = []
    for item in text.split(","):
        t, sep, v = item.strip().partition(":")
        try:
            if not sep:
                raise ValueError
            pts.append((float(t), float(v)))
        except ValueError:
            raise argparse.ArgumentTypeError(f"--voltage-profile must be 't:V' pairs separated by commas "
                                             f"(e.g. 0:0,60:34), got {item.strip()!r}") from None
    return tuple(pts)
def nonnegative_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v < 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= 0, got {text!r}")
        return v

    return conv


def encoder_counts(text):
    if text.lower() in ("none", "ideal"):
        return "none"
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--encoder-counts must be an integer >= 2 or 'none', got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"--encoder-counts must be an integer >= 2 or 'none', got {text!r}")
    return v


def integer(name, low: int | None = None):
    """An integer (``>= low`` when given)."""
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if low is not None and v < low:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {low}, got {text!r}")
        return v

    return conv




def rate(text):
    v = positive_float("--rate")(text)
    problem = rate_problem(v, "--rate")
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return v


def check_budget(args, engines) -> None:
    """``--dt`` applies where it is used and within the step budget: the MuJoCo engine's physics
    step (the analytic plant has none: with ``--engine analytic`` it is an error, not ignored)."""
    if args.dt is None:
        return
    if "mujoco" not in engines:
        raise CliError("--dt is the MuJoCo physics step; the analytic engine has none (use --engine mujoco or both)")
    problem = steps_problem(args.duration, args.dt, "raise --dt or shorten --duration")
    if problem:
        raise CliError(problem)


#: CLI flag → option of controller "lab" (parsed value, or None when not given).
LAB_FLAGS = {"rate": "rate", "i_max": "i_max", "v_max": "V_max", "encoder_counts": "encoder_counts",
             "noise": "noise", "seed": "seed", "start_time": "start_time", "delay": "delay",
             "velocity_cutoff": "velocity_cutoff", "ideal_current_loop": "drive", "structure": "structure"}


def lab_options(args, engine: str) -> dict:
    """The ``simulate`` options of the lab flags that were given."""
    opts = {LAB_FLAGS[k]: getattr(args, k) for k in LAB_FLAGS if getattr(args, k, None) is not None}
    if opts.get("encoder_counts") == "none":
        opts["encoder_counts"] = None          # ideal sensors
    if args.delay is False:
        opts.pop("delay", None)
    if opts.pop("drive", False):
        from flexarm_mj.hardware.drive import DriveParams

        opts["drive"] = DriveParams(lag=False)     # an ideal current loop (the design may then chatter)
    opts.update(law_options(args, "lab"))      # its generated flags (e.g. --margin)
    if getattr(args, "design", None) is not None:     # run --design-params: the arm the design was made on
        opts["design_params"] = args.design
    return opts


def engine_options(args, engine: str) -> dict:
    """The ``simulate`` engine options of the flags given: ``--method``, ``--loop`` (the sampled loop;
    the option system refuses it where it does not apply), and ``--dt`` on MuJoCo (its physics step,
    of mj_step or of a sampled law's loop; the analytic plant has none)."""
    opts = {} if args.method is None else {"method": args.method}
    if getattr(args, "loop", None) is not None:
        opts["loop"] = args.loop
    if engine == "mujoco" and args.dt is not None:
        opts["dt"] = args.dt
    return opts


#: Law options whose flags are written by hand, with why: the lab group (:data:`LAB_FLAGS`) keeps
#: its spellings and converters (``--v-max`` is ``V_max`` and also case 3's motor-2 limit,
#: ``--ideal-current-loop`` is ``drive=DriveParams(lag=False)``, ``--encoder-counts none`` is
#: ``None``, ``--rate`` is checked against the step budget, ``--delay`` is a switch, ``--structure``
#: has choices); ``motor`` is built from ``--voltage-profile`` and ``--v-max``.
HANDWRITTEN = frozenset(LAB_FLAGS.values()) | {"motor"}


def add_law_flags(ap, laws: dict) -> None:
    """A ``--name`` flag (``_`` spelled ``-``) for every declared option of the laws in ``laws``
    (name → :class:`~flexarm_mj.control.Entry`) that can be written as text
    (:meth:`~flexarm_mj.model.options.Option.takes_text`) and has no hand-written flag
    (:data:`HANDWRITTEN`, or a flag the parser has already): its help is the option's doc, its
    default the declared one, its value checked by the declaration (one ``argparse`` line, exit 2).
    The parser's ``_law_flags`` default maps each flag's destination to (option, the laws that
    declare it), read by :func:`law_options` and :func:`check_law_flags`."""
    users: dict = {}
    for law, entry in laws.items():
        for key, opt in entry.options.items():
            if key not in HANDWRITTEN and opt.takes_text():
                users.setdefault(key, (opt, []))[1].append(law)
    if not users:
        ap.set_defaults(_law_flags={})
        return
    g = ap.add_argument_group("law options (each for the controllers that declare it)")
    made = {}
    for key, (opt, names) in users.items():
        flag, dest = "--" + key.replace("_", "-"), "law_" + key
        help = f"{opt.doc} (default {opt.default!r}; {', '.join(names)})"
        try:
            if isinstance(opt.default, bool) and opt.parse is None:
                g.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction, default=None, help=help)
            else:
                g.add_argument(flag, dest=dest, type=_from_text(key, opt), metavar=key.upper(), help=help)
        except argparse.ArgumentError:          # a flag of the command line's own: not the law's
            continue
        made[dest] = (key, tuple(names))
    ap.set_defaults(_law_flags=made)


def _from_text(key, opt):
    def conv(text):
        from flexarm_mj.errors import ParameterError

        try:
            return opt.from_text(key, text)
        except ParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    conv.__name__ = key                         # argparse names the flag's type in its message
    return conv


def law_options(args, controller: str) -> dict:
    """The declared options of ``controller`` given as generated flags (:func:`add_law_flags`)."""
    return {key: getattr(args, dest) for dest, (key, names) in getattr(args, "_law_flags", {}).items()
            if controller in names and getattr(args, dest) is not None}


def given_law_flags(args) -> dict:
    """Generated flag given → (option, the laws that declare it)."""
    return {"--" + key.replace("_", "-"): (key, names) for dest, (key, names) in getattr(args, "_law_flags", {}).items()
            if getattr(args, dest) is not None}


def check_law_flags(args, controllers) -> None:
    """A generated flag applies to the laws that declare it: given with none of them among the
    command's ``controllers``, it is an error, not ignored."""
    for flag, (key, names) in given_law_flags(args).items():
        if not set(names) & set(controllers):
            raise CliError(f"{flag}: for --controller {' or '.join(names)} only")


def add_lab_flags(ap) -> None:
    g = ap.add_argument_group("lab controller (--controller lab)")
    g.add_argument("--rate", type=rate, metavar="HZ", help=f"sample rate [Hz] (default 1000; at most {MAX_RATE:g})")
    g.add_argument("--i-max", type=positive_float("--i-max"), metavar="A", help="drive current limit [A] (30)")
    g.add_argument("--v-max", type=positive_float("--v-max"), metavar="V",
                   help="voltage limit [V]: of the lab drives (48), or of case3's motor 2 (24; the profile must stay within it)")
    g.add_argument("--encoder-counts", type=encoder_counts, metavar="N",
                   help="encoder counts per revolution, or 'none' for ideal sensors (default 262144)")
    g.add_argument("--noise", type=nonnegative_float("--noise"), metavar="COUNTS",
                   help="encoder noise σ [counts] (default 0)")
    g.add_argument("--seed", type=integer("--seed", 0), help="noise seed (default 0)")
    g.add_argument("--start-time", type=positive_float("--start-time"), metavar="S",
                   help="smooth start: blend from rest into the reference over S seconds (default 3)")
    g.add_argument("--delay", action="store_true",
                   help="one-sample computation delay (always on with the integral structure; off by default with static)")
    g.add_argument("--structure", choices=("integral", "static"), default=None,
                   help="the law: 'integral' (default on cases 1, 2: Kalman filter, link-error integrals, anti-windup) "
                        "or 'static' (the filtered-difference LQR; case 3's only one)")
    g.add_argument("--velocity-cutoff", type=positive_float("--velocity-cutoff"), metavar="HZ",
                   help="cutoff of the encoders' velocity filter [Hz] (default 10)")
    g.add_argument("--ideal-current-loop", action="store_true",
                   help="design for and simulate an ideal current loop (default: the 2 kHz loop through 2 mH)")


def check_lab(args, fm, case, params, controllers) -> None:
    """Lab flags only with the lab controller; build its design now, so that unreachable limits,
    bad rates or a physics step not dividing the period fail before anything runs or is written."""
    shared = ("delay", "v_max") if args.case == "case3" else ("delay",)   # --v-max also sets case3's motor 2
    given = [f"--{k.replace('_', '-')}" for k in LAB_FLAGS if k not in shared and getattr(args, k) is not None]
    given = [g for g in given if g != "--ideal-current-loop"]
    given += [f for f, on in (("--delay", args.delay), ("--ideal-current-loop", args.ideal_current_loop)) if on]
    if "lab" not in controllers:
        if given:
            raise CliError(f"{', '.join(given)}: for --controller lab only")
        return
    from flexarm_mj.control.digital import check_rate, schedule
    from flexarm_mj.control.registry import LAB_RATE
    from flexarm_mj.engines.base import DT_OUT

    opts = lab_options(args, "analytic")
    if getattr(args, "motor", None) is not None:          # case 3: motor 2's source (--voltage-profile, --v-max)
        opts["motor"] = args.motor
    # the schedule first: the refusal takes no time, the lab design search seconds to a minute
    rate = check_rate(opts.get("rate", LAB_RATE))
    schedule(args.duration, 1.0 / rate, DT_OUT.default, step=args.dt)   # the MuJoCo physics step (None: min(period, dt_out))
    if args.dt is None:
        from flexarm_mj.engines.mujoco import default_dt
        schedule(args.duration, 1.0 / rate, DT_OUT.default, step=default_dt(1.0 / rate))
    fm.make_controller("lab", params, reference=case.reference, start_pose=tuple(case.x0[0::2]), **opts)


def load_design_params(path, base, flag: str = "--design-params"):
    """The arm a design was made on, from ``path``: a parameter file (TOML, e.g. ``identified.toml``,
    fields over ``base``) or a ``design.json`` (its ``params``: every field, written by ``export``
    and ``calibrate``). Raises :class:`ParameterError` naming the flag for anything else."""
    import json
    from pathlib import Path

    from flexarm_mj.errors import ParameterError
    from flexarm_mj.model.fileio import check_input_file
    from flexarm_mj.model.params import ArmParams, load_params

    check_input_file(path, flag)
    if Path(path).suffix.lower() != ".json":
        return load_params(path, base)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{flag} {str(path)!r} is not a JSON design file: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("params"), dict):
        raise ParameterError(f"{flag} {str(path)!r}: a design.json has a 'params' table (the arm it was designed on)")
    try:
        return ArmParams(**data["params"])
    except TypeError as exc:
        raise ParameterError(f"{flag} {str(path)!r}: its params are not the arm's fields ({exc})") from None
