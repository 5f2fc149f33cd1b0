"""Disturbances a real robot meets, as scenario options (``[disturbance]`` table).

``[disturbance.pose_noise]``
    Gaussian noise on the pose fed to the controller (not on the robot):
    ``sigma_xy`` [m] (default 0.01), ``sigma_theta`` [rad] (default 1 deg), seeded by
    ``run.seed``. Works in both modes.
``[disturbance.push]``
    A body impulse (physics): ``t`` [s], ``impulse`` [N s] as ``[px, py]`` in the
    support-plane axes (default ``[0, 5]``: 5 N s sideways), applied as a constant force
    over ``duration`` [s] (default 0.05; ``F = impulse / duration``).
``[disturbance.cup_failure]``
    Cup ``leg`` (1..6) loses its suction for the first stance phase that starts at or
    after ``t`` [s] (physics); on the wall the other two stance cups must hold.
    ``reaction`` (``"ripple"`` or ``"wave"``, default none): the controller is told the
    moment the cup loses its vacuum (as a vacuum sensor on the cup would) and walks
    that gait from the next stride period on (controllers that cannot switch ignore it).
``[disturbance.slip_patch]``
    A region of the support with low friction (physics): ``center`` [m], ``size`` [m]
    (full widths), ``friction`` (sliding coefficient, default 0.1). A cup inside the
    patch gets that coefficient; the cups' contact priority makes the cup's value the
    contact's, so this is exactly a low-friction patch of the surface.

Each active disturbance is reported in ``summary.json`` with the time it acted and
the time tracking took to recover: from the disturbance to the end of the last
excursion of the position error above ``recovery_tol`` (default 5 cm), counted only
when the error then stays in the band for at least ``recovery_hold`` s (default 1 s).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.messages import not_one_of, unknown_key
from welch_sim.exceptions import ScenarioError

_KEYS = {
    "pose_noise": {"sigma_xy", "sigma_theta"},
    "push": {"t", "impulse", "duration"},
    "cup_failure": {"t", "leg", "reaction"},
    "slip_patch": {"center", "size", "friction"},
    "recovery_tol": None,
    "recovery_hold": None,
}


@dataclasses.dataclass(frozen=True)
class Disturbances:
    pose_noise: tuple[float, float] | None = None  # (sigma_xy [m], sigma_theta [rad])
    push: tuple[float, tuple[float, float], float] | None = None  # (t, impulse, duration)
    cup_failure: tuple[float, int] | None = None  # (t [s], leg 1..6)
    cup_failure_reaction: str | None = None  # gait switched to when the cup fails
    slip_patch: tuple[tuple[float, float], tuple[float, float], float] | None = None
    recovery_tol: float = 0.05  # [m]
    recovery_hold: float = 1.0  # [s]

    @property
    def any_physical(self) -> bool:
        return any(x is not None for x in (self.push, self.cup_failure, self.slip_patch))

    def describe(self) -> list[dict]:
        out = []
        if self.pose_noise:
            out.append(
                {
                    "kind": "pose_noise",
                    "sigma_xy_m": self.pose_noise[0],
                    "sigma_theta_rad": self.pose_noise[1],
                }
            )
        if self.push:
            out.append(
                {
                    "kind": "push",
                    "t": self.push[0],
                    "impulse_Ns": list(self.push[1]),
                    "duration_s": self.push[2],
                }
            )
        if self.cup_failure:
            out.append(
                {"kind": "cup_failure", "t": self.cup_failure[0], "leg": self.cup_failure[1]}
            )
        if self.slip_patch:
            c, sz, mu = self.slip_patch
            out.append(
                {"kind": "slip_patch", "center_m": list(c), "size_m": list(sz), "friction": mu}
            )
        return out


def _num(src, key, v, lo=None, strict=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{src}: {key}: must be a finite number, got {v!r}")
    if lo is not None and (v <= lo if strict else v < lo):
        raise ScenarioError(f"{src}: {key}: must be {'>' if strict else '>='} {lo}, got {v!r}")
    return float(v)


def _pair(src, key, v, lo=None, strict=False):
    if not isinstance(v, list) or len(v) != 2:
        raise ScenarioError(f"{src}: {key}: must be a list of 2 numbers, got {v!r}")
    return tuple(_num(src, key, x, lo, strict) for x in v)


def parse_disturbances(table: dict, src: str) -> Disturbances:
    """Validate the ``[disturbance]`` table of a scenario."""
    for k in table:
        if k not in _KEYS:
            raise ScenarioError(f"{src}: disturbance.{k}: {unknown_key(k, _KEYS)}")
    kw = {}
    for name, allowed in _KEYS.items():
        if name not in table:
            continue
        sub = table[name]
        if allowed is None:
            kw[name] = _num(src, f"disturbance.{name}", sub, 0.0, strict=True)
            continue
        if not isinstance(sub, dict):
            raise ScenarioError(f"{src}: disturbance.{name}: must be a table, got {sub!r}")
        for k in sub:
            if k not in allowed:
                raise ScenarioError(
                    f"{src}: disturbance.{name}.{k}: {unknown_key(k, sorted(allowed))}"
                )
        key = f"disturbance.{name}"
        if name == "pose_noise":
            kw[name] = (
                _num(src, f"{key}.sigma_xy", sub.get("sigma_xy", 0.01), 0.0),
                _num(src, f"{key}.sigma_theta", sub.get("sigma_theta", math.radians(1.0)), 0.0),
            )
        elif name == "push":
            if "t" not in sub:
                raise ScenarioError(f"{src}: {key}.t: is missing (time of the push [s])")
            kw[name] = (
                _num(src, f"{key}.t", sub["t"], 0.0),
                _pair(src, f"{key}.impulse", sub.get("impulse", [0.0, 5.0])),
                _num(src, f"{key}.duration", sub.get("duration", 0.05), 0.0, strict=True),
            )
        elif name == "cup_failure":
            leg = sub.get("leg", 1)
            if isinstance(leg, bool) or not isinstance(leg, int) or not 1 <= leg <= 6:
                raise ScenarioError(f"{src}: {key}.leg: must be an integer 1..6, got {leg!r}")
            kw[name] = (_num(src, f"{key}.t", sub.get("t", 0.0), 0.0), leg)
            reaction = sub.get("reaction")
            if reaction is not None and reaction not in ("ripple", "wave"):
                raise ScenarioError(
                    f"{src}: {key}.reaction: {not_one_of(reaction, ('ripple', 'wave'))}"
                )
            kw["cup_failure_reaction"] = reaction
        elif name == "slip_patch":
            for req in ("center", "size"):
                if req not in sub:
                    raise ScenarioError(f"{src}: {key}.{req}: is missing")
            kw[name] = (
                _pair(src, f"{key}.center", sub["center"]),
                _pair(src, f"{key}.size", sub["size"], 0.0, strict=True),
                _num(src, f"{key}.friction", sub.get("friction", 0.1), 0.0),
            )
    return Disturbances(**kw)


class PoseNoise:
    """Seeded Gaussian noise on the measured pose fed to the controller."""

    def __init__(self, sigma_xy: float, sigma_theta: float, seed: int):
        self.sigma = np.array([sigma_xy, sigma_xy, sigma_theta])
        self.rng = np.random.default_rng(seed)

    def __call__(self, pose: np.ndarray) -> np.ndarray:
        return pose + self.sigma * self.rng.standard_normal(3)


def install_physical(plant, d: Disturbances, events: list, on_cup_failure=None) -> None:
    """Add hooks for the physical disturbances to a :class:`PhysicsPlant`.

    ``on_cup_failure(t)`` is called when a failing cup loses its vacuum (the reaction).
    """
    m, data = plant.model, plant.data
    if d.push is not None:
        t_push, impulse, dur = d.push
        force_plane = np.array([impulse[0], impulse[1], 0.0]) / dur
        force_world = plant.support_rot @ force_plane
        state = {"done": False, "on": False}

        def push(p, t):
            on = t_push <= t < t_push + dur
            if on and not state["on"]:
                events.append((t, f"push: {list(impulse)} N s over {dur} s"))
            data.xfrc_applied[p.base, :3] = force_world if on else 0.0
            state["on"] = on

        plant.disturbance_hooks.append(push)
    if d.cup_failure is not None:
        t_fail, leg = d.cup_failure
        j = leg - 1
        # The stance phase of a cup is the span its suction command is on: wait for the
        # first rising edge at or after t_fail, hold the cup off until the command drops.
        st = {"phase": "wait", "prev": float(plant.suction_command[j])}

        def cup_failure(p, t):
            # What the controller asked for this tick (not data.ctrl, which this hook
            # overwrites while the cup fails).
            cmd = float(p.suction_command[j])
            rising = cmd > 0.5 and st["prev"] <= 0.5
            if st["phase"] == "wait" and t >= t_fail and rising:
                st["phase"] = "failing"
                events.append((t, f"cup_failure: leg {leg} suction lost for one stance phase"))
                if on_cup_failure is not None:
                    on_cup_failure(t)
            elif st["phase"] == "failing" and cmd <= 0.5:
                st["phase"] = "done"
                events.append((t, f"cup_failure: leg {leg} suction back"))
            st["prev"] = cmd
            if st["phase"] == "failing":
                data.ctrl[p.act_s[j]] = 0.0

        plant.disturbance_hooks.append(cup_failure)
    if d.slip_patch is not None:
        center, size, mu = d.slip_patch
        cup_geoms = []
        for b in plant.cup_bodies:
            gids = [g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_contype[g]]
            cup_geoms.append(gids)
        base_friction = {g: m.geom_friction[g].copy() for gs in cup_geoms for g in gs}
        half = np.array(size) / 2.0
        lo = np.array(center) - half
        hi = np.array(center) + half
        foot_sites = np.array([m.site(f"leg{j}_foot").id for j in range(1, 7)])
        st = {"inside": np.zeros(6, dtype=bool), "reported": False}

        def slip(p, t):
            pts = (data.site_xpos[foot_sites] - p.support_pos) @ p.support_rot
            inside = np.all((pts[:, :2] >= lo) & (pts[:, :2] <= hi), axis=1)
            if inside.any() and not st["reported"]:
                events.append((t, f"slip_patch: a cup entered the friction-{mu} patch"))
                st["reported"] = True
            changed = inside != st["inside"]
            for jj in np.nonzero(changed)[0]:
                for g in cup_geoms[jj]:
                    m.geom_friction[g, 0] = mu if inside[jj] else base_friction[g][0]
            st["inside"] = inside

        plant.disturbance_hooks.append(slip)


def recovery_time(t: np.ndarray, err: np.ndarray, t_dist: float, tol: float, hold: float):
    """Seconds from ``t_dist`` until the end of the last excursion of ``err`` above ``tol``.

    0 if the error never reaches ``tol`` after ``t_dist``; None if it is still above it
    at the end, or came back less than ``hold`` seconds before the end of the run (a
    recovery is only counted once the error stayed in the band for ``hold``).
    """
    k0 = int(np.searchsorted(t, t_dist - 1e-12))
    if k0 >= len(t):
        return None
    e = err[k0:]
    tt = t[k0:]
    above = np.nonzero(e >= tol)[0]
    if len(above) == 0:
        return 0.0
    back = int(above[-1]) + 1
    if back >= len(e) or float(t[-1] - tt[back]) < hold - 1e-9:
        return None
    return float(tt[back] - t_dist)
