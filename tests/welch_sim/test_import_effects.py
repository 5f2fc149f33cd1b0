"""Importing the package changes no process-wide matplotlib state."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MODULES = (
    "welch_sim",
    "welch_sim.plots",
    "welch_sim.plots_planning",
    "welch_sim.video",
    "welch_sim.sweep",
    "welch_sim.cli",
)


def _run(code: str, **env_set) -> dict:
    """Run ``code`` in a fresh interpreter without MUJOCO_GL / MPLBACKEND; its last
    stdout line is JSON."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("MUJOCO_GL", "MPLBACKEND", "PYOPENGL_PLATFORM")
    }
    env.update(env_set)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_importing_keeps_the_matplotlib_backend():
    code = f"""
import json, os, sys
import matplotlib
matplotlib.use("svg")  # a backend the importer chose; no module may replace it
before = matplotlib.get_backend()
for name in {MODULES!r}:
    __import__(name)
print(json.dumps({{"gl": os.environ.get("MUJOCO_GL"), "before": before,
                  "after": matplotlib.get_backend(), "mujoco": "mujoco" in sys.modules}}))
"""
    out = _run(code)
    assert out["before"] == "svg" and out["after"] == "svg"


def test_importing_selects_no_matplotlib_backend_when_none_was_chosen():
    code = f"""
import json
import matplotlib
try:
    before = matplotlib.get_backend(auto_select=False)
except TypeError:  # matplotlib < 3.10: no way to ask without choosing one
    before = "unsupported"
for name in {MODULES!r}:
    __import__(name)
after = before if before == "unsupported" else matplotlib.get_backend(auto_select=False)
print(json.dumps({{"before": before, "after": after}}))
"""
    out = _run(code)
    if out["before"] == "unsupported":
        pytest.skip("matplotlib < 3.10 cannot report an unselected backend")
    assert out["before"] is None and out["after"] is None
