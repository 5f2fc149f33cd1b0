"""Where the leg odometry's position drifts: its error split by source (docs/realism.md, "The
realistic scenarios", "Where the floor's estimate drifts").

.venv/bin/python benchmarks/odometry_drift.py realistic_floor [--duration 150] [--json out.json]

Runs a scenario with realistic sensing and records, at every observation, what the
odometry measures (the joints, the stance cups) and the truth (the body's rotation and
position in the support frame). It then replays the odometry's rigid fit with one input
at a time replaced by the truth and integrates each replacement's change of the body's
increments over the run (rotated with the true heading):

* quantisation: the encoder-quantised joints against the joints;
* kinematics: forward kinematics against the model's cup sites relative to the body
  (MuJoCo's kinematics of the state the odometry sees; it does not change the run);
* tilt and height: the feet projected on the body's plane against the support's (the
  body's true rotation, the heading alone removed);
* slide: the stance cups' true positions on the support moving (the rest of the
  estimate's error beside the other parts, so the parts add up to it; it includes
  what the odometry's own slide model and weights leave);
* heading: the true increments composed with the estimate's heading.

The estimate's error is against the pose the run records; the sum of the parts is
printed beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

import welch_sim.sensors as sensors
from controllers.estimator import rigid_fit_2d
from welch_sim.exceptions import ScenarioError

sys.path.insert(0, str(Path(__file__).resolve().parent))
import sensing_record  # noqa: E402


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _observe(plant, sites, est, true_pose, joints, cups) -> dict:
    rot, pos = plant.base_frame()
    values = {"q": joints, "stance": cups, "est": est, "true": true_pose, "rot": rot}
    values.update(pos=pos, sites=sites)
    return {k: np.array(v, dtype=float) for k, v in values.items()}


def record(s):
    """Run ``s``; per observation the joints, stance flags, estimate, true pose and the
    body's rotation and position in the support frame, and the cup sites there."""
    result, _, _, rec = sensing_record.record(s, _observe)
    return result, rec


def increments(feet, stance):
    """The rigid fit's body increments (n, 3) over the common stance feet (n, 6, 2)."""
    n = len(feet)
    inc = np.zeros((n, 3))
    last = np.zeros(3)
    for k in range(1, n):
        c = stance[k] & stance[k - 1]
        if np.count_nonzero(c) >= 2:
            d, dth = rigid_fit_2d(feet[k][c], feet[k - 1][c])
            last = np.array([d[0], d[1], dth])
        inc[k] = last
    return inc


def decompose(geom, rec) -> dict:
    """The parts of the estimate's position error (module docstring): for each, its value
    at the end and its RMS over the run [m]."""
    q = rec["q"].reshape(-1, 6, 4)
    stance = rec["stance"] > 0.5
    rot, pos, true, est = rec["rot"], rec["pos"], rec["true"], rec["est"]
    n = len(q)
    th = true[:, 2]
    step = sensors.ENCODER_STEP
    fk_quant = geom.foot_in_body(np.round(q / step) * step)
    fk = geom.foot_in_body(q)
    cups = rec["sites"]  # the cup sites, support frame
    in_body = np.einsum("nji,nkj->nki", rot, cups - pos[:, None, :])
    heading_only = np.einsum(
        "nji,nkj->nki", np.array([_rz(a) for a in th]), cups[..., :2] - pos[:, None, :2]
    )
    inc_true = np.zeros((n, 3))
    for k in range(1, n):
        inc_true[k, :2] = _rz(-th[k - 1]) @ (true[k, :2] - true[k - 1, :2])
        inc_true[k, 2] = th[k] - th[k - 1]
    fits = [increments(f, stance) for f in (fk_quant[..., :2], fk[..., :2], in_body[..., :2])]
    fits.append(increments(heading_only, stance))

    def integrate(d_inc):
        e = np.zeros((n, 2))
        for k in range(1, n):
            e[k] = e[k - 1] + _rz(th[k - 1]) @ d_inc[k, :2]
        return e

    parts = {
        "quantisation": integrate(fits[0] - fits[1]),
        "kinematics": integrate(fits[1] - fits[2]),
        "tilt and height": integrate(fits[2] - fits[3]),
    }
    head = np.zeros((n, 2))
    for k in range(1, n):
        head[k] = head[k - 1] + (_rz(est[k - 1, 2]) - _rz(th[k - 1])) @ inc_true[k, :2]
    parts["heading"] = head
    err = est[:, :2] - true[:, :2]
    parts["slide"] = err - sum(parts.values())
    parts["estimate"] = err
    return {
        k: {
            "final_m": [float(v) for v in e[-1]],
            "rms_m": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
        }
        for k, e in parts.items()
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sensing_record.add_arguments(ap, "write the parts to this file")
    a = ap.parse_args(argv)
    try:
        s = sensing_record.realistic_scenario(a.scenario, a.duration)
        result, rec = record(s)
    except ScenarioError as exc:  # bad input, refused before the robot moves
        print(exc, file=sys.stderr)
        return 2
    parts = decompose(result.geom, rec)
    n = len(rec["q"])
    print(f"{s.name}, {n} observations: the estimate's error, final (x, y) and RMS [cm]")
    for k, v in parts.items():
        x, y = (100.0 * c for c in v["final_m"])
        print(f"  {k:16s} ({x:+7.2f}, {y:+7.2f})  RMS {100.0 * v['rms_m']:6.2f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"scenario": s.name, "parts": parts}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
