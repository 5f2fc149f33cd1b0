"""Robot parameters the controllers use: the [geometry] and [joints] tables of the source.

The data live in ``models/welch/params.toml``, the one parameter source of the robot.
Its other tables ([mass], [actuator], [cup], [contact], [sim]: masses, servos, suction
cups, MuJoCo's contact and solver settings) describe the simulated robot, which the
controllers never read; :func:`params_from_dict` keeps them as they are in
:attr:`WelchParams.model_tables` for :mod:`welch_sim.model.params`, which validates
them. :func:`load_params` validates every key of [geometry] and [joints] (presence,
type, sign, range order) and raises :class:`ParameterError` with a one-line message
naming the file, the key and the rule; :func:`section_from_table` is that validation,
shared with the model side.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import sysconfig
import tomllib
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

from controllers.exceptions import ParameterError
from controllers.messages import unknown_key

REPO_ROOT = Path(__file__).resolve().parent.parent
DATA_ENV = "WELCH_SIM_DATA"  # environment variable naming the data root


def data_root() -> Path:
    """The folder holding ``models/`` and ``scenarios/``.

    In this order: ``$WELCH_SIM_DATA`` if set; the source checkout (beside the
    packages); ``<prefix>/share/welch-sim`` of an installed wheel (``sys.prefix`` for a
    virtual environment or system install, the user base for ``pip install --user``).
    """
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env)
    marker = Path("models") / "welch" / "params.toml"
    if (REPO_ROOT / marker).is_file():
        return REPO_ROOT
    schemes = [sysconfig.get_default_scheme(), sysconfig.get_preferred_scheme("user")]
    for scheme in schemes:
        root = Path(sysconfig.get_path("data", scheme)) / "share" / "welch-sim"
        if (root / marker).is_file():
            return root
    return REPO_ROOT  # nothing found: the error names the missing file there


DEFAULT_PARAMS_PATH = data_root() / "models" / "welch" / "params.toml"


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


def _no_tables() -> Mapping[str, Mapping[str, object]]:
    return MappingProxyType({})


@dataclasses.dataclass(frozen=True)
class WelchParams:
    """The robot parameters of the controllers (see ``models/welch/README.md``)."""

    geometry: GeometryParams
    joints: JointParams
    source: str = "<defaults>"  # file the values came from
    # The source's other tables, read-only and as read (not validated here): the
    # simulated robot's model, validated by welch_sim.model.params.
    model_tables: Mapping[str, Mapping[str, object]] = dataclasses.field(
        default_factory=_no_tables, hash=False
    )


_SECTIONS = {"geometry": GeometryParams, "joints": JointParams}
PARAM_SECTIONS = tuple(_SECTIONS)  # the tables the controllers read
# Keys that may be zero (everything else numeric must be strictly positive).
_NON_NEGATIVE = frozenset({"geometry.leg1_azimuth"})
# Keys that are free in sign.
_ANY_SIGN = frozenset({"geometry.leg1_azimuth"})


def _fail(src: str, key: str, rule: str) -> ParameterError:
    return ParameterError(f"{src}: {key}: {rule}")


def _check_number(
    src: str,
    key: str,
    value: object,
    integer: bool,
    non_negative: frozenset[str],
    any_sign: frozenset[str],
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        raise _fail(src, key, f"must be {kind}, got {value!r}")
    if integer and not isinstance(value, int):
        raise _fail(src, key, f"must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise _fail(src, key, f"must be finite, got {value!r}")
    if key in any_sign:
        return value
    if key in non_negative:
        if value < 0:
            raise _fail(src, key, f"must be >= 0, got {value!r}")
    elif value <= 0:
        raise _fail(src, key, f"must be > 0, got {value!r}")
    return value


def section_table(data: Mapping, name: str, source: str) -> Mapping:
    """The table ``[name]`` of a parameter document.

    Raises:
        ParameterError: the section is missing or not a table.
    """
    if name not in data or not isinstance(data[name], Mapping):
        raise _fail(source, name, "is missing (a [section] table is required)")
    return data[name]


def section_from_table(
    source: str,
    name: str,
    table: Mapping,
    cls: type,
    *,
    non_negative: frozenset[str] = frozenset(),
    any_sign: frozenset[str] = frozenset(),
    choices: Mapping[str, tuple] | None = None,
):
    """Validate the table ``[name]`` and build the dataclass ``cls`` from it.

    Every field of ``cls`` must be present and no other key. ``*_range`` fields are
    ``[lower, upper]`` with finite numbers and lower < upper; ``str`` fields must be one
    of ``choices[key]``; numbers must be finite and > 0, or >= 0 for ``non_negative``
    keys, or of any sign for ``any_sign`` keys (keys as ``"section.field"``); ``int``
    fields must be integers, and one of ``choices[key]`` where given.

    Raises:
        ParameterError: one line naming ``source``, the key and the rule.
    """
    choices = {} if choices is None else choices
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise _fail(source, f"{name}.{unknown[0]}", unknown_key(unknown[0], fields))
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
            if raw not in choices[key]:
                allowed = ", ".join(repr(c) for c in choices[key])
                raise _fail(source, key, f"must be one of {allowed}, got {raw!r}")
            values[fname] = raw
        else:
            integer = field.type in ("int", int)
            v = _check_number(source, key, raw, integer, non_negative, any_sign)
            if key in choices and v not in choices[key]:
                allowed = ", ".join(str(c) for c in choices[key])
                raise _fail(source, key, f"must be one of {allowed}, got {raw!r}")
            values[fname] = int(v) if integer else float(v)
    return cls(**values)


def params_from_dict(data: dict, source: str = "<dict>") -> WelchParams:
    """Validate [geometry] and [joints] of a nested dict (as read from TOML) and build
    :class:`WelchParams`; every other table is kept, unread, in ``model_tables``."""
    sections = {
        name: section_from_table(
            source,
            name,
            section_table(data, name, source),
            cls,
            non_negative=_NON_NEGATIVE,
            any_sign=_ANY_SIGN,
        )
        for name, cls in _SECTIONS.items()
    }
    others = {}
    for name in data:
        if name in _SECTIONS:
            continue
        if not isinstance(data[name], Mapping):
            raise _fail(source, name, f"must be a table ([{name}]), got {data[name]!r}")
        others[name] = MappingProxyType(copy.deepcopy(dict(data[name])))
    return WelchParams(**sections, source=source, model_tables=MappingProxyType(others))


def load_params(path: str | Path | None = None) -> WelchParams:
    """Read and validate a parameter file (default: ``models/welch/params.toml``)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ParameterError(
            f"{path}: is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: invalid TOML ({exc})") from None
    return params_from_dict(data, source=str(path))
