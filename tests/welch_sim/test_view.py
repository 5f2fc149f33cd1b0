"""``welch-sim view`` on a real display: the camera looks at the robot, the run ends
cleanly with the summary line. Needs a display: ``DISPLAY``, or Xvfb to start one;
skipped with the reason otherwise."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Runs the CLI with MuJoCo's viewer wrapped, so the test reads the viewer's own camera
# and the simulated base position at every frame the run hands to the viewer.
SCRIPT = r"""
import json, math, sys
import numpy as np
import mujoco.viewer
from welch_sim import model as welch_model
from welch_sim.cli import main

seen = {"frames": []}
real = mujoco.viewer.launch_passive

class Recorded:
    def __init__(self, handle, m, d):
        self._h, self._m, self._d = handle, m, d
        self._base = welch_model.base_body_id(m)
        seen["normal"] = welch_model.support_frame(m)[1][:, 2].tolist()
    def sync(self, *a, **k):
        self._h.sync(*a, **k)
        cam = self._h.cam
        seen["frames"].append({
            "type": int(cam.type), "lookat": list(map(float, cam.lookat)),
            "base": list(map(float, self._d.xpos[self._base])),
            "azimuth": float(cam.azimuth), "elevation": float(cam.elevation),
        })
    def __getattr__(self, name):
        return getattr(self._h, name)

def launch(m, d, **kw):
    return Recorded(real(m, d, **kw), m, d)

mujoco.viewer.launch_passive = launch
code = main(["view", sys.argv[1], "--duration", "1.5", "--speed", "0"])
seen["code"] = code
print("RESULT " + json.dumps(seen))
"""


@pytest.fixture(scope="module")
def display():
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no display: DISPLAY is unset and Xvfb is not installed")
    r, w = os.pipe()
    proc = subprocess.Popen(
        [xvfb, "-displayfd", str(w), "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
        pass_fds=(w,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(w)
    with os.fdopen(r) as fh:
        number = fh.readline().strip()
    if not number:
        proc.kill()
        pytest.skip("Xvfb did not start")
    yield f":{number}"
    proc.terminate()
    proc.wait(timeout=10)


@pytest.mark.parametrize("scenario", ["paper", "wall_climb"])
def test_view_follows_the_robot_and_ends_with_the_summary(display, scenario):
    env = dict(os.environ, DISPLAY=display)
    env.pop("MUJOCO_GL", None)  # the viewer picks its own (GLFW)
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, scenario],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    seen = json.loads(next(x for x in lines if x.startswith("RESULT "))[7:])
    assert seen["code"] == 0
    assert any(
        x.startswith(f"{scenario}: physics") and "joint-limit violations: 0" in x for x in lines
    ), proc.stdout
    frames = seen["frames"]
    assert len(frames) >= 150  # one per tick of the 1.5 s run
    for f in frames[5:]:  # the camera follows the base from the start
        gap = sum((a - b) ** 2 for a, b in zip(f["lookat"], f["base"], strict=True)) ** 0.5
        assert gap < 0.5, f
    if scenario == "wall_climb":  # the camera faces the glass (looks against its normal)
        import math

        f = frames[-1]
        az, el = math.radians(f["azimuth"]), math.radians(f["elevation"])
        forward = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        facing = sum(a * b for a, b in zip(forward, seen["normal"], strict=True))
        assert facing < -0.9, (forward, seen["normal"])
