"""Reach at an outside (convex) 90-degree edge: can WelCH put a flat cup on the face
below the edge of the plane it stands on (a table's top and its side)?

Frame of the edge (pure geometry, as :mod:`controllers.reach` for the inside corner): u
horizontal, from the top towards and beyond the edge (the edge at u = 0), w up; the top is
w = 0 for u <= 0, the side face u = 0 for w <= 0, the solid the quarter u < 0, w < 0. The
body's centre stands at (-``distance``, ``height``) and is pitched nose down by
``pitch`` about the edge's direction (0: flat on the top, pi/2: on the side). Joints 2-4
are parallel, so a flat cup on the side needs the side's normal (+u) in the leg's plane,
like the inside corner's: the leg pointing straight at the edge (leg 1 with the edge
ahead, ``q1 = 0``) or turned there by joint 1; with the leg plane normal to the edge the
question is one of the leg plane, answered here.

A leg *holds* a foothold on the side at ``depth`` [m] below the edge when
:func:`controllers.cup_ik.cup_ik` reaches it with the cup face flat on the side (normal
+u), every joint in Table 1's range, its cup face entirely on the side (``depth`` at
least the cup's radius plus the margin), and every link capsule, the shank and the body
shell (a disc of radius R, ``body_half_thickness`` thick) at least ``margin`` outside the
solid (:class:`controllers.reach.CornerClearance`'s sizes; each segment sampled every
2 mm).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.cup_ik import cup_axis_in_body, cup_ik, leg_points_in_body
from controllers.geometry import RobotGeometry
from controllers.reach import CornerClearance, segment_gap


@dataclasses.dataclass(frozen=True)
class SideHold:
    """What :func:`side_hold` found for one body pose and depth."""

    ok: bool
    reached: bool
    in_range: bool
    clear: bool  # links, shank and body shell outside the solid by the margin
    q: np.ndarray  # (4,) [rad]
    gap: float  # [m] smallest gap to the solid beyond the margin


def side_hold(
    distance: float,
    height: float,
    pitch: float,
    depth: float,
    geom: RobotGeometry,
    clearance: CornerClearance | None = None,
) -> SideHold:
    """Whether leg 1, pointing at the edge, holds the side ``depth`` [m] below the edge
    from the body pose (``distance``, ``height``, ``pitch``) (module docstring)."""
    c = CornerClearance() if clearance is None else clearance
    cp, sp = math.cos(pitch), math.sin(pitch)
    bx = np.array([cp, -sp])  # body x (towards the edge) in (u, w)
    bz = np.array([sp, cp])  # body normal
    centre = np.array([-distance, height])
    rel = np.array([0.0, -depth]) - centre
    foot_b = np.array([rel @ bx, 0.0, rel @ bz])
    normal_b = np.array([bx[0], 0.0, bz[0]])  # +u in body coordinates
    r = cup_ik(foot_b, normal_b, 0, geom)
    q = r.q
    reached = bool(r.reach_excess == 0.0 and r.tilt < 1e-9)
    in_range = bool((np.abs(r.range_excess) <= 1e-9).all())
    pts_b = leg_points_in_body(q, 0, geom)  # (5, 3)
    axis_b = cup_axis_in_body(q, 0, geom)
    shank_b = pts_b[3] + c.shank_length * axis_b

    def world(p):
        return centre + p[..., 0:1] * bx + p[..., 2:3] * bz

    pts, shank = world(pts_b), world(shank_b)
    gaps = [segment_gap(pts[k], pts[k + 1], c.link_radius) for k in range(3)] + [
        segment_gap(pts[3], shank, c.shank_radius)
    ]
    # The body shell in the leg's plane: the disc's section, R either side of the centre
    # along body x, the half thickness along its normal.
    for s in (-1.0, 1.0):
        rim = centre + s * geom.body_radius * bx
        gaps.append(
            segment_gap(rim - c.body_half_thickness * bz, rim + c.body_half_thickness * bz, 0.0)
        )
    gaps.append(depth - c.cup_radius)  # the face wholly on the side, below the edge
    gap = float(min(gaps)) - c.margin
    clear = gap >= 0.0
    return SideHold(reached and in_range and clear, reached, in_range, clear, q, gap)
