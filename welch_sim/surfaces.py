"""Which plane each cup holds, for scenes with more than one (the corner).

At every control tick, after the tick's physics steps, :class:`CupSurfaces` reads the
contacts of each cup's collision geom with the scene's plane geoms
(:func:`welch_sim.model.scene.support_planes`: ``floor`` and ``wall`` on the corner).
A cup *holds* a plane when it touches it (any contact, MuJoCo's) and its suction is
commanded on. ``summary.json`` of such a run gets:

* ``final_surface``: the plane all six cups hold at the last tick (``"floor"`` or
  ``"wall"``), or None when they do not all hold the same one;
* ``transition_time_s``: from the last tick at which all six held the plane they all
  held first to the first at which all six held the other (floor to wall or wall to
  floor; None if that never happens);
* ``cup_both_planes_ticks``: ticks at which a cup touched both planes at once (0: every
  cup was kept to one plane).
"""

from __future__ import annotations

import mujoco
import numpy as np

from controllers.geometry import N_LEGS
from welch_sim.model.scene import support_planes

NONE, FLOOR, WALL = 0, 1, 2


class CupSurfaces:
    """The per-tick record of the plane each cup holds (module docstring)."""

    def __init__(self, model: mujoco.MjModel, n_ticks: int):
        planes = support_planes(model)
        self.names = tuple(planes)
        ids = {n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in self.names}
        self._plane_code = {ids.get("floor", -2): FLOOR, ids.get("wall", -2): WALL}
        self._cup = {
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"leg{j}_cup_collision"): j - 1
            for j in range(1, N_LEGS + 1)
        }
        self.t = np.zeros(n_ticks)
        self.held = np.zeros((n_ticks, N_LEGS), dtype=np.int8)  # NONE, FLOOR or WALL
        self.both = np.zeros(n_ticks, dtype=bool)
        self.n = 0

    def update(self, t: float, data: mujoco.MjData, suction) -> None:
        """Record tick ``t`` [s] from the contacts in ``data`` and the suction commands."""
        touch = np.zeros((N_LEGS, 3), dtype=bool)
        for c in data.contact[: data.ncon]:
            for cup_geom, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                j = self._cup.get(int(cup_geom))
                code = self._plane_code.get(int(other))
                if j is not None and code is not None:
                    touch[j, code] = True
        k = self.n
        if k >= len(self.t):
            return
        on = np.asarray(suction, dtype=float) > 0.5
        held = np.where(touch[:, FLOOR] & ~touch[:, WALL], FLOOR, NONE)
        held = np.where(touch[:, WALL] & ~touch[:, FLOOR], WALL, held)
        self.held[k] = np.where(on, held, NONE)
        self.both[k] = bool((touch[:, FLOOR] & touch[:, WALL]).any())
        self.t[k] = t
        self.n = k + 1

    def summary(self) -> dict:
        """``final_surface``, ``transition_time_s``, ``cup_both_planes_ticks``."""
        n = self.n
        held = self.held[:n]
        final = None
        if n:
            for code, name in ((FLOOR, "floor"), (WALL, "wall")):
                if (held[-1] == code).all():
                    final = name
        all_wall = np.flatnonzero((held == WALL).all(axis=1))
        all_floor = np.flatnonzero((held == FLOOR).all(axis=1))
        transition = None
        if all_wall.size and all_floor.size:
            start, end = (
                (all_floor, all_wall) if all_floor[0] < all_wall[0] else (all_wall, all_floor)
            )
            first_end = end[0]
            last_start = start[start < first_end][-1]
            transition = float(self.t[first_end] - self.t[last_start])
        return {
            "final_surface": final,
            "transition_time_s": transition,
            "cup_both_planes_ticks": int(self.both[:n].sum()),
        }
