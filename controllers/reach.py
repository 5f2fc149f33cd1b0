"""Reach of WelCH's legs at an inside corner: which legs can hold a flat cup where.

The corner frame: ``x`` horizontal from the wall into the room (the distance from the
wall), ``y`` along the edge, ``z`` up. The floor is the plane ``z = 0`` (normal ``+z``),
the wall the plane ``x = 0`` (normal ``+x``); they meet in the edge, the ``y`` axis.

A body pose near the corner (:class:`CornerPose`) is the body centre's ``distance`` from
the wall and ``height`` above the floor, its ``pitch`` about the edge axis (0: lying on
the floor, body normal up; pi/2: on the wall, body normal away from it) and
``wall_azimuth``, the direction of the wall in the body frame (0: leg 1 points at the
wall; pi/6: the wall lies between legs 1 and 2). The body axes are
:func:`body_axes`: with ``h = (-cos pitch, 0, sin pitch)`` (towards the wall, tilting up)
and ``n = (sin pitch, 0, cos pitch)`` (the body normal),
``x_b = cos(a) h - sin(a) l``, ``y_b = sin(a) h + cos(a) l``, ``z_b = n``,
``l = n x h = (0, -1, 0)``, ``a = wall_azimuth``.

A cup is *flat* on a plane when its face normal is the plane's normal. The cup axis
turns only in the leg plane (:mod:`controllers.cup_ik`), so a leg can hold a flat cup on
the floor or the wall of a pitched body (0 < pitch < pi/2) only when its leg plane
contains that plane's normal: when joint 1 turns the leg parallel to the corner's
``xz`` plane, ``q1 = -(alpha_j - wall_azimuth)`` modulo pi inside joint 1's range (the
leg's *aligned* yaw, :func:`aligned_yaw`). Its foothold then lies on the line where the
leg plane meets the surface, at the hip's ``y``, which does not change as the body
pitches about the edge or moves in the ``xz`` plane; the foothold is given by ``s``, its
distance from the edge along the surface (floor: ``x``; wall: ``z``).

:func:`leg_hold` checks one leg holding one foothold: reached, flat (tilt 0), every
joint within Table 1's range, and no link, no cup rim and no part of the body shell
within ``margin`` of either plane (capsules and the body's cylinder of
:class:`CornerClearance`, the sizes of the MJCF model). A cup face whose rim comes within
``margin`` of the *other* plane is refused: that is how a cup near the edge is kept to
the plane it is meant for (its suction acts only on the plane its face lies on).

The same frame and poses serve an *outside* (convex) edge, a ledge's top and the face
below it (``CornerPose.edge = "outside"``): the top is the plane ``z = 0`` for ``x <= 0``
(the "floor", normal ``+z``), the face the plane ``x = 0`` for ``z <= 0`` (the "wall",
normal ``+x``), the solid the quarter ``x < 0, z < 0``. ``distance`` is then the body
centre's ``x`` (negative over the top), and the pitch turns the body normal from ``+z``
to ``+x`` as at the inside corner: nose down over the edge. The edge lies at ``+x``,
so ``wall_azimuth`` is the edge's direction in the body frame plus pi. Clearances are
measured to the quarter (:func:`quarter_distance`); the solid depends on ``x, z`` only,
so every part is measured in its projection on the ``xz`` plane: link capsules sampled
every 2 mm, the body shell as the rectangle ``R`` either side of its centre along the
body's heading and its half thickness along its normal, a held cup's face wholly on its
own face of the ledge (``margin`` from the edge), a cup in the air by its rim.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.cup_ik import cup_axis_in_body, cup_ik, leg_points_in_body
from controllers.exceptions import WelchError
from controllers.frames import wrap_angle
from controllers.geometry import N_LEGS, RobotGeometry

SURFACES = ("floor", "wall")
EDGES = ("inside", "outside")
#: Outward unit normal of each plane in the corner frame (pointing towards the robot).
SURFACE_NORMALS = {"floor": np.array([0.0, 0.0, 1.0]), "wall": np.array([1.0, 0.0, 0.0])}
#: In-plane coordinate of a foothold, away from the edge (floor: x; wall: z).
_ALONG = {"floor": np.array([1.0, 0.0, 0.0]), "wall": np.array([0.0, 0.0, 1.0])}


class ReachError(WelchError):
    """A reach query names an unknown surface or a leg outside 1..6."""


@dataclasses.dataclass(frozen=True)
class CornerClearance:
    """Collision sizes of the robot for the corner checks (those of the MJCF model:
    ``welch_sim.model.mjcf.link_capsule``, ``[cup] radius``, ``[geometry]
    body_thickness``; ``tests/welch_sim/test_corner_reach_model.py`` compares them)."""

    link_radius: float = 0.02  # [m] capsule radius of links 1-3
    shank_radius: float = 0.012  # [m] capsule radius of link 4
    shank_length: float = 0.118  # [m] link 4's capsule, from the ankle towards the cup
    cup_radius: float = 0.035  # [m] contact-face radius of the cup
    body_half_thickness: float = 0.03  # [m] half the body shell's height
    margin: float = 0.005  # [m] kept free between any part and a plane it does not hold


@dataclasses.dataclass(frozen=True)
class CornerPose:
    """Body pose near the inside corner (module docstring); arrays broadcast."""

    distance: float | np.ndarray  # [m] body centre to the wall plane
    height: float | np.ndarray  # [m] body centre above the floor
    pitch: float | np.ndarray  # [rad] 0 on the floor, pi/2 on the wall
    wall_azimuth: float = math.pi / 6  # [rad] direction of the wall in the body frame
    edge: str = "inside"  # "inside" (a concave corner) or "outside" (a ledge's edge)

    def __post_init__(self):
        if self.edge not in EDGES:
            raise ReachError(
                f"controllers/reach.py: edge must be inside or outside, got {self.edge!r}"
            )

    @property
    def centre(self) -> np.ndarray:
        """Body centre in the corner frame, shape ``(..., 3)`` [m]."""
        d, h = np.broadcast_arrays(np.asarray(self.distance, float), np.asarray(self.height, float))
        return np.stack([d, np.zeros_like(d), h], axis=-1)

    @property
    def axes(self) -> np.ndarray:
        """Body axes (columns x_b, y_b, z_b) in the corner frame, ``(..., 3, 3)``."""
        return body_axes(self.pitch, self.wall_azimuth)


def body_axes(pitch, wall_azimuth: float) -> np.ndarray:
    """Rotation body -> corner frame (columns are the body axes), ``(..., 3, 3)``."""
    p = np.asarray(pitch, dtype=float)
    c, s = np.cos(p), np.sin(p)
    zero = np.zeros_like(p)
    h = np.stack([-c, zero, s], -1)
    n = np.stack([s, zero, c], -1)
    lat = np.stack([zero, zero - 1.0, zero], -1)
    ca, sa = math.cos(wall_azimuth), math.sin(wall_azimuth)
    xb = ca * h - sa * lat
    yb = sa * h + ca * lat
    return np.stack([xb, yb, n], axis=-1)


def _check_leg(leg: int) -> int:
    if not (isinstance(leg, int) and 1 <= leg <= N_LEGS):
        raise ReachError(f"controllers/reach.py: leg must be 1..{N_LEGS}, got {leg!r}")
    return leg - 1


def _check_surface(surface: str) -> str:
    if surface not in SURFACES:
        raise ReachError(f"controllers/reach.py: surface must be floor or wall, got {surface!r}")
    return surface


def aligned_yaw(leg: int, wall_azimuth: float, geom: RobotGeometry, tol: float = 1e-9):
    """Joint-1 angle [rad] that turns leg ``leg`` (1..6) parallel to the corner's xz plane
    (towards or away from the wall) inside joint 1's range, or None if neither does.

    The leg plane then contains both planes' normals at every pitch. ``tol`` [rad]
    absorbs rounding when the angle falls on a limit."""
    j = _check_leg(leg)
    lo, hi = geom.joint_lower[0], geom.joint_upper[0]
    best = None
    for target in (wall_azimuth, wall_azimuth + math.pi):
        q1 = float(wrap_angle(target - geom.alpha[j]))
        if lo - tol <= q1 <= hi + tol and (best is None or abs(q1) < abs(best)):
            best = min(max(q1, lo), hi)
    return best


def hip_lateral(leg: int, wall_azimuth: float, geom: RobotGeometry) -> float:
    """The hip's (joint-1 axis) corner-frame ``y`` [m]; the same at every pitch."""
    j = _check_leg(leg)
    axes = body_axes(0.0, wall_azimuth)
    return float(axes[1] @ geom.hip_in_body[j])


def foothold(surface: str, s, y: float) -> np.ndarray:
    """Corner-frame point (..., 3) on ``surface`` at distance ``s`` [m] from the edge and
    ``y`` [m] along it."""
    _check_surface(surface)
    s = np.asarray(s, dtype=float)
    return s[..., None] * _ALONG[surface] + np.array([0.0, y, 0.0])


@dataclasses.dataclass(frozen=True)
class Hold:
    """Result of :func:`leg_hold` (shapes: the broadcast shape of the inputs)."""

    ok: np.ndarray  # bool: reached, flat, in range, clear of both planes
    q: np.ndarray  # (..., 4) [rad] joint angles
    reached: np.ndarray  # bool: the ankle is within the leg's reach
    flat: np.ndarray  # bool: cup face parallel to the plane (tilt within tolerance)
    in_range: np.ndarray  # bool: every joint within Table 1's range
    clear: np.ndarray  # bool: links, cup rim and body shell clear of the planes
    clearance: np.ndarray  # [m] smallest gap between any part and a plane (less margin: ok >= 0)


def quarter_distance(x, z) -> np.ndarray:
    """Signed distance [m] of points (x, z) from the solid quarter x < 0, z < 0 of an
    outside edge (positive outside, negative inside)."""
    x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
    inside = (x < 0) & (z < 0)
    outside = np.hypot(np.maximum(x, 0.0), np.maximum(z, 0.0))
    return np.where(inside, -np.minimum(-x, -z), outside)


def segment_gap(a, b, radius, step=0.002):
    """Smallest gap [m] of the capsule a-b (points (..., 2) in the xz plane) of
    ``radius`` to the solid quarter, the segment sampled every ``step`` [m] or finer."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    length = float(np.max(np.linalg.norm(b - a, axis=-1))) if a.size else 0.0
    n = max(2, int(math.ceil(length / step)) + 1)
    lam = np.linspace(0.0, 1.0, n)
    pts = a[..., None, :] + lam[:, None] * (b - a)[..., None, :]
    return quarter_distance(pts[..., 0], pts[..., 1]).min(axis=-1) - radius


def _outside_part_gap(world, shank_w, axis_w, clearance: CornerClearance, held):
    """:func:`part_clearance` at an outside edge: joint points ``world`` (..., 5, 3)."""
    xz = world[..., [0, 2]]
    gaps = [segment_gap(xz[..., k, :], xz[..., k + 1, :], clearance.link_radius) for k in range(3)]
    gaps.append(segment_gap(xz[..., 3, :], shank_w[..., [0, 2]], clearance.shank_radius))
    face = world[..., 4, :]
    r = clearance.cup_radius
    if held == "floor":  # the face on the top: wholly behind the edge
        gaps.append(-face[..., 0] - r * np.sqrt(np.maximum(1.0 - axis_w[..., 0] ** 2, 0.0)))
    elif held == "wall":  # the face on the side: wholly below the edge
        gaps.append(-face[..., 2] - r * np.sqrt(np.maximum(1.0 - axis_w[..., 2] ** 2, 0.0)))
    else:  # in the air: the centre and the rim of the face, 24 points
        e1 = np.cross(axis_w, np.array([0.0, 1.0, 0.0]))
        small = np.linalg.norm(e1, axis=-1, keepdims=True) < 1e-6
        e1 = np.where(small, np.cross(axis_w, np.array([1.0, 0.0, 0.0])), e1)
        e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
        e2 = np.cross(axis_w, e1)
        t = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
        rim = face[..., None, :] + r * (
            np.cos(t)[:, None] * e1[..., None, :] + np.sin(t)[:, None] * e2[..., None, :]
        )
        d = np.minimum(
            quarter_distance(rim[..., 0], rim[..., 2]).min(axis=-1),
            quarter_distance(face[..., 0], face[..., 2]),
        )
        gaps.append(d)
    return np.min(np.stack(np.broadcast_arrays(*gaps), -1), axis=-1) - clearance.margin


def part_clearance(
    q, leg: int, pose: CornerPose, geom: RobotGeometry, clearance: CornerClearance, held=None
) -> np.ndarray:
    """Smallest gap [m] between leg ``leg``'s links and cup and the two planes, less the
    capsules' radii (the cup's face may lie on ``held``, the surface it holds).

    ``q`` (..., 4); pose arrays broadcast with ``q[..., 0]``. At an outside edge the
    gaps are to the solid quarter (module docstring)."""
    j = _check_leg(leg)
    pts = leg_points_in_body(q, j, geom)  # (..., 5, 3)
    axis = cup_axis_in_body(q, j, geom)  # (..., 3)
    shank_end = pts[..., 3, :] + clearance.shank_length * axis
    rot = pose.axes
    centre = pose.centre
    world = centre[..., None, :] + np.einsum("...ij,...kj->...ki", rot, pts)
    shank_w = centre + np.einsum("...ij,...j->...i", rot, shank_end)
    axis_w = np.einsum("...ij,...j->...i", rot, axis)
    if pose.edge == "outside":
        return _outside_part_gap(world, shank_w, axis_w, clearance, held)
    gaps = []
    for surface in SURFACES:
        m = SURFACE_NORMALS[surface]
        dist = world @ m  # (..., 5)
        links = np.min(dist[..., :4], axis=-1) - clearance.link_radius
        shank = np.minimum(dist[..., 3], shank_w @ m) - clearance.shank_radius
        gaps += [links, shank]
        if surface != held:
            rim = clearance.cup_radius * np.sqrt(np.maximum(1.0 - (axis_w @ m) ** 2, 0.0))
            gaps.append(dist[..., 4] - rim)
    return np.min(np.stack(np.broadcast_arrays(*gaps), -1), axis=-1) - clearance.margin


def body_clearance(pose: CornerPose, geom: RobotGeometry, clearance: CornerClearance):
    """Smallest gap [m] between the body shell (a cylinder of radius R) and the two
    planes (at an outside edge: the solid quarter), less ``margin``."""
    rot = pose.axes
    centre = pose.centre
    if pose.edge == "outside":
        xz = centre[..., [0, 2]]
        head = rot[..., [0, 2], :] @ np.array(
            [math.cos(pose.wall_azimuth), math.sin(pose.wall_azimuth), 0.0]
        )
        norm = rot[..., [0, 2], 2]
        corners = [
            xz + a * geom.body_radius * head + b * clearance.body_half_thickness * norm
            for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))
        ]
        sides = [segment_gap(corners[k - 1], corners[k], 0.0) for k in range(4)]
        return np.minimum.reduce(np.broadcast_arrays(*sides)) - clearance.margin
    gaps = []
    for surface in SURFACES:
        m = SURFACE_NORMALS[surface]
        mb = np.einsum("...ji,j->...i", rot, m)  # the normal in body coordinates
        reach = geom.body_radius * np.hypot(mb[..., 0], mb[..., 1]) + (
            clearance.body_half_thickness * np.abs(mb[..., 2])
        )
        gaps.append(centre @ m - reach)
    return np.minimum(*gaps) - clearance.margin


def leg_hold(
    leg: int,
    surface: str,
    foot_world,
    pose: CornerPose,
    geom: RobotGeometry,
    clearance: CornerClearance | None = None,
    tilt_tolerance: float = 1e-6,
) -> Hold:
    """Can leg ``leg`` (1..6) hold a flat cup on ``surface`` at ``foot_world`` (corner
    frame, (..., 3)) from body pose ``pose``? Everything broadcasts."""
    j = _check_leg(leg)
    _check_surface(surface)
    clearance = CornerClearance() if clearance is None else clearance
    rot = pose.axes
    centre = pose.centre
    foot_w = np.asarray(foot_world, dtype=float)
    foot_b = np.einsum("...ji,...j->...i", rot, foot_w - centre)
    normal_b = np.einsum("...ji,j->...i", rot, SURFACE_NORMALS[surface])
    normal_b = np.broadcast_to(normal_b, foot_b.shape)
    ik = cup_ik(foot_b, normal_b, j, geom)
    reached = ik.reach_excess == 0.0
    flat = ik.tilt <= tilt_tolerance
    in_range = (np.abs(ik.range_excess) <= 1e-9).all(axis=-1)
    gap = np.minimum(
        part_clearance(ik.q, leg, pose, geom, clearance, held=surface),
        body_clearance(pose, geom, clearance),
    )
    clear = gap >= 0.0
    return Hold(
        ok=reached & flat & in_range & clear,
        q=ik.q,
        reached=reached,
        flat=flat,
        in_range=in_range,
        clear=clear,
        clearance=gap,
    )


@dataclasses.dataclass(frozen=True)
class LegReach:
    """Footholds one leg can hold flat on one plane from one pose (:func:`leg_reach`)."""

    leg: int  # 1..6
    surface: str
    s_range: tuple[float, float] | None  # [m] nearest and farthest foothold from the edge
    line: str  # "aligned" (joint 1 at aligned_yaw), "radial" (q1 = 0), or "" (none flat)


def leg_reach(
    leg: int,
    surface: str,
    pose: CornerPose,
    geom: RobotGeometry,
    clearance: CornerClearance | None = None,
    s_grid=None,
) -> LegReach:
    """Which footholds of ``surface`` leg ``leg`` can hold flat from the scalar ``pose``.

    An aligned leg (:func:`aligned_yaw`) is tried along its line at the hip's ``y``; any
    leg, when ``surface`` is the body's own support (its normal along the body normal),
    along its radial line (joint 1 at 0, radii from R to R + L1 + L2 + L3 every 5 mm).
    ``s_grid`` [m]: the aligned line's distances from the edge tried (default 0 to 1 m
    every 5 mm). The range is the nearest and farthest held foothold from the edge."""
    _check_leg(leg)
    _check_surface(surface)
    s = np.arange(0.0, 1.0 + 1e-9, 0.005) if s_grid is None else np.asarray(s_grid, float)
    lines = []
    if aligned_yaw(leg, pose.wall_azimuth, geom) is not None:
        lines.append(("aligned", foothold(surface, s, hip_lateral(leg, pose.wall_azimuth, geom))))
    normal_b = pose.axes.T @ SURFACE_NORMALS[surface]
    if abs(normal_b[2]) > 1.0 - 1e-9:
        a = geom.alpha[leg - 1]
        radial = pose.axes @ np.array([math.cos(a), math.sin(a), 0.0])
        depth = float(pose.centre @ SURFACE_NORMALS[surface])
        origin = pose.centre - depth * SURFACE_NORMALS[surface]  # below the body centre
        reach = geom.body_radius + geom.l1 + geom.l2 + geom.l3
        r = np.arange(geom.body_radius, reach + 1e-9, 0.005)
        lines.append(("radial", origin + r[:, None] * radial))
    for name, feet in lines:
        ok = leg_hold(leg, surface, feet, pose, geom, clearance).ok
        if ok.any():
            held = feet[ok] @ _ALONG[surface]
            return LegReach(leg, surface, (float(held.min()), float(held.max())), name)
    return LegReach(leg, surface, None, "")
