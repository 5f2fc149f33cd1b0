"""Feasible region of the stride (Fig. 3) and the reference stride length (Eq. 16).

The expectations come from constructions written here: the semi-period feet from the
homogeneous transforms of Eq. 6-7, and S_l,max as the first exit of each foot's
straight-line path from its disc (Eq. 10) and wedge (Eq. 11) in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from controllers.feasible import FeasibleRegion
from controllers.geometry import RobotGeometry
from controllers.limb import LimbBounds

GEOM = RobotGeometry.from_params()


def trans_rot(x, y, th):
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def feet_semi_period(u, geom=GEOM):
    """Horizontal feet in {O_m} from Eq. 6 (stance) and Eq. 7 (swing), shape (6, 2)."""
    s_l, psi, s_z = u
    t_sm = trans_rot(s_l / 2 * math.cos(psi), s_l / 2 * math.sin(psi), s_z / 2)
    t_se = trans_rot(s_l * math.cos(psi), s_l * math.sin(psi), s_z)
    out = []
    for j in range(6):
        p0 = np.append(geom.nominal_foot_in_body[j], 1.0)
        if j in (0, 2, 4):  # swing tripod at the semi-period
            p = np.linalg.inv(t_sm) @ t_se @ p0
        else:
            p = np.linalg.inv(t_sm) @ p0
        out.append(p[:2])
    return np.array(out)


def satisfies_10_11(u, smax, qlo, qhi, geom=GEOM):
    """Eq. 10-11 by direct evaluation of the brute-force feet."""
    d = feet_semi_period(u, geom) - geom.hip_in_body[:, :2]
    ls = np.hypot(d[:, 0], d[:, 1])
    q1 = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - geom.alpha)))
    return bool(np.all(ls <= smax) and np.all(q1 >= qlo) and np.all(q1 <= qhi))


def s_l_max_closed_form(psi, s_z, smax, qlo, qhi, geom=GEOM):
    """First exit of the feet's straight paths (affine in S_l) from disc and wedge."""
    a = feet_semi_period((0.0, psi, s_z), geom) - geom.hip_in_body[:, :2]
    b = feet_semi_period((1.0, psi, s_z), geom) - geom.hip_in_body[:, :2] - a
    best = np.inf
    for j in range(6):
        aa, bb = a[j], b[j]
        ab, a2, b2 = aa @ bb, aa @ aa, bb @ bb
        disc = ab * ab - b2 * (a2 - smax**2)
        if a2 > smax**2 + 1e-15:
            return 0.0
        best = min(best, (-ab + math.sqrt(max(disc, 0.0))) / b2)
        alpha = geom.alpha[j]
        n_lo = np.array([-math.sin(alpha + qlo), math.cos(alpha + qlo)])
        n_hi = np.array([math.sin(alpha + qhi), -math.cos(alpha + qhi)])
        for n in (n_lo, n_hi):
            if n @ aa < -1e-15:
                return 0.0
            if n @ bb < 0.0:
                best = min(best, -(n @ aa) / (n @ bb))
    return best


SMAX, QLO, QHI = GEOM.s_hor_max, GEOM.joint_lower[0], GEOM.joint_upper[0]


@pytest.fixture(scope="module")
def region():
    return FeasibleRegion.compute(GEOM)


def test_s_hor_max_matches_the_closed_form_and_the_leg_fk():
    q3max = GEOM.joint_upper[2]
    closed = GEOM.l1 + math.sqrt(GEOM.l2**2 + 2 * GEOM.l2 * GEOM.l3 * math.sin(q3max))
    assert GEOM.s_hor_max == pytest.approx(closed, rel=1e-12)
    assert GEOM.s_hor_max == pytest.approx(0.354, abs=5e-4)  # "approx 0.35" (Sec. 5.1)
    # Independently: the largest horizontal reach of the leg FK with the cup vertical at
    # the nominal depth, over the knee range (q2 solved for the depth).
    best = 0.0
    for q3 in np.linspace(GEOM.joint_lower[2], GEOM.joint_upper[2], 401):

        def depth(q2, q3=q3):
            q = np.array([0.0, q2, q3, -(q2 + q3)])
            return GEOM.leg_plane_fk(q)[1] + GEOM.height

        q2s = np.linspace(GEOM.joint_lower[1], GEOM.joint_upper[1], 721)
        vals = np.array([depth(v) for v in q2s])
        for k in np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]:
            q2 = brentq(depth, q2s[k], q2s[k + 1], xtol=1e-14)
            rho = GEOM.leg_plane_fk(np.array([0.0, q2, q3, -(q2 + q3)]))[0]
            best = max(best, float(rho))
    assert best == pytest.approx(GEOM.s_hor_max, abs=1e-9)


def test_grid_nodes_match_the_closed_form(region):
    rng = np.random.default_rng(1)
    for _ in range(60):
        i, k = rng.integers(region.psi.size), rng.integers(region.s_z.size)
        expect = s_l_max_closed_form(region.psi[i], region.s_z[k], SMAX, QLO, QHI)
        assert region.s_l_max_grid[i, k] == pytest.approx(expect, abs=1e-8)
        assert region.s_l_max(region.psi[i], region.s_z[k]) == pytest.approx(expect, abs=1e-8)


def test_exact_query_matches_closed_form_off_grid(region):
    rng = np.random.default_rng(2)
    psi = rng.uniform(-4.0, 4.0, 40)  # outside [-pi, pi) too: wrapped
    s_z = rng.uniform(*region.sz_range, 40)
    got = region.s_l_max(psi, s_z, exact=True)
    expect = [s_l_max_closed_form(p, z, SMAX, QLO, QHI) for p, z in zip(psi, s_z, strict=True)]
    np.testing.assert_allclose(got, expect, atol=1e-8)
    # the interpolated grid is close (kinks make it inexact between nodes)
    np.testing.assert_allclose(region.s_l_max(psi, s_z), expect, atol=1e-2)


def test_points_just_inside_satisfy_and_just_outside_violate_10_11(region):
    rng = np.random.default_rng(3)
    n_checked = 0
    for _ in range(40):
        psi, s_z = rng.uniform(-np.pi, np.pi), rng.uniform(*region.sz_range)
        s = float(region.s_l_max(psi, s_z, exact=True))
        if s < 1e-5:
            continue
        assert satisfies_10_11((s - 1e-6, psi, s_z), SMAX, QLO, QHI)
        assert satisfies_10_11((0.5 * s, psi, s_z), SMAX, QLO, QHI)
        assert not satisfies_10_11((s + 1e-6, psi, s_z), SMAX, QLO, QHI)
        n_checked += 1
    assert n_checked >= 30


def test_sz_extent_of_d(region):
    lo, hi = region.sz_range
    assert lo < 0.0 < hi
    for psi in (0.0, 1.0, -2.5):
        assert satisfies_10_11((0.0, psi, hi - 1e-7), SMAX, QLO, QHI)
        assert satisfies_10_11((0.0, psi, lo + 1e-7), SMAX, QLO, QHI)
        assert not satisfies_10_11((0.0, psi, hi + 1e-7), SMAX, QLO, QHI)
        assert not satisfies_10_11((0.0, psi, lo - 1e-7), SMAX, QLO, QHI)
    assert region.s_l_max(0.3, hi + 0.01) == 0.0
    assert region.s_l_max(0.3, lo - 0.01, exact=True) == 0.0


def test_mirror_symmetry_for_legs_symmetric_about_x():
    # Leg 1 at azimuth 0: both tripods are symmetric about the body x axis, hence
    # S_l,max(Psi, S_z) = S_l,max(-Psi, -S_z).
    assert GEOM.leg1_azimuth == 0.0
    region = FeasibleRegion.compute(GEOM)
    rng = np.random.default_rng(4)
    psi, s_z = rng.uniform(-np.pi, np.pi, 30), rng.uniform(*region.sz_range, 30)
    np.testing.assert_allclose(
        region.s_l_max(psi, s_z, exact=True), region.s_l_max(-psi, -s_z, exact=True), atol=1e-8
    )
    assert region.sz_range[0] == pytest.approx(-region.sz_range[1], abs=1e-9)


def _fine_mean(lo, hi, smax, n_psi=240, n_sz=161):
    psi = -np.pi + 2 * np.pi * (np.arange(n_psi) + 0.5) / n_psi
    s_z = lo + (hi - lo) * (np.arange(n_sz) + 0.5) / n_sz  # midpoint rule
    vals = [[s_l_max_closed_form(p, z, smax, QLO, QHI) for z in s_z] for p in psi]
    return float(np.mean(vals))


def test_mean_stride_is_the_integral_mean_over_d(region):
    expect = _fine_mean(*region.sz_range, SMAX, n_psi=120, n_sz=61)
    assert region.mean_stride == pytest.approx(expect, abs=1e-3)
    assert 0.0 < region.mean_stride < float(region.s_l_max_grid.max()) <= 2 * SMAX


def test_tighter_stretch_bound_shrinks_the_region():
    tight = LimbBounds.from_geometry(GEOM, stretch_max=GEOM.s_hor_max - 0.02)
    base = FeasibleRegion.compute(GEOM)
    small = FeasibleRegion.compute(GEOM, tight, n_psi=60, n_sz=41)
    assert small.mean_stride < base.mean_stride
    i, k = 7, 20
    expect = s_l_max_closed_form(small.psi[i], small.s_z[k], GEOM.s_hor_max - 0.02, QLO, QHI)
    assert small.s_l_max_grid[i, k] == pytest.approx(expect, abs=1e-8)


def test_compute_is_cached():
    assert FeasibleRegion.compute(GEOM) is FeasibleRegion.compute(GEOM)
