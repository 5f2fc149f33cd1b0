"""Render ``models/welch/welch.png``: the robot at home on the floor, offscreen.

``python -m welch_sim.model.picture [--scene SCENE] [--out FILE]`` with SCENE any form
``--scene`` takes (``floor``, ``wall``, ``ceiling``, ``incline:DEG``, ``corner``,
``corner:DIST``). The generated scenes are drawn from their camera ``video`` (image
down along gravity; the corner's edge from the side). Needs an offscreen GL backend
(``MUJOCO_GL=egl`` or ``osmesa``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

from welch_sim.inclination import scene_inclination
from welch_sim.model.generate import MODEL_DIR
from welch_sim.model.scene import load_scene, reset_to_home, video_camera_id

WIDTH, HEIGHT = 960, 540  # [px]
PROG = "python -m welch_sim.model.picture"


def render_home(scene: str = "floor", width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """RGB image (height, width, 3) of a scene at its ``home`` keyframe."""
    model = load_scene(scene)
    data = mujoco.MjData(model)
    reset_to_home(model, data)
    cam = mujoco.MjvCamera()
    cid = video_camera_id(model)
    if cid is not None:
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = cid
    else:
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = data.subtree_com[1]
        cam.distance = 1.45
        cam.azimuth = 120.0 if scene == "floor" else 100.0
        cam.elevation = -28.0 if scene == "floor" else -12.0
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2: bad ``--scene``, one line on stderr)."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__)
    parser.add_argument("--scene", default="floor", help="scene (any form --scene takes)")
    parser.add_argument(
        "--out", type=Path, default=MODEL_DIR / "welch.png", help="PNG file to write"
    )
    args = parser.parse_args(argv)
    try:
        scene_inclination(args.scene)
    except ValueError as exc:
        print(f"{PROG}: --scene: {exc}", file=sys.stderr)
        return 2
    import matplotlib.image

    matplotlib.image.imsave(args.out, render_home(args.scene))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
