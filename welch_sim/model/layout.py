"""Kinematic tree of WelCH derived from the parameter source (shared by MJCF and URDF).

The tree follows the conventions of :mod:`controllers.geometry`:

``base`` (free) -> per leg j: ``leg{j}_coxa`` (joint ``leg{j}_q1`` about +z at the hip,
rotated to azimuth alpha_j) -> ``leg{j}_femur`` (``q2`` about -y, at x = L1) ->
``leg{j}_tibia`` (``q3`` about -y, at x = L2) -> ``leg{j}_shank`` (``q4`` about -y, at
z = -L3) -> ``leg{j}_cup`` (fixed, at z = -L4; its origin is the centre of the cup's
contact face, where the site ``leg{j}_foot`` sits).

Inertias are closed-form solids (boxes for the link beams, cylinders for the shell and the
cup) with the masses of ``[mass]``; the exact shapes only serve the look.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.geometry import N_LEGS
from welch_sim.model import meshes
from welch_sim.model.params import ModelParams

#: Joint axis of joints 2..4 in their body frame (positive angle raises / swings outward).
PITCH_AXIS = (0.0, -1.0, 0.0)
YAW_AXIS = (0.0, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Inertial:
    mass: float  # [kg]
    com: tuple[float, float, float]  # [m] in the body frame
    diag: tuple[float, float, float]  # [kg m^2] principal moments, axes = body axes


@dataclasses.dataclass(frozen=True)
class Joint:
    name: str
    axis: tuple[float, float, float]
    range: tuple[float, float]  # [rad]
    k: int  # 1..4


@dataclasses.dataclass(frozen=True)
class Link:
    """One rigid body of the tree."""

    name: str
    parent: str | None
    pos: tuple[float, float, float]  # [m] in the parent frame
    yaw: float  # [rad] rotation about the parent's z axis
    joint: Joint | None
    inertial: Inertial
    mesh: str  # mesh stem (see meshes.build_meshes)
    role: str  # base, coxa, femur, tibia, shank, cup
    leg: int  # 1..6, 0 for the base


def _box_inertia(m: float, a: float, b: float, c: float) -> tuple[float, float, float]:
    """Solid box with edges a (x), b (y), c (z)."""
    return (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0)


def _cylinder_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    """Solid cylinder about its z axis."""
    t = m * (3.0 * r * r + h * h) / 12.0
    return (t, t, m * r * r / 2.0)


def frustum_com_height(r_bottom: float, r_top: float, h: float) -> float:
    """Height of the centroid of a solid frustum above its bottom face [m]."""
    a, b = r_bottom, r_top
    return h * (a * a + 2 * a * b + 3 * b * b) / (4.0 * (a * a + a * b + b * b))


def build_tree(params: ModelParams) -> list[Link]:
    """The bodies of the robot, parents before children, legs in order 1..6."""
    g, m, c = params.geometry, params.mass, params.cup
    ranges = params.joints.ranges
    bw, bd = meshes._BEAM_WIDTH, meshes._BEAM_DEPTH
    links = [
        Link(
            name="base",
            parent=None,
            pos=(0.0, 0.0, 0.0),
            yaw=0.0,
            joint=None,
            inertial=Inertial(
                m.body, (0.0, 0.0, 0.0), _cylinder_inertia(m.body, g.body_radius, g.body_thickness)
            ),
            mesh="base",
            role="base",
            leg=0,
        )
    ]
    cup_r = 0.5 * (c.radius + c.top_radius)
    for j in range(1, N_LEGS + 1):
        alpha = g.leg1_azimuth + (j - 1) * math.pi / 3.0
        p = f"leg{j}_"

        def joint(k: int, axis: tuple[float, float, float], _p: str = p) -> Joint:
            return Joint(f"{_p}q{k}", axis, ranges[k - 1], k)

        links += [
            Link(
                p + "coxa",
                "base",
                (g.body_radius * math.cos(alpha), g.body_radius * math.sin(alpha), 0.0),
                alpha,
                joint(1, YAW_AXIS),
                Inertial(m.coxa, (g.l1 / 2, 0.0, 0.0), _box_inertia(m.coxa, g.l1, bw, bd)),
                "coxa",
                "coxa",
                j,
            ),
            Link(
                p + "femur",
                p + "coxa",
                (g.l1, 0.0, 0.0),
                0.0,
                joint(2, PITCH_AXIS),
                Inertial(m.femur, (g.l2 / 2, 0.0, 0.0), _box_inertia(m.femur, g.l2, bw, bd)),
                "femur",
                "femur",
                j,
            ),
            Link(
                p + "tibia",
                p + "femur",
                (g.l2, 0.0, 0.0),
                0.0,
                joint(3, PITCH_AXIS),
                Inertial(m.tibia, (0.0, 0.0, -g.l3 / 2), _box_inertia(m.tibia, bd, bw, g.l3)),
                "tibia",
                "tibia",
                j,
            ),
            Link(
                p + "shank",
                p + "tibia",
                (0.0, 0.0, -g.l3),
                0.0,
                joint(4, PITCH_AXIS),
                Inertial(
                    m.shank,
                    (0.0, 0.0, -(g.l4 - c.height) / 2),
                    _box_inertia(m.shank, 0.6 * bd, 0.6 * bw, g.l4 - c.height),
                ),
                "shank",
                "shank",
                j,
            ),
            Link(
                p + "cup",
                p + "shank",
                (0.0, 0.0, -g.l4),
                0.0,
                None,
                Inertial(
                    m.cup,
                    (0.0, 0.0, frustum_com_height(c.radius, c.top_radius, c.height)),
                    _cylinder_inertia(m.cup, cup_r, c.height),
                ),
                "cup",
                "cup",
                j,
            ),
        ]
    return links


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation by ``yaw`` about z."""
    return (math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0))


def total_mass(links: list[Link]) -> float:
    """Sum of the link masses [kg]."""
    return float(np.sum([lk.inertial.mass for lk in links]))


def com_height(params: ModelParams) -> float:
    """Height of the robot's centre of mass above the support surface at home [m]."""
    g = params.geometry
    h = g.l3 + g.l4
    moment = 0.0
    mass = 0.0
    # Link frames at home: coxa/femur/base in the hip plane, tibia below joint 3 (z = 0),
    # shank below joint 4 (z = -L3), cup at z = -(L3 + L4).
    offsets = {"base": 0.0, "coxa": 0.0, "femur": 0.0, "tibia": 0.0, "shank": -g.l3, "cup": -h}
    for link in build_tree(params):
        z = h + offsets[link.role] + link.inertial.com[2]
        moment += link.inertial.mass * z
        mass += link.inertial.mass
    return moment / mass
