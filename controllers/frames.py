"""Planar frame maths: poses in the support plane, points in a pose's frame, angle wrapping.

A pose ``(x, y, theta)`` [m, m, rad] is a frame of the support plane: its origin at
(x, y), its x axis turned by theta from the plane's. Every module that moves poses or
points between frames uses these functions, so the project has one copy of this maths
(and one convention for wrapping angles).

Single poses take a scalar path (``math``, no numpy calls); it evaluates the same
expressions in the same order as the array path.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """Wrap angles to [-pi, pi): ``(a + pi) mod 2 pi - pi`` (floored modulo), any shape."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def compose(start_pose, local_pose):
    """Eq. 2: world pose of ``local_pose`` (given in the frame at ``start_pose``).

    Both ``[..., 3]`` = (x, y, theta), broadcastable; returns the world ``[..., 3]``
    (theta not wrapped).
    """
    s = np.asarray(start_pose, dtype=float)
    p = np.asarray(local_pose, dtype=float)
    if s.shape == (3,) and p.shape == (3,):  # one pose: scalar maths, same expressions
        c, sn = math.cos(s[2]), math.sin(s[2])
        return np.array([p[0] * c - p[1] * sn + s[0], p[0] * sn + p[1] * c + s[1], p[2] + s[2]])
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
        c, sn = math.cos(s[2]), math.sin(s[2])
        dx, dy = w[0] - s[0], w[1] - s[1]
        return np.array([c * dx + sn * dy, -sn * dx + c * dy, w[2] - s[2]])
    c, sn = np.cos(s[..., 2]), np.sin(s[..., 2])
    dx, dy = w[..., 0] - s[..., 0], w[..., 1] - s[..., 1]
    return np.stack([c * dx + sn * dy, -sn * dx + c * dy, w[..., 2] - s[..., 2]], axis=-1)


def place(pose, points):
    """Points ``points[..., 2]`` given in the frame at ``pose`` -> plane coordinates.

    ``pose`` is one pose (x, y, theta) (any sequence of three numbers); the result has
    the shape and type of ``points``.
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = np.empty_like(points)
    out[..., 0] = c * points[..., 0] - s * points[..., 1] + pose[0]
    out[..., 1] = s * points[..., 0] + c * points[..., 1] + pose[1]
    return out


def express(pose, points):
    """Plane points ``points[..., 2]`` -> coordinates in the frame at ``pose``.

    The inverse of :func:`place`; ``pose`` is one pose (x, y, theta).
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx = points[..., 0] - pose[0]
    dy = points[..., 1] - pose[1]
    out = np.empty_like(points)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    return out
