"""Command line: ``python -m flexarm_mj.run case2 --render`` — run, compare engines, save, render, record."""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj.run")

import argparse
import os
import sys
import time
from pathlib import Path

from flexarm_mj.cli.boundary import OneLineParser, guarded, prepare_out_dir, remove_created_dirs, run_cli
from flexarm_mj.errors import CliError
from flexarm_mj.cli.flags import (add_lab_flags, add_law_flags, check_budget, check_lab, check_law_flags, controllers,
                                  engine_options, given_law_flags, lab_options, law_options, parse_voltage_profile,
                                  positive_float)

EXAMPLES = """examples:
  python -m flexarm_mj.run case2 --render              # all controllers, both engines, MP4s
  python -m flexarm_mj.run case1 --controller pd --engine analytic
  python -m flexarm_mj.run case2 --variant L2_0.10_M2_0.1 --rerun
  python -m flexarm_mj.run case2 --L2 0.2 --M2 0.5 --duration 5 --quiet
  python -m flexarm_mj.run case1 --model printed --params my.toml --out /tmp/runs
  python -m flexarm_mj.run case1 --controller gc           # no gravity sag (beyond the paper)
  python -m flexarm_mj.run case2 --controller flat --current-limit 10
  python -m flexarm_mj.run case3 --M2 0.5                   # energy-limited source
  python -m flexarm_mj.run case3 --voltage-profile "0:0,100:34,200:0" --v-max 34 --duration 200
  python -m flexarm_mj.run case2 --controller lab           # buildable: 1 kHz, 30 A / 48 V, encoders
  python -m flexarm_mj.run case1 --controller lab --rate 500 --i-max 28 --encoder-counts 65536 --noise 0.5

outputs (in --out, default renders/); nothing replaces the files of a command with other settings:
  <name>_<controller>_<engine>.npz       t, x, x_ref, error, current, torque, z, meta (JSON)
  <name>_<controller>.mp4/.png           with --render (MuJoCo runs)
  <stem>_summary.json                    metrics of every run, engine differences, files written
  <stem>.rrd                             with --rerun; open with `rerun <file>`
  <name> = <case>[_<variant>][_<params file>_<digest of its values>][_design_<digest>][_<flag>_<value>...][_T<duration>]_<model>
  <stem> = <name>_<--controller>[_<--engine> unless both], e.g. case2_L2_0.05_M2_1_corrected_all

metrics: the highest error (signed) in t ∈ [15, 20] s for 20 s runs, in the last quarter of the run
otherwise; IAE over the whole run. Errors e = x̃ − x.

exit codes: 0 ok; 1 a run went unstable or failed (time and state in the message); 2 bad input
(nothing written) or no OpenGL for --render (physics results saved); 130 SIGINT; 143 SIGTERM
(no temporary or partial file left). One line on stderr; a traceback only with --debug.
"""



def build_parser() -> argparse.ArgumentParser:
    from flexarm_mj.model.cases import CASES
    from flexarm_mj.engines import METHODS
    from flexarm_mj.model.params import VARIANTS

    ap = OneLineParser(prog="python -m flexarm_mj.run", description=__doc__, epilog=EXAMPLES,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=list(CASES),
                    help="case1: two fixed points; case2: link 2 rotating; case3: link 2 spun by a voltage-driven motor")
    ap.add_argument("--variant", choices=list(VARIANTS),
                    help="case-2 parameter variant (default for case2: L2_0.05_M2_1, the paper's first)")
    ap.add_argument("--L2", type=positive_float("--L2"), help="link-2 length [m] (overrides the variant)")
    ap.add_argument("--M2", type=positive_float("--M2"), help="link-2 tip mass [kg] (overrides the variant)")
    ap.add_argument("--params", metavar="FILE.toml", help="parameter overrides (name = value; variant = ...)")
    ap.add_argument("--design-params", metavar="FILE",
                    help="--controller lab: design on this arm (a parameter .toml, e.g. identified.toml, or a "
                         "design.json of export/calibrate) while the plant is --params (default: design on the plant)")
    laws = controllers()    # a user's own (FLEXARM_MJ_PLUGINS) are choices too
    ap.add_argument("--controller", default="all", choices=[*laws, "all"],
                    help="; ".join(f"{n}: {e.summary} ({'/'.join(e.cases)})" for n, e in laws.items())
                         + "; default all = the paper's three (case3: voltage)")
    ap.add_argument("--current-limit", type=positive_float("--current-limit"), metavar="A",
                    help="clip every motor current to ±A (default: no limit, as in the paper)")
    ap.add_argument("--voltage-profile", type=parse_voltage_profile, metavar="t:V,...",
                    help="case3: piecewise-linear motor-2 voltage [s:V], e.g. 0:0,100:34,200:0 (replaces the ramp)")
    ap.add_argument("--engine", default="both", choices=["analytic", "mujoco", "both"], help="default: both")
    ap.add_argument("--model", default="corrected", choices=["corrected", "printed"],
                    help="equations: corrected physics (default) or the paper's as printed (analytic only)")
    ap.add_argument("--method", choices=list(METHODS),
                    help="how the engine advances the run: cvodes (compiled), radau/bdf/lsoda/rk45/dop853 "
                         "(scipy), mj_step (MuJoCo's integrator), sampled (a digital law's loop); default: "
                         "sampled for lab, else cvodes")
    ap.add_argument("--dt", type=positive_float("--dt"), metavar="S",
                    help="MuJoCo physics step [s]: of --method mj_step (default 2e-6) or of the lab loop "
                         "(default 5e-4 or 1/(n·rate); must divide 1/rate)")
    ap.add_argument("--loop", metavar="LOOP",
                    help="the simulate option `loop` of the sampled lab loop (an unknown value is refused with "
                         "the choices); c runs the exported C controller, compiled with the system compiler, "
                         "through ctypes")
    ap.add_argument("--duration", type=positive_float("--duration"), default=20.0, help="simulated time [s]")
    ap.add_argument("--render", action="store_true", help="MP4 + PNG still of each MuJoCo run")
    ap.add_argument("--rerun", action="store_true", help="write a Rerun recording (.rrd)")
    ap.add_argument("--rerun-spawn", action="store_true", help="also open the Rerun viewer (needs a display)")
    ap.add_argument("--out", default="renders", help="output folder (default: renders/)")
    ap.add_argument("--quiet", action="store_true", help="print nothing but errors")
    ap.add_argument("--debug", action="store_true", help="print the traceback of an unexpected error")
    add_lab_flags(ap)
    add_law_flags(ap, laws)     # every other declared law option, from its declaration
    return ap


class Progress:
    """A bar on a terminal, plain lines otherwise, nothing when quiet."""

    def __init__(self, quiet: bool, stream=None):
        stream = sys.stderr if stream is None else stream     # the stderr of now, not of the import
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
    from flexarm_mj.model.fileio import write_json

    write_json(path, obj)


def resolve(args):
    """Validate everything before any work or output: returns (params, controllers, engines, name)."""
    import flexarm_mj as fm
    from flexarm_mj.control import check_compatible, default_controllers

    case = fm.get_case(args.case)
    params = fm.variant(args.variant) if args.variant else case.default_params()
    if args.params is not None:
        params = fm.load_params(args.params, params)
    changes = {k: getattr(args, k) for k in ("L2", "M2") if getattr(args, k) is not None}
    if changes:
        params = params.replace(**changes)
    controllers = default_controllers(args.case) if args.controller == "all" else [args.controller]
    args.design = None
    if args.design_params is not None:
        if args.controller != "lab":
            raise CliError("--design-params: for --controller lab only (the arm its design is made on)")
        from flexarm_mj.cli.flags import load_design_params

        args.design = load_design_params(args.design_params, case.default_params())
    for c in controllers:
        check_compatible(c, args.case, args.model)     # ParameterError: one line, exit 2
    args.motor = None
    if args.voltage_profile is not None or (args.v_max is not None and args.case == "case3"):
        if args.case != "case3":
            raise CliError("--voltage-profile drives case3's motor 2 only")
        from flexarm_mj.hardware.motor import DCMotorParams

        motor = DCMotorParams() if args.v_max is None else DCMotorParams(V_max=args.v_max)
        args.motor = motor.replace(profile=args.voltage_profile) if args.voltage_profile is not None else motor
    engines = ["analytic", "mujoco"] if args.engine == "both" else [args.engine]
    for e in engines:
        if e not in fm.ENGINES:
            raise CliError(f"engine {e!r} is not available in this build (available: {', '.join(fm.ENGINES)})")
    if args.model == "printed" and "mujoco" in engines:
        if args.engine == "both":
            engines = ["analytic"]
        else:
            raise CliError("--model printed runs on the analytic engine only (MuJoCo integrates physics)")
    check_budget(args, engines)
    check_law_flags(args, controllers)
    check_lab(args, fm, case, params, controllers)
    check_paths(args, fm, case, params, controllers, engines)
    if args.render and "mujoco" not in engines:
        raise CliError("--render needs the MuJoCo engine (--engine mujoco or both)")
    if args.rerun_spawn:
        check_viewer()
    if "mujoco" in engines:
        try:
            import mujoco  # noqa: F401  (MUJOCO_GL is read here; a bad value breaks the import)
        except Exception as exc:  # RuntimeError, ImportError, AttributeError from PyOpenGL
            raise CliError(f"cannot import mujoco with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} "
                           f"({type(exc).__name__}: {exc}); set MUJOCO_GL=egl") from None
    name = output_name(args, case, changes)
    return params, controllers, engines, name


#: Flags that change the physics of a run, beyond the case, variant, parameters and model: each one
#: given goes into the output name (so that a run with other settings never replaces this one).
NAME_FLAGS = ("current_limit", "method", "dt", "rate", "i_max", "v_max", "encoder_counts", "noise", "seed",
              "start_time", "velocity_cutoff")
#: The default ``--duration`` [s]; another duration goes into the output name.
DEFAULT_DURATION = 20.0


def _tag(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def output_name(args, case, changes: dict) -> str:
    """The stem of a command's per-run files, ``<case>[_<variant>][_<params file>_<digest>][_<flag>_<value>…]_<model>``:
    every option that changes the physics is in it (``L2``, ``M2``, the parameter values of a
    ``--params`` file as :func:`params_digest` beside the file's name, ``--design-params`` as
    ``design_<digest>`` of the arm designed on, the flags of :data:`NAME_FLAGS`, ``--voltage-profile`` as a short digest, ``--delay``, ``--ideal-current-loop``, a duration other
    than :data:`DEFAULT_DURATION` as ``T<s>``), so that two commands with different settings never
    write the same file. The runs' files add ``_<controller>_<engine>``; see :func:`run_stem`."""
    import hashlib

    parts = []
    if args.variant:
        parts.append(args.variant)
    elif case.default_variant and not (args.params or changes):
        parts.append(case.default_variant)
    if args.params:
        import flexarm_mj as fm

        base = fm.variant(args.variant) if args.variant else case.default_params()
        parts.append(f"{Path(args.params).stem}_{params_digest(fm.load_params(args.params, base))}")
    parts += [f"{k}_{v:g}" for k, v in changes.items()]
    if getattr(args, "design", None) is not None:     # --design-params: the arm designed on, as a digest
        parts.append(f"design_{params_digest(args.design)}")
    labels = {"current_limit": "ilim", "encoder_counts": "counts", "velocity_cutoff": "fv"}
    parts += [f"{labels.get(k, k)}_{_tag(getattr(args, k))}" for k in NAME_FLAGS if getattr(args, k, None) is not None]
    if getattr(args, "voltage_profile", None) is not None:
        parts.append("vprofile_" + hashlib.sha1(repr(args.voltage_profile).encode()).hexdigest()[:6])
    parts += [flag for flag in ("delay", "ideal_current_loop") if getattr(args, flag, False)]
    if getattr(args, "structure", None) is not None:
        parts.append(args.structure)
    parts += [f"{key}_{_tag(getattr(args, 'law_' + key))}" for key, _ in given_law_flags(args).values()]
    if args.duration != DEFAULT_DURATION:
        parts.append(f"T{args.duration:g}")
    return "_".join([args.case, *parts, args.model])


def params_digest(params) -> str:
    """A 6-hex-digit digest of an :class:`~flexarm_mj.model.params.ArmParams`'s values (every field,
    by name, exactly as stored): two parameter files of the same name but other values give other
    output names, and the same values (in any order or spelling of the file) the same name."""
    import hashlib

    values = sorted((k, float(v).hex()) for k, v in params.as_dict().items())
    return hashlib.sha1(repr(values).encode()).hexdigest()[:6]


def run_stem(name: str, args) -> str:
    """The stem of a command's shared files (summary JSON, ``.rrd``): :func:`output_name` plus the
    controller (``all`` for the default set) and the engine when only one ran, e.g.
    ``case2_L2_0.05_M2_1_corrected_lab`` or ``case1_corrected_pd_analytic``."""
    return "_".join([name, args.controller] + ([] if args.engine == "both" else [args.engine]))


def check_viewer() -> None:
    """``--rerun-spawn`` opens the Rerun viewer: it needs the ``rerun`` executable and a display,
    checked before any run (a failure after the physics would cost the run)."""
    import shutil

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise CliError("--rerun-spawn opens the Rerun viewer, which needs a display (DISPLAY is not set); use --rerun "
                       "and open the .rrd later with `rerun FILE.rrd`")
    if shutil.which("rerun") is None:
        raise CliError("--rerun-spawn: the Rerun viewer executable `rerun` is not on PATH (pip install rerun-sdk)")


def _options(args, ctrl: str, eng: str) -> dict:
    """The ``simulate`` options of one (controller, engine) run of the command line."""
    opts = {"current_limit": args.current_limit} if args.current_limit else {}
    if args.motor is not None:
        opts["motor"] = args.motor
    if ctrl == "lab":
        opts.update(lab_options(args, eng))
    else:
        opts.update(law_options(args, ctrl))
    opts.update(engine_options(args, eng))
    return opts


def check_paths(args, fm, case, params, controllers, engines) -> None:
    """Every (controller, engine) path with the flags given, checked before any run or output: a
    flag that its path does not use is a ParameterError (one line, exit 2)."""
    from flexarm_mj import engines as engine_table
    from flexarm_mj.api import split_options
    from flexarm_mj.model.dynamics import resolve_model

    if args.method is None and args.dt is None:
        return
    for ctrl in controllers:
        for eng in engines:
            ctrl_opts, eng_opts = split_options(_options(args, ctrl, eng))
            if ctrl == "lab":
                ctrl_opts.setdefault("start_pose", tuple(float(a) for a in case.x0[0::2]))
            law = fm.make_controller(ctrl, params, args.model, reference=case.reference, **ctrl_opts)
            try:
                engine_table.plan(eng, law, case, resolve_model(args.model), eng_opts)
            except fm.ParameterError as exc:
                raise CliError(f"{ctrl} on {eng}: {exc}".replace("option 'method'", "--method")
                               .replace("option 'dt'", "--dt")) from None


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Every expected failure is one line on stderr with the exit code of :mod:`flexarm_mj.cli.boundary`
    (2 bad input, 1 unstable run, 130/143 SIGINT/SIGTERM); a traceback only with ``--debug``.
    """
    return guarded("flexarm_mj.run", _main, argv)


def _main(args_list: list[str]) -> int:
    args = build_parser().parse_args(args_list)      # --help and argument errors: no heavy import yet
    if args.loop == "c":                      # before the designs: the exported C needs a compiler to run
        from flexarm_mj.export.cc import find_cc

        if find_cc() is None:
            from flexarm_mj.errors import CliError

            raise CliError("--loop c needs a C compiler (cc, gcc or clang) on PATH to build the exported "
                           "controller; none here")
    from flexarm_mj.analysis.summary import build_summary
    from flexarm_mj.engines.base import output_grid

    if args.render:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import flexarm_mj as fm

    params, controllers, engines, name = resolve(args)
    output_grid(args.duration, 1e-3)          # the outputs fit in memory and hold a sample (ParameterError)
    out, created = prepare_out_dir(args.out)  # created, written to and cleaned before any physics
    from flexarm_mj.model.fileio import staged_output

    try:       # the one commit point: the run's files are written into a stage and moved in together
        with staged_output(out) as st:
            code, lines = _run_and_write(args, args_list, fm, params, controllers, engines, name, out, st,
                                         build_summary)
    except BaseException:      # a failure before the commit (a full disk, the viewer): none left
        remove_created_dirs(created)
        raise
    _say(args, *lines, *[f"  {f}" + ("  (replaced the earlier one of the same command)"
                                     if f.name in st.replaced else "") for f in st.files],
         *([f"removed from the earlier run (not written by this one): {', '.join(st.removed)}"] if st.removed else []))
    return code


def _run_and_write(args, args_list, fm, params, controllers, engines, name, out, st, build_summary):
    """Run and write every output into the stage ``st`` (under their final names in ``out``);
    return the exit code and the lines to print after the commit."""
    from flexarm_mj.model.metrics import metric_window

    progress = Progress(args.quiet)
    final = {}          # staged path -> the path it gets at the commit
    stage = st.dir

    def at(fname: str) -> Path:
        final[str(stage / fname)] = out / fname
        return stage / fname

    # the files this command can write: those an earlier run of it left and this one does not
    # write (a video, a recording) are removed at the commit
    st.owned = (f"{run_stem(name, args)}.rrd", f"{run_stem(name, args)}_summary.json",
                *[f"{name}_{c}_{e}.npz" for c in controllers for e in engines],
                *[f"{name}_{c}.{x}" for c in controllers if "mujoco" in engines for x in ("mp4", "png")])
    if args.model == "printed" and args.engine == "both":
        _say(args, "note: --model printed runs on the analytic engine only; MuJoCo skipped")
    _say(args, f"{args.case} ({fm.get_case(args.case).description}); model {args.model}; "
               f"{args.duration:g} s; L2 = {params.L2:g} m, M2 = {params.M2:g} kg")
    results = []
    for ctrl in controllers:
        for eng in engines:
            progress.start(f"{ctrl} / {eng}")
            opts = _options(args, ctrl, eng)
            r = fm.simulate(args.case, ctrl, engine=eng, params=params, duration=args.duration,
                            model=args.model, progress=None if args.quiet else progress, **opts)
            progress(1.0)
            results.append(r)

    files = []
    for r in results:
        files.append(r.save(at(f"{name}_{r.controller}_{r.engine}.npz")))
    summary, lines = build_summary(args.case, name, args.model, args.duration, params, results,
                                   [str(final[str(p)]) for p in files])
    _say(args, *lines)

    code = 0
    videos = {}
    if args.render:
        from flexarm_mj.errors import RenderUnavailable
        from flexarm_mj.visuals.render import render_run

        try:
            for r in results:
                if r.engine != "mujoco":
                    continue
                progress.start(f"render {r.controller}")
                info = render_run(r, at(f"{name}_{r.controller}.mp4"), at(f"{name}_{r.controller}.png"),
                                  progress=progress)
                videos[r.controller] = info["mp4"]
                files += [info["mp4"], info["png"]]
        except RenderUnavailable as exc:
            print(f"flexarm_mj.run: error: no OpenGL for --render ({exc}); physics results saved", file=sys.stderr)
            code = 2
    if args.rerun or args.rerun_spawn:
        from flexarm_mj.visuals.rerun_log import write_recording

        rrd = write_recording(at(f"{run_stem(name, args)}.rrd"), results, videos=videos,
                              extra={"argv": args_list, "window_s": metric_window(args.duration)},
                              spawn=args.rerun_spawn)
        files.append(rrd)
    summary["files"] = [str(final.get(str(f), f)) for f in files]
    _write_json(at(f"{run_stem(name, args)}_summary.json"), summary)
    return code, ["\nfiles written:"]


if __name__ == "__main__":
    run_cli("flexarm_mj.run", _main)
