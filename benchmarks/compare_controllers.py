"""The paper's MPC against the baseline stride policy on the same robot and references.

Runs ``paper``, ``figure_eight`` and ``wall_climb`` (physics, no video, the scenarios'
durations) once with the paper's controller and once with
:class:`controllers.baselines.KeyPointStride` (a proportional stride toward the period's
key point, no prediction, no limb constraints) as a stride-level plug-in, through the
same gait, IK, safety clamp and monitor. Writes ``benchmarks/results/controllers.json``
(tracking, violations, clamps, IK misses, detachments, falls) and prints the README's
table.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

from _args import parse_no_options  # noqa: E402

from welch_sim.metrics import summarize  # noqa: E402
from welch_sim.runner import run_loop  # noqa: E402
from welch_sim.scenario import load_scenario, with_overrides  # noqa: E402

SCENARIOS = ("paper", "figure_eight", "wall_climb")
BASELINE = "controllers.baselines:key_point_stride"
RESULT = ROOT / "benchmarks" / "results" / "controllers.json"
KEYS = (
    "rms_position_error_m",
    "max_position_error_m",
    "time_to_reach_s",
    "joint_limit_violations",
    "max_joint_limit_excess_rad",
    "command_clamps",
    "ik_unreachable",
    "cup_detachments",
    "fell",
)


def main(argv: list[str] | None = None) -> int:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    t0 = time.perf_counter()
    table = {}
    for name in SCENARIOS:
        base = with_overrides(load_scenario(name), run={"video": False})
        for label, s in (
            ("paper MPC", base),
            ("KeyPointStride", with_overrides(base, controller={"policy": BASELINE})),
        ):
            m = summarize(run_loop(s))
            table.setdefault(name, {})[label] = {k: m[k] for k in KEYS}
    out = {"scenarios": table, "baseline": BASELINE, "wall_s": time.perf_counter() - t0}
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")
    print(
        "| scenario | controller | RMS after 15 s [cm] | max error [cm] | violations | "
        "max excess [rad] | clamps | IK misses | detachments | fell |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, rows in table.items():
        for label, m in rows.items():
            print(
                f"| `{name}` | {label} | {100 * m['rms_position_error_m']:.2f} | "
                f"{100 * m['max_position_error_m']:.1f} | {m['joint_limit_violations']} | "
                f"{m['max_joint_limit_excess_rad']:.3f} | {m['command_clamps']} | "
                f"{m['ik_unreachable']} | {m['cup_detachments']} | {m['fell']} |"
            )
    print(f"-> {RESULT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
