"""``welch-sim run``, ``list`` and ``view``: running scenarios and writing their outputs."""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import threading
import time
from pathlib import Path

from controllers.gait_pattern import NAMED_GAITS
from welch_sim.exceptions import ScenarioError, WelchSimError
from welch_sim.scenario import (
    Scenario,
    load_scenario,
    shipped_scenarios,
    with_overrides,
)

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_UNSAFE = 3  # the run finished but the robot fell, detached or violated a limit
EXIT_INTERRUPTED = 130

#: why a kinematic run asked for a video has none (stderr and ``video_error``)
KINEMATIC_NO_VIDEO = (
    "no video in kinematic mode (video.mp4 is drawn from the physics model; "
    "--mode physics for one, --no-video to not ask)"
)


def decimal(text: str) -> float:
    """A command-line number: a plain decimal (``float`` alone would read ``1_0`` as 10)."""
    import argparse

    from controllers.references import is_decimal

    if not is_decimal(text.strip()):
        raise argparse.ArgumentTypeError(f"not a decimal number: {text!r}")
    return float(text)


def add_run_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario headless and write CSV, summary, plots and video",
        description="Run a scenario (a TOML file or the name of a shipped one) and write "
        "timeseries.csv, periods.csv, summary.json, PNG plots and (physics mode) video.mp4 "
        "into --out. Flags override the file. Exit codes: 0 success, 2 bad input (also a "
        "policy that cannot be loaded or fails on its first call), 3 the robot fell, "
        "detached from the wall or violated a joint limit, the MPC fell back on more than "
        "run.max_fallback_share of the ticks, or the policy failed later, 130 interrupted, "
        "141 stdout's reader closed it early.",
    )
    p.add_argument("scenario", help="scenario TOML file or shipped scenario name (see 'list')")
    p.add_argument(
        "--out",
        type=Path,
        help="output directory (default runs/<scenario>/): new, empty or a previous run's "
        "(a symlink to a directory is followed); checked before the run",
    )
    p.add_argument("--mode", choices=["kinematic", "physics"], help="plant: Eq. 3 or MuJoCo")
    p.add_argument(
        "--duration",
        type=decimal,
        help="simulated time [s] (default: the file's run.duration, else the reference's "
        "length; with --reference-csv at most the CSV's length)",
    )
    p.add_argument(
        "--reference-csv",
        type=Path,
        help="reference trajectory file t,x,y[,theta], replacing the file's [reference]; "
        "without --duration the run lasts the file's run.duration or the CSV's length, "
        "whichever is shorter",
    )
    p.add_argument(
        "--initial-pose",
        type=decimal,
        nargs=3,
        metavar=("X", "Y", "THETA"),
        help="start pose in the support plane [m m rad]",
    )
    p.add_argument(
        "--no-limb-constraints",
        action="store_true",
        help="drop the stretch/yaw constraints of Eq. 8-11 from the MPC",
    )
    p.add_argument(
        "--reference-stride",
        choices=["common", "replanned"],
        help="reference stride of each period: common (Eq. 19) or replanned (Eq. 20)",
    )
    p.add_argument(
        "--scene",
        metavar="SCENE",
        help="physics scene: floor, wall, ceiling, incline:DEG (DEG in [0, 180]; "
        "0 = floor, 90 = wall, 180 = ceiling), corner or corner:DIST (the floor and a "
        "glass wall DIST m ahead, DIST in [0.5, 100], default 1), corner_wall or "
        "corner_wall:DIST (the same, the robot starting on the wall), ledge or "
        "ledge:DIST (an outside edge DIST m ahead, a glass face below it, DIST in "
        "[0.5, 100], default 0.5)",
    )
    p.add_argument(
        "--gait",
        choices=NAMED_GAITS,
        help="gait pattern (replaces the file's [gait] type, duty and offsets): tripod "
        "(duty 1/2), ripple (2/3, opposite pairs), wave (5/6, one leg at a time)",
    )
    p.add_argument("--seed", type=int, help="random seed (noise, disturbances)")
    p.add_argument(
        "--policy",
        metavar="MODULE:FACTORY",
        help="run a user's controller instead of the paper's MPC: FACTORY() in MODULE (a "
        "file MODULE.py beside the scenario, a path to a .py file, or a module on sys.path)",
    )
    p.add_argument(
        "--level",
        choices=["stride", "joint"],
        help="what --policy returns: a stride (S_l, Psi, S_z) for the testbed's gait "
        "(default) or the joint targets and suction (an Action)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--video",
        dest="video",
        action="store_true",
        default=None,
        help="write video.mp4 (physics mode; a kinematic run says on stderr that it has none)",
    )
    g.add_argument("--no-video", dest="video", action="store_false", help="no video")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an --out that holds other files beside a previous run's outputs: "
        "the run's files are replaced, the others kept (a directory of other files is "
        "refused even so)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary lines")
    p.set_defaults(func=cmd_run)


def add_list_parser(sub, list_sweeps) -> None:
    """Register ``welch-sim list``; ``list_sweeps()`` prints the shipped sweeps (the
    sweep module's :func:`welch_sim.sweep.list_sweeps`, passed in: it imports this one)."""
    p = sub.add_parser("list", help="list the shipped scenarios (or sweeps)")
    p.add_argument(
        "--sweeps", action="store_true", help="list the shipped sweeps (welch-sim sweep NAME)"
    )
    p.set_defaults(func=cmd_list, list_sweeps=list_sweeps)


VIEW_KEYS = """keys (besides MuJoCo's own):
  Space        pause / resume the simulation
  - / =        half / double the speed (simulated seconds per wall second)
  [ / ]        previous / next camera (the tracking camera follows the robot's base)
  Esc          free camera; double-click a body, then Ctrl + double-click to track it
  Tab          show / hide the left panel; Shift + Tab the right one
  close the window to stop: the run's checks and summary line are printed as for 'run'
"""


def add_view_parser(sub) -> None:
    import argparse

    p = sub.add_parser(
        "view",
        help="run a scenario in MuJoCo's interactive viewer",
        description="Run a scenario (physics) in MuJoCo's interactive viewer, with the "
        "camera following the robot and the reference path drawn on the support. Needs a "
        "display (DISPLAY or WAYLAND_DISPLAY). Exit codes as for 'run' (no files written).",
        epilog=VIEW_KEYS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", help="scenario TOML file or shipped scenario name")
    p.add_argument(
        "--duration",
        type=decimal,
        help="simulated time [s] (default: the file's run.duration, else the reference's length)",
    )
    p.add_argument(
        "--speed",
        type=decimal,
        default=1.0,
        help="simulated seconds per wall second (1 = real time; 0 = as fast as possible)",
    )
    p.add_argument("--policy", metavar="MODULE:FACTORY", help="a user's controller, as for run")
    p.add_argument("--level", choices=["stride", "joint"], help="what --policy returns")
    p.set_defaults(func=cmd_view)


#: the scenario key each flag sets (an error about its value names the flag)
FLAG_KEYS = {
    "mode": "run.mode",
    "scene": "run.scene",
    "duration": "run.duration",
    "seed": "run.seed",
    "video": "run.video",
    "no_limb_constraints": "controller.limb_constraints",
    "reference_stride": "controller.reference_stride",
    "policy": "controller.policy",
    "level": "controller.level",
    "initial_pose": "initial.pose",
    "gait": "gait.type",
    "reference_csv": "reference",
}


def _flag_name(dest: str, value) -> str:
    if dest == "video":
        return "--video" if value else "--no-video"
    return "--" + dest.replace("_", "-")


def apply_flags(s: Scenario, args) -> Scenario:
    """Scenario with the command-line overrides applied (validated like the file).

    Every flag is optional on ``args`` (``view`` has a subset of ``run``'s). An error
    about a value a flag set names the flag (``--scene: ...``), not the file; the
    scenario records which keys the flags set (:attr:`Scenario.flags`), so that the
    checks of :func:`welch_sim.runner.prepare` do too.

    ``--reference-csv`` replaces the file's ``[reference]``; without ``--duration`` the
    run keeps the file's ``run.duration`` where the CSV lasts that long, and lasts the
    CSV's length where it does not (``welch_sim.runner.prepare``).
    """
    flag = args.__dict__.get
    # The flags given, in FLAG_KEYS's order (a store_true flag left off is False, an
    # empty string is no value; --no-video is a False given)
    given = {
        dest: flag(dest)
        for dest in FLAG_KEYS
        if flag(dest) is not None
        and flag(dest) != ""
        and (flag(dest) is not False or dest == "video")
    }
    if not given:
        return s
    changes: dict[str, dict] = {}
    for dest, value in given.items():
        if dest == "duration" and not (math.isfinite(value) and value > 0):
            raise WelchSimError(f"--duration: must be > 0, got {value}")
        if dest == "initial_pose":
            if not all(math.isfinite(v) for v in value):
                raise WelchSimError(f"--initial-pose: must be 3 finite numbers, got {value}")
            value = tuple(value)
        if dest == "gait":  # the named pattern replaces the file's duty and offsets
            changes["gait"] = {"type": value, "duty": None, "offsets": None}
        elif dest == "reference_csv":
            changes["reference"] = {"type": "csv", "path": str(Path(value).resolve())}
        else:
            table, _, key = FLAG_KEYS[dest].partition(".")
            changes.setdefault(table, {})[key] = False if dest == "no_limb_constraints" else value
    flags = {FLAG_KEYS[dest]: _flag_name(dest, value) for dest, value in given.items()}
    try:
        out = with_overrides(s, source=f"{s.source} with command-line flags", **changes)
    except ScenarioError as exc:
        if exc.key not in flags:
            raise
        raise ScenarioError(f"{flags[exc.key]}: {exc.rule}", exc.key, exc.rule) from None
    return dataclasses.replace(out, flags={**s.flags, **flags})


class Progress:
    """A tqdm bar of simulated time with the real-time factor, only on a terminal."""

    def __init__(self, total: float, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=round(total, 2),
                unit="sim s",
                file=sys.stderr,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}] {postfix}",
            )
        self.last = 0.0

    def __call__(self, t_sim: float, wall: float) -> None:
        if self.bar is None or t_sim - self.last < 0.25:
            return
        self.bar.update(t_sim - self.last)
        self.last = t_sim
        if wall > 0:
            self.bar.set_postfix_str(f"{t_sim / wall:.1f}x real time")

    def close(self):
        if self.bar is not None:
            self.bar.close()


def run_scenario(
    s: Scenario, out: Path, *, plots=True, force=False, quiet=True, controller=None
) -> tuple[dict, Path]:
    """Run ``s`` and write all outputs into ``out``. Returns (summary, out).

    ``out`` is checked before the run (:func:`welch_sim.outputs.check_output_dir`).
    Ctrl-C (:mod:`welch_sim.interrupts`): during the start-up it stops with nothing
    written (KeyboardInterrupt propagates); during the control loop the run stops at the
    end of the tick; during the plots these stop (none is kept). In the last two cases,
    and for any Ctrl-C while the files are written, the rows so far, ``periods.csv``
    and a summary marked ``interrupted`` are written and moved into place, and the
    summary says when (``interrupted_during``: ``"simulation"`` or ``"outputs"``).
    """
    from welch_sim import outputs
    from welch_sim.interrupts import DEFER, NOTE, POLL, RAISE, Guard
    from welch_sim.metrics import summarize
    from welch_sim.runner import prepare, run_loop

    out = Path(out)
    with Guard(RAISE) as guard:  # start-up: Ctrl-C stops here, nothing is written
        prepared = prepare(s)  # bad input is reported before anything is written
        od = outputs.open_output_dir(out, force=force)
        tmp = od.tmp
        try:
            video = {}

            if s.run.video and s.run.mode != "physics":
                # The kinematic model has no bodies to draw: the run goes on, and says so.
                video["error"] = KINEMATIC_NO_VIDEO
                print(f"welch-sim: {s.name}: {KINEMATIC_NO_VIDEO}", file=sys.stderr)

            def on_start(plant, reference, seg):
                if s.run.video and s.run.mode == "physics":
                    start_video(plant, reference, video, tmp / "video.mp4", s)
                guard.set(POLL)  # the loop: Ctrl-C ends the run at the end of a tick

            def on_tick(plant, t):
                guard.check()
                if "rec" in video:
                    video["rec"].capture(t)

            progress = Progress(prepared.task.duration, enabled=not quiet and sys.stderr.isatty())
            try:
                result = run_loop(
                    s,
                    progress=progress,
                    controller=controller,
                    on_start=on_start,
                    on_tick=on_tick,
                    prepared=prepared,
                )
            finally:
                guard.set(DEFER, NOTE)  # from here on, the files are written whatever comes
                progress.close()
                if "rec" in video:
                    video["rec"].close()
            summary = summarize(result)
            if "rec" in video:
                summary["video_frames"] = video["rec"].frames
                summary["video_fps"] = video["rec"].fps
                if getattr(video["rec"], "error", None):  # a render process failed mid-run
                    video["error"] = video["rec"].error
            if "error" in video:
                summary["video_error"] = video["error"]
            if summary.get("interrupted"):
                summary["interrupted_during"] = "simulation"
            outputs.write_timeseries(result, tmp / "timeseries.csv")
            outputs.write_periods(result, tmp / "periods.csv")
            from welch_sim.loads import write_loads

            write_loads(result, tmp / "loads.csv")
            outputs.write_summary(summary, tmp / "summary.json")
            if plots and not guard.requested:
                from welch_sim.plots import plot_all

                try:
                    with guard.phase(RAISE):  # optional outputs: Ctrl-C stops them
                        plot_all(result, tmp)
                except (KeyboardInterrupt, Exception):
                    # (an interrupted import of a C extension, say, raises ImportError)
                    if not guard.requested:
                        raise
                    for name in outputs.PLOT_FILES:  # the one being drawn may be cut short
                        (tmp / name).unlink(missing_ok=True)
            if guard.requested and not summary.get("interrupted"):
                summary["interrupted"] = True
                summary["interrupted_during"] = "outputs"
                outputs.write_summary(summary, tmp / "summary.json")
        except BaseException:
            outputs.discard_output_dir(od)
            raise
        outputs.commit_output_dir(od)
    return summary, out


def start_video(plant, reference, video: dict, path: Path, s: Scenario) -> None:
    """Open the run's video recorder into ``video["rec"]``; without working GL, say so
    on stderr, put the reason in ``video["error"]`` and run on without video."""
    import numpy as np

    from welch_sim.video import RendererError, VideoRecorder, gl_advice, gl_failure

    ts = np.linspace(reference.t_start, reference.t_end, 600)
    path_xy = reference.sample(ts)[0][:, :2]
    try:
        video["rec"] = VideoRecorder(
            plant,
            path,
            s.video.width,
            s.video.height,
            s.video.fps,
            path_xy=path_xy,
            shadows=s.video.shadows,
            workers=s.video.workers,
        )
        video["rec"].capture(0.0)
    except Exception as exc:  # noqa: BLE001 - no GL: run on, say so, no video
        video.pop("rec", None)
        video["error"] = str(exc) if isinstance(exc, RendererError) else gl_failure(exc)
        print(
            f"welch-sim: no video: the offscreen renderer did not start ({video['error']}); "
            f"{gl_advice()}, or pass --no-video",
            file=sys.stderr,
        )


def unsafe_reasons(summary: dict) -> list[str]:
    """Why a finished run is not a safe one (empty if it is)."""
    why = []
    if summary.get("fell"):
        why.append(
            {"floor": "the robot fell", "wall": "the robot fell off the wall"}.get(
                summary.get("scene"), "the robot fell off the surface"
            )
        )
    if summary.get("joint_limit_violations", 0) > 0:
        why.append(
            f"{summary['joint_limit_violations']} joint-limit violations "
            f"(max excess {summary['max_joint_limit_excess_rad']:.4f} rad)"
        )
    if summary.get("mode") == "physics" and summary.get("cup_detachments", 0) > 0:
        first = summary.get("first_cup_detachment")
        where = f" (first: leg {first['leg']} at {first['t']:.2f} s)" if first else ""
        why.append(f"{summary['cup_detachments']} cup detachments during stance{where}")
    if summary.get("servo_model") == "speed_limited" and summary.get(
        "joint_speed_over_limit_steps"
    ):
        why.append(
            f"{summary['joint_speed_over_limit_steps']} joint-steps faster than the servos' "
            f"no-load speed (max ratio {summary['max_joint_speed_ratio']:.2f})"
        )
    if summary.get("mpc_fallbacks_excessive"):
        why.append(
            f"the MPC fell back on {summary['mpc_fallback_share']:.0%} of the ticks "
            f"(allowed <= {summary['max_fallback_share']:.0%}, run.max_fallback_share)"
        )
    if summary.get("self_collisions"):
        why.append(f"{summary['self_collisions']} physics steps with leg-leg or leg-body contact")
    if summary.get("link_surface_contacts"):
        why.append(
            f"{summary['link_surface_contacts']} physics steps with a link or the body "
            "touching the surface"
        )
    if summary.get("policy_error"):
        why.append(f"the policy failed: {summary['policy_error']}")
    return why


def print_summary(s: Scenario, summary: dict, wall_s: float) -> None:
    """The one-line summary of a run (``run`` and ``view``).

    The RMS error is taken after ``run.settle_time``; a run shorter than that takes it
    over the whole run (``rms_window_start_s`` 0), and the line says why.
    """
    start, settle = summary["rms_window_start_s"], summary["settle_time_s"]
    short = f" (the whole run: shorter than settle_time {settle:g} s)" if start < settle else ""
    print(
        f"{s.name}: {summary['mode']} {summary['scene']}, {summary['duration_s']:.1f} s in "
        f"{wall_s:.1f} s; RMS position error after {start:g} s{short}: "
        f"{summary['rms_position_error_m'] * 100:.2f} cm; "
        f"joint-limit violations: {summary['joint_limit_violations']}"
    )


def cmd_run(args) -> int:
    s = apply_flags(load_scenario(args.scenario), args)
    out = args.out if args.out is not None else Path("runs") / s.name
    t0 = time.perf_counter()
    summary, out = run_scenario(s, out, plots=not args.no_plots, force=args.force, quiet=args.quiet)
    why = unsafe_reasons(summary)
    if not args.quiet:
        print_summary(s, summary, time.perf_counter() - t0)
        print(f"outputs in {out}/")
    if summary.get("interrupted"):
        print(f"welch-sim: {s.name}: interrupted; partial outputs in {out}/", file=sys.stderr)
        return EXIT_INTERRUPTED
    if why:
        print(f"welch-sim: {s.name}: " + "; ".join(why), file=sys.stderr)
        return EXIT_UNSAFE
    return EXIT_OK


def cmd_list(args) -> int:
    if getattr(args, "sweeps", False):
        args.list_sweeps()
        return EXIT_OK
    for name, path in shipped_scenarios().items():
        try:
            desc = load_scenario(str(path)).description
        except WelchSimError as exc:
            desc = f"(invalid: {exc})"
        print(f"{name:24s} {desc}")
    return EXIT_OK


def cmd_view(args) -> int:
    if (
        not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
        or sys.platform == "win32"
    ):
        print(
            "welch-sim view: no display found (DISPLAY/WAYLAND_DISPLAY unset); "
            "use 'welch-sim run --video' for an offscreen video",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if not (math.isfinite(args.speed) and args.speed >= 0.0):
        raise WelchSimError(f"--speed: must be >= 0, got {args.speed}")
    s = apply_flags(load_scenario(args.scenario), args)
    s = with_overrides(s, source=s.source, run={"mode": "physics", "video": False})

    from welch_sim.metrics import summarize
    from welch_sim.runner import prepare, run_loop

    prepared = prepare(s)  # bad input before a window opens
    viewer = InteractiveView(speed=args.speed)
    t0 = time.perf_counter()
    try:
        result = run_loop(s, on_start=viewer.start, on_tick=viewer.tick, prepared=prepared)
    finally:
        viewer.close()
    summary = summarize(result)
    summary["interrupted"] = False  # closing the window is how a view ends
    print_summary(s, summary, time.perf_counter() - t0)
    why = unsafe_reasons(summary)
    if why:
        print(f"welch-sim: {s.name}: " + "; ".join(why), file=sys.stderr)
        return EXIT_UNSAFE
    return EXIT_OK


class InteractiveView:
    """MuJoCo's passive viewer on a run: a tracking camera on the robot's base, the
    reference path and key points in the viewer's user scene, pause and speed keys."""

    def __init__(self, speed: float = 1.0):
        self.speed = float(speed)
        self.paused = False
        self.handle = None
        self._sim_t = 0.0
        self._threads = []
        self._wall0 = 0.0
        self._sim0 = 0.0

    def _key(self, keycode: int) -> None:
        if keycode == 32:  # Space
            self.paused = not self.paused
        elif keycode == ord("-"):
            self.speed = self.speed / 2.0 if self.speed > 0 else 0.5
        elif keycode == ord("="):
            self.speed = self.speed * 2.0 if self.speed > 0 else 0.0
        self._wall0, self._sim0 = time.perf_counter(), self._sim_t

    def start(self, plant, reference, segmentation) -> None:
        import mujoco
        import mujoco.viewer
        import numpy as np

        from welch_sim.video import camera_view, draw_path, path_in_world

        self.plant = plant
        before = set(threading.enumerate())
        h = mujoco.viewer.launch_passive(plant.model, plant.data, key_callback=self._key)
        # The viewer's own thread: joined on close, so that the process never exits while
        # it still tears down its window (that crashes the interpreter).
        self._threads = [t for t in threading.enumerate() if t not in before]
        self.handle = h
        with h.lock():
            view = camera_view(plant)
            if isinstance(view, int):  # the scene's camera `video` (generated scenes)
                h.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                h.cam.fixedcamid = view
            else:
                h.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
                h.cam.trackbodyid = plant.base
                # The tracking camera moves its look-at point with the body: start it there.
                h.cam.lookat[:] = plant.data.xpos[plant.base]
                h.cam.azimuth, h.cam.elevation, h.cam.distance = view
            ts = np.linspace(reference.t_start, reference.t_end, 600)
            draw_path(h.user_scn, path_in_world(plant, reference.sample(ts)[0][:, :2]))
            scn = h.user_scn
            keys = path_in_world(plant, np.asarray(segmentation.poses)[:, :2])
            for p in keys if keys is not None else []:
                if scn.ngeom >= scn.maxgeom:
                    break
                mujoco.mjv_initGeom(
                    scn.geoms[scn.ngeom],
                    mujoco.mjtGeom.mjGEOM_SPHERE,
                    np.array([0.012, 0.0, 0.0]),
                    p,
                    np.eye(3).ravel(),
                    np.array([0.1, 0.3, 0.9, 1.0], dtype=np.float32),
                )
                scn.ngeom += 1
        h.sync()
        self._sim_t = 0.0
        self._wall0, self._sim0 = time.perf_counter(), 0.0

    def tick(self, plant, t: float) -> None:
        h = self.handle
        self._sim_t = t
        h.sync()
        while True:
            if not h.is_running():
                raise KeyboardInterrupt  # the window was closed: stop with the rows so far
            if self.paused:
                time.sleep(0.02)
                h.sync()
                self._wall0, self._sim0 = time.perf_counter(), t
                continue
            if self.speed <= 0:
                return
            ahead = (t - self._sim0) / self.speed - (time.perf_counter() - self._wall0)
            if ahead <= 0:
                return
            time.sleep(min(ahead, 0.02))

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()
            for thread in self._threads:
                thread.join(timeout=10.0)
