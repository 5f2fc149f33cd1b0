"""Benchmark of offscreen rendering: frames per second at 640x480 and 1280x720.

The scene, camera and flags are those of a run's video: a
:class:`welch_sim.video.VideoRecorder` on the floor scene of a
:class:`welch_sim.plant.PhysicsPlant` (shadows off, the reference path drawn as
lines), the robot walking a few control periods between frames so the scene changes.
Two rates per size: ``render_fps`` (``update_scene`` + path + ``render``, the pixels
read back into numpy) and ``capture_fps`` (the recorder's ``capture``: the same plus
H.264 encoding into the MP4). The physics steps between frames are not timed.
Beside the wall times, the CPU time of a frame: ``render_cpu_ms_per_frame`` (this
process's CPU time over ``render``, llvmpipe's rasteriser threads included) and
``encode_cpu_ms_per_frame`` (the encoder process's CPU time over the captured frames).

The backend (``MUJOCO_GL``: egl by default, or osmesa) and the GL
renderer string (``glGetString(GL_RENDERER)`` through PyOpenGL with the renderer's
context current) are recorded.

Then the run's video as ``welch-sim run`` makes it: the ``paper`` scenario for
``RUN_SECONDS`` of simulated time, written whole by :func:`welch_sim.app.run_scenario`
(no plots), without video, with the frames drawn in the run's process
(``[video] workers = 0``) and in worker processes (the default, one per CPU); wall
time of each and the ratio to the run without video. ``make run`` is the same run over
50 s. Its floor on this machine (``make_run_floor``): the CPU time its frames need
(1501 frames at 30 fps, each the 640x480 render and encode CPU time above) plus the
CPU time of the run without video (the timed run's, scaled to 50 s), over the CPUs; no
schedule of render processes can finish the video sooner. Results go to
``benchmarks/results/render.json``.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

from _args import parse_no_options  # noqa: E402

from controllers.geometry import RobotGeometry  # noqa: E402
from controllers.params import load_params  # noqa: E402
from welch_sim.plant import PhysicsPlant  # noqa: E402
from welch_sim.video import VideoRecorder, gl_backend  # noqa: E402

SIZES = [(640, 480), (1280, 720)]  # [px]
FRAMES = 150  # timed frames per size and rate
WARMUP = 10
TARGET_FPS_640 = 30.0
RUN_SECONDS = 20.0  # [s] simulated time of the timed runs with video
MAKE_RUN_SECONDS = 50.0  # [s] simulated time of `make run` (the paper scenario)
MAKE_RUN_FPS = 30
TARGET_MAKE_RUN_S = 20.0  # issue target for `make run` on the 2-core machine
RESULT = ROOT / "benchmarks" / "results" / "render.json"


def children_cpu_s() -> float:
    """CPU time [s] of this process's finished child processes (the encoder's)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def gl_strings(recorder) -> dict:
    """GL vendor/renderer/version of the recorder's context (None without PyOpenGL)."""
    try:
        from OpenGL import GL
    except Exception as exc:  # noqa: BLE001 - PyOpenGL missing or without this platform
        return {"error": f"PyOpenGL not usable: {exc}"}
    ctx = getattr(recorder.view.renderer, "_gl_context", None)
    if ctx is not None:
        ctx.make_current()

    def get(name):
        v = GL.glGetString(name)
        return v.decode() if isinstance(v, bytes) else v

    return {
        "vendor": get(GL.GL_VENDOR),
        "renderer": get(GL.GL_RENDERER),
        "version": get(GL.GL_VERSION),
    }


def bench_size(plant, width, height, path_xy):
    enc_cpu0 = children_cpu_s()
    with tempfile.TemporaryDirectory() as tmp:
        rec = VideoRecorder(
            plant, Path(tmp) / "video.mp4", width, height, 30, path_xy, shadows=False, workers=0
        )
        try:
            gl = gl_strings(rec)
            mj, d = rec.view.mj, plant.data
            render_once = rec.view.render

            def move():
                d.ctrl[plant.act_q.ravel()] = 0.1 * np.sin(d.time * 4.0)
                mj.mj_step(plant.model, d, nstep=5)

            for _ in range(WARMUP):
                move()
                render_once()
            t_render = cpu_render = 0.0
            for _ in range(FRAMES):
                move()
                t0, c0 = time.perf_counter(), time.process_time()
                img = render_once()
                t_render += time.perf_counter() - t0
                cpu_render += time.process_time() - c0
            assert img.shape == (height, width, 3)
            t_capture = 0.0
            for _ in range(FRAMES):
                move()
                t0 = time.perf_counter()
                rec.capture(rec.next_t)  # exactly one frame
                t_capture += time.perf_counter() - t0
        finally:
            rec.close()  # waits for the encoder process: its CPU time is counted now
    encode_cpu = children_cpu_s() - enc_cpu0
    return {
        "width": width,
        "height": height,
        "frames": FRAMES,
        "render_fps": FRAMES / t_render,
        "render_ms_per_frame": 1e3 * t_render / FRAMES,
        "capture_fps": FRAMES / t_capture,
        "capture_ms_per_frame": 1e3 * t_capture / FRAMES,
        "render_cpu_ms_per_frame": 1e3 * cpu_render / FRAMES,
        "encode_cpu_ms_per_frame": 1e3 * encode_cpu / FRAMES,
        "scene_geoms_last_frame": int(rec.view.renderer.scene.ngeom),
    }, gl


def bench_runs() -> dict:
    """Wall time of the paper run without video, with in-process and with worker frames."""
    from welch_sim.app import run_scenario
    from welch_sim.scenario import load_scenario, with_overrides
    from welch_sim.video import default_workers

    base = with_overrides(load_scenario("paper"), run={"duration": RUN_SECONDS})
    cases = {
        "no_video": with_overrides(base, run={"video": False}),
        "video_in_process": with_overrides(base, run={"video": True}, video={"workers": 0}),
        "video_workers": with_overrides(base, run={"video": True}),
    }
    out = {"simulated_s": RUN_SECONDS, "workers": default_workers()}
    with tempfile.TemporaryDirectory() as tmp:
        for name, s in cases.items():
            t0, c0 = time.perf_counter(), time.process_time()
            run_scenario(s, Path(tmp) / name, plots=False, quiet=True)
            out[f"{name}_wall_s"] = time.perf_counter() - t0
            if name == "no_video":
                out["no_video_cpu_s"] = time.process_time() - c0
    for name in ("video_in_process", "video_workers"):
        out[f"{name}_over_no_video"] = out[f"{name}_wall_s"] / out["no_video_wall_s"]
    return out


def make_run_floor(sizes, runs, cpus) -> dict:
    """The least wall time `make run` can take here: its CPU time over the CPUs."""
    r640 = next(r for r in sizes if (r["width"], r["height"]) == (640, 480))
    frames = math.floor(MAKE_RUN_SECONDS * MAKE_RUN_FPS) + 1
    frame_cpu = 1e-3 * (r640["render_cpu_ms_per_frame"] + r640["encode_cpu_ms_per_frame"])
    physics_cpu = runs["no_video_cpu_s"] * MAKE_RUN_SECONDS / runs["simulated_s"]
    floor_s = (frames * frame_cpu + physics_cpu) / cpus
    return {
        "frames": frames,
        "frames_cpu_s": frames * frame_cpu,
        "run_without_video_cpu_s": physics_cpu,
        "cpus": cpus,
        "floor_wall_s": floor_s,
        "target_s": TARGET_MAKE_RUN_S,
        "target_reachable": floor_s <= TARGET_MAKE_RUN_S,
    }


def main(argv: list[str] | None = None) -> int:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    t_start = time.perf_counter()
    geom = RobotGeometry.from_params()
    plant = PhysicsPlant(geom, 0.01, "floor", 0.002, params=load_params())
    plant.reset(np.array([0.0, -1.0, 0.0]), settle=0.1)
    t = np.linspace(0.0, 50.0, 600)  # a path of the video's size (600 points)
    path_xy = np.stack([0.15 * t, 1.5 * np.cos(np.pi * t / 15.0)], axis=1)
    sizes, gl = [], None
    for w, h in SIZES:
        r, gl_s = bench_size(plant, w, h, path_xy)
        sizes.append(r)
        gl = gl or gl_s
    fps640 = next(r["render_fps"] for r in sizes if (r["width"], r["height"]) == (640, 480))
    out = {
        "backend": gl_backend(),
        "gl": gl,
        "shadows": False,
        "sizes": sizes,
        "target_render_fps_640x480": TARGET_FPS_640,
        "target_met": fps640 >= TARGET_FPS_640,
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_at_start": os.getloadavg()[0]},
        "wall_s": 0.0,
    }
    out["runs"] = bench_runs()
    out["make_run_floor"] = make_run_floor(sizes, out["runs"], out["machine"]["cpus"])
    out["wall_s"] = time.perf_counter() - t_start
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")
    print(f"backend {out['backend']}, GL renderer: {gl.get('renderer', gl.get('error'))}")
    print(
        f"{'size':>10} {'render fps':>11} {'ms/frame':>9} {'capture fps':>12} {'ms/frame':>9}"
        f" {'render CPU ms':>14} {'encode CPU ms':>14}"
    )
    for r in sizes:
        print(
            f"{r['width']:>5}x{r['height']:<4} {r['render_fps']:11.1f} "
            f"{r['render_ms_per_frame']:9.2f} {r['capture_fps']:12.1f} "
            f"{r['capture_ms_per_frame']:9.2f} {r['render_cpu_ms_per_frame']:14.1f} "
            f"{r['encode_cpu_ms_per_frame']:14.1f}"
        )
    print(f"target >= {TARGET_FPS_640:.0f} fps at 640x480: {out['target_met']}")
    runs = out["runs"]
    print(
        f"paper, {runs['simulated_s']:.0f} s: no video {runs['no_video_wall_s']:.1f} s, "
        f"in-process frames {runs['video_in_process_wall_s']:.1f} s "
        f"({runs['video_in_process_over_no_video']:.2f}x), {runs['workers']} render "
        f"processes {runs['video_workers_wall_s']:.1f} s "
        f"({runs['video_workers_over_no_video']:.2f}x)"
    )
    fl = out["make_run_floor"]
    print(
        f"make run ({fl['frames']} frames): frames {fl['frames_cpu_s']:.1f} CPU s + run "
        f"{fl['run_without_video_cpu_s']:.1f} CPU s over {fl['cpus']} CPUs: at least "
        f"{fl['floor_wall_s']:.1f} s (target {fl['target_s']:.0f} s)"
    )
    print(f"-> {RESULT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
