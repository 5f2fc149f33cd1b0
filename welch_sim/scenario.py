"""Scenarios: one TOML file per experiment, validated into frozen dataclasses.

A scenario file has the tables ``[run]``, ``[reference]``, ``[initial]``,
``[controller]``, ``[gait]``, ``[physics]``, ``[video]`` and ``[disturbance]``; every
key is optional except where noted, defaults reproduce the paper's set-up (Sec. 5).
Every problem is reported as one :class:`ScenarioError` line naming the file, the
key and the allowed values.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from controllers.exceptions import KeyedError, WelchError
from controllers.gait import GaitConfig
from controllers.gait_pattern import GAIT_TYPES, NAMED_GAITS
from controllers.loads_model import LoadBounds
from controllers.messages import did_you_mean, not_one_of, unknown_key
from controllers.mpc import MpcConfig
from controllers.paper import PaperControllerConfig
from controllers.params import data_root
from controllers.qp import QP_SOLVERS
from controllers.servo import GOVERNOR_MODES
from welch_sim.exceptions import ScenarioError
from welch_sim.inclination import scene_inclination
from welch_sim.outputs import check_dir_name

SCENARIO_DIR = data_root() / "scenarios"  # the shipped scenarios


@dataclasses.dataclass(frozen=True)
class RunConfig:
    mode: str = "physics"  # "kinematic" | "physics"
    scene: str = "floor"  # floor | wall | ceiling | incline:DEG | corner[:DIST] (inclination.py)
    duration: float | None = None  # [s]; None = until the reference ends
    seed: int = 0
    video: bool = False
    settle_time: float = 15.0  # [s] tracking statistics are taken after this time
    converge_tol: float = 0.05  # [m] position error counted as converged
    # [-] a run whose MPC falls back on more than this share of its ticks is flagged
    # (summary mpc_fallbacks_excessive, exit 3): its strides were not the MPC's
    max_fallback_share: float = 0.1


@dataclasses.dataclass(frozen=True)
class InitialConfig:
    pose: tuple[float, float, float] = (0.0, -1.0, 0.0)  # [m, m, rad] in the support plane


CONTROLLER_LEVELS = ("stride", "joint")


@dataclasses.dataclass(frozen=True)
class PluginSpec:
    """A user's controller: ``[controller] policy = "module:factory"`` (module docstring)."""

    policy: str  # "module:factory" or "path/to/file.py:factory"
    level: str = "stride"  # "stride": observation -> (S_l, Psi, S_z); "joint": -> Action
    options: dict = dataclasses.field(default_factory=dict)  # factory keyword arguments


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    timestep: float = 0.002  # [s]
    settle: float = 0.5  # [s] standing still with cups on before t = 0
    params: str | None = None  # robot parameter file (default models/welch/params.toml)
    # The run stops as fallen when the body's origin is below fall_height_fraction of its
    # nominal height, more than fall_rise above it, or tilted by more than fall_tilt.
    fall_height_fraction: float = 0.5  # [-] of the nominal height L3 + L4
    fall_rise: float = 0.15  # [m]
    fall_tilt: float = 0.6  # [rad]
    # "ideal": the servos follow any target rate (the paper's simulation); "speed_limited":
    # each servo's target moves at most at its speed ([actuator] speed, cup_speed of
    # params.toml) and the controller's stride periods respect it (controllers/servo.py)
    servo_model: str = "ideal"
    # "ideal" | "vacuum" (suction that takes time to seal, welch_sim/vacuum.py); None =
    # the [cup] model of the robot's parameter file
    cup_model: str | None = None
    # "exact": the controller sees the simulator's pose; "realistic": the pose estimated
    # from encoders, cup contacts and a biased, noisy gyro (welch_sim/sensors.py)
    sensing: str = "exact"
    # With realistic sensing, what the leg odometry assumes of its stance cups: "none"
    # (they stay where they landed) or "twist" (they drift under gravity's share of the
    # load as they twist with their legs, controllers/estimator.py TwistDrift)
    odometry_slip: str = "none"
    # With realistic sensing, how the odometry weights its stance cups in the rigid fit of
    # the body's motion: "equal", or "vacuum" (by each cup's vacuum level, modelled from
    # how long it has held with its valve open and the cups' seal_time: a cup still
    # building its vacuum slides more, controllers/estimator.py vacuum_level)
    odometry_fit: str = "equal"
    # The links' collision geoms (welch_sim/loads.py). false (the shipped scenarios' default):
    # only the cups and the body shell collide, and only with the scene, the idealised
    # model of the paper's runs (labelled "link_collisions": false in summary.json); true:
    # every link collides with the scene, the other legs and the body.
    link_collisions: bool = False
    payload_kg: float = 0.0  # [kg] a point mass fixed to the body
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m] in the body frame
    # Compliant stance servos: while a leg's cup is commanded on and touches, its servos
    # q1..q4 run at these fractions of their position gain kp (the damping kv scaled by
    # the square root, the actuator's damping ratio kept), restored for the swing
    # (welch_sim/plant.py PhysicsPlant.set_stance_stiffness). 1 = off (the stiff servos
    # of the shipped scenarios).
    stance_stiffness: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)


@dataclasses.dataclass(frozen=True)
class VideoConfig:
    width: int = 640  # [px]
    height: int = 480  # [px]
    fps: int = 30  # [1/s]
    shadows: bool = False  # shadows halve the CPU rendering speed
    # render processes (each its own GL context); 0 draws in the run's own process;
    # None: one per CPU (welch_sim.video.VideoRecorder)
    workers: int | None = None


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    run: RunConfig
    reference: dict  # table handed to controllers.references.reference_from_config
    initial: InitialConfig
    controller: PaperControllerConfig  # the paper's controller (its MPC and gait inside)
    physics: PhysicsConfig
    video: VideoConfig
    disturbance: dict
    source: str  # file the scenario came from
    base_dir: Path  # for relative paths inside the file
    plugin: PluginSpec | None = None  # a user's controller instead of the paper's
    # The keys whose values came from command-line flags: key path (``run.duration``,
    # ``reference``) -> the flag (``--duration``); an error about such a value names the
    # flag, not the file (:meth:`blame`).
    flags: dict = dataclasses.field(default_factory=dict)

    def blame(self, key: str) -> str:
        """What an error about ``key`` starts with: the flag that set it, else the file
        and the key (``"--duration"``, ``"scenarios/paper.toml: run.duration"``)."""
        return self.flags.get(key) or f"{self.source}: {key}"


_TABLES = {
    "run": RunConfig,
    "initial": InitialConfig,
    "physics": PhysicsConfig,
    "video": VideoConfig,
}
# [controller] and [gait] override the controllers' own frozen dataclasses: the keys of
# PaperControllerConfig (but its mpc and gait), of MpcConfig, and of the plug-in spec.
_PAPER_FIELDS = {
    f.name: f
    for f in dataclasses.fields(PaperControllerConfig)
    if f.name not in ("mpc", "gait", "loads")
}
_LOAD_FIELDS = {f.name: f for f in dataclasses.fields(LoadBounds)}
_MPC_FIELDS = {f.name: f for f in dataclasses.fields(MpcConfig)}
_GAIT_FIELDS = {f.name: f for f in dataclasses.fields(GaitConfig)}
_PLUGIN_KEYS = ("policy", "level", "options")
_CONTROLLER_KEYS = (*_MPC_FIELDS, *_PAPER_FIELDS, *_LOAD_FIELDS, *_PLUGIN_KEYS)

_CHOICES = {
    "run.mode": ("kinematic", "physics"),
    "controller.reference_stride": ("common", "replanned"),
    "controller.limb_model": ("period_state", "semi_period"),
    "controller.servo_governor": GOVERNOR_MODES,
    "controller.level": CONTROLLER_LEVELS,
    "controller.qp_solver": QP_SOLVERS,
    "gait.surface_legs": ("swing", "all"),
    "gait.swing_frame": ("body", "world"),
    "physics.servo_model": ("ideal", "speed_limited"),
    "physics.cup_model": ("ideal", "vacuum"),
    "physics.sensing": ("exact", "realistic"),
    "physics.odometry_slip": ("none", "twist"),
    "physics.odometry_fit": ("equal", "vacuum"),
    "gait.type": GAIT_TYPES,
}
# key -> (kind, lower, lower_inclusive)  kinds: pos (> 0), nonneg (>= 0), int>=1
_POSITIVE = {
    "run.duration",
    "run.converge_tol",
    "controller.ts",
    "physics.timestep",
    "video.width",
    "video.height",
    "video.fps",
    "gait.lift_height",
    "gait.lift_speed",
    "controller.reference_stride_m",
}
_NONNEG = {
    "physics.fall_rise",
    "run.settle_time",
    "controller.stretch_margin",
    "controller.yaw_margin",
    "gait.suction_lead",
    "gait.suction_engage",
    "gait.press_depth",
    "gait.landing_hold",
    "physics.settle",
    "physics.payload_kg",
    "run.seed",
    "controller.latency_ticks",
    "video.workers",
}
# Upper (and tighter lower) bounds: values beyond them cannot run on a real machine or
# cannot mean what they say (README, "Bad input"). key -> (lower, upper, unit); closed.
_RANGES = {
    "run.max_fallback_share": (0.0, 1.0, ""),
    "controller.n_p": (1, 1000, "steps"),  # the paper: 30 (0.3 s at ts = 0.01 s)
    "controller.n_c": (1, 100, "steps"),  # the paper: 2
    "controller.ts": (1e-3, 0.1, "s"),  # the paper: 0.01 s
    "physics.timestep": (1e-5, 0.01, "s"),  # MuJoCo's default: 0.002 s
    "physics.settle": (0.0, 10.0, "s"),  # standing still before t = 0
    "controller.q_weight": (1e-6, 1e6, ""),  # the paper: 10 (diag Q)
    "controller.r_weight": (0.0, 1e6, ""),  # the paper: 500 (diag R)
    "controller.sqp_max_iter": (1, 100, ""),
    "controller.osqp_max_iter": (1, 1_000_000, ""),
    "video.width": (16, 8192, "px"),
    "video.height": (16, 8192, "px"),
    "video.fps": (1, 240, "1/s"),
    # the load constraints' margins (controllers/loads_model.py LoadBounds)
    "controller.min_pull_off_margin": (0.0, 0.95, ""),
    "controller.min_slip_margin": (0.0, 0.95, ""),
    "controller.max_torque_ratio": (0.05, 1.0, ""),
    "controller.min_leg_clearance": (0.0, 0.1, "m"),
    # fractions of the servos' position gain in stance (q1..q4); 1 = the stiff servo
    "physics.stance_stiffness": (0.01, 1.0, "(of kp)"),
    # the targets' lead per joint kind (controllers/paper.py PaperControllerConfig)
    "controller.servo_lead": (0.0, 0.1, "s"),
    # a tilt angle: 0 would call every pose a fall, beyond pi no tilt reaches it
    "physics.fall_tilt": (0.0, math.pi, "rad"),
    # a fraction of the nominal body height: above 1 a robot standing as built has fallen
    "physics.fall_height_fraction": (0.0, 1.0, "(of the nominal height)"),
}
# Keys of _RANGES whose lower end is excluded: (lower, upper].
_OPEN_BELOW = {"physics.fall_tilt"}
_TOP_KEYS = {"name", "description", "reference", "disturbance", "controller", "gait", *_TABLES}


def _err(src: str, key: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{src}: {key}: {msg}", key=key, rule=msg)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(src: str, key: str, value: Any, field: dataclasses.Field) -> Any:
    tp = field.type if not isinstance(field.type, str) else eval(field.type)  # noqa: S307
    origin = getattr(tp, "__origin__", None)
    args = getattr(tp, "__args__", ())
    optional = type(None) in args
    if optional:
        inner = [a for a in args if a is not type(None)][0]
        tp, origin, args = inner, getattr(inner, "__origin__", None), getattr(inner, "__args__", ())
    if origin is tuple:
        n = len(args)
        if not isinstance(value, list) or len(value) != n:
            raise _err(src, key, f"must be a list of {n} numbers, got {value!r}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise _err(src, key, f"must be a list of {n} numbers, got {value!r}")
            if not math.isfinite(v):
                raise _err(src, key, f"must hold finite numbers, got {value!r}")
            out.append(float(v))
        return tuple(out)
    if tp is bool:
        if not isinstance(value, bool):
            raise _err(src, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _err(src, key, f"must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _err(src, key, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise _err(src, key, f"must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise _err(src, key, f"must be a string, got {value!r}")
        return value
    raise _err(src, key, f"has unsupported type {_type_name(tp)}")


def _optional(field: dataclasses.Field) -> bool:
    """Whether None is a value of the field's type (``float | None``)."""
    tp = field.type if not isinstance(field.type, str) else eval(field.type)  # noqa: S307
    return type(None) in getattr(tp, "__args__", ())


def _check_value(src: str, key: str, value: Any) -> None:
    if value is None:
        return
    if key == "run.scene":
        try:
            scene_inclination(value)
        except ValueError as exc:
            raise _err(src, key, str(exc)) from None
    if key in _CHOICES and value not in _CHOICES[key]:
        raise _err(src, key, not_one_of(value, _CHOICES[key]))
    if key in _POSITIVE and not value > 0:
        raise _err(src, key, f"must be > 0, got {value!r}")
    if key in _NONNEG and not value >= 0:
        raise _err(src, key, f"must be >= 0, got {value!r}")
    if key in _RANGES:
        lo, hi, unit = _RANGES[key]
        values = value if isinstance(value, tuple) else (value,)
        above = (lambda v: v > lo) if key in _OPEN_BELOW else (lambda v: v >= lo)
        if not all(above(v) and v <= hi for v in values):
            shown = list(value) if isinstance(value, tuple) else value
            bracket = "(" if key in _OPEN_BELOW else "["
            raise _err(
                src,
                key,
                f"must be in {bracket}{lo:g}, {hi:g}]{' ' + unit if unit else ''}, got {shown!r}",
            )


def _table_values(src: str, name: str, table: Any, fields: dict, allowed=None) -> dict:
    """The validated values of ``table`` (type, range, choices of every key).

    A ``None`` value keeps the current one, except where ``None`` is a value of the
    field (``run.duration``, ``controller.reference_stride_m``). ``allowed``: the keys an
    unknown key's message lists (default ``fields``).
    """
    if not isinstance(table, dict):
        raise _err(src, name, f"must be a table ([{name}]), got {table!r}")
    allowed = list(fields) if allowed is None else list(allowed)
    values = {}
    for k, v in table.items():
        key = f"{name}.{k}"
        if k not in fields:
            raise _err(src, key, unknown_key(k, allowed))
        if v is None:
            if _optional(fields[k]):
                values[k] = None
            continue
        values[k] = _coerce(src, key, list(v) if isinstance(v, tuple) else v, fields[k])
        _check_value(src, key, values[k])
    return values


def _build_table(src: str, name: str, table: Any, cls):
    return cls(**_table_values(src, name, table, table_fields(name)))


def table_fields(table: str) -> dict[str, dataclasses.Field] | None:
    """The fields a scenario table takes (None for an unknown table).

    ``[controller]`` takes those of :class:`MpcConfig` and :class:`PaperControllerConfig`
    (and ``policy``, ``level``, ``options``, which have no dataclass field here).
    """
    if table in _TABLES:
        return {f.name: f for f in dataclasses.fields(_TABLES[table])}
    if table == "controller":
        return {**_MPC_FIELDS, **_PAPER_FIELDS, **_LOAD_FIELDS}
    if table == "gait":
        return dict(_GAIT_FIELDS)
    return None


def _gait_switches(src: str, switch: Any) -> tuple[tuple[float, str], ...]:
    """``[[gait.switch]]`` entries (``at`` [s], ``type``) as ``((at, type), ...)``."""
    if not isinstance(switch, list):
        raise _err(
            src, "gait.switch", f"must be an array of tables ([[gait.switch]]), got {switch!r}"
        )
    out = []
    for k, entry in enumerate(switch):
        key = f"gait.switch[{k}]"
        if not isinstance(entry, dict) or set(entry) != {"at", "type"}:
            raise _err(src, key, f"must be a table with keys at and type, got {entry!r}")
        at, kind = entry["at"], entry["type"]
        if isinstance(at, bool) or not isinstance(at, int | float) or not math.isfinite(at):
            raise _err(src, f"{key}.at", f"must be a finite number of seconds, got {at!r}")
        if kind not in NAMED_GAITS:
            raise _err(src, f"{key}.type", not_one_of(kind, NAMED_GAITS))
        out.append((float(at), kind))
    return tuple(out)


def _controller_tables(
    src: str, controller: Any, gait: Any, base: PaperControllerConfig, plugin: PluginSpec | None
) -> tuple[PaperControllerConfig, PluginSpec | None]:
    """``[controller]`` and ``[gait]`` applied to ``base`` (``dataclasses.replace``).

    Keys of :class:`MpcConfig` go to ``base.mpc``, those of :class:`GaitConfig` (the
    ``[gait]`` table) to ``base.gait``, those of :class:`controllers.loads_model.LoadBounds`
    to ``base.loads``, the others to :class:`PaperControllerConfig`;
    ``policy``, ``level`` and ``options`` make the :class:`PluginSpec`.
    """
    if not isinstance(controller, dict):
        raise _err(src, "controller", f"must be a table ([controller]), got {controller!r}")
    plug_kw = {k: v for k, v in controller.items() if k in _PLUGIN_KEYS}
    values = _table_values(
        src,
        "controller",
        {k: v for k, v in controller.items() if k not in _PLUGIN_KEYS},
        table_fields("controller"),
        allowed=_CONTROLLER_KEYS,
    )
    mpc_kw = {k: v for k, v in values.items() if k in _MPC_FIELDS}
    load_kw = {k: v for k, v in values.items() if k in _LOAD_FIELDS}
    paper_kw = {k: v for k, v in values.items() if k not in _MPC_FIELDS and k not in _LOAD_FIELDS}
    gait = dict(gait) if isinstance(gait, dict) else gait
    switch = gait.pop("switch", None) if isinstance(gait, dict) else None
    gait_kw = _table_values(src, "gait", gait, _GAIT_FIELDS)
    if switch is not None:
        gait_kw["switch"] = _gait_switches(src, switch)
    _controller_cross_checks(src, base.mpc, mpc_kw)
    try:
        mpc = dataclasses.replace(base.mpc, **mpc_kw)
    except WelchError as exc:
        raise _err(src, "controller", str(exc)) from None
    try:
        gait_cfg = dataclasses.replace(base.gait, **gait_kw)
    except WelchError as exc:  # GaitConfig's errors name their key (gait.<key>) and rule
        if isinstance(exc, KeyedError) and exc.key is not None:
            raise _err(src, exc.key, exc.rule) from None
        raise _err(src, "gait", str(exc)) from None

    try:
        loads = dataclasses.replace(base.loads, **load_kw)
        paper = dataclasses.replace(base, mpc=mpc, gait=gait_cfg, loads=loads, **paper_kw)
    except WelchError as exc:
        raise _err(src, "controller", str(exc)) from None
    if plug_kw:
        plugin = _plugin_spec(src, plug_kw, plugin)
    return paper, plugin


def _plugin_spec(src: str, kw: dict, base: PluginSpec | None) -> PluginSpec | None:
    policy = kw.get("policy", base.policy if base else None)
    keep = base is not None and policy == base.policy  # a new policy starts from the defaults
    level = kw.get("level", base.level if keep else "stride")
    options = kw.get("options", base.options if keep else {})
    if policy is None:
        if "level" in kw or "options" in kw:
            raise _err(src, "controller.policy", "is missing (level and options need a policy)")
        return None
    if not isinstance(policy, str) or ":" not in policy or policy.startswith(":"):
        raise _err(src, "controller.policy", f'must be "module:factory", got {policy!r}')
    if level not in CONTROLLER_LEVELS:
        raise _err(src, "controller.level", not_one_of(level, CONTROLLER_LEVELS))
    if not isinstance(options, dict):
        raise _err(src, "controller.options", f"must be a table, got {options!r}")
    return PluginSpec(policy=policy, level=level, options=dict(options))


def _controller_cross_checks(src: str, base: MpcConfig, kw: dict) -> None:
    """n_c <= n_p with the scenario's own message (before MpcConfig's); the ranges of the
    horizons and weights are in ``_RANGES``."""
    n_p = kw.get("n_p", base.n_p)
    n_c = kw.get("n_c", base.n_c)
    if n_c > n_p:
        raise _err(src, "controller.n_c", f"must be <= controller.n_p = {n_p}, got {n_c}")


def _cross_checks(src: str, s: Scenario) -> None:
    c = s.controller
    if s.physics.timestep > c.ts:
        raise _err(
            src, "physics.timestep", f"must be <= controller.ts = {c.ts}, got {s.physics.timestep}"
        )
    ratio = c.ts / s.physics.timestep
    if abs(ratio - round(ratio)) > 1e-9:
        raise _err(
            src,
            "physics.timestep",
            f"must divide controller.ts = {c.ts} into whole steps, got {s.physics.timestep}",
        )
    if c.load_constraints and not c.mpc.limb_constraints:
        raise _err(
            src,
            "controller.load_constraints",
            "needs controller.limb_constraints = true (the load rows are linearised with "
            "the limb rows), got load_constraints = true with limb_constraints = false",
        )
    if c.stance_feedforward and s.run.mode != "physics":
        raise _err(
            src,
            "controller.stance_feedforward",
            'needs run.mode = "physics" (it leads servo targets by torques over the servos\' '
            f"gains), got stance_feedforward = true with mode = {s.run.mode!r}",
        )
    if not isinstance(s.reference, dict) or "type" not in s.reference:
        raise _err(src, "reference.type", 'is missing (e.g. type = "paper")')


def scenario_from_dict(
    data: dict, source: str = "<dict>", base_dir: Path | None = None
) -> Scenario:
    """Validate a nested dict (as parsed from TOML) into a :class:`Scenario`."""
    for k in data:
        if k not in _TOP_KEYS:
            raise _err(source, k, unknown_key(k, sorted(_TOP_KEYS)))
    tables = {
        name: _build_table(source, name, data.get(name, {}), cls) for name, cls in _TABLES.items()
    }
    name = data.get("name", Path(source).stem)
    why = check_dir_name(name)  # the default --out is runs/<name>: it must stay inside
    if why:
        raise _err(source, "name", f"{why}, got {name!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(source, "description", f"must be a string, got {desc!r}")
    reference = data.get("reference", {"type": "paper"})
    disturbance = data.get("disturbance", {})
    if not isinstance(disturbance, dict):
        raise _err(source, "disturbance", f"must be a table, got {disturbance!r}")
    controller, plugin = _controller_tables(
        source, data.get("controller", {}), data.get("gait", {}), PaperControllerConfig(), None
    )
    s = Scenario(
        name=name,
        description=desc,
        reference=reference,
        disturbance=disturbance,
        source=source,
        base_dir=base_dir or Path.cwd(),
        controller=controller,
        plugin=plugin,
        **tables,
    )
    _cross_checks(source, s)
    from welch_sim.disturbances import parse_disturbances

    parse_disturbances(s.disturbance, source)
    return s


def shipped_scenarios() -> dict[str, Path]:
    """Names and paths of the scenarios shipped in ``scenarios/``."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


def resolve_scenario_path(name_or_path: str) -> Path:
    """A TOML path, or the name of a shipped scenario."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"{p}: scenario file not found")
        return p
    shipped = shipped_scenarios()
    if name_or_path in shipped:
        return shipped[name_or_path]
    raise ScenarioError(
        f"{name_or_path}: unknown scenario{did_you_mean(name_or_path, shipped)}; "
        f"shipped: {', '.join(shipped)}"
    )


def read_text(path: Path, error=ScenarioError) -> str:
    """A text file's contents as UTF-8 (a leading byte-order mark is dropped).

    Raises:
        error: one line naming the file, when it cannot be read or is not UTF-8.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            "save it as UTF-8"
        ) from None


def read_toml(path: Path) -> dict:
    """Parse a TOML file; one-line :class:`ScenarioError` naming the file on failure."""
    text = read_text(path, ScenarioError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None


def load_scenario(name_or_path: str) -> Scenario:
    """Read and validate a scenario by shipped name or TOML path."""
    path = resolve_scenario_path(name_or_path)
    return scenario_from_dict(read_toml(path), source=str(path), base_dir=path.parent)


def with_overrides(s: Scenario, source: str = "<override>", **changes: dict[str, Any]) -> Scenario:
    """A copy with some table fields replaced, e.g. ``with_overrides(s, run={"mode": ...})``.

    Values are validated like the file's (type, range, choices, cross-checks).
    """
    kwargs = {}
    for table, fields in changes.items():
        if table in _TABLES:
            values = _table_values(source, table, fields, table_fields(table))
            kwargs[table] = dataclasses.replace(getattr(s, table), **values)
        elif table in ("controller", "gait"):
            kwargs["controller"], kwargs["plugin"] = _controller_tables(
                source,
                fields if table == "controller" else {},
                fields if table == "gait" else {},
                kwargs.get("controller", s.controller),
                kwargs.get("plugin", s.plugin),
            )
        elif table in ("reference", "disturbance"):
            kwargs[table] = fields
            if table == "disturbance":
                from welch_sim.disturbances import parse_disturbances

                parse_disturbances(fields, source)
        else:
            raise _err(source, table, "unknown table")
    out = dataclasses.replace(s, **kwargs)
    _cross_checks(s.source, out)
    return out
