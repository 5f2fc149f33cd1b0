"""Parameters of the simulated robot: the tables of ``params.toml`` the controllers do not read.

[mass], [actuator], [cup], [contact] and [sim] of ``models/welch/params.toml`` (the one
parameter source; :mod:`controllers.params` reads its [geometry] and [joints] and passes
these tables through in :attr:`controllers.params.WelchParams.model_tables`): masses,
servos, suction cups, and MuJoCo's settings, the cups' contact (friction, condim,
solref time constant) and the solver options (timestep, cone, impratio, noslip). They
are validated here with the same one-line messages naming the file, the key and the
rule (:func:`controllers.params.section_from_table`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from controllers.messages import unknown_key
from controllers.params import (
    PARAM_SECTIONS,
    GeometryParams,
    JointParams,
    WelchParams,
    load_params,
    section_from_table,
    section_table,
)
from welch_sim.exceptions import ParameterError


@dataclasses.dataclass(frozen=True)
class MassParams:
    body: float  # [kg]
    coxa: float  # [kg] link 1
    femur: float  # [kg] link 2
    tibia: float  # [kg] link 3
    shank: float  # [kg] link 4
    cup: float  # [kg]

    @property
    def leg(self) -> float:
        """Mass of one leg [kg]."""
        return self.coxa + self.femur + self.tibia + self.shank + self.cup

    @property
    def total(self) -> float:
        """Mass of the whole robot [kg]."""
        return self.body + 6.0 * self.leg


@dataclasses.dataclass(frozen=True)
class ActuatorParams:
    kp: float  # [N m/rad]
    kv: float  # [N m s/rad]
    force_limit: float  # [N m]
    cup_kp: float  # [N m/rad]
    cup_force_limit: float  # [N m]
    speed: float  # [rad/s] q1-q3 servo's continuous speed (its profile velocity)
    no_load_speed: float  # [rad/s] q1-q3 servo's no-load speed (no joint moves faster)
    cup_speed: float  # [rad/s] q4 servo's continuous speed
    cup_no_load_speed: float  # [rad/s] q4 servo's no-load speed
    armature: float  # [kg m^2]
    damping: float  # [N m s/rad]
    frictionloss: float  # [N m]

    @property
    def joint_speeds(self) -> tuple[float, float, float, float]:
        """[rad/s] profile velocity of the servo of each joint kind q1..q4."""
        return (self.speed, self.speed, self.speed, self.cup_speed)

    @property
    def joint_no_load_speeds(self) -> tuple[float, float, float, float]:
        """[rad/s] no-load speed of the servo of each joint kind q1..q4."""
        return (self.no_load_speed, self.no_load_speed, self.no_load_speed, self.cup_no_load_speed)


@dataclasses.dataclass(frozen=True)
class CupParams:
    radius: float  # [m] contact-face radius
    top_radius: float  # [m]
    height: float  # [m]
    adhesion_force: float  # [N] at ctrl = 1
    adhesion_distance: float  # [m] distance to the surface within which suction grips
    model: str  # "ideal" | "vacuum" (params.toml [cup])
    seal_time: float  # [s] vacuum build-up time constant of a sealed cup
    release_time: float  # [s] vacuum decay time constant
    seal_angle: float  # [rad] largest face tilt to the surface that seals


@dataclasses.dataclass(frozen=True)
class ContactParams:
    friction: float  # sliding coefficient [-]
    torsional_friction: float  # [m]
    rolling_friction: float  # [m]
    timeconst: float  # [s] time constant of the cup contacts (MuJoCo solref), >= 2 timesteps
    condim: int  # MuJoCo contact dimensionality of the cups: 1, 3, 4 or 6


@dataclasses.dataclass(frozen=True)
class SimParams:
    timestep: float  # [s]
    noslip_iterations: int  # [-]
    impratio: float  # [-] ratio of frictional to normal constraint impedance
    cone: str  # MuJoCo friction cone: "pyramidal" or "elliptic"


_SECTIONS = {
    "mass": MassParams,
    "actuator": ActuatorParams,
    "cup": CupParams,
    "contact": ContactParams,
    "sim": SimParams,
}
# Keys that may be zero (everything else numeric must be strictly positive).
_NON_NEGATIVE = frozenset(
    {
        "actuator.kv",
        "actuator.armature",
        "actuator.damping",
        "actuator.frictionloss",
        "contact.torsional_friction",
        "contact.rolling_friction",
        "sim.noslip_iterations",
    }
)
# Keys with a fixed set of allowed values (MuJoCo's).
_CHOICES = {
    "contact.condim": (1, 3, 4, 6),
    "sim.cone": ("pyramidal", "elliptic"),
    "cup.model": ("ideal", "vacuum"),
}


@dataclasses.dataclass(frozen=True)
class ModelParams:
    """Everything the model files are built from: the controllers' parameters and the rest."""

    robot: WelchParams
    mass: MassParams
    actuator: ActuatorParams
    cup: CupParams
    contact: ContactParams
    sim: SimParams

    @property
    def geometry(self) -> GeometryParams:
        return self.robot.geometry

    @property
    def joints(self) -> JointParams:
        return self.robot.joints

    @property
    def source(self) -> str:
        """File the values came from."""
        return self.robot.source


def model_params(params: WelchParams | ModelParams | None = None) -> ModelParams:
    """Validate the model tables of ``params`` (default: the shipped parameter file).

    Args:
        params: the controllers' parameters as :func:`controllers.params.load_params`
            returns them (their ``model_tables`` are validated here), or model
            parameters (returned as they are).

    Raises:
        ParameterError: a table or key is missing or breaks its rule, or a table is not
            a known section (one line naming the file, the key and the rule).
    """
    if isinstance(params, ModelParams):
        return params
    robot = params if params is not None else load_params()
    tables, src = robot.model_tables, robot.source
    sections = {
        name: section_from_table(
            src,
            name,
            section_table(tables, name, src),
            cls,
            non_negative=_NON_NEGATIVE,
            choices=_CHOICES,
        )
        for name, cls in _SECTIONS.items()
    }
    extra = sorted(set(tables) - set(_SECTIONS))
    if extra:
        known = [*PARAM_SECTIONS, *_SECTIONS]
        raise ParameterError(f"{src}: {extra[0]}: {unknown_key(extra[0], known)}")
    return ModelParams(robot=robot, **sections)


def load_model_params(path: str | Path | None = None) -> ModelParams:
    """Read and validate a whole parameter file (default: ``models/welch/params.toml``)."""
    return model_params(load_params(path))
