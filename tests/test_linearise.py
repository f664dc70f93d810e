"""Linearisation (SPEC 9): dense forward-kinematics replay of the blocks as written, both modes."""

from __future__ import annotations

import math

import numpy as np
import paths
import pytest

from laserpose.core.linearise import LAG_SHARE, OK, REFINE, linearise_result
from laserpose.core.model import CLData
from laserpose.core.program import optimize
from laserpose.core.summary import cutting_mask

TIP, AX = 0.01, 0.05
DENSE = 256


def _slerp(a0, a1, u):
    """SPEC 9's a(u), numpy, for many u (independent of the kernels)."""
    th = math.atan2(np.linalg.norm(np.cross(a0, a1)), float(np.dot(a0, a1)))
    if th < 1e-9:
        v = a0[None, :] + u[:, None] * (a1 - a0)[None, :]
    else:
        v = (np.sin((1 - u) * th)[:, None] * a0 + np.sin(u * th)[:, None] * a1) / math.sin(th)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _angles(ax, ref):
    """Angles (rad) between the rows of two arrays of unit vectors."""
    return np.arctan2(np.linalg.norm(np.cross(ax, ref), axis=1), np.sum(ax * ref, axis=1))


def _replay(qa, qb, ua, ub, p0, p1, a0, a1, l1, l2, tcp, samples=DENSE, lag=False):
    """Tip distance from the chord (mm) and axis angle from a(u) (deg) of one block at v = k /
    ``samples``; with ``lag`` also the axis angle (deg) from a(u) at the u of the tip's projection
    onto the chord."""
    v = np.linspace(0.0, 1.0, samples + 1)
    q = qa[None, :] + v[:, None] * (qb - qa)[None, :]
    b, c = q[:, 3], q[:, 4]
    sb, cb, sc, cc = np.sin(b), np.cos(b), np.sin(c), np.cos(c)
    if tcp:
        tip = q[:, :3]
    else:   # eq 5
        tip = np.column_stack([q[:, 0] - l2 * sb * cc - l1 * sc, q[:, 1] - l2 * sb * sc + l1 * cc, q[:, 2] - l2 * cb])
    d = p1 - p0
    t = np.clip((tip - p0) @ d / (d @ d), 0.0, 1.0)
    tip_dev = np.linalg.norm(tip - (p0 + t[:, None] * d), axis=1).max()
    ax = np.column_stack([sb * cc, sb * sc, cb])
    ang = np.degrees(_angles(ax, _slerp(a0, a1, ua + v * (ub - ua)))).max()
    if lag:
        return tip_dev, ang, np.degrees(_angles(ax, _slerp(a0, a1, t))).max()
    return tip_dev, ang


CASES = {"demo": paths.demo, "trim": paths.trim, "tilt": paths.tilt_in_one_segment, "pole": paths.near_pole}


@pytest.mark.parametrize("output", ["joint", "tcp"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_dense_replay_within_tolerance(case, output, esamo):
    xyz, axis = CASES[case]()
    cl = CLData.from_arrays(xyz, axis, path=case)
    # the trim line winds C by 4 turns: a C range of 6 keeps it free of swings (issue 11's matter)
    machine = esamo.with_changes(c_deg=(-1080.0, 1080.0)) if case == "trim" else esamo
    res = optimize(cl, machine, "global")
    lin = linearise_result(res, output, TIP, AX, cutting=cutting_mask(res))
    assert np.all(lin.status == OK)
    tcp = output == "tcp"
    words = np.column_stack([cl.xyz if tcp else np.column_stack([res.X, res.Y, res.Z]),
                             np.radians(res.B), np.radians(res.C)])
    worst_t = worst_a = 0.0
    for k, s in enumerate(lin.seg):
        rows = lin.blocks_of(k) if lin.nblk[k] > 1 else np.array([[1.0, *words[s], res.time[s]]])
        assert rows[:, 6].sum() == pytest.approx(res.time[s], rel=1e-12)   # block times sum to t_s
        assert np.all(np.diff(rows[:, 0]) > 0) and rows[-1, 0] == 1.0
        np.testing.assert_allclose(rows[-1, 1:6], words[s], rtol=0, atol=1e-9)
        ua, qa = 0.0, words[s - 1]
        for r in rows:
            td, ad = _replay(qa, r[1:6], ua, r[0], xyz[s - 1], xyz[s], cl.axis[s - 1], cl.axis[s],
                             esamo.l1_mm, esamo.l2_mm, tcp)
            worst_t, worst_a = max(worst_t, td), max(worst_a, ad)
            ua, qa = r[0], r[1:6]
    assert worst_t <= 1.05 * TIP
    assert worst_a <= 1.05 * AX
    assert lin.max_tip_deviation_mm <= TIP and lin.max_axis_deviation_deg <= AX
    if tcp:
        assert worst_t < 1e-9
    if output == "joint" and case in ("demo", "tilt", "pole"):
        assert lin.inserted_blocks > 0 and lin.dev[:, 0].max() > TIP   # they needed splitting


def test_issue_numbers(esamo):
    """The demo's global program leaves the chord by 0.17 mm unlinearised (issue 10); the tilt in
    one segment (B from 0 to 19 deg, C fixed) by about L2 (1 - cos 19 deg) / 4 = 10.8 mm, the
    pole pass by mm."""
    out = {}
    for case in ("demo", "tilt", "pole"):
        xyz, axis = CASES[case]()
        res = optimize(CLData.from_arrays(xyz, axis), esamo, "global")
        out[case] = linearise_result(res, "joint", TIP, AX, measure=True, cutting=cutting_mask(res)).dev[:, 0].max()
    assert out["demo"] == pytest.approx(0.172, abs=0.001)
    assert out["tilt"] == pytest.approx(10.8, abs=0.2)
    assert out["pole"] > 1.0


@pytest.mark.parametrize("tcp", [False, True])
def test_deviation_bound_holds(tcp, esamo):
    """The analytic bound that lets blocks skip sampling is at least the densely sampled deviation
    (random blocks of a segment: ends on the chord, B and C anywhere, big and small steps)."""
    from laserpose.core.linearise import block_deviation, deviation_bound
    from laserpose.core.tracking import arc_angle
    rng = np.random.default_rng(4)
    l1, l2 = esamo.l1_mm, esamo.l2_mm
    tight = 0
    for _ in range(400):
        p0 = rng.uniform(0, 100, 3)
        p1 = p0 + rng.normal(size=3) * rng.choice([0.01, 1.0, 30.0])
        ua, ub = sorted(rng.uniform(0, 1, 2))
        b0 = rng.uniform(-2.5, 2.5)
        c0 = rng.uniform(-7, 7)
        step = rng.choice([1e-4, 1e-2, 0.3])
        b1, c1 = b0 + rng.normal() * step, c0 + rng.normal() * step
        sb0, sb1 = math.sin(b0), math.sin(b1)
        ax0 = np.array([sb0 * math.cos(c0), sb0 * math.sin(c0), math.cos(b0)])
        ax1 = np.array([sb1 * math.cos(c1), sb1 * math.sin(c1), math.cos(b1)])
        a0, a1 = ax0, ax1             # the block runs the whole reference arc between its end axes
        words = []
        for u, b, c in ((ua, b0, c0), (ub, b1, c1)):
            tip = p0 + u * (p1 - p0)
            if tcp:
                words.append([*tip, b, c])
            else:
                sb = math.sin(b)
                words.append([tip[0] + l2 * sb * math.cos(c) + l1 * math.sin(c),
                              tip[1] + l2 * sb * math.sin(c) - l1 * math.cos(c), tip[2] + l2 * math.cos(b), b, c])
        q0, q1 = np.array(words[0]), np.array(words[1])
        th = arc_angle(a0, a1)
        dt, da = block_deviation(q0, q1, 0.0, 1.0, p0 + ua * (p1 - p0), p0 + ub * (p1 - p0), a0, a1, th, l1, l2,
                                 tcp, 512, math.inf, math.inf, 0.0, 0.0)
        bt, ba = deviation_bound(b0, c0, b1, c1, 0.0, 1.0, th, l1, l2, tcp, 0.0, 0.0)
        assert dt <= bt * (1 + 1e-9) + 1e-9 and da <= ba * (1 + 1e-9) + 1e-12
        tight += dt > 0.5 * bt
    if not tcp:
        assert tight > 100             # and close: within a factor 2 on most blocks


def test_chord_tip_bound_holds_and_is_sharp(esamo):
    """The joint-mode tip bound across the chord (the one that spares verify and the linearisation
    most sampling) is at least the densely sampled deviation of random blocks (ends on or near the
    chord, at the segment's ends or inside it, B and C steps big and small), and within a few
    percent of it on most blocks where it applies."""
    from laserpose.core.linearise import block_deviation, chord_tip_bound
    rng = np.random.default_rng(11)
    l1, l2 = esamo.l1_mm, esamo.l2_mm
    applied = sharp = 0
    for _ in range(3000):
        p0 = rng.uniform(0, 1000, 3)
        p1 = p0 + rng.normal(size=3) * rng.choice([0.01, 0.3, 1.0, 30.0])
        ua, ub = sorted(rng.uniform(0, 1, 2))
        ua = 0.0 if rng.random() < 0.3 else ua
        ub = 1.0 if rng.random() < 0.3 else ub
        b0, c0 = rng.uniform(-2.3, 2.3), rng.uniform(-7, 7)
        step = rng.choice([1e-4, 3e-3, 1e-2, 0.05, 0.3])
        b1, c1 = b0 + rng.normal() * step * rng.choice([0.01, 1.0]), c0 + rng.normal() * step
        words, tips = [], []
        for u, b, c in ((ua, b0, c0), (ub, b1, c1)):
            tip = p0 + u * (p1 - p0) + rng.normal(size=3) * rng.choice([0.0, 1e-5])
            sb = math.sin(b)
            words.append([tip[0] + l2 * sb * math.cos(c) + l1 * math.sin(c),
                          tip[1] + l2 * sb * math.sin(c) - l1 * math.cos(c), tip[2] + l2 * math.cos(b), b, c])
            tips.append(tip)
        q0, q1 = np.array(words[0]), np.array(words[1])
        z = np.array([0.0, 0.0, 1.0])
        dt, _ = block_deviation(q0, q1, 0.0, 1.0, p0, p1, z, z, 0.0, l1, l2, False, 1024, math.inf, math.inf,
                                0.0, 0.0)
        bt = chord_tip_bound(*tips[0], *tips[1], b0, c0, b1, c1, p0, p1, l1, l2)[0]
        if math.isinf(bt):
            continue
        applied += 1
        assert dt <= bt, (dt, bt)
        sharp += bt <= 1.1 * dt + 1e-6
    assert applied > 1500 and sharp > 0.6 * applied, (applied, sharp)


@pytest.mark.parametrize("tcp", [False, True])
def test_sampling_that_skips_by_the_bounds_is_the_full_sampling(tcp, esamo):
    """block_deviation given a block's bounds leaves samples out (from v = 1/2 outwards, where the
    bounds show they cannot be the largest): its tip and axis deviations are those of sampling
    every v = k/n, to the bit, on random blocks of segments (ends on or near the chord and a(u),
    big and small B and C steps, 32 and 64 samples)."""
    from laserpose.core.linearise import block_deviation, chord_distance, deviation_bound
    from laserpose.core.tracking import arc_angle, slerp
    rng = np.random.default_rng(12)
    l1, l2 = esamo.l1_mm, esamo.l2_mm
    for _ in range(2000):
        p0 = rng.uniform(0, 1000, 3)
        p1 = p0 + rng.normal(size=3) * rng.choice([0.01, 0.3, 1.0, 30.0])
        ua, ub = sorted(rng.uniform(0, 1, 2))
        b0, c0 = rng.uniform(-2.3, 2.3), rng.uniform(-7, 7)
        step = rng.choice([1e-4, 3e-3, 1e-2, 0.05, 0.2, 0.5])
        b1, c1 = b0 + rng.normal() * step * rng.choice([0.01, 1.0]), c0 + rng.normal() * step
        a0 = np.array([math.sin(b0) * math.cos(c0), math.sin(b0) * math.sin(c0), math.cos(b0)])
        a1 = np.array([math.sin(b1) * math.cos(c1), math.sin(b1) * math.sin(c1), math.cos(b1)])
        # a(u) near the poses, one end more than the other
        a0, a1 = a0 + rng.normal(size=3) * rng.choice([0.0, 1e-6, 1e-4]), a1 + rng.normal(size=3) * 1e-6
        a0, a1 = a0 / np.linalg.norm(a0), a1 / np.linalg.norm(a1)
        th = arc_angle(a0, a1)
        words, tips, errs = [], [], []
        for u, b, c in ((ua, b0, c0), (ub, b1, c1)):
            tip = p0 + u * (p1 - p0) + rng.normal(size=3) * rng.choice([0.0, 1e-5])
            sb = math.sin(b)
            if tcp:
                words.append([*tip, b, c])
            else:
                words.append([tip[0] + l2 * sb * math.cos(c) + l1 * math.sin(c),
                              tip[1] + l2 * sb * math.sin(c) - l1 * math.cos(c), tip[2] + l2 * math.cos(b), b, c])
            tips.append(tip)
            r = np.array(slerp(a0, a1, th, u))
            ax = np.array([sb * math.cos(c), sb * math.sin(c), math.cos(b)])
            errs.append(math.atan2(np.linalg.norm(np.cross(ax, r)), ax @ r))
        et = max(chord_distance(*t, p0, p1) for t in tips)
        ea = max(errs)
        q0, q1 = np.array(words[0]), np.array(words[1])
        bt, ba = deviation_bound(b0, c0, b1, c1, ua, ub, th, l1, l2, tcp, ea, et)
        for n in (32, 64):
            full = block_deviation(q0, q1, ua, ub, p0, p1, a0, a1, th, l1, l2, tcp, n, math.inf, math.inf, 0.0, 0.0)
            fast = block_deviation(q0, q1, ua, ub, p0, p1, a0, a1, th, l1, l2, tcp, n, bt, ba, et, ea)
            assert fast == full


def test_the_same_blocks_on_any_thread_count_and_room(monkeypatch, esamo):
    """The kernel runs the segments in chunks on all cores, each chunk writing its blocks into its
    own region of rows and going on in a next round where that is full: on one thread, and with
    no room at first (a round for every few blocks), it returns the same, bit for bit."""
    import numba

    import laserpose.core.linearise as lin_mod
    from laserpose.core.parallel import CHUNKS
    kernel = lin_mod.linearise
    got = []

    def both(*args):
        out = kernel(*args)
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            got.append(tuple(tuple(x.copy() for x in r) for r in (out, kernel(*args), kernel(*args, 0.0))))
        finally:
            numba.set_num_threads(threads)
        return out       # (whose dev the caller turns into degrees)

    monkeypatch.setattr(lin_mod, "linearise", both)
    for case in ("demo", "pole"):
        xyz, axis = CASES[case]()
        res = optimize(CLData.from_arrays(xyz, axis), esamo, "global")
        for output in ("joint", "tcp"):
            linearise_result(res, output, 0.001, 0.01, cutting=cutting_mask(res))
    assert max(len(out[4]) for out, _, _ in got) > 16 * CHUNKS     # (a chunk ran out of room)
    for runs in got:
        for other in runs[1:]:
            for x, y in zip(runs[0], other):
                assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()


def test_axis_angle_is_the_angle_between_unit_vectors_up_to_a_half_turn():
    """``axis_angle`` (the deviation of a block's axis from a(u), SPEC 9) against numpy's arccos of
    the dot product, over the whole range [0, pi]: a block turned beyond 90 deg must not read as
    its supplement (a flipped axis as aligned)."""
    from laserpose.core.linearise import axis_angle
    rng = np.random.default_rng(7)
    u = rng.normal(size=(400, 3))
    v = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    v /= np.linalg.norm(v, axis=1)[:, None]
    want = np.arccos(np.clip(np.einsum("ij,ij->i", u, v), -1.0, 1.0))
    got = np.array([axis_angle(*a, *b) for a, b in zip(u, v)])
    assert (want > 0.5 * math.pi).sum() > 100       # both halves of the range are met
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-7)
    assert axis_angle(0.0, 0.0, 1.0, 0.0, 0.0, -1.0) == pytest.approx(math.pi)


def _tracked_at(a0, a1, b0, c0, u):
    """SPEC 9's tracked pose (B, C) at each u of a segment whose arc keeps off the pole, by steps of
    1/4096 of u and the given u (independent of the kernels): the branch of the start pose (b0, c0),
    C continuous (numpy's unwrap)."""
    grid = np.union1d(np.linspace(0.0, 1.0, 4097), u)
    r = _slerp(a0, a1, grid)
    beta = np.arctan2(np.hypot(r[:, 0], r[:, 1]), r[:, 2])
    c = np.arctan2(r[:, 1], r[:, 0])
    if b0 < 0:
        beta, c = -beta, c + math.pi
    c = np.unwrap(np.concatenate([[c0], c]))[1:]
    c += 2 * math.pi * np.round((c0 - c[0]) / (2 * math.pi))
    k = np.searchsorted(grid, u)
    return beta[k], c[k]


def _within(s, qa, ua, ub, xyz, axis, b0, c0, l1, l2, tcp):
    """Whether the block of segment s from pose qa at ua to the tracked pose at ub (its tip on the
    chord) is within TIP and AX at v = k/32 (SPEC 9), and that end pose."""
    p0, p1, a0, a1 = xyz[s - 1], xyz[s], axis[s - 1], axis[s]
    b, c = (float(x[0]) for x in _tracked_at(a0, a1, b0, c0, np.array([ub])))
    tip = p0 + ub * (p1 - p0)
    if not tcp:     # eq 7: the pivot of the tip
        tip = tip + np.array([l2 * math.sin(b) * math.cos(c) + l1 * math.sin(c),
                              l2 * math.sin(b) * math.sin(c) - l1 * math.cos(c), l2 * math.cos(b)])
    qb = np.array([*tip, b, c])
    tip_dev, ang, lag = _replay(qa, qb, ua, ub, p0, p1, a0, a1, l1, l2, tcp, samples=32, lag=True)
    # joint mode: the axis at the u of the tip's projection, within LAG_SHARE axis_tol
    return tip_dev <= TIP and ang <= AX and (tcp or lag <= LAG_SHARE * AX), qb


def _counts(s, q0, xyz, axis, b0, c0, l1, l2, tcp):
    """Blocks of segment s by SPEC 9's halving; by the longest block within tolerance from each end
    on (u to 1e-7); and by blocks 1 / (1 + 1/REFINE) of the longest (the kernel's search stops
    within that): all by :func:`_within`."""
    def halve(ua, qa, ub, lev):
        ok, qb = _within(s, qa, ua, ub, xyz, axis, b0, c0, l1, l2, tcp)
        if ok or lev == 16:
            return 1, qb
        um = 0.5 * (ua + ub)
        n1, qm = halve(ua, qa, um, lev + 1)
        n2, qb = halve(um, qm, ub, lev + 1)
        return n1 + n2, qb

    def steps(share):
        ua, qa, n = 0.0, q0, 0
        while True:
            n += 1
            ok, qb = _within(s, qa, ua, 1.0, xyz, axis, b0, c0, l1, l2, tcp)
            if ok:
                return n
            lo, hi = ua, 1.0
            while hi - lo > 1e-7:
                mid = 0.5 * (lo + hi)
                if _within(s, qa, ua, mid, xyz, axis, b0, c0, l1, l2, tcp)[0]:
                    lo = mid
                else:
                    hi = mid
            lo = ua + share * (lo - ua)
            ua, qa = lo, _within(s, qa, ua, lo, xyz, axis, b0, c0, l1, l2, tcp)[1]
    return halve(0.0, q0, 1.0, 0)[0], steps(1.0), steps(1.0 / (1.0 + 1.0 / REFINE))


@pytest.mark.parametrize("output", ["joint", "tcp"])
@pytest.mark.parametrize("case", ["demo", "tilt"])
def test_blocks_are_as_few_as_the_tolerance_lets(case, output, esamo):
    """Issue 21 item 5: each segment gets no fewer blocks than the longest admissible steps give and
    no more than steps within 1/REFINE of the longest do (a plain search for the longest block
    within tolerance from each block end on, the tracked poses and the deviations computed here
    apart from the kernels), never more than SPEC 9's halving (the same plain judge), and in all
    10 % fewer than the halving in joint mode."""
    xyz, axis = CASES[case]()
    res = optimize(CLData.from_arrays(xyz, axis), esamo, "global")
    lin = linearise_result(res, output, TIP, AX, cutting=cutting_mask(res))
    tcp = output == "tcp"
    words = np.column_stack([xyz if tcp else np.column_stack([res.X, res.Y, res.Z]),
                             np.radians(res.B), np.radians(res.C)])
    got = halved = 0
    for k, s in enumerate(lin.seg):
        if lin.nblk[k] == 1:
            continue
        h, g, slack = _counts(s, words[s - 1], xyz, axis, words[s - 1, 3], words[s - 1, 4], esamo.l1_mm, esamo.l2_mm,
                              tcp)
        assert g <= lin.nblk[k] <= min(slack, h)
        got, halved = got + lin.nblk[k], halved + h
    if output == "joint":
        assert got < 0.9 * halved
