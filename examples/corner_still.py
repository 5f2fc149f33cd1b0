"""Render a still of the floor-to-wall transition (README: ``models/welch/corner_transition.png``).

    MUJOCO_GL=egl .venv/bin/python examples/corner_still.py [--ledge] [T [OUT]]

Runs the scenario ``floor_to_wall`` in physics from the stop (its start moved there, so
without the walk) up to ``T`` [s] (default: halfway through the pitch, legs 1, 2 on the
glass, 4, 5 on the floor, 3, 6 tucked) and draws the corner scene's camera ``video`` (the
edge from the side). ``--ledge``: the same of ``floor_to_wall_outside`` over the ledge's
outside edge (default: the first stage at 45 deg, legs 1, 2 on the face, 4, 5 on the top;
``models/welch/ledge_transition.png``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco

from controllers.corner_transition import CornerTransition
from welch_sim.model.generate import MODEL_DIR
from welch_sim.model.scene import video_camera_id
from welch_sim.runner import default_plant_factory, run_loop
from welch_sim.scenario import load_scenario, with_overrides


def main(argv: list[str]) -> int:
    ledge = "--ledge" in argv
    argv = [a for a in argv if a != "--ledge"]
    if ledge:
        from controllers.convex_transition import LedgeTransition

        c, name, png = LedgeTransition().transition, "floor_to_wall_outside", "ledge_transition.png"
    else:
        c, name, png = CornerTransition(), "floor_to_wall", "corner_transition.png"
    labels = [s.label for s in c.plan.steps]
    t = float(argv[0]) if argv else c.segments[labels.index("body: pitch 45 deg")].t1
    out = Path(argv[1]) if len(argv) > 1 else MODEL_DIR / png
    captured = {}

    def factory(sc, geom, params):
        captured["plant"] = plant = default_plant_factory(sc, geom, params)
        return plant

    sc = load_scenario(name)
    stop = [*sc.reference["start"], sc.reference["heading"]]
    run_loop(with_overrides(sc, run={"duration": t}, initial={"pose": stop}), factory)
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
