"""Block deviation and linearisation of cutting segments (SPEC 9).

A cutting block runs from pose q0 to q1 (B, C, and X Y Z: the pivot in ``joint`` mode, the tip in
``tcp`` mode), linear in v. Its tip deviation is the largest distance of its tip from the chord of
its CL segment, its axis deviation the largest angle between its tool axis and the reference axis
a(u(v)), u(v) running linearly over the block's part [ua, ub] of the segment; both over
v = k/32 (SPEC 9). A segment out of tolerance as one block is cut into blocks each as long as the
tolerance lets it be (issue 21 item 5: the longest admissible step from each block end on, to
within 1/32 of its length, :func:`_greedy`); where that fails, SPEC 9's halving at the middle u,
recursively (at most 16 levels; 26 where an end lies in a singular stretch, ``SINGULAR_LEVELS``),
decides. In joint mode a block also keeps its axis within ``LAG_SHARE`` axis_tol of a(u) at its
tip's projection on the chord (SPEC 11's measure). Inner block ends are tracked poses
(:mod:`laserpose.core.tracking`) with their tips on the chord, and each block takes the share of
the segment's time t_s that its eq-12 length has.

Lengths in mm, angles in rad, times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.core.energy import path_length
from laserpose.core.kinematics import axis_of, pivot_of, tip_of
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.tracking import (
    CLOSED_FORM,
    MAX_DC,
    U_ONE,
    arc_angle,
    closed_form,
    continuous_pose,
    lowbit,
    nearest_pose,
    slerp,
    track,
)

MAX_LEVELS = 16
#: A block with an end in a singular stretch (B = 0 there, C carried linearly in u: SPEC 9's
#: tracking) is split on beyond ``MAX_LEVELS``, down to the knots' resolution (2^-26 of u): there
#: the head turns C about a standing tip, X and Y following L1's circle, and a stretch is about
#: 1e-5 - 1e-4 of u wide (docs/choices.md, issue 23 item 5).
SINGULAR_LEVELS = 26
#: leaves a segment may have (its scratch rows)
MAX_LEAVES = 1 << MAX_LEVELS
SAMPLES = 32                 # v = k/32 (SPEC 9)
CHECK_SAMPLES = 64           # verify and tests: v = k/64 with 5 % slack
#: a block whose analytic bound is below this share of both tolerances is not sampled: its bound
#: stands for its deviation
EXACT_SHARE = 0.01

# status of a segment
OK, SWING, UNSPLIT = 0, 1, 2


@njit(cache=True, inline="always")
def _tip(x, y, z, sb, cb, sc, cc, l1, l2, tcp):
    """Tip of a pose from the sines and cosines of its B and C: the X Y Z words themselves in tcp
    mode, eq 5 in joint mode."""
    if tcp:
        return x, y, z
    return tip_of(x, y, z, sb, cb, sc, cc, l1, l2)


@njit(cache=True, inline="always")
def chord_distance(px, py, pz, p0, p1):
    """Distance (mm) of a point from the line segment p0 p1."""
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    dz = p1[2] - p0[2]
    ex = px - p0[0]
    ey = py - p0[1]
    ez = pz - p0[2]
    dd = dx * dx + dy * dy + dz * dz
    t = 0.0
    if dd > 0.0:
        t = min(1.0, max(0.0, (ex * dx + ey * dy + ez * dz) / dd))
    ex -= t * dx
    ey -= t * dy
    ez -= t * dz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True, inline="always")
def axis_angle(x0, y0, z0, x1, y1, z1):
    """Angle between two unit vectors, rad."""
    cx = y0 * z1 - z0 * y1
    cy = z0 * x1 - x0 * z1
    cz = x0 * y1 - y0 * x1
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), x0 * x1 + y0 * y1 + z0 * z1)


@njit(cache=True, inline="always")
def deviation_bound(b0, c0, b1, c1, ua, ub, theta, l1, l2, tcp, end_axis_err, end_tip_err=0.0):
    """Upper bounds of a block's tip (mm) and axis (rad) deviation, from its B, C changes alone.

    The tip (or axis) as a function of v deviates from the line through its ends by at most
    max|f''| / 8. For a(B, C) with B, C linear in v, a'' = a_BB dB^2 + 2 a_BC dB dC + a_CC dC^2 with
    |a_BB| = 1, |a_BC| = |cos B| <= 1, |a_CC| = |sin B|, so |a''| <= dB^2 + 2 |dB dC| + dC^2 max|sin B|
    (max over the block: 1 where B passes +-90 deg, else at an end). The tip adds the side offset
    L1 e(C), e = (sin C, -cos C, 0), whose e'' is orthogonal to a_CC: its C part is
    dC^2 sqrt(L2^2 sin^2 B + L1^2). The
    reference axis (a great-circle arc of angle theta (ub - ua)) deviates from its chord by
    theta^2 (ub - ua)^2 / 8. ``end_axis_err`` (rad) and ``end_tip_err`` (mm) bound how far the
    block's ends are off a(ua), a(ub) and off the chord (a singular pose; rounded words). Angles are
    bounded by pi/2 times the chord distances.
    """
    return _bound(b0, c0, b1, c1, math.sin(b0), math.sin(b1), ua, ub, theta, l1, l2, tcp, end_axis_err, end_tip_err)


@njit(cache=True, inline="always")
def _bound(b0, c0, b1, c1, sb0, sb1, ua, ub, theta, l1, l2, tcp, end_axis_err, end_tip_err):
    """:func:`deviation_bound` given ``sb0, sb1``, the sines of ``b0, b1``."""
    db = abs(b1 - b0)
    dc = abs(c1 - c0)
    half = 0.5 * math.pi
    lo = min(b0, b1)
    hi = max(b0, b1)
    if (lo <= half and hi >= half) or (lo <= -half and hi >= -half):
        sin_max = 1.0
    else:
        sin_max = max(abs(sb0), abs(sb1))
    s = db * db + 2.0 * db * dc + dc * dc * sin_max
    # the tip: f = L2 a + L1 e(C), e = (sin C, -cos C, 0); the C parts L2 a_CC and L1 e'' are orthogonal
    c_part = dc * dc * math.sqrt(l2 * l2 * sin_max * sin_max + l1 * l1)
    tip = end_tip_err if tcp else (l2 * (db * db + 2.0 * db * dc) + c_part) / 8.0 + end_tip_err
    w = theta * (ub - ua)
    ax = half * (s + w * w) / 8.0 + end_axis_err
    return tip, ax


@njit(cache=True, inline="always")
def _along_across(x, y, z, tx, ty, tz):
    """Component of (x, y, z) along the unit vector t, and the length of the rest."""
    s = x * tx + y * ty + z * tz
    x -= s * tx
    y -= s * ty
    z -= s * tz
    return s, math.sqrt(x * x + y * y + z * z)


@njit(cache=True, inline="always")
def chord_tip_bound(f0x, f0y, f0z, f1x, f1y, f1z, b0, c0, b1, c1, p0, p1, l1, l2):
    """A sharper bound (mm) of a joint-mode block's tip deviation from the chord p0 p1 than
    :func:`deviation_bound`'s, and its curvature part (the rest is the ends' part; at v the
    curvature part is 4 v (1 - v) times this): ``(bound, curvature part)``, or inf, inf where it
    does not apply.

    The block's tip is f(v) = W(v) - L2 a(B, C) - L1 e(C), W, B, C linear in v (ends f0, f1: the
    tips of its end poses (b0, c0), (b1, c1)). With h = (cos C, sin C, 0), h' = (-sin C, cos C, 0):
    f'' = F(B, C) = L2 dB^2 a + L2 sin B dC^2 h - (2 L2 cos B dB dC + L1 dC^2) h', and
    |dF/dv| <= L2 (|dB| + |dC|)^3 + |L1| |dC|^3, so within the block F is within half of that, D,
    of its value at the middle angles. Of F, only the part across the chord moves the tip off
    it: with t the chord's direction the tip's distance from the chord's line is at most
    (|F_mid - (F_mid . t) t| + D) / 8 plus the ends' distances from it. Along the chord the tip
    stays between the ends' positions s0, s1 where s1 - s0 >= (|F_mid . t| + D) / 2 (else inf), so
    it leaves the segment by at most max(0, -s0, s1 - |p1 - p0|).
    """
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    dz = p1[2] - p0[2]
    ln = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not ln > 0.0:
        return math.inf, math.inf
    tx, ty, tz = dx / ln, dy / ln, dz / ln
    s0, d0 = _along_across(f0x - p0[0], f0y - p0[1], f0z - p0[2], tx, ty, tz)
    s1, d1 = _along_across(f1x - p0[0], f1y - p0[1], f1z - p0[2], tx, ty, tz)
    db = b1 - b0
    dc = c1 - c0
    bm = b0 + 0.5 * db
    cm = c0 + 0.5 * dc
    sb, cb, sc, cc = math.sin(bm), math.cos(bm), math.sin(cm), math.cos(cm)
    ka = l2 * db * db
    kh = l2 * sb * dc * dc
    kp = 2.0 * l2 * cb * db * dc + l1 * dc * dc
    fx = ka * sb * cc + kh * cc + kp * sc
    fy = ka * sb * sc + kh * sc - kp * cc
    fz = ka * cb
    fpar, fperp = _along_across(fx, fy, fz, tx, ty, tz)
    w = abs(db) + abs(dc)
    d = 0.5 * (l2 * w * w * w + abs(l1) * abs(dc) ** 3)
    if s1 - s0 < 0.5 * (abs(fpar) + d):
        return math.inf, math.inf
    # (1e-9 of each length: the rounding of the terms)
    curv = (fperp + d) / 8.0
    return curv + max(d0, d1) + max(0.0, -s0, s1 - ln) + 1e-9 * (1.0 + ln + abs(f0x) + abs(f0y) + abs(f0z)), curv


@njit(cache=True, inline="always")
def _trig(q):
    """sin B, cos B, sin C, cos C of pose ``q`` (X Y Z words, B, C)."""
    return math.sin(q[3]), math.cos(q[3]), math.sin(q[4]), math.cos(q[4])


@njit(cache=True, inline="always")
def _chord_bound_of(qa, qb, p0, p1, l1, l2):
    """:func:`chord_tip_bound` of the joint-mode block from pose qa to qb (X Y Z words, B, C)."""
    return _chord_bound_sc(qa, qb, math.sin(qa[3]), math.cos(qa[3]), math.sin(qa[4]), math.cos(qa[4]),
                           math.sin(qb[3]), math.cos(qb[3]), math.sin(qb[4]), math.cos(qb[4]), p0, p1, l1, l2)


@njit(cache=True, inline="always")
def _chord_bound_sc(qa, qb, sba, cba, sca, cca, sbb, cbb, scb, ccb, p0, p1, l1, l2):
    """:func:`_chord_bound_of` given the sines and cosines of the ends' B and C."""
    f0x, f0y, f0z = _tip(qa[0], qa[1], qa[2], sba, cba, sca, cca, l1, l2, False)
    f1x, f1y, f1z = _tip(qb[0], qb[1], qb[2], sbb, cbb, scb, ccb, l1, l2, False)
    return chord_tip_bound(f0x, f0y, f0z, f1x, f1y, f1z, qa[3], qa[4], qb[3], qb[4], p0, p1, l1, l2)


@njit(cache=True, inline="always")
def _axis_curvature(q0, q1, ua, ub, a0, a1, theta):
    """A sharper curvature part (a chord length, at v = 1/2) of a block's axis deviation than
    :func:`deviation_bound`'s. d(v) = A(v) - r(v), A the block's axis, r = a(u(v)) on its great
    circle at angular speed w = theta (ub - ua): the second derivative of d is G(B, C) + w^2 r with
    G = -a dB^2 + 2 cos B h' dB dC - sin B h dC^2 (h = (cos C, sin C, 0), h' = (-sin C, cos C, 0)),
    and its third derivative is at most (|dB| + |dC|)^3 + w^3 long: the second is at most its value
    at the middle plus half of that, and d(v) lies within 4 v (1 - v) times an eighth of it of the
    line between its ends."""
    db = q1[3] - q0[3]
    dc = q1[4] - q0[4]
    bm = q0[3] + 0.5 * db
    cm = q0[4] + 0.5 * dc
    sb, cb, sc, cc = math.sin(bm), math.cos(bm), math.sin(cm), math.cos(cm)
    w = theta * (ub - ua)
    rx, ry, rz = slerp(a0, a1, theta, ua + 0.5 * (ub - ua))
    kp = 2.0 * cb * db * dc
    kh = sb * dc * dc
    dd = db * db
    gx = -dd * sb * cc - kp * sc - kh * cc + w * w * rx
    gy = -dd * sb * sc + kp * cc - kh * sc + w * w * ry
    gz = -dd * cb + w * w * rz
    s = abs(db) + abs(dc)
    m = math.sqrt(gx * gx + gy * gy + gz * gz) + 0.5 * (s * s * s + w * w * w)
    return m / 8.0 + 1e-15


#: margins of a sample's bound over rounding (mm, rad): a sample is skipped only where its bound is
#: below the largest value sampled by more than these
SKIP_MM = 1e-9
SKIP_RAD = 1e-12


@njit(cache=True, inline="always")
def block_deviation(q0, q1, ua, ub, p0, p1, a0, a1, theta, l1, l2, tcp, samples, bt, ba, et, ea):
    """Sampled tip (mm) and axis (rad) deviation of one block (SPEC 9), v = k / samples.

    q0, q1 : (X, Y, Z, B, C) block end poses (mm, rad); ua, ub : the block's part of the segment;
    p0, p1 : the segment's CL tips; a0, a1 : its CL axes; theta : the angle between them.

    bt, ba : the block's :func:`deviation_bound` (mm, rad) with its end terms ``et`` (mm, the ends'
    distance from the chord) and ``ea`` (rad, the ends' axis error); ``inf``: none. The curvature
    parts of the bounds (that one's, and the sharper ones of :func:`chord_tip_bound` and
    :func:`_axis_curvature`) shrink as 4 v (1 - v) towards the ends: at v the tip is within
    4 v (1 - v) (bt - et) + et of the chord (the ends' line is within et of it) and the axis within
    4 v (1 - v) (ba - ea) + pi/2 ea of a(u). The samples are taken from v = 1/2 outwards; the tip
    or the axis of a sample is left out where its bound is below the largest value already sampled
    (by ``SKIP_MM``, ``SKIP_RAD``), and the sampling stops where both are: no value left out could
    be larger, so the result is the full sampling's, bit for bit. (In tcp mode every tip is
    sampled: it costs no sine, and its deviation is rounding alone, below any bound's margin.)
    """
    tip = 0.0
    ang = 0.0
    # (a singular pose, B = 0, stands up to singular_tol off a(u) at an inner end: no skipping)
    skip = math.isfinite(bt) and math.isfinite(ba) and q0[3] != 0.0 and q1[3] != 0.0
    mt = bt - et
    ma = ba - ea
    ea_v = 0.5 * math.pi * ea
    mc = math.inf
    if skip and samples >= 16:        # (not worth it for a few samples)
        if not tcp:
            cb_, cc_ = _chord_bound_of(q0, q1, p0, p1, l1, l2)
            if cb_ < bt:
                mt = cc_
                et = cb_ - cc_ + SKIP_MM   # (the ends' part, its rounding covered)
        mc = _axis_curvature(q0, q1, ua, ub, a0, a1, theta)
    h = samples // 2
    for j in range(samples - h + 1):
        need_t = True
        need_a = True
        if skip and j > 0:
            v = (h - j) / samples if h - j >= 0 else (h + j) / samples
            f = 4.0 * v * (1.0 - v)
            need_t = tcp or not f * mt + et + SKIP_MM < tip
            x = 0.5 * (f * mc + ea)
            ax = min(f * ma + ea_v, 2.0 * math.asin(x) if x < 1.0 else math.pi)
            need_a = not ax + SKIP_RAD < ang
            if not (need_t or need_a):
                break
        for side in range(2):
            if side == 0:
                k = h - j
            else:
                k = h + j
            if k < 0 or k > samples or (side == 1 and j == 0):
                continue
            v = k / samples
            x = q0[0] + v * (q1[0] - q0[0])
            y = q0[1] + v * (q1[1] - q0[1])
            z = q0[2] + v * (q1[2] - q0[2])
            b = q0[3] + v * (q1[3] - q0[3])
            c = q0[4] + v * (q1[4] - q0[4])
            sb = cb = sc = cc = 0.0
            if need_a or not tcp:
                sb = math.sin(b)          # once for the tip and the axis
                cb = math.cos(b)
                sc = math.sin(c)
                cc = math.cos(c)
            if need_t:
                tx, ty, tz = _tip(x, y, z, sb, cb, sc, cc, l1, l2, tcp)
                tip = max(tip, chord_distance(tx, ty, tz, p0, p1))
            if need_a:
                rx, ry, rz = slerp(a0, a1, theta, ua + v * (ub - ua))
                ax0, ax1, ax2 = axis_of(sb, cb, sc, cc)
                ang = max(ang, axis_angle(ax0, ax1, ax2, rx, ry, rz))
    return tip, ang


#: :func:`block_deviation` compiled as a function of its own, for :func:`_segments`, which calls
#: it at four places: numba's inlining types and optimises a callee again at every call site, the
#: largest part of the linearisation's compile. (The verifier's kernel, whose error model is
#: numpy's, inlines it.)
_block_deviation = njit(cache=True)(getattr(block_deviation, "py_func", block_deviation))


@njit(cache=True, inline="always")
def _pose_words(p0, p1, u, sb, cb, sc, cc, l1, l2, tcp):
    """X Y Z words of the pose whose tip is the chord point p(u) (sb ... cc: the sines and cosines of
    its B and C): tip or pivot (eq 7)."""
    x = p0[0] + u * (p1[0] - p0[0])
    y = p0[1] + u * (p1[1] - p0[1])
    z = p0[2] + u * (p1[2] - p0[2])
    if tcp:
        return x, y, z
    return pivot_of(x, y, z, sb, cb, sc, cc, l1, l2)


@njit(cache=True)
def pose_at(a0, a1, theta, singular_tol, ku, kb, kc, n, u):
    """Tracked pose (B, C) at position u (knot units), the tracking refined to include u.

    A knot's own pose where u is one; inside a singular stretch B = 0 and C linear between the
    knots around u; else tracked on from the last knot before u to u, in the largest dyadic steps,
    each halved while C changes by more than 5 deg (as in :func:`track`).
    """
    lo = 0
    hi = n - 1
    while hi - lo > 1:                    # last knot <= u
        mid = (lo + hi) // 2
        if ku[mid] <= u:
            lo = mid
        else:
            hi = mid
    if ku[lo] == u:
        return kb[lo], kc[lo]
    if ku[hi] == u:
        return kb[hi], kc[hi]
    x, y, z = slerp(a0, a1, theta, u / U_ONE)
    if math.atan2(math.hypot(x, y), z) <= singular_tol:
        f = (u - ku[lo]) / (ku[hi] - ku[lo])
        return 0.0, kc[lo] + f * (kc[hi] - kc[lo])
    pos = ku[lo]
    bp = kb[lo]
    cp = kc[lo]
    while pos < u:
        h = lowbit(pos) if pos > 0 else U_ONE
        while h > u - pos:
            h >>= 1
        while True:
            x, y, z = slerp(a0, a1, theta, (pos + h) / U_ONE)
            if math.atan2(math.hypot(x, y), z) <= singular_tol:
                nb = 0.0
                nc = cp
                break
            nb, nc = nearest_pose(x, y, z, bp, cp)
            if abs(nc - cp) <= MAX_DC or h == 1:
                break
            h >>= 1
        pos += h
        bp = nb
        cp = nc
    return bp, cp


@njit(cache=True, parallel=True)
def linearise(xyz, axis, seg, words, bc, times, over_k, over_q, over_t, l1, l2, tcp, tip_tol, axis_tol,
              singular_tol, k_dl, measure, longest=True, room=4.0):
    """Split the cutting segments into blocks within tolerance (SPEC 9).

    Parameters
    ----------
    xyz, axis : ndarray, shape (n, 3)
        CL tips (mm) and unit axes of the points.
    seg : ndarray of int64, shape (m,)
        The cutting segments: segment s runs from point ``seg[s] - 1`` to ``seg[s]``.
    words, bc : ndarray, shape (n, 3) and (n, 2)
        The chosen pose of every point as written: X Y Z words (pivot in joint mode, tip in tcp
        mode, mm) and model B, C (rad).
    times : ndarray, shape (n,)
        Time t_s of the segment into each point, s.
    over_k, over_q, over_t : ndarray, shapes (k,), (k, 5), (k,)
        Segments (indices into ``seg``, ascending) that end in another pose than their point's
        (the pose before a reconfiguration there: X Y Z words, B, C) and the time taken off their
        t_s.
    l1, l2 : float
        Head offsets, mm.
    tcp : bool
        Output mode tcp (X Y Z words are the tip).
    tip_tol, axis_tol : float
        mm and rad.
    singular_tol : float
        rad (SPEC 2).
    k_dl : float
        Eq-12 rotary length factor, mm/rad.
    measure : bool
        Sample every block's deviation; else only those whose analytic bound
        (:func:`deviation_bound`) exceeds ``EXACT_SHARE`` of a tolerance, the others reporting that bound.
    longest : bool
        Blocks as long as the tolerance lets them be (:func:`_greedy`, issue 21 item 5); else SPEC
        9's halving alone (:func:`_halving`; the benchmarks' "before").
    room : float
        Rows a segment the blocks get at first (more where they need it; rows not written cost no
        memory). It changes no result.

    Returns
    -------
    nblk : ndarray of int64, shape (m,)
        Blocks of each segment (1: as before).
    status : ndarray of int8, shape (m,)
        ``OK``; ``SWING`` (the tracked pose at u = 1 is not the end pose: one block, not
        admissible); ``UNSPLIT`` (still out of tolerance after 16 levels, 26 at a singular stretch: not
        admissible).
    dev : ndarray, shape (m, 4)
        Tip (mm) and axis (rad) deviation of the segment as one block, then the largest over its
        blocks as written. Unless ``measure``, a segment out of tolerance at v = 1/2 keeps that
        sample as its one-block deviation (it is split in any case).
    first : ndarray of int64, shape (m,)
        Row of the segment's first block in ``rows`` (-1 for segments of one block).
    rows : ndarray, shape (k, 7)
        Blocks of the split segments, in order: u (0-1] of the block end, X Y Z words, B, C,
        block time (s).
    """
    m = seg.shape[0]
    nblk = np.ones(m, np.int64)
    status = np.zeros(m, np.int8)
    dev = np.zeros((m, 4))
    first = np.full(m, -1, np.int64)
    # the override of each segment (-1: none), as a pass in segment order takes them
    ov = np.full(m, -1, np.int64)
    o = 0
    for s in range(m):
        if o < over_k.shape[0] and over_k[o] == s:
            ov[s] = o
            o += 1
    # The segments in a few chunks on all cores (core/parallel.py), each chunk writing its blocks
    # into its own region of a stage; a chunk whose region is full stops before the segment that
    # does not fit and goes on in a next round, in a new stage with more room. The blocks then go
    # to ``rows`` in segment order.
    lo = np.empty(CHUNKS, np.int64)
    hi = np.empty(CHUNKS, np.int64)
    for q in range(CHUNKS):
        lo[q], hi[q] = chunk(q, 0, m)
    nxt = lo.copy()                      # next segment of each chunk
    need = np.zeros(CHUNKS, np.int64)    # rows of the segment a chunk stopped at
    done = np.zeros(CHUNKS, np.int64)    # rows written by each chunk so far
    loc = np.full(m, -1, np.int64)       # row of a split segment's first block in its stage
    rnd = np.zeros(m, np.int64)          # and the round of that stage
    stages = [np.empty((0, 7))]
    base = np.zeros(CHUNKS + 1, np.int64)
    k = 0
    while True:
        left = False
        for q in range(CHUNKS):
            left = left or nxt[q] < hi[q]
        if not left:
            break
        for q in range(CHUNKS):   # room: ``room`` rows a segment at first, then as the chunk went on
            cap = 0
            if nxt[q] < hi[q]:
                per = room if nxt[q] == lo[q] else 1.5 * max(done[q], 1) / (nxt[q] - lo[q])
                cap = need[q] + int(per * (hi[q] - nxt[q])) + 16
            base[q + 1] = base[q] + cap
        stage = np.empty((base[CHUNKS], 7))
        k += 1
        for q in prange(CHUNKS):
            if nxt[q] < hi[q]:
                # the scratch of the chunk: knots (grown where a track needs more), blocks of a segment
                ku = np.empty(4096, np.int64)
                kb = np.empty(4096)
                kc = np.empty(4096)
                leaf_u = np.empty(MAX_LEAVES, np.int64)
                leaf_q = np.empty((MAX_LEAVES, 5))
                leaf_d = np.empty((MAX_LEAVES, 2))
                s = nxt[q]
                r = base[q]
                while True:
                    s, r, need[q], knots = _segments(s, hi[q], xyz, axis, seg, words, bc, times, ov, over_q, over_t,
                                                     l1, l2, tcp, tip_tol, axis_tol, singular_tol, k_dl, measure,
                                                     longest, nblk,
                                                     status, dev, stage, r, base[q + 1], loc, rnd, k, ku, kb, kc,
                                                     leaf_u, leaf_q, leaf_d)
                    if knots == 0:
                        break
                    ku = np.empty(2 * knots, np.int64)
                    kb = np.empty(2 * knots)
                    kc = np.empty(2 * knots)
                done[q] += r - base[q]
                nxt[q] = s
        stages.append(stage)
    nrows = 0
    for s in range(m):
        if loc[s] >= 0:
            first[s] = nrows
            nrows += nblk[s]
    rows = np.empty((nrows, 7))
    for j in range(1, k + 1):
        stage = stages[j]
        for q in prange(CHUNKS):
            for s in range(lo[q], hi[q]):
                if loc[s] >= 0 and rnd[s] == j:
                    rows[first[s]:first[s] + nblk[s]] = stage[loc[s]:loc[s] + nblk[s]]
    return nblk, status, dev, first, rows


#: the largest admissible step is found to within this share of the block (a 1/32 longer block
#: is out of tolerance; issue 21 item 5)
REFINE = 32
#: joint mode: a block's tool axis keeps within this many ``axis_tol`` of a(u) at the u where its
#: tip projects onto the chord (as the planned motion's check and LinuxCNC's tests measure it;
#: SPEC 11 allows 2 for the blended motion). The tip lags along the chord where B and C turn, and
#: where a(u) turns fast in u (C spinning about a steep axis) that lag is an angle.
LAG_SHARE = 1.5


@njit(cache=True)
def _judge(qa, qb, ta, tb, fa, fb, p0, p1, a0, a1, theta, l1, l2, tcp, eax, chord, tip_tol, axis_tol, measure):
    """Tip (mm) and axis (rad) deviation of the block [fa, fb] of a segment from pose qa to qb as
    the linearisation judges it: the analytic bounds (:func:`_bound`, :func:`chord_tip_bound`),
    sampled (:func:`block_deviation`) where they do not show it within both tolerances, or always
    with ``measure``; the first sample at v = 1/2 (out of tolerance there is out). ``ta, tb``: the
    sines and cosines of the ends' B and C (:func:`_trig`); ``eax``: the segment's end axis error
    (rad); ``chord``: its length (mm).

    Returns ``(tip, axis, ok, ratio)``: ``ok`` where both are within tolerance and, in joint mode,
    the axis within ``LAG_SHARE`` axis_tol of a(u) at the tip's projection (:func:`_lag_axis`; a
    bound first: the axis deviation plus theta times the tip's distance from p(u(v)) over the
    chord); ``ratio``: the largest of the three over its bound (the search's guide, deviations
    growing as the square of the block's length)."""
    dt, da = _bound(qa[3], qa[4], qb[3], qb[4], ta[0], tb[0], fa, fb, theta, l1, l2, tcp, eax, 0.0)
    lag = dt          # (joint mode: the tip from p(u(v)), ends on the chord)
    # at a singular stretch (B = 0 at an end) where the tip stands (the block's part of the chord
    # is below the tolerance), the head turns C about it: the tip must stay within the tolerance of
    # the point in every direction, not only of the chord (the L1 swing may run along it), so the
    # bound decides, not the samples
    held = -1.0
    if not tcp and (qa[3] == 0.0 or qb[3] == 0.0) and chord * (fb - fa) <= tip_tol:
        held = dt
    if not (measure or tcp or dt <= tip_tol) and da <= axis_tol:
        dt = min(dt, _chord_bound_sc(qa, qb, ta[0], ta[1], ta[2], ta[3], tb[0], tb[1], tb[2], tb[3], p0, p1,
                                     l1, l2)[0])
    if measure or not (dt <= tip_tol and da <= axis_tol):
        bt, ba = dt, da
        dt, da = _block_deviation(qa, qb, fa, fb, p0, p1, a0, a1, theta, l1, l2, tcp, 2, bt, ba, 0.0, eax)
        if measure or (dt <= tip_tol and da <= axis_tol):
            dt, da = _block_deviation(qa, qb, fa, fb, p0, p1, a0, a1, theta, l1, l2, tcp, SAMPLES, bt, ba, 0.0, eax)
    dt = max(dt, held)
    ok = dt <= tip_tol and da <= axis_tol
    ratio = max(dt / tip_tol, da / axis_tol)
    if not tcp and chord > 0.0:
        pa = da + theta * lag / chord
        if ok and pa > LAG_SHARE * axis_tol:
            pa = _lag_axis(qa, qb, fa, fb, p0, p1, a0, a1, theta, l1, l2, SAMPLES)
        ok = ok and pa <= LAG_SHARE * axis_tol
        ratio = max(ratio, pa / (LAG_SHARE * axis_tol))
    return dt, da, ok, ratio


@njit(cache=True)
def _lag_axis(qa, qb, fa, fb, p0, p1, a0, a1, theta, l1, l2, samples):
    """Largest angle (rad) of a joint-mode block's tool axis from a(u) at the u where its tip
    projects onto the chord p0 p1 (clamped to [0, 1]), v = k / samples (the ends: on the chord)."""
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    dz = p1[2] - p0[2]
    dd = dx * dx + dy * dy + dz * dz
    worst = 0.0
    for k in range(1, samples):
        v = k / samples
        b = qa[3] + v * (qb[3] - qa[3])
        c = qa[4] + v * (qb[4] - qa[4])
        sb, cb, sc, cc = math.sin(b), math.cos(b), math.sin(c), math.cos(c)
        tx, ty, tz = tip_of(qa[0] + v * (qb[0] - qa[0]), qa[1] + v * (qb[1] - qa[1]), qa[2] + v * (qb[2] - qa[2]),
                            sb, cb, sc, cc, l1, l2)
        u = min(1.0, max(0.0, ((tx - p0[0]) * dx + (ty - p0[1]) * dy + (tz - p0[2]) * dz) / dd))
        rx, ry, rz = slerp(a0, a1, theta, u)
        ax0, ax1, ax2 = axis_of(sb, cb, sc, cc)
        worst = max(worst, axis_angle(ax0, ax1, ax2, rx, ry, rz))
    return worst


@njit(cache=True)
def _pose(u, closed, a0, a1, theta, b0, c0, singular_tol, ku, kb, kc, n, p0, p1, l1, l2, tcp):
    """The inner block end at ``u`` (knot units): the tracked pose there (the closed form of the
    start pose (b0, c0), else :func:`pose_at` on the knots) with its tip on the chord p(u).
    Returns its X Y Z words, B, C and their sines and cosines (:func:`_trig`)."""
    if closed:
        b, c = continuous_pose(a0, a1, theta, b0, c0, u / U_ONE)
    else:
        b, c = pose_at(a0, a1, theta, singular_tol, ku, kb, kc, n, u)
    t = (math.sin(b), math.cos(b), math.sin(c), math.cos(c))
    x, y, z = _pose_words(p0, p1, u / U_ONE, t[0], t[1], t[2], t[3], l1, l2, tcp)
    return (x, y, z, b, c), t


@njit(cache=True, inline="always")
def _deepest(qa, qb):
    """Levels a block may be split to: ``MAX_LEVELS``, or ``SINGULAR_LEVELS`` where an end is
    singular (B = 0)."""
    return SINGULAR_LEVELS if qa[3] == 0.0 or qb[3] == 0.0 else MAX_LEVELS


@njit(cache=True)
def _greedy(q0, q1, t0, t1, dt0, da0, p0, p1, a0, a1, theta, closed, singular_tol, ku, kb, kc, n, l1, l2, tcp, eax,
            chord, tip_tol, axis_tol, measure, leaf_u, leaf_q, leaf_d):
    """Blocks of a segment out of tolerance as one block (deviation ``dt0, da0``), each as long as
    the tolerance lets it be (issue 21 item 5): from the start, the longest block within tolerance
    (:func:`_judge`) to within ``1 / REFINE`` of its length, then the next from its end.

    Each search starts from the last block's length (the first from the square law of a deviation:
    ``0.99 / sqrt(max(dt0 / tip_tol, da0 / axis_tol))`` of u) and goes on to where the square
    law puts the tolerance by the last end's deviations (:func:`_judge`'s ratio), kept to at least
    halving in, at most doubling out, and a quarter inside a bracket of an end within and one out.
    Then one block fewer of equal parts of u, if all of them are within (the search's 1/REFINE may
    cost a block); else, where the last block is less than half the one before, the same number of
    equal blocks, if all are within: no short last block.

    Where the square law asks for two, the two halves first: within, they are the fewest.

    Writes the leaves (block ends in knot units, their poses, the blocks' [fa, fb]) to
    ``leaf_u, leaf_q, leaf_d``; returns ``(leaves, worst tip, worst axis, failed)``. ``failed``: a
    block shorter than SPEC 9's deepest halving was out of tolerance, or the leaves ran out; the
    caller then halves (:func:`_halving`), as SPEC 9 does."""
    grow = math.sqrt(max(dt0 / tip_tol, da0 / axis_tol))    # the one block's length over the longest
    k = max(2.0, math.ceil(grow))
    if k == 2.0 and leaf_u.shape[0] >= 2:   # two halves within are the fewest (one block is out)
        ok, w0, w1 = _equal(2, 0, q0, q1, t0, t1, p0, p1, a0, a1, theta, closed, singular_tol, ku, kb, kc, n, l1, l2,
                            tcp, eax, chord, tip_tol, axis_tol, measure, leaf_u, leaf_q, leaf_d)
        if ok:
            return 2, w0, w1, False
    # the length tried first: where the square law puts the tolerance
    span = max(1, int(0.99 * U_ONE / max(1.0, grow)))
    nl = 0
    ua = 0
    qa = q0
    ta = t0
    worst_t = 0.0
    worst_a = 0.0
    last = 0
    while ua < U_ONE:
        fa = ua / U_ONE
        if nl >= leaf_u.shape[0]:
            return nl, worst_t, worst_a, True
        # an end within (good) and the first out (bad; U_ONE + 1: none known, and [0, 1] is out)
        good = -1
        gq, gt, gd0, gd1 = qa, ta, 0.0, 0.0
        bad = U_ONE if ua == 0 else U_ONE + 1
        ub = min(ua + span, bad - 1)
        if U_ONE - ua <= span + span // REFINE:
            ub = min(U_ONE, bad - 1)   # (the end first where it may reach it)
        while True:
            if ub == U_ONE:
                qb, tb = q1, t1
            else:
                qb, tb = _pose(ub, closed, a0, a1, theta, q0[3], q0[4], singular_tol, ku, kb, kc, n, p0, p1, l1, l2,
                               tcp)
            if ub - ua < (U_ONE >> _deepest(qa, qb)):
                return nl, worst_t, worst_a, True
            dt, da, ok, ratio = _judge(qa, qb, ta, tb, fa, ub / U_ONE, p0, p1, a0, a1, theta, l1, l2, tcp, eax, chord,
                                       tip_tol, axis_tol, measure)
            ln = ub - ua
            if ok:
                good, gq, gt, gd0, gd1 = ub, qb, tb, dt, da
                if good == U_ONE:
                    break
            else:
                bad = ub
            # the next end: where the square law puts the tolerance (a little inside), kept to
            # at least halving (in), at most doubling (out), a quarter inside the bracket
            want = ln / math.sqrt(ratio) if ratio > 0.0 else 2.0 * ln
            want = ua + 0.99 * want
            if good < 0:
                ub = int(min(max(want, ua + ln // 2), ub - max(1, ln // REFINE)))
            elif bad > U_ONE:
                ub = int(min(max(want, good + max(1, ln // REFINE)), ua + 2 * ln, U_ONE))
            else:
                q = (bad - good) // 4
                ub = int(min(max(want, good + q), bad - q))
                if bad - good <= max(1, (good - ua) // REFINE) or ub <= good or ub >= bad:
                    break
        _leaf(leaf_u, leaf_q, leaf_d, nl, good, gq, fa, good / U_ONE)
        nl += 1
        worst_t = max(worst_t, gd0)
        worst_a = max(worst_a, gd1)
        last = good - ua
        if good < U_ONE:
            span = good - ua
        ua, qa, ta = good, gq, gt
    # one block fewer of equal parts (the search stops within 1/REFINE of the longest, which may
    # cost a block), else the same number where the last is short; where all are within (the
    # leaves' second half as scratch)
    h = leaf_u.shape[0] // 2
    if nl < 3 or 2 * nl > leaf_u.shape[0]:
        return nl, worst_t, worst_a, False
    for k in (nl - 1, nl):
        if k == nl and 2 * last >= span:
            break
        ok, w0, w1 = _equal(k, h, q0, q1, t0, t1, p0, p1, a0, a1, theta, closed, singular_tol, ku, kb, kc, n, l1,
                            l2, tcp, eax, chord, tip_tol, axis_tol, measure, leaf_u, leaf_q, leaf_d)
        if ok:
            _move(leaf_u, leaf_q, leaf_d, h, k)
            return k, w0, w1, False
    return nl, worst_t, worst_a, False


@njit(cache=True)
def _equal(k, at, q0, q1, t0, t1, p0, p1, a0, a1, theta, closed, singular_tol, ku, kb, kc, n, l1, l2, tcp, eax, chord,
           tip_tol, axis_tol, measure, leaf_u, leaf_q, leaf_d):
    """``k`` blocks of equal parts of u, written to the leaves from row ``at`` on: ``(all within
    tolerance, worst tip, worst axis)``; it stops at the first block out."""
    ua = 0
    qa = q0
    ta = t0
    w0 = 0.0
    w1 = 0.0
    for j in range(1, k + 1):
        ub = (j * U_ONE) // k
        if j == k:
            qb, tb = q1, t1
        else:
            qb, tb = _pose(ub, closed, a0, a1, theta, q0[3], q0[4], singular_tol, ku, kb, kc, n, p0, p1, l1, l2,
                           tcp)
        dt, da, ok, _ = _judge(qa, qb, ta, tb, ua / U_ONE, ub / U_ONE, p0, p1, a0, a1, theta, l1, l2, tcp, eax,
                               chord, tip_tol, axis_tol, measure)
        if not ok:
            return False, w0, w1
        _leaf(leaf_u, leaf_q, leaf_d, at + j - 1, ub, qb, ua / U_ONE, ub / U_ONE)
        w0 = max(w0, dt)
        w1 = max(w1, da)
        ua, qa, ta = ub, qb, tb
    return True, w0, w1


@njit(cache=True)
def _move(leaf_u, leaf_q, leaf_d, at, k):
    """Rows ``at .. at + k - 1`` of the leaves to rows ``0 .. k - 1``."""
    for j in range(k):
        leaf_u[j] = leaf_u[at + j]
        for q in range(5):
            leaf_q[j, q] = leaf_q[at + j, q]
        leaf_d[j, 0] = leaf_d[at + j, 0]
        leaf_d[j, 1] = leaf_d[at + j, 1]


@njit(cache=True, inline="always")
def _leaf(leaf_u, leaf_q, leaf_d, k, ub, qb, fa, fb):
    """Block ``k`` of a segment: its end (knot units), end pose, and part [fa, fb] of the segment."""
    leaf_u[k] = ub
    for q in range(5):
        leaf_q[k, q] = qb[q]
    leaf_d[k, 0] = fa
    leaf_d[k, 1] = fb


@njit(cache=True)
def _halving(q0, q1, t0, t1, dt0, da0, st_u, st_q, st_t, p0, p1, a0, a1, theta, closed, singular_tol, ku, kb, kc, n,
             l1, l2, tcp, eax, chord, tip_tol, axis_tol, measure, leaf_u, leaf_q, leaf_d):
    """SPEC 9's linearisation of a segment out of tolerance as one block (deviation ``dt0, da0``):
    split at its middle u, recursively, depth first so that the leaves come out in order, to
    ``MAX_LEVELS`` (``SINGULAR_LEVELS`` where an end is singular). ``st_u, st_q, st_t``: the DFS
    stack (ua, ub, level; the end poses; their sines and cosines). Returns as :func:`_greedy`;
    ``failed``: a deepest block is out of tolerance (not admissible)."""
    sp = 0
    _push(st_u, st_q, st_t, 0, 0, U_ONE, 0, q0, q1, t0, t1)
    nl = 0
    worst_t = 0.0
    worst_a = 0.0
    failed = False
    while sp >= 0:
        ua = st_u[sp, 0]
        ub = st_u[sp, 1]
        lev = st_u[sp, 2]
        qa = (st_q[sp, 0], st_q[sp, 1], st_q[sp, 2], st_q[sp, 3], st_q[sp, 4])
        qb = (st_q[sp, 5], st_q[sp, 6], st_q[sp, 7], st_q[sp, 8], st_q[sp, 9])
        ta = (st_t[sp, 0], st_t[sp, 1], st_t[sp, 2], st_t[sp, 3])
        tb = (st_t[sp, 4], st_t[sp, 5], st_t[sp, 6], st_t[sp, 7])
        sp -= 1
        fa = ua / U_ONE
        fb = ub / U_ONE
        if lev == 0:
            dt = dt0
            da = da0
            ok = False
        else:
            dt, da, ok, _ = _judge(qa, qb, ta, tb, fa, fb, p0, p1, a0, a1, theta, l1, l2, tcp, eax, chord, tip_tol,
                                   axis_tol, measure)
        # a split must leave room for the leaves of the blocks still on the stack (at the deepest
        # level SPEC 9's tolerances alone decide)
        if ok or lev >= _deepest(qa, qb) or nl + sp + 3 > leaf_u.shape[0]:
            if not (dt <= tip_tol and da <= axis_tol):
                failed = True
            _leaf(leaf_u, leaf_q, leaf_d, nl, ub, qb, fa, fb)
            nl += 1
            worst_t = max(worst_t, dt)
            worst_a = max(worst_a, da)
            continue
        um = (ua + ub) // 2
        qm, tm = _pose(um, closed, a0, a1, theta, q0[3], q0[4], singular_tol, ku, kb, kc, n, p0, p1, l1, l2, tcp)
        sp += 1                       # right half first: the left comes off the stack first
        _push(st_u, st_q, st_t, sp, um, ub, lev + 1, qm, qb, tm, tb)
        sp += 1
        _push(st_u, st_q, st_t, sp, ua, um, lev + 1, qa, qm, ta, tm)
    return nl, worst_t, worst_a, failed


@njit(cache=True, inline="always")
def _push(st_u, st_q, st_t, sp, ua, ub, lev, qa, qb, ta, tb):
    """Row ``sp`` of :func:`_halving`'s stack: the block [ua, ub] at level ``lev``, its end poses
    and their sines and cosines."""
    st_u[sp, 0] = ua
    st_u[sp, 1] = ub
    st_u[sp, 2] = lev
    for q in range(5):
        st_q[sp, q] = qa[q]
        st_q[sp, 5 + q] = qb[q]
    for q in range(4):
        st_t[sp, q] = ta[q]
        st_t[sp, 4 + q] = tb[q]


@njit(cache=True)
def _segments(s0, s1, xyz, axis, seg, words, bc, times, ov, over_q, over_t, l1, l2, tcp, tip_tol, axis_tol,
              singular_tol, k_dl, measure, longest, nblk, status, dev, rows, r0, r1, loc, rnd, k_round, ku, kb, kc,
              leaf_u, leaf_q, leaf_d):
    """Linearise cutting segments ``s0`` to ``s1 - 1`` (the work of :func:`linearise`, its arguments
    and outputs; ``ov``: the index of each segment's override, -1 for none).

    The blocks of the split segments go to ``rows[r0:r1]``, in order; ``loc`` gets the row of each
    one's first block, ``rnd`` ``k_round``. Where a segment's blocks do not fit, or its track's knots
    do not fit in ``ku, kb, kc``, it stops before it. ``leaf_u, leaf_q, leaf_d`` (``2 ** MAX_LEVELS``
    rows) are scratch for a segment's blocks. (The scratch is not grown here: an array that a loop
    may replace costs reference counts on every pass.)

    Returns
    -------
    s : int
        The segment it stopped before (``s1``: all done).
    r : int
        The row after the last one written.
    need : int
        Rows of segment ``s`` where they did not fit, else 0.
    knots : int
        Knots of segment ``s``'s track where they did not fit, else 0.
    """
    # DFS stack of blocks: ua, ub (knot units), level; the two end poses; their sines and cosines
    # (_trig). Poses, points and axes are tuples here: an array passed on costs atomic reference counts.
    st_u = np.empty((SINGULAR_LEVELS + 2, 3), np.int64)
    st_q = np.empty((SINGULAR_LEVELS + 2, 10))
    st_t = np.empty((SINGULAR_LEVELS + 2, 8))
    r = r0
    for s in range(s0, s1):
        p = seg[s]
        p0 = (xyz[p - 1, 0], xyz[p - 1, 1], xyz[p - 1, 2])      # the segment's CL tips and axes
        p1 = (xyz[p, 0], xyz[p, 1], xyz[p, 2])
        a0 = (axis[p - 1, 0], axis[p - 1, 1], axis[p - 1, 2])
        a1 = (axis[p, 0], axis[p, 1], axis[p, 2])
        # its end poses
        q0 = (words[p - 1, 0], words[p - 1, 1], words[p - 1, 2], bc[p - 1, 0], bc[p - 1, 1])
        ts = times[p]
        if ov[s] >= 0:
            o = ov[s]
            q1 = (over_q[o, 0], over_q[o, 1], over_q[o, 2], over_q[o, 3], over_q[o, 4])
            ts -= over_t[o]
        else:
            q1 = (words[p, 0], words[p, 1], words[p, 2], bc[p, 0], bc[p, 1])
        theta = arc_angle(a0, a1)
        t0 = _trig(q0)
        t1 = _trig(q1)
        e0 = axis_angle(t0[0] * t0[3], t0[0] * t0[2], t0[1], a0[0], a0[1], a0[2])
        e1 = axis_angle(t1[0] * t1[3], t1[0] * t1[2], t1[1], a1[0], a1[1], a1[2])
        eax = max(e0, e1)
        btip, bax = _bound(q0[3], q0[4], q1[3], q1[4], t0[0], t1[0], 0.0, 1.0, theta, l1, l2, tcp, eax, 0.0)
        if not measure and btip <= EXACT_SHARE * tip_tol and bax <= EXACT_SHARE * axis_tol:
            dev[s, 0] = btip
            dev[s, 1] = bax
            dev[s, 2] = btip
            dev[s, 3] = bax
            continue
        dt, da = tip_tol, axis_tol
        if not (measure or (btip <= tip_tol and bax <= axis_tol)):
            # v = 1/2 first: out of tolerance there is split, its one-block deviation left at that
            # sample (only the report shows it, and the report measures)
            dt, da = _block_deviation(q0, q1, 0.0, 1.0, p0, p1, a0, a1, theta, l1, l2, tcp, 2, btip, bax, 0.0, eax)
        if dt <= tip_tol and da <= axis_tol:
            dt, da = _block_deviation(q0, q1, 0.0, 1.0, p0, p1, a0, a1, theta, l1, l2, tcp, SAMPLES, btip, bax, 0.0,
                                     eax)
        dev[s, 0] = dt
        dev[s, 1] = da
        dev[s, 2] = dt
        dev[s, 3] = da
        if dt <= tip_tol and da <= axis_tol:
            continue
        # track from q0, the end pose must be q1 (SPEC 9 admissibility, limits aside); knots only
        # where the arc comes near the pole (else the tracked poses are the continuous branch)
        closed, b1, c1 = closed_form(a0, a1, theta, q0[3], q0[4], singular_tol)
        n, c_reg, fl = 0, c1, CLOSED_FORM
        if not closed:
            n, b1, c1, c_reg, fl = track(a0, a1, q0[3], q0[4], singular_tol, q1[4], ku, kb, kc)
            if n > ku.shape[0]:
                return s, r, 0, n
        tolc = math.radians(1e-6)
        if fl & 1:     # singular end: B = 0 there and its C within 90 deg of the last regular C
            same = q1[3] == 0.0 and abs(q1[4] - c_reg) <= 0.5 * math.pi
        else:
            same = abs(b1 - q1[3]) <= tolc and abs(c1 - q1[4]) <= tolc
        if not same:
            status[s] = SWING
            continue
        chord = math.sqrt((p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2)
        # the largest admissible steps (issue 21 item 5); where they fail, SPEC 9's halving
        failed = True
        if longest:
            nl, worst_t, worst_a, failed = _greedy(q0, q1, t0, t1, dev[s, 0], dev[s, 1], p0, p1, a0, a1, theta, closed,
                                                   singular_tol, ku, kb, kc, n, l1, l2, tcp, eax, chord, tip_tol,
                                                   axis_tol, measure, leaf_u, leaf_q, leaf_d)
        if failed:
            nl, worst_t, worst_a, failed = _halving(q0, q1, t0, t1, dev[s, 0], dev[s, 1], st_u, st_q, st_t, p0, p1,
                                                    a0, a1, theta, closed, singular_tol, ku, kb, kc, n, l1, l2, tcp,
                                                    eax, chord, tip_tol, axis_tol, measure, leaf_u, leaf_q, leaf_d)
        if failed:
            status[s] = UNSPLIT
        dev[s, 2] = worst_t
        dev[s, 3] = worst_a
        if nl == 1:
            continue
        if nl > r1 - r:
            return s, r, nl, 0
        # block times: shares of t_s by eq-12 length (chord part and B, C change)
        total = 0.0
        pb = q0[3]
        pc = q0[4]
        for k in range(nl):
            db = leaf_q[k, 3] - pb
            dc = leaf_q[k, 4] - pc
            d = chord * (leaf_d[k, 1] - leaf_d[k, 0])
            ln = path_length(d * d, db, dc, k_dl)
            rows[r + k, 6] = ln
            total += ln
            pb = leaf_q[k, 3]
            pc = leaf_q[k, 4]
        for k in range(nl):
            j = r + k
            rows[j, 0] = leaf_u[k] / U_ONE
            for q in range(5):
                rows[j, 1 + q] = leaf_q[k, q]
            rows[j, 6] = ts * rows[j, 6] / total if total > 0.0 else ts / nl
        nblk[s] = nl
        loc[s] = r
        rnd[s] = k_round
        r += nl
    return s1, r, 0, 0


OUTPUTS = ("joint", "tcp")
#: :func:`linearise`'s ``longest`` for :func:`linearise_result` (False: SPEC 9's halving alone, for
#: benchmarks/linearise.py's comparison)
LONGEST_STEPS = True


@dataclass
class Linearisation:
    """How the cutting segments of a result are written (SPEC 9).

    Attributes
    ----------
    output : str
        ``joint`` or ``tcp``.
    tip_tol_mm, axis_tol_deg : float
    seg : ndarray of int64, shape (m,)
        CL point p of every cutting segment (from p - 1 to p; repeats have none).
    nblk, status, first, rows
        As :func:`linearise` returns them (``rows``: u, X Y Z words, model B C in rad, time s).
    dev : ndarray, shape (m, 4)
        Tip (mm) and axis (deg) deviation as one block, then as written.
    """

    output: str
    tip_tol_mm: float
    axis_tol_deg: float
    seg: np.ndarray
    nblk: np.ndarray
    status: np.ndarray
    dev: np.ndarray
    first: np.ndarray
    rows: np.ndarray

    @property
    def cutting_blocks(self) -> int:
        return int(self.nblk.sum())

    @property
    def inserted_blocks(self) -> int:
        return int(self.nblk.sum() - len(self.nblk))

    @property
    def max_tip_deviation_mm(self) -> float:
        return float(self.dev[:, 2].max(initial=0.0))

    @property
    def max_axis_deviation_deg(self) -> float:
        return float(self.dev[:, 3].max(initial=0.0))

    def blocks_of(self, k: int) -> np.ndarray:
        """Rows (u, X, Y, Z, B, C in rad, time) of split segment k."""
        return self.rows[self.first[k]:self.first[k] + self.nblk[k]]


def end_words(res, output: str):
    """X Y Z words of every point's pose (pivot in joint mode, the CL tip in tcp mode), mm."""
    if output == "tcp":
        return res.cl.xyz[:, 0], res.cl.xyz[:, 1], res.cl.xyz[:, 2]
    return res.X, res.Y, res.Z


def linearise_result(res, output: str = "joint", tip_tol_mm: float = 0.01, axis_tol_deg: float = 0.05,
                     measure: bool = False, cutting=None) -> Linearisation:
    """Linearise the cutting segments of a :class:`laserpose.core.program.Result` (SPEC 9).

    ``cutting`` is the mask of points arrived at by a cutting segment
    (:func:`laserpose.core.summary.cutting_mask`); ``measure`` samples every block's deviation
    (the report), else blocks far inside both tolerances report an analytic bound.
    """
    if output not in OUTPUTS:
        raise ValueError(f"unknown output {output!r}")
    seg = np.flatnonzero(cutting)
    cl = res.cl
    m = res.machine
    c = np.ascontiguousarray
    words = c(cl.xyz if output == "tcp" else np.column_stack(end_words(res, output)), dtype=float)
    bc = np.empty((cl.n, 2))
    bc[:, 0] = np.radians(res.B)
    bc[:, 1] = np.radians(res.C)
    rc = res.reconf
    # a segment into a reconfiguration point ends in the pose before it, in its own time (SPEC 9)
    over_k = np.searchsorted(seg, rc.point).astype(np.int64)
    over_q = np.column_stack((words[rc.point], rc.b, rc.c)) if len(rc) else np.zeros((0, 5))
    if len(rc) and output != "tcp":
        over_q[:, 0], over_q[:, 1], over_q[:, 2] = rc.X, rc.Y, rc.Z
    order = np.argsort(over_k, kind="stable")
    nblk, status, dev, first, rows = linearise(
        c(cl.xyz, dtype=float), c(cl.axis, dtype=float), seg.astype(np.int64), words, bc,
        c(res.time, dtype=float), over_k[order], c(over_q[order], dtype=float), c(np.asarray(rc.time, float)[order]),
        float(m.l1_mm),
        float(m.l2_mm), output == "tcp", float(tip_tol_mm), math.radians(axis_tol_deg), math.radians(m.singular_tol_deg),
        float(m.k_dl_mm_per_rad), bool(measure), LONGEST_STEPS)
    dev[:, 1] = np.degrees(dev[:, 1])
    dev[:, 3] = np.degrees(dev[:, 3])
    return Linearisation(output, float(tip_tol_mm), float(axis_tol_deg), seg, nblk, status, dev, first, rows)
