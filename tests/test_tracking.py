"""Tracking (SPEC 9): the compiled kernel against the plain-Python reference (tests/ref_tracking.py)."""

import math

import numpy as np
import pytest
from ref_tracking import track_ref

from laserpose.core.tracking import CLOSED_FORM, END_SINGULAR, U_ONE, track, track_ends

TOL = math.radians(0.001)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _axis(rng):
    r = rng.random()
    if r < 0.15:
        return _unit([*(rng.normal(size=2) * 1e-6), 1.0])      # inside or at the singular cone
    if r < 0.25:
        return np.array([0.0, 0.0, 1.0])
    if r < 0.3:
        return _unit([*(rng.normal(size=2) * 1e-3), -1.0])     # near the antipole
    return _unit(rng.normal(size=3) + [0.0, 0.0, 0.5])


def _start(rng, a0, winding):
    """A pose of a0: B = 0 for a singular axis (any C), else either sign with C + 360 deg * winding."""
    beta = math.atan2(math.hypot(a0[0], a0[1]), a0[2])
    if beta <= TOL:
        return 0.0, rng.uniform(-2 * math.pi, 2 * math.pi)
    s = rng.choice([1.0, -1.0])
    c0 = math.atan2(a0[1], a0[0]) if s > 0 else math.atan2(-a0[1], -a0[0])
    return s * beta, c0 + 2 * math.pi * winding


def _pairs(seed, n):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        a0 = _axis(rng)
        r = rng.random()
        if r < 0.4:
            a1 = _unit(a0 + rng.normal(size=3) * rng.choice([1e-4, 0.02, 0.3]))
        elif r < 0.7:       # across the pole, through the singular cone or passing it by a little
            e = rng.choice([1e-8, 1e-3])
            a1 = _unit([-a0[0] + rng.normal() * e, -a0[1] + rng.normal() * e, a0[2]])
        else:
            a1 = _axis(rng)
        b0, c0 = _start(rng, a0, int(rng.integers(-2, 3)))
        c_end = rng.uniform(-7.0, 7.0) if rng.random() < 0.5 else math.nan
        yield a0, a1, b0, c0, c_end


def _knots(a0, a1, b0, c0, c_end):
    cap = 1 << 15
    ku, kb, kc = np.empty(cap, np.int64), np.empty(cap), np.empty(cap)
    n, b1, c1, c_reg, flags = track(a0, a1, b0, c0, TOL, c_end, ku, kb, kc)
    assert n <= cap
    return ku[:n], kb[:n], kc[:n], b1, c1, c_reg, flags


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_track_equals_reference(seed):
    n_sing = n_flip = 0
    for a0, a1, b0, c0, c_end in _pairs(seed, 300):
        ku, kb, kc, b1, c1, c_reg, flags = _knots(a0, a1, b0, c0, c_end)
        ref, c_reg_ref, _ = track_ref(tuple(a0), tuple(a1), b0, c0, TOL, c_end)
        assert len(ku) == len(ref)
        np.testing.assert_array_equal(ku / U_ONE, [k[0] for k in ref])
        np.testing.assert_allclose(kb, [k[1] for k in ref], rtol=0, atol=1e-10)
        np.testing.assert_allclose(kc, [k[2] for k in ref], rtol=0, atol=1e-10)
        assert b1 == pytest.approx(ref[-1][1], abs=1e-12)
        assert c1 == pytest.approx(ref[-1][2], abs=1e-10)
        assert c_reg == pytest.approx(c_reg_ref, abs=1e-10)
        n_sing += bool(flags & END_SINGULAR) or b0 == 0.0
        n_flip += np.sign(b1) != np.sign(b0) and b0 != 0.0 and b1 != 0.0
    assert n_sing > 10 and n_flip > 10    # the pole and both B signs were exercised


def test_closed_form_equals_stepping():
    used = 0
    for a0, a1, b0, c0, c_end in _pairs(7, 1500):
        _, _, _, b1, c1, c_reg, _ = _knots(a0, a1, b0, c0, c_end)
        e = np.empty(0, np.int64)
        f = np.empty(0)
        _, b2, c2, c_reg2, flags = track(a0, a1, b0, c0, TOL, c_end, e, f, f)
        used += bool(flags & CLOSED_FORM)
        assert b2 == pytest.approx(b1, abs=1e-12)
        assert c2 == pytest.approx(c1, abs=1e-10)
        assert c_reg2 == pytest.approx(c_reg, abs=1e-10)
    assert used > 500


def test_winding_shifts_the_whole_track():
    """A start C + 360 deg gives every tracked C + 360 deg: one track per segment and B sign."""
    for a0, a1, b0, c0, c_end in _pairs(11, 200):
        if b0 == 0.0:
            continue
        k0 = _knots(a0, a1, b0, c0, math.nan)
        k1 = _knots(a0, a1, b0, c0 + 2 * math.pi, math.nan)
        np.testing.assert_array_equal(k0[0], k1[0])
        np.testing.assert_allclose(k1[2] - k0[2], 2 * math.pi, atol=1e-9)


def test_track_ends_batch():
    rows = [p for p in _pairs(5, 400)]
    a0s = np.array([r[0] for r in rows])
    a1s = np.array([r[1] for r in rows])
    b0s = np.array([r[2] for r in rows])
    c0s = np.array([r[3] for r in rows])
    ce = np.array([r[4] for r in rows])
    b1, c1, cr, _ = track_ends(a0s, a1s, b0s, c0s, TOL, ce)
    for k, r in enumerate(rows):
        ref, c_reg_ref, _ = track_ref(tuple(r[0]), tuple(r[1]), r[2], r[3], TOL, r[4])
        assert b1[k] == pytest.approx(ref[-1][1], abs=1e-12)
        assert c1[k] == pytest.approx(ref[-1][2], abs=1e-10)
        assert cr[k] == pytest.approx(c_reg_ref, abs=1e-10)


def test_pole_pass_follows_c():
    """Axis passing 0.3 deg from the pole: C turns by about half a turn, B keeps its sign."""
    t = math.radians(10.0)
    off = math.radians(0.3)
    a0 = _unit([math.sin(t), math.sin(off), math.cos(t)])
    a1 = _unit([-math.sin(t), math.sin(off), math.cos(t)])
    b0 = math.atan2(math.hypot(a0[0], a0[1]), a0[2])
    c0 = math.atan2(a0[1], a0[0])
    ku, kb, kc, _, c1, _, _ = _knots(a0, a1, b0, c0, math.nan)
    assert np.all(kb > 0)
    assert math.degrees(c1 - c0) == pytest.approx(180.0 - 2 * math.degrees(math.atan2(math.sin(off), math.sin(t))),
                                                  abs=0.01)
    assert np.max(np.abs(np.diff(kc))) <= math.radians(5.0) + 1e-12
    assert len(ku) > 65                      # steps were halved where C turns fast


def test_continuous_pose_is_the_refined_track():
    """Where track finds the end in closed form, the tracked pose at any u (the tracking refined to
    include u, linearise.pose_at) is the continuous branch (tracking.continuous_pose)."""
    from laserpose.core.linearise import pose_at
    from laserpose.core.tracking import arc_angle, continuous_pose
    rng = np.random.default_rng(17)
    used = 0
    for a0, a1, b0, c0, _ in _pairs(23, 400):
        e, f = np.empty(0, np.int64), np.empty(0)
        if b0 == 0.0 or not track(a0, a1, b0, c0, TOL, math.nan, e, f, f)[4] & CLOSED_FORM:
            continue
        used += 1
        ku, kb, kc, *_ = _knots(a0, a1, b0, c0, math.nan)
        th = arc_angle(a0, a1)
        for u in rng.integers(1, U_ONE, 5):
            b, c = pose_at(a0, a1, th, TOL, ku, kb, kc, len(ku), int(u))
            bc, cc = continuous_pose(a0, a1, th, b0, c0, u / U_ONE)
            assert bc == pytest.approx(b, abs=1e-12) and cc == pytest.approx(c, abs=1e-9)
    assert used > 100
