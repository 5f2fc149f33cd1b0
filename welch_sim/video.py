"""Offscreen video of a physics run (``MUJOCO_GL``: ``egl`` by default, or ``osmesa``).

The camera follows the robot's body; the reference path is drawn into the scene as a
thin line just above the support surface. Shadows are off by default (``[video]
shadows``): on a CPU renderer they cost half the frame rate and add little. Frames
are taken every ``1/fps`` seconds of simulated time (one at t = 0, so a run of T
seconds has ``floor(T fps) + 1`` frames) and the file plays back at real-time speed.

Render processes. By default (``[video] workers``, one per CPU) the run only copies,
at each frame time, the part of the state a frame is drawn from (:func:`scene_state`);
worker processes, each with its own GL context, draw the frames from those copies
while the physics runs on, and the run's process encodes them, in order, into one
file. The frames equal those drawn in the run's process (``workers = 0``) pixel for
pixel (tests/welch_sim/test_video.py). The workers are started with ``spawn``: a
script that runs scenarios with video itself needs the usual ``if __name__ ==
"__main__":`` guard; inside a daemonic process (a multiprocessing pool's worker) the
frames are drawn in-process.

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
import re
import sys
from pathlib import Path

import numpy as np

from welch_sim.views import FLOOR_VIEW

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


class RendererError(RuntimeError):
    """No offscreen renderer could be started (the GL library missing or failing)."""


def gl_failure(exc: BaseException) -> str:
    """The reason a renderer did not start, on one line, with the backend in force:
    the underlying error's type and message (PyOpenGL's advice to programmers,
    "Check bool(...) before calling.", dropped)."""
    msg = " ".join(str(exc).split())
    msg = re.sub(r"\s*Check bool\([^)]*\) before calling\.?", "", msg)
    return f"{type(exc).__name__}: {msg} [MUJOCO_GL={gl_backend() or '(unset)'}]"


def gl_advice() -> str:
    """What to try after a failed renderer start, for the backend in force (never the
    setting already in force)."""
    backend = gl_backend()
    if backend == "osmesa":
        return "install OSMesa (libOSMesa), or set MUJOCO_GL=egl for Mesa's EGL"
    if backend == "egl":
        return "install Mesa's EGL (libEGL), or set MUJOCO_GL=osmesa for OSMesa"
    return "set MUJOCO_GL=egl (Mesa's EGL) or MUJOCO_GL=osmesa (OSMesa)"


def _make_renderer(model, width, height):
    import mujoco

    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        raise RendererError(gl_failure(exc)) from exc


def camera_view(plant) -> tuple[float, float, float] | int:
    """``(azimuth [deg], elevation [deg], distance [m])`` of a free camera on the robot:
    on the floor from behind and above, on a wall facing the glass; or, in a scene with
    a camera ``video`` (the generated ``ceiling``, ``incline:DEG`` and ``corner``: image
    down along gravity, or the corner's edge from the side; ``welch_sim/model/
    generated.py``), that camera's id."""
    from welch_sim.model.scene import video_camera_id  # the plant imported MuJoCo already

    cid = video_camera_id(plant.model)
    if cid is not None:
        return cid
    n = plant.support_rot[:, 2]
    if abs(n[2]) > 0.9:  # floor
        return FLOOR_VIEW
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


# What mjv_updateScene reads of mjData for this scene (no tendons, flexes, skins or
# mocap bodies; contacts and forces are not drawn). After mj_step these hold the
# kinematics of the step's start, so they are copied as they are, not recomputed from
# qpos: a frame drawn from the copy equals the frame drawn from the live data.
SCENE_FIELDS = (
    "qpos", "qvel", "act", "ctrl", "time",
    "xpos", "xquat", "xmat", "xipos", "ximat", "subtree_com", "xanchor", "xaxis",
    "geom_xpos", "geom_xmat", "site_xpos", "site_xmat", "cam_xpos", "cam_xmat",
    "light_xpos", "light_xdir", "actuator_length",
)  # fmt: skip


def scene_state(data) -> dict:
    """A copy of the fields of ``data`` a frame is drawn from (:data:`SCENE_FIELDS`)."""
    return {k: np.copy(getattr(data, k)) for k in SCENE_FIELDS}


def load_scene_state(data, state: dict) -> None:
    """Write a :func:`scene_state` copy into ``data`` (same model)."""
    for k, v in state.items():
        if k == "time":
            data.time = float(v)
        else:
            getattr(data, k)[...] = v


class SceneRenderer:
    """The camera, path and flags of the videos on one model, drawing any ``MjData``.

    ``view`` = ``(azimuth, elevation, distance)`` of a free camera looking at the body
    ``base``, or the id of a camera of the model (:func:`camera_view`); ``path_world``
    the polyline drawn (or None).
    """

    def __init__(self, model, width, height, view, base, path_world=None, shadows=False):
        import mujoco

        self.mj = mujoco
        self.base = int(base)
        self.shadows = bool(shadows)
        self.path_world = path_world
        self.renderer = _make_renderer(model, width, height)
        self.cam = mujoco.MjvCamera()
        self.follow = not isinstance(view, (int, np.integer))
        if self.follow:
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            self.cam.azimuth, self.cam.elevation, self.cam.distance = view
        else:
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.cam.fixedcamid = int(view)

    def render(self, data) -> np.ndarray:
        """The frame of ``data`` (the free camera centred on the base), (height, width, 3)
        uint8."""
        if self.follow:
            self.cam.lookat[:] = data.xpos[self.base]
        self.renderer.update_scene(data, self.cam)
        # Shadows halve the frame rate of CPU rendering (llvmpipe); off by default.
        self.renderer.scene.flags[self.mj.mjtRndFlag.mjRND_SHADOW] = int(self.shadows)
        draw_path(self.renderer.scene, self.path_world)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


class FrameRenderer:
    """Frames of a :class:`welch_sim.plant.PhysicsPlant` from a camera that follows its body.

    On the floor the camera looks down at the robot from behind and above; on a wall it
    faces the glass; a scene's camera ``video`` takes their place (:func:`camera_view`).
    ``path_xy`` (plane points) is drawn as a line just above the support.
    ``render()`` returns an RGB frame (height, width, 3) of uint8. Shared by the videos and
    the Gymnasium environments' ``render()``.
    """

    def __init__(self, plant, width=640, height=480, path_xy=None, shadows=False):
        self.plant = plant
        self.scene = SceneRenderer(
            plant.model,
            width,
            height,
            camera_view(plant),
            plant.base,
            path_world=path_in_world(plant, path_xy),
            shadows=shadows,
        )
        self.renderer = self.scene.renderer
        self.mj = self.scene.mj

    def render(self) -> np.ndarray:
        """The frame of the robot now (the camera centred on its base)."""
        return self.scene.render(self.plant.data)

    def close(self) -> None:
        self.scene.close()


# ---- frames rendered in worker processes ------------------------------------------------
_WORKER: dict = {}  # in a worker process: its model, data and renderer


def _worker_start(model, width, height, view, base, path_world, shadows) -> None:
    """Pool initializer: each worker process has its own GL context and MjData.

    Ctrl-C is left to the run's process (it stops the run and closes the video with the
    frames taken so far), so the workers ignore SIGINT.
    """
    import signal

    import mujoco

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["data"] = mujoco.MjData(model)
    try:
        _WORKER["scene"] = SceneRenderer(model, width, height, view, base, path_world, shadows)
    except RendererError as exc:
        # An initializer that raises breaks the pool: the run's process would see only
        # BrokenProcessPool, and each worker would print its traceback. The reason is
        # kept for _worker_ready to return instead.
        _WORKER["error"] = str(exc)


def _worker_ready() -> str | None:
    """None when this worker can draw frames, else why it cannot (:func:`gl_failure`)."""
    return _WORKER.get("error")


def _worker_render(states, first: bool) -> list[np.ndarray]:
    """The frames of a chunk of :func:`scene_state` copies, in order.

    A renderer's very first frame differs from the same frame drawn later by a few
    pixels (by one level: llvmpipe, measured); the video's first frame is the first of
    its renderer, every other frame is not. So a worker whose first chunk is not the
    video's first (``first``) draws one frame to throw away before it.
    """
    data, scene = _WORKER["data"], _WORKER["scene"]
    if not _WORKER.get("warm"):
        if not first:
            load_scene_state(data, states[0])
            scene.render(data)
        _WORKER["warm"] = True
    frames = []
    for state in states:
        load_scene_state(data, state)
        frames.append(np.ascontiguousarray(scene.render(data)))
    return frames


def _daemon() -> bool:
    import multiprocessing

    return bool(multiprocessing.current_process().daemon)


def default_workers() -> int:
    """Render processes of a video: one per CPU this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class VideoRecorder:
    """Write frames of a :class:`welch_sim.plant.PhysicsPlant` to an MP4 file.

    ``workers = 0`` draws each frame in this process when it is taken (the reference).
    ``workers >= 1`` (default: one per CPU) copies the scene's state at each frame time
    (:func:`scene_state`) and draws the frames in that many worker processes, each with
    its own GL context, while the physics runs on: chunks of ``chunk`` frames go to the
    workers as they fill, finished chunks are encoded in order, the rest on
    :meth:`close`. The frames are the same either way (tested); the file is encoded
    once, in this process.
    """

    def __init__(
        self,
        plant,
        path: Path,
        width=640,
        height=480,
        fps=30,
        path_xy=None,
        shadows=False,
        workers=None,
        chunk=16,
    ):
        import imageio_ffmpeg

        self.plant = plant
        self.fps = int(fps)
        self.frames = 0
        self.next_t = 0.0
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers and _daemon():  # a daemonic process may not start processes
            self.workers = 0
        self.chunk = max(1, int(chunk))
        self.view = None
        self._pool = None
        self._pending: list = []  # states of the chunk being filled
        self._futures: list = []  # chunks sent to the workers, oldest first
        self._sent = 0  # chunks sent so far
        self.encoded = 0  # frames from the workers in the file so far
        self.error = None  # why frames are missing (a render process failed)
        if self.workers == 0:
            self.view = FrameRenderer(plant, width, height, path_xy=path_xy, shadows=shadows)
        else:
            self._start_pool(plant, width, height, path_xy, shadows)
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

    def _start_pool(self, plant, width, height, path_xy, shadows) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        args = (
            plant.model,
            width,
            height,
            camera_view(plant),
            plant.base,
            path_in_world(plant, path_xy),
            shadows,
        )
        # spawn: a fresh interpreter per worker (no GL or MuJoCo state inherited)
        self._pool = ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_start,
            initargs=args,
        )
        try:  # a worker that cannot render says so now, as the in-process renderer does
            ready = [self._pool.submit(_worker_ready) for _ in range(self.workers)]
            why = [f.result() for f in ready]
        except BaseException as exc:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
            raise RendererError(f"{gl_failure(exc)} (in a render process)") from exc
        failed = [w for w in why if w is not None]
        if failed:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
            raise RendererError(failed[0])

    def capture(self, t: float) -> None:
        """Take a frame if ``t`` reached the next frame time."""
        while t + 1e-9 >= self.next_t:
            if self.view is not None:
                self.writer.send(np.ascontiguousarray(self.view.render()))
            else:
                self._pending.append(scene_state(self.plant.data))
                if len(self._pending) >= self.chunk:
                    self._send_chunk()
                self._write_done(block=False)
            self.frames += 1
            self.next_t = self.frames / self.fps

    def _send_chunk(self) -> None:
        if self._pending:
            first = self._sent == 0
            self._futures.append(self._pool.submit(_worker_render, self._pending, first))
            self._sent += 1
            self._pending = []

    def _write_done(self, block: bool) -> None:
        """Encode the finished chunks at the front (all of them, waiting, if ``block``)."""
        while self._futures and (block or self._futures[0].done()):
            for img in self._futures.pop(0).result():
                self.writer.send(img)
                self.encoded += 1

    def close(self) -> None:
        """Encode the frames still out and close the file (and the render processes).

        A render process that died, or Ctrl-C while the last frames are drawn (the
        physics may be done long before them), leaves the video with the frames encoded
        so far (``frames`` then counts those; ``error`` says why) instead of raising.
        """
        try:
            if self._pool is not None:
                self._send_chunk()
                try:
                    self._write_done(block=True)
                except (Exception, KeyboardInterrupt) as exc:  # keep the frames written
                    why = "interrupted" if isinstance(exc, KeyboardInterrupt) else str(exc)
                    self.error = (
                        f"{type(exc).__name__}: {why}".splitlines()[0]
                        + f" ({self.encoded} of {self.frames} frames written)"
                    )
                    self.frames = self.encoded
        finally:
            try:
                self.writer.close()
            finally:
                if self.view is not None:
                    self.view.close()
                if self._pool is not None:
                    self._pool.shutdown(cancel_futures=True)
                    self._pool = None
