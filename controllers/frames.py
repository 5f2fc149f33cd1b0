"""Planar frame maths: poses in the support plane, points in a pose's frame, angle wrapping.

A pose ``(x, y, theta)`` [m, m, rad] is a frame of the support plane: its origin at
(x, y), its x axis turned by theta from the plane's. Every module that moves poses or
points between frames uses these functions, so the project has one copy of this maths
(and one convention for wrapping angles).

Single poses, single angles and a few points take a scalar path (``math`` and Python
floats, few numpy calls: the controller's tick moves a handful of 3-vectors and the six
feet): it evaluates the same IEEE operations in the same order as the array path, so
both give the same bits.
"""

from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * np.pi
_F64 = np.dtype(np.float64)
_SMALL = 16  # [-] up to this many points take the scalar path of place and express


def wrap_angle(a):
    """Wrap angles to [-pi, pi): ``(a + pi) mod 2 pi - pi`` (floored modulo), any shape.

    A single number gives a numpy float64 (numpy's own scalar remainder), an array an
    array.
    """
    if type(a) is float or type(a) is np.float64:
        return (np.float64(a) + np.pi) % _TWO_PI - np.pi
    return (np.asarray(a, dtype=float) + np.pi) % _TWO_PI - np.pi


def compose(start_pose, local_pose):
    """Eq. 2: world pose of ``local_pose`` (given in the frame at ``start_pose``).

    Both ``[..., 3]`` = (x, y, theta), broadcastable; returns the world ``[..., 3]``
    (theta not wrapped).
    """
    s = np.asarray(start_pose, dtype=float)
    p = np.asarray(local_pose, dtype=float)
    if s.shape == (3,) and p.shape == (3,):  # one pose: scalar maths, same expressions
        (sx, sy, st), (px, py, pt) = s.tolist(), p.tolist()
        c, sn = math.cos(st), math.sin(st)
        return np.array([px * c - py * sn + sx, px * sn + py * c + sy, pt + st])
    c, sn = np.cos(s[..., 2]), np.sin(s[..., 2])
    x = p[..., 0] * c - p[..., 1] * sn + s[..., 0]
    y = p[..., 0] * sn + p[..., 1] * c + s[..., 1]
    return np.stack([x, y, p[..., 2] + s[..., 2]], axis=-1)


def relative_pose(start_pose, world_pose):
    """Inverse of :func:`compose`: ``world_pose`` expressed in the frame at ``start_pose``.

    Both ``[..., 3]``, broadcastable; returns ``[..., 3]`` (theta difference not wrapped).
    """
    s = np.asarray(start_pose, dtype=float)
    w = np.asarray(world_pose, dtype=float)
    if s.shape == (3,) and w.shape == (3,):  # one pose: scalar maths, same expressions
        return np.array(relative_pose3(s.tolist(), w.tolist()))
    c, sn = np.cos(s[..., 2]), np.sin(s[..., 2])
    dx, dy = w[..., 0] - s[..., 0], w[..., 1] - s[..., 1]
    return np.stack([c * dx + sn * dy, -sn * dx + c * dy, w[..., 2] - s[..., 2]], axis=-1)


def relative_pose3(start_pose, world_pose) -> tuple[float, float, float]:
    """:func:`relative_pose` of one pose, as a tuple: both poses sequences of three floats."""
    sx, sy, st = start_pose
    wx, wy, wt = world_pose
    c, sn = math.cos(st), math.sin(st)
    dx, dy = wx - sx, wy - sy
    return (c * dx + sn * dy, -sn * dx + c * dy, wt - st)


def place(pose, points):
    """Points ``points[..., 2]`` given in the frame at ``pose`` -> plane coordinates.

    ``pose`` is one pose (x, y, theta) (any sequence of three numbers); the result has
    the shape and type of ``points``.
    """
    if _few(points):
        return np.array(place_xy(pose, points.tolist()))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty_like(points)
    out[..., 0] = c * points[..., 0] - s * points[..., 1] + pose[0]
    out[..., 1] = s * points[..., 0] + c * points[..., 1] + pose[1]
    return out


def express(pose, points):
    """Plane points ``points[..., 2]`` -> coordinates in the frame at ``pose``.

    The inverse of :func:`place`; ``pose`` is one pose (x, y, theta).
    """
    if _few(points):
        return np.array(express_xy(pose, points.tolist()))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx = points[..., 0] - pose[0]
    dy = points[..., 1] - pose[1]
    out = np.empty_like(points)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    return out


def place_xy(pose, points) -> list[list[float]]:
    """:func:`place` of a few points given as ``[[x, y], ...]`` floats; a list the same."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x0, y0 = float(pose[0]), float(pose[1])
    return [[c * px - s * py + x0, s * px + c * py + y0] for px, py in points]


def express_xy(pose, points) -> list[list[float]]:
    """:func:`express` of a few points given as ``[[x, y], ...]`` floats; a list the same."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x0, y0 = float(pose[0]), float(pose[1])
    out = []
    for px, py in points:
        dx, dy = px - x0, py - y0
        out.append([c * dx + s * dy, -s * dx + c * dy])
    return out


def _few(points) -> bool:
    """Points take the scalar path: a float64 array of shape (n, 2) with 0 < n <= _SMALL."""
    return (
        type(points) is np.ndarray
        and points.dtype is _F64
        and points.ndim == 2
        and points.shape[1] == 2
        and 0 < len(points) <= _SMALL
    )
