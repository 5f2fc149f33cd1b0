"""Scene names, the support plane's inclination and the corner's wall distance.

``floor`` and ``wall`` are the shipped scenes (``models/welch/scene_*.xml``). ``ceiling``
and ``incline:DEG`` are generated at load time: the floor scene with gravity turned by DEG
about the support frame's x axis, so that gravity in the support frame is
``g (0, -sin DEG, -cos DEG)`` (0 = floor, 90 = a wall with gravity along -y, the plane's
"down", 180 = a ceiling: gravity pulls the robot away from the plane). The controller
works in the support frame and is unchanged; only the direction of gravity differs.

``corner`` and ``corner:DIST`` are generated at load time too: the floor scene with a
glass wall ahead of the robot, its face the plane x = DIST [m] of the floor's support
frame (default :data:`CORNER_DISTANCE`), meeting the floor at an inside 90-degree edge
(:mod:`welch_sim.model.generated`). ``corner_wall`` and ``corner_wall:DIST`` are the
same corner with the robot's start (the ``support`` site) on the wall
(:func:`corner_start`). ``ledge`` and ``ledge:DIST`` are an outside (convex) 90-degree
edge DIST [m] ahead (default :data:`LEDGE_DISTANCE`): the robot's start on the ledge's
top, its glass face below the edge (:func:`ledge_distance`).
"""

from __future__ import annotations

import math
import re

from controllers.messages import did_you_mean

SHIPPED_SCENES = ("floor", "wall")
INCLINE_RANGE = (0.0, 180.0)  # [deg]
#: Corner: distance of the wall's face ahead of the floor's support origin (the robot's
#: home) [m]. The lower bound keeps the robot at home clear of the wall: its farthest
#: collision geom (a cup's rim) reaches 0.47 m from the base axis (tests/welch_sim/
#: test_corner.py checks it against the model).
CORNER_DISTANCE = 1.0  # [m]
CORNER_RANGE = (0.5, 100.0)  # [m]
#: Ledge: distance of its edge ahead of the floor's support origin (the robot's home)
#: [m]. The lower bound keeps the home stance's cups (their rims 0.47 m from the base
#: axis) on the top at every heading.
LEDGE_DISTANCE = 0.5  # [m]
LEDGE_RANGE = (0.5, 100.0)  # [m]
#: The forms ``--scene`` and ``[run] scene`` accept, for error messages.
SCENE_FORMS = (
    "floor, wall, ceiling, incline:DEG with DEG in [0, 180], corner, "
    "corner:DIST with DIST in [0.5, 100] m, corner_wall, corner_wall:DIST, ledge, "
    "ledge:DIST with DIST in [0.5, 100] m"
)
_DECIMAL = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)")


def scene_inclination(name: str) -> float | None:
    """Inclination [deg] of ``ceiling`` and ``incline:DEG``, or None for the shipped
    scenes and the corner (the floor's gravity). It validates every scene form, so the
    scenario and the CLIs check a scene name with it.

    Raises:
        ValueError: ``name`` is none of :data:`SCENE_FORMS` (message says which forms).
    """
    if name in SHIPPED_SCENES or corner_distance(name) is not None:
        return None
    if ledge_distance(name) is not None:
        return None
    if name == "ceiling":
        return 180.0
    deg = _suffix_in(name, "incline:", INCLINE_RANGE)
    if deg is not None:
        return deg
    # A suggestion only for a misspelt form: a known form with a suffix out of its range
    # (or bare "incline") is told the forms, whose ranges say what is allowed.
    base = name.partition(":")[0] if isinstance(name, str) else name
    forms = ("floor", "wall", "ceiling", "incline:DEG", "corner", "corner_wall", "ledge")
    known = {f.partition(":")[0] for f in forms}
    hint = "" if base in known else did_you_mean(base, forms)
    raise ValueError(f"must be one of {SCENE_FORMS}, got {name!r}{hint}")


def corner_distance(name: str) -> float | None:
    """Distance [m] of the corner's wall ahead of the robot's home (``corner``:
    :data:`CORNER_DISTANCE`, ``corner:DIST``: DIST in :data:`CORNER_RANGE`), or None
    for any other name (including a malformed ``corner:...``, which
    :func:`scene_inclination` rejects)."""
    if name in ("corner", "corner_wall"):
        return CORNER_DISTANCE
    for prefix in ("corner:", "corner_wall:"):
        dist = _suffix_in(name, prefix, CORNER_RANGE)
        if dist is not None:
            return dist
    return None


def ledge_distance(name: str) -> float | None:
    """Distance [m] of the ledge's edge ahead of the robot's home (``ledge``:
    :data:`LEDGE_DISTANCE`, ``ledge:DIST``: DIST in :data:`LEDGE_RANGE`), or None for any
    other name."""
    if name == "ledge":
        return LEDGE_DISTANCE
    return _suffix_in(name, "ledge:", LEDGE_RANGE)


def corner_start(name: str) -> str | None:
    """The plane a corner scene starts the robot on: ``"floor"`` (``corner``,
    ``corner:DIST``) or ``"wall"`` (``corner_wall``, ``corner_wall:DIST``); None for any
    other name."""
    if corner_distance(name) is None:
        return None
    return "wall" if name.startswith("corner_wall") else "floor"


def _suffix_in(name: str, prefix: str, bounds: tuple[float, float]) -> float | None:
    """The plain decimal after ``prefix`` if it lies in ``bounds``, else None."""
    if isinstance(name, str) and name.startswith(prefix):
        text = name[len(prefix) :]
        if _DECIMAL.fullmatch(text):
            value = float(text)
            if bounds[0] <= value <= bounds[1]:
                return value
    return None


def gravity_in_support_frame(deg: float, g: float) -> tuple[float, float, float]:
    """Gravity (3,) [m/s^2] in the support frame of a plane inclined by ``deg``: the world's
    (0, 0, -g) turned by -deg about x; exact zeros at multiples of 90 degrees."""
    a = math.radians(deg)
    s, c = math.sin(a), math.cos(a)
    s, c = (0.0 if abs(v) < 1e-12 else v for v in (s, c))
    return (0.0, 0.0 - g * s, 0.0 - g * c)  # no -0.0
