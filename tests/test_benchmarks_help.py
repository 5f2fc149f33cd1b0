"""Every benchmark script answers ``--help`` and refuses an unknown argument without
running: a benchmark takes minutes and rewrites its committed JSON in
``benchmarks/results/``, so neither may happen by asking it what it does.

The scripts run in one child process (``runpy``, as ``python benchmarks/X.py`` runs
them), so that the package imports are paid once; a script that ignored its arguments
would run its benchmark there: it is stopped when it opens a result for writing (so a
failing test leaves the committed results alone; ``open``, ``os.open`` and the moves
``os.replace`` / ``os.rename`` are guarded), or by the timeout.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"

_CHILD = r"""
import builtins, contextlib, io, json, os, runpy, sys
results = sys.argv.pop(1)
real_open = io.open

def guarded(file, mode="r", *args, **kwargs):  # a benchmark that runs cannot write
    if any(c in mode for c in "wax+") and str(file).startswith(results):
        raise RuntimeError(f"{file} opened for writing")
    return real_open(file, mode, *args, **kwargs)

def guarded_os_open(path, flags, *args, **kwargs):  # tempfile.mkstemp's way in
    if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and str(path).startswith(results):
        raise RuntimeError(f"{path} opened for writing")
    return real_os_open(path, flags, *args, **kwargs)

def guarded_move(real):  # os.replace / os.rename onto a result
    def move(src, dst, *args, **kwargs):
        if str(dst).startswith(results):
            raise RuntimeError(f"{dst} written by a move")
        return real(src, dst, *args, **kwargs)
    return move

real_os_open = os.open
builtins.open = io.open = guarded
os.open = guarded_os_open
os.replace, os.rename = guarded_move(os.replace), guarded_move(os.rename)
out = {}
for path in sys.argv[1:]:
    for args in (["--help"], ["--no-such-option"]):
        sys.argv = [path, *args]
        sys.path.insert(0, str(__import__("pathlib").Path(path).parent))
        text, err = io.StringIO(), io.StringIO()
        code = None
        with contextlib.redirect_stdout(text), contextlib.redirect_stderr(err):
            try:
                runpy.run_path(path, run_name="__main__")
            except SystemExit as exc:
                code = exc.code
        out[f"{path} {args[0]}"] = [code, text.getvalue(), err.getvalue()]
print(json.dumps(out))
"""


def _scripts() -> list[Path]:
    return sorted(p for p in BENCHMARKS.glob("*.py") if '__name__ == "__main__"' in p.read_text())


def test_every_benchmark_answers_help_and_refuses_unknown_arguments():
    scripts = _scripts()
    assert len(scripts) >= 15  # the benchmarks are there
    results = BENCHMARKS / "results"
    before = {p.name: p.stat().st_mtime_ns for p in results.iterdir()}
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(results), *map(str, scripts)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    for path in scripts:
        code, text, _ = out[f"{path} --help"]
        assert code == 0 and text.startswith("usage:"), (path.name, code, text[:200])
        code, _, err = out[f"{path} --no-such-option"]
        assert code == 2 and "error:" in err, (path.name, code, err[-200:])
    after = {p.name: p.stat().st_mtime_ns for p in results.iterdir()}
    assert after == before  # nothing written
