"""The replay of an NC program: forward kinematics, time and checks of every block, in one kernel.

:func:`_replay_kernel` (through :func:`laserpose.nc.verify.verify_program`) runs every motion
block's end pose through forward kinematics (eq 5, 6), times it as a controller would
(:func:`_block_time`), checks the machine limits and the laser, matches it to its CL point
(:mod:`laserpose.nc.matching`) and checks it between its ends (SPEC 9), in chunks of blocks on all
cores; the flags it sets are worded by :mod:`laserpose.nc.verify_report`. :func:`replay_program`
prepares its arrays from a parsed program, the CL data and the machine, and returns its results
(:class:`Replay`).
"""


from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from laserpose.core.energy import path_length
from laserpose.core.kinematics import ANGLE_TOL, TRAVEL_TOL, axis_of, pivot_of, tip_of, trig
from laserpose.core.jit import column, njit
from laserpose.core.linearise import (
    CHECK_SAMPLES, EXACT_SHARE, axis_angle, block_deviation, chord_distance, chord_tip_bound, deviation_bound,
)
from laserpose.core.model import segment_feeds
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.tracking import arc_angle, slerp, track
from laserpose.nc.matching import (
    _BETWEEN, _CHORD, _CUT_OFF, _dev, EXTRA, _LIMIT_SHIFT, MARKER, _match_blocks, _MOVE_ON, _OFF, _ORDER, _RAPID_ON,
    _STRAY, _SWING, _TIME, _UNKNOWN, ANG_ROUND_RAD, BETWEEN_SLACK, F_ROUND, POS_ROUND_MM, SLACK, TIME_REL,
    _within, laser_off_moves,
)


@njit(cache=True, error_model="numpy")
def _forward_range(pose, l1, l2, tcp, bdir, cdir, tip, ax, lo, hi):
    """Tip (mm) and tool axis of the end poses of blocks ``lo:hi`` into ``tip``, ``ax``: eq 5, 6 in
    the operation order of :func:`laserpose.core.kinematics.forward` (model angles = direction x NC
    values; in ``tcp`` mode the X Y Z words are the tip)."""
    for b in range(lo, hi):
        br = math.radians(pose[b, 3])
        cr = math.radians(pose[b, 4])
        mbr = br if bdir == 1 else -br
        mcr = cr if cdir == 1 else -cr
        sb, cb, sc, cc = trig(mbr, mcr)
        if tcp:
            tip[b, 0], tip[b, 1], tip[b, 2] = pose[b, 0], pose[b, 1], pose[b, 2]
        else:
            tip[b, 0], tip[b, 1], tip[b, 2] = tip_of(pose[b, 0], pose[b, 1], pose[b, 2], sb, cb, sc, cc, l1, l2)
        ax[b, 0], ax[b, 1], ax[b, 2] = axis_of(sb, cb, sc, cc)


@njit(cache=True, error_model="numpy", inline="always")
def _block_end(b, mb, tip, ax, xyz, caxis):
    """Where block b (matched ``mb``, see :func:`_replay_kernel`) ends on its CL segment: ``u_end``
    (along the chord for an inner block, else 1) and the axis error there (rad), with the tip and
    axis deviation (mm, deg) of a block matched to a CL point (else NaN)."""
    tx, ty, tz = tip[b, 0], tip[b, 1], tip[b, 2]
    a0, a1, a2 = ax[b, 0], ax[b, 1], ax[b, 2]
    if mb <= -3:
        seg = -3 - mb
        p0 = xyz[seg - 1]
        p1 = xyz[seg]
        dxv = p1[0] - p0[0]
        dyv = p1[1] - p0[1]
        dzv = p1[2] - p0[2]
        dd = dxv * dxv + dyv * dyv + dzv * dzv
        th = arc_angle(caxis[seg - 1], caxis[seg])
        if dd > 1e-6:        # where the block is along the chord, by its tip ...
            u_end = ((tx - p0[0]) * dxv + (ty - p0[1]) * dyv + (tz - p0[2]) * dzv) / dd
        elif th > 1e-9:      # ... or, turning on the spot, by its axis along a(u)
            ca = caxis[seg - 1]
            u_end = axis_angle(a0, a1, a2, ca[0], ca[1], ca[2]) / th
        else:
            u_end = 0.5
        rx, ry, rz = slerp(caxis[seg - 1], caxis[seg], th, min(1.0, max(0.0, u_end)))
        return u_end, axis_angle(a0, a1, a2, rx, ry, rz), np.nan, np.nan
    if mb >= 0:
        d, ang = _dev(tx, ty, tz, a0, a1, a2, xyz, caxis, mb)
        return 1.0, math.radians(ang) if math.isfinite(ang) else 0.0, d, ang
    return 1.0, 0.0, np.nan, np.nan


@njit(cache=True, error_model="numpy", inline="always")
def _order_slack(seg, xyz, caxis, l1, l2, tcp):
    """How far (in u) an inner block of segment ``seg`` may lie before the one before it and still
    be after it: the words' rounding (X/Y/Z 4 decimals, B/C 5; in ``joint`` mode turned through the
    head offsets), twice (both blocks), along the chord, or along a(u) where the tip stands. Near
    the pole a block that turns C by a degree moves the tip by less than that rounding."""
    p0 = xyz[seg - 1]
    p1 = xyz[seg]
    dd = (p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2
    if dd > 1e-6:        # as _block_end measures u
        r = math.sqrt(3.0) * POS_ROUND_MM
        if not tcp:
            r += (abs(l1) + 2.0 * abs(l2)) * ANG_ROUND_RAD
        return 2.0 * r / math.sqrt(dd)
    th = arc_angle(caxis[seg - 1], caxis[seg])
    return 2.0 * 2.0 * ANG_ROUND_RAD / th if th > 1e-9 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _block_time(b, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid):
    """Time of block b from block b-1's end (module notes; the first block has no move before it),
    with its tip path (m^2) and rotary distance (deg) for the model's rapid time."""
    if b == 0:
        dx = dy = dz = db = dc = 0.0
        dtip = 0.0
    else:
        dx, dy, dz = pose[b, 0] - pose[b - 1, 0], pose[b, 1] - pose[b - 1, 1], pose[b, 2] - pose[b - 1, 2]
        db, dc = pose[b, 3] - pose[b - 1, 3], pose[b, 4] - pose[b - 1, 4]
        qx = (tip[b, 0] - tip[b - 1, 0]) / 1000.0
        qy = (tip[b, 1] - tip[b - 1, 1]) / 1000.0
        qz = (tip[b, 2] - tip[b - 1, 2]) / 1000.0
        dtip = qx * qx + qy * qy + qz * qz
    dxyz = math.sqrt(dx * dx + dy * dy + dz * dz)
    drot = math.hypot(db, dc)
    g1 = motion[b] == 1
    inv = feed_mode[b] == 93
    if g1 and inv:
        t = 60.0 / feed[b]
    elif g1:
        if dxyz == 0 and drot == 0:
            t = 0.0
        elif dx != 0 or dy != 0 or dz != 0:
            t = 60.0 * dxyz / (feed[b] * (25.4 if inch[b] else 1.0))
        else:
            t = 60.0 * drot / feed[b]
    else:
        r = math.radians(drot)
        t = path_length(dtip, r, 0.0, k_dl) / rapid
    if (b == 0 and not (g1 and inv)) or not math.isfinite(t):
        t = 0.0
    return t, dtip, drot


@njit(cache=True, error_model="numpy", inline="always")
def _round_share(t, b, motion, feed, f_round):
    """The rounding of block b's F word in its time ``t`` (s)."""
    return t * f_round / feed[b] if motion[b] == 1 and feed[b] > 0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _segment_time_error(lo, hi, b0, b1, p0, p1, pose, tip, motion, feed_mode, feed, inch, xyz, k_dl, rapid, cut_feed,
                        f_round):
    """How far the blocks ``lo..hi`` (their times) are from the model's time (eq 12) of the cut from
    CL point p0 (block b0's pose) to p1 (block b1's), in units of the time check's allowance."""
    acc = 0.0
    acc_r = 0.0
    for k in range(lo, hi + 1):
        t = _block_time(k, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid)[0]
        acc += t
        acc_r += _round_share(t, k, motion, feed, f_round)
    sq = 0.0
    for a in range(3):
        e = (xyz[p1, a] - xyz[p0, a]) / 1000.0
        sq += e * e
    tm = path_length(sq, math.radians(pose[b1, 3] - pose[b0, 3]), math.radians(pose[b1, 4] - pose[b0, 4]),
                     k_dl) / cut_feed[p1]
    return abs(acc - tm) / (1e-6 * tm + acc_r + 1e-12)


@njit(cache=True, error_model="numpy")
def _singular_splits(match, laser, pose, tip, ax, motion, feed_mode, feed, inch, xyz, caxis, contour, tol_mm, ptol,
                     k_dl, rapid, cut_feed, f_round):
    """Where several consecutive laser-on blocks fit a singular CL point p (its axis within its
    tolerance of the pole), which of them is the point (``match`` changed in place).

    There the head may turn C about the standing tip (SPEC 9: C carried across the singular
    stretch), in the segment into p or in the one out of it, and every block of the turn fits p:
    its tip stands within the rounding, its axis is vertical. The matching takes the first; here
    the one is taken at which the blocks before it and after it (to the next CL point) each take
    the model's time of their segment (eq 12 with the program's B, C at the point; SPEC 9's
    shares), the least error of the two together, ties to the earlier. Only where the blocks of
    both segments are plain (the one before p at p - 1, inner blocks, the one at the next point)."""
    m = match.shape[0]
    b = 1
    while b < m - 1:
        p = match[b]
        if not (p > 0 and laser[b] and laser[b + 1] and match[b + 1] <= -3
                and math.hypot(caxis[p, 0], caxis[p, 1]) <= math.sin(math.radians(ptol[p]))
                and contour[p] >= 0 and contour[p - 1] == contour[p]):
            b += 1
            continue
        q = -3 - match[b + 1]
        # the run of blocks that fit p after b (inner blocks of q), and the block at q
        e = b + 1
        r = b
        while e < m and match[e] == -3 - q:
            if laser[e] and r == e - 1 and _within(tip, ax, e, xyz, caxis, p, tol_mm, ptol)[0]:
                r = e
            e += 1
        if r == b or e >= m or match[e] != q or not laser[e]:
            b += 1
            continue
        s = b - 1            # the block at p - 1, with the segment's inner blocks between
        while s > 0 and match[s] == -3 - p:
            s -= 1
        if match[s] != p - 1:
            b += 1
            continue
        best = b
        err = math.inf
        for k in range(b, r + 1):
            x = (_segment_time_error(s + 1, k, s, k, p - 1, p, pose, tip, motion, feed_mode, feed, inch, xyz, k_dl,
                                     rapid, cut_feed, f_round)
                 + _segment_time_error(k + 1, e, k, e, p, q, pose, tip, motion, feed_mode, feed, inch, xyz, k_dl,
                                       rapid, cut_feed, f_round))
            if x < err:
                err = x
                best = k
        for k in range(b, best):
            match[k] = -3 - p
        match[best] = p
        b = e
    return match


@njit(cache=True)
def _replay_arrays(m, n):
    """The arrays of :func:`_replay_kernel` for m blocks and n CL points (made outside it: numba
    would start threads for each array statement of a parallel function)."""
    return (np.zeros(n, np.bool_), np.empty((m, 3)), np.empty((m, 3)),
            np.full((m, 2), np.nan),   # between the ends: tip (mm), axis (deg), sampled or a bound
            np.full(m, np.nan),        # a cutting block's end: its distance from its segment's chord
            np.empty(m), np.empty(m), np.empty(m), np.full(m, np.nan), np.zeros(m, np.uint32),
            np.zeros(CHUNKS, np.int64), np.zeros(CHUNKS), np.zeros(CHUNKS), np.zeros(CHUNKS, np.int64))


@njit(cache=True, error_model="numpy")
def _replay_range(lo, hi, pose, motion, feed_mode, feed, inch, laser, xyz, caxis, contour, l1, l2,
                  lim, tol_mm, ptol, k_dl, rapid, tcp, bdir, cdir, tip_tol, axis_tol, singular_tol,
                  allow_swings, between_check, cut_feed, t_rel, f_round, pos_round, ang_round, tip,
                  ax, match, stray_b, back_b, tip_dev, axis_dev, between, chord_end, times,
                  model_times, flags):
    """Blocks ``lo:hi`` of :func:`_replay_kernel` after the matching (its arguments; the
    matching's ``match``, ``stray_b``, ``back_b``): their deviations, flags and times into its
    arrays. Returns the OR of their flags, the largest tip and axis deviations of the matched ones
    and the swings. (One chunk's work: a function of its own, so the parallel kernel around it
    stays small, which is what numba's parallel compile grows with.)"""
    qa = np.zeros(5)       # the block's start and end (words, model rad) for the between check
    qb = np.zeros(5)
    no_knots = np.empty(0, np.int64)
    no_f = np.empty(0)
    seg_p = -1             # the CL segment the last cutting block lay on, and its u there
    seg_u = 0.0
    prev_err = 0.0         # axis error at the previous block's end
    if lo > 0:
        u0, prev_err, d0, ang0 = _block_end(lo - 1, match[lo - 1], tip, ax, xyz, caxis)
        if match[lo - 1] <= -3:
            seg_p = -3 - match[lo - 1]
            seg_u = u0
        br = math.radians(pose[lo - 1, 3])
        cr = math.radians(pose[lo - 1, 4])
        qa[0], qa[1], qa[2] = pose[lo - 1, 0], pose[lo - 1, 1], pose[lo - 1, 2]
        qa[3] = br if bdir == 1 else -br
        qa[4] = cr if cdir == 1 else -cr
    last_b = lo - 1       # the block that reached the last CL point (its pose: the cut from it)
    while last_b >= 0 and match[last_b] < 0 and not back_b[last_b]:
        last_b -= 1
    k = lo - 1
    while k >= 0 and match[k] < 0:
        k -= 1
    last_pt = match[k] if k >= 0 else -1
    rs = lo - 1
    while rs >= 0 and match[rs] < 0 and match[rs] != MARKER:
        rs -= 1
    acc_t = 0.0           # time of the blocks since then (a segment's inner blocks), and its rounding
    acc_r = 0.0
    for k in range(rs + 1, lo):
        t = _block_time(k, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid)[0]
        acc_t += t
        acc_r += _round_share(t, k, motion, feed, f_round)
    c_or = 0
    mx_tip = 0.0
    mx_axis = 0.0
    nsw = 0
    for b in range(lo, hi):
        x, y, z, bd, cd = pose[b, 0], pose[b, 1], pose[b, 2], pose[b, 3], pose[b, 4]
        br = math.radians(bd)          # NC values (limits)
        cr = math.radians(cd)
        mbr = br if bdir == 1 else -br  # model angles (kinematics)
        mcr = cr if cdir == 1 else -cr
        tx, ty, tz = tip[b, 0], tip[b, 1], tip[b, 2]
        f = 0
        for a in range(5):
            if math.isnan(pose[b, a]):
                f |= 1 << a
        if tcp:   # the words are the tip; the travel limits hold for the pivot (eq 7)
            sb, cb, sc, cc = trig(mbr, mcr)
            X, Y, Z = pivot_of(tx, ty, tz, sb, cb, sc, cc, l1, l2)
            v = (X, Y, Z, br, cr)
        else:
            v = (x, y, z, br, cr)
        for a in range(5):
            if v[a] < lim[a, 0] or v[a] > lim[a, 1]:
                f |= 1 << (_LIMIT_SHIFT + a)
        if motion[b] == 0 and laser[b]:
            f |= _RAPID_ON
        mb = match[b]
        stray = stray_b[b]
        if stray:
            f |= _STRAY
        cutting = False
        inner = mb <= -3
        seg = -3 - mb if inner else mb
        u_end, end_err, d, ang = _block_end(b, mb, tip, ax, xyz, caxis)
        tip_dev[b] = d
        axis_dev[b] = ang
        if inner:
            cutting = True
            if end_err > axis_tol:
                f |= _CHORD
            # (within the rounding of its ends: a C turn about a standing tip at a singular point)
            sl = _order_slack(seg, xyz, caxis, l1, l2, tcp)
            if seg == seg_p and u_end <= seg_u - sl or u_end <= -sl or u_end >= 1.0 + sl:
                f |= _ORDER
        elif mb >= 0:
            if math.isfinite(d) and d > mx_tip:
                mx_tip = d
            if math.isfinite(ang) and ang > mx_axis:
                mx_axis = ang
            if (f & _UNKNOWN) == 0 and not (d <= tol_mm and ang <= ptol[mb]):
                f |= _OFF
            kc = contour[mb]
            cutting = mb > 0 and contour[mb - 1] == kc and kc >= 0
            if between_check and cutting:
                chord_end[b] = chord_distance(tx, ty, tz, xyz[mb - 1], xyz[mb])
        if mb != EXTRA and not stray:
            if cutting and not laser[b]:
                f |= _CUT_OFF
            elif not cutting and laser[b]:
                f |= _MOVE_ON
        # between the block's ends (SPEC 9), for a cutting block after a block on the same segment
        # or at its start point
        qb[0], qb[1], qb[2], qb[3], qb[4] = x, y, z, mbr, mcr
        if between_check and cutting and b > 0 and laser[b] and (f & _UNKNOWN) == 0:
            ptx, pty, ptz = tip[b - 1, 0], tip[b - 1, 1], tip[b - 1, 2]
            ua = seg_u if seg_p == seg else 0.0
            p0 = xyz[seg - 1]
            p1 = xyz[seg]
            th = arc_angle(caxis[seg - 1], caxis[seg])
            ub = min(1.0, max(0.0, u_end))
            terr = max(chord_distance(ptx, pty, ptz, p0, p1), chord_distance(tx, ty, tz, p0, p1))
            bt, ba = deviation_bound(qa[3], qa[4], qb[3], qb[4], ua, ub, th, l1, l2, tcp,
                                     max(prev_err, end_err), terr)
            if not (tcp or bt <= tip_tol) and ba <= axis_tol:
                bt = min(bt, chord_tip_bound(ptx, pty, ptz, tx, ty, tz, qa[3], qa[4], qb[3], qb[4], p0, p1,
                                             l1, l2)[0])
            between[b, 0] = bt
            between[b, 1] = math.degrees(ba)
            if not (bt <= EXACT_SHARE * tip_tol and ba <= EXACT_SHARE * axis_tol):
                # within by the bound: the bound stands for it; else sampled
                dt, da = bt, ba
                if not (bt <= tip_tol and ba <= axis_tol):
                    dt, da = block_deviation(qa, qb, ua, ub, p0, p1, caxis[seg - 1], caxis[seg], th, l1, l2,
                                             tcp, CHECK_SAMPLES, bt, ba, terr, max(prev_err, end_err))
                if not (dt <= tip_tol and da <= axis_tol):
                    swing = False
                    if ua == 0.0 and ub == 1.0 and not inner:
                        _, b1, c1, c_reg, fl = track(caxis[seg - 1], caxis[seg], qa[3], qa[4], singular_tol,
                                                     qb[4], no_knots, no_f, no_f)
                        tolc = math.radians(1e-6)
                        if fl & 1:
                            swing = not (qb[3] == 0.0 and abs(qb[4] - c_reg) <= 0.5 * math.pi)
                        else:
                            swing = not (abs(b1 - qb[3]) <= tolc and abs(c1 - qb[4]) <= tolc)
                    if swing:
                        nsw += 1
                        if not allow_swings:
                            f |= _SWING
                    else:
                        f |= _BETWEEN
                between[b, 0] = dt
                between[b, 1] = math.degrees(da)
        if inner:
            seg_p = seg
            seg_u = u_end
        else:
            seg_p = -1
        prev_err = end_err
        qa[0], qa[1], qa[2], qa[3], qa[4] = qb[0], qb[1], qb[2], qb[3], qb[4]

        t, dtip, drot = _block_time(b, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid)
        times[b] = t
        g1 = motion[b] == 1

        # time against the model (eq 12): a cutting segment at the feed, its blocks (inner ones
        # included) together, from the block that reached the CL point before; every other move
        # alone at the rapid feed
        acc_t += t
        acc_r += _round_share(t, b, motion, feed, f_round)
        timed = b > 0 and not stray and (mb >= 0 or mb == MARKER) and (f & _UNKNOWN) == 0
        if timed and cutting and last_b >= 0:
            sq = 0.0
            for a in range(3):
                e = (xyz[mb, a] - xyz[last_pt, a]) / 1000.0
                sq += e * e
            rb = math.radians(bd - pose[last_b, 3])
            rc = math.radians(cd - pose[last_b, 4])
            tm = path_length(sq, rb, rc, k_dl) / cut_feed[mb]
            model_times[b] = tm
            if not abs(acc_t - tm) <= t_rel * tm + acc_r + 2.0 * math.sqrt(2.0) * k_dl * ang_round / cut_feed[mb]:
                f |= _TIME
        elif timed and not cutting:
            r = math.radians(drot)
            tm = path_length(dtip, r, 0.0, k_dl) / rapid
            model_times[b] = tm
            allow = (t_rel * tm + acc_r + 2.0 * (math.sqrt(3.0) * pos_round + (abs(l1) + abs(l2)) * ang_round)
                     / 1000.0 / rapid + 2.0 * math.sqrt(2.0) * k_dl * ang_round / rapid)
            if not abs(acc_t - tm) <= allow:
                f |= _TIME
        if mb >= 0 or mb == MARKER:
            acc_t = 0.0
            acc_r = 0.0
        if mb >= 0:
            last_b = b
            last_pt = mb
        elif back_b[b]:   # back at the point after a re-pose: the next cut starts from this pose
            last_b = b
        flags[b] = f
        c_or |= f
    return c_or, mx_tip, mx_axis, nsw


@njit(cache=True, error_model="numpy", parallel=True)
def _replay_kernel(pose, motion, feed_mode, feed, inch, laser, xyz, caxis, contour, l1, l2,
                   lim, tol_mm, tol_deg, ptol, k_dl, rapid, tcp, bdir, cdir, tip_tol, axis_tol, singular_tol,
                   allow_swings, between_check, cut_feed, mv_anchor, mv_where, mv_lift, mv_pose, mv_type,
                   t_rel, f_round, pos_round, ang_round):
    """Kinematics, matching, deviations, limits, laser and times of every block.

    The matching is one pass in block order (:func:`_match_blocks`); kinematics and everything
    after the matching run in chunks of blocks on all cores, each block written by one chunk, so
    the results are the same on any number of threads.

    Parameters
    ----------
    pose : ndarray, shape (m, 5)
        End poses X, Y, Z (mm), B, C (deg).
    motion, feed_mode, feed, inch, laser : ndarray, shape (m,)
        As :class:`laserpose.nc.parser.NCProgram` (laser for the machine's codes).
    xyz, caxis : ndarray, shape (n, 3)
        CL tips (mm) and unit axes.
    contour : ndarray of int64, shape (n,)
    l1, l2 : float
        Head offsets, mm (eq 5, 6).
    lim : ndarray, shape (5, 2)
        Lowest and highest allowed value per axis, tolerance included: mm for
        X, Y, Z, rad for B, C.
    tol_mm, tol_deg : float
        Tolerances, ``SLACK`` included (tol_deg: of a fixed laser-off pose's B and C words).
    ptol : ndarray, shape (n,)
        Tool-axis tolerance of a block at each CL point, deg, ``SLACK`` included: ``tol_deg``, and
        for a singular CL axis (SPEC 2) at least ``singular_tol_deg``.
    k_dl, rapid : float
        Eq-12 rotary length factor (m/rad) and rapid feed (m/s).
    tcp : bool
        X Y Z words are the tip (SPEC 9 ``tcp``), else the pivot.
    bdir, cdir : int
        NC value = direction x model angle (SPEC 9).
    tip_tol, axis_tol : float
        Between-block tolerances, mm and rad, slack included (SPEC 9: v = k/64, 5 %).
    singular_tol : float
        rad.
    allow_swings : bool
        A laser-on block out of tolerance between its ends whose pair is not admissible
        (tracking from its start pose does not reach its end pose) passes, checked at its ends.
    between_check : bool
        Check between the ends and take inner blocks (else block ends only, as before SPEC 9).
    cut_feed : ndarray, shape (n,)
        Cutting feed of the segment arriving at each CL point, m/s (SPEC 10a: the CL data's, else
        the machine's).
    mv_anchor, mv_where, mv_lift : ndarray, shape (k,)
    mv_pose : ndarray, shape (k, 5)
    mv_type : ndarray, shape (k,)
        The laser-off moves that reach no CL point (:func:`laser_off_moves`; NaN: no fixed pose).
    t_rel, f_round, pos_round, ang_round : float
        Time tolerance: relative, plus the rounding of the written F (units of F), X/Y/Z (mm)
        and B/C (rad) words.

    Returns
    -------
    match : ndarray of int64, shape (m,)
        CL point of every block; ``MARKER`` for a laser-off move of ``mv_*`` or a stray one,
        ``EXTRA`` for a block left over, -3 - q for an inner block of segment q.
    tip_dev, axis_dev : ndarray, shape (m,)
        mm and deg; NaN for blocks without a CL point.
    times : ndarray, shape (m,)
        s.
    flags : ndarray of uint32, shape (m,)
        ``_UNKNOWN``, ``_LIMIT``, ``_OFF``, ``_CUT_OFF``, ``_MOVE_ON``, ``_BETWEEN``, ``_CHORD``,
        ``_ORDER``, ``_SWING``, ``_TIME``, ``_RAPID_ON``, ``_STRAY`` bits.
    repeat : ndarray of bool, shape (n,)
        CL points equal (all six values) to the one before.
    p_end : int
        First CL point no block reached.
    any_flags : int
        OR of all flags.
    max_tip, max_axis : float
        Largest finite deviations of the matched blocks (0 if none).
    n_marker, n_extra, first_extra : int
        Laser-off moves of ``mv_*``, blocks left over and the first of them (-1).
    model_times : ndarray, shape (m,)
        s, the model's time (eq 12) of the segment a block ends (NaN where not timed).
    """
    m = pose.shape[0]
    n = xyz.shape[0]
    (repeat, tip, ax, between, chord_end, tip_dev, axis_dev, times, model_times, flags, c_any, c_tip, c_axis,
     c_swing) = _replay_arrays(m, n)
    for q in prange(CHUNKS):
        lo1, hi1 = chunk(q, 1, n)
        for k in range(lo1, hi1):
            repeat[k] = (xyz[k, 0] == xyz[k - 1, 0] and xyz[k, 1] == xyz[k - 1, 1] and xyz[k, 2] == xyz[k - 1, 2]
                         and caxis[k, 0] == caxis[k - 1, 0] and caxis[k, 1] == caxis[k - 1, 1]
                         and caxis[k, 2] == caxis[k - 1, 2])
        lo1, hi1 = chunk(q, 0, m)
        _forward_range(pose, l1, l2, tcp, bdir, cdir, tip, ax, lo1, hi1)
    match, stray_b, back_b, p_end, n_marker, n_extra, first_extra = _match_blocks(
        tip, ax, pose, laser, xyz, caxis, contour, repeat, tol_mm, tol_deg, ptol, tip_tol, between_check, mv_anchor,
        mv_where, mv_lift, mv_pose, mv_type)
    if between_check:
        _singular_splits(match, laser, pose, tip, ax, motion, feed_mode, feed, inch, xyz, caxis, contour, tol_mm, ptol,
                         k_dl, rapid, cut_feed, f_round)
    # The rest per block, in chunks on all cores: what a block takes from the ones before (the
    # previous block's end, the last block at a CL point, the time since then) is found again at a
    # chunk's start from the matches.
    for q in prange(CHUNKS):
        lo, hi = chunk(q, 0, m)
        if lo >= hi:
            continue
        c_any[q], c_tip[q], c_axis[q], c_swing[q] = _replay_range(lo, hi, pose, motion,
            feed_mode, feed, inch, laser, xyz, caxis, contour, l1, l2, lim, tol_mm, ptol, k_dl,
            rapid, tcp, bdir, cdir, tip_tol, axis_tol, singular_tol, allow_swings,
            between_check, cut_feed, t_rel, f_round, pos_round, ang_round, tip, ax, match,
            stray_b, back_b, tip_dev, axis_dev, between, chord_end, times, model_times, flags)
    any_flags = 0
    max_tip = 0.0
    max_axis = 0.0
    n_swing = 0
    for q in range(CHUNKS):
        any_flags |= c_any[q]
        max_tip = max(max_tip, c_tip[q])
        max_axis = max(max_axis, c_axis[q])
        n_swing += c_swing[q]
    return (match, tip_dev, axis_dev, times, flags, repeat, p_end, any_flags, max_tip, max_axis, n_marker,
            n_extra, first_extra, between, n_swing, chord_end, model_times)


# ---------------------------------------------------------------------------
# the replay of a parsed program (plain Python around the kernel)
# ---------------------------------------------------------------------------


@dataclass
class Replay:
    """What :func:`replay_program` found, block by block (``m`` blocks, ``n`` CL points).

    Attributes
    ----------
    line : ndarray of int64, shape (m,)
        The blocks' NC lines.
    pose : ndarray of float64, shape (m, 5)
        Their end poses, as the program writes them.
    laser : ndarray of bool, shape (m,)
        Laser on during each block, for the machine's laser codes.
    contour : ndarray of int64, shape (n,)
        The CL points' contours.
    cut_feed : ndarray of float64, shape (n,)
        The cutting feed of the segment into each CL point, m/s (eq 12).
    moves : list of LaserOffMove
        The laser-off moves the post writes (:func:`laserpose.nc.matching.laser_off_moves`).
    match, tip_dev, axis_dev, times, flags, repeat, p_end, any_flags, max_tip, max_axis, n_marker, n_extra,
    first_extra, between, n_swing, chord_end, model_times
        :func:`_replay_kernel`'s results, in its order.
    """

    line: np.ndarray
    pose: np.ndarray
    laser: np.ndarray
    contour: np.ndarray
    cut_feed: np.ndarray
    moves: list
    match: np.ndarray
    tip_dev: np.ndarray
    axis_dev: np.ndarray
    times: np.ndarray
    flags: np.ndarray
    repeat: np.ndarray
    p_end: int
    any_flags: int
    max_tip: float
    max_axis: float
    n_marker: int
    n_extra: int
    first_extra: int
    between: np.ndarray
    n_swing: int
    chord_end: np.ndarray
    model_times: np.ndarray

    def blocks(self, mask: int) -> np.ndarray:
        """The blocks with a flag of ``mask``, ascending (only offending programs pay for a search)."""
        return np.flatnonzero(self.flags & mask) if self.any_flags & mask else np.zeros(0, np.int64)


def replay_program(nc, cl, machine, output: str, tol_mm: float, tol_deg: float, ptol: np.ndarray,
                   tip_tol: float, axis_tol: float, allow_swings: bool, between_check: bool) -> Replay:
    """Replay a parsed program against CL data on a machine (:func:`_replay_kernel`).

    Parameters
    ----------
    nc : NCProgram
        The program (:func:`laserpose.nc.parser.parse_nc`).
    cl : CLData
        The CL points it should reach.
    machine : Machine
        Head offsets, limits (the part frame's: NC words are in it; inclusive, 1e-6 mm and 1e-9 rad
        of slack), rapid feed, k_dl, laser codes and the laser-off moves its post writes.
    output : {"joint", "tcp"}
        What the X Y Z words are: the pivot or the tip.
    tol_mm, tol_deg : float
        Tip and tool-axis tolerances of a block's end.
    ptol : ndarray of float64, shape (n,)
        The tool-axis tolerance at each CL point, deg (slack included).
    tip_tol, axis_tol : float
        Between a laser-on block's ends (SPEC 9): mm off the chord, deg off a(u).
    allow_swings, between_check : bool
        Check a swing at its ends only; check between the ends at all.

    Returns
    -------
    Replay
    """
    m, n = nc.n_blocks, cl.n
    pose = np.ascontiguousarray(np.asarray(nc.pose, float).reshape(m, 5))
    lim = np.array([(lo - TRAVEL_TOL, hi + TRAVEL_TOL) for lo, hi in machine.part_limits]
                   + [(math.radians(lo) - ANGLE_TOL, math.radians(hi) + ANGLE_TOL)
                      for lo, hi in (machine.b_deg, machine.c_deg)], float)
    laser = np.asarray(nc.laser_for(machine.nc.laser_on, machine.nc.laser_off), bool)
    contour = np.asarray(cl.contour, np.int64)
    moves = laser_off_moves(machine)
    cut_feed = column(segment_feeds(cl, machine), n)
    found = _replay_kernel(
        pose, np.asarray(nc.motion, np.int8), np.asarray(nc.feed_mode, np.int16),
        np.asarray(nc.feed, float), np.asarray(nc.inch, bool), laser,
        np.ascontiguousarray(np.asarray(cl.xyz, float).reshape(n, 3)),
        np.ascontiguousarray(np.asarray(cl.axis, float).reshape(n, 3)), contour,
        float(machine.l1_mm), float(machine.l2_mm), lim, tol_mm + SLACK, tol_deg + SLACK, ptol,
        float(machine.k_dl_si), float(machine.rapid_si), output == "tcp", int(machine.b_direction),
        int(machine.c_direction), tip_tol * BETWEEN_SLACK + SLACK, math.radians(axis_tol * BETWEEN_SLACK) + SLACK,
        math.radians(machine.singular_tol_deg), bool(allow_swings), between_check, cut_feed,
        np.array([0 if mv.anchor == "last" else 1 for mv in moves], np.int64),
        np.array([mv.where for mv in moves], np.int64), np.array([mv.lift_mm for mv in moves], float),
        np.array([mv.pose if mv.pose is not None else (np.nan,) * 5 for mv in moves], float).reshape(-1, 5),
        np.array([mv.shape for mv in moves], np.int64), TIME_REL, F_ROUND, POS_ROUND_MM, ANG_ROUND_RAD)
    return Replay(np.asarray(nc.line, np.int64), pose, laser, contour, cut_feed, moves, *found)
