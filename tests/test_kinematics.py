"""Kinematics of the head-head B/C machine (SPEC 2; paper eq 5-11 and section 5.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laserpose.core.kinematics import forward, inverse, pivot
from laserpose.errors import PointError

RAD = np.radians


def run_inverse(machine, xyz, axis, group=None):
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    axis = np.asarray(axis, dtype=float).reshape(-1, 3)
    if group is None:
        group = np.zeros(len(xyz), dtype=np.int64)
    return inverse(xyz, axis, np.asarray(group), machine.l1_mm, machine.l2_mm, machine.x_mm, machine.y_mm,
                   machine.z_mm, tuple(RAD(machine.b_deg)), tuple(RAD(machine.c_deg)),
                   RAD(machine.singular_tol_deg))


def cands_of(c, p):
    s = c.of(p)
    return np.column_stack([c.b[s], c.c[s], c.x[s], c.y[s], c.z[s]])


def assert_limits(machine, cand):
    b, cc, x, y, z = cand.T
    blo, bhi = RAD(machine.b_deg)
    clo, chi = RAD(machine.c_deg)
    assert np.all(b >= blo - 1e-9) and np.all(b <= bhi + 1e-9)
    assert np.all(cc >= clo - 1e-9) and np.all(cc <= chi + 1e-9)
    for v, (lo, hi) in ((x, machine.x_mm), (y, machine.y_mm), (z, machine.z_mm)):
        assert np.all(v >= lo - 1e-6) and np.all(v <= hi + 1e-6)


def assert_canonical(cand):
    """B descending, then C ascending."""
    for (b0, c0), (b1, c1) in zip(cand[:-1, :2], cand[1:, :2]):
        assert b0 > b1 or (b0 == b1 and c0 < c1), cand[:, :2]


def assert_reproduces(machine, cand, xyz, axis, tip_tol=1e-9, axis_tol=1e-12):
    tip, ax = forward(cand[:, 2], cand[:, 3], cand[:, 4], cand[:, 0], cand[:, 1], machine.l1_mm, machine.l2_mm)
    assert np.max(np.abs(tip - np.asarray(xyz))) <= tip_tol
    assert np.max(np.abs(ax - np.asarray(axis))) <= axis_tol


# ----------------------------------------------------------------------------------------------
# The paper's own numbers (section 5.2, point 43)

def test_paper_point_43_has_the_four_published_candidates(esamo):
    axis = ref.axis_of(7.41, 0.12)                 # the tool axis of (B, C) = (7.41, 0.12) deg
    xyz = ref.CENTER
    c = run_inverse(esamo, xyz, axis)
    got = np.degrees(cands_of(c, 0)[:, :2])
    want = np.array([(7.41, -359.88), (7.41, 0.12), (-7.41, -179.88), (-7.41, 180.12)])  # canonical order
    assert got.shape == (4, 2)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert_reproduces(esamo, cands_of(c, 0), xyz, axis)


def test_forward_of_a_known_pose():
    # B = 90 deg, C = 90 deg: axis +Y; tip = (X - L1, Y - L2, Z).
    tip, ax = forward([10.0], [20.0], [30.0], [math.pi / 2], [math.pi / 2], 300.0, 800.0)
    np.testing.assert_allclose(tip[0], [10.0 - 300.0, 20.0 - 800.0, 30.0], atol=1e-12)
    np.testing.assert_allclose(ax[0], [0.0, 1.0, 0.0], atol=1e-15)
    # B = C = 0: axis +Z, tip at (0, L1, -L2) from the pivot (SPEC 2).
    tip, ax = forward([0.0], [0.0], [0.0], [0.0], [0.0], 300.0, 800.0)
    np.testing.assert_allclose(tip[0], [0.0, 300.0, -800.0], atol=0)
    np.testing.assert_allclose(ax[0], [0.0, 0.0, 1.0], atol=0)


def test_pivot_inverts_forward():
    X, Y, Z = pivot(np.array([1.0, 2.0, 3.0]), 0.3, -1.2, 300.0, 800.0)
    tip, _ = forward([X], [Y], [Z], [0.3], [-1.2], 300.0, 800.0)
    np.testing.assert_allclose(tip[0], [1.0, 2.0, 3.0], atol=1e-12)


# ----------------------------------------------------------------------------------------------
# Candidate counts and order with the paper's ranges (B +-135, C +-360)

@pytest.mark.parametrize("az", [0.12, 37.0, 89.9, 135.0, -20.0, -91.0, -179.5, 179.5])
@pytest.mark.parametrize("beta", [0.5, 7.41, 45.0, 120.0])
def test_generic_point_has_four_candidates(esamo, az, beta):
    axis = ref.axis_of(beta, az)
    xyz = (2000.0, 1200.0, 100.0) if beta < 90 else (2000.0, 1200.0, 900.0)
    c = run_inverse(esamo, xyz, axis)
    cand = cands_of(c, 0)
    assert len(cand) == 4
    assert_canonical(cand)
    assert_limits(esamo, cand)
    assert_reproduces(esamo, cand, xyz, axis)
    b = np.degrees(cand[:, 0])
    np.testing.assert_allclose(b, [beta, beta, -beta, -beta], atol=1e-9)
    # each pair of C values differs by exactly 360 deg, and the two B signs by 180 deg
    cd = np.degrees(cand[:, 1])
    assert cd[1] - cd[0] == pytest.approx(360.0, abs=1e-9)
    assert cd[3] - cd[2] == pytest.approx(360.0, abs=1e-9)
    assert (cd[2] - cd[0]) % 360.0 == pytest.approx(180.0, abs=1e-9)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_j_zero_gives_five_candidates(esamo, sign):
    beta = 20.0
    axis = (sign * math.sin(RAD(beta)), 0.0, math.cos(RAD(beta)))
    c = run_inverse(esamo, ref.CENTER, axis)
    cand = cands_of(c, 0)
    assert len(cand) == 5
    assert_canonical(cand)
    assert_limits(esamo, cand)
    assert_reproduces(esamo, cand, ref.CENTER, axis)
    got = np.degrees(cand[:, :2])
    if sign > 0:    # +beta: C in {-360, 0, 360}; -beta: C in {-180, 180}
        want = [(beta, -360.0), (beta, 0.0), (beta, 360.0), (-beta, -180.0), (-beta, 180.0)]
    else:           # +beta: C in {-180, 180}; -beta: C in {-360, 0, 360}
        want = [(beta, -180.0), (beta, 180.0), (-beta, -360.0), (-beta, 0.0), (-beta, 360.0)]
    np.testing.assert_allclose(got, want, atol=1e-9)


# ----------------------------------------------------------------------------------------------
# Random machines: forward(inverse(p)) gives p back, every candidate is inside every limit,
# and the candidate set is the reference's

def random_machine(rng, base):
    blo = -rng.uniform(1.0, 179.0)
    bhi = rng.uniform(1.0, 179.0)
    if rng.random() < 0.2:
        blo = rng.uniform(-60.0, 30.0)
        bhi = blo + rng.uniform(10.0, 100.0)
        bhi = min(bhi, 179.0)
    clo = rng.uniform(-720.0, 0.0)
    chi = clo + rng.uniform(200.0, 1400.0)
    return base.with_changes(l1_mm=rng.uniform(0.0, 600.0), l2_mm=rng.uniform(20.0, 1500.0),
                             b_deg=(blo, bhi), c_deg=(clo, chi))


def test_round_trip_on_random_machines(esamo):
    rng = np.random.default_rng(7)
    for _ in range(40):
        m = random_machine(rng, esamo)
        n = 150
        # Poses inside the rotary limits, well away from the vertical ...
        B = RAD(rng.uniform(*m.b_deg, size=n))
        B = np.where(np.abs(B) < RAD(0.05), RAD(0.05) * np.sign(B + 1e-300), B)
        B = np.clip(B, *RAD(m.b_deg))
        C = RAD(rng.uniform(*m.c_deg, size=n))
        X, Y, Z = (rng.uniform(-2000.0, 2000.0, size=n) for _ in range(3))
        tip, axis = forward(X, Y, Z, B, C, m.l1_mm, m.l2_mm)
        # ... and travel limits that hold the generating pivot: some other candidates fall out.
        lo = np.array([X.min(), Y.min(), Z.min()]) - rng.uniform(0.0, 500.0, size=3)
        hi = np.array([X.max(), Y.max(), Z.max()]) + rng.uniform(0.0, 500.0, size=3)
        m = m.with_changes(x_mm=(lo[0], hi[0]), y_mm=(lo[1], hi[1]), z_mm=(lo[2], hi[2]))
        c = inverse(tip, axis, np.arange(n), m.l1_mm, m.l2_mm, m.x_mm, m.y_mm, m.z_mm,
                    tuple(RAD(m.b_deg)), tuple(RAD(m.c_deg)), RAD(m.singular_tol_deg))
        assert not c.singular.any()
        for p in range(n):
            cand = cands_of(c, p)
            assert len(cand) >= 1
            assert_canonical(cand)
            assert_limits(m, cand)
            assert_reproduces(m, cand, tip[p], axis[p])
            # the generating pose is one of the candidates
            d = np.abs(cand[:, 0] - B[p]) + np.abs(cand[:, 1] - C[p])
            assert d.min() <= 1e-9
            want = np.array(ref.point_candidates(tuple(tip[p]), tuple(axis[p]), m))
            assert want.shape == cand.shape
            np.testing.assert_allclose(cand, want, rtol=0, atol=1e-9)


finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(l1=st.floats(0.0, 600.0, **finite), l2=st.floats(10.0, 1500.0, **finite),
       blo=st.floats(-179.0, 179.0, **finite), bw=st.floats(0.0, 358.0, **finite),
       clo=st.floats(-720.0, 360.0, **finite), cw=st.floats(0.0, 1400.0, **finite),
       ax=st.tuples(st.floats(-1, 1, **finite), st.floats(-1, 1, **finite), st.floats(-1, 1, **finite)),
       pt=st.tuples(st.floats(-3000, 3000, **finite), st.floats(-3000, 3000, **finite),
                    st.floats(-3000, 3000, **finite)),
       travel=st.floats(100.0, 4000.0, **finite))
def test_single_point_matches_reference(esamo, l1, l2, blo, bw, clo, cw, ax, pt, travel):
    n = math.sqrt(sum(a * a for a in ax))
    if n < 0.1:
        return
    axis = tuple(a / n for a in ax)
    bhi = min(blo + bw, 179.0)
    m = esamo.with_changes(l1_mm=l1, l2_mm=l2, b_deg=(blo, bhi), c_deg=(clo, clo + cw),
                           x_mm=(-travel, travel), y_mm=(-travel, travel), z_mm=(-travel, travel))
    if ref.is_singular(axis, m):
        want = ref.path_candidates([pt], [axis], [0], m)[0]
    else:
        want = ref.point_candidates(pt, axis, m)
    if not want:
        with pytest.raises(PointError):
            run_inverse(m, pt, axis)
        return
    c = run_inverse(m, pt, axis)
    cand = cands_of(c, 0)
    np.testing.assert_allclose(cand, np.array(want), rtol=0, atol=1e-9)
    assert_canonical(cand)
    assert_limits(m, cand)
    if not c.singular[0]:
        assert_reproduces(m, cand, pt, axis)


# ----------------------------------------------------------------------------------------------
# Singular points (SPEC 2)

@pytest.mark.parametrize("tol_deg, beta_deg", [(0.001, 0.0), (0.001, 0.0009), (0.001, 0.001 * (1 - 1e-9)),
                                               (0.05, 0.049), (0.0, 0.0)])
def test_singular_point_within_tolerance(esamo, tol_deg, beta_deg):
    m = esamo.with_changes(singular_tol_deg=tol_deg)
    axis = ref.axis_of(beta_deg, 33.0)
    c = run_inverse(m, ref.CENTER, axis)
    assert c.singular[0]
    cand = cands_of(c, 0)
    assert np.all(cand[:, 0] == 0.0)
    # a wholly singular contour takes the in-range C nearest 0
    assert len(cand) == 1 and cand[0, 1] == 0.0
    tip, ax = forward(cand[:, 2], cand[:, 3], cand[:, 4], cand[:, 0], cand[:, 1], m.l1_mm, m.l2_mm)
    assert np.max(np.abs(tip - np.asarray(ref.CENTER))) <= 1e-9
    angle = math.degrees(math.acos(min(1.0, float(np.dot(ax[0], axis)))))
    assert angle <= tol_deg + 1e-9


def test_just_above_tolerance_is_regular(esamo):
    axis = ref.axis_of(0.0011, 33.0)
    c = run_inverse(esamo, ref.CENTER, axis)
    assert not c.singular[0]
    cand = cands_of(c, 0)
    assert len(cand) == 4
    assert_reproduces(esamo, cand, ref.CENTER, axis)


@pytest.mark.parametrize("c_deg, want", [((10.0, 300.0), 10.0), ((-300.0, -20.0), -20.0), ((-5.0, 5.0), 0.0)])
def test_wholly_singular_contour_takes_c_nearest_zero(esamo, c_deg, want):
    m = esamo.with_changes(c_deg=c_deg)
    xyz = [(2000.0 + 10 * q, 1200.0, 100.0) for q in range(5)]
    axis = [(0.0, 0.0, 1.0)] * 5
    c = run_inverse(m, xyz, axis)
    assert c.singular.all()
    for p in range(5):
        cand = cands_of(c, p)
        assert len(cand) == 1
        assert cand[0, 0] == 0.0
        assert math.degrees(cand[0, 1]) == pytest.approx(want, abs=1e-9)


def test_singular_points_take_the_union_of_their_neighbours(esamo):
    # regular (az 30) | three vertical points | regular (az 100) ; then another contour
    xyz = [(2000.0 + 20 * q, 1200.0, 100.0) for q in range(8)]
    axis = [ref.axis_of(10.0, 30.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0),
            ref.axis_of(10.0, 100.0), (0.0, 0.0, 1.0), ref.axis_of(10.0, -60.0), (0.0, 0.0, 1.0)]
    group = [0, 0, 0, 0, 0, 0, 1, 1]
    c = run_inverse(esamo, xyz, axis, group)
    want = ref.path_candidates(xyz, axis, group, esamo)
    assert list(c.singular) == [False, True, True, True, False, True, False, True]
    for p in range(8):
        np.testing.assert_allclose(cands_of(c, p), np.array(want[p]), atol=1e-9)
    # spelled out: point 1 has C of point 0 (30, -330, -150, 210) and of point 4 (100, -260, -80, 280)
    cs = sorted(np.degrees(cands_of(c, 1)[:, 1]))
    np.testing.assert_allclose(cs, sorted([30, -330, -150, 210, 100, -260, -80, 280]), atol=1e-9)
    # point 5 sits at the end of contour 0: only point 4's values; point 7 only point 6's.
    np.testing.assert_allclose(sorted(np.degrees(cands_of(c, 5)[:, 1])), [-260, -80, 100, 280], atol=1e-9)
    np.testing.assert_allclose(sorted(np.degrees(cands_of(c, 7)[:, 1])), [-240, -60, 120, 300], atol=1e-9)


def test_singular_union_merges_duplicates(esamo):
    # both neighbours have the same azimuth: the union has 4 values, not 8
    xyz = [(2000.0 + 20 * q, 1200.0, 100.0) for q in range(3)]
    axis = [ref.axis_of(10.0, 45.0), (0.0, 0.0, 1.0), ref.axis_of(30.0, 45.0)]
    c = run_inverse(esamo, xyz, axis)
    np.testing.assert_allclose(np.degrees(cands_of(c, 1)[:, 1]), [-315, -135, 45, 225], atol=1e-9)


def test_singular_point_needs_b_zero_inside_limits(esamo):
    m = esamo.with_changes(b_deg=(5.0, 90.0))
    with pytest.raises(PointError) as ei:
        run_inverse(m, [ref.CENTER, ref.CENTER], [ref.axis_of(20.0, 0.0), (0.0, 0.0, 1.0)])
    assert ei.value.index == 1
    assert "B" in ei.value.message


# ----------------------------------------------------------------------------------------------
# Unreachable points name the limit in the way

def test_unreachable_by_b(esamo):
    m = esamo.with_changes(b_deg=(-30.0, 30.0))
    pts = [ref.CENTER] * 3
    axes = [ref.axis_of(10.0, 0.0), ref.axis_of(20.0, 50.0), ref.axis_of(45.0, 50.0)]
    with pytest.raises(PointError) as ei:
        run_inverse(m, pts, axes)
    assert ei.value.index == 2
    assert "B limits" in ei.value.message


def test_unreachable_by_c(esamo):
    m = esamo.with_changes(c_deg=(0.0, 45.0))
    with pytest.raises(PointError) as ei:
        run_inverse(m, [ref.CENTER], [ref.axis_of(20.0, 100.0)])    # C in {100, -80} + k 360
    assert ei.value.index == 0
    assert "C limits" in ei.value.message


@pytest.mark.parametrize("name, xyz, axis", [
    ("X", (-2000.0, 1200.0, 100.0), ref.axis_of(20.0, 0.0)),
    ("X", (6000.0, 1200.0, 100.0), ref.axis_of(20.0, 0.0)),
    ("Y", (2000.0, -1500.0, 100.0), ref.axis_of(20.0, 0.0)),
    ("Y", (2000.0, 4000.0, 100.0), ref.axis_of(20.0, 0.0)),
    ("Z", (2000.0, 1200.0, 500.0), ref.axis_of(20.0, 0.0)),      # pivot Z = 500 + 800 cos 20 > 1000
    ("Z", (2000.0, 1200.0, -900.0), ref.axis_of(20.0, 0.0)),
])
def test_unreachable_by_travel(esamo, name, xyz, axis):
    with pytest.raises(PointError) as ei:
        run_inverse(esamo, [ref.CENTER, xyz], [ref.axis_of(10.0, 0.0), axis])
    assert ei.value.index == 1
    assert f"{name} travel" in ei.value.message


def test_unreachable_neighbour_of_a_singular_point_is_the_one_reported(esamo):
    # point 0 vertical at (2000, 1200, 0): B = 0, C = 0 gives pivot (2000, 900, 800), inside the
    # travel. Point 1 needs pivot Z = 600 + 800 cos 5.7 > 1000: the Z travel is in the way there.
    with pytest.raises(PointError) as ei:
        run_inverse(esamo, [(2000.0, 1200.0, 0.0), (2010.0, 1200.0, 600.0)],
                    [(0.0, 0.0, 1.0), ref.axis_of(5.7, 0.0)])
    assert ei.value.index == 1
    assert "Z travel" in ei.value.message


def test_travel_filters_some_candidates(esamo):
    # Near the X = 0 edge, with the axis towards +Y: X = x + L1 sin C, so the B > 0 candidates
    # (C = 90, -270: X = x + 300) stay and the B < 0 ones (C = -90, 270: X = x - 300) go.
    xyz = (150.0, 1200.0, 100.0)
    axis = ref.axis_of(30.0, 90.0)
    c = run_inverse(esamo, xyz, axis)
    cand = cands_of(c, 0)
    want = ref.point_candidates(xyz, axis, esamo)
    np.testing.assert_allclose(np.degrees(cand[:, :2]), [(30.0, -270.0), (30.0, 90.0)], atol=1e-9)
    np.testing.assert_allclose(cand, np.array(want), atol=1e-9)
    assert np.all(cand[:, 2] >= -1e-6)
