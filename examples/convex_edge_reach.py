"""Print where leg 1 holds a flat cup on the face below an outside edge
(controllers/convex_reach.py): for each pitch, how many body poses (distance from the
edge, centre height over the top) and depths on a 20 mm grid hold, the range of body
heights among them, and the pose with the largest clearance."""

from __future__ import annotations

import math

import numpy as np

from controllers.convex_reach import side_hold
from controllers.geometry import RobotGeometry


def main() -> None:
    geom = RobotGeometry.from_params()
    print("pitch [deg] | holds | body height range [m] | best (gap, distance, height, depth) [m]")
    for deg in (0, 30, 45, 60, 90):
        found = []
        for d in np.arange(-0.3, 0.61, 0.02):
            for h in np.arange(0.0, 0.62, 0.02):
                for s in np.arange(0.04, 0.41, 0.02):
                    r = side_hold(float(d), float(h), math.radians(deg), float(s), geom)
                    if r.ok:
                        found.append((round(r.gap, 3), round(d, 2), round(h, 2), round(s, 2)))
        heights = [f[2] for f in found]
        span = f"{min(heights):.2f}-{max(heights):.2f}" if found else "-"
        best = max(found) if found else None
        print(f"{deg:>11} | {len(found):>5} | {span:>21} | {best}")


if __name__ == "__main__":
    main()
