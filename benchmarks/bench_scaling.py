"""Benchmark of the MPC step time against the horizons N_p and N_c.

The step inputs are those of ``bench_mpc.py`` (its closed loop of Eq. 3 along the
paper's reference under the default controller, N_p = 30, N_c = 2), recorded once.
For every N_p in {10, 30, 100, 300} and N_c in {1, 2, 5, 10} a fresh
:class:`controllers.mpc.StrideMpc` with ``MpcConfig(n_p=N_p, n_c=N_c)`` (the rest the
paper's) is warmed up on 50 steps, reset, and timed on ``STEPS`` consecutive recorded
steps (consecutive, so the warm start works as in a run); the best of ``PASSES``
passes (by median) is reported, as in ``bench_mpc.py``. Results go to
``benchmarks/results/scaling.json``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _args import parse_no_options  # noqa: E402
from bench_mpc import record_states  # noqa: E402

from controllers.geometry import RobotGeometry  # noqa: E402
from controllers.mpc import MpcConfig, StrideMpc  # noqa: E402

N_P = [10, 30, 100, 300]
N_C = [1, 2, 5, 10]
STEPS = 600  # timed consecutive steps per configuration
START = 300  # first timed record (past the start-up transient)
PASSES = 2
TARGET_MS = 0.3  # [ms] median step at the paper's N_p = 30, N_c = 2
RESULT = ROOT / "benchmarks" / "results" / "scaling.json"


def time_config(geom, cfg, records):
    best = None
    for _ in range(PASSES):
        mpc = StrideMpc(geom, cfg)
        for rec in records[:50]:
            mpc.step(*rec)
        mpc.reset()
        ms, iters, statuses = [], [], []
        for rec in records[START : START + STEPS]:
            t0 = time.perf_counter()
            res = mpc.step(*rec)
            ms.append((time.perf_counter() - t0) * 1e3)
            iters.append(res.sqp_iters)
            statuses.append(res.status)
        ms = np.asarray(ms)
        if best is None or np.median(ms) < np.median(best[0]):
            best = (ms, iters, statuses)
    ms, iters, statuses = best
    names, counts = np.unique(statuses, return_counts=True)
    return {
        "n_p": cfg.n_p,
        "n_c": cfg.n_c,
        "step_ms_median": float(np.median(ms)),
        "step_ms_p99": float(np.percentile(ms, 99)),
        "sqp_iters_mean": float(np.mean(iters)),
        "statuses": {str(n): int(c) for n, c in zip(names, counts, strict=True)},
    }


def main(argv: list[str] | None = None) -> int:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    t_start = time.perf_counter()
    geom = RobotGeometry.from_params()
    records = record_states(StrideMpc(geom, MpcConfig()))
    table = []
    for n_p in N_P:
        for n_c in N_C:
            if n_c > n_p:
                continue
            table.append(time_config(geom, MpcConfig(n_p=n_p, n_c=n_c), records))
            r = table[-1]
            print(
                f"N_p {n_p:4d} N_c {n_c:3d}: median {r['step_ms_median']:7.3f} ms, "
                f"p99 {r['step_ms_p99']:7.3f} ms, SQP iters {r['sqp_iters_mean']:.2f}",
                flush=True,
            )
    paper = next(r for r in table if (r["n_p"], r["n_c"]) == (30, 2))
    out = {
        "steps_per_config": STEPS,
        "first_step": START,
        "passes": PASSES,
        "table": table,
        "median_ms_grid": {
            f"n_p={n_p}": {
                f"n_c={r['n_c']}": round(r["step_ms_median"], 4) for r in table if r["n_p"] == n_p
            }
            for n_p in N_P
        },
        "target_step_ms_median_paper_horizons": TARGET_MS,
        "target_met": paper["step_ms_median"] <= TARGET_MS,
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_at_start": os.getloadavg()[0]},
        "wall_s": time.perf_counter() - t_start,
    }
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")
    print("\nmedian step [ms]")
    print("N_p \\ N_c " + "".join(f"{n:>9d}" for n in N_C))
    for n_p in N_P:
        row = out["median_ms_grid"][f"n_p={n_p}"]
        print(f"{n_p:9d} " + "".join(f"{row.get(f'n_c={n}', float('nan')):9.3f}" for n in N_C))
    print(f"target <= {TARGET_MS} ms at N_p = 30, N_c = 2: {out['target_met']}")
    print(f"-> {RESULT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
