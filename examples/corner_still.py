"""Render a still of a transition between two planes (docs/surfaces.md shows three:
``models/welch/corner_transition.png``, ``corner_descent.png`` and ``ledge_transition.png``).

    MUJOCO_GL=egl .venv/bin/python examples/corner_still.py [SCENARIO] [T] [--out PNG]
    MUJOCO_GL=egl .venv/bin/python examples/corner_still.py [SCENARIO] --tracked

SCENARIO is ``floor_to_wall`` (the default), ``wall_to_floor`` or
``floor_to_wall_outside``. ``floor_to_wall`` runs that scenario in physics from the stop
(its start moved there, so without the walk) up to ``T`` [s] (default: halfway through
the pitch, legs 1, 2 on the glass, 4, 5 on the floor, 3, 6 tucked); ``wall_to_floor``
runs that scenario from its start up to ``T`` (default: the body pitched 45 degrees on
its way down, the same stance); ``floor_to_wall_outside`` the same as ``floor_to_wall``
over the ledge's outside edge (default: the first stage at 45 degrees, legs 1, 2 on the
face, 4, 5 on the top). Each draws its scene's camera ``video`` (the edge from the
side).

The picture goes to ``--out`` (default ``runs/stills/<picture>``, beside the runs'
outputs), never over a tracked file unless asked: ``--tracked`` regenerates the figure
docs/surfaces.md shows, in ``models/welch/``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco

from controllers.corner_descent import CornerDescent
from controllers.corner_transition import CornerTransition
from welch_sim.model.generate import MODEL_DIR
from welch_sim.model.scene import video_camera_id
from welch_sim.runner import default_plant_factory, run_loop
from welch_sim.scenario import load_scenario, with_overrides


def _ledge():
    from controllers.convex_transition import LedgeTransition

    return LedgeTransition().transition


#: scenario -> (its transition's plan in time, the step whose start (0) or end (1) is
#: the default still's time, the picture's file name, start at the stop)
STILLS = {
    "floor_to_wall": (
        lambda: CornerTransition(),
        "body: pitch 45 deg",
        1,
        "corner_transition.png",
        True,
    ),
    "wall_to_floor": (
        lambda: CornerDescent().transition,
        "undo: body: pitch 45 deg",
        0,
        "corner_descent.png",
        False,
    ),
    "floor_to_wall_outside": (_ledge, "body: pitch 45 deg", 1, "ledge_transition.png", True),
}


#: where a still goes by default (beside the runs' outputs, untracked)
DEFAULT_DIR = Path("runs") / "stills"


def parse_args(argv: list[str]) -> argparse.Namespace:
    argv = list(argv)
    if argv and argv[0] not in STILLS and not argv[0].startswith("-"):
        argv.insert(0, "floor_to_wall")  # a time without a scenario: the default one
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", nargs="?", choices=list(STILLS), default="floor_to_wall")
    p.add_argument(
        "t",
        nargs="?",
        type=float,
        help="time of the still [s] (default: a moment of the transition, see the docstring)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", type=Path, help=f"PNG file (default {DEFAULT_DIR}/<picture>)")
    where.add_argument(
        "--tracked",
        action="store_true",
        help="write the figure docs/surfaces.md shows (models/welch/<picture>, tracked)",
    )
    return p.parse_args(argv)


def output_path(args: argparse.Namespace) -> Path:
    """The PNG a still is written to: ``--out``, the tracked figure with ``--tracked``,
    else :data:`DEFAULT_DIR`."""
    picture = STILLS[args.scenario][3]
    if args.tracked:
        return MODEL_DIR / picture
    return args.out if args.out is not None else DEFAULT_DIR / picture


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    name = args.scenario
    plan_in_time, step, end, _, at_stop = STILLS[name]
    c = plan_in_time()
    labels = [s.label for s in c.plan.steps]
    seg = c.segments[labels.index(step)]
    t = args.t if args.t is not None else (seg.t1 if end else seg.t0)
    out = output_path(args)
    out.parent.mkdir(parents=True, exist_ok=True)
    captured = {}

    def factory(sc, geom, params):
        captured["plant"] = plant = default_plant_factory(sc, geom, params)
        return plant

    sc = with_overrides(load_scenario(name), run={"duration": t})
    if at_stop:
        stop = [*sc.reference["start"], sc.reference["heading"]]
        sc = with_overrides(sc, initial={"pose": stop})
    run_loop(sc, factory)
    plant = captured["plant"]
    model, data = plant.model, plant.data
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = video_camera_id(model)
    with mujoco.Renderer(model, 360, 640) as renderer:
        renderer.update_scene(data, camera=cam)
        image = renderer.render()
    import matplotlib.image

    matplotlib.image.imsave(out, image)
    print(f"{out} at t = {t:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
