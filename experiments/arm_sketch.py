"""A sketch of the arm for newcomers: the angles θ1, θ2, θM1, θM2, their signs and the state order.

Usage: ``python experiments/arm_sketch.py [--out docs/img/arm_sketch.png]``.

The sketch is drawn in the arm's plane as the MJCF places it (x to the right, z up, hinges about
+y): an angle is positive from +z towards +x, θ1 and θM1 from the upward vertical, θ2 and θM2
relative to link 1 (as in the paper's Eqs. 1–3 and ``flexarm_mj.model.mjcf``). The pose is schematic and
the spring deflections θM − θ are exaggerated; the lengths are labelled, not to scale.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexarm_mj.model.fileio import save_figure  # noqa: E402
from flexarm_mj.names import STATE_NAMES  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
#: The schematic pose [rad]: link angles and the (exaggerated) rotor angles.
POSE = {"θ1": math.radians(38), "θ2": math.radians(52), "θM1": math.radians(50), "θM2": math.radians(66)}
L1, L2 = 1.0, 0.62          # drawing lengths


def _dir(angle: float) -> np.ndarray:
    """Unit vector at ``angle`` from +z towards +x (the package's sign convention)."""
    return np.array([math.sin(angle), math.cos(angle)])


def _arc(ax, centre, r, a0, a1, text, colour, text_r=1.18, lw=1.6):
    """An arrow along the arc from angle a0 to a1 (package convention) with a label."""
    ts = np.linspace(a0, a1, 40)
    pts = np.array([centre + r * _dir(t) for t in ts])
    ax.plot(pts[:-3, 0], pts[:-3, 1], color=colour, lw=lw)
    ax.annotate("", xy=pts[-1], xytext=pts[-4], arrowprops=dict(arrowstyle="-|>", color=colour, lw=lw))
    mid = centre + text_r * r * _dir(0.5 * (a0 + a1))
    ax.text(*mid, text, color=colour, fontsize=13, ha="center", va="center")


def _rotor(ax, centre, angle, label, colour, offset=(-0.28, -0.12)):
    """A motor rotor (disc) with a marker bar at ``angle`` (its θM), labelled at ``offset``."""
    ax.add_patch(plt.Circle(centre, 0.085, color="0.2", zorder=3))
    tip = centre + 0.17 * _dir(angle)
    ax.plot([centre[0], tip[0]], [centre[1], tip[1]], color=colour, lw=4, solid_capstyle="round", zorder=6)
    ax.text(*(centre + np.array(offset)), label, fontsize=10, color="0.25", ha="center")


def draw(path: Path) -> Path:
    th1, th2, tm1, tm2 = POSE["θ1"], POSE["θ2"], POSE["θM1"], POSE["θM2"]
    shoulder = np.array([0.0, 0.0])
    elbow = shoulder + L1 * _dir(th1)
    tip = elbow + L2 * _dir(th1 + th2)
    fig, ax = plt.subplots(figsize=(10.5, 6.6), layout="constrained")
    # the base and the upward vertical (θ = 0)
    ax.add_patch(plt.Rectangle((-0.12, -0.55), 0.24, 0.55, color="0.55"))
    ax.plot([0, 0], [0, 1.25], ls="--", color="0.5", lw=1)
    ax.text(0.02, 1.27, "+z (up): θ1 = θM1 = 0", fontsize=9, color="0.4")
    ext = elbow + 0.55 * _dir(th1)
    ax.plot([elbow[0], ext[0]], [elbow[1], ext[1]], ls="--", color="0.5", lw=1)
    ax.text(*(ext + np.array([0.02, 0.03])), "link 1 extended: θ2 = θM2 = 0", fontsize=9, color="0.4")
    # links and tip masses
    ax.plot(*np.array([shoulder, elbow]).T, color="#3370cc", lw=7, solid_capstyle="round", zorder=2)
    ax.plot(*np.array([elbow, tip]).T, color="#3370cc", lw=5, solid_capstyle="round", zorder=2)
    ax.add_patch(plt.Circle(elbow, 0.05, color="#cc2222", zorder=5))
    ax.add_patch(plt.Circle(tip, 0.07, color="#cc2222", zorder=5))
    ax.text(*(elbow + np.array([0.06, -0.2])), "M1 at L1", fontsize=10)
    ax.text(*(tip + np.array([0.1, -0.02])), "M2 at L2 (the unbalanced\nlink of case 2, 3)", fontsize=10)
    # rotors with their marker bars, and the springs ks, bs between rotor and link
    _rotor(ax, shoulder, tm1, "motor 1\n(on the base)", "#e0a000")
    _rotor(ax, elbow, th1 + tm2, "motor 2\n(on link 1)", "#e0a000", offset=(-0.36, 0.08))
    # angles
    _arc(ax, shoulder, 0.42, 0.0, th1, "θ1", "#3370cc")
    _arc(ax, shoulder, 0.62, 0.0, tm1, "θM1", "#b07800")
    _arc(ax, elbow, 0.30, th1, th1 + th2, "θ2", "#3370cc")
    _arc(ax, elbow, 0.46, th1, th1 + tm2, "θM2", "#b07800")
    ax.text(0.55, -0.42, "positive angles turn from +z towards +x (clockwise as drawn; the hinge axis is +y,\n"
            "into the page); θ2 and θM2 are measured from link 1. Each motor drives its link through a\n"
            "spring ks and damper bs: the link lags its rotor by the deflection θM − θ (exaggerated here).",
            fontsize=9.5, color="0.15", va="top")
    ax.set_title("The flexible-joint arm: angles, signs and the state vector\n"
                 f"x = [{', '.join(STATE_NAMES)}] = x1 … x8  [rad, rad/s]\n"
                 "errors e = x̃ − x: e1, e3 link errors; e5, e7 motor-side errors, with e5 − e1 = θ1 − θM1 "
                 "(the spring deflection)", fontsize=11)
    ax.set_aspect("equal")
    ax.set_xlim(-0.75, 2.3)
    ax.set_ylim(-0.75, 1.55)
    ax.axis("off")
    return save_figure(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img" / "arm_sketch.png"), help="PNG to write")
    args = ap.parse_args(argv)
    print(f"wrote {draw(Path(args.out))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
