"""Live viewer: ``python -m flexarm_mj.view CASE --controller NAME`` opens MuJoCo's interactive viewer.

The paper's controllers are stiff (closed-loop eigenvalues to about −2.9e6 1/s: ``mj_step`` needs
dt ≈ 2e-6 s and runs far slower than real time), so they are shown by **playback**: the run is
computed first (analytic engine, Radau, with progress), then replayed in real time
(``--speed`` × wall clock) in ``mujoco.viewer.launch_passive``, looping until the window is closed.
A controller soft enough to run ``mj_step`` in real time (the "lab" controller) is run **live**
through the hook :data:`LIVE`: ``LIVE[name](model, data, case, params)`` returns a function
``step(data, t_wall)`` that advances the closed loop to the wall time ``t_wall`` [s]; the viewer
calls it before every frame (:func:`mj_step_live` builds one for any registered controller;
``--mode live`` uses it for a controller without its own hook). Without a display: one line on
stderr, exit code 2.

Examples::

    python -m flexarm_mj.view case2 --controller pd
    python -m flexarm_mj.view case1 --controller gc --duration 5 --speed 0.5
    xvfb-run -a python -m flexarm_mj.view case2      # a virtual display
"""

from __future__ import annotations

import os
import sys
import time
from typing import Callable

import numpy as np

from .cli import CliError, OneLineParser, guarded

__all__ = ["LIVE", "main", "build_parser", "check_display", "playback_qpos", "mj_step_live"]

#: Controllers run live with ``mj_step``: name → factory(model, data, case, params) → step(data, t_wall).
#: Empty here: every registered controller is played back (a live controller registers itself).
LIVE: dict[str, Callable] = {}


def mj_step_live(name: str, frame_budget: float = 1 / 30, **options) -> Callable:
    """A :data:`LIVE` factory: controller ``name`` (options as :func:`flexarm_mj.control.make_controller`)
    closing the loop on MuJoCo with ``mj_step`` at the model's timestep, the controller's states z
    integrated by explicit Euler. ``step(data, t_wall)`` steps until ``data.time`` reaches ``t_wall``
    [s] or ``frame_budget`` [s] of wall time is spent, so a stiff controller (the paper's: dt 2e-6 s)
    runs in slow motion rather than freezing the window; it returns the simulated time [s]."""

    def factory(model, data, case, params):
        import mujoco

        from .control import make_controller
        from .statemap import StateMap

        law = make_controller(name, params, reference=case.reference, **options)
        sm = StateMap.from_model(model)
        ci = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in ("motor1", "motor2")]
        data.qpos[:], data.qvel[:] = sm.qpos_qvel(np.asarray(case.x0, float))
        data.time = 0.0
        mujoco.mj_forward(model, data)
        z = np.array(law.initial_state(), float)
        dt = model.opt.timestep

        def step(data, t_wall):
            nonlocal z
            w0 = time.perf_counter()
            while data.time < t_wall and time.perf_counter() - w0 < frame_budget:
                t = data.time
                x = sm.x(data.qpos, data.qvel)
                xr = case.reference.value(t)
                data.ctrl[ci] = law.current(t, x, z, xr)
                if law.n_states:
                    z = z + dt * np.asarray(law.state_derivative(t, x, z, xr))
                mujoco.mj_step(model, data)
            return data.time

        return step

    return factory


def build_parser():
    from .cases import CASES
    from .control import REGISTRY

    ap = OneLineParser(prog="python -m flexarm_mj.view", description=__doc__.split("\n\n")[0])
    ap.add_argument("case", choices=list(CASES))
    ap.add_argument("--controller", default="pd", choices=list(REGISTRY), help="default pd")
    ap.add_argument("--variant", help="case-2 parameter variant (default: the case's)")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time played back [s] (default 20)")
    ap.add_argument("--speed", type=float, default=1.0, help="playback speed, × real time (default 1)")
    ap.add_argument("--once", action="store_true", help="close the viewer at the end instead of looping")
    ap.add_argument("--mode", choices=["auto", "playback", "live"], default="auto",
                    help="auto: live if the controller has a live hook (flexarm_mj.view.LIVE), else playback; "
                         "live: mj_step closed loop (the paper's stiff controllers run in slow motion)")
    return ap


def check_display() -> None:
    """Raise :class:`CliError` (one line) if there is no display for an interactive window."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise CliError("no display (DISPLAY is not set): the interactive viewer needs one; run it under "
                       "`xvfb-run -a python -m flexarm_mj.view ...`, or write a video with "
                       "`python -m flexarm_mj.run CASE --render`")


def playback_qpos(result, model, t: float) -> np.ndarray:
    """qpos of ``model`` at time ``t`` [s] of ``result`` (linear interpolation of x; shape (nq,) [rad])."""
    from .statemap import StateMap

    x = np.array([np.interp(t, result.t, result.x[:, k]) for k in range(8)])
    return StateMap.from_model(model).qpos(x)


def _body(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    for name in ("duration", "speed"):
        v = getattr(args, name)
        if not np.isfinite(v) or v <= 0:
            raise CliError(f"--{name} must be a finite number > 0, got {v:g}")
    import flexarm_mj as fm
    from .control import check_compatible

    check_compatible(args.controller, args.case, "corrected")
    live = args.mode == "live" or (args.mode == "auto" and args.controller in LIVE)
    check_display()
    os.environ["MUJOCO_GL"] = "glfw"       # the interactive viewer is a GLFW window
    case = fm.get_case(args.case)
    params = fm.variant(args.variant) if args.variant else case.default_params()
    result = None
    if not live:
        from .run import Progress

        progress = Progress(False).start(f"{args.case} {args.controller} (analytic, for playback)")
        result = fm.simulate(args.case, args.controller, engine="analytic", params=params,
                             duration=args.duration, progress=progress)
        progress(1.0)
    try:
        import mujoco
        import mujoco.viewer
    except Exception as exc:
        raise CliError(f"cannot start MuJoCo's viewer ({type(exc).__name__}: {exc})") from None
    from .mjcf import arm_xml, scene_xml

    model = mujoco.MjModel.from_xml_string(scene_xml(params), {"flexarm.xml": arm_xml(params).encode()})
    data = mujoco.MjData(model)
    step = LIVE.get(args.controller, mj_step_live(args.controller))(model, data, case, params) if live else None
    try:
        handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    except Exception as exc:   # no GLFW window on this display
        raise CliError(f"cannot open MuJoCo's viewer window: {' '.join(str(exc).split())}") from None
    with handle as viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        viewer.cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "overview")
        t0 = time.perf_counter()
        print(f"{'live' if live else 'playback'}: {args.case} {args.controller} at {args.speed:g}× real time; "
              "close the window to quit", file=sys.stderr, flush=True)
        while viewer.is_running():
            tw = (time.perf_counter() - t0) * args.speed
            if live:
                ts = step(data, tw)
                viewer.set_texts((None, None, "case\ncontroller\nsim time\nrate",
                                  f"{args.case}\n{args.controller} (live, mj_step)\n{ts:8.4f} s\n"
                                  f"{ts / max(tw / args.speed, 1e-9):.2g} x real time"))
            else:
                if tw > result.t[-1]:
                    if args.once:
                        break
                    t0, tw = time.perf_counter(), 0.0
                data.qpos[:] = playback_qpos(result, model, tw)
                data.time = tw
                mujoco.mj_forward(model, data)
                e1, e3 = (np.interp(tw, result.t, result.error[:, k]) for k in (0, 2))
                viewer.set_texts((None, None, "case\ncontroller\nt\ne1\ne3",
                                  f"{args.case}\n{args.controller} (playback)\n{tw:6.2f} s\n"
                                  f"{e1:+.4f} rad\n{e3:+.4f} rad"))
            viewer.sync()
            time.sleep(1 / 60)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point: the error boundary of :func:`flexarm_mj.cli.guarded` around the viewer."""
    return guarded("flexarm_mj.view", _body, sys.argv[1:] if argv is None else list(argv))


if __name__ == "__main__":
    sys.exit(main())
