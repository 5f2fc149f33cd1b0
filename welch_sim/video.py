"""Offscreen video of a physics run (``MUJOCO_GL``: ``egl`` by default, or ``osmesa``).

The camera follows the robot's body; the reference path is drawn into the scene as a
thin line just above the support surface. Shadows are off by default (``[video]
shadows``): on a CPU renderer they cost half the frame rate and add little. Frames
are taken every ``1/fps`` seconds of simulated time (one at t = 0, so a run of T
seconds has ``floor(T fps) + 1`` frames) and the file plays back at real-time speed.

GL backend. MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and
every :class:`mujoco.Renderer` then creates its context with the class chosen then
(the documented way to pick the backend). :func:`use_offscreen_gl` sets the default
before that import (``welch-sim``'s ``main`` and the sweep workers call it); nothing
here changes the environment on import. There is no switch to OSMesa inside a process
whose EGL start failed: MuJoCo's EGL module pins PyOpenGL's platform to EGL for the
whole process (``PYOPENGL_PLATFORM``), after which MuJoCo's OSMesa module refuses to
load, so a failed start says to set ``MUJOCO_GL=osmesa`` instead.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

DEFAULT_GL = "egl"  # MuJoCo's headless GPU/Mesa backend (llvmpipe works without a GPU)


def use_offscreen_gl() -> str | None:
    """Make ``MUJOCO_GL`` default to ``egl`` if ``mujoco`` has not been imported yet.

    A value already set (by the user) is kept. Once ``mujoco`` is imported its choice
    is fixed, so the environment is then left alone. Returns ``MUJOCO_GL`` as it is now
    (``None``: unset, MuJoCo chose its own default).
    """
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", DEFAULT_GL)
    return os.environ.get("MUJOCO_GL")


def use_viewer_gl() -> str | None:
    """``MUJOCO_GL=glfw`` for the interactive viewer, if ``mujoco`` is not imported yet.

    The viewer draws through GLFW on the display; an offscreen backend chosen for the
    renderers (``egl``, as ``make`` exports) makes the process crash when the viewer's
    window closes, so ``welch-sim view`` replaces it. Returns ``MUJOCO_GL`` as it is now.
    """
    if "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = "glfw"
    return os.environ.get("MUJOCO_GL")


def gl_backend() -> str:
    """The ``MUJOCO_GL`` value in force (``""``: unset)."""
    return os.environ.get("MUJOCO_GL", "")


def _make_renderer(model, width, height):
    import mujoco

    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        raise RuntimeError(
            f"{type(exc).__name__}: {exc}".splitlines()[0]
            + f" [MUJOCO_GL={gl_backend() or '(unset)'}; MUJOCO_GL=osmesa selects OSMesa]"
        ) from exc


def camera_view(plant) -> tuple[float, float, float]:
    """``(azimuth [deg], elevation [deg], distance [m])`` of a camera on the robot: on
    the floor from behind and above, on a wall facing the glass."""
    n = plant.support_rot[:, 2]
    if abs(n[2]) > 0.9:  # floor
        return -60.0, -35.0, 2.2
    return float(np.degrees(np.arctan2(-n[1], -n[0]))), -12.0, 2.6  # wall: its face


def path_in_world(plant, path_xy):
    """Plane points of a path (N, 2) in world coordinates just above the support."""
    if path_xy is None or len(path_xy) < 2:
        return None
    return plant.plane_point_to_world(np.asarray(path_xy), height=0.004)


def draw_path(scene, points, rgba=(0.9, 0.2, 0.1, 1.0)) -> None:
    """Append the polyline ``points`` (N, 3) [m] to an ``mjvScene`` as line geoms."""
    if points is None:
        return
    import mujoco

    color = np.array(rgba, dtype=np.float32)
    for a, b in zip(points[:-1], points[1:], strict=True):
        if scene.ngeom >= scene.maxgeom:
            break
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9), color
        )
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 3.0, a, b)
        scene.ngeom += 1


class FrameRenderer:
    """Frames of a :class:`welch_sim.plant.PhysicsPlant` from a camera that follows its body.

    On the floor the camera looks down at the robot from behind and above; on a wall it
    faces the glass. ``path_xy`` (plane points) is drawn as a line just above the support.
    ``render()`` returns an RGB frame (height, width, 3) of uint8. Shared by the videos and
    the Gymnasium environments' ``render()``.
    """

    def __init__(self, plant, width=640, height=480, path_xy=None, shadows=False):
        import mujoco

        self.mj = mujoco
        self.plant = plant
        self.shadows = bool(shadows)
        self.renderer = _make_renderer(plant.model, width, height)
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.azimuth, self.cam.elevation, self.cam.distance = camera_view(plant)
        self.path_world = path_in_world(plant, path_xy)

    def _draw_path(self):
        draw_path(self.renderer.scene, self.path_world)

    def render(self) -> np.ndarray:
        """The frame of the robot now (the camera centred on its base)."""
        d = self.plant.data
        self.cam.lookat[:] = d.xpos[self.plant.base]
        self.renderer.update_scene(d, self.cam)
        # Shadows halve the frame rate of CPU rendering (llvmpipe); off by default.
        self.renderer.scene.flags[self.mj.mjtRndFlag.mjRND_SHADOW] = int(self.shadows)
        self._draw_path()
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


class VideoRecorder:
    """Write frames of a :class:`welch_sim.plant.PhysicsPlant` to an MP4 file."""

    def __init__(
        self, plant, path: Path, width=640, height=480, fps=30, path_xy=None, shadows=False
    ):
        import imageio_ffmpeg

        self.plant = plant
        self.fps = int(fps)
        self.view = FrameRenderer(plant, width, height, path_xy=path_xy, shadows=shadows)
        self.frames = 0
        self.next_t = 0.0
        self.writer = imageio_ffmpeg.write_frames(
            str(path),
            (width, height),
            fps=self.fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=6,
            macro_block_size=8,
            output_params=["-loglevel", "error"],
        )
        self.writer.send(None)

    def capture(self, t: float) -> None:
        """Render a frame if ``t`` reached the next frame time."""
        while t + 1e-9 >= self.next_t:
            img = self.view.render()
            self.writer.send(np.ascontiguousarray(img))
            self.frames += 1
            self.next_t = self.frames / self.fps

    def close(self) -> None:
        try:
            self.writer.close()
        finally:
            self.view.close()
