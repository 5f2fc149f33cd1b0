"""Reference trajectories z_r(t) = (X_r, Y_r, Theta_r) for the tracking controller (Sec. 5).

Every reference shares one interface (:class:`Reference`): ``t_start``/``t_end`` [s],
``directed`` (heading along the path or fixed) and the vectorised
``sample(t) -> (pose, velocity)`` with ``pose[..., :] = (X, Y, Theta)`` [m, m, rad] and
``velocity`` its time derivative [m/s, m/s, rad/s]. Theta is continuous (unwrapped)
along time wherever the reference itself is continuous. Outside
``[t_start, t_end]`` a reference holds its end pose with zero velocity.

Concrete references: the paper's composite trajectory (Eq. 21), a line, a circle, a
figure eight, a polyline of waypoints and a CSV file; :func:`reference_from_config`
builds any of them from a TOML table.
"""

from __future__ import annotations

import abc
import csv
import math
import re
from array import array
from pathlib import Path

import numpy as np

from controllers.exceptions import TrajectoryError
from controllers.frames import wrap_angle
from controllers.messages import not_one_of, unknown_key


def _hold(t, t_start, t_end):
    """Clip time into the reference's span; also return where it was inside."""
    t = np.asarray(t, dtype=float)
    inside = (t >= t_start) & (t <= t_end)
    return np.clip(t, t_start, t_end), inside


class Reference(abc.ABC):
    """A planar body reference z_r(t) = (X, Y, Theta).

    Attributes:
        t_start: first time of the reference [s].
        t_end: last time of the reference [s].
        directed: True when Theta follows the direction of travel, False when the
            heading is prescribed independently of the path.
    """

    t_start: float = 0.0  # [s]
    t_end: float = 0.0  # [s]
    directed: bool = True

    @abc.abstractmethod
    def _sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose and velocity at times already clipped into ``[t_start, t_end]``."""

    def sample(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Pose and velocity at ``t``.

        Args:
            t: time [s], any shape (...).

        Returns:
            ``(pose, velocity)``, each of shape (..., 3): (X, Y, Theta) [m, m, rad] and
            (Xdot, Ydot, Thetadot) [m/s, m/s, rad/s]. Outside ``[t_start, t_end]`` the
            pose is held at the nearest end and the velocity is zero.
        """
        tc, inside = _hold(t, self.t_start, self.t_end)
        pose, vel = self._sample(tc)
        return pose, np.where(inside[..., None], vel, 0.0)

    @property
    def duration(self) -> float:
        """``t_end - t_start`` [s]."""
        return self.t_end - self.t_start

    def pose(self, t) -> np.ndarray:
        """Pose (..., 3) at ``t`` (see :meth:`sample`)."""
        return self.sample(t)[0]


# ---------------------------------------------------------------------------------------
# The paper's composite trajectory (Eq. 21)
# ---------------------------------------------------------------------------------------
class PaperReference(Reference):
    """Eq. 21, 0-50 s.

    * ``0 <= t <= 30``: X = 0.15 t, Y = 1.5 cos(pi t / 15), Theta = atan2(Ydot, Xdot)
      (directed; Xdot = 0.15 > 0, so Theta stays in (-pi/2, pi/2) and is continuous).
    * ``30 < t <= 40``: X = X(30) + 0.30 (t - 30), Y = Y(30), Theta = 0.
    * ``40 < t <= 50``: X = X(40), Y = Y(40) - 0.25 (t - 40), Theta = 0.

    At t = 30 the heading does not jump in value: Ydot(30) = -0.1 pi sin(2 pi) = 0, so
    atan2(Ydot, Xdot) = 0 on both sides. Its rate does jump, from
    Ydd/Xdot = -1.5 (pi/15)^2 / 0.15 ~ -0.44 rad/s to 0, and Xdot jumps from 0.15 to
    0.30 m/s. At t = 40 the velocity turns from (0.30, 0) to (0, -0.25) m/s with the
    heading held at 0 (the last leg is walked sideways). Boundary instants belong to
    the earlier piece, as Eq. 21 writes them.
    """

    directed = True  # along the path on the first (and longest) piece

    def __init__(self) -> None:
        self.t_start = 0.0
        self.t_end = 50.0
        self._x30 = 0.15 * 30.0
        self._y30 = 1.5 * math.cos(math.pi * 30.0 / 15.0)
        self._x40 = self._x30 + 0.30 * 10.0
        self._y40 = self._y30

    def _sample(self, t):
        w = math.pi / 15.0
        # piece 1
        x1, y1 = 0.15 * t, 1.5 * np.cos(w * t)
        xd1, yd1 = np.full_like(t, 0.15), -1.5 * w * np.sin(w * t)
        ydd1 = -1.5 * w * w * np.cos(w * t)
        th1 = np.arctan2(yd1, xd1)
        thd1 = (xd1 * ydd1) / (xd1**2 + yd1**2)  # Xdd = 0
        # piece 2
        x2, y2 = self._x30 + 0.30 * (t - 30.0), np.full_like(t, self._y30)
        # piece 3
        x3, y3 = np.full_like(t, self._x40), self._y40 - 0.25 * (t - 40.0)
        p1, p2 = t <= 30.0, (t > 30.0) & (t <= 40.0)
        zero = np.zeros_like(t)
        x = np.where(p1, x1, np.where(p2, x2, x3))
        y = np.where(p1, y1, np.where(p2, y2, y3))
        th = np.where(p1, th1, 0.0)
        xd = np.where(p1, xd1, np.where(p2, 0.30, 0.0))
        yd = np.where(p1, yd1, np.where(p2, 0.0, -0.25))
        thd = np.where(p1, thd1, zero)
        return np.stack([x, y, th], -1), np.stack([xd, yd, thd], -1)


# ---------------------------------------------------------------------------------------
# Analytic shapes
# ---------------------------------------------------------------------------------------
def _vec2(value, name: str, source: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise TrajectoryError(f"{source}.{name}: must be [x, y] in m, got {value!r}")
    return a


def _positive(value, name: str, source: str, unit: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise TrajectoryError(f"{source}.{name}: must be > 0 {unit}, got {value!r}")
    return v


def _finite(value, name: str, source: str, unit: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise TrajectoryError(f"{source}.{name}: must be finite {unit}, got {value!r}")
    return v


class LineReference(Reference):
    """Straight line at constant velocity: ``p(t) = start + velocity t``, 0 <= t <= duration.

    Args:
        start: start position [m] (2,).
        velocity: constant velocity [m/s] (2,), not zero when ``heading`` is None.
        heading: fixed heading [rad] (undirected); None = along the velocity (directed).
        duration: length in time [s].
    """

    def __init__(
        self,
        start,
        velocity,
        heading: float | None = None,
        duration: float = 10.0,
        source: str = "reference",
    ) -> None:
        self.start = _vec2(start, "start", source)
        self.velocity = _vec2(velocity, "velocity", source)
        self.t_start, self.t_end = 0.0, _positive(duration, "duration", source, "s")
        self.directed = heading is None
        if self.directed:
            if np.hypot(*self.velocity) == 0.0:
                raise TrajectoryError(
                    f"{source}.velocity: must be non-zero when no 'heading' is given"
                )
            self.heading = float(np.arctan2(self.velocity[1], self.velocity[0]))
        else:
            self.heading = _finite(heading, "heading", source, "rad")

    def _sample(self, t):
        xy = self.start + t[..., None] * self.velocity
        th = np.full(t.shape + (1,), self.heading)
        vel = np.broadcast_to(np.append(self.velocity, 0.0), t.shape + (3,))
        return np.concatenate([xy, th], -1), vel.copy()


class CircleReference(Reference):
    """Circle at constant angular rate.

    ``p(t) = center + radius (cos phi, sin phi)``, ``phi = phase + s 2 pi t / period`` with
    s = +1 (counter-clockwise) or -1 (``clockwise``). Directed: Theta = phi + s pi/2
    (tangent, continuous). Undirected: Theta = ``heading``.

    Args:
        center: [m] (2,). radius: [m] (> 0). period: time of one lap [s] (> 0).
        duration: [s] (> 0). directed: heading along the path.
        phase: phi at t = 0 [rad]. heading: fixed heading when undirected [rad].
        clockwise: direction of travel.
    """

    def __init__(
        self,
        center=(0.0, 0.0),
        radius: float = 1.0,
        period: float = 20.0,
        duration: float = 20.0,
        directed: bool = True,
        phase: float = 0.0,
        heading: float = 0.0,
        clockwise: bool = False,
        source: str = "reference",
    ) -> None:
        self.center = _vec2(center, "center", source)
        self.radius = _positive(radius, "radius", source, "m")
        self.period = _positive(period, "period", source, "s")
        self.t_start, self.t_end = 0.0, _positive(duration, "duration", source, "s")
        self.directed = bool(directed)
        self.phase = _finite(phase, "phase", source, "rad")
        self.heading = _finite(heading, "heading", source, "rad")
        self.sign = -1.0 if clockwise else 1.0

    def _sample(self, t):
        w = self.sign * 2.0 * np.pi / self.period
        phi = self.phase + w * t
        c, s = np.cos(phi), np.sin(phi)
        x, y = self.center[0] + self.radius * c, self.center[1] + self.radius * s
        xd, yd = -self.radius * w * s, self.radius * w * c
        if self.directed:
            th, thd = phi + self.sign * np.pi / 2.0, np.full_like(t, w)
        else:
            th, thd = np.full_like(t, self.heading), np.zeros_like(t)
        return np.stack([x, y, th], -1), np.stack([xd, yd, thd], -1)


class FigureEightReference(Reference):
    """Figure eight (lemniscate of Gerono), starting at its crossing point.

    ``X = cx + a sin(w t)``, ``Y = cy + b sin(2 w t)``, ``w = 2 pi / period``. The tangent
    of this curve never points into the sector of directions strictly between
    ``atan(2b/a)`` and ``pi - atan(2b/a)``, so the directed heading is the tangent
    angle wrapped about -pi/2, which is continuous without any unwrapping state.

    Args:
        center: crossing point [m] (2,). half_width: a [m]. half_height: b [m].
        period: time of one full eight [s]. duration: [s].
        directed: heading along the path; otherwise ``heading`` [rad].
    """

    def __init__(
        self,
        center=(0.0, 0.0),
        half_width: float = 1.0,
        half_height: float = 0.5,
        period: float = 40.0,
        duration: float = 40.0,
        directed: bool = True,
        heading: float = 0.0,
        source: str = "reference",
    ) -> None:
        self.center = _vec2(center, "center", source)
        self.a = _positive(half_width, "half_width", source, "m")
        self.b = _positive(half_height, "half_height", source, "m")
        self.period = _positive(period, "period", source, "s")
        self.t_start, self.t_end = 0.0, _positive(duration, "duration", source, "s")
        self.directed = bool(directed)
        self.heading = _finite(heading, "heading", source, "rad")

    def _sample(self, t):
        w = 2.0 * np.pi / self.period
        a, b = self.a, self.b
        x = self.center[0] + a * np.sin(w * t)
        y = self.center[1] + b * np.sin(2.0 * w * t)
        xd, yd = a * w * np.cos(w * t), 2.0 * b * w * np.cos(2.0 * w * t)
        xdd, ydd = -a * w * w * np.sin(w * t), -4.0 * b * w * w * np.sin(2.0 * w * t)
        if self.directed:
            raw = np.arctan2(yd, xd)
            th = -np.pi / 2.0 + wrap_angle(raw + np.pi / 2.0)
            thd = (xd * ydd - yd * xdd) / (xd**2 + yd**2)
        else:
            th, thd = np.full_like(t, self.heading), np.zeros_like(t)
        return np.stack([x, y, th], -1), np.stack([xd, yd, thd], -1)


def _unwrap_steps(angles: np.ndarray) -> np.ndarray:
    """Make a sequence of headings continuous by taking every step as the shortest turn."""
    d = np.diff(angles)
    d = wrap_angle(d)
    return np.concatenate([angles[:1], angles[0] + np.cumsum(d)])


class _Sampled(Reference):
    """Piecewise-linear interpolation of knots (t_k, X_k, Y_k, Theta_k)."""

    def _init_knots(self, t, x, y, th) -> None:
        self._t, self._x, self._y, self._th = t, x, y, th
        self.t_start, self.t_end = float(t[0]), float(t[-1])

    def _sample(self, t):
        k = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, self._t.size - 2)
        t0, t1 = self._t[k], self._t[k + 1]
        h = t1 - t0
        f = (t - t0) / h
        out, rate = [], []
        for arr in (self._x, self._y, self._th):
            a0, a1 = arr[k], arr[k + 1]
            out.append(a0 + f * (a1 - a0))
            rate.append((a1 - a0) / h)
        return np.stack(out, -1), np.stack(rate, -1)


class PolylineReference(_Sampled):
    """Waypoints walked at constant speed.

    Directed: Theta is the direction of the current segment; it turns at a waypoint
    instantly (a step, taken as the shortest turn so Theta stays unwrapped), and its
    rate is 0 everywhere. Undirected: Theta = ``heading`` throughout. A waypoint belongs
    to the segment that ends there.

    Args:
        waypoints: (n, 2) positions [m], n >= 2, consecutive points distinct.
        speed: path speed [m/s] (> 0).
        directed: heading along the path.
        heading: fixed heading when undirected [rad].
    """

    def __init__(
        self,
        waypoints,
        speed: float,
        directed: bool = True,
        heading: float = 0.0,
        source: str = "reference",
    ) -> None:
        try:
            w = np.asarray(waypoints, dtype=float)
        except (TypeError, ValueError):
            w = np.zeros((0,))
        if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 2 or not np.all(np.isfinite(w)):
            raise TrajectoryError(
                f"{source}.waypoints: must be a list of >= 2 finite [x, y] pairs in m"
            )
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        if np.any(seg <= 0.0):
            k = int(np.argmax(seg <= 0.0))
            raise TrajectoryError(
                f"{source}.waypoints: has equal consecutive points at indices {k} and {k + 1}"
            )
        self.speed = _positive(speed, "speed", source, "m/s")
        self.directed = bool(directed)
        self.heading = _finite(heading, "heading", source, "rad")
        self.waypoints = w
        t = np.concatenate([[0.0], np.cumsum(seg) / self.speed])
        self._seg_heading = _unwrap_steps(np.arctan2(np.diff(w[:, 1]), np.diff(w[:, 0])))
        self._init_knots(t, w[:, 0], w[:, 1], np.zeros_like(t))

    def _sample(self, t):
        pose, vel = super()._sample(t)
        if self.directed:
            k = np.clip(np.searchsorted(self._t, t, side="left") - 1, 0, self._t.size - 2)
            th = self._seg_heading[k]
        else:
            th = np.full(t.shape, self.heading)
        pose[..., 2] = th
        vel[..., 2] = 0.0
        return pose, vel


class CsvReference(_Sampled):
    """A reference read from a CSV file with header columns ``t,x,y[,theta]``.

    Values are interpolated linearly between rows (velocity piecewise constant). Without
    a ``theta`` column the heading follows the path tangent (``directed``): at each row
    the direction of the central difference of (x, y), carried over from the previous
    row where the path stands still, unwrapped. A given ``theta`` column is unwrapped
    (undirected). Extra columns are ignored; lines starting with ``#`` are comments.
    """

    REQUIRED = ("t", "x", "y")

    def __init__(self, t, x, y, theta=None) -> None:
        t, x, y = (np.asarray(a, dtype=float) for a in (t, x, y))
        self.directed = theta is None
        if theta is None:
            th = _path_heading(t, x, y)
        else:
            th = np.unwrap(np.asarray(theta, dtype=float))
        self._init_knots(t, x, y, th)

    #: Data rows a file may hold (28 h at 100 Hz; 8 bytes per value once read): a longer
    #: file is refused rather than read into memory; crop it to the run.
    MAX_ROWS = 10_000_000

    @classmethod
    def from_file(cls, path: str | Path, max_rows: int | None = None) -> CsvReference:
        """Read and validate a CSV reference (UTF-8; a leading byte-order mark is dropped).

        The file is read row by row into float arrays, so its text is never held whole.

        Raises:
            TrajectoryError: unreadable, empty or non-UTF-8 file, missing columns, a
                value that is not a plain decimal number (``1_0`` is refused, although
                Python's ``float`` reads it as 10) or is NaN/inf, non-increasing time,
                fewer than two rows or more than ``max_rows`` (default :attr:`MAX_ROWS`);
                the one-line message names the file and the row (line number in the
                file).
        """
        path = Path(path)
        limit = cls.MAX_ROWS if max_rows is None else int(max_rows)
        try:
            with open(path, encoding="utf-8-sig", newline="") as fh:
                return cls._read(path, fh, limit)
        except UnicodeDecodeError as exc:
            raise TrajectoryError(
                f"{path}: cannot be read (not UTF-8 text: {exc.reason} at byte {exc.start})"
            ) from None
        except OSError as exc:
            raise TrajectoryError(f"{path}: cannot be read ({exc.strerror})") from None

    @classmethod
    def _read(cls, path: Path, fh, limit: int) -> CsvReference:
        lines = (
            (n, ln) for n, ln in enumerate(fh, 1) if ln.strip() and not ln.lstrip().startswith("#")
        )
        first = next(lines, None)
        if first is None:
            raise TrajectoryError(f"{path}: is empty; expected a header 't,x,y[,theta]' and rows")
        hline, hrow = first[0], next(csv.reader([first[1]]))
        header = [h.strip().lower() for h in hrow]
        missing = [c for c in cls.REQUIRED if c not in header]
        if missing:
            raise TrajectoryError(
                f"{path}: row {hline} (header) lacks column(s) {', '.join(missing)}; "
                f"required t, x, y, optional theta, got {', '.join(header)}"
            )
        cols = {c: header.index(c) for c in (*cls.REQUIRED, "theta") if c in header}
        data = {c: array("d") for c in cols}
        t_col = data["t"]
        for lineno, line in lines:
            if len(t_col) >= limit:
                raise TrajectoryError(
                    f"{path}: has more than {limit} data rows; allowed <= {limit} "
                    "(crop the reference to the run)"
                )
            row = next(csv.reader([line]))
            for c, j in cols.items():
                if j >= len(row):
                    raise TrajectoryError(f"{path}: row {lineno} has no value in column '{c}'")
                data[c].append(_csv_number(path, lineno, c, row[j]))
            if len(t_col) >= 2 and not t_col[-1] > t_col[-2]:
                raise TrajectoryError(
                    f"{path}: row {lineno} time {t_col[-1]!r} s is not greater than the "
                    f"previous row's {t_col[-2]!r} s (time must increase strictly)"
                )
        n = len(t_col)
        if n < 2:
            raise TrajectoryError(f"{path}: has {n} data row(s); at least 2 are required")
        arrays = {c: np.frombuffer(v, dtype=float) for c, v in data.items()}
        return cls(arrays["t"], arrays["x"], arrays["y"], arrays.get("theta"))


_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(inf|infinity|nan)", re.I)


def is_decimal(text: str) -> bool:
    """Whether ``text`` is a plain decimal number (``float`` also takes ``1_0`` and
    surrounding whitespace; a CSV cell or a command-line value must not)."""
    return _DECIMAL.fullmatch(text) is not None


def _csv_number(path: Path, lineno: int, column: str, text: str) -> float:
    """A CSV cell as a float: a plain decimal number (no ``_`` separators, no hex)."""
    cell = text.strip()
    if not _DECIMAL.fullmatch(cell):
        raise TrajectoryError(f"{path}: row {lineno} column '{column}' is not a number ({cell!r})")
    v = float(cell)
    if not math.isfinite(v):
        raise TrajectoryError(f"{path}: row {lineno} column '{column}' must be finite, got {cell}")
    return v


def _path_heading(t, x, y) -> np.ndarray:
    """Heading along the path at the knots (central differences, held where still)."""
    dx, dy = np.gradient(x, t), np.gradient(y, t)
    moving = np.hypot(dx, dy) > 1e-12
    if not np.any(moving):
        return np.zeros_like(t)
    raw = np.arctan2(dy, dx)
    idx = np.where(moving, np.arange(t.size), 0)
    idx = np.maximum.accumulate(idx)  # last moving knot at or before k
    first = int(np.argmax(moving))
    idx[:first] = first
    return np.unwrap(raw[idx])


# ---------------------------------------------------------------------------------------
# Construction from a TOML table
# ---------------------------------------------------------------------------------------
_KEYS = {
    "paper": ((), ()),
    "line": (("start", "velocity", "duration"), ("heading",)),
    "circle": (
        ("radius", "period", "duration"),
        ("center", "directed", "phase", "heading", "clockwise"),
    ),
    "figure_eight": (
        ("period", "duration"),
        ("size", "half_width", "half_height", "center", "directed", "heading"),
    ),
    "polyline": (("waypoints", "speed"), ("directed", "heading")),
    "csv": (("path",), ()),
}


def reference_from_config(
    cfg: dict, base_dir: Path | None = None, source: str = "reference"
) -> Reference:
    """Build a reference from a TOML table such as ``{type = "circle", radius = 1.0, ...}``.

    Types and keys (required; optional):

    * ``paper``: none (Eq. 21).
    * ``line``: start, velocity, duration; heading.
    * ``circle``: radius, period, duration; center, directed, phase, heading, clockwise.
    * ``figure_eight``: period, duration and either size = [width, height] (the
      bounding box of the whole eight, so half_width = width/2, half_height =
      height/2) or half_width and half_height; center, directed, heading.
    * ``polyline``: waypoints, speed; directed, heading.
    * ``csv``: path (relative to ``base_dir`` unless absolute).

    Any type also takes ``time_scale`` (default 1): the same path run ``time_scale``
    times slower, ``z(t) = base(t0 + (t - t0) / time_scale)`` from its first instant t0
    (so it lasts ``time_scale`` times longer; below 1 it runs faster).

    Args:
        cfg: the table.
        base_dir: directory of the file the table came from (for ``csv`` paths).
        source: name of the table's origin used in error messages.

    Raises:
        TrajectoryError: unknown type, unknown or missing key, or a bad value (one line
            naming the key and the allowed values).
    """
    if not isinstance(cfg, dict):
        raise TrajectoryError(f"{source}: must be a table with a 'type' key")
    if "time_scale" in cfg:
        return _time_scaled(cfg, base_dir, source)
    kind = cfg.get("type")
    if kind not in _KEYS:
        raise TrajectoryError(f"{source}.type: {not_one_of(kind, _KEYS)}")
    required, optional = _KEYS[kind]
    allowed = ("type", *required, *optional, "time_scale")
    for key in cfg:
        if key not in allowed:
            raise TrajectoryError(
                f"{source}.{key}: {unknown_key(key, allowed, context=f' for type {kind!r}')}"
            )
    for key in required:
        if key not in cfg:
            raise TrajectoryError(f"{source}.{key}: is required for type '{kind}'")
    for key in ("directed", "clockwise"):
        if key in cfg and not isinstance(cfg[key], bool):
            raise TrajectoryError(f"{source}.{key}: must be true or false, got {cfg[key]!r}")
    args = {k: v for k, v in cfg.items() if k != "type"}
    for key, val in args.items():
        if key in (
            "directed",
            "clockwise",
            "path",
            "waypoints",
            "start",
            "velocity",
            "center",
            "size",
        ):
            continue
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise TrajectoryError(f"{source}.{key}: must be a number, got {val!r}")
    for key in ("start", "velocity", "center", "size"):
        if key in args:
            val = args[key]
            if (
                not isinstance(val, list)
                or len(val) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in val)
            ):
                raise TrajectoryError(f"{source}.{key}: must be [x, y] in m, got {val!r}")
    if kind == "paper":
        return PaperReference()
    if kind == "line":
        return LineReference(source=source, **args)
    if kind == "circle":
        return CircleReference(source=source, **args)
    if kind == "figure_eight":
        has_half = "half_width" in args or "half_height" in args
        if ("size" in args) == has_half or (
            has_half and len({"half_width", "half_height"} & set(args)) != 2
        ):
            raise TrajectoryError(
                f"{source}.size: is required for type 'figure_eight', or both half_width and "
                "half_height instead (not both forms)"
            )
        if "size" in args:
            w, h = args.pop("size")
            args["half_width"], args["half_height"] = 0.5 * w, 0.5 * h
        return FigureEightReference(source=source, **args)
    if kind == "polyline":
        wp = args["waypoints"]
        ok = isinstance(wp, list) and all(
            isinstance(p, list)
            and len(p) == 2
            and all(not isinstance(v, bool) and isinstance(v, (int, float)) for v in p)
            for p in wp
        )
        if not ok:
            raise TrajectoryError(
                f"{source}.waypoints: must be a list of [x, y] pairs in m, got {wp!r}"
            )
        return PolylineReference(source=source, **args)
    # csv
    p = args["path"]
    if not isinstance(p, str) or not p:
        raise TrajectoryError(f"{source}.path: must be a file path string, got {p!r}")
    path = Path(p)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return CsvReference.from_file(path)


TIME_SCALE_MAX = 100.0  # [-] the largest time_scale a [reference] table takes


def _time_scaled(cfg: dict, base_dir, source: str) -> Reference:
    """The reference of ``cfg`` without its ``time_scale`` key, run that many times slower."""
    k = cfg["time_scale"]
    if (
        isinstance(k, bool)
        or not isinstance(k, (int, float))
        or not (math.isfinite(k) and 0.0 < k <= TIME_SCALE_MAX)
    ):
        raise TrajectoryError(
            f"{source}.time_scale: must be a number > 0 and <= {TIME_SCALE_MAX:g}, got {k!r}"
        )
    base = reference_from_config(
        {key: v for key, v in cfg.items() if key != "time_scale"}, base_dir, source
    )
    if k == 1:
        return base
    knots = np.array([base.t_start, base.t_end], dtype=float)
    return RetimedReference(base, base.t_start + k * (knots - base.t_start), knots)


class RetimedReference(Reference):
    """A reference run slower: ``z(t) = base(tau(t))`` with ``tau`` piecewise linear.

    ``times`` are the instants at which the retimed reference reaches ``base_times`` of
    the base (both increasing, the same first instant), so between two knots it moves
    along the base at the constant rate ``dtau/dt``; the velocity is scaled by it.
    Used where the servos cannot follow the reference's own timing
    (:func:`controllers.servo.retime_for_servos`).
    """

    def __init__(self, base: Reference, times, base_times) -> None:
        self.base = base
        self.times = np.asarray(times, dtype=float)
        self.base_times = np.asarray(base_times, dtype=float)
        self.t_start = float(self.times[0])
        self.t_end = float(self.times[-1])
        self.directed = base.directed

    def _sample(self, t):
        tau = np.interp(t, self.times, self.base_times)
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        rate = np.diff(self.base_times)[k] / np.diff(self.times)[k]
        pose, vel = self.base.sample(tau)
        return pose, vel * np.asarray(rate)[..., None]
