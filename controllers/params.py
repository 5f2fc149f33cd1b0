"""Robot parameters: the one source from which model files and controllers are built.

The data live in ``models/welch/params.toml``. :func:`load_params` validates every
key (presence, type, sign, range order) and raises :class:`ParameterError` with a
one-line message naming the file, the key and the rule.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

from controllers.exceptions import ParameterError

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_PARAMS_PATH = REPO_ROOT / "models" / "welch" / "params.toml"


@dataclasses.dataclass(frozen=True)
class GeometryParams:
    body_radius: float  # [m] R, body centre to joint-1 axis
    l1: float  # [m] joint 1 -> joint 2
    l2: float  # [m] joint 2 -> joint 3
    l3: float  # [m] joint 3 -> joint 4
    l4: float  # [m] joint 4 -> cup contact face
    leg1_azimuth: float  # [rad] azimuth of leg 1
    body_thickness: float  # [m] height of the body shell


@dataclasses.dataclass(frozen=True)
class JointParams:
    q1_range: tuple[float, float]  # [rad] yaw
    q2_range: tuple[float, float]  # [rad] pitch (hip)
    q3_range: tuple[float, float]  # [rad] pitch (knee)
    q4_range: tuple[float, float]  # [rad] cup pitch

    @property
    def ranges(self) -> tuple[tuple[float, float], ...]:
        """The four ranges in joint order k = 1..4."""
        return (self.q1_range, self.q2_range, self.q3_range, self.q4_range)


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
    armature: float  # [kg m^2]
    damping: float  # [N m s/rad]
    frictionloss: float  # [N m]


@dataclasses.dataclass(frozen=True)
class CupParams:
    radius: float  # [m] contact-face radius
    top_radius: float  # [m]
    height: float  # [m]
    adhesion_force: float  # [N] at ctrl = 1
    adhesion_distance: float  # [m] distance to the surface within which suction grips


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


@dataclasses.dataclass(frozen=True)
class WelchParams:
    """All robot parameters (see ``models/welch/README.md`` for their sources)."""

    geometry: GeometryParams
    joints: JointParams
    mass: MassParams
    actuator: ActuatorParams
    cup: CupParams
    contact: ContactParams
    sim: SimParams
    source: str = "<defaults>"  # file the values came from


_SECTIONS = {
    "geometry": GeometryParams,
    "joints": JointParams,
    "mass": MassParams,
    "actuator": ActuatorParams,
    "cup": CupParams,
    "contact": ContactParams,
    "sim": SimParams,
}

# Keys that may be zero (everything else numeric must be strictly positive).
_NON_NEGATIVE = {
    "geometry.leg1_azimuth",
    "actuator.kv",
    "actuator.armature",
    "actuator.damping",
    "actuator.frictionloss",
    "contact.torsional_friction",
    "contact.rolling_friction",
    "sim.noslip_iterations",
}
# Keys with a fixed set of allowed values.
_CHOICES = {"contact.condim": (1, 3, 4, 6), "sim.cone": ("pyramidal", "elliptic")}
# Keys that are free in sign.
_ANY_SIGN = {"geometry.leg1_azimuth"}


def _fail(src: str, key: str, rule: str) -> ParameterError:
    return ParameterError(f"{src}: key '{key}' {rule}")


def _check_number(src: str, key: str, value: object, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        return _raise(_fail(src, key, f"must be {kind}, got {value!r}"))
    if integer and not isinstance(value, int):
        return _raise(_fail(src, key, f"must be an integer, got {value!r}"))
    if not math.isfinite(value):
        return _raise(_fail(src, key, f"must be finite, got {value!r}"))
    if key in _ANY_SIGN:
        return value
    if key in _NON_NEGATIVE:
        if value < 0:
            return _raise(_fail(src, key, f"must be >= 0, got {value!r}"))
    elif value <= 0:
        return _raise(_fail(src, key, f"must be > 0, got {value!r}"))
    return value


def _raise(err: Exception):
    raise err


def params_from_dict(data: dict, source: str = "<dict>") -> WelchParams:
    """Validate a nested dict (as read from TOML) and build :class:`WelchParams`."""
    sections = {}
    for name, cls in _SECTIONS.items():
        if name not in data or not isinstance(data[name], dict):
            raise _fail(source, name, "is missing (a [section] table is required)")
        table = data[name]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(table) - set(fields))
        if unknown:
            raise _fail(source, f"{name}.{unknown[0]}", f"is not a known key of [{name}]")
        values = {}
        for fname, field in fields.items():
            key = f"{name}.{fname}"
            if fname not in table:
                raise _fail(source, key, "is missing")
            raw = table[fname]
            if fname.endswith("_range"):
                if not isinstance(raw, list) or len(raw) != 2:
                    raise _fail(source, key, f"must be [lower, upper] in rad, got {raw!r}")
                lo, hi = raw
                for v in raw:
                    if isinstance(v, bool) or not isinstance(v, (int, float)):
                        raise _fail(source, key, f"must hold two numbers, got {raw!r}")
                    if not math.isfinite(v):
                        raise _fail(source, key, f"must hold finite numbers, got {raw!r}")
                if not lo < hi:
                    raise _fail(source, key, f"must have lower < upper, got {raw!r}")
                values[fname] = (float(lo), float(hi))
            elif field.type in ("str", str):
                if raw not in _CHOICES[key]:
                    allowed = ", ".join(repr(c) for c in _CHOICES[key])
                    raise _fail(source, key, f"must be one of {allowed}, got {raw!r}")
                values[fname] = raw
            else:
                integer = field.type in ("int", int)
                v = _check_number(source, key, raw, integer=integer)
                if key in _CHOICES and v not in _CHOICES[key]:
                    allowed = ", ".join(str(c) for c in _CHOICES[key])
                    raise _fail(source, key, f"must be one of {allowed}, got {raw!r}")
                values[fname] = int(v) if integer else float(v)
        sections[name] = cls(**values)
    extra = sorted(set(data) - set(_SECTIONS))
    if extra:
        raise _fail(source, extra[0], "is not a known section")
    return WelchParams(**sections, source=source)


def load_params(path: str | Path | None = None) -> WelchParams:
    """Read and validate a parameter file (default: ``models/welch/params.toml``)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: invalid TOML ({exc})") from None
    return params_from_dict(data, source=str(path))
