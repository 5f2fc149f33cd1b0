"""Compliant stance servos (``[physics] stance_stiffness``, welch_sim/plant.py)."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from controllers.geometry import RobotGeometry
from controllers.ik import leg_ik
from controllers.interface import Action
from controllers.params import load_params
from controllers.statics import all_leg_frames
from welch_sim import loads
from welch_sim import model as wm
from welch_sim.model.params import model_params
from welch_sim.plant import PhysicsPlant

PARAMS = load_params()
GEOM = RobotGeometry.from_params(PARAMS)
ACT = model_params(PARAMS).actuator


def _plant(fractions, payload=0.0, scene="wall"):
    plant = PhysicsPlant(GEOM, 0.01, scene, 0.002, params=PARAMS)
    loads.add_payload(plant.model, plant.data, plant.base, payload, (0.0, 0.0, 0.0))
    plant.set_stance_stiffness(fractions)
    plant.reset((0.0, 0.0, 0.0), settle=0.5)
    return plant


def _gains(plant, leg: int):
    """(kp, kv) of leg ``leg``'s four servos as the model holds them now."""
    ix = plant.act_q[leg]
    kp = plant.model.actuator_gainprm[ix, 0]
    assert np.array_equal(plant.model.actuator_biasprm[ix, 1], -kp)  # a position servo
    return kp.copy(), -plant.model.actuator_biasprm[ix, 2]


def test_held_legs_run_soft_and_lifted_legs_stiff():
    """With cups on at home every leg is in stance: its servos run at the fractions of
    params.toml's gains, kv at their square root. A leg whose cup is switched off gets
    the full gains back in that tick; the servo's force is then kp (target - q) - kv qd
    with those gains (MuJoCo's own actuator force, against the formula)."""
    f = np.array([0.3, 0.4, 0.5, 0.8])
    stiff_kp = np.array([ACT.kp, ACT.kp, ACT.kp, ACT.cup_kp])
    plant = _plant(f)
    assert plant.stance_soft.all()
    for j in range(6):
        kp, kv = _gains(plant, j)
        assert kp == pytest.approx(stiff_kp * f, rel=1e-12)
        assert kv == pytest.approx(ACT.kv * np.sqrt(f), rel=1e-12)
    suction = np.ones(6)
    suction[[0, 2, 4]] = 0.0
    q = np.zeros((6, 4))
    q[[0, 2, 4], 1] = 0.2  # lift the swing legs
    plant.apply(0.0, Action(q=q, suction=suction))
    assert list(plant.stance_soft) == [False, True] * 3
    for j in range(6):
        kp, kv = _gains(plant, j)
        want = stiff_kp if j % 2 == 0 else stiff_kp * f
        assert kp == pytest.approx(want, rel=1e-12)
        assert kv == pytest.approx(ACT.kv * (1.0 if j % 2 == 0 else np.sqrt(f)), rel=1e-12)
    d = plant.data
    ix = plant.act_q.ravel()
    gain = plant.model.actuator_gainprm[ix, 0]
    damp = -plant.model.actuator_biasprm[ix, 2]
    lim = np.tile([ACT.force_limit] * 3 + [ACT.cup_force_limit], 6)
    qpos = d.qpos[plant.qadr.ravel()]
    qvel = d.qvel[np.asarray(wm.joint_dof_adr(plant.model)).ravel()]
    want = np.clip(gain * (d.ctrl[ix] - qpos) - damp * qvel, -lim, lim)
    mujoco.mj_forward(plant.model, d)  # actuator_force at the current state
    assert d.actuator_force[ix] == pytest.approx(want, abs=1e-9)
    assert np.abs(want[[4 * j + 1 for j in (0, 2, 4)]]).max() > 1.0  # the lift loads them


def test_stance_stiffness_one_keeps_the_models_gains():
    """The default (all fractions 1) writes nothing: params.toml's gains throughout."""
    plant = _plant((1.0, 1.0, 1.0, 1.0))
    suction = np.ones(6)
    suction[:3] = 0.0
    plant.apply(0.0, Action(q=np.zeros((6, 4)), suction=suction))
    for j in range(6):
        kp, kv = _gains(plant, j)
        assert kp == pytest.approx([ACT.kp] * 3 + [ACT.cup_kp])
        assert kv == pytest.approx([ACT.kv] * 4)
    assert not plant.stance_soft.any()
    with pytest.raises(ValueError, match="in \\(0, 1\\]"):
        plant.set_stance_stiffness((0.0, 1.0, 1.0, 1.0))


def test_stance_stiffness_off_writes_no_gain():
    """Off (all fractions 1), the plant leaves the model's actuators alone: after
    set_stance_stiffness, reset and ticks with cups on and off, actuator_gainprm and
    actuator_biasprm equal a freshly compiled model's, all of them; a gain the user
    changes afterwards (a randomised servo) survives a reset and the ticks; and a plant
    switched on, run soft and then off again is back at the fresh model's gains."""
    fresh = PhysicsPlant(GEOM, 0.01, "wall", 0.002, params=PARAMS).model
    plant = _plant((1.0, 1.0, 1.0, 1.0))
    suction = np.ones(6)
    suction[::2] = 0.0
    for k in range(3):
        plant.apply(0.01 * k, Action(q=np.zeros((6, 4)), suction=suction))
    m = plant.model
    assert np.array_equal(m.actuator_gainprm, fresh.actuator_gainprm)
    assert np.array_equal(m.actuator_biasprm, fresh.actuator_biasprm)
    ix = plant.act_q[1, 2]  # leg 2's q3: the user's own servo gains
    m.actuator_gainprm[ix, 0] *= 1.3
    m.actuator_biasprm[ix, 1] *= 1.3
    m.actuator_biasprm[ix, 2] *= 0.8
    gain, bias = m.actuator_gainprm.copy(), m.actuator_biasprm.copy()
    plant.set_stance_stiffness(1.0)
    plant.reset((0.0, 0.0, 0.0), settle=0.1)
    for k in range(3):
        plant.apply(0.01 * k, Action(q=np.zeros((6, 4)), suction=suction))
    assert np.array_equal(m.actuator_gainprm, gain)
    assert np.array_equal(m.actuator_biasprm, bias)
    assert m.actuator_gainprm[ix, 0] == pytest.approx(1.3 * ACT.kp)
    on = _plant((0.5, 0.5, 0.5, 1.0))
    assert on.stance_soft.all()
    assert not np.array_equal(on.model.actuator_gainprm, fresh.actuator_gainprm)
    on.set_stance_stiffness((1.0, 1.0, 1.0, 1.0))
    assert not on.stance_soft.any()
    assert np.array_equal(on.model.actuator_gainprm, fresh.actuator_gainprm)
    assert np.array_equal(on.model.actuator_biasprm, fresh.actuator_biasprm)


def _internal_torques(f: float, payload: float, stretch: float = 0.002) -> np.ndarray:
    """q1..q3 torques a disagreement of the stance targets adds on the wall: six cups
    held at home, then the feet targets of legs 1 and 4 moved ``stretch`` [m] outwards
    along the surface (opposite legs: no rigid motion of the body absorbs it), the
    servo torques after 0.7 s less those before, at stance fraction ``f`` (q4 stiff)."""
    plant = _plant((f, f, f, 1.0), payload)
    mon = loads.LoadMonitor(plant, 1)
    q0, on = np.zeros((6, 4)), np.ones(6)
    for k in range(40):
        tick = plant.apply(k * 0.01, Action(q=q0, suction=on))
    before = tick.sensors[-1, mon.tau_ix].reshape(6, 4)[:, :3].copy()
    feet = all_leg_frames(GEOM, q0)[0][:, 4].copy()
    for j in (0, 3):
        out = feet[j] * np.array([1.0, 1.0, 0.0])
        feet[j] += stretch * out / np.linalg.norm(out)
    q1 = leg_ik(feet, GEOM).q
    for k in range(40, 110):
        tick = plant.apply(k * 0.01, Action(q=q1, suction=on))
    assert plant.stance_soft.all() == (f < 1.0)  # every cup held all along
    return tick.sensors[-1, mon.tau_ix].reshape(6, 4)[:, :3] - before


def test_compliant_stance_scales_the_internal_torques_of_a_target_disagreement():
    """Under a 5 kg payload, the torques of a fixed target disagreement on a closed
    chain (the internal forces) shrink with the stance servos' gain. The servos
    (gain f kp) act in series with the cups' contacts (stiffness k_c, unchanged), so the
    internal torques go as r(f) = f (1 + c) / (1 + f c) of the stiff servos', c = kp /
    k_c: between f (rigid contacts) and 1. c found from f = 0.5 predicts f = 0.3 and
    f = 0.2 out of sample, within 0.035.

    Measured r = 0.656, 0.427, 0.294 at f = 0.5, 0.3, 0.2 (c = 0.91); the law predicts
    0.450 and 0.323 (off by +0.024 and +0.029: margins 0.012 and 0.006 to the
    tolerance). The alternatives fitted at the same point miss by more than it: a power
    law f^a (a = 0.61) by +0.055 and +0.082, the straight line from (0.5, r5) to the
    stiff (1, 1) by +0.092 and +0.156. The proportional r = f r5 / 0.5 (the line from
    the origin) misses by -0.033 and -0.032, inside 0.035: what tells it apart is that
    r / f rises as f falls (1.31, 1.42, 1.47; the law's (1 + c) / (1 + f c), the line's
    constant), checked against a quarter of the law's own predicted rise."""
    stiff = _internal_torques(1.0, 5.0)
    assert np.abs(stiff).max() > 2.0  # a real internal load (N m), below saturation
    assert np.abs(stiff).max() < 0.8 * ACT.force_limit
    ratio = {}
    for f in (0.5, 0.3, 0.2):
        ratio[f] = float(np.linalg.norm(_internal_torques(f, 5.0)) / np.linalg.norm(stiff))
        assert f < ratio[f] < 1.0
    r5 = ratio[0.5]
    c = (r5 - 0.5) / (0.5 - 0.5 * r5)  # r = f (1 + c) / (1 + f c) solved for c at f = 0.5
    assert math.isfinite(c) and c > 0.0
    for f in (0.3, 0.2):
        assert ratio[f] == pytest.approx(f * (1 + c) / (1 + f * c), abs=0.035), f

    # r / f rises as f falls: by at least a quarter of what the series law with this c
    # predicts (r proportional to f would keep it at r5 / 0.5: no rise at all)
    def law_over_f(f):
        return (1 + c) / (1 + f * c)

    for lo, hi in ((0.3, 0.5), (0.2, 0.3)):
        rise = ratio[lo] / lo - ratio[hi] / hi
        assert rise > 0.25 * (law_over_f(lo) - law_over_f(hi)), (lo, hi, rise)


class _Still:
    """A controller that holds the home posture, every cup on."""

    name = "still"

    def reset(self, observation, task):
        return None

    def act(self, observation):
        return Action(q=np.zeros((6, 4)), suction=np.ones(6))


class _Seen:
    """What the controller sees of the plant: the measured joints, pose and contacts."""

    def __init__(self, plant):
        m = plant.sense()
        self.q, self.pose, self.cups = m.joints.reshape(6, 4), m.pose, m.cups


def _home_posture(f: float, feedforward: bool, payload: float = 5.0):
    """Joints (6, 4) and the model's stance torques after 0.6 s at home on the wall,
    six cups on, stance fraction ``f`` on q1..q3, with or without the feedforward."""
    from controllers.loads_model import stance_loads
    from controllers.stance_feedforward import StanceFeedforward

    plant = _plant((f, f, f, 1.0), payload)
    model = loads.controller_load_model(PARAMS, "wall", payload)
    kp = np.array([ACT.kp, ACT.kp, ACT.kp, ACT.cup_kp]) * np.array([f, f, f, 1.0])
    ctrl = StanceFeedforward(_Still(), model, kp) if feedforward else _Still()
    for k in range(60):
        plant.apply(k * 0.01, ctrl.act(_Seen(plant)))
    seen = _Seen(plant)
    tau = stance_loads(model, seen.q, float(seen.pose[2]), np.ones(6, dtype=bool)).torque
    return seen.q[:, :3], (tau / kp)[:, :3]


def test_the_feedforward_takes_the_gravity_sag_out_of_compliant_stance_servos():
    """A position servo of gain kp holding a static torque tau sits at q_t - tau / kp:
    under a 5 kg payload, standing at home (targets 0) with stance servos at 0.3 kp, the
    joints sag by the model's torques over the stance gain (up to the six-cup stance's
    internal forces, which no split knows). With the targets leading by tau / kp the
    servos carry the torques at the commanded posture: the joints stay near 0."""
    q, sag = _home_posture(0.3, feedforward=False)

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))

    assert rms(sag) > 0.004  # [rad] a sag worth measuring (about 0.006)
    assert rms(q + sag) < 0.35 * rms(sag)  # q = -tau / kp
    q_ff, sag_ff = _home_posture(0.3, feedforward=True)
    assert rms(sag_ff) == pytest.approx(rms(sag), rel=0.05)  # the same load
    assert rms(q_ff) < 0.25 * rms(sag_ff)


def test_stance_feedforward_needs_a_physics_run():
    from welch_sim.exceptions import ScenarioError
    from welch_sim.scenario import scenario_from_dict

    with pytest.raises(ScenarioError, match="controller.stance_feedforward: needs run.mode"):
        scenario_from_dict(
            {
                "run": {"mode": "kinematic"},
                "reference": {"type": "paper"},
                "controller": {"stance_feedforward": True},
            },
            source="s.toml",
        )


def test_the_load_constraints_keep_the_cups_where_the_free_run_loses_them(monkeypatch):
    """The short version of the slow claim test below: the first 6 s of
    scenarios/wall_payload_compliant.toml. Without the load constraints the run loses its
    first cup at 3.6 s and falls at 4.4 s (docs/loads.md, "Load constraints"); with them
    (the shipped file) no cup detaches, no joint leaves its range and the robot stands
    at 6 s. The constrained MPC costs ~40 ms a step: the test takes 25-40 s on the
    loaded 2-core machine.

    The free run's detachments also check their events (with the list cut at two): one
    per cup lost, at a tick that counted one, naming a leg whose cup was commanded on,
    then one line for the rest; the CLI's reason names the first, which
    ``first_cup_detachment`` gives as numbers."""
    import welch_sim.runner as runner
    from welch_sim.app import unsafe_reasons
    from welch_sim.metrics import summarize

    monkeypatch.setattr(runner, "DETACHMENT_EVENTS", 2)
    r_free = _compliant_run(6.0, load_constraints=False)
    free = summarize(r_free)
    assert free["stance_feedforward"] is True and free["payload_kg"] == 12.5
    assert free["fell"] or free["cup_detachments"] > 0
    lost = [e for e in free["events"] if e["what"].endswith("cup detached during stance")]
    assert free["cup_detachments"] > 2 and len(lost) == 2
    for e in lost:
        (k,) = np.flatnonzero(np.isclose(r_free.t, e["t"]))
        leg = int(e["what"].split(":")[0].removeprefix("leg "))
        assert r_free.detached[k] > 0 and r_free.suction[k, leg - 1] > 0.5
    assert lost[0]["t"] <= lost[1]["t"]
    assert sum("further cup detachments" in e["what"] for e in free["events"]) == 1
    first = lost[0]["what"].split(":")[0]
    assert any(f"(first: {first} at {lost[0]['t']:.2f} s)" in w for w in unsafe_reasons(free))
    # the structured first detachment: the record's first tick that counted one
    k0 = int(np.flatnonzero(r_free.detached > 0)[0])
    assert free["first_cup_detachment"] == {"t": float(r_free.t[k0]), "leg": int(first[4:])}
    held = summarize(_compliant_run(6.0))
    assert held["load_constraints"] is True and held["duration_s"] == pytest.approx(6.0)
    assert held["cup_detachments"] == 0 and held["joint_limit_violations"] == 0
    assert held["first_cup_detachment"] is None
    assert not held["fell"]
    assert held["stance_feedforward_skipped"] == 0


@pytest.mark.slow
def test_the_load_constraints_hold_12_5_kg_over_the_stance_feedforward(tmp_path, capsys):
    """The full claim (docs/loads.md, "Load constraints"): scenarios/wall_payload_compliant.toml
    holds 12.5 kg on the wall for 20 s (exit 0: no fall, no detachment, no joint-limit
    violation, MPC fallbacks within the allowed share), and the same run without the
    load constraints does not (exit 3). Short versions: the first 6 s of both
    (test_the_load_constraints_keep_the_cups_where_the_free_run_loses_them) and the
    mechanism's tests above."""
    import json
    from pathlib import Path

    from welch_sim.cli import main

    src = Path(__file__).resolve().parents[2] / "scenarios" / "wall_payload_compliant.toml"
    text = src.read_text()
    assert "load_constraints = true" in text
    flags = ["--no-video", "--no-plots", "--quiet"]
    assert main(["run", str(src), "--out", str(tmp_path / "held"), *flags]) == 0
    summary = json.loads((tmp_path / "held" / "summary.json").read_text())
    assert summary["payload_kg"] == 12.5 and summary["stance_feedforward"] is True
    assert summary["cup_detachments"] == 0 and summary["joint_limit_violations"] == 0
    assert not summary["fell"]
    free = tmp_path / "free.toml"
    free.write_text(text.replace("load_constraints = true", "load_constraints = false"))
    assert main(["run", str(free), "--out", str(tmp_path / "free"), *flags]) == 3
    err = capsys.readouterr().err
    assert "fell" in err or "detachment" in err


def _compliant_run(duration: float, **controller):
    """``scenarios/wall_payload_compliant.toml`` for ``duration`` s with ``controller``
    overrides, through :func:`welch_sim.runner.run_loop`."""
    from welch_sim.runner import run_loop
    from welch_sim.scenario import load_scenario, with_overrides

    s = with_overrides(
        load_scenario("wall_payload_compliant"), run={"duration": duration}, controller=controller
    )
    return run_loop(s)


def _stance_ticks(r) -> int:
    """Ticks with three or more cups commanded on (in these short runs on the wall every
    cup commanded on touches: no detachment)."""
    assert r.detached.sum() == 0
    return int(((np.asarray(r.suction) > 0.5).sum(axis=1) >= 3).sum())


@pytest.mark.parametrize("failure", ["raises", "non-finite"])
def test_a_failing_load_model_skips_the_feedforward_and_says_so(monkeypatch, failure):
    """Where the load model raises or returns non-finite torques the feedforward sends
    the targets as they are: the run is the one without the feedforward to the bit (no
    NaN reaches a servo), summary.json counts every stance tick as skipped and none as
    applied, and the events name the first skip once."""
    import controllers.stance_feedforward as sff
    from controllers.loads_model import LoadModelError
    from welch_sim.metrics import summarize

    off = _compliant_run(0.4, load_constraints=False, stance_feedforward=False)
    m_off = summarize(off)
    assert m_off["stance_feedforward_ticks"] is None
    assert m_off["stance_feedforward_skipped"] is None

    real = sff.stance_loads

    def broken(model, q, theta, stance):
        if failure == "raises":
            raise LoadModelError("injected")
        good = real(model, q, theta, stance)
        return dataclasses.replace(good, torque=np.full_like(good.torque, np.nan))

    monkeypatch.setattr(sff, "stance_loads", broken)
    r = _compliant_run(0.4, load_constraints=False)
    m = summarize(r)
    assert np.all(np.isfinite(r.q_cmd))
    assert np.array_equal(r.q_cmd, off.q_cmd)  # the unshifted targets
    assert np.array_equal(r.pose, off.pose)
    assert m["stance_feedforward_ticks"] == 0
    assert m["stance_feedforward_skipped"] == _stance_ticks(r) > 0
    logged = [e for e in m["events"] if "stance feedforward skipped" in e["what"]]
    assert len(logged) == 1 and logged[0]["t"] == pytest.approx(r.t[0])
    why = "injected" if failure == "raises" else "not finite"
    assert why in logged[0]["what"]


def test_the_feedforward_counts_its_ticks():
    """With a working load model every tick of three or more held cups is led and none
    skipped; the targets differ from the run without the feedforward."""
    from welch_sim.metrics import summarize

    r = _compliant_run(0.3, load_constraints=False)
    m = summarize(r)
    assert m["stance_feedforward_skipped"] == 0
    assert m["stance_feedforward_ticks"] == _stance_ticks(r) > 0
    off = _compliant_run(0.3, load_constraints=False, stance_feedforward=False)
    assert np.abs(r.q_cmd - off.q_cmd).max() > 1e-3  # [rad]
    assert not any("stance feedforward" in e["what"] for e in m["events"])


class _Restarting:
    """Home targets with the cups of ``suction[k]`` on at tick k; from the second tick on
    each action restarts the servos' ramp from the targets of the tick before
    (``q_from``), as the gait does at a stride period's start."""

    name = "restarting"

    def __init__(self, suction):
        self.suction = [np.asarray(x, dtype=float) for x in suction]
        self.last = None
        self.k = 0

    def reset(self, observation, task):
        self.last, self.k = None, 0

    def act(self, observation):
        q = np.full((6, 4), 0.05)
        q_from = None if self.last is None else self.last.copy()
        self.last = q
        suction = self.suction[min(self.k, len(self.suction) - 1)]
        self.k += 1
        return Action(q=q, suction=suction, q_from=q_from)


@pytest.mark.parametrize("second", ["same stance", "tripod A alone"])
def test_a_restarted_ramp_starts_from_the_targets_sent_last(second):
    """The feedforward leads a restarted ramp's start (``q_from``) by the lead of the
    targets sent the tick before: where the inner controller restarts from the targets it
    sent last, the servos restart from exactly what they were last sent, as an
    unrestarted ramp does, also where the stance set changes between the two ticks (six
    cups, then tripod A's three: the legs that lift restart from their led targets, the
    three that stand from the six-cup lead, not the three-cup one). On the wall under
    5 kg: the first tick's targets lead by the model's six-cup torques over the stance
    gains; the second tick's by the torques of its own stance set."""
    from controllers.loads_model import stance_loads
    from controllers.stance_feedforward import StanceFeedforward

    plant = _plant((0.7, 0.7, 0.7, 1.0), 5.0)
    model = loads.controller_load_model(PARAMS, "wall", 5.0)
    kp = np.array([ACT.kp, ACT.kp, ACT.kp, ACT.cup_kp]) * np.array([0.7, 0.7, 0.7, 1.0])
    tripod_a = np.array([1, 0, 1, 0, 1, 0], dtype=float)
    suction2 = np.ones(6) if second == "same stance" else tripod_a
    ctrl = StanceFeedforward(_Restarting([np.ones(6), suction2]), model, kp)
    seen = _Seen(plant)
    first = ctrl.act(seen)
    later = ctrl.act(seen)
    q, theta = seen.q, float(seen.pose[2])
    tau6 = stance_loads(model, q, theta, np.ones(6, dtype=bool)).torque
    assert np.abs(tau6 / kp).max() > 1e-3  # [rad] a lead worth checking
    np.testing.assert_allclose(first.q, 0.05 + tau6 / kp, rtol=0, atol=1e-15)
    assert first.q_from is None
    np.testing.assert_array_equal(later.q_from, first.q)
    stance2 = suction2 > 0.5
    tau2 = stance_loads(model, q, theta, stance2).torque
    want = np.full((6, 4), 0.05)
    want[stance2] += tau2[stance2] / kp
    np.testing.assert_allclose(later.q, want, rtol=0, atol=1e-15)
    if second != "same stance":
        assert np.abs(tau2[stance2] - tau6[stance2]).max() > 0.1  # [N m] the split changed
