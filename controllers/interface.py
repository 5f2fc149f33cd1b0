"""The control tick's one interface: what a controller sees, and what it sends.

Every controller the testbed runs, the paper's (:class:`controllers.paper.PaperController`)
or a user's, implements :class:`Controller`:

* ``reset(observation, task)`` once, before the first tick, with the first
  :class:`Observation` and the :class:`Task` (the reference, its key points and stride
  periods, the control period and when joint targets take effect);
* ``act(observation) -> Action`` at every control tick ``t = t0 + k ts``.

The plants apply an :class:`Action` and return what the robot measures; the runner
(``welch_sim.runner``) adds the reference and key point of the task to it. Nothing here
depends on the simulator: a controller is tested, benchmarked and reused on arrays.

An :class:`Observation` is a typed object *and* a read-only mapping with the keys of
:data:`OBSERVATION_KEYS`, so a policy written for the Gymnasium environments
(``welch_sim.envs``, whose observations are dicts with the same keys) runs unchanged on
the testbed's observation (``obs["pose"]``, ``obs["joints"]``, ...).

Frames and units: plane poses are (x, y, theta) [m, m, rad] in the support-plane
coordinates (on the floor the world's x, y and yaw; on a wall those of the scene's
``support`` site, y up the wall); joints in [rad], ordered ``leg1_q1, leg1_q2, ...,
leg6_q4`` (row-major (6, 4)).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from controllers.exceptions import WelchError
from controllers.planning import Segmentation
from controllers.references import Reference
from controllers.stride import gamma_b

N_JOINTS = 24  # 6 legs x (q1, q2, q3, q4)
N_CUPS = 6

#: Keys of an :class:`Observation` seen as a mapping (and of the environments' dicts).
OBSERVATION_KEYS = (
    "t",  # [s] time of the tick
    "pose",  # (3,) [m, m, rad] measured plane pose on the support
    "reference",  # (3,) [m, m, rad] reference pose at t
    "key_point",  # (3,) [m, m, rad] key point the current stride period ends on (Eq. 17)
    "period",  # [-] index of the current stride period (0-based)
    "gamma",  # [-] Gamma_B(t) of the current period (Eq. 2), 0 at its start, 1 at its end
    "height",  # [m] body origin above the support surface
    "normal",  # (3,) support normal (towards the body) in body coordinates
    "joints",  # (24,) [rad] measured joint angles
    "joint_velocities",  # (24,) [rad/s] measured joint rates
    "cups",  # (6,) 1.0 where a cup touches something, else 0.0
)


class ControllerError(WelchError):
    """A controller returned something the testbed cannot send to the robot."""


@dataclasses.dataclass(eq=False)
class Observation(Mapping):
    """What WelCH measures at one tick, plus the task's reference at that instant.

    A read-only mapping over :data:`OBSERVATION_KEYS` as well (``obs["pose"]``). A new
    one every tick, with arrays of its own (a controller may keep it).
    """

    t: float  # [s]
    pose: np.ndarray  # (3,) [m, m, rad] plane pose on the support
    reference: np.ndarray  # (3,) [m, m, rad] reference pose at t
    key_point: np.ndarray  # (3,) [m, m, rad] end key point of the current period
    period: int  # [-] current stride period (0-based)
    gamma: float  # [-] Gamma_B(t) in the current period
    height: float  # [m] body origin above the support
    normal: np.ndarray  # (3,) unit support normal in body coordinates
    joints: np.ndarray  # (24,) [rad]
    joint_velocities: np.ndarray  # (24,) [rad/s]
    cups: np.ndarray  # (6,) 1.0 in contact, 0.0 not

    @property
    def q(self) -> np.ndarray:
        """The measured joints as (6, 4) [rad] (a view of :attr:`joints`)."""
        return self.joints.reshape(6, 4)

    @property
    def surface_in_body(self) -> tuple[np.ndarray, float]:
        """``(normal, height)``: the measured support plane seen from the body."""
        return self.normal, self.height

    def __getitem__(self, key: str) -> Any:
        """The value as the environments give it: a float64 array of shape (n,)
        (``obs["t"]`` is ``[t]``); the attributes keep their own types (``obs.t``)."""
        if key not in OBSERVATION_KEYS:
            raise KeyError(key)
        return np.asarray(getattr(self, key), dtype=np.float64).reshape(-1)

    def __iter__(self) -> Iterator[str]:
        return iter(OBSERVATION_KEYS)

    def __len__(self) -> int:
        return len(OBSERVATION_KEYS)

    def as_dict(self) -> dict[str, np.ndarray]:
        """The observation as a dict of new float64 arrays (the environments' format)."""
        return {k: np.array(getattr(self, k), dtype=np.float64).reshape(-1) for k in self}


@dataclasses.dataclass(eq=False)
class Action:
    """What a controller sends for one tick.

    ``q`` are the joint targets the servos reach at the time :attr:`Task.targets_at`
    names: at the tick's end (``"end"``, the physics plant: the servo targets move on a
    straight line from the previous tick's targets, or from ``q_from`` when given, to
    ``q`` over the tick), or at its start (``"start"``, the kinematic plant, whose
    joints *are* the targets). ``suction`` holds over the tick. ``stride`` is the body
    motion the kinematic plant integrates (Eq. 3): ``(u, gamma, gamma_dot)``, u =
    (S_l, Psi, S_z); the physics plant ignores it. ``diagnostics`` is stored by the
    recorder where its keys name record fields (``u``, ``u_ref``, ``mpc_status``, ...;
    see ``welch_sim.runner.RECORD_FIELDS``) and otherwise ignored.
    """

    q: np.ndarray  # (6, 4) [rad] joint targets (24 values accepted)
    suction: np.ndarray  # (6,) cup commands in [0, 1]
    q_from: np.ndarray | None = None  # (6, 4) [rad] restart the hold from these
    stride: tuple | None = None  # (u (3,), gamma, gamma_dot) for the kinematic plant
    diagnostics: Mapping = dataclasses.field(default_factory=dict)


def checked_action(action: Any, who: str) -> Action:
    """``action`` as a valid :class:`Action` with (6, 4) float arrays, or a clear error.

    Accepts an :class:`Action` or a mapping with the keys ``q`` and ``suction`` (and
    optionally ``q_from``, ``stride``, ``diagnostics``). Every value must be finite:
    nothing non-finite ever reaches an actuator.

    Raises:
        ControllerError: wrong type, wrong shape, a non-finite value or a suction
            command outside [0, 1]; the message names ``who``.
    """
    if type(action) is Action and _trusted(action) and isinstance(action.diagnostics, Mapping):
        return action
    if isinstance(action, Mapping) and not isinstance(action, Action):
        unknown = set(action) - {"q", "suction", "q_from", "stride", "diagnostics"}
        if unknown or "q" not in action or "suction" not in action:
            raise ControllerError(
                f"{who}: an action needs the keys q (24 joint targets) and suction (6 values)"
                f", got keys {sorted(action)}"
            )
        action = Action(**action)
    if not isinstance(action, Action):
        raise ControllerError(
            f"{who}: returned {type(action).__name__}, expected an Action or a mapping with "
            "q and suction"
        )
    q = finite_array(action.q, (6, 4), who, "q", "24 joint targets [rad]")
    suction = finite_array(action.suction, (6,), who, "suction", "6 values in [0, 1]")
    if np.any(suction < 0.0) or np.any(suction > 1.0):
        raise ControllerError(f"{who}: suction must lie in [0, 1], got {short_repr(suction)}")
    q_from = action.q_from
    if q_from is not None:
        q_from = finite_array(q_from, (6, 4), who, "q_from", "24 joint targets [rad]")
    stride = action.stride
    if stride is not None:
        if not isinstance(stride, tuple | list) or len(stride) != 3:
            raise ControllerError(
                f"{who}: stride must be (u, gamma, gamma_dot), got {short_repr(stride)}"
            )
        u = finite_array(stride[0], (3,), who, "stride u", "(S_l, Psi, S_z)")
        try:
            g, gd = float(stride[1]), float(stride[2])
        except (TypeError, ValueError):
            g = gd = math.nan
        if not (math.isfinite(g) and math.isfinite(gd)):
            raise ControllerError(
                f"{who}: stride gamma and gamma_dot must be finite numbers, got "
                f"{short_repr(stride[1])}, {short_repr(stride[2])}"
            )
        stride = (u, g, gd)
    diagnostics = action.diagnostics
    if diagnostics is None:
        diagnostics = {}
    if not isinstance(diagnostics, Mapping):
        raise ControllerError(
            f"{who}: diagnostics must be a mapping, got {type(diagnostics).__name__}"
        )
    if (
        q is action.q
        and suction is action.suction
        and q_from is action.q_from
        and stride is action.stride
        and diagnostics is action.diagnostics
    ):
        return action
    return Action(q=q, suction=suction, q_from=q_from, stride=stride, diagnostics=diagnostics)


def short_repr(value, limit: int = 120) -> str:
    """A one-line repr of ``value``, cut at ``limit`` characters."""
    if isinstance(value, np.ndarray):
        text = np.array2string(value.ravel(), max_line_width=10**6, threshold=12)
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


_F64 = np.dtype(np.float64)


def _is_f64(a, shape) -> bool:
    return type(a) is np.ndarray and a.dtype is _F64 and a.shape == shape


def _trusted(action: Action) -> bool:
    """Fast path of :func:`checked_action`: float64 arrays of the right shapes, all
    finite (their sum is finite: a NaN or an infinity makes it so) and the suction in
    [0, 1]. Anything else, including a sum that overflows, takes the full check. Python's
    own ``sum``/``min``/``max`` on these few values are faster than numpy's reductions."""
    q, suction, q_from, stride = action.q, action.suction, action.q_from, action.stride
    if not (_is_f64(q, (6, 4)) and _is_f64(suction, (6,))):
        return False
    cups = suction.tolist()
    total = sum(q.ravel().tolist()) + sum(cups)
    if q_from is not None:
        if not _is_f64(q_from, (6, 4)):
            return False
        total += sum(q_from.ravel().tolist())
    if stride is not None:
        u, g, gd = stride
        if not (_is_f64(u, (3,)) and type(g) is float and type(gd) is float):
            return False
        total += sum(u.tolist()) + g + gd
    return math.isfinite(total) and min(cups) >= 0.0 and max(cups) <= 1.0


def finite_array(value, shape, who, name, what, exact: bool = False) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape``, or a one-line ControllerError.

    ``exact``: the value must have that shape already (else any shape of that size).
    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == shape:
        # A NaN or an infinity makes the sum non-finite (so may an overflow of finite
        # values: the full check below decides then); Python's sum of these few values
        # is faster than numpy's reduction.
        if math.isfinite(sum(value.ravel().tolist())):
            return value
        arr = value
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ControllerError(
                f"{who}: {name} must be {what}, got {short_repr(value)}"
            ) from None
        if arr.shape != shape if exact else arr.size != math.prod(shape):
            raise ControllerError(
                f"{who}: {name} must be {what} (shape {shape}), got shape {arr.shape}"
            )
        arr = arr.reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise ControllerError(f"{who}: {name} holds a non-finite value: {short_repr(arr)}")
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """What a run asks of its controller: follow ``reference`` from ``t0`` for ``duration``.

    The reference is cut into stride periods by the paper's key points (Eq. 17-18,
    :func:`controllers.planning.segment` with the stride length ``stride_length``);
    ``period_times`` are the period boundaries moved onto the control-tick grid (a
    period starts and ends on a tick). The key points and periods are part of the task,
    so every controller, the paper's or a plug-in, sees the same ones.
    """

    reference: Reference
    segmentation: Segmentation  # key points P_0..P_n
    period_times: np.ndarray  # (n + 1,) [s] period boundaries on the tick grid
    stride_length: float  # [m] reference stride length of Eq. 17
    ts: float  # [s] control period
    t0: float  # [s] time of the first tick
    duration: float  # [s]
    targets_at: str = "end"  # "end" (servo ramp, physics) | "start" (kinematic model)

    @property
    def n_periods(self) -> int:
        return len(self.period_times) - 1

    @property
    def n_ticks(self) -> int:
        return int(round(self.duration / self.ts))

    def period_at(self, t: float, hint: int = 0) -> int:
        """Index of the stride period the tick at ``t`` belongs to.

        Periods only move forward in a run: the search starts at ``hint`` (the period of
        the previous tick) and walks on; a tick counts as in period ``i + 1`` from half a
        tick before its boundary (boundaries lie on the grid).
        """
        i = max(hint, 0)
        times, last = self.period_times, self.n_periods - 1
        while i < last and times[i + 1] <= t + 0.5 * self.ts:
            i += 1
        return i

    def period_window(self, i: int) -> tuple[float, float]:
        """``(start, length)`` of period ``i`` [s]."""
        start = float(self.period_times[i])
        return start, float(self.period_times[i + 1] - self.period_times[i])

    def gamma(self, t: float, i: int) -> tuple[float, float]:
        """Gamma_B and its rate at ``t`` in period ``i`` (Eq. 2)."""
        start, length = self.period_window(i)
        g, gd = gamma_b(t - start, length)
        return float(g), float(gd)

    def period_and_gamma(self, t: float, hint: int = 0) -> tuple[int, float]:
        """``(period_at(t, hint), Gamma_B at t)``: what a tick's observation carries."""
        i = self.period_at(t, hint)
        return i, self.gamma(t, i)[0]


@runtime_checkable
class Controller(Protocol):
    """A controller that owns the control tick (joint level: it sends every joint)."""

    def reset(self, observation: Observation, task: Task) -> None: ...

    def act(self, observation: Observation) -> Action: ...
