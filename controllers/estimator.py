"""A pose estimator from what WelCH can measure: joint encoders, cup states and a gyro.

Leg odometry. A stance cup is fixed on the support, so its foot seen from the body moves
only because the body moves. Between two ticks, the feet that stood at both,
``f_prev`` and ``f_now`` (horizontal, body frame, from the encoders by forward
kinematics), satisfy ``f_prev = R(d_theta) f_now + d`` where ``(d, d_theta)`` is the body's
motion expressed in its previous frame; a least-squares rigid fit (2-D Kabsch) over two
or more feet gives it. The heading increment is blended with the gyro's
(``gyro_weight``: 0 = odometry alone, 1 = gyro alone); the gyro has a bias and noise, the
odometry slips with the cups. The pose is the composition of the increments from the
known start, so its error grows with the distance walked (dead reckoning); with fewer
than two common stance feet the last increment is repeated.

Heading from gravity and a gyro bias estimated at rest (:class:`HeadingFilter`). On a
support that is not horizontal, an accelerometer at rest measures the specific force
``-g`` in body coordinates, and its part in the body's plane points "up the surface":
against that direction's known angle in the support plane it gives the heading about the
normal outright (:func:`gravity_heading`), with an error of the accelerometer's in-plane
error over ``g sin(inclination)`` (on the floor it gives nothing). A two-state Kalman
filter on (heading, gyro bias) predicts the heading with the blended increment and
corrects it with that measurement, its variance growing as ``1 / sin^2`` of the
inclination. The gyro bias starts from a zero-rate update: while the robot stands before
it walks, the gyro's mean reading is its bias (:func:`zero_rate_bias`), a standard
initial alignment of strapdown inertial systems; on the wall the filter then also keeps
the bias observable while walking.

Twist drift of the stance cups (:class:`TwistDrift`, optional). A leg has no joint about
its cup's normal, so a stance cup turns on the support with its leg's azimuth (the body's
heading plus q1): every point of its lip slides. A contact that slides in one direction
offers no static friction in any other, so any tangential load then drags the cup along
at a rate set by the load: for a ring lip of radius ``r`` twisting at ``w`` and
translating at ``v``, Coulomb friction at each point opposes that point's slip, and the
net force is ``mu N rho(s)`` along ``v`` with ``s = v / (w r)`` and ``rho(s)`` the mean
of ``(s - sin p) / sqrt(1 - 2 s sin p + s^2)`` over the lip's angle ``p``
(:func:`ring_drift_ratio`; ``rho = s / 2`` for small ``s``). A cup carrying the tangential
load ``F_t`` therefore moves by ``r s |d alpha|`` along it per twist ``d alpha``, where
``rho(s) = F_t / (mu N)``; over a stance this does not depend on how long it lasts.
On a wall the load the estimator knows is gravity's share of each stance cup, ``m g
sin(inclination) / n_stance``, with ``N`` the cups' suction force (on a vertical wall the
legs' normal forces sum to zero); the twist is the change of heading plus q1. The
odometry then fits the body's motion to the feet moved by that drift instead of fixed
ones. What it does not model (the legs' internal forces, the load's uneven share) is
left as the odometry's error; on the floor gravity gives no load and nothing changes.

Vacuum weights (optional, ``seal_time``). A cup that has just landed holds with the
vacuum it has built so far, ``1 - exp(-held / seal_time)`` after ``held`` seconds of
contact with its valve open (:func:`vacuum_level`, the build-up of
``welch_sim/vacuum.py``), and its friction grows with its normal force: measured in
physics, the stance cups slide fastest in their first 0.15 s. The rigid fit then weights
each common stance cup by its vacuum level at the tick's start, so that where sealed
cups stand with landing ones (the double support of the handover) the sealed ones carry
the fit. Cups that all landed together keep equal weights: a slide common to all of them
moves the feet as the body would and no fit of the feet can tell the two apart.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.frames import compose, wrap_angle
from controllers.geometry import RobotGeometry


def rigid_fit_2d(src: np.ndarray, dst: np.ndarray, weights=None) -> tuple[np.ndarray, float]:
    """``(d, theta)`` minimising ``sum w_i |R(theta) src_i + d - dst_i|^2`` (2-D Kabsch;
    ``weights`` (n,) > 0, or None for equal ones)."""
    if weights is None:
        cs, cd = src.mean(axis=0), dst.mean(axis=0)
        a, b = src - cs, dst - cd
    else:
        w = np.asarray(weights, dtype=float)
        w = w / w.sum()
        cs, cd = w @ src, w @ dst
        a, b = (src - cs) * w[:, None], dst - cd
    s = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    c = float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    th = math.atan2(s, c)
    r = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    return cd - r @ cs, th


def _ring_ratio(s: np.ndarray, n: int = 720) -> np.ndarray:
    """rho(s): the net Coulomb friction of a ring lip (in units of mu N) along its
    translation, translating at ``s`` times the lip's twisting speed (module docstring)."""
    p = (np.arange(n) + 0.5) * (2.0 * math.pi / n)
    a = np.sin(p)[None, :]
    s = np.asarray(s, dtype=float)[:, None]
    return np.mean((s - a) / np.sqrt(1.0 - 2.0 * s * a + s * s), axis=1)


_S_TABLE = np.concatenate([np.linspace(0.0, 2.0, 401)[:-1], np.geomspace(2.0, 1e4, 400)])
_RHO_TABLE = _ring_ratio(_S_TABLE)


def ring_drift_ratio(rho) -> np.ndarray:
    """``s = v / (w r)``: the translation of a twisting ring lip, per rim speed, at which
    its net friction is ``rho`` (of ``mu N``, in [0, 1)); the inverse of the ring's
    ``rho(s)`` (module docstring), ``2 rho`` for small ``rho``. ``rho >= 1`` is clipped to
    just below 1 (the cup then slides whether it twists or not)."""
    r = np.clip(np.asarray(rho, dtype=float), 0.0, _RHO_TABLE[-1])
    return np.interp(r, _RHO_TABLE, _S_TABLE)


def vacuum_level(held, seal_time: float) -> np.ndarray:
    """The vacuum level in [0, 1) of cups that have touched with their valves open for
    ``held`` [s]: ``1 - exp(-held / seal_time)`` (``welch_sim/vacuum.py``'s build-up from
    the seal), what the odometry's vacuum weights take (module docstring)."""
    return -np.expm1(-np.asarray(held, dtype=float) / float(seal_time))


class TwistDrift:
    """The drift of twisting stance cups under a known tangential load (module docstring).

    Args:
        radius: [m] the cup lip's radius.
        friction: [-] the sliding friction coefficient mu.
        suction: [N] a holding cup's suction force (its normal force on average).
        weight_in_plane: (2,) [N] the robot's weight's part in the support plane, in the
            plane's coordinates (zero on the floor).
    """

    def __init__(self, radius: float, friction: float, suction: float, weight_in_plane):
        self.radius = float(radius)
        self.friction = float(friction)
        self.suction = float(suction)
        w = np.asarray(weight_in_plane, dtype=float).reshape(2)
        self.load = float(np.linalg.norm(w))
        self.direction = w / self.load if self.load > 0.0 else np.zeros(2)
        if not (self.radius > 0.0 and self.friction > 0.0 and self.suction > 0.0):
            raise ValueError(
                "controllers/estimator.py: TwistDrift needs radius, friction and suction > 0, "
                f"got {radius!r}, {friction!r}, {suction!r}"
            )

    def displacement(self, twist, n_stance: int) -> np.ndarray:
        """(n, 2) [m] in the plane: the drift of cups that twisted by ``twist`` (n,) [rad]
        while ``n_stance`` cups shared the load."""
        tw = np.abs(np.asarray(twist, dtype=float))
        if self.load == 0.0 or n_stance < 1:
            return np.zeros((tw.size, 2))
        rho = self.load / n_stance / (self.friction * self.suction)
        step = self.radius * float(ring_drift_ratio(rho)) * tw
        return step[:, None] * self.direction[None, :]


def gravity_heading(specific_force, up_in_plane, normal=(0.0, 0.0, 1.0)) -> tuple[float, float]:
    """The heading about the support normal from the accelerometer.

    ``specific_force`` (3,) is the accelerometer's reading in body coordinates [m/s^2]
    (at rest ``-g``: it points away from the ground); ``up_in_plane`` (2,) is the same
    force's part in the support plane's coordinates, known from the surface's
    orientation (``-g`` projected onto the plane: "up the wall"); ``normal`` (3,) is the
    support's normal in body coordinates (from the stance feet, :func:`stance_normal`).
    The heading is the angle of the body's x axis projected onto the plane; in the
    plane's basis made of that projection ``e1`` and ``e2 = n x e1`` the reading's
    in-plane part is ``R(theta)^T up_in_plane``, so ``theta`` is the angle between the
    two, exactly for any tilt of the body against the plane. Returns
    ``(theta in [-pi, pi), sin(inclination))``, the second being
    ``|up_in_plane| / |specific_force|``: how well-conditioned the heading is (0 on the
    floor, where ``theta`` means nothing).
    """
    f = np.asarray(specific_force, dtype=float)
    up = np.asarray(up_in_plane, dtype=float)
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    e1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    th = math.atan2(up[1], up[0]) - math.atan2(float(f @ e2), float(f @ e1))
    norm = float(np.linalg.norm(f))
    return float(wrap_angle(th)), (float(np.linalg.norm(up)) / norm if norm > 0.0 else 0.0)


def stance_normal(feet, stance):
    """The support's unit normal in body coordinates from three or more stance feet
    (3-D, body frame, by forward kinematics): the least-squares plane through them,
    turned towards the body (+z). None with fewer than three."""
    p = np.asarray(feet, dtype=float)[np.asarray(stance, dtype=bool)]
    if len(p) < 3:
        return None
    _, _, vt = np.linalg.svd(p - p.mean(axis=0))
    n = vt[2]
    return -n if n[2] < 0.0 else n


def zero_rate_bias(rates) -> tuple[float, float]:
    """Zero-rate update: the gyro's readings (n,) [rad/s] while the robot stands still
    (the true rate is 0) give its bias as their mean, with the variance of that mean
    (the sample variance over n). Returns ``(bias, variance)``."""
    r = np.asarray(rates, dtype=float)
    if r.size < 2:
        raise ValueError("a zero-rate update needs at least two gyro readings")
    return float(r.mean()), float(r.var(ddof=1) / r.size)


class HeadingFilter:
    """Kalman filter on ``x = (theta, b)``: the heading and the gyro's bias.

    Predict with the increment ``(1 - w) d_odo + w (gyro - b) dt`` (``F = [[1, -w dt],
    [0, 1]]``, process noise ``theta_step_var`` per tick on the heading, the bias a slow
    random walk of ``bias_step_var`` per tick); correct with a heading measurement of
    variance ``var`` (:func:`gravity_heading`, the innovation wrapped).
    """

    def __init__(
        self,
        theta: float,
        bias: float,
        bias_var: float,
        theta_step_var: float,
        bias_step_var: float,
    ):
        self.x = np.array([float(theta), float(bias)])
        self.p = np.diag([0.0, float(bias_var)])  # the start heading is known
        self.q = np.diag([float(theta_step_var), float(bias_step_var)])

    @property
    def theta(self) -> float:
        return float(self.x[0])

    @property
    def bias(self) -> float:
        return float(self.x[1])

    def predict(self, d_odo: float, gyro_rate: float, dt: float, w: float) -> float:
        """Advance one tick; returns the heading increment used."""
        dth = (1.0 - w) * d_odo + w * (float(gyro_rate) - self.x[1]) * dt
        f = np.array([[1.0, -w * dt], [0.0, 1.0]])
        self.x[0] += dth
        self.p = f @ self.p @ f.T + self.q
        return float(dth)

    def correct(self, theta_measured: float, var: float) -> None:
        """A heading measurement [rad] of variance ``var`` [rad^2]."""
        innovation = float(wrap_angle(float(theta_measured) - self.x[0]))
        s = self.p[0, 0] + float(var)
        k = self.p[:, 0] / s
        self.x += k * innovation
        self.p = self.p - np.outer(k, self.p[0])


class LegOdometry:
    """Dead-reckoned plane pose from encoders, stance flags and a gyro (module docstring).

    With a ``heading_filter`` the heading increment comes from it (bias-corrected) and a
    heading measurement (``update``'s ``heading``) corrects the pose's heading; without,
    the increment is the plain blend.
    """

    def __init__(
        self,
        geom: RobotGeometry,
        pose,
        gyro_weight: float = 0.5,
        heading_filter: HeadingFilter | None = None,
        drift: TwistDrift | None = None,
        seal_time: float | None = None,
    ):
        self.geom = geom
        self.drift = drift
        self.seal_time = None if seal_time is None else float(seal_time)
        if self.seal_time is not None and not self.seal_time > 0.0:
            raise ValueError(
                f"controllers/estimator.py: LegOdometry seal_time must be > 0 s, got {seal_time!r}"
            )
        self._held = np.zeros(6)  # [s] how long each cup has been in stance
        self.gyro_weight = float(gyro_weight)
        self.pose = np.asarray(pose, dtype=float).copy()
        self.filter = heading_filter
        self._feet = None
        self._stance = None
        self._q1 = None
        self._last = (np.zeros(2), 0.0)

    def update(self, joints, stance, gyro_rate: float, dt: float, heading=None) -> np.ndarray:
        """One tick: the joints (24,) [rad], stance flags (6,), the gyro's rate about the
        support normal [rad/s] over the tick of ``dt`` [s]; ``heading`` an optional
        ``(theta [rad], variance [rad^2])`` measurement (with a filter). Returns the pose
        (3,)."""
        q = np.asarray(joints, dtype=float).reshape(6, 4)
        feet = self.geom.foot_in_body(q)[:, :2]
        stance = np.asarray(stance, dtype=bool)
        w_fit = None
        if self.seal_time is not None:
            held_before = self._held
            self._held = np.where(stance, self._held + dt, 0.0)
        if self._feet is not None:
            common = stance & self._stance
            if np.count_nonzero(common) >= 2:
                if self.seal_time is not None:
                    w_fit = vacuum_level(held_before[common], self.seal_time)
                d, dth = rigid_fit_2d(feet[common], self._feet[common], w_fit)
                if self.drift is not None:
                    d, dth = self._fit_with_drift(feet, q[:, 0], common, dth, w_fit)
                self._last = (d, dth)
            d, dth = self._last
            w = self.gyro_weight
            if self.filter is None:
                dth = (1.0 - w) * dth + w * float(gyro_rate) * dt
            else:
                dth = self.filter.predict(dth, gyro_rate, dt, w)
            self.pose = compose(self.pose, np.array([d[0], d[1], dth]))
        if self.filter is not None:
            if heading is not None:
                self.filter.correct(heading[0], heading[1])
            self.pose[2] = self.filter.theta
        self._feet, self._stance, self._q1 = feet, stance, q[:, 0].copy()
        return self.pose.copy()

    def _fit_with_drift(self, feet, q1, common, dth, weights=None):
        """The rigid fit to the previous feet moved by their twist drift: a cup's twist is
        the body's turn (``dth``, the fit without drift) plus its q1's change; the drift
        (plane frame) is seen from the previous body frame."""
        twist = dth + (q1[common] - self._q1[common])
        moved = self.drift.displacement(twist, int(np.count_nonzero(self._stance)))
        c, s_ = math.cos(self.pose[2]), math.sin(self.pose[2])
        in_body = moved @ np.array([[c, -s_], [s_, c]])  # R(theta_prev)^T applied to rows
        return rigid_fit_2d(feet[common], self._feet[common] + in_body, weights)
