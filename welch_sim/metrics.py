"""Summary metrics of a run (what ``summary.json`` holds)."""

from __future__ import annotations

import numpy as np

from controllers.frames import wrap_angle
from welch_sim.monitor import limit_excess


def position_error(result) -> np.ndarray:
    """Euclidean position error |(x, y) - (x_ref, y_ref)| per control step [m]."""
    d = result.pose[:, :2] - result.pose_ref[:, :2]
    return np.hypot(d[:, 0], d[:, 1])


def heading_error(result) -> np.ndarray:
    """Heading error theta - theta_ref per control step [rad], unwrapped.

    A robot that falls a turn behind a spinning reference is 2 pi behind, not level:
    the measured heading is unwrapped along the run (a tick cannot turn by pi), the
    reference's is continuous already, and only the first error is wrapped (a start
    at theta and at theta + 2 pi is the same pose).
    """
    if len(result.pose) == 0:
        return np.zeros(0)
    wrapped = wrap_angle(result.pose[:, 2] - result.pose_ref[:, 2])
    e = np.unwrap(result.pose[:, 2]) - result.pose_ref[:, 2]
    e += wrap_angle(e[0]) - e[0]
    # the wrapped error plus the whole turns it hides (the wrapped value, exactly, where
    # the robot is less than half a turn off)
    return wrapped + 2.0 * np.pi * np.round((e - wrapped) / (2.0 * np.pi))


def time_to_converge(t: np.ndarray, err: np.ndarray, tol: float) -> float | None:
    """First time after which ``err`` stays below ``tol`` (None if it never does)."""
    if len(err) == 0 or err[-1] >= tol:
        return None
    above = np.nonzero(err >= tol)[0]
    if len(above) == 0:
        return float(t[0])
    return float(t[above[-1] + 1]) if above[-1] + 1 < len(t) else None


def time_to_reach(t: np.ndarray, err: np.ndarray, tol: float) -> float | None:
    """First time ``err`` drops below ``tol`` (None if it never does)."""
    below = np.nonzero(err < tol)[0]
    return float(t[below[0]]) if len(below) else None


def summarize(result) -> dict:
    """The summary dictionary of a :class:`welch_sim.runner.RunResult`."""
    s = result.scenario
    t = result.t
    e = position_error(result)
    he = heading_error(result)
    settle = s.run.settle_time
    after = t >= t[0] + settle if len(t) else np.zeros(0, dtype=bool)
    window_start = settle
    if not np.any(after):  # a run shorter than the settle time: statistics over all of it
        after = np.ones_like(t, dtype=bool)
        window_start = 0.0

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")

    ms = result.mpc_ms
    # the share of ticks whose stride was the MPC's safe fallback, not its solution
    share = float(result.mpc_fallback.mean()) if result.n else 0.0
    paper = s.plugin is None
    # the testbed's gait runs the strides (the paper's MPC or a stride-level plug-in)
    gait = paper or s.plugin.level == "stride"
    duration = float(result.n * s.controller.ts)
    wall = result.wall_time_s
    summary = {
        "scenario": s.name,
        "mode": s.run.mode,
        "scene": s.run.scene,
        # the paper controller's settings (None when a plug-in controlled the run)
        "reference_stride": s.controller.reference_stride if paper else None,
        "limb_constraints": s.controller.mpc.limb_constraints if paper else None,
        "load_constraints": s.controller.load_constraints if paper else None,
        # the MPC's QP solver and whether its steps start from the last active set
        "qp_solver": s.controller.mpc.qp_solver if paper else None,
        "qp_hot_start": s.controller.mpc.qp_hot_start if paper else None,
        # the feedforward leads the gait's stance targets (None with a joint-level plug-in)
        "stance_feedforward": s.controller.stance_feedforward if gait else None,
        # ticks the feedforward led the stance targets, stance ticks its model failed on
        # (targets sent unchanged); None with the option off, a joint-level plug-in or a
        # controller handed to the runner
        **_feedforward_report(result, gait and s.controller.stance_feedforward),
        "controller": result.controller,
        "duration_s": duration,
        "settle_time_s": settle,
        "rms_window_start_s": window_start,
        "rms_position_error_m": rms(e[after]),
        "max_position_error_m": float(e.max()) if len(e) else float("nan"),
        "final_position_error_m": float(e[-1]) if len(e) else float("nan"),
        "rms_heading_error_rad": rms(he[after]),
        "position_error_at_10s_m": _at(t, e, t[0] + 10.0) if len(t) else None,
        "time_to_converge_s": time_to_converge(t - t[0], e, s.run.converge_tol) if len(t) else None,
        "time_to_reach_s": time_to_reach(t - t[0], e, s.run.converge_tol) if len(t) else None,
        "joint_limit_violations": int(result.violations.sum()),
        "max_joint_limit_excess_rad": float(result.max_excess.max()) if len(t) else 0.0,
        # per joint k, from the joints logged at the control ticks
        "max_joint_limit_excess_by_joint_rad": _excess_by_joint(result),
        "max_stretch_m": float(result.stretch.max()) if len(t) else 0.0,
        "command_clamps": int(result.clamps.sum()),
        "cup_detachments": int(result.detached.sum()),
        "first_cup_detachment": _first_detachment(result),
        "ik_unreachable": int(result.unreachable.sum()),
        **_servo_report(result),
        **_estimator_report(result),
        "cup_model": "vacuum" if result.cups is not None else "ideal",
        "cup_seals": result.cups["cups"] if result.cups is not None else None,
        "cup_detachment_causes": result.cups["causes"] if result.cups is not None else None,
        "cup_events": result.cups["events"] if result.cups is not None else None,
        "mpc_ms_median": float(np.median(ms)) if len(ms) and np.all(np.isfinite(ms)) else None,
        "mpc_ms_p99": float(np.percentile(ms, 99)) if len(ms) and np.all(np.isfinite(ms)) else None,
        "mpc_fallbacks": int(result.mpc_fallback.sum()),
        # QPs OSQP left at its iteration limit that the MPC then solved exactly (steps
        # "solved", not fallbacks); None for a plug-in policy
        "mpc_qp_recoveries": getattr(result, "mpc_qp_recoveries", None),
        "mpc_fallback_share": share,
        "mpc_fallbacks_excessive": bool(share > s.run.max_fallback_share),
        "max_fallback_share": s.run.max_fallback_share,
        "n_periods": int(len(result.segmentation.periods)),
        "reference_stride_m": result.stride_length,
        "wall_time_s": wall,
        "real_time_factor": duration / wall if wall > 0 else None,
        "fell": bool(result.fell),
        "diverged": bool(result.diverged),
        "interrupted": bool(result.interrupted),
        "policy_error": result.policy_error,
        "events": [{"t": float(tt), "what": w} for tt, w in result.events],
        "disturbances": _disturbance_report(result, e),
        "timing_s": {k: float(v) for k, v in result.timing.items()},
    }
    from welch_sim.loads import load_summary

    summary.update(load_summary(result))
    if getattr(result, "surfaces", None) is not None:  # corner scenes only
        summary.update(result.surfaces.summary())
    if getattr(result, "controller_summary", None):  # a plug-in's own figures
        summary.update(result.controller_summary)
    return summary


def _feedforward_report(result, on: bool) -> dict:
    counts = getattr(result, "feedforward_counts", None) if on else None
    ticks, skipped = counts if counts is not None else (None, None)
    return {"stance_feedforward_ticks": ticks, "stance_feedforward_skipped": skipped}


def _disturbance_report(result, err) -> list:
    """Each disturbance with the time it acted and the recovery time of the tracking."""
    from welch_sim.disturbances import recovery_time

    d = result.disturbances
    if d is None:
        return []
    out = []
    for item in d.describe():
        kind = item["kind"]
        acted = [tt for tt, w in result.events if w.startswith(kind)]
        t_act = float(acted[0]) if acted else None
        item["t_applied_s"] = t_act
        if t_act is not None and kind != "pose_noise":
            item["recovery_time_s"] = recovery_time(
                result.t, err, t_act, d.recovery_tol, d.recovery_hold
            )
            item["recovery_tol_m"] = d.recovery_tol
        out.append(item)
    return out


def _at(t, x, when):
    idx = np.searchsorted(t, when - 1e-9)
    return float(x[idx]) if idx < len(x) else None


def _first_detachment(result) -> dict | None:
    """``{"t", "leg"}`` of the run's first cup lost during stance (None if none was)."""
    first = getattr(result, "first_detachment", None)
    return None if first is None else {"t": first[0], "leg": first[1]}


def _excess_by_joint(result) -> dict:
    if result.n == 0:
        return {}
    exc = limit_excess(result.q, result.geom).reshape(-1, 4).max(axis=0)
    return {f"q{k + 1}": float(exc[k]) for k in range(4)}


def _servo_report(result) -> dict:
    """The servo model, the joint speeds against the no-load speeds and whether the
    reference was faster than the servos allow (controllers/servo.py)."""
    limited = result.servo is not None
    over = result.speed_over
    ratio = result.speed_ratio
    checked = ratio is not None and (limited or result.scenario.run.mode == "physics")
    out = {
        "servo_model": "speed_limited" if limited else "ideal (paper)",
        "servo_speed_rad_s": list(result.servo.speed) if limited else None,
        "max_joint_speed_ratio": float(ratio.max()) if checked and len(ratio) else None,
        "joint_speed_over_limit_steps": int(over.sum()) if checked else None,
    }
    rt = result.retiming
    out["reference_too_fast"] = bool(rt.too_fast) if rt is not None else None
    out["reference_slowdown"] = float(rt.slowdown) if rt is not None else None
    out["shortest_period_required_s"] = float(rt.shortest_required_s) if rt is not None else None
    out["strides_scaled_for_servos"] = int(result.stride_scaled) if limited else None
    # The options that act only where they apply (null elsewhere, as odometry_slip): the
    # governor exists with speed-limited servos, the targets' lead where the servos ramp
    # to the gait's targets over a tick (physics; the paper's or a stride-level gait).
    sc = result.scenario
    joint_level = sc.plugin is not None and sc.plugin.level == "joint"
    out["servo_governor"] = sc.controller.servo_governor if limited else None
    led = sc.run.mode == "physics" and not joint_level
    out["servo_lead_s"] = list(sc.controller.servo_lead) if led else None
    return out


def _estimator_report(result) -> dict:
    """The error of the pose the controller was given against the true pose (sensing)."""
    phys = result.scenario.physics
    # Sensing is a physics option: the kinematic model hands the controller its exact pose.
    sensing = phys.sensing if result.scenario.run.mode == "physics" else "exact"
    # The leg odometry's stance-cup slide model; only realistic sensing has an odometry.
    slip = phys.odometry_slip if sensing == "realistic" else None
    fit = phys.odometry_fit if sensing == "realistic" else None
    seen = result.pose_seen
    if seen is None or result.n == 0:
        return {
            "sensing": sensing,
            "odometry_slip": slip,
            "odometry_fit": fit,
            "estimator_rms_error_m": None,
        }
    d = np.hypot(*(seen[:, :2] - result.pose[:, :2]).T)
    dth = np.abs((seen[:, 2] - result.pose[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    return {
        "sensing": sensing,
        "odometry_slip": slip,
        "odometry_fit": fit,
        "estimator_rms_error_m": float(np.sqrt(np.mean(d**2))),
        "estimator_final_error_m": float(d[-1]),
        "estimator_max_error_m": float(d.max()),
        "estimator_rms_heading_error_rad": float(np.sqrt(np.mean(dth**2))),
    }
