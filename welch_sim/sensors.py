"""Realistic sensing (``[physics] sensing = "realistic"``): encoders, an IMU, leg odometry.

The controller then gets the pose of :class:`controllers.estimator.LegOdometry` instead
of the simulator's: joint angles quantised to the servos' encoder resolution (PH54 series,
1,003,846 pulses per revolution, ROBOTIS e-Manual), the cups touching with their valves
open as the stance set, and the IMU (values of a MEMS IMU of the BMI088 class after
calibration):

* a gyro rate about the support normal with a constant bias and white noise (the BMI088
  data sheet's noise density of 0.014 deg/s/sqrt(Hz) over a 50 Hz bandwidth gives
  0.0017 rad/s per 10 ms sample; the residual bias of 0.002 rad/s is assumed);
* an accelerometer: MuJoCo's ``imu_accel`` (the specific force, the body's own
  acceleration included) averaged over the tick as the IMU's low-pass filter does, plus
  white noise of 160 ug/sqrt(Hz) (the BMI088 class's noise density) over a 40 Hz
  bandwidth, 0.0099 m/s^2 per sample and axis, and a constant residual bias of 5 mg per
  axis (assumed, as the gyro's: a quarter of a MEMS accelerometer's raw zero-g offset
  of about +-20 mg, what a calibration at installation leaves over a temperature span).

The heading filter (:class:`controllers.estimator.HeadingFilter`) starts with a zero-rate
update over the stand before the run (``[physics] settle``: the robot stands with its
cups on) and, on a support that is not horizontal, takes the heading from gravity in the
accelerometer. The stand's gyro readings are drawn as the reading's model gives them: its
true mean rate is the rotation while standing over the stand's duration (the mean of the
true rate is all a zero-rate update uses), plus the bias, plus the white noise of as many
samples as the stand has ticks. The estimator's error against the true pose is recorded
and summarised.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.estimator import (
    HeadingFilter,
    LegOdometry,
    TwistDrift,
    gravity_heading,
    stance_normal,
    zero_rate_bias,
)

ENCODER_STEP = 2.0 * math.pi / 1_003_846  # [rad] PH54 encoder resolution
G0 = 9.80665  # [m/s^2] standard gravity (1 g)


@dataclasses.dataclass(frozen=True)
class SensorModel:
    gyro_bias: float = 0.002  # [rad/s] residual bias about the support normal (assumed)
    gyro_noise: float = 0.0017  # [rad/s] standard deviation per control tick
    encoder_step: float = ENCODER_STEP  # [rad]
    gyro_weight: float = 1.0  # [-] share of the gyro in the heading increment
    # Accelerometer: 160e-6 g/sqrt(Hz) * sqrt(40 Hz) per sample and axis; residual bias.
    accel_noise: float = 160e-6 * G0 * math.sqrt(40.0)  # [m/s^2]
    accel_bias: tuple = (5e-3 * G0, -5e-3 * G0, 5e-3 * G0)  # [m/s^2] body x, y, z
    # The estimator's models (not sensor values). The in-plane specific force beyond
    # gravity while walking (the body's own acceleration), as a white error per tick:
    # measured, the noise-free accelerometer's heading on realistic_wall scatters by
    # 0.021-0.024 rad per tick about the true one (0.21-0.24 m/s^2 at 1 g in-plane).
    accel_motion: float = 0.25  # [m/s^2]
    # The heading increment's error per tick beyond the gyro's noise (the odometry's
    # slip), and the bias's random walk per tick.
    heading_step_noise: float = 2e-4  # [rad]
    bias_step_noise: float = 1e-6  # [rad/s]
    # Below this sin(inclination) the gravity heading is not used (the floor).
    min_inclination_sin: float = 0.05  # [-]
    zero_rate_update: bool = True  # estimate the gyro bias over the stand
    gravity_heading: bool = True  # correct the heading with gravity


class RealisticSensing:
    """Turns the plant's true measurement into the estimator's pose, tick by tick.

    ``up_in_plane`` (2,) is the at-rest specific force's part in the support plane's
    coordinates (the surface's known orientation to gravity, ``-g`` projected), zero on
    the floor; ``stand_time`` [s] and ``start_heading`` [rad] the stand before the run
    (its zero-rate update) and the heading the robot was put down at.
    """

    def __init__(
        self,
        geom,
        ts: float,
        seed: int = 0,
        model: SensorModel | None = None,
        up_in_plane=(0.0, 0.0),
        stand_time: float = 0.0,
        start_heading: float | None = None,
        drift: TwistDrift | None = None,
        seal_time: float | None = None,
    ):
        self.model = model if model is not None else SensorModel()
        self.geom = geom
        self.ts = ts
        self.rng = np.random.default_rng(seed + 7919)
        self.up = np.asarray(up_in_plane, dtype=float)
        self.stand_time = float(stand_time)
        self.start_heading = start_heading
        self.drift = drift  # the stance cups' twist drift the odometry models, or None
        self.seal_time = seal_time  # [s] the odometry's vacuum weights, or None (equal)
        self.odometry = None  # starts at the first measurement: the robot knows its start
        self._theta = None
        self.bias_estimate = None  # the zero-rate update's (bias, variance)
        self._normal = np.array([0.0, 0.0, 1.0])  # the support's normal, body frame

    def _stand(self, theta_now: float) -> tuple[float, float]:
        """The zero-rate update over the stand: ``(bias, variance)`` of the estimate."""
        m = self.model
        n = int(round(self.stand_time / self.ts))
        if not m.zero_rate_update or n < 2:
            return 0.0, m.gyro_bias**2  # no estimate: the bias is known to this size
        turned = 0.0 if self.start_heading is None else theta_now - float(self.start_heading)
        rates = turned / (n * self.ts) + m.gyro_bias + m.gyro_noise * self.rng.standard_normal(n)
        return zero_rate_bias(rates)

    def _heading(self, accel, q, stance) -> tuple[float, float] | None:
        """The accelerometer's heading and its variance, or None where it says nothing;
        the plane it is taken in is the stance feet's (joints ``q``, flags ``stance``)."""
        m = self.model
        if accel is None or not m.gravity_heading:
            return None
        noise = m.accel_noise * self.rng.standard_normal(3)
        f = np.asarray(accel, dtype=float) + np.asarray(m.accel_bias) + noise
        g = float(np.linalg.norm(f))
        s = float(np.linalg.norm(self.up)) / g if g > 0.0 else 0.0
        if s < m.min_inclination_sin:
            return None
        n = stance_normal(self.geom.foot_in_body(q.reshape(6, 4)), stance)
        if n is not None:
            self._normal = n
        th, _ = gravity_heading(f, self.up, self._normal)
        var = (m.accel_noise**2 + m.accel_motion**2) / (g * s) ** 2
        return th, var

    def pose(self, true_pose, joints, cups, accel=None) -> np.ndarray:
        """The estimate for this tick from the true pose (for the gyro), the joints, the
        stance cups and the accelerometer's reading ``accel`` (3,) [m/s^2] or None."""
        m = self.model
        th = float(true_pose[2])
        rate = 0.0 if self._theta is None else (th - self._theta) / self.ts
        self._theta = th
        if self.odometry is None:
            bias, var = self._stand(th)
            self.bias_estimate = (bias, var)
            filt = HeadingFilter(
                th,
                bias,
                var,
                m.heading_step_noise**2 + (m.gyro_weight * m.gyro_noise * self.ts) ** 2,
                m.bias_step_noise**2,
            )
            self.odometry = LegOdometry(
                self.geom,
                true_pose,
                gyro_weight=m.gyro_weight,
                heading_filter=filt,
                drift=self.drift,
                seal_time=self.seal_time,
            )
        gyro = rate + m.gyro_bias + m.gyro_noise * float(self.rng.standard_normal())
        q = np.round(np.asarray(joints, dtype=float) / m.encoder_step) * m.encoder_step
        stance = np.asarray(cups) > 0.5
        heading = self._heading(accel, q, stance)
        return self.odometry.update(q, stance, gyro, self.ts, heading=heading)


def twist_drift(plant, params, up_in_plane) -> TwistDrift:
    """The odometry's twist-drift model (``[physics] odometry_slip = "twist"``) from what
    the robot's designer knows: the cups' lip radius and suction force (``[cup]`` of the
    parameter file), their friction coefficient (``[contact] friction``), the robot's
    mass (the model's, payload included) and gravity's part in the support plane
    (``up_in_plane`` is the at-rest specific force's, pointing up the surface)."""
    from welch_sim.model.params import model_params

    mp = model_params(params)
    mass = float(np.sum(plant.model.body_mass))
    g = np.asarray(up_in_plane, dtype=float)
    return TwistDrift(mp.cup.radius, mp.contact.friction, mp.cup.adhesion_force, -mass * g)
