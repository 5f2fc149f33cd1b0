"""Quasi-static loads of the legs: the servo torques that hold given cup wrenches.

The first part of a load model for the constraints of issue 14 (pure numpy): the leg's
joint frames in closed form (the conventions of :mod:`controllers.geometry`), the
gravity of its links and the wrench the surface puts on its cup give the torque each
servo must hold, ``tau_k = -a_k . sum over the loads distal to joint k of
((x - o_k) x F + M)``. The test compares it with MuJoCo's servo forces in a static
stance (``tests/controllers/test_statics.py``).

Frames: the body frame of :mod:`controllers.geometry`; leg j's hip at
``hip_in_body[j]``, joint 1 about +z, joints 2-4 about the leg frame's -y axis; link 1
and 2 along the leg's x, links 3 and 4 along -z at all joints 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.geometry import RobotGeometry

#: The five rigid parts of a leg, distal of joints 1, 2, 3, 4 and (fixed) 4.
PARTS = ("coxa", "femur", "tibia", "shank", "cup")


@dataclasses.dataclass(frozen=True)
class LegMasses:
    """Masses [kg] and centres of mass [m] (each in its part's frame) of one leg."""

    mass: tuple[float, float, float, float, float]
    com: tuple[tuple[float, float, float], ...]  # 5 points


def _float_or_complex(x) -> np.ndarray:
    """``x`` as a float array, or as a complex one if it is complex (the complex-step
    derivatives of :mod:`controllers.loads_model` pass through these functions)."""
    x = np.asarray(x)
    return x.astype(complex if np.iscomplexobj(x) else float, copy=False)


def cross(a, b) -> np.ndarray:
    """``a x b`` over the last axis (size 3) of broadcastable arrays; ``np.cross`` without
    its axis handling, which costs more than the product on these small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _rot_z(a) -> np.ndarray:
    """Rotations by ``a[...]`` about z, ``[..., 3, 3]``."""
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(np.shape(a) + (3, 3))


def _rot_minus_y(a) -> np.ndarray:
    """Rotations by ``a[...]`` about -y, ``[..., 3, 3]``."""
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([c, z, -s, z, o, z, s, z, c], axis=-1).reshape(np.shape(a) + (3, 3))


def all_leg_frames(geom: RobotGeometry, q: np.ndarray):
    """Frames of all six legs at joints ``q[..., 6, 4]`` in the body frame.

    Returns ``(origins [..., 6, 5, 3], rotations [..., 6, 5, 3, 3], axes [..., 6, 4, 3])``:
    the origins and orientations of coxa, femur, tibia, shank and cup (the cup's origin
    is the centre of its face, the foot of :meth:`RobotGeometry.foot_in_body`), and the
    joint axes. Real or complex ``q`` (complex-step derivatives).
    """
    q = _float_or_complex(q)
    r1 = _rot_z(geom.alpha + q[..., 0])
    r2 = r1 @ _rot_minus_y(q[..., 1])
    r3 = r2 @ _rot_minus_y(q[..., 2])
    r4 = r3 @ _rot_minus_y(q[..., 3])
    p1 = np.broadcast_to(geom.hip_in_body.astype(float), r1.shape[:-1])
    p2 = p1 + geom.l1 * r1[..., :, 0]
    p3 = p2 + geom.l2 * r2[..., :, 0]
    p4 = p3 - geom.l3 * r3[..., :, 2]
    p5 = p4 - geom.l4 * r4[..., :, 2]
    origins = np.stack([p1, p2, p3, p4, p5], axis=-2)
    rots = np.stack([r1, r2, r3, r4, r4], axis=-3)
    axes = np.stack([r1[..., :, 2], -r2[..., :, 1], -r3[..., :, 1], -r4[..., :, 1]], axis=-2)
    return origins, rots, axes


def leg_frames(geom: RobotGeometry, leg: int, q: np.ndarray):
    """Frames of leg ``leg`` (0..5) at joints ``q`` (4,) in the body frame.

    Returns ``(origins (5, 3), rotations (5, 3, 3), axes (4, 3))`` of
    :func:`all_leg_frames`.
    """
    qq = np.zeros((6, 4), dtype=_float_or_complex(q).dtype)
    qq[leg] = q
    origins, rots, axes = all_leg_frames(geom, qq)
    return origins[leg], rots[leg], axes[leg]


def part_centres(geom: RobotGeometry, masses: LegMasses, q: np.ndarray):
    """``(frames, centres [..., 6, 5, 3])``: :func:`all_leg_frames` at ``q[..., 6, 4]`` and
    the centres of mass of the legs' five parts in the body frame."""
    frames = all_leg_frames(geom, q)
    origins, rots, _ = frames
    com = np.asarray(masses.com, dtype=float)
    return frames, origins + np.einsum("...pij,pj->...pi", rots, com)


def servo_torques(
    geom: RobotGeometry,
    masses: LegMasses,
    q: np.ndarray,
    gravity: np.ndarray,
    cup_wrench: np.ndarray,
    centres=None,
) -> np.ndarray:
    """Static servo torques ``[..., 6, 4]`` [N m] that hold the legs.

    Args:
        q: ``[..., 6, 4]`` joint angles [rad].
        gravity: ``[..., 3]`` gravitational acceleration in the body frame [m/s^2].
        cup_wrench: ``[..., 6, 6]`` per leg the force [N] and moment [N m] (about the cup
            face's centre) that everything outside the leg but its body (the surface, the
            suction) puts on the cup, in the body frame.

    Real or complex inputs (complex-step derivatives). ``centres``: what
    :func:`part_centres` gives at ``q``, if the caller has it.
    """
    gravity = _float_or_complex(gravity)
    wrench = _float_or_complex(cup_wrench)
    if centres is None:
        centres = part_centres(geom, masses, _float_or_complex(q))
    (origins, _, axes), x = centres
    m = np.asarray(masses.mass, dtype=float)
    f = m[:, None] * gravity[..., None, None, :]  # [..., 1, 5, 3] gravity on each part
    # sum over the parts distal to joint k (k..4) of x_p x f_p and of f_p
    xf = cross(x, f)[..., ::-1, :].cumsum(axis=-2)[..., ::-1, :][..., :4, :]
    fs = np.broadcast_to(f, x.shape)[..., ::-1, :].cumsum(axis=-2)[..., ::-1, :][..., :4, :]
    o = origins[..., :4, :]  # joint k sits at the origin of part k
    foot = origins[..., 4:5, :]
    fc, mc = wrench[..., None, :3], wrench[..., None, 3:]
    moment = xf - cross(o, fs) + cross(foot - o, fc) + mc
    return -np.einsum("...i,...i->...", axes, moment)


def leg_segments(geom: RobotGeometry, q: np.ndarray, cup_height: float) -> np.ndarray:
    """Axis segments of each leg's five parts in the body frame, ``q[..., 6, 4]`` ->
    ``[..., 6, 5, 2, 3]`` (coxa, femur, tibia, shank, cup; start and end points [m]).

    Links 1-3 run joint to joint, the shank from joint 4 to the cup's top, the cup from
    its face to its top (``cup_height`` above the face).
    """
    q = _float_or_complex(q)
    a = geom.alpha + q[..., 0]
    ca, sa = np.cos(a), np.sin(a)
    p2, p3 = q[..., 1], q[..., 1] + q[..., 2]
    p4 = p3 + q[..., 3]
    hip = np.broadcast_to(geom.hip_in_body, q.shape[:-1] + (3,))

    def out(rho, z):  # a vector (rho along the leg's bearing, z) in the body frame
        return np.stack([rho * ca, rho * sa, z], axis=-1)

    j2 = hip + out(np.full_like(a, geom.l1), np.zeros_like(a))
    j3 = j2 + out(geom.l2 * np.cos(p2), geom.l2 * np.sin(p2))
    j4 = j3 + out(geom.l3 * np.sin(p3), -geom.l3 * np.cos(p3))
    down = out(np.sin(p4), -np.cos(p4))  # unit vector along link 4 (towards the cup)
    top = j4 + (geom.l4 - cup_height) * down
    face = j4 + geom.l4 * down
    starts = np.stack([hip, j2, j3, j4, face], axis=-2)
    ends = np.stack([j2, j3, j4, top, top], axis=-2)
    return np.stack([starts, ends], axis=-2)


def _dot(x, y):
    return x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]


def segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Smallest distance between segments p0-p1 and q0-q1 (arrays ``[..., 3]``) [m]."""
    return segment_closest(p0, p1, q0, q1)[0]


def segment_closest(p0, p1, q0, q1):
    """``(distance, s, t)``: the smallest distance between segments p0-p1 and q0-q1
    (arrays ``[..., 3]``) [m], reached at ``p0 + s (p1 - p0)`` and ``q0 + t (q1 - q0)``."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    den = a * e - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(den > 1e-12 * a * e, np.clip((b * f - c * e) / den, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        t_c = np.clip(t, 0.0, 1.0)
        s = np.where(t != t_c, np.clip((b * t_c - c) / a, 0.0, 1.0), s)
    diff = r + s[..., None] * d1 - t_c[..., None] * d2
    return np.sqrt(_dot(diff, diff)), s, t_c


def adjacent_leg_separation(
    geom: RobotGeometry, q: np.ndarray, radii, cup_height: float
) -> np.ndarray:
    """Clearance between each pair of adjacent legs (j, j+1) [m], ``q[..., 6, 4]`` ->
    ``[..., 6]`` (pair j: legs j and j+1 mod 6): the smallest distance between their parts'
    axis segments minus the parts' radii (``radii``: 5 values, coxa .. cup); negative
    where the parts overlap."""
    seg = leg_segments(geom, q, cup_height)  # (..., 6, 5, 2, 3)
    other = np.roll(seg, -1, axis=-4)
    a = seg[..., :, :, None, :, :]  # (..., 6, 5, 1, 2, 3)
    b = other[..., :, None, :, :, :]  # (..., 6, 1, 5, 2, 3)
    dist = segment_distance(a[..., 0, :], a[..., 1, :], b[..., 0, :], b[..., 1, :])
    r = np.asarray(radii, dtype=float)
    clearance = dist - r[:, None] - r[None, :]
    return clearance.min(axis=(-1, -2))
