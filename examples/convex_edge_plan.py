"""Check the transition from the top of a ledge onto its face (controllers/convex_plan.py)
and print what it measures: controllers.corner_plan.check_plan over every sample of
every step, then the plan played in time by controllers.corner_transition at the control
rate (every 10 ms): its duration, the fastest joint target and the largest excursion
beyond a range.

Options: --reverse (the face back onto the top), --window (for the start's, the middle's
and the end's foothold pairs, the pitches at which some body position on a 20 mm grid
holds all four cups)."""

from __future__ import annotations

import argparse
import math

import numpy as np

from controllers.convex_plan import face_foothold, outside_edge_plan, top_foothold
from controllers.corner_plan import check_plan, joint_excess, reversed_plan
from controllers.corner_transition import CornerTransition
from controllers.geometry import RobotGeometry
from controllers.reach import CornerPose, leg_hold


def replay(plan, geom: RobotGeometry, dt: float = 0.01):
    """(duration [s], fastest joint [rad/s], largest range excess [rad]) of ``plan``'s
    joint targets played at ``dt`` [s] (the paths are those check_plan checked)."""
    tr = CornerTransition(geom, plan=plan)
    q = np.array([tr.targets(float(t))[0] for t in np.arange(0.0, tr.duration + dt / 2, dt)])
    speed = float(np.abs(np.diff(q, axis=0)).max() / dt)
    return tr.duration, speed, float(np.abs(joint_excess(q, geom)).max())


def window(geom: RobotGeometry, top: float, side: float) -> list[int]:
    """Pitches [deg, every 5] at which a body position on a 20 mm grid holds legs 1, 2 on
    the face ``side`` [m] below and legs 4, 5 on the top ``top`` [m] behind the edge."""
    az = math.pi / 6 + math.pi
    x, z = np.meshgrid(np.arange(-0.5, 0.45, 0.02), np.arange(-0.5, 0.5, 0.02))
    out = []
    for deg in range(0, 91, 5):
        pose = CornerPose(x, z, np.full(x.shape, math.radians(deg)), az, "outside")
        ok = np.ones(x.shape, bool)
        for j in (1, 2):
            ok &= leg_hold(j, "wall", face_foothold(j, side, az, geom).point, pose, geom).ok
        for j in (4, 5):
            ok &= leg_hold(j, "floor", top_foothold(j, top, az, geom).point, pose, geom).ok
        if ok.any():
            out.append(deg)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reverse", action="store_true", help="the face back onto the top")
    parser.add_argument("--window", action="store_true", help="the foothold pairs' pitches")
    args = parser.parse_args()
    geom = RobotGeometry.from_params()
    plan = outside_edge_plan(geom)
    if args.reverse:
        plan = reversed_plan(plan)
    r = check_plan(plan, geom)
    print(f"steps {len(plan.steps)}, samples {r.samples}: ok {r.ok}, fewest cups {r.min_cups}")
    print(f"  smallest clearance beyond the 5 mm margin {r.min_clearance * 1000:.1f} mm")
    print(f"  largest excursion beyond a joint range {r.max_range_excess:.3g} rad")
    for f in r.failures:
        print("  failed:", f)
    duration, speed, excess = replay(plan, geom)
    print(f"played every 10 ms: {duration:.1f} s, fastest joint target {speed:.2f} rad/s,")
    print(f"  largest excursion beyond a joint range {excess:.3g} rad")
    if args.window:
        for top, side in ((0.55, 0.15), (0.35, 0.35), (0.15, 0.55)):
            print(f"top {top} m, face {side} m: pitches {window(geom, top, side)} deg")


if __name__ == "__main__":
    main()
