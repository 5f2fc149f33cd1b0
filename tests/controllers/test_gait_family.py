"""Gait patterns beyond the tripod: phases, suction, limb rows and their Jacobians."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.feasible import s_l_max_exact
from controllers.gait import STANCE, SWING, Gait, GaitConfig, GaitError
from controllers.gait_pattern import GaitPattern, check_pattern, preset, support_margin
from controllers.geometry import RobotGeometry
from controllers.limb import (
    GaitLimbKernel,
    GaitState,
    PeriodLimbKernel,
    limb_constraints,
    limb_rows,
)
from controllers.mpc import StrideMpc

GEOM = RobotGeometry.from_params()
SHIPPED = ("tripod", "ripple", "wave")
#: Feet in stance at every instant, as the gait family defines it (issue: 3, 4, 5).
STANCE_COUNT = {"tripod": 3, "ripple": 4, "wave": 5}


def swing_on_grid(pat: GaitPattern, n=6000):
    """Legs in swing at n phases, from the definition a_j <= s < a_j + 1 - duty."""
    s = (np.arange(n) + 0.5) / n
    a = np.asarray(pat.offsets)[None, :]
    return (s[:, None] >= a) & (s[:, None] < a + 1.0 - pat.duty)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_stance_count_and_duty(name):
    pat = preset(name)
    sw = swing_on_grid(pat)
    stance = 6 - sw.sum(axis=1)
    assert stance.min() == STANCE_COUNT[name] == pat.stance_count
    assert np.allclose(sw.mean(axis=0), 1.0 - pat.duty, atol=1e-3)  # each leg swings once
    check_pattern(pat)


@pytest.mark.parametrize("name", SHIPPED)
def test_pattern_phases_are_shared_read_only_and_not_pickled(name):
    import pickle

    pat = preset(name)
    beta = pat.duty
    # d_j = a_j + 1 - beta, from the offsets as given
    want = [a + 1.0 - beta for a in pat.offsets]
    np.testing.assert_allclose(pat.touchdown, want, rtol=0, atol=1e-9)
    assert pat.lift.tolist() == list(pat.offsets)
    assert pat.lift is pat.lift and pat.touchdown is pat.touchdown  # computed once
    for v in (pat.lift, pat.touchdown):
        with pytest.raises(ValueError):
            v[0] = 0.25
    copy = pickle.loads(pickle.dumps(pat))
    assert copy == pat and hash(copy) == hash(pat)
    assert "lift" not in copy.__dict__ and "touchdown" not in copy.__dict__
    assert copy.touchdown.tobytes() == pat.touchdown.tobytes()


@pytest.mark.parametrize("name", SHIPPED)
def test_no_two_groups_swing_at_a_switching_instant(name):
    """At each touch-down the next group lifts off exactly then, not 1 ulp later."""
    pat = preset(name)
    for a in pat.lift:
        assert pat.swinging(float(a)).sum() == 6 - STANCE_COUNT[name]


def test_wave_swings_one_leg_at_a_time_in_order():
    sw = swing_on_grid(preset("wave"), n=600)
    assert (sw.sum(axis=1) == 1).all()
    order = [int(np.flatnonzero(row)[0]) for row in sw[50::100]]
    assert order == [0, 1, 2, 3, 4, 5]


def test_ripple_swings_opposite_pairs():
    sw = swing_on_grid(preset("ripple"), n=600)
    for row in sw:
        legs = np.flatnonzero(row)
        assert len(legs) == 2 and legs[1] - legs[0] == 3


def test_support_margin_closed_form():
    ang = np.arange(6) * math.pi / 3
    r = 0.42
    feet = r * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    assert support_margin(feet, (0, 2, 4)) == pytest.approx(r * math.cos(math.pi / 3))
    assert support_margin(feet, (0, 1, 3)) == pytest.approx(0.0, abs=1e-12)  # 1 and 4 opposite
    assert support_margin(feet, (0, 1, 2)) < 0.0
    assert support_margin(feet, range(6)) == pytest.approx(r * math.cos(math.pi / 6))


@pytest.mark.parametrize(
    ("duty", "offsets", "words"),
    [
        (0.4, (0.0, 0.5, 0.0, 0.5, 0.0, 0.5), "offsets[1]"),  # swing past the period end
        (0.5, (0.0, 0.0, 0.0, 0.0, 0.5, 0.5), "only 2 feet"),
        (0.5, (0.0, 0.0, 0.0, 0.5, 0.5, 0.5), "support"),  # legs 4, 5, 6 in a half plane
        (0.5, (0.0, 0.0, 0.5, 0.5, 0.5, 0.0), "support"),
        (1.2, (0.0,) * 6, "duty"),
    ],
)
def test_custom_gait_rejected(duty, offsets, words):
    with pytest.raises(GaitError, match=r".*") as exc:
        GaitConfig(type="custom", duty=duty, offsets=offsets)
    assert words in str(exc.value) and "\n" not in str(exc.value)
    # the key and the rule travel as parts of the error (a scenario names its file
    # before them), and the message is the two joined
    key, rule = exc.value.key, exc.value.rule
    assert key.startswith("gait.") and (words in key or words in rule)
    assert str(exc.value) == f"{key}: {rule}"


@pytest.mark.parametrize(
    ("field", "value", "key"),
    [
        ("lift_height", -0.01, "gait.lift_height"),
        ("lift_speed", 0.0, "gait.lift_speed"),
        ("suction_lead", -1.0, "gait.suction_lead"),
        ("swing_frame", "moon", "gait.swing_frame"),
        ("landing_hold", math.nan, "gait.landing_hold"),
        ("switch", ((1.0, "gallop"),), "gait.switch[0].type"),
    ],
)
def test_a_gait_config_error_names_its_key(field, value, key):
    with pytest.raises(GaitError) as exc:
        GaitConfig(**{field: value})
    assert exc.value.key == key
    assert str(exc.value) == f"{key}: {exc.value.rule}"
    shown = value[0][1] if field == "switch" else value  # the value the rule names
    assert repr(shown) in exc.value.rule


def test_custom_gait_accepted_and_preset_keys_checked():
    cfg = GaitConfig(type="custom", duty=0.75, offsets=(0.0, 0.25, 0.0, 0.25, 0.0, 0.25))
    assert cfg.pattern.stance_count == 3  # a slow tripod: both tripods stand in between
    with pytest.raises(GaitError, match="custom"):
        GaitConfig(type="wave", duty=0.8)
    with pytest.raises(GaitError, match="custom"):
        GaitConfig(type="custom", duty=0.8)


def run_gait(name, times, strides, period=1.2, start=(0.3, -0.2, 0.4), config=None):
    cfg = config if config is not None else GaitConfig(type=name)
    gait = Gait(GEOM, cfg)
    gait.start_period(0.0, period, start)
    return gait, [gait.step(t, u) for t, u in zip(times, strides, strict=True)]


@pytest.mark.parametrize("name", SHIPPED)
def test_suction_schedule(name):
    """Engaged through stance, off before lift-off, on again before touch-down, and at
    least the gait's stance count engaged at every instant."""
    cfg = GaitConfig(type=name)
    pat = cfg.pattern
    T = 1.2
    times = np.arange(0.0, T, 0.001)
    _, cmds = run_gait(name, times, [np.array([0.1, 0.2, 0.05])] * len(times), period=T)
    suction = np.array([c.suction for c in cmds])
    phase = np.array([c.phase for c in cmds])
    assert (suction.sum(axis=1) >= STANCE_COUNT[name]).all()
    a = np.asarray(pat.offsets) * T
    d = a + (1.0 - pat.duty) * T
    for j in range(6):
        sw = (times >= a[j]) & (times < d[j])
        assert (phase[sw, j] == SWING).all() and (phase[~sw, j] == STANCE).all()
        before_lift = (times < a[j] - cfg.suction_lead) | (times >= d[j])
        before_lift &= times < a[j] + T - cfg.suction_lead
        assert (suction[before_lift & ~sw, j] == 1.0).all()  # stance: engaged
        released = (times >= a[j] - cfg.suction_lead) & (times < d[j] - cfg.suction_engage)
        assert (suction[released, j] == 0.0).all()  # off from before lift-off
        late = (times >= d[j] - cfg.suction_engage) & (times < d[j])
        assert late.any() and (suction[late, j] == 1.0).all()  # on before touch-down


def rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def seen_from(pose, foot_xy, j):
    """Stretch and yaw of leg j with its foot at ``foot_xy`` (plane) seen from ``pose``."""
    rel = rot(pose[2]).T @ (np.asarray(foot_xy) - pose[:2]) - GEOM.hip_in_body[j, :2]
    q1 = math.atan2(rel[1], rel[0]) - GEOM.alpha[j]
    return math.hypot(rel[0], rel[1]), (q1 + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("name", SHIPPED)
def test_rows_are_the_configurations_the_gait_makes(name):
    """Each row equals the IK's stretch and yaw at that leg's own lift-off or touch-down.

    The stride changes before ``t_c`` (so latched footholds are off nominal), then stays
    u2 to the end; the kernel from the gait's state at ``t_c`` predicts, for u2, the
    configurations the gait then produces at the legs' events after ``t_c``.
    """
    from welch_sim.monitor import horizontal_stretch

    T = 1.0
    pat = preset(name)
    u1, u2 = np.array([0.12, 0.3, 0.1]), np.array([0.14, 0.5, 0.05])
    gait = Gait(GEOM, GaitConfig(type=name))
    gait.start_period(0.0, T, (0.3, -0.2, 0.4))
    t_c = 0.25
    for t in np.arange(0.0, t_c, 0.01):
        gait.step(float(t), u1 if t < 0.12 else u2)
    kernel = GaitLimbKernel(GEOM, gait.gait_state(t_c))
    rows = kernel.values(u2)
    m = len(kernel.legs)
    a, d = pat.lift * T, pat.touchdown * T
    _, kinds = limb_rows(pat)
    checked = 0
    for r, j in enumerate(kernel.legs):
        lift_row = kinds[r] == 0
        t_ev = a[j] if lift_row else d[j] - 1e-9
        if t_ev <= t_c:
            continue  # already happened: the row is the constant that follows
        cmd = gait_copy_step(name, u1, u2, t_c, t_ev, T)
        ls = horizontal_stretch(cmd.q, GEOM)[j]
        assert ls == pytest.approx(rows[r], abs=1e-6), (name, j, lift_row)
        assert cmd.q[j, 0] == pytest.approx(rows[m + r], abs=1e-6)
        checked += 1
    assert checked >= 3


def gait_copy_step(name, u1, u2, t_c, t_ev, T):
    gait = Gait(GEOM, GaitConfig(type=name))
    gait.start_period(0.0, T, (0.3, -0.2, 0.4))
    for t in np.arange(0.0, t_c, 0.01):
        gait.step(float(t), u1 if t < 0.12 else u2)
    for t in np.arange(t_c, t_ev, 0.01):
        gait.step(float(t), u2)
    return gait.step(float(t_ev), u2)


def random_gait_state(pat, seed):
    rng = np.random.default_rng(seed)
    g = float(rng.uniform(0, 1))
    return GaitState(
        gamma=g,
        body=rng.normal(0, [0.05, 0.05, 0.1]),
        footholds=GEOM.nominal_foot_in_body[:, :2] + rng.normal(0, 0.02, (6, 2)),
        pattern=pat,
        lifted=pat.lift <= g,
        landed=(pat.touchdown <= g) & (rng.uniform(size=6) < 0.8),
    )


def brute_rows(state, u):
    """The rows as :class:`GaitLimbKernel` defines them, from poses and points."""
    pat = state.pattern
    p0 = GEOM.nominal_foot_in_body[:, :2]
    s_l, psi, s_z = u
    b, g = state.body, state.gamma

    def body(G):  # Eq. 3 for a constant stride: a straight line from b at g
        phi = psi + b[2] - g * s_z
        return b + (G - g) * np.array([s_l * math.cos(phi), s_l * math.sin(phi), s_z])

    end = body(1.0)
    ls, q1 = [], []
    for j in range(6):
        a, d = pat.lift[j], pat.touchdown[j]
        events = []
        if a > 0.0:
            if state.lifted[j]:
                events.append((np.zeros(3), p0[j]))
            else:
                events.append((body(a), state.footholds[j]))
        if d < 1.0 - 1e-12:
            if state.landed[j]:
                events.append((end, state.footholds[j]))
            else:
                events.append((body(max(g, d)), end[:2] + rot(end[2]) @ p0[j]))
        for pose, foot in events:
            lj, qj = seen_from(pose, foot, j)
            ls.append(lj)
            q1.append(qj)
    return np.array(ls + q1)


strides = st.tuples(st.floats(0.0, 0.3), st.floats(-math.pi, math.pi), st.floats(-0.6, 0.6))


@pytest.mark.parametrize("name", SHIPPED)
@settings(max_examples=30, deadline=None)
@given(u=strides, seed=st.integers(0, 2**31 - 1))
def test_rows_match_poses_and_points(name, u, seed):
    state = random_gait_state(preset(name), seed)
    g = GaitLimbKernel(GEOM, state).values(np.array(u))
    ref = brute_rows(state, u)
    n = len(ref) // 2
    dq = (g[n:] - ref[n:] + np.pi) % (2 * np.pi) - np.pi
    assert np.allclose(g[:n], ref[:n], atol=1e-12) and np.allclose(dq, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", SHIPPED)
@settings(max_examples=30, deadline=None)
@given(u=strides, seed=st.integers(0, 2**31 - 1))
def test_jacobian_matches_finite_differences(name, u, seed):
    k = GaitLimbKernel(GEOM, random_gait_state(preset(name), seed))
    u = np.array(u)
    _, jac = k.with_jacobian(u)
    h = 1e-6
    fd = np.zeros_like(jac)
    n = k.n_rows // 2
    for c in range(3):
        e = np.zeros(3)
        e[c] = h
        diff = k.values(u + e) - k.values(u - e)
        diff[n:] = (diff[n:] + np.pi) % (2 * np.pi) - np.pi
        fd[:, c] = diff / (2 * h)
    assert np.allclose(jac, fd, atol=1e-6)


def test_row_counts():
    # lift-off rows for a_j > 0, touch-down rows for d_j < 1: 6, 8, 10 events
    assert [GaitLimbKernel.period_start(GEOM, preset(n)).n_rows for n in SHIPPED] == [12, 16, 20]


@settings(max_examples=40, deadline=None)
@given(u=strides)
def test_tripod_general_path_equals_the_papers_at_a_period_start(u):
    g, jac = GaitLimbKernel.period_start(GEOM, preset("tripod")).with_jacobian(np.array(u))
    ref, jref = limb_constraints(np.array(u), GEOM)
    assert np.max(np.abs(g[:6] - ref[:6])) <= 1e-12
    assert np.max(np.abs((g[6:] - ref[6:] + np.pi) % (2 * np.pi) - np.pi)) <= 1e-12
    assert np.max(np.abs(jac - jref)) <= 1e-9


def test_tripod_general_path_equals_the_tripod_kernel_along_a_period():
    """The pattern form (gait_state) and the tripod's (limb_state) give the same rows."""
    gait = Gait(GEOM)
    gait.start_period(0.0, 1.0, (0.3, -0.2, 0.4))
    rng = np.random.default_rng(3)
    worst = 0.0
    for k in range(100):
        t = k * 0.01
        u = np.array([0.2, 0.3, 0.1]) + rng.normal(0, 0.01, 3)
        ua = rng.uniform([0, -3, -0.5], [0.3, 3, 0.5], (8, 3))
        a = GaitLimbKernel(GEOM, gait.gait_state(t)).with_jacobian(ua)
        b = PeriodLimbKernel(GEOM, gait.limb_state(t)).with_jacobian(ua)
        worst = max(worst, np.max(np.abs(a[0] - b[0])), np.max(np.abs(a[1] - b[1])))
        gait.step(t, u)
    assert worst <= 1e-12


@pytest.mark.parametrize("name", ("ripple", "wave"))
def test_mpc_keeps_the_gaits_rows_feasible(name):
    """The MPC with a gait's rows returns strides that meet them (nonlinear check)."""
    pat = preset(name)
    kernel = GaitLimbKernel.period_start(GEOM, pat)
    mpc = StrideMpc(GEOM, limb=kernel)
    lo, hi = mpc._row_lo, mpc._row_hi
    s_max = float(s_l_max_exact(0.0, 0.0, GEOM, mpc.limb_bounds, pat))
    u_ref = np.array([s_max - 0.001, 0.0, 0.0])  # 1 mm inside; the error asks for more
    res = mpc.step(np.array([-0.5, 0.0, 0.0]), np.zeros(3), u_ref, 0.0, 1.0, np.zeros(3))
    g = kernel.values(res.u)
    assert not res.fallback
    assert (g >= lo - 1e-6).all() and (g <= hi + 1e-6).all()
    assert (g >= hi - 1e-5).any()  # a stretch at its bound: the constraint did act
    free = StrideMpc(GEOM, dataclasses.replace(mpc.config, limb_constraints=False), limb=kernel)
    res_free = free.step(np.array([-0.5, 0.0, 0.0]), np.zeros(3), u_ref, 0.0, 1.0, np.zeros(3))
    assert (kernel.values(res_free.u) > hi + 1e-4).any()  # without the rows it goes beyond


@pytest.mark.parametrize("name", SHIPPED)
@settings(max_examples=30, deadline=None)
@given(u=strides)
def test_period_start_rows_are_the_generalised_eq8(name, u):
    """At a period start: lift-off p_f = e^{-i a S_z} p0 - a S_l e^{i(Psi - a S_z)},
    touch-down p_f = e^{i c S_z} p0 + c S_l e^{i(Psi - d S_z)}, c = 1 - d (gait_pattern.py)."""
    import cmath

    pat = preset(name)
    k = GaitLimbKernel.period_start(GEOM, pat)
    s_l, psi, s_z = u
    legs, kinds = limb_rows(pat)
    g = k.values(np.array(u))
    n = len(legs)
    for r, (j, kind) in enumerate(zip(legs, kinds, strict=True)):
        p0 = complex(*GEOM.nominal_foot_in_body[j, :2])
        if kind == 0:
            a = pat.lift[j]
            pf = cmath.exp(-1j * a * s_z) * p0 - a * s_l * cmath.exp(1j * (psi - a * s_z))
        else:
            d = pat.touchdown[j]
            c = 1.0 - d
            pf = cmath.exp(1j * c * s_z) * p0 + c * s_l * cmath.exp(1j * (psi - d * s_z))
        v = pf - complex(*GEOM.hip_in_body[j, :2])
        assert g[r] == pytest.approx(abs(v), abs=1e-12)
        dq = cmath.phase(v) - GEOM.alpha[j] - g[n + r]
        assert abs((dq + math.pi) % (2 * math.pi) - math.pi) <= 1e-12


@pytest.mark.parametrize(("name", "period"), [("tripod", 0.5), ("ripple", 0.4), ("wave", 0.33)])
def test_swing_lift_bounded_by_lift_speed(name, period):
    """A swing of T_sw = (1 - duty) T lifts by min(lift_height, lift_speed T_sw / pi): the
    cosine lift h (1 - cos(2 pi s)) / 2 peaks at speed pi h / T_sw. Sampled over the swing
    of leg 1 (lifts at the period start in every shipped gait), the height peaks at that
    value and its finite-difference speed stays within lift_speed; the tripod at the
    paper's shortest period (T_sp = 0.5 s) keeps the full lift_height."""
    cfg = GaitConfig(type=name)
    gait = Gait(GEOM, cfg)
    gait.start_period(0.0, period, np.zeros(3))
    t_sw = (1.0 - cfg.pattern.duty) * period
    expected = min(cfg.lift_height, cfg.lift_speed * t_sw / math.pi)
    t = np.linspace(0.0, t_sw, 2001)
    z = np.array([gait.step(float(tt), (0.1, 0.0, 0.0)).feet_world[0, 2] for tt in t])
    assert z.max() == pytest.approx(expected, rel=1e-5)
    speed = np.abs(np.diff(z)) / np.diff(t)
    assert speed.max() <= cfg.lift_speed * (1.0 + 1e-4)
    if name == "tripod":
        assert z.max() == pytest.approx(cfg.lift_height, rel=1e-5)  # bound inactive
    else:
        assert z.max() < cfg.lift_height  # these swings are short enough to be bounded


def test_lift_speed_inf_keeps_the_fixed_lift_and_bad_values_rejected():
    gait = Gait(GEOM, GaitConfig(type="wave", lift_speed=math.inf))
    gait.start_period(0.0, 0.33, np.zeros(3))
    z = [
        gait.step(float(tt), (0.1, 0.0, 0.0)).feet_world[0, 2] for tt in np.linspace(0, 0.055, 201)
    ]
    assert max(z) == pytest.approx(GaitConfig().lift_height, rel=1e-4)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(GaitError, match="lift_speed"):
            GaitConfig(lift_speed=bad)
