"""Mutation testing of the code the joint-limit guarantee rests on: ``make mutation``.

Runs mutmut (the ``[mutation]`` extra) over the functions of :data:`TARGETS` — the
joint ranges, their excess and the IK's range flags, the safety clamp, the limb
constraints, the per-physics-step monitor, the CSV writer and scenario validation —
with the files and the fast test selection of ``[tool.mutmut]`` in ``pyproject.toml``
(each mutant runs only the selected tests that call the mutated function). Writes what
happened to every mutant, per file (killed / survived / timeout / no tests), the kill
rate and the survivors, each with the reason it is equivalent when it has been reviewed
(:data:`EQUIVALENT`), to ``benchmarks/results/mutation.json``. Not part of ``make test``
(minutes, not seconds).

    python benchmarks/mutation.py [--jobs N] [--report-only] [--only FILE ...]

``--report-only`` writes the summary from the last run's results (``mutants/``) without
running anything; ``--only`` restricts the run (and the summary) to some of the files.
mutmut keeps its results in ``mutants/`` and re-runs only the mutants of functions that
changed since.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULT = ROOT / "benchmarks" / "results" / "mutation.json"
TARGET_RATE = 0.90  # [-] of the mutants killed

#: File -> the functions mutated ("*": all of it; "Class.method" for a method).
TARGETS = {
    "controllers/ik.py": ["joint_range_excess", "leg_ik", "clamp_to_limits"],
    "controllers/limb.py": [
        "semi_period_feet",
        "stretch_yaw",
        "LimbBounds.from_geometry",
        "limb_constraints",
    ],
    "welch_sim/monitor.py": ["*"],
    "welch_sim/outputs.py": ["write_timeseries"],
    "welch_sim/scenario.py": [
        "_check_value",
        "_plugin_spec",
        "_controller_cross_checks",
        "_cross_checks",
    ],
}

#: Survivors reviewed as equivalent (no input the code can get behaves differently):
#: mutant name -> (the mutated line, why). A survivor whose mutated line is not the one
#: recorded here (the function changed, the numbering moved) is reported as not reviewed.
_PROMOTE = (
    "numeric input: the subtraction from (clip against) the float64 limits promotes int "
    "arrays, lists and float32 to float64 as the conversion does (same values, same dtype)"
)
_ROLES = (
    "the roles are +-1, exact in every numeric dtype, and every product with them has a "
    "float64 factor from the converted stride: the same float64 values"
)
_SLICE = (
    "{what} has exactly {n} columns, so [..., {a}:{b}] and [..., {a}:{c}] select the same column"
)

EQUIVALENT: dict[str, tuple[str, str]] = {
    "controllers.ik.x_joint_range_excess__mutmut_3": ("q = np.asarray(q, dtype=None)", _PROMOTE),
    "controllers.ik.x_joint_range_excess__mutmut_5": ("q = np.asarray(q, )", _PROMOTE),
    "controllers.ik.x_clamp_to_limits__mutmut_3": ("q = np.asarray(q, dtype=None)", _PROMOTE),
    "controllers.ik.x_clamp_to_limits__mutmut_5": ("q = np.asarray(q, )", _PROMOTE),
    "controllers.limb.x_semi_period_feet__mutmut_11": (
        "lam = geom.tripod_sign if lam is None else np.asarray(lam, dtype=None)",
        _ROLES,
    ),
    "controllers.limb.x_semi_period_feet__mutmut_13": (
        "lam = geom.tripod_sign if lam is None else np.asarray(lam, )",
        _ROLES,
    ),
    "controllers.limb.x_stretch_yaw__mutmut_12": (
        "lam = geom.tripod_sign if lam is None else np.asarray(lam, dtype=None)",
        _ROLES,
    ),
    "controllers.limb.x_stretch_yaw__mutmut_14": (
        "lam = geom.tripod_sign if lam is None else np.asarray(lam, )",
        _ROLES,
    ),
    "controllers.limb.x_semi_period_feet__mutmut_20": (
        "s_l, psi, s_z = u[..., 0:1], u[..., 1:2], u[..., 2:4]",
        _SLICE.format(what="the stride u[..., 3] (the documented shape)", n=3, a=2, b=3, c=4),
    ),
    "controllers.limb.x_stretch_yaw__mutmut_49": (
        "s_l, psi, s_z = u[..., 0:1], u[..., 1:2], u[..., 2:4]",
        _SLICE.format(what="the stride u[..., 3] (the documented shape)", n=3, a=2, b=3, c=4),
    ),
    "controllers.limb.x_stretch_yaw__mutmut_150": (
        "d[..., 1:3] * dp[..., 1, :]",
        _SLICE.format(
            what="d (foot minus hip, [..., 6, 2], made by the function)", n=2, a=1, b=2, c=3
        ),
    ),
    "controllers.limb.x_stretch_yaw__mutmut_161": (
        "d[..., 1:3] * dp[..., 0, :]",
        _SLICE.format(
            what="d (foot minus hip, [..., 6, 2], made by the function)", n=2, a=1, b=2, c=3
        ),
    ),
    "welch_sim.monitor.x_horizontal_stretch__mutmut_3": (
        "q = np.asarray(q, dtype=None)",
        "the joints are numbers; cos and sin of an int or float array give the same floats",
    ),
    "welch_sim.monitor.x_horizontal_stretch__mutmut_5": (
        "q = np.asarray(q, )",
        "as mutant 3: the dtype only changes how ints are stored before cos and sin",
    ),
    "welch_sim.outputs.x_write_timeseries__mutmut_6": (
        'with open(path, "w", newline=None) as fh:',
        "POSIX: universal newlines write '\\n' as os.linesep, which is '\\n'",
    ),
    "welch_sim.outputs.x_write_timeseries__mutmut_9": (
        'with open(path, "w", ) as fh:',
        "as mutant 6 (newline=None is the default)",
    ),
    "welch_sim.outputs.x_write_timeseries__mutmut_19": (
        "chunk = 2001",
        "the chunk size only sets how many rows are written at once",
    ),
    "welch_sim.scenario.x__cross_checks__mutmut_16": (
        "if abs(ratio - round(ratio)) >= 1e-9:",
        "the boundary of a round-off tolerance: no timestep one writes gives a ratio exactly "
        "1e-9 from a whole number",
    ),
    "welch_sim.monitor.xǁMonitorǁreset__mutmut_1": (
        "self._attached[:] = None",
        "None assigned into a bool array is False",
    ),
}


def module_of(path: str) -> str:
    return path.removesuffix(".py").replace("/", ".")


def patterns(path: str) -> list[str]:
    """mutmut's names of the mutants of a file's target functions, as globs."""
    mod = module_of(path)
    out = []
    for f in TARGETS[path]:
        if f == "*":
            out.append(f"{mod}.*")
        elif "." in f:
            cls, meth = f.split(".")
            out.append(f"{mod}.xǁ{cls}ǁ{meth}__mutmut_*")
        else:
            out.append(f"{mod}.x_{f}__mutmut_*")
    return out


def status_of(code) -> str:
    from mutmut.stats import status_by_exit_code

    return status_by_exit_code[code]


def mutated_line(name: str) -> str:
    """The mutant's changed line(s), from ``mutmut show``."""
    out = subprocess.run(
        [sys.executable, "-m", "mutmut", "show", name],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    ).stdout
    added = [
        ln[1:].strip() for ln in out.splitlines() if ln.startswith("+") and not ln.startswith("+++")
    ]
    return " / ".join(added)


def summarize(files: list[str], command: list[str], wall: float | None) -> dict:
    import mutmut

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    per_file = {}
    survivors = []
    totals = {"mutants": 0, "killed": 0, "survived": 0, "timeout": 0, "no tests": 0, "other": 0}
    for path in files:
        meta = ROOT / "mutants" / (path + ".meta")
        codes = json.loads(meta.read_text())["exit_code_by_key"] if meta.exists() else {}
        globs = patterns(path)
        names = sorted(n for n in codes if any(fnmatch.fnmatchcase(n, g) for g in globs))
        counts = {k: 0 for k in totals}
        for n in names:
            st = status_of(codes[n])
            key = st if st in counts else "other"
            counts[key] += 1
            counts["mutants"] += 1
            if st in ("survived", "no tests", "suspicious"):
                line = mutated_line(n)
                known = EQUIVALENT.get(n)
                entry = {"mutant": n, "status": st, "mutated_line": line}
                if known and known[0] in line:
                    entry["verdict"] = "equivalent"
                    entry["reason"] = known[1]
                else:
                    entry["verdict"] = "not reviewed"
                survivors.append(entry)
        counts["kill_rate"] = round(counts["killed"] / counts["mutants"], 4) if names else None
        per_file[path] = {"functions": TARGETS[path], **counts}
        for k in totals:
            totals[k] += counts[k]
    n = totals["mutants"]
    equivalent = sum(1 for s in survivors if s["verdict"] == "equivalent")
    return {
        "tool": f"mutmut {mutmut.__version__}",
        "command": " ".join(command) if command else "(report only: results of the last run)",
        "wall_time_s": None if wall is None else round(wall, 1),
        "test_selection": cfg.get("pytest_add_cli_args_test_selection", []),
        "pytest_args": cfg.get("pytest_add_cli_args", []),
        "files": per_file,
        "total": totals,
        "kill_rate": round(totals["killed"] / n, 4) if n else None,
        "kill_rate_without_equivalent": (
            round(totals["killed"] / (n - equivalent), 4) if n - equivalent else None
        ),
        "target_kill_rate": TARGET_RATE,
        "survivors": survivors,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="mutants at once")
    ap.add_argument("--report-only", action="store_true", help="summarize the last run only")
    ap.add_argument("--only", nargs="+", choices=sorted(TARGETS), help="files to run")
    args = ap.parse_args(argv)
    files = args.only or list(TARGETS)
    command: list[str] = []
    wall = None
    if not args.report_only:
        globs = [g for f in files for g in patterns(f)]
        command = ["mutmut", "run", "--max-children", str(args.jobs), *globs]
        t0 = time.perf_counter()
        env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
        subprocess.run([sys.executable, "-m", *command], cwd=ROOT, env=env, check=True)
        wall = time.perf_counter() - t0
    summary = summarize(files, command, wall)
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n")
    tot = summary["total"]
    print(f"\n{'file':<24} {'mutants':>7} {'killed':>6} {'survived':>8} {'timeout':>7} {'rate':>6}")
    for path, c in summary["files"].items():
        rate = "-" if c["kill_rate"] is None else f"{100 * c['kill_rate']:.1f}%"
        print(
            f"{path:<24} {c['mutants']:>7} {c['killed']:>6} {c['survived']:>8} "
            f"{c['timeout']:>7} {rate:>6}"
        )
    rate = summary["kill_rate"]
    print(f"killed {tot['killed']} of {tot['mutants']} ({100 * (rate or 0):.1f}%)")
    for s in summary["survivors"]:
        print(f"  {s['status']}: {s['mutant']} [{s['verdict']}] {s['mutated_line']}")
    print(f"summary: {RESULT.relative_to(ROOT)}")
    return 0 if rate is not None and rate >= TARGET_RATE else 1


if __name__ == "__main__":
    sys.exit(main())
