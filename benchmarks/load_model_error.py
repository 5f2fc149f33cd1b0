"""The load model's prediction error against a physics run's measured loads.

For every control tick of a physics run's outputs (``timeseries.csv``: the measured
joints, heading and suction; ``loads.csv``: the cups' tension and shear and the torque
ratios per joint kind, the extremes of the tick's physics steps), the model of
:mod:`controllers.loads_model` is evaluated at the measured joints and heading with the
held cups (a tension in ``loads.csv``) as the stance set, and compared with what the
physics measured. Ticks count only where the stance set is the same for the five ticks
before and after (away from touch-downs and lift-offs, whose transients a quasi-static
model does not have). The payload is read from ``summary.json`` (at the body origin).

    python benchmarks/load_model_error.py RUN_DIR [RUN_DIR ...] [--split min_norm] [--json F]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from controllers.loads_model import SPLITS, stance_loads
from controllers.params import load_params
from welch_sim.loads import controller_load_model


def _column(rows, name):
    return np.array([float(r[name]) if r[name] != "" else math.nan for r in rows])


def run_error(run: Path, split: str) -> dict:
    summary = json.loads((run / "summary.json").read_text())
    ts = list(csv.DictReader(open(run / "timeseries.csv")))
    ld = list(csv.DictReader(open(run / "loads.csv")))
    n = min(len(ts), len(ld))
    ts, ld = ts[:n], ld[:n]
    model = controller_load_model(load_params(), summary["scene"], summary.get("payload_kg") or 0.0)
    model = dataclasses.replace(model, split=split)
    q = np.stack(
        [_column(ts, f"leg{j}_q{k}") for j in range(1, 7) for k in range(1, 5)], axis=1
    ).reshape(n, 6, 4)
    theta = _column(ts, "theta")
    tension = np.stack([_column(ld, f"leg{j}_tension_N") for j in range(1, 7)], axis=1)
    shear = np.stack([_column(ld, f"leg{j}_shear_N") for j in range(1, 7)], axis=1)
    ratio = np.stack([_column(ld, f"torque_ratio_q{k}") for k in range(1, 5)], axis=1)
    held = np.isfinite(tension)
    steady = np.ones(n, dtype=bool)
    for d in range(-5, 6):
        steady &= np.all(held == np.roll(held, d, axis=0), axis=1)
    steady[:5] = steady[-5:] = False
    steady &= held.sum(axis=1) >= 3
    err_t, err_s, err_r, meas_t = [], [], [], []
    for stance in {tuple(h) for h in held[steady]}:
        ticks = np.flatnonzero(steady & np.all(held == np.array(stance), axis=1))
        loads = stance_loads(model, q[ticks], theta[ticks], np.array(stance))
        st = np.array(stance)
        err_t.append((loads.tension[:, st] - tension[ticks][:, st]).ravel())
        meas_t.append(tension[ticks][:, st].ravel())
        sh = np.abs(loads.shear).sum(axis=-1)  # |F1| + |F2|, the pyramid's measure
        err_s.append((sh[:, st] - shear[ticks][:, st]).ravel())
        pred_r = (np.abs(loads.torque) / np.asarray(model.torque_limit)).max(axis=1)
        err_r.append(pred_r - ratio[ticks])
    err_t, err_s, meas_t = map(np.concatenate, (err_t, err_s, meas_t))
    err_r = np.concatenate(err_r)

    def stats(e):
        a = np.abs(e)
        return {
            "median_abs": float(np.median(a)),
            "p95_abs": float(np.percentile(a, 95)),
            "mean": float(e.mean()),
        }

    return {
        "run": str(run),
        "scene": summary["scene"],
        "payload_kg": summary.get("payload_kg"),
        "split": split,
        "ticks": int(steady.sum()),
        "tension_N": stats(err_t),
        "shear_N": stats(err_s),
        "measured_tension_range_N": [float(meas_t.min()), float(meas_t.max())],
        "torque_ratio": {f"q{k + 1}": stats(err_r[:, k]) for k in range(4)},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--split", choices=SPLITS, default="min_norm")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    out = [run_error(r, a.split) for r in a.runs]
    for r in out:
        t, s = r["tension_N"], r["shear_N"]
        tq = " ".join(
            f"{k} {v['median_abs']:.3f}/{v['p95_abs']:.3f}" for k, v in r["torque_ratio"].items()
        )
        print(
            f"{r['run']} ({r['scene']}, {r['payload_kg']} kg, {r['split']}, {r['ticks']} ticks): "
            f"tension |err| median {t['median_abs']:.1f} N p95 {t['p95_abs']:.1f} N "
            f"(bias {t['mean']:+.1f}); shear median {s['median_abs']:.1f} p95 "
            f"{s['p95_abs']:.1f} N (bias {s['mean']:+.1f}); torque ratio median/p95 {tq}"
        )
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
