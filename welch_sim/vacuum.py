"""Suction cups whose vacuum takes time: ``[cup] model = "vacuum"`` (or ``physics.cup_model``).

The ideal cup (the paper's simulation) grips with its full force as soon as it is
commanded on and within the adhesion distance of the surface. A real cup only holds once
the air under it is drawn out, and only while its lip seals on the glass. Per cup and
physics step of length h:

* **sealed**: the nearest point of the cup's lip (the rim of the face of ``radius``
  about site ``leg{j}_foot``, ``r sin(tilt)`` nearer the plane than the face centre) is
  within ``adhesion_distance`` of the support plane and the face normal is tilted by at
  most ``seal_angle`` from the plane's normal: a cup standing on its lip at a tilt the lip
  conforms to seals, although its centre is ``r sin(tilt)`` (3 mm at 5 deg) off the glass;
* **vacuum level** v in [0, 1]: with the valve open (command > 0.5) and the cup sealed it
  builds, ``v += (1 - v) (1 - exp(-h / seal_time))``; otherwise (valve closed, or the seal
  broken) it decays, ``v *= exp(-h / release_time)``;
* **holding force** = capacity x v: the adhesion actuator's control is v (its gain is the
  cup's ``adhesion_force``). A cup pulled harder than that leaves the surface, loses its
  seal and its vacuum, and holds again only after it has sealed anew.

Events, kept per cup (:meth:`VacuumCups.report`): the seal time of every valve opening (from
the opening to the vacuum reaching :data:`HOLD_LEVEL`), cups that lost their seal with the
valve open after holding (``pulled_off``) or before reaching the holding level
(``lost_before_holding``), and openings that ended without any seal (``never_sealed``).
"""

from __future__ import annotations

import math

import numpy as np

HOLD_LEVEL = 0.9  # [-] vacuum level counted as holding (seal time: from the valve opening)


def hold_time(cup) -> float:
    """[s] a sealed cup's vacuum from 0 to :data:`HOLD_LEVEL`: ``-seal_time ln(1 - HOLD_LEVEL)``."""
    return -float(cup.seal_time) * math.log(1.0 - HOLD_LEVEL)


class VacuumCups:
    """The vacuum of the six cups of one MuJoCo model (see the module docstring)."""

    def __init__(self, model, cup, timestep: float):
        from welch_sim import model as welch_model

        self.site = np.asarray(welch_model.foot_site_ids(model))
        pos, rot = welch_model.support_frame(model)
        self.support_pos = np.asarray(pos, dtype=float)
        self.normal = np.asarray(rot, dtype=float)[:, 2]
        self.gap = float(cup.adhesion_distance)
        self.radius = float(cup.radius)
        self.cos_seal = math.cos(float(cup.seal_angle))
        self.k_seal = 1.0 - math.exp(-timestep / float(cup.seal_time))
        self.keep = math.exp(-timestep / float(cup.release_time))
        self.h = float(timestep)
        self.level = np.zeros(6)
        self.sealed = np.zeros(6, dtype=bool)
        self._reset_events()

    def _reset_events(self) -> None:
        self._valve = np.ones(6, dtype=bool)
        self._open_t = np.zeros(6)
        self._sealed_since_open = np.ones(6, dtype=bool)
        self._held_since_open = np.ones(6, dtype=bool)
        self.seal_times: list[list[float]] = [[] for _ in range(6)]
        self.events: list[tuple[float, int, str]] = []  # (t, leg 0..5, cause)

    def seal_state(self, data) -> np.ndarray:
        """(6,) bool: each cup's lip within the gap and its face within the sealing angle
        of the surface."""
        p = data.site_xpos[self.site]
        dist = (p - self.support_pos) @ self.normal
        face_z = data.site_xmat[self.site].reshape(6, 3, 3)[:, :, 2]
        cos_tilt = face_z @ self.normal
        lip = dist - self.radius * np.sqrt(np.maximum(0.0, 1.0 - cos_tilt**2))
        return (lip <= self.gap) & (cos_tilt >= self.cos_seal)

    def reset(self, data) -> None:
        """After the settle: cups sealed then hold at full vacuum, the others have none."""
        self.sealed = self.seal_state(data)
        self.level = np.where(self.sealed, 1.0, 0.0)
        self._reset_events()

    def step(self, data, command, t: float) -> np.ndarray:
        """Advance the vacuum over the physics step that starts at ``t``; the adhesion
        controls (6,) to apply in it (the levels at its end)."""
        sealed = self.seal_state(data)
        valve = np.asarray(command) > 0.5
        opened = valve & ~self._valve
        closed = ~valve & self._valve
        for j in np.flatnonzero(closed & ~self._sealed_since_open):
            self.events.append((t, int(j), "never_sealed"))
        lost = valve & self.sealed & ~sealed
        for j in np.flatnonzero(lost):
            cause = "pulled_off" if self._held_since_open[j] else "lost_before_holding"
            self.events.append((t, int(j), cause))
        self._open_t[opened] = t
        self._sealed_since_open[opened] = False
        self._held_since_open[opened] = False
        build = valve & sealed
        self.level = np.where(
            build, self.level + self.k_seal * (1.0 - self.level), self.level * self.keep
        )
        self._sealed_since_open |= build
        reached = valve & ~self._held_since_open & (self.level >= HOLD_LEVEL)
        for j in np.flatnonzero(reached):
            self.seal_times[j].append(t + self.h - self._open_t[j])
        self._held_since_open |= reached
        self._held_since_open[lost] = False  # a lost cup must seal and hold again
        self._open_t[lost] = t
        self.sealed = sealed
        self._valve = valve
        return self.level

    def report(self) -> dict:
        """Per-cup seal times and the cups' detachment events by cause."""
        causes = ("pulled_off", "lost_before_holding", "never_sealed")
        per_cup = []
        for j in range(6):
            st = self.seal_times[j]
            per_cup.append(
                {
                    "leg": j + 1,
                    "seals": len(st),
                    "seal_time_median_s": float(np.median(st)) if st else None,
                    "seal_time_max_s": float(np.max(st)) if st else None,
                    **{c: sum(1 for _, k, w in self.events if k == j and w == c) for c in causes},
                }
            )
        return {
            "cups": per_cup,
            "causes": {c: sum(1 for e in self.events if e[2] == c) for c in causes},
            "events": [{"t": float(t), "leg": j + 1, "cause": w} for t, j, w in self.events[:200]],
        }
