"""Benchmark of a run's set-up on long references: segmentation work and memory.

For straight lines of 1000, 4000 and 20000 s (0.1 m/s, the paper's stride length and
tick) it times :func:`controllers.planning.segment` over the whole reference and
:func:`welch_sim.runner.prepare` of a 1 s run of it (cropped), and counts the reference
samples the segmentation evaluates and the largest single batch of them (the memory
bound: a window, never the whole reference). Linear work shows as a constant time and
a constant sample count per second of reference. Results go to
``benchmarks/results/segment.json``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from _args import parse_no_options

from controllers.planning import segment
from controllers.references import LineReference, Reference
from welch_sim.runner import prepare
from welch_sim.scenario import scenario_from_dict

OUT = Path(__file__).resolve().parent / "results" / "segment.json"
STRIDE_M = 0.1738  # [m] the paper's run's reference stride (Eq. 16 with the margins)
TS = 0.01  # [s]


class Counting(Reference):
    def __init__(self, inner: Reference):
        self.inner = inner
        self.t_start, self.t_end, self.directed = inner.t_start, inner.t_end, inner.directed
        self.samples = self.largest = 0

    def _sample(self, t):
        n = int(t.size)
        self.samples += n
        self.largest = max(self.largest, n)
        return self.inner._sample(t)


def main(argv: list[str] | None = None) -> None:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    rows = []
    for length in (1000.0, 4000.0, 20000.0):
        ref = Counting(LineReference([0.0, 0.0], [0.1, 0.0], duration=length))
        t0 = time.perf_counter()
        seg = segment(ref, STRIDE_M, dt=TS)
        whole_s = time.perf_counter() - t0
        s = scenario_from_dict(
            {
                "run": {"mode": "kinematic", "duration": 1.0},
                "initial": {"pose": [0.0, 0.0, 0.0]},
                "reference": {
                    "type": "line",
                    "start": [0.0, 0.0],
                    "velocity": [0.1, 0.0],
                    "duration": length,
                },
            }
        )
        t0 = time.perf_counter()
        prepare(s)
        cropped_s = time.perf_counter() - t0
        rows.append(
            {
                "reference_s": length,
                "periods": seg.n_periods,
                "segment_whole_s": whole_s,
                "segment_ms_per_reference_s": 1e3 * whole_s / length,
                "samples_per_tick": ref.samples / (length / TS),
                "largest_batch": ref.largest,
                "prepare_1s_run_s": cropped_s,
            }
        )
        print(rows[-1])
    OUT.parent.mkdir(exist_ok=True)
    result = {"load_average": os.getloadavg(), "lines": rows}
    OUT.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
