"""Render ``models/welch/welch.png``: the robot at home on the floor, offscreen.

``python -m welch_sim.model.picture [--scene floor|wall] [--out FILE]``. Needs an
offscreen GL backend (``MUJOCO_GL=egl`` or ``osmesa``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

from welch_sim.model.generate import MODEL_DIR
from welch_sim.model.scene import load_scene, reset_to_home

WIDTH, HEIGHT = 960, 540  # [px]


def render_home(scene: str = "floor", width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """RGB image (height, width, 3) of a scene at its ``home`` keyframe."""
    model = load_scene(scene)
    data = mujoco.MjData(model)
    reset_to_home(model, data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = data.subtree_com[1]
    cam.distance = 1.45
    cam.azimuth = 120.0 if scene == "floor" else 100.0
    cam.elevation = -28.0 if scene == "floor" else -12.0
    with mujoco.Renderer(model, height, width) as renderer:
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m welch_sim.model.picture", description=__doc__)
    parser.add_argument("--scene", choices=("floor", "wall"), default="floor", help="scene")
    parser.add_argument(
        "--out", type=Path, default=MODEL_DIR / "welch.png", help="PNG file to write"
    )
    args = parser.parse_args(argv)
    import matplotlib.image

    matplotlib.image.imsave(args.out, render_home(args.scene))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
