"""Plants the closed loop drives: the paper's kinematic model and the MuJoCo robot.

Both expose the same small interface, so any controller runs unchanged on either:

* ``reset(pose, settle)`` puts the robot at a plane pose (x, y, theta) in the home
  posture;
* ``sense() -> Measurement`` is what the robot measures now (true values: sensing noise
  is added by the runner);
* ``apply(t, action) -> PlantTick`` runs one control period ``ts`` with an
  :class:`controllers.interface.Action` and returns the measured joints of every
  physics step inside it, the targets sent and the clamps (the checks of
  :class:`welch_sim.monitor.Monitor` are computed from it).

The physics plant's safety layer clamps every joint target into its range before it
reaches a servo (and counts the clamps); the kinematic model's joints *are* the targets,
unclamped, so a controller that leaves the ranges shows as violations.

Support-plane coordinates: on the floor the world's x, y and the yaw about +z; on the
wall those of the scene's ``support`` site, whose y axis points up the wall, so the
same references apply on both (see ``models/welch/README.md``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.frames import wrap_angle
from controllers.geometry import RobotGeometry
from controllers.ik import clamp_to_limits
from controllers.interface import Action, ControllerError
from controllers.stride import nominal_model


@dataclasses.dataclass(eq=False)
class Measurement:
    """What the robot measures at one instant (true values)."""

    pose: np.ndarray  # (3,) [m, m, rad] plane pose on the support, theta unwrapped
    height: float  # [m] body origin above the support
    normal: np.ndarray  # (3,) support normal in body coordinates
    joints: np.ndarray  # (24,) [rad]
    joint_velocities: np.ndarray  # (24,) [rad/s]
    cups: np.ndarray  # (6,) 1.0 where the cup touches, else 0.0


@dataclasses.dataclass(eq=False)
class PlantTick:
    """What one control period did to the robot."""

    q_steps: np.ndarray  # (n_steps, 6, 4) [rad] measured joints after every physics step
    q_command: np.ndarray  # (6, 4) [rad] joint targets sent at the tick end (after the clamp)
    q_request: np.ndarray  # (6, 4) [rad] joint targets the controller asked for
    suction: np.ndarray  # (6,) cup commands held over the tick
    clamps: int  # joint targets the safety layer clamped (kinematic: would clamp)
    contacts: np.ndarray | None  # (6,) bool cups touching at the tick end (None: no contacts)
    qd_steps: np.ndarray | None = None  # (n_steps, 6, 4) [rad/s] joint rates after every step
    sensors: np.ndarray | None = None  # (n_steps, nsensordata) after every physics step

    @property
    def q_measured(self) -> np.ndarray:
        """(6, 4) [rad] joints at the end of the tick."""
        return self.q_steps[-1]


class KinematicPlant:
    """The paper's MATLAB-level simulation: the body follows Eq. 3 exactly.

    The joint angles are the action's targets, not clamped, so a limb constraint that
    is not met shows as a joint outside its range. The body moves with the action's
    stride (``Action.stride``), which is why this plant needs a stride-level
    controller. It measures the nominal surface (height L3 + L4, flat), joint rates as
    the difference of the last two ticks' joints over ts, and the cups as in contact
    where they are commanded on.
    """

    mode = "kinematic"
    targets_at = "start"  # the joints are the targets from the tick start

    def __init__(self, geom: RobotGeometry, ts: float):
        self.geom = geom
        self.ts = ts
        self.z = np.zeros(3)
        self._q = np.zeros(24)
        self._qd = np.zeros(24)
        self._cups = np.ones(6)
        self._normal = np.array([0.0, 0.0, 1.0])
        self._normal.setflags(write=False)  # shared by every observation

    def reset(self, pose, settle: float = 0.0) -> None:
        """Start at ``pose``; ``settle`` is accepted for the plants' common interface (the
        kinematic body has nothing to settle)."""
        del settle
        self.z = np.asarray(pose, dtype=float).copy()
        self._q = np.zeros(24)
        self._qd = np.zeros(24)
        self._cups = np.ones(6)
        for arr in (self._qd, self._q, self._cups):  # handed out as they are: read-only
            arr.setflags(write=False)

    def pose(self) -> np.ndarray:
        return self.z.copy()

    def sense(self) -> Measurement:
        return Measurement(
            pose=self.z.copy(),
            height=self.geom.height,
            normal=self._normal,  # read-only
            joints=self._q,  # new arrays at every apply, never changed in place
            joint_velocities=self._qd,
            cups=self._cups,
        )

    def apply(self, t: float, action: Action) -> PlantTick:
        """Integrate Eq. 3 over one control period, exactly.

        With u constant over the tick and Gamma_B linear in time (its rate constant
        inside a stride period, and the tick grid keeps period ends on ticks), Eq. 3's
        right-hand side ``Gd S_l [cos, sin](Theta - Gamma S_z + Psi), Gd S_z`` is
        constant along the solution (``Theta - Gamma S_z`` does not change), so the
        pose moves on a straight line at that velocity: one evaluation of Eq. 3 gives
        the exact step (checked against a numerical ODE solution in the tests).
        """
        del t
        if action.stride is None:
            raise ControllerError(
                "the kinematic plant moves the body by Eq. 3 and needs the action's stride "
                "(a stride-level controller); run joint-level controllers in physics mode"
            )
        q = action.q
        u, g, gd = action.stride
        self.z = self.z + self.ts * nominal_model(self.z, u, g, gd)
        flat = q.reshape(24)
        self._qd = (flat - self._q) / self.ts
        self._q = flat.copy()
        self._cups = (action.suction > 0.5).astype(float)
        for arr in (self._qd, self._q, self._cups):  # handed out as they are: read-only
            arr.setflags(write=False)
        _, clamps = clamp_to_limits(q, self.geom)
        return PlantTick(
            q_steps=q[None],
            q_command=q,
            q_request=q,
            suction=action.suction,
            clamps=int(clamps),
            contacts=None,
            qd_steps=self._qd.reshape(1, 6, 4),
        )


def _rotation(quat, out: np.ndarray | None = None) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z) (into ``out`` (3, 3),
    C-contiguous, when given)."""
    import mujoco

    rot = np.zeros((3, 3)) if out is None else out
    mujoco.mju_quat2Mat(rot.reshape(9), np.asarray(quat, dtype=float))
    return rot


def _as_slice(ix: np.ndarray):
    """Flat indices ``ix`` as a slice when they are a contiguous range (else as they are)."""
    flat = np.asarray(ix).ravel()
    if flat.size and np.array_equal(flat, np.arange(flat[0], flat[0] + flat.size)):
        return slice(int(flat[0]), int(flat[0]) + flat.size)
    return flat


class PhysicsPlant:
    """The multibody WelCH in MuJoCo, driven through its position and adhesion actuators."""

    mode = "physics"
    targets_at = "end"  # the servos reach the targets at the tick end (a ramp)

    def __init__(
        self,
        geom: RobotGeometry,
        ts: float,
        scene: str,
        timestep: float = 0.002,
        params=None,
        servo_speeds=None,
        cup_model: str = "ideal",
    ):
        import mujoco

        from welch_sim import model as welch_model

        self.mj = mujoco
        self.geom = geom
        self.ts = ts
        self.scene = scene
        self.model = welch_model.load_scene(scene, params=params)
        self.model.opt.timestep = timestep
        self.data = mujoco.MjData(self.model)
        self.nsub = int(round(ts / timestep))
        self._qbuf = np.zeros((self.nsub, 6, 4))  # measured joints of the current tick
        self._qbuf_flat = self._qbuf.reshape(self.nsub, 24)  # a view of it
        self._qdbuf = np.zeros((self.nsub, 6, 4))  # measured joint rates of the current tick
        self._qdbuf_flat = self._qdbuf.reshape(self.nsub, 24)
        # Speed-limited servos (physics.servo_model = "speed_limited"): each servo's
        # internal target moves towards the commanded one by at most speed * timestep per
        # physics step, as a servo's profile velocity does; None = ideal servos.
        self._target_step = None
        if servo_speeds is not None:
            speeds = np.broadcast_to(np.asarray(servo_speeds, dtype=float), (6, 4))
            self._target_step = (speeds * timestep).reshape(24)
        self._servo_target = np.zeros(24)  # the servos' internal targets (speed-limited)
        # Vacuum cups (cup_model = "vacuum", welch_sim/vacuum.py); None = ideal suction.
        self.vacuum = None
        if cup_model == "vacuum":
            from welch_sim.model.params import model_params
            from welch_sim.vacuum import VacuumCups

            self.vacuum = VacuumCups(self.model, model_params(params).cup, timestep)
        # The model's sensors after every physics step of the tick (welch_sim.loads).
        self._sbuf = np.zeros((self.nsub, self.model.nsensordata))
        self._accel_adr = None  # the accelerometer's slice of sensordata (found once)
        # The hold's fractions 1/nsub .. 1 of every physics step, broadcast to the joints
        # (nsub, 6, 4) once: the ramp's arithmetic then runs over whole rows.
        frac = (np.arange(1, self.nsub + 1) / self.nsub)[:, None, None]
        self._ramp = np.broadcast_to(frac, (self.nsub, 6, 4)).copy()
        self._frame_key = None  # root coordinates of the cached base frame
        self._frame_cache = None
        self._rot = np.zeros((3, 3))  # the base's rotation matrix (a buffer of _frame)
        mj_warn = mujoco.mjtWarning
        bad = (mj_warn.mjWARN_BADQPOS, mj_warn.mjWARN_BADQVEL, mj_warn.mjWARN_BADQACC)
        self._bad_state = _as_slice(np.array(bad))
        self._bad_ids = tuple(int(w) for w in bad)
        # The data's arrays as numpy views, taken once: MjData keeps its buffers for its
        # lifetime (mj_resetData does not reallocate), and each attribute access of the
        # bindings builds a new view (about 0.3 us; the physics steps use them 5 times
        # per tick).
        d = self.data
        self._ctrl, self._qpos, self._qvel = d.ctrl, d.qpos, d.qvel
        self._sensordata = d.sensordata
        self._warn = d.warning.number
        self._diverged = False
        self._q_prev = np.zeros((6, 4))  # the joint targets sent last (after the clamp)
        m = self.model
        self.qadr = np.asarray(welch_model.joint_qpos_adr(m)).reshape(6, 4)
        self.act_q = np.asarray(welch_model.position_actuator_ids(m)).reshape(6, 4)
        self.act_s = np.asarray(welch_model.suction_actuator_ids(m))
        self.base = welch_model.base_body_id(m)
        self.root_q = welch_model.root_qpos_adr(m)
        self.cup_bodies = np.asarray(welch_model.cup_body_ids(m))
        # Leg index (0..5) of every geom on a cup body, 6 for all other geoms.
        cup_of_body = np.full(m.nbody, 6)
        cup_of_body[self.cup_bodies] = np.arange(6)
        self._geom_cup = cup_of_body[m.geom_bodyid]
        # Contiguous address ranges as slices (the hot loop then copies, not gathers).
        self._act_q_ix = _as_slice(self.act_q)
        self._act_s_ix = _as_slice(self.act_s)
        self._qadr_ix = _as_slice(self.qadr)
        self._dofadr_ix = _as_slice(np.asarray(welch_model.joint_dof_adr(m)))
        self.support_pos, self.support_rot = welch_model.support_frame(m)
        self._start_support = (self.support_pos, self.support_rot)  # reset() returns to it
        self._base_qpos = welch_model.base_qpos_from_plane_pose
        self._theta_prev = 0.0
        self.t_sim = 0.0
        self.disturbance_hooks = []  # callables (plant, t) run before every physics step
        self.suction_command = np.ones(6)  # the cup commands of the current tick
        # Compliant stance servos (set_stance_stiffness); None = the model's gains always.
        act = self.act_q.ravel()
        self._kp_stiff = m.actuator_gainprm[act, 0].copy().reshape(6, 4)
        self._kv_stiff = -m.actuator_biasprm[act, 2].copy().reshape(6, 4)
        self._kp_soft = self._kv_soft = None
        self.stance_soft = np.zeros(6, dtype=bool)  # legs whose servos run soft this tick

    # ---- servo gains -------------------------------------------------------------
    def set_stance_stiffness(self, fractions) -> None:
        """Compliant stance servos: a leg whose cup is commanded on and touches the surface
        at a tick's start runs its servos q1..q4 at ``fractions`` (4,) of their position
        gain kp for that tick, the damping kv at their square root (the actuator's
        damping ratio kv / (2 sqrt(kp I)) unchanged; the joint's passive damping is not
        scaled); every other leg at the model's gains.
        All fractions 1 (the default) is off: the plant then writes no gain (only a leg
        that ran soft gets the stiff gains back), so gains a user sets on the model
        (randomisation) stay through resets; with the option on the stiff gains are
        those of the model when the plant was made. A Dynamixel-P servo's Position P and
        D Gain are RAM items a host writes while the servo holds (docs/loads.md, "Load
        constraints"); the plant writes them where the controller's suction command and
        the cups' contacts say, once per control tick, so any controller gets the same.

        Raises:
            ValueError: a fraction outside (0, 1].
        """
        f = np.broadcast_to(np.asarray(fractions, dtype=float), (4,))
        if not np.all((f > 0.0) & (f <= 1.0)):
            raise ValueError(f"stance stiffness fractions must be in (0, 1], got {f.tolist()}")
        if np.all(f == 1.0):  # off: the legs that ran soft get their gains back, nothing
            self._kp_soft = self._kv_soft = None  # else is written (a user's gains stay)
            self._set_soft(np.zeros(6, dtype=bool))
            return
        self._kp_soft = self._kp_stiff * f
        self._kv_soft = self._kv_stiff * np.sqrt(f)
        self._set_soft(np.zeros(6, dtype=bool), force=True)

    def _set_soft(self, soft: np.ndarray, force: bool = False) -> None:
        """Write the servo gains of the legs whose softness changed (all with ``force``)."""
        if self._kp_soft is None:
            soft = np.zeros(6, dtype=bool)
        changed = np.flatnonzero(soft != self.stance_soft) if not force else np.arange(6)
        if changed.size == 0:
            return
        m = self.model
        for j in changed:
            kp, kv = (self._kp_soft, self._kv_soft) if soft[j] else (self._kp_stiff, self._kv_stiff)
            ix = self.act_q[j]
            m.actuator_gainprm[ix, 0] = kp[j]
            m.actuator_biasprm[ix, 1] = -kp[j]
            m.actuator_biasprm[ix, 2] = -kv[j]
        self.stance_soft = np.array(soft, dtype=bool)

    # ---- frames ------------------------------------------------------------------
    def plane_point_to_world(self, xy, height=0.0):
        p = np.asarray(xy, dtype=float)
        local = np.concatenate([p[..., :2], np.full(p.shape[:-1] + (1,), height)], axis=-1)
        return self.support_pos + local @ self.support_rot.T

    def set_support_plane(self, name: str) -> None:
        """Measure from now on in the frame of the scene's plane ``name``
        (:func:`welch_sim.model.scene.support_planes`): the pose, height, tilt and surface
        the observation and the fall check read. The robot does not move; theta is
        unwrapped from its value in the new frame.

        Raises:
            ValueError: the scene has no plane ``name``.
        """
        from welch_sim.model.scene import support_planes

        planes = support_planes(self.model)
        if name not in planes:
            raise ValueError(f"support plane {name!r}: the scene has {sorted(planes)}")
        plane = planes[name]
        self.support_pos = np.array(plane.origin, dtype=float)
        self.support_rot = np.array(plane.rotation, dtype=float)
        self._frame_key = None
        rot = self._frame()[0]
        self._theta_prev = math.atan2(rot[1, 0], rot[0, 0])

    def reset(self, pose, settle: float = 0.5) -> None:
        """Home posture at ``pose``, cups on, then ``settle`` seconds standing still."""
        m, d = self.model, self.data
        self.support_pos, self.support_rot = self._start_support
        self._frame_key = None
        self.mj.mj_resetData(m, d)
        key = m.keyframe("home").id if m.nkey else None
        if key is not None:
            self.mj.mj_resetDataKeyframe(m, d, key)
        x, y, th = (float(v) for v in pose)
        d.qpos[self.root_q : self.root_q + 7] = self._base_qpos(m, x, y, th, self.geom.height)
        d.qpos[self.qadr.ravel()] = 0.0
        d.qvel[:] = 0.0
        d.ctrl[self.act_q.ravel()] = 0.0
        d.ctrl[self.act_s] = 1.0
        self._q_prev = np.zeros((6, 4))
        self._servo_target = np.zeros(24)
        self.suction_command = np.ones(6)
        self._theta_prev = float(pose[2])
        self.mj.mj_forward(m, d)
        # the cups are on: touching = stance (off: nothing written, the model's gains stay)
        self._set_soft(self.cup_contacts(), force=self._kp_soft is not None)
        n = int(round(settle / m.opt.timestep))
        if n:
            self.mj.mj_step(m, d, nstep=n)
        self._diverged = bool(d.warning.number[self._bad_state].any())
        if self.vacuum is not None:
            self.vacuum.reset(d)
            d.ctrl[self.act_s] = self.vacuum.level
        d.time = 0.0
        self.t_sim = 0.0

    def _frame(self):
        """``(R_sb, p_s)``: the base's rotation and position in the support frame.

        Computed once per base state (the cache is keyed on the 7 root coordinates
        themselves), shared by the pose, height, tilt and surface measurements of a tick.
        """
        q = self._qpos[self.root_q : self.root_q + 7]
        key = q.tobytes()
        if self._frame_key != key:
            rot = _rotation(q[3:7], self._rot)
            sr = self.support_rot
            self._frame_cache = (sr.T @ rot, sr.T @ (q[:3] - self.support_pos))
            self._frame_key = key
        return self._frame_cache

    def base_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R_sb (3, 3), p_s (3,))``: copies of the base's rotation and position in the
        support frame now (the frame the pose, height and surface are measured in)."""
        rot, pos = self._frame()
        return rot.copy(), pos.copy()

    def pose(self) -> np.ndarray:
        """Measured body pose in plane coordinates; theta unwrapped continuously."""
        rot, local = self._frame()
        th = math.atan2(rot[1, 0], rot[0, 0])
        th = self._theta_prev + wrap_angle(th - self._theta_prev)
        self._theta_prev = float(th)
        return np.array([local[0], local[1], th])

    def height(self) -> float:
        """Base height above the support surface [m]."""
        return float(self._frame()[1][2])

    def tilt(self) -> float:
        """Angle between the body normal and the surface normal [rad]."""
        return float(math.acos(min(max(float(self._frame()[0][2, 2]), -1.0), 1.0)))

    def surface_in_body(self):
        """Measured support surface seen from the body: ``(normal in body, height)``.

        The support plane's normal (towards the robot) in body coordinates and the base
        origin's distance from the plane [m]: what an IMU and the stance legs' kinematics
        give a real robot. The argument ``surface_in_body`` of
        :meth:`controllers.gait.TripodGait.step`.
        """
        rot, local = self._frame()
        return rot[2].copy(), float(local[2])

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.qadr]

    def cup_contacts(self) -> np.ndarray:
        """Whether each cup body touches anything (bool (6,))."""
        d = self.data
        touching = np.zeros(7, dtype=bool)  # slot 6 collects the non-cup geoms
        if d.ncon:
            touching[self._geom_cup[d.contact.geom]] = True  # (ncon, 2) geom ids
        return touching[:6]

    def sense(self) -> Measurement:
        """Pose, surface, joints and cup contacts now (one frame computation)."""
        normal, height = self.surface_in_body()
        return Measurement(
            pose=self.pose(),
            height=height,
            normal=normal,
            joints=self._qpos[self._qadr_ix].copy(),
            joint_velocities=self._qvel[self._dofadr_ix].copy(),
            cups=self.cup_contacts().astype(float),
        )

    def apply(self, t: float, action: Action) -> PlantTick:
        """One control period: ``nsub`` physics steps with the joint targets on a ramp.

        The safety layer clamps the action's targets into the joint ranges. The
        position servos then get the straight line from the targets at ``t`` (the last
        tick's, or the action's ``q_from`` when given: a restart of the hold) to the
        action's targets, one point per physics step, ending exactly on them: a
        first-order hold. With speed-limited servos each servo's own target follows that
        line at no more than its speed (it lags where the line is faster and catches up
        where it is slower). The cup commands hold over the tick. The measured joints and
        joint rates of every physics step are kept for the monitor.
        """
        m, d = self.model, self.data
        h = m.opt.timestep
        nsub = self.nsub
        qc, nclamp = clamp_to_limits(action.q, self.geom)
        if action.q_from is not None:
            q0 = clamp_to_limits(action.q_from, self.geom)[0]
        else:
            q0 = self._q_prev
        suction = action.suction
        self.suction_command = suction  # the tick's cup commands (disturbance hooks read it)
        if self._kp_soft is not None:  # compliant stance servos: the tick start's stance
            self._set_soft((np.asarray(suction) > 0.5) & self.cup_contacts())
        vacuum, act_s = self.vacuum, self._act_s_ix
        if vacuum is None:
            self._ctrl[act_s] = suction
        ramp = (q0 + self._ramp * (qc - q0)).reshape(nsub, -1)  # (nsub, 24)
        ramp[-1] = qc.ravel()  # exactly the targets at the tick end
        act_q, qadr, hooks = self._act_q_ix, self._qadr_ix, self.disturbance_hooks
        flat, flat_qd, dofadr, sbuf = self._qbuf_flat, self._qdbuf_flat, self._dofadr_ix, self._sbuf
        ctrl, qpos, qvel, sensordata = self._ctrl, self._qpos, self._qvel, self._sensordata
        step = self.mj.mj_step
        warn = self._warn
        w0, w1, w2 = self._bad_ids
        limit = self._target_step
        target = self._servo_target
        for s in range(nsub):
            if limit is None:
                ctrl[act_q] = ramp[s]
            else:
                target += np.clip(ramp[s] - target, -limit, limit)
                ctrl[act_q] = target
            if vacuum is not None:  # holding force = capacity x vacuum level
                ctrl[act_s] = vacuum.step(d, suction, t + s * h)
            for hook in hooks:
                hook(self, t + s * h)
            step(m, d)
            flat[s] = qpos[qadr]  # measured joints after every physics step
            flat_qd[s] = qvel[dofadr]
            sbuf[s] = sensordata
            if warn[w0] or warn[w1] or warn[w2]:  # diverged: MuJoCo reset the state
                self._diverged = True
                flat[s:] = flat[s - 1] if s else flat[s]
                flat_qd[s:] = 0.0
                sbuf[s:] = sbuf[s]
                break
        self._q_prev = qc
        self.t_sim = t + nsub * h
        return PlantTick(
            q_steps=self._qbuf,
            q_command=qc,
            q_request=action.q,
            suction=suction,
            clamps=int(nclamp),
            contacts=self.cup_contacts(),
            qd_steps=self._qdbuf,
            sensors=self._sbuf,
        )

    def imu_accelerometer(self) -> np.ndarray:
        """(3,) [m/s^2] the IMU's specific force in body coordinates (MuJoCo's
        ``imu_accel`` at the body origin: standing, it reads g away from the ground).

        The mean over the last tick's physics steps, as an IMU's low-pass filter
        delivers a sample; before the first tick, the reading now.
        """
        if self._accel_adr is None:
            sid = self.model.sensor("imu_accel").id
            adr = int(self.model.sensor_adr[sid])
            self._accel_adr = slice(adr, adr + 3)
        if self.t_sim > 0.0:  # a tick ran since the reset
            return self._sbuf[:, self._accel_adr].mean(axis=0)
        return self.data.sensordata[self._accel_adr].copy()

    def diverged(self) -> bool:
        """The simulation became unstable.

        MuJoCo does not leave NaN in the state: on a non-finite or huge position,
        velocity or acceleration it warns, resets the state to the model's default and
        carries on, which would silently put the robot back at its home pose. Its
        warning counters (``mjWARN_BADQPOS / BADQVEL / BADQACC``) tell it apart.
        """
        return self._diverged or not bool(np.all(np.isfinite(self._qpos)))
