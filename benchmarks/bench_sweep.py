"""Benchmark of ``welch-sim sweep``: throughput with 1 and 2 local workers.

A sweep of ``RUNS`` short kinematic runs of ``paper_kinematic`` (``DURATION`` s each,
random start poses, no plots) is run by :func:`welch_sim.sweep.run_sweep` with the
local backend (spawn process pool) and 1, then 2 workers, each into a fresh output
directory. Throughput is runs per second of wall time, the pool's start-up (spawned
interpreters importing numpy/scipy/osqp) included; the target is >= 1.6x with 2
workers. The two tables must agree on every metric but the wall-clock ones. Results
go to ``benchmarks/results/sweep.json``.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _args import parse_no_options  # noqa: E402

from welch_sim.sweep import run_sweep, sweep_from_dict  # noqa: E402

RUNS = 8
DURATION = 10.0  # [s] simulated per run
WORKERS = [1, 2]
TARGET_SPEEDUP = 1.6
WALL_CLOCK = {"wall_time_s", "real_time_factor", "mpc_ms_median", "mpc_ms_p99", "timing_s"}
RESULT = ROOT / "benchmarks" / "results" / "sweep.json"


def main(argv: list[str] | None = None) -> int:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    t_start = time.perf_counter()
    sweep = sweep_from_dict(
        {
            "name": "bench",
            "base": "paper_kinematic",
            "seed": 0,
            "set": {"run.duration": DURATION, "run.settle_time": 5.0},
            "random": {
                "n": RUNS,
                "initial.pose": {"low": [-0.2, -1.2, -0.3], "high": [0.2, -0.8, 0.3]},
            },
        },
        source="bench_sweep",
    )
    results, tables = [], []
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        for n in WORKERS:
            t0 = time.perf_counter()
            res = run_sweep(sweep, Path(tmp) / f"w{n}", workers=n)
            wall = time.perf_counter() - t0
            ok = sum(r["status"] == "ok" for r in res.rows)
            run_s = [r["summary"].get("wall_time_s", 0.0) for r in res.rows]
            results.append(
                {
                    "workers": n,
                    "runs": len(res.rows),
                    "ok": ok,
                    "wall_s": wall,
                    "runs_per_s": len(res.rows) / wall,
                    "loop_s_per_run_mean": sum(run_s) / len(run_s),
                }
            )
            tables.append(
                [{k: v for k, v in r["summary"].items() if k not in WALL_CLOCK} for r in res.rows]
            )
            print(f"{n} worker(s): {len(res.rows)} runs in {wall:.2f} s", flush=True)
    speedup = results[1]["runs_per_s"] / results[0]["runs_per_s"]
    out = {
        "runs": RUNS,
        "run_duration_s": DURATION,
        "scenario": "paper_kinematic",
        "backend": "local (spawn)",
        "results": results,
        "speedup_2_workers": speedup,
        "target_speedup": TARGET_SPEEDUP,
        "target_met": speedup >= TARGET_SPEEDUP,
        "tables_identical": tables[0] == tables[1],
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_at_start": os.getloadavg()[0]},
        "wall_s": time.perf_counter() - t_start,
    }
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")
    print(f"{'workers':>7} {'wall s':>7} {'runs/s':>7}")
    for r in results:
        print(f"{r['workers']:>7} {r['wall_s']:7.2f} {r['runs_per_s']:7.2f}")
    print(
        f"speedup with 2 workers {speedup:.2f}x (target >= {TARGET_SPEEDUP}x: "
        f"{out['target_met']}); tables identical: {out['tables_identical']}"
    )
    print(f"-> {RESULT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
