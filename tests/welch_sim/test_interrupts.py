"""Ctrl-C and kill -9, with real signals on real ``welch-sim`` processes.

What each phase promises (README, "Where outputs go, and Ctrl-C"): a Ctrl-C during the
start-up ends with one line and exit 130, nothing written; during the control loop, the
plots or the writing of the files, exit 130 with the rows so far and a summary marked
``interrupted``; a second Ctrl-C never loses them. A sweep stops its workers, writes
``sweep.csv`` with the finished runs and exits 130; its workers end with it, also when it
is killed with SIGKILL.

The runs are slowed by a plug-in policy that sleeps in every tick instead of computing,
so that a signal lands where the test means it to, on a loaded machine too, without
using the CPU.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LINUX = sys.platform.startswith("linux")
needs_proc = pytest.mark.skipif(not LINUX, reason="reads process states from /proc (Linux)")

SLEEPY_POLICY = """
import os, signal, threading, time

def make(sleep=0.01, sigint_at=None, second_after=None):
    sent = []

    def act(obs):
        time.sleep(sleep)
        if sigint_at is not None and obs["t"] >= sigint_at and not sent:
            sent.append(obs["t"])
            if second_after is not None:  # started first: the Ctrl-C may raise at once
                threading.Timer(
                    second_after, os.kill, (os.getpid(), signal.SIGINT)
                ).start()
            os.kill(os.getpid(), signal.SIGINT)
        return [0.0, 0.0, 0.0]

    return act
"""


def _env():
    return dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))


def _foreground():
    # A run as a user starts it at a terminal: Ctrl-C delivered (a test runner started
    # in the background has SIGINT ignored, which its children would inherit).
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _popen(args, cwd, **kw):
    return subprocess.Popen(
        args,
        cwd=cwd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_foreground,
        **kw,
    )


def _welch_sim(*args):
    return [sys.executable, "-m", "welch_sim.cli", *map(str, args)]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _assert_clean_stderr(err: str) -> None:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("welch-sim:") for ln in lines), err


def _wait_for(cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


def _proc_stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text.rsplit(")", 1)[1].split()  # [state, ppid, pgrp, ...]


def _alive(pid: int) -> bool:
    st = _proc_stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _children(pid: int) -> list[int]:
    kids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            st = _proc_stat(int(d))
            if st is not None and int(st[1]) == pid:
                kids.append(int(d))
    return kids


def _has_loaded(pid: int, library: str) -> bool:
    """``library`` (a shared object) is mapped into ``pid``: its import has begun."""
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


# ---- welch-sim run ------------------------------------------------------------------------
@needs_proc
@pytest.mark.parametrize("delay", [0.0, 0.4])
def test_sigint_during_start_up_is_one_line_and_exit_130(tmp_path, delay):
    out = tmp_path / "out"
    proc = _popen(_welch_sim("run", "paper_kinematic", "--out", out, "--quiet"), REPO)
    # While numpy is imported (then the controllers, OSQP, ...: the start-up, a second
    # or more), or a little later.
    _wait_for(lambda: _has_loaded(proc.pid, "_multiarray_umath"), 60, "numpy's import")
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 130, err
    _assert_clean_stderr(err)
    if delay == 0.0:  # still importing: nothing was run, nothing is written
        assert err.strip() == "welch-sim: interrupted"
        assert not out.exists()


def _policy_scenario(tmp_path: Path, **options) -> Path:
    (tmp_path / "sleepy.py").write_text(SLEEPY_POLICY)
    opts = "".join(f"{k} = {v!r}\n" for k, v in options.items())
    path = tmp_path / "sleepy_run.toml"
    path.write_text(
        'name = "sleepy_run"\n[run]\nmode = "kinematic"\nduration = 5.0\n'
        "[initial]\npose = [0.0, -1.0, 0.0]\n"
        '[controller]\npolicy = "sleepy:make"\n[controller.options]\n' + opts
    )
    return path


def test_a_second_sigint_50_ms_after_the_first_keeps_the_rows(tmp_path):
    """The first Ctrl-C stops the loop; the second lands while the outputs are written
    (the plots are on, which take seconds): the rows so far are still written."""
    scenario = _policy_scenario(tmp_path, sigint_at=0.3, second_after=0.05)
    out = tmp_path / "out"
    proc = _popen(_welch_sim("run", scenario, "--out", out, "--quiet"), tmp_path)
    _, err = proc.communicate(timeout=300)
    err = err.decode()
    assert proc.returncode == 130, err
    _assert_clean_stderr(err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert summary["interrupted_during"] == "simulation"
    rows = _rows(out / "timeseries.csv")
    # The first Ctrl-C came in the tick at t = 0.30 s; the run ends with that tick.
    assert 25 <= len(rows) <= 40
    assert abs(float(rows[-1]["t"]) - 0.3) <= 0.05
    assert (out / "periods.csv").stat().st_size > 0


# A script that runs welch-sim's main with one step replaced: it sends the process a
# Ctrl-C (or two) from inside that step, i.e. after the simulation has finished.
PATCHED_MAIN = """
import os, signal, sys, time
import welch_sim.{module} as mod

original = mod.{func}

def patched(*args, **kw):
    os.kill(os.getpid(), signal.SIGINT)
    {then}

mod.{func} = patched
from welch_sim.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _run_patched(tmp_path, module, func, then, *args):
    script = tmp_path / "patched_main.py"
    code = PATCHED_MAIN.format(module=module, func=func, then=then)
    script.write_text(textwrap.dedent(code))
    out = tmp_path / "out"
    proc = _popen([sys.executable, str(script), "run", *map(str, args), "--out", str(out)], REPO)
    _, err = proc.communicate(timeout=300)
    return proc.returncode, err.decode(), out


def _assert_interrupted_while_writing(rc, err, out):
    """Exit 130, a clean stderr and a summary that says the outputs were being written."""
    assert rc == 130, err
    _assert_clean_stderr(err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["interrupted_during"] == "outputs"


def test_sigint_while_the_plots_are_drawn_stops_them_and_keeps_all_rows(tmp_path):
    # The plots "take" 60 s after the Ctrl-C; without it stopping them, the script
    # fails (AssertionError: exit 1) or the test times out.
    rc, err, out = _run_patched(
        tmp_path,
        "plots",
        "plot_all",
        'time.sleep(60)\n    raise AssertionError("the plots were not interrupted")',
        "paper_kinematic",
        "--duration",
        "1.0",
        "--quiet",
    )
    _assert_interrupted_while_writing(rc, err, out)
    assert len(_rows(out / "timeseries.csv")) == 100  # the whole run: 1 s of 10 ms ticks


def test_sigints_while_the_files_are_written_wait_for_them(tmp_path):
    # Two Ctrl-C while periods.csv is written: it is finished, the rest follows.
    rc, err, out = _run_patched(
        tmp_path,
        "outputs",
        "write_periods",
        "time.sleep(0.05)\n    os.kill(os.getpid(), signal.SIGINT)\n"
        "    return original(*args, **kw)",
        "paper_kinematic",
        "--duration",
        "1.0",
        "--quiet",
    )
    _assert_interrupted_while_writing(rc, err, out)
    assert len(_rows(out / "timeseries.csv")) == 100
    periods = _rows(out / "periods.csv")
    assert periods and float(periods[-1]["t_start"]) + float(periods[-1]["T_sp"]) >= 0.99
    assert not (out / "trajectory.png").exists()  # the optional plots were skipped


# ---- welch-sim sweep ----------------------------------------------------------------------
def _sweep_file(tmp_path: Path, n_runs: int, duration: float) -> Path:
    """A sweep of ``n_runs`` runs (seeds 0, 1, ...) of the sleepy policy (10 ms a tick)."""
    _policy_scenario(tmp_path)
    path = tmp_path / "sleepy_sweep.toml"
    path.write_text(
        f'base = "sleepy_run.toml"\n[set]\n"run.duration" = {duration}\n'
        f'[grid]\n"run.seed" = {list(range(n_runs))}\n'
    )
    return path


def _group_alive(pgid: int) -> list[int]:
    alive = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            st = _proc_stat(int(d))
            if st is not None and int(st[2]) == pgid and st[0] not in ("Z", "X"):
                alive.append(int(d))
    return alive


@needs_proc
def test_ctrl_c_on_a_sweep_writes_the_finished_runs_and_exits_130(tmp_path):
    """Ctrl-C once a run is done, and again 50 ms later, while the sweep stops."""
    sweep = _sweep_file(tmp_path, n_runs=6, duration=1.0)
    out = tmp_path / "sw"
    proc = _popen(
        _welch_sim("sweep", sweep, "--workers", "1", "--out", out),
        tmp_path,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    first = proc.stdout.readline().decode()  # "[1/6] r0000 ok (...)": one run is done
    assert first.startswith("[1/6] r0000 ok"), first
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole group, workers included
    time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    rows = {r["run_id"]: r for r in _rows(out / "sweep.csv")}
    assert len(rows) == 6
    assert rows["r0000"]["status"] == "ok"
    assert rows["r0005"]["status"] == "interrupted"
    assert all(r["status"] in ("ok", "interrupted") for r in rows.values())
    for run_id, r in rows.items():  # a run listed as ok is complete on disk
        if r["status"] == "ok":
            summary = json.loads((out / run_id / "summary.json").read_text())
            assert summary["interrupted"] is False
    _wait_for(lambda: not _group_alive(proc.pid), 30, "the workers to end")


@needs_proc
def test_sigterm_on_a_sweep_is_a_ctrl_c(tmp_path):
    """SIGTERM to the sweep's process (``kill PID``, a scheduler's stop at its time
    limit) once a run is done: as a Ctrl-C, the finished runs and the table are written,
    nothing half-written is left, no semaphore leaks, and the exit code is 130."""
    sweep = _sweep_file(tmp_path, n_runs=6, duration=1.0)
    out = tmp_path / "sw"
    proc = _popen(
        _welch_sim("sweep", sweep, "--workers", "1", "--out", out),
        tmp_path,
        start_new_session=True,
    )
    first = proc.stdout.readline().decode()
    assert first.startswith("[1/6] r0000 ok"), first
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "leaked" not in err, err
    rows = {r["run_id"]: r for r in _rows(out / "sweep.csv")}
    assert len(rows) == 6 and rows["r0000"]["status"] == "ok"
    assert rows["r0005"]["status"] == "interrupted"
    assert not [p for p in out.rglob(".welch-sim-tmp*")]
    _wait_for(lambda: not _group_alive(proc.pid), 30, "the workers to end")


@needs_proc
def test_sweep_workers_end_when_the_sweep_is_killed(tmp_path):
    # Runs of 50 s at 10 ms of sleep per tick: a worker left running would go on for a
    # minute; it must end within seconds of its parent.
    sweep = _sweep_file(tmp_path, n_runs=2, duration=50.0)
    out = tmp_path / "sw"
    proc = _popen(
        _welch_sim("sweep", sweep, "--workers", "2", "--out", out, "--quiet"),
        tmp_path,
        start_new_session=True,
    )

    # Both workers are in a run once something of each run is on disk (its directory
    # or a temporary one named after it).
    def both_started():
        names = os.listdir(out) if out.is_dir() else []
        return all(any(run_id in n for n in names) for run_id in ("r0000", "r0001"))

    _wait_for(both_started, 240, "both runs to start")
    workers = [
        pid
        for pid in _children(proc.pid)
        if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    ]
    assert len(workers) == 2
    proc.kill()
    proc.wait(timeout=30)
    _wait_for(lambda: not any(_alive(p) for p in workers), 20, "the orphaned workers to end")
