"""The CLI as a shell uses it: stdout piped into a reader that stops early."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("args", [["list"], ["info", "--gait", "wave"]])
def test_a_reader_that_closes_stdout_early_gets_no_traceback(args):
    # The reader end is closed before the program writes a byte (its imports take far
    # longer than this), so its first write to stdout meets a closed pipe, as under
    # ``| head -2`` once head has its lines.
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-m", "welch_sim.cli", *args],
        cwd=REPO,
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
    )
    os.close(write_end)
    os.close(read_end)
    _, err = proc.communicate(timeout=120)
    assert err == "", err
    assert proc.returncode == 128 + signal.SIGPIPE  # what a shell reports for SIGPIPE
