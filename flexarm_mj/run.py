"""Command line: ``python -m flexarm_mj.run case2 --render`` — run, compare engines, save, render, record."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

EXAMPLES = """examples:
  python -m flexarm_mj.run case2 --render              # all controllers, both engines, MP4s
  python -m flexarm_mj.run case1 --controller pd --engine analytic
  python -m flexarm_mj.run case2 --variant L2_0.10_M2_0.1 --rerun
  python -m flexarm_mj.run case2 --L2 0.2 --M2 0.5 --duration 5 --quiet
  python -m flexarm_mj.run case1 --model printed --params my.toml --out /tmp/runs
  python -m flexarm_mj.run case1 --controller gc           # no gravity sag (beyond the paper)
  python -m flexarm_mj.run case2 --controller flat --current-limit 10
  python -m flexarm_mj.run case3 --M2 0.5                   # energy-limited source
  python -m flexarm_mj.run case2 --controller lab           # buildable: 1 kHz, 30 A / 48 V, encoders
  python -m flexarm_mj.run case1 --controller lab --rate 500 --i-max 28 --encoder-counts 65536 --noise 0.5

outputs (in --out, default renders/):
  <name>_<controller>_<engine>.npz   t, x, x_ref, error, current, torque, z, meta (JSON)
  <name>_summary.json                metrics of every run, engine differences, files written
  <name>_<controller>.mp4/.png       with --render (MuJoCo runs)
  <name>.rrd                         with --rerun; open with `rerun <file>`
  <name> = <case>[_<variant>]_<model>

metrics: the highest error (signed) in t ∈ [15, 20] s for 20 s runs, in the last quarter of the run
otherwise; IAE over the whole run. Errors e = x̃ − x.

exit codes: 0 ok, 1 a run went numerically unstable, 2 bad input or no OpenGL for --render
"""


class CliError(Exception):
    """Bad input: reported as one line on stderr, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise CliError(message)


def _positive_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {text!r}")
        return v

    return conv


def _nonnegative_float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v < 0:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= 0, got {text!r}")
        return v

    return conv


def _counts(text):
    if text.lower() in ("none", "ideal"):
        return "none"
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--encoder-counts must be an integer >= 2 or 'none', got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"--encoder-counts must be an integer >= 2 or 'none', got {text!r}")
    return v


def _int(name):
    def conv(text):
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None

    return conv


#: CLI flag → option of controller "lab" (parsed value, or None when not given).
LAB_FLAGS = {"rate": "rate", "i_max": "i_max", "v_max": "V_max", "encoder_counts": "encoder_counts",
             "noise": "noise", "seed": "seed", "start_time": "start_time", "delay": "delay"}


def lab_options(args, engine: str) -> dict:
    """The ``simulate`` options of the lab flags that were given (plus MuJoCo's ``--dt``)."""
    opts = {LAB_FLAGS[k]: getattr(args, k) for k in LAB_FLAGS if getattr(args, k, None) is not None}
    if opts.get("encoder_counts") == "none":
        opts["encoder_counts"] = None          # ideal sensors
    if args.delay is False:
        opts.pop("delay", None)
    if engine == "mujoco" and args.dt is not None:
        opts["dt"] = args.dt
    return opts


def _add_lab_flags(ap) -> None:
    g = ap.add_argument_group("lab controller (--controller lab)")
    g.add_argument("--rate", type=_positive_float("--rate"), metavar="HZ", help="sample rate [Hz] (default 1000)")
    g.add_argument("--i-max", type=_positive_float("--i-max"), metavar="A", help="drive current limit [A] (30)")
    g.add_argument("--v-max", type=_positive_float("--v-max"), metavar="V", help="drive voltage limit [V] (48)")
    g.add_argument("--encoder-counts", type=_counts, metavar="N",
                   help="encoder counts per revolution, or 'none' for ideal sensors (default 262144)")
    g.add_argument("--noise", type=_nonnegative_float("--noise"), metavar="COUNTS",
                   help="encoder noise σ [counts] (default 0)")
    g.add_argument("--seed", type=_int("--seed"), help="noise seed (default 0)")
    g.add_argument("--start-time", type=_positive_float("--start-time"), metavar="S",
                   help="smooth start: blend from rest into the reference over S seconds (default 3)")
    g.add_argument("--delay", action="store_true", help="one-sample computation delay")
    g.add_argument("--dt", type=_positive_float("--dt"), metavar="S",
                   help="MuJoCo physics step [s] of the lab loop (default 5e-4 or 1/(n·rate); must divide 1/rate)")


def build_parser() -> argparse.ArgumentParser:
    from .cases import CASES
    from .control import EXTRA_CONTROLLERS, PAPER_CONTROLLERS as CONTROLLERS
    from .params import VARIANTS

    ap = _Parser(prog="python -m flexarm_mj.run", description=__doc__, epilog=EXAMPLES,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=list(CASES),
                    help="case1: two fixed points; case2: link 2 rotating; case3: link 2 spun by a voltage-driven motor")
    ap.add_argument("--variant", choices=list(VARIANTS),
                    help="case-2 parameter variant (default for case2: L2_0.05_M2_1, the paper's first)")
    ap.add_argument("--L2", type=_positive_float("--L2"), help="link-2 length [m] (overrides the variant)")
    ap.add_argument("--M2", type=_positive_float("--M2"), help="link-2 tip mass [kg] (overrides the variant)")
    ap.add_argument("--params", metavar="FILE.toml", help="parameter overrides (name = value; variant = ...)")
    ap.add_argument("--controller", default="all", choices=[*CONTROLLERS, *EXTRA_CONTROLLERS, "all"],
                    help="the paper's pd, pd_ff, pid_ff; beyond it gc, flat (and voltage for case3); "
                         "default all = the paper's three (case3: voltage)")
    ap.add_argument("--current-limit", type=_positive_float("--current-limit"), metavar="A",
                    help="clip every motor current to ±A (default: no limit, as in the paper)")
    ap.add_argument("--engine", default="both", choices=["analytic", "mujoco", "both"], help="default: both")
    ap.add_argument("--model", default="corrected", choices=["corrected", "printed"],
                    help="equations: corrected physics (default) or the paper's as printed (analytic only)")
    ap.add_argument("--duration", type=_positive_float("--duration"), default=20.0, help="simulated time [s]")
    ap.add_argument("--render", action="store_true", help="MP4 + PNG still of each MuJoCo run")
    ap.add_argument("--rerun", action="store_true", help="write a Rerun recording (.rrd)")
    ap.add_argument("--rerun-spawn", action="store_true", help="also open the Rerun viewer (needs a display)")
    ap.add_argument("--out", default="renders", help="output folder (default: renders/)")
    ap.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_lab_flags(ap)
    return ap


class Progress:
    """A bar on a terminal, plain lines otherwise, nothing when quiet."""

    def __init__(self, quiet: bool, stream=sys.stderr):
        self.quiet, self.stream = quiet, stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self._last = -1.0

    def start(self, label: str):
        self.label, self._last = label, -1.0
        self.t0 = time.perf_counter()
        return self

    def __call__(self, frac: float) -> None:
        if self.quiet or self._last >= 1.0:
            return
        step = 0.02 if self.tty else 0.25
        if frac < 1.0 and frac - self._last < step:
            return
        self._last = frac
        if self.tty:
            n = int(30 * frac)
            self.stream.write(f"\r  {self.label:38s} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f}%")
            if frac >= 1.0:
                self.stream.write(f" {time.perf_counter() - self.t0:.1f} s\n")
        else:
            self.stream.write(f"  {self.label}: {100 * frac:.0f}%"
                              + (f" ({time.perf_counter() - self.t0:.1f} s)" if frac >= 1.0 else "") + "\n")
        self.stream.flush()


def _say(args, *lines):
    if not args.quiet:
        print(*lines, sep="\n", flush=True)


def _write_json(path: Path, obj) -> None:
    from .fileio import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=1, default=float)


def resolve(args):
    """Validate everything before any work or output: returns (params, controllers, engines, name)."""
    import flexarm_mj as fm

    case = fm.get_case(args.case)
    params = fm.variant(args.variant) if args.variant else case.default_params()
    if args.params:
        params = fm.load_params(args.params, params)
    changes = {k: getattr(args, k) for k in ("L2", "M2") if getattr(args, k) is not None}
    if changes:
        params = params.replace(**changes)
    if args.controller == "all":
        controllers = ["voltage"] if args.case == "case3" else list(fm.CONTROLLERS)
    else:
        controllers = [args.controller]
    if (args.case == "case3") != (controllers == ["voltage"]):
        raise CliError("case3 runs with --controller voltage only, and voltage with case3 only")
    if args.model == "printed" and any(c in ("gc", "flat", "voltage") for c in controllers):
        raise CliError(f"--controller {args.controller} is built on the corrected physics (--model corrected)")
    engines = ["analytic", "mujoco"] if args.engine == "both" else [args.engine]
    for e in engines:
        if e not in fm.ENGINES:
            raise CliError(f"engine {e!r} is not available in this build (available: {', '.join(fm.ENGINES)})")
    if args.model == "printed" and "mujoco" in engines:
        if args.engine == "both":
            engines = ["analytic"]
        else:
            raise CliError("--model printed runs on the analytic engine only (MuJoCo integrates physics)")
    _check_lab(args, fm, case, params, controllers)
    if args.render and "mujoco" not in engines:
        raise CliError("--render needs the MuJoCo engine (--engine mujoco or both)")
    if "mujoco" in engines:
        try:
            import mujoco  # noqa: F401  (MUJOCO_GL is read here; a bad value breaks the import)
        except Exception as exc:  # RuntimeError, ImportError, AttributeError from PyOpenGL
            raise CliError(f"cannot import mujoco with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} "
                           f"({type(exc).__name__}: {exc}); set MUJOCO_GL=egl") from None
    parts = []
    if args.variant:
        parts.append(args.variant)
    elif case.default_variant and not (args.params or changes):
        parts.append(case.default_variant)
    if args.params:
        parts.append(Path(args.params).stem)
    parts += [f"{k}_{v:g}" for k, v in changes.items()]
    if args.current_limit:
        parts.append(f"ilim_{args.current_limit:g}")
    name = "_".join([args.case, *parts, args.model])
    return params, controllers, engines, name


def _check_lab(args, fm, case, params, controllers) -> None:
    """Lab flags only with the lab controller; build its design now, so that unreachable limits,
    bad rates or a physics step not dividing the period fail before anything runs or is written."""
    given = [f"--{k.replace('_', '-')}" for k in (*LAB_FLAGS, "dt") if k != "delay" and getattr(args, k) is not None]
    given += ["--delay"] if args.delay else []
    if "lab" not in controllers:
        if given:
            raise CliError(f"{', '.join(given)}: for --controller lab only")
        return
    from .control.digital import schedule

    opts = lab_options(args, "analytic")
    fm.make_controller("lab", params, reference=case.reference, start_pose=tuple(case.x0[0::2]), **opts)
    rate = opts.get("rate", 1000.0)
    schedule(args.duration, 1.0 / rate, 1e-3, step=args.dt)   # the MuJoCo physics step (None: min(period, dt_out))
    if args.dt is None:
        from .engines.mujoco_sampled import default_dt
        schedule(args.duration, 1.0 / rate, 1e-3, step=default_dt(1.0 / rate))


def metrics_window(duration: float) -> tuple[float, float]:
    """The paper's window [15, 20] s for 20 s runs; the last quarter of shorter or longer runs."""
    return (15.0, 20.0) if abs(duration - 20.0) < 1e-9 else (0.75 * duration, duration)


def main(argv=None) -> int:
    from .params import ParameterError

    args_list = sys.argv[1:] if argv is None else argv
    try:
        args = build_parser().parse_args(args_list)
        if args.render:
            os.environ.setdefault("MUJOCO_GL", "egl")
        import numpy as np

        import flexarm_mj as fm

        params, controllers, engines, name = resolve(args)
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise CliError(f"--out {str(out)!r} exists and is not a folder")
    except CliError as exc:
        print(f"flexarm_mj.run: error: {exc}", file=sys.stderr)
        return 2
    except ParameterError as exc:
        print(f"flexarm_mj.run: error: {exc}", file=sys.stderr)
        return 2

    progress = Progress(args.quiet)
    window = metrics_window(args.duration)
    if args.model == "printed" and args.engine == "both":
        _say(args, "note: --model printed runs on the analytic engine only; MuJoCo skipped")
    _say(args, f"{args.case} ({fm.get_case(args.case).description}); model {args.model}; "
               f"{args.duration:g} s; L2 = {params.L2:g} m, M2 = {params.M2:g} kg")
    results = []
    try:
        for ctrl in controllers:
            for eng in engines:
                progress.start(f"{ctrl} / {eng}")
                opts = {"current_limit": args.current_limit} if args.current_limit else {}
                opts.update(lab_options(args, eng) if ctrl == "lab" else {})
                r = fm.simulate(args.case, ctrl, engine=eng, params=params, duration=args.duration,
                                model=args.model, progress=None if args.quiet else progress, **opts)
                progress(1.0)
                results.append(r)
    except fm.SimulationError as exc:
        print(f"flexarm_mj.run: unstable: {exc}", file=sys.stderr)
        return 1

    out.mkdir(parents=True, exist_ok=True)
    files = []
    summary = {"case": args.case, "name": name, "model": args.model, "duration_s": args.duration,
               "window_s": list(window), "params": params.as_dict(), "runs": [], "engine_difference": []}
    for r in results:
        p = r.save(out / f"{name}_{r.controller}_{r.engine}.npz")
        files.append(p)
        summary["runs"].append({"controller": r.controller, "engine": r.engine, "npz": str(p),
                                "max_error": dict(zip([f"e{k}" for k in range(1, 9)], r.max_error(window))),
                                "iae": dict(zip([f"e{k}" for k in range(1, 9)], r.iae())),
                                "peak_current_A": list(r.peak_current()), "peak_torque_Nm": list(r.peak_torque()),
                                "wall_s": r.info.get("wall_s")})
        if r.voltage is not None:
            summary["runs"][-1]["peak_voltage_V"] = list(r.peak_voltage())

    # the paper-style table
    pos = [0, 2, 4, 6]
    lines = [f"\nhighest error in t ∈ [{window[0]:g}, {window[1]:g}] s (e = x̃ − x) and IAE over the run [rad·s]:",
             f"{'controller':10} {'engine':9} " + " ".join(f"{'e' + str(k + 1):>10}" for k in pos)
             + "  " + " ".join(f"{'IAE e' + str(k + 1):>9}" for k in pos) + f"  {'peak |i| [A]':>20}"]
    for r in results:
        me, ia, ip = r.max_error(window), r.iae(), r.peak_current()
        lines.append(f"{r.controller:10} {r.engine:9} " + " ".join(f"{me[k]:10.5f}" for k in pos) + "  "
                     + " ".join(f"{ia[k]:9.4f}" for k in pos) + f"  {ip[0]:9.3g} {ip[1]:9.3g}")
    if args.case == "case3":
        lines.append("case3: link 2 has no reference (e3, e7 are −θ2, −θM2); mean link-2 speed in the window:")
        for r in results:
            m = (r.t >= window[0]) & (r.t <= window[1])
            w2 = float(np.mean(r.x[m, 3]))
            lines.append(f"  {r.controller} {r.engine}: {w2:.4f} rad/s")
            next(s for s in summary["runs"] if s["controller"] == r.controller
                 and s["engine"] == r.engine)["mean_link2_speed_rad_s"] = w2
    if len(engines) == 2:
        lines.append("\nanalytic − MuJoCo: max |Δ| of θ1, θ2, θM1, θM2 over the run and difference of the table figures")
        for ctrl in controllers:
            a = next(r for r in results if r.controller == ctrl and r.engine == "analytic")
            m = next(r for r in results if r.controller == ctrl and r.engine == "mujoco")
            d = np.max(np.abs(a.x[:, pos] - np.column_stack([np.interp(a.t, m.t, m.x[:, k]) for k in pos])), axis=0)
            dm = a.max_error(window)[pos] - m.max_error(window)[pos]
            summary["engine_difference"].append({"controller": ctrl, "max_abs_dtheta_rad": list(d),
                                                 "table_figure_difference": list(dm)})
            lines.append(f"{ctrl:10} max|Δθ| " + " ".join(f"{v:9.2e}" for v in d) + "   Δ figures "
                         + " ".join(f"{v:9.2e}" for v in dm))
    _say(args, *lines)

    code = 0
    videos = {}
    if args.render:
        from .render import RenderUnavailable, render_run

        try:
            for r in results:
                if r.engine != "mujoco":
                    continue
                progress.start(f"render {r.controller}")
                info = render_run(r, out / f"{name}_{r.controller}.mp4", out / f"{name}_{r.controller}.png",
                                  progress=progress)
                videos[r.controller] = info["mp4"]
                files += [info["mp4"], info["png"]]
        except RenderUnavailable as exc:
            print(f"flexarm_mj.run: error: no OpenGL for --render ({exc}); physics results saved", file=sys.stderr)
            code = 2
    if args.rerun or args.rerun_spawn:
        from .rerun_log import write_recording

        rrd = write_recording(out / f"{name}.rrd", results, videos=videos,
                              extra={"argv": args_list, "window_s": window}, spawn=args.rerun_spawn)
        files.append(rrd)
    summary["files"] = [str(f) for f in files]
    sp = out / f"{name}_summary.json"
    _write_json(sp, summary)
    files.append(sp)
    _say(args, "\nfiles written:", *[f"  {f}" for f in files])
    return code


if __name__ == "__main__":
    sys.exit(main())
