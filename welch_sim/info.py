"""``welch-sim info``: the robot's stride capability and the segmentation of a reference.

Prints S_hor,max, the reference stride length of Eq. 16 (integral mean of the feasible
region, Fig. 3), the S_z extent of the region D, and for the paper's reference (Eq. 21)
-- or the ``[reference]`` table of a scenario file -- the number of stride periods of
Eq. 17-18 and their shortest and longest duration. The region uses the structural
limb bounds (Eq. 10-11 with S_hor,max and the joint-1 range).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from controllers.exceptions import WelchError
from controllers.feasible import FeasibleRegion
from controllers.gait import GaitConfig
from controllers.gait_pattern import NAMED_GAITS, make_pattern
from controllers.geometry import RobotGeometry
from controllers.limb import LimbBounds
from controllers.planning import segment
from controllers.references import reference_from_config
from welch_sim.scenario import read_toml, resolve_scenario_path


def add_info_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``info`` sub-command on an argparse sub-parsers object."""
    p = subparsers.add_parser(
        "info",
        help="print the stride capability and the stride periods of a reference",
        description="Print S_hor,max, the reference stride length of Eq. 16, the S_z extent "
        "of the feasible region D, and the number and range of the stride periods (Eq. 17-18) "
        "of the paper's reference (Eq. 21) or of a scenario's [reference] table.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        metavar="SCENARIO",
        help="scenario TOML file, or the name of one in scenarios/ (e.g. 'figure_eight'); "
        "default: the paper's reference of Eq. 21",
    )
    p.add_argument(
        "--gait",
        choices=NAMED_GAITS,
        help="gait pattern whose limb rows define the feasible region (default: the "
        "scenario's [gait] type, else tripod)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=run_info)
    return p


def _reference_table(arg: str | None):
    if arg is None:
        return {"type": "paper"}, None, "Eq. 21 (paper)"
    path = resolve_scenario_path(arg)
    table = read_toml(path).get("reference")
    if table is None:
        raise WelchError(f"{path}: reference: is missing (a [reference] table is required)")
    return table, path, str(path)


def compute_info(scenario: str | None = None, gait: str | None = None) -> dict:
    """The figures printed by ``welch-sim info`` as a dict (keys of the JSON output).

    ``gait``: a shipped pattern name (default: the scenario's, else the tripod).
    """
    from welch_sim.runner import prepare
    from welch_sim.scenario import load_scenario, with_overrides

    table, path, label = _reference_table(scenario)
    source = f"{path}: reference" if path is not None else "reference"
    reference = reference_from_config(
        table, base_dir=path.parent if path is not None else None, source=source
    )
    try:
        run_s = load_scenario(scenario if scenario is not None else "paper")
        if gait is not None:
            run_s = with_overrides(run_s, gait={"type": gait, "duty": None, "offsets": None})
    except WelchError:
        run_s = None
    if run_s is not None:
        pattern = run_s.controller.gait.pattern
        engage = run_s.controller.gait.suction_engage
    else:
        pattern = make_pattern(gait if gait is not None else "tripod")
        engage = GaitConfig().suction_engage
    geom = RobotGeometry.from_params()
    region = FeasibleRegion.compute(geom, LimbBounds.from_geometry(geom), pattern=pattern)
    seg = segment(reference, region.mean_stride)
    out = {
        "gait": pattern.name,
        "duty": pattern.duty,
        "offsets": list(pattern.offsets),
        "stance_count": pattern.stance_count,
        "excursion": pattern.excursion,
        # a swing outlasts the cups' engage lead: (1 - duty) T_sp > suction_engage
        "period_lower_bound_s": engage / (1.0 - pattern.duty),
        # mean speed of a swing foot in the plane over the body's: 1 / (1 - duty)
        "swing_speed_factor": 1.0 / (1.0 - pattern.duty),
        "s_hor_max_m": geom.s_hor_max,
        "reference_stride_m": region.mean_stride,
        "sz_range_rad": [region.sz_range[0], region.sz_range[1]],
        "n_periods": seg.n_periods,
        "period_min_s": float(seg.periods.min()),
        "period_max_s": float(seg.periods.max()),
        "reference": label,
        "reference_duration_s": reference.t_end - reference.t_start,
    }
    if run_s is not None and run_s.plugin is not None and run_s.plugin.level == "joint":
        # A joint-level policy drives the joints itself (a transition's plan, say): the
        # reference's stride periods and the servo bound on them are not what it runs.
        out.update(n_periods=None, period_min_s=None, period_max_s=None)
        out["driven_by"] = f"the joint-level policy {run_s.plugin.policy!r}"
        return out
    # What a run of the scenario uses: Eq. 16 with the controller's margins, and the
    # periods moved onto the control-tick grid (welch_sim.runner.prepare).
    try:
        if run_s is None:
            return out
        p = prepare(run_s)
    except WelchError:
        return out
    periods = np.diff(p.task.period_times)
    out["run_reference_stride_m"] = p.task.stride_length
    out["run_n_periods"] = int(len(periods))
    out["run_period_min_s"] = float(periods.min())
    out["run_period_max_s"] = float(periods.max())
    out.update(servo_bound(p.geom, p.task.stride_length, float(periods.min()), p.params))
    return out


def servo_bound(geom, stride_m: float, period_min_s: float, params) -> dict:
    """The servo-speed bound of ``controllers/servo.py`` for a straight reference stride.

    ``K_j`` (peak |dq_j / d(t/T)| of the gait over a period), the shortest period
    ``T_min = max_j K_j / omega_j`` at the servos' full speed and with the controller's
    headroom, the fastest reference speed ``S_l / T_min`` and the longest straight
    stride in the run's shortest period.
    """
    from controllers.servo import ServoSpeeds, longest_stride, rate_coefficients
    from welch_sim.model.params import model_params

    speeds = model_params(params).actuator.joint_speeds
    servo = ServoSpeeds(speeds)
    full = ServoSpeeds(speeds, headroom=1.0)
    k = rate_coefficients(geom, (stride_m, 0.0, 0.0))
    t_full = float(np.max(k / full.speed_array))
    t_head = t_full / servo.headroom
    return {
        "servo_speed_rad_s": list(speeds),
        "servo_rate_coefficients_rad": [float(v) for v in k],
        "servo_period_min_s": t_full,
        "servo_period_min_headroom_s": t_head,
        "servo_headroom": servo.headroom,
        "servo_max_reference_speed_m_s": stride_m / t_head,
        "servo_longest_stride_in_run_period_min_m": longest_stride(geom, period_min_s, full),
        "servo_reference_too_fast": bool(period_min_s < t_head),
    }


def run_info(args: argparse.Namespace) -> int:
    """Run ``welch-sim info``; returns the exit code (0, or 2 on a bad input)."""
    try:
        info = compute_info(getattr(args, "scenario", None), getattr(args, "gait", None))
    except WelchError as exc:
        print(f"welch-sim info: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info))
        return 0
    lo, hi = info["sz_range_rad"]
    offsets = ", ".join(f"{a:.4g}" for a in info["offsets"])
    print(
        f"gait                                           : {info['gait']}, duty "
        f"{info['duty']:.4g}, lift-off phases [{offsets}], {info['stance_count']} feet in stance"
    )
    print(f"foot excursion per stride (one side of p0)     : {info['excursion']:.4g} of the stride")
    print(
        f"T_sp lower bound (swing > suction_engage)      : {info['period_lower_bound_s']:.4f} s;"
        f" swing foot {info['swing_speed_factor']:.3g}x the body's speed"
    )
    print(f"S_hor,max (max horizontal foot-to-hip stretch) : {info['s_hor_max_m']:.4f} m")
    print(f"reference stride length (Eq. 16)              : {info['reference_stride_m']:.4f} m")
    print(f"S_z extent of the feasible region D            : [{lo:.4f}, {hi:.4f}] rad")
    print(
        f"reference                                      : {info['reference']}, "
        f"{info['reference_duration_s']:.2f} s"
    )
    if info.get("driven_by"):
        print(
            f"stride periods (Eq. 17-18)                     : none of the reference's: "
            f"{info['driven_by']} drives the run (its own plan and timing)"
        )
        return 0
    print(f"stride periods (Eq. 17-18)                     : {info['n_periods']}")
    print(
        f"T_sp min / max                                 : {info['period_min_s']:.4f} / "
        f"{info['period_max_s']:.4f} s"
    )
    if "run_reference_stride_m" in info:
        print(
            f"a run with the controller's margins            : stride "
            f"{info['run_reference_stride_m']:.4f} m, {info['run_n_periods']} periods of "
            f"{info['run_period_min_s']:.2f}-{info['run_period_max_s']:.2f} s (on the tick grid)"
        )
    if "servo_period_min_s" in info:
        k = ", ".join(f"{v:.2f}" for v in info["servo_rate_coefficients_rad"])
        print(
            f"servo speed bound (controllers/servo.py)       : K = [{k}] rad per period; "
            f"T_min = {info['servo_period_min_s']:.2f} s at full speed, "
            f"{info['servo_period_min_headroom_s']:.2f} s with headroom "
            f"{info['servo_headroom']:.2f}; reference speed <= "
            f"{info['servo_max_reference_speed_m_s']:.3f} m/s; longest straight stride in "
            f"{info['run_period_min_s']:.2f} s: "
            f"{info['servo_longest_stride_in_run_period_min_m']:.3f} m; the reference is "
            + (
                "too fast for speed-limited servos"
                if info["servo_reference_too_fast"]
                else "within it"
            )
        )
    return 0
