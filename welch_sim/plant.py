"""Plants the closed loop drives: the paper's kinematic model and the MuJoCo robot.

Both expose the same small interface so the controller runs unchanged on either:

* ``reset(pose)`` puts the robot at a plane pose (x, y, theta) in the home posture;
* ``pose()`` is the measured body pose in the support-plane coordinates;
* ``advance(t, u, gait) -> TickRecord`` runs one control period ``ts`` with stride u
  (the gait turns it into joint targets and cup commands) and returns what happened
  at every physics step inside it (limit checks on measured joints, clamps, ...).

Support-plane coordinates: on the floor the world's x, y and the yaw about +z; on the
wall those of the scene's ``support`` site, whose y axis points up the wall, so the
same references apply on both (see ``models/welch/README.md``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.geometry import RobotGeometry
from controllers.ik import clamp_to_limits, joint_range_excess
from controllers.stride import nominal_model, wrap_angle


@dataclasses.dataclass
class TickRecord:
    """What one control period did to the robot."""

    q_measured: np.ndarray  # (6, 4) [rad] joints at the end of the tick (kinematic: the IK)
    q_command: np.ndarray  # (6, 4) [rad] joint targets sent (after the safety clamp)
    q_request: np.ndarray  # (6, 4) [rad] joint targets the gait asked for (before the clamp)
    suction: np.ndarray  # (6,) cup commands in [0, 1]
    phase: np.ndarray  # (6,) gait phase per leg
    violations: int  # joint-steps outside their range by more than the tolerance
    max_excess: float  # [rad] largest excess over a limit in this tick (0 if none)
    clamps: int  # joint targets the safety layer clamped in this tick
    max_stretch: float  # [m] largest horizontal foot-to-hip distance in this tick
    unreachable: int  # leg targets beyond reach (IK flags) in this tick
    detached: int  # stance cups (suction on) not touching the surface at the tick end


LIMIT_TOLERANCE = 1e-3  # [rad] a measured joint counts as violating beyond this


def limit_excess(q: np.ndarray, geom: RobotGeometry) -> np.ndarray:
    """Per-joint excess over the joint range [rad] (0 inside), any leading shape."""
    return np.abs(joint_range_excess(q, geom))


def horizontal_stretch(q: np.ndarray, geom: RobotGeometry) -> np.ndarray:
    """Horizontal stretch L_s of every leg from joint angles [m].

    The distance from the joint-1 axis to the ankle (joint 4) in the leg plane: the
    foot-to-hip stretch of Eq. 9 with the cup perpendicular to the surface (foot under
    the ankle), and independent of how the cup-pitch joint happens to sit.
    """
    q = np.asarray(q, dtype=float)
    p2 = q[..., 1]
    p3 = p2 + q[..., 2]
    return np.abs(geom.l1 + geom.l2 * np.cos(p2) + geom.l3 * np.sin(p3))


class KinematicPlant:
    """The paper's MATLAB-level simulation: the body follows Eq. 3 exactly.

    The joint angles are the gait's IK, not clamped, so a limb constraint that is not
    met shows as a joint outside its range. The gait plans its body with the same
    Eq. 3 along the applied strides; the plant integrates Eq. 3 on its own (exactly) and
    records how far the two ever part (``plan_deviation``, expected ~1e-12 m).
    """

    mode = "kinematic"

    def __init__(self, geom: RobotGeometry, ts: float):
        self.geom = geom
        self.ts = ts
        self.z = np.zeros(3)
        self.plan_deviation = 0.0  # [m | rad] largest |gait plan - integrated pose|

    def reset(self, pose, settle: float = 0.0) -> None:
        """Start at ``pose``; ``settle`` is accepted for the plants' common interface (the
        kinematic body has nothing to settle)."""
        del settle
        self.z = np.asarray(pose, dtype=float).copy()

    def pose(self) -> np.ndarray:
        return self.z.copy()

    def advance(self, t, u, gait, gamma_fn) -> TickRecord:
        """Integrate Eq. 3 over one control period, exactly.

        With u constant over the tick and Gamma_B linear in time (its rate constant
        inside a stride period, and the tick grid keeps period ends on ticks), Eq. 3's
        right-hand side ``Gd S_l [cos, sin](Theta - Gamma S_z + Psi), Gd S_z`` is
        constant along the solution (``Theta - Gamma S_z`` does not change), so the
        pose moves on a straight line at that velocity: one evaluation of Eq. 3 gives
        the exact step (checked against a numerical ODE solution in the tests).
        """
        cmd = gait.step(t, u)
        dev = float(np.max(np.abs(cmd.body_pose - self.z)))
        self.plan_deviation = max(self.plan_deviation, dev)
        q = cmd.q
        exc = limit_excess(q, self.geom)
        viol = int(np.count_nonzero(exc > LIMIT_TOLERANCE))
        g, gd = gamma_fn(t)
        z = self.z + self.ts * nominal_model(self.z, u, g, gd)
        self.z = z
        _, clamps = clamp_to_limits(q, self.geom)
        return TickRecord(
            q_measured=q,
            q_command=q,
            q_request=q,
            suction=cmd.suction,
            phase=cmd.phase,
            violations=viol,
            max_excess=float(exc.max()),
            clamps=int(clamps),
            max_stretch=float(horizontal_stretch(q, self.geom).max()),
            unreachable=int(np.count_nonzero(~cmd.ik.reachable)),
            detached=0,
        )


def _rotation(quat) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    import mujoco

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, dtype=float))
    return rot.reshape(3, 3)


def _as_slice(ix: np.ndarray):
    """Flat indices ``ix`` as a slice when they are a contiguous range (else as they are)."""
    flat = np.asarray(ix).ravel()
    if flat.size and np.array_equal(flat, np.arange(flat[0], flat[0] + flat.size)):
        return slice(int(flat[0]), int(flat[0]) + flat.size)
    return flat


class PhysicsPlant:
    """The multibody WelCH in MuJoCo, driven through its position and adhesion actuators."""

    mode = "physics"

    def __init__(
        self,
        geom: RobotGeometry,
        ts: float,
        scene: str,
        timestep: float = 0.002,
        params=None,
        surface_feedback: bool = True,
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
        self._ramp = (np.arange(1, self.nsub + 1) / self.nsub)[:, None, None]
        self._frame_key = None  # root coordinates of the cached base frame
        self._frame_cache = None
        mj_warn = mujoco.mjtWarning
        self._bad_state = _as_slice(
            np.array([mj_warn.mjWARN_BADQPOS, mj_warn.mjWARN_BADQVEL, mj_warn.mjWARN_BADQACC])
        )
        self._diverged = False
        self._cmd_prev = None  # the gait's command at the end of the last tick ...
        self._q_prev = None  # ... its joint targets after the safety clamp ...
        self._cmd_t = 0.0  # ... its time ...
        self._cmd_period = None  # ... and the start of the stride period it belongs to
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
        self._qadr_ix = _as_slice(self.qadr)
        self.support_pos, self.support_rot = welch_model.support_frame(m)
        self._base_qpos = welch_model.base_qpos_from_plane_pose
        self._theta_prev = 0.0
        self.t_sim = 0.0
        self.disturbance_hooks = []  # callables (plant, t) run before every physics step
        self._attached = np.zeros(6, dtype=bool)  # cup in contact during this stance
        # Whether the gait gets the measured surface (body height and attitude over the
        # support plane) at every tick, so swing feet land on the real surface.
        self.surface_feedback = bool(surface_feedback)

    # ---- frames ------------------------------------------------------------------
    def plane_point_to_world(self, xy, height=0.0):
        p = np.asarray(xy, dtype=float)
        local = np.concatenate([p[..., :2], np.full(p.shape[:-1] + (1,), height)], axis=-1)
        return self.support_pos + local @ self.support_rot.T

    def reset(self, pose, settle: float = 0.5) -> None:
        """Home posture at ``pose``, cups on, then ``settle`` seconds standing still."""
        m, d = self.model, self.data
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
        self._cmd_prev = None
        self._theta_prev = float(pose[2])
        self.mj.mj_forward(m, d)
        n = int(round(settle / m.opt.timestep))
        if n:
            self.mj.mj_step(m, d, nstep=n)
        self._diverged = bool(d.warning.number[self._bad_state].any())
        d.time = 0.0
        self.t_sim = 0.0

    def _frame(self):
        """``(R_sb, p_s)``: the base's rotation and position in the support frame.

        Computed once per base state (the cache is keyed on the 7 root coordinates
        themselves), shared by the pose, height, tilt and surface measurements of a tick.
        """
        q = self.data.qpos[self.root_q : self.root_q + 7]
        key = q.tobytes()
        if self._frame_key != key:
            rot = _rotation(q[3:7])
            sr = self.support_rot
            self._frame_cache = (sr.T @ rot, sr.T @ (q[:3] - self.support_pos))
            self._frame_key = key
        return self._frame_cache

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
        n = d.ncon
        if n:
            con = d.contact
            touching[self._geom_cup[con.geom1[:n]]] = True
            touching[self._geom_cup[con.geom2[:n]]] = True
        return touching[:6]

    def advance(self, t, u, gait, gamma_fn=None) -> TickRecord:
        """One control period: ``nsub`` physics steps with the joint targets on a ramp.

        ``u`` becomes the gait's stride at ``t`` (:meth:`TripodGait.commit`, so the
        planned body moves over the tick with the tick's stride), and the gait is asked
        once, for the targets at the end of the tick ``t + ts`` (with the surface
        measured now); the position servos get the straight line from the targets at
        ``t`` (the previous tick's end; asked afresh at the start of a stride period) to
        those, one point per physics step, ending on ``gait(t + ts)``: a first-order
        hold. While the gait's targets are smooth this is asking the gait at the end of
        every physics step up to ``O(ts^2)`` of their curvature, at a fifth of the cost;
        where they jump (a touch-down between two ticks, a new surface measurement) the
        ramp spreads the jump over the tick. The cup commands and the phases are the
        gait's at ``t``, held over the tick, so the suction switches on the tick grid.
        The measured joints of every physics step are checked against their ranges.
        """
        m, d = self.model, self.data
        h = m.opt.timestep
        nsub = self.nsub
        prev, q0 = self._cmd_prev, self._q_prev
        fresh = (
            prev is None  # first tick
            or abs(self._cmd_t - t) > 1e-9  # a jump in time
            or gait.period_start != self._cmd_period  # a new stride period started at t
        )
        if fresh:  # the gait at t itself (which also makes u the stride from t on)
            prev = self._command(gait, t, u)
            q0 = clamp_to_limits(prev.q, self.geom)[0]
        else:  # the targets at t are the last tick's; u is the stride from t on
            gait.commit(t, u)
        cmd = self._command(gait, t + self.ts, u)
        qc, nclamp = clamp_to_limits(cmd.q, self.geom)
        clamps = int(nclamp)
        unreachable = int(np.count_nonzero(~cmd.ik.reachable))
        suction = prev.suction
        d.ctrl[self.act_s] = suction
        ramp = (q0 + self._ramp * (qc - q0)).reshape(nsub, -1)  # (nsub, 24)
        ramp[-1] = qc.ravel()  # exactly the gait's targets at the tick end
        act_q, qadr, hooks = self._act_q_ix, self._qadr_ix, self.disturbance_hooks
        flat = self._qbuf_flat
        step = self.mj.mj_step
        warn = d.warning.number
        for s in range(nsub):
            d.ctrl[act_q] = ramp[s]
            for hook in hooks:
                hook(self, t + s * h)
            step(m, d)
            flat[s] = d.qpos[qadr]  # measured joints after every physics step
            if warn[self._bad_state].any():  # diverged: MuJoCo reset the state
                self._diverged = True
                flat[s:] = flat[s - 1] if s else flat[s]
                break
        qbuf = self._qbuf
        self._cmd_prev, self._q_prev, self._cmd_t = cmd, qc, t + self.ts
        self._cmd_period = gait.period_start
        # The limit and stretch checks of every physics step, evaluated once per tick.
        exc = limit_excess(qbuf, self.geom)
        viol = int(np.count_nonzero(exc > LIMIT_TOLERANCE))
        max_exc = float(exc.max())
        max_stretch = float(horizontal_stretch(qbuf, self.geom).max())
        self.t_sim = t + nsub * h
        # A detachment: a stance cup (suction on) that touched the surface during this
        # stance phase and has lost contact (counted once per event).
        on = (suction > 0.5) & (prev.phase == 0)
        contacts = self.cup_contacts()
        lost = on & self._attached & ~contacts
        self._attached = np.where(on, self._attached | contacts, False) & ~lost
        return TickRecord(
            q_measured=qbuf[-1].copy(),
            q_command=qc,
            q_request=cmd.q,
            suction=suction,
            phase=prev.phase,
            violations=viol,
            max_excess=max_exc,
            clamps=clamps,
            max_stretch=max_stretch,
            unreachable=unreachable,
            detached=int(np.count_nonzero(lost)),
        )

    def _command(self, gait, t, u):
        if self.surface_feedback:
            return gait.step(t, u, surface_in_body=self.surface_in_body())
        return gait.step(t, u)

    def diverged(self) -> bool:
        """The simulation became unstable.

        MuJoCo does not leave NaN in the state: on a non-finite or huge position,
        velocity or acceleration it warns, resets the state to the model's default and
        carries on, which would silently put the robot back at its home pose. Its
        warning counters (``mjWARN_BADQPOS / BADQVEL / BADQACC``) tell it apart.
        """
        return self._diverged or not bool(np.all(np.isfinite(self.data.qpos)))
