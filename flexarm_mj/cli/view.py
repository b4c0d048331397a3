"""Live viewer: ``python -m flexarm_mj.view CASE --controller NAME`` opens MuJoCo's interactive viewer.

Two modes. **Live** closes the loop on MuJoCo as the window runs
(:class:`flexarm_mj.engines.live.LiveLoop`, the engines' own loops): a sampled (digital) law —
the lab controller — samples at its rate with its drive's hold and ``mj_step`` in between, in real
time; a continuous law runs ``mj_step`` at the scene's timestep with the law before every step,
which for the paper's stiff controllers (closed-loop eigenvalues to about −2.9e6 1/s: dt ≈ 2e-6 s)
is far slower than real time (the overlay shows the rate). **Playback** computes the run first
(analytic engine, with progress) and replays it in real time (``--speed`` × wall clock). ``auto``
(default) is live for a sampled law, playback otherwise. ``--once`` closes the viewer when the
simulated (live) or played-back time reaches ``--duration``, and in live mode prints the achieved
real-time factor (the loop is paced to the wall clock: simulated time against the clock each frame
asked for, after the first second, 1.00 when it keeps up, and the largest lag) and the loop's
capacity (simulated time over the wall time spent stepping). Without a display: one line on stderr, exit code 2.

Examples::

    python -m flexarm_mj.view case2 --controller pd
    python -m flexarm_mj.view case2 --controller lab --duration 5 --once
    python -m flexarm_mj.view case2 --controller lab --loop c      # the exported C controller, live
    xvfb-run -a python -m flexarm_mj.view case1 --controller gc --mode live
"""

from __future__ import annotations

if __name__ == "__main__":         # the signal boundary first (flexarm_mj.cli.boundary: phase 1)
    from flexarm_mj.cli.boundary import install

    install("flexarm_mj.view")

import os
import sys
import threading
import time

from flexarm_mj.cli.boundary import OneLineParser, guarded, run_cli
from flexarm_mj.cli.flags import controllers, positive_float
from flexarm_mj.errors import CliError

__all__ = ["main", "build_parser", "check_display", "playback_qpos", "playback_text"]


def build_parser():
    from flexarm_mj.model.cases import CASES

    ap = OneLineParser(prog="python -m flexarm_mj.view", description=__doc__.split("\n\n")[0])
    ap.add_argument("case", choices=list(CASES))
    ap.add_argument("--controller", default="pd", choices=list(controllers()), help="default pd")
    ap.add_argument("--variant", help="case-2 parameter variant (default: the case's)")
    ap.add_argument("--duration", type=positive_float("--duration"), default=20.0, help="simulated time played back [s] (default 20)")
    ap.add_argument("--speed", type=positive_float("--speed"), default=1.0, help="playback speed, × real time (default 1)")
    ap.add_argument("--once", action="store_true", help="close the viewer at the end instead of looping")
    ap.add_argument("--mode", choices=["auto", "playback", "live"], default="auto",
                    help="auto: live for a sampled (digital) controller such as lab, else playback; "
                         "live: the closed loop on MuJoCo as the window runs (the paper's stiff controllers "
                         "run in slow motion)")
    ap.add_argument("--loop", choices=["auto", "compiled", "python", "c"],
                    help="a sampled controller's loop (the simulate option `loop`; default auto): c runs the "
                         "exported C controller, compiled with the system compiler, its plan --duration long; "
                         "refused for a continuous controller")
    return ap


def check_display() -> None:
    """Raise :class:`CliError` (one line) if there is no display for an interactive window: none
    named, or one named that GLFW (the viewer's window library) cannot open — checked before any
    run is computed."""
    hint = ("run it under `xvfb-run -a python -m flexarm_mj.view ...`, or write a video with "
            "`python -m flexarm_mj.run CASE --render`")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise CliError(f"no display (DISPLAY is not set): the interactive viewer needs one; {hint}")
    try:
        import glfw
    except Exception as exc:  # noqa: BLE001 - no GLFW library: no window either
        raise CliError(f"cannot load GLFW for the viewer window ({type(exc).__name__}: {exc})") from None
    reporting, glfw.ERROR_REPORTING = getattr(glfw, "ERROR_REPORTING", "warn"), "ignore"
    try:
        ok = glfw.init()
    except Exception:  # noqa: BLE001 - GLFWError and the like: the display cannot be opened
        ok = False
    finally:
        glfw.ERROR_REPORTING = reporting
    if not ok:
        where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        raise CliError(f"cannot open the display {where!r} (no X or Wayland server answers); {hint}")
    glfw.terminate()


def playback_qpos(result, model, t: float):
    """qpos of ``model`` at time ``t`` [s] of ``result`` (linear interpolation of x; ndarray (nq,) [rad])."""
    import numpy as np

    from flexarm_mj.model.statemap import StateMap

    x = np.array([np.interp(t, result.t, result.x[:, k]) for k in range(8)])
    return StateMap.from_model(model).qpos(x)


def _body(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    import flexarm_mj as fm
    from flexarm_mj.control import check_compatible

    entry = check_compatible(args.controller, args.case, "corrected")
    live = args.mode == "live" or (args.mode == "auto" and entry.sampled)
    case = fm.get_case(args.case)
    params = fm.variant(args.variant) if args.variant else case.default_params()
    loop_opt = {} if args.loop is None else {"loop": args.loop}
    if args.loop is not None and not entry.sampled:
        raise CliError(f"--loop {args.loop}: the option is a sampled controller's loop (lab); controller "
                       f"{args.controller!r} is continuous (live: mj_step with the law before every step; "
                       "playback: the analytic engine's integrator)")
    if live or loop_opt:     # a law the live loop (or --loop) cannot run is refused now, not with the window open
        from flexarm_mj import engines
        from flexarm_mj.model.dynamics import CORRECTED

        law = fm.make_controller(args.controller, params, reference=case.reference,
                                 **({"start_pose": tuple(float(a) for a in case.x0[0::2])} if entry.sampled else {}))
        try:
            engines.plan("mujoco" if live else "analytic", law, case, CORRECTED,
                         {"method": "sampled" if entry.sampled else "mj_step", **loop_opt})
        except fm.ParameterError as exc:
            if live:
                raise CliError(f"--mode live: {args.controller} cannot run live on MuJoCo: {exc}") from None
            raise CliError(f"--loop {args.loop}: {exc}") from None
    check_display()
    os.environ["MUJOCO_GL"] = "glfw"       # the interactive viewer is a GLFW window
    result = None
    if not live:
        from flexarm_mj.cli.run import Progress

        progress = Progress(False).start(f"{args.case} {args.controller} (analytic, for playback)")
        result = fm.simulate(args.case, args.controller, engine="analytic", params=params,
                             duration=args.duration, progress=progress, **loop_opt)
        progress(1.0)
    try:
        import mujoco
        import mujoco.viewer
    except Exception as exc:
        raise CliError(f"cannot start MuJoCo's viewer ({type(exc).__name__}: {exc})") from None
    from flexarm_mj.engines.live import LiveLoop, viewer_arm

    loop = None
    arm = viewer_arm(params, law if live else None, args.loop or "auto")      # the law made (and checked) above
    model, data = arm.model, arm.data
    if live:
        # a sampled law's loop runs faster than real time (docs/speed.md): a frame may spend up
        # to 0.25 s catching up after a slow render; a stiff continuous law keeps the window responsive
        try:      # loop="c" generates the C (a plan --duration long) and compiles it here
            loop = LiveLoop(arm, case, law, frame_budget=0.25 if entry.sampled else 1 / 30, loop=args.loop,
                            horizon=args.duration if args.loop == "c" else 3600.0)
        except fm.ParameterError as exc:
            raise CliError(f"--loop {args.loop}: {exc}") from None
    before = set(threading.enumerate())
    try:
        handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    except Exception as exc:   # no GLFW window on this display
        raise CliError(f"cannot open MuJoCo's viewer window: {' '.join(str(exc).split())}") from None
    render_threads = set(threading.enumerate()) - before
    try:
        _show(handle, args, live, loop, result, model, data)
    finally:
        # the viewer renders in a daemon thread: let it tear its window down before the interpreter
        # exits, or its last buffer swap hits a destroyed drawable (GLXBadDrawable) and the process hangs
        for th in render_threads:
            th.join(timeout=10.0)
    return 0


def playback_text(case: str, controller: str, result, tw: float) -> tuple:
    """The playback overlay (MuJoCo viewer ``set_texts``) at time ``tw`` [s]: case, controller, t
    and the live e1, e3 in the unit of :func:`flexarm_mj.visuals.render.angle_unit` (µrad when small)."""
    import numpy as np

    from flexarm_mj.visuals.render import angle_unit, format_angle

    unit = angle_unit(result)
    e1, e3 = (format_angle(float(np.interp(tw, result.t, result.error[:, k])), unit) for k in (0, 2))
    return (None, None, "case\ncontroller\nt\ne1\ne3", f"{case}\n{controller} (playback)\n{tw:6.2f} s\n{e1}\n{e3}")


def _show(handle, args, live, loop, result, model, data) -> None:
    """The viewer's frame loop, live or playback, until the window closes (or ``--once`` is done)."""
    import mujoco
    import numpy as np

    with handle as viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        viewer.cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overview")
        t0 = time.perf_counter()
        mark, lag = None, 0.0
        print(f"{'live' if live else 'playback'}: {args.case} {args.controller} at {args.speed:g}× real time; "
              "close the window to quit", file=sys.stderr, flush=True)
        while viewer.is_running():
            frame = time.perf_counter()
            tw = (frame - t0) * args.speed
            if live:
                ts = loop.step(min(tw, args.duration))
                viewer.set_texts((None, None, "case\ncontroller\nsim time\nrate",
                                  f"{args.case}\n{args.controller} (live, {loop.label})\n{ts:8.4f} s\n"
                                  f"{ts / max(tw / args.speed, 1e-9):.2g} x real time"))
                target = min(tw, args.duration)
                if mark is None and tw >= 1.0:
                    mark = (ts, target)        # the steady rate leaves the window's start-up out
                elif mark is not None:
                    lag = max(lag, target - ts)
                if args.once and ts >= args.duration - 1e-9:
                    _report(ts, time.perf_counter() - t0, mark, target, lag, loop.busy)
                    break
            else:
                if tw > result.t[-1]:
                    if args.once:
                        break
                    t0, tw = time.perf_counter(), 0.0
                data.qpos[:] = playback_qpos(result, model, tw)
                data.time = tw
                mujoco.mj_forward(model, data)
                viewer.set_texts(playback_text(args.case, args.controller, result, tw))
            viewer.sync()
            time.sleep(max(0.0, 1 / 60 - (time.perf_counter() - frame)))      # 60 frames a second at most


def _report(ts: float, wall: float, mark, target: float, lag: float, busy: float) -> None:
    """The live run's real-time factor on stderr: simulated time against the clock each frame asked
    for (after the first second: 1.00 when the loop keeps up), the largest lag behind it, and the
    capacity, simulated time over the wall time spent stepping."""
    steady = ""
    if mark is not None and target > mark[1]:
        steady = f", {(ts - mark[0]) / (target - mark[1]):.2f}x after the first second (largest lag {lag * 1e3:.0f} ms)"
    print(f"live: {ts:.3f} s simulated in {wall:.3f} s of wall time{steady}; the loop stepped {busy:.3f} s of it: "
          f"capacity {ts / max(busy, 1e-9):.1f}x real time", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point: the error boundary of :func:`flexarm_mj.cli.boundary.guarded` around the viewer."""
    return guarded("flexarm_mj.view", _body, argv)


if __name__ == "__main__":
    run_cli("flexarm_mj.view", _body)
