"""What the controller interface costs: the same runs before and after it, alternated.

The control tick got one owner (``controllers.interface``: observations, actions, the
paper's controller behind ``act``, a monitor) in the commit after :data:`BEFORE`. This
benchmark unpacks :data:`BEFORE` with ``git archive`` into a temporary folder and runs
``paper_kinematic`` (50 s, Eq. 3 plant) and ``paper`` in physics (50 s, no video) in
fresh interpreters, before and after in turn (A B A B ...), ``ROUNDS`` times each, with
the same Python and packages. Each run reports the loop's wall time
(``RunResult.wall_time_s``, the control loop alone, as both versions report it) and the
process's CPU time over the whole ``run_loop`` call. The fastest of the rounds would be
the usual estimator of a program's own cost, but on this machine even the CPU time of
the same run varies by a factor of 1.5 over minutes (the virtual machine's speed
drifts), so the cost is the median of the rounds' paired ratios:
``cost = median(after_i / before_i) - 1`` of the loop times, each pair run back to
back under the same conditions (target <= 5 %). One BLAS thread in both. The fastest
CPU times and the medians are reported beside it. Results in
``benchmarks/results/interface.json``, with the machine's load average.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from _args import parse_no_options

ROOT = Path(__file__).resolve().parent.parent
BEFORE = "fe1c515"  # the last commit with the tick spread over runner, plant and gait
ROUNDS = 9
TARGET = 0.05  # [-] the interface may cost at most 5 % of the loop
RESULT = ROOT / "benchmarks" / "results" / "interface.json"

CHILD = """
import json, sys, time
sys.path.insert(0, {src!r})
from welch_sim.runner import run_loop
from welch_sim.scenario import load_scenario, with_overrides
s = with_overrides(load_scenario({name!r}), run={{"video": False}})
run_loop(with_overrides(s, run={{"duration": 0.5}}))  # imports and first calls
t0, c0 = time.perf_counter(), time.process_time()
r = run_loop(s)
print(json.dumps({{"loop_s": r.wall_time_s, "wall_s": time.perf_counter() - t0,
                  "cpu_s": time.process_time() - c0,
                  "rows": int(r.n), "root": __import__("welch_sim").__file__}}))
"""


def run(src: Path, name: str) -> dict:
    # One BLAS thread in both: idle BLAS threads spinning on the second core would add
    # CPU time and noise that belong to neither version.
    env = dict(
        os.environ,
        MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
        OPENBLAS_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
    )
    out = subprocess.run(
        [sys.executable, "-c", CHILD.format(src=str(src), name=name)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=src,
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["root"].startswith(str(src)), res["root"]  # the version asked for ran
    return res


def main(argv: list[str] | None = None) -> int:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    t_start = time.perf_counter()
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        before = Path(tmp) / "before"
        before.mkdir()
        archive = Path(tmp) / "before.tar"
        subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), BEFORE], check=True)
        with tarfile.open(archive) as tar:
            tar.extractall(before, filter="data")
        versions = {"before": before, "after": ROOT}
        table = {}
        for name in ("paper_kinematic", "paper"):
            loops = {"before": [], "after": []}
            cpus = {"before": [], "after": []}
            for _ in range(ROUNDS):
                for label, src in versions.items():
                    r = run(src, name)
                    loops[label].append(r["loop_s"])
                    cpus[label].append(r["cpu_s"])
            # Paired: the two runs of a round saw the same state of the machine.
            ratios = [a / b for a, b in zip(loops["after"], loops["before"], strict=True)]
            cost = statistics.median(ratios) - 1.0
            table[name] = {
                "loop_s_before": loops["before"],
                "loop_s_after": loops["after"],
                "cpu_s_before": cpus["before"],
                "cpu_s_after": cpus["after"],
                "min_cpu_before_s": min(cpus["before"]),
                "min_cpu_after_s": min(cpus["after"]),
                "median_loop_before_s": statistics.median(loops["before"]),
                "median_loop_after_s": statistics.median(loops["after"]),
                "median_cost": statistics.median(loops["after"])
                / statistics.median(loops["before"])
                - 1.0,
                "fastest_cpu_cost": min(cpus["after"]) / min(cpus["before"]) - 1.0,
                "paired_ratios": ratios,
                "cost": cost,
                "met": cost <= TARGET,
            }
    out = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_at_start": load},
        "before": BEFORE,
        "rounds": ROUNDS,
        "target_cost_max": TARGET,
        "runs": table,
        "wall_s": time.perf_counter() - t_start,
    }
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")
    for name, r in table.items():
        print(
            f"{name:<16} paired median {100 * r['cost']:+.1f} % (target <= "
            f"{100 * TARGET:.0f} %: {r['met']}); fastest CPU {r['min_cpu_before_s']:.3f} / "
            f"{r['min_cpu_after_s']:.3f} s ({100 * r['fastest_cpu_cost']:+.1f} %); loop "
            f"medians {r['median_loop_before_s']:.3f} / {r['median_loop_after_s']:.3f} s"
        )
    print(f"-> {RESULT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
