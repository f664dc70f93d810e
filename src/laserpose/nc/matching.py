"""Matching NC blocks to CL points: deviations, the block flags, and the laser-off moves.

A block's tip and tool axis against a CL point (:func:`_dev`, :func:`_matches`), an inner block
on a segment's chord (:func:`_inner_of`), the order of the matching (:func:`_match_blocks`), and
the laser-off moves SPEC 8 writes that match no CL point (:func:`laser_off_moves`,
:func:`_laser_off_move`). See :mod:`laserpose.nc.verify` for the rules.
"""


from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from laserpose.core.jit import njit
from laserpose.core.linearise import chord_distance
from laserpose.machine import Machine


#: Slack of the between-block check (SPEC 9: checks use v = k/64 and allow 5 %).
BETWEEN_SLACK = 1.05
#: Of two consecutive laser-on blocks within tolerance of a CL point, the later is the point if its
#: tool axis's azimuth (its C) is nearer the point's by more than this (deg): far above the C words'
#: rounding (5 decimals; 3 in other posts), far below a linearisation's C step near the pole.
AZIMUTH_MARGIN_DEG = 1e-3
#: Slack on both tolerances (mm, deg) for floating-point rounding: a singular
#: pose off its CL axis by exactly singular_tol_deg must pass tol_deg = singular_tol_deg.
SLACK = 1e-9

MARKER, EXTRA = -1, -2


# Flag bits of a block (``_replay_kernel``): unknown axis a is bit a, axis a
# outside its limit bit 5 + a; then out of tolerance, laser off while
# cutting, laser on while not cutting.
_UNKNOWN = 0x1F
_LIMIT_SHIFT = 5
_LIMIT = 0x1F << _LIMIT_SHIFT
_OFF = 1 << 10
_CUT_OFF = 1 << 11
_MOVE_ON = 1 << 12
_BETWEEN = 1 << 13      # between its ends, out of the tip / axis tolerance of its CL segment
_CHORD = 1 << 14        # an inner block off its segment's chord
_ORDER = 1 << 15        # an inner block not after the one before it on the chord
_SWING = 1 << 16        # out of tolerance between its ends, its pair not admissible (a swing)
_TIME = 1 << 17         # block time differs from the model's
_RAPID_ON = 1 << 18     # G0 with the laser on
_STRAY = 1 << 19        # a laser-off move the program has no reason for

#: Where a laser-off move kind may stand (bits of ``LaserOffMove.where``).
AT_CONTOUR_END, AT_CONTOUR_START, AT_PROGRAM_START, AT_PROGRAM_END, AT_INTERIOR = 1, 2, 4, 8, 16
#: Shapes of a laser-off move kind (``LaserOffMove.shape``): along the anchor's tool axis (up to
#: ``lift_mm``), a fixed pose, a re-pose (tip held ``lift_mm`` out along the axis, any head axis),
#: back at the anchor point (after a re-pose: same tip and axis, another pose).
ALONG, FIXED, REPOSE, BACK = 0, 1, 2, 3
#: Time tolerance: relative, and the rounding of laserpose's words (F 4 decimals, X/Y/Z 4, B/C 5).
TIME_REL = 1e-6
F_ROUND = 0.5e-4
POS_ROUND_MM = 0.5e-4
ANG_ROUND_RAD = math.radians(0.5e-5)


@njit(cache=True, error_model="numpy", inline="always")
def _tip_dist(tx, ty, tz, xyz, p):
    """Distance (mm) of a block's tip from CL point p."""
    dx = tx - xyz[p, 0]
    dy = ty - xyz[p, 1]
    dz = tz - xyz[p, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, error_model="numpy", inline="always")
def _axis_dev(a0, a1, a2, caxis, p):
    """Angle (deg, atan2(|a x c|, a . c)) of a block's tool axis from that of CL point p."""
    c0, c1, c2 = caxis[p, 0], caxis[p, 1], caxis[p, 2]
    x0 = a1 * c2 - a2 * c1
    x1 = a2 * c0 - a0 * c2
    x2 = a0 * c1 - a1 * c0
    return math.degrees(math.atan2(math.sqrt(x0 * x0 + x1 * x1 + x2 * x2), a0 * c0 + a1 * c1 + a2 * c2))


@njit(cache=True, error_model="numpy", inline="always")
def _azimuth_dev(a0, a1, a2, caxis, p, ptol_p):
    """Angle (deg) between the horizontal parts of a block's tool axis and CL point p's: the C turn
    between them. 0 where p's axis lies within ``ptol_p`` deg of the pole (its azimuth is free)."""
    c0, c1 = caxis[p, 0], caxis[p, 1]
    if math.hypot(c0, c1) <= math.sin(math.radians(ptol_p)):
        return 0.0
    return math.degrees(math.atan2(abs(a0 * c1 - a1 * c0), a0 * c0 + a1 * c1))


@njit(cache=True, error_model="numpy", inline="always")
def _dev(tx, ty, tz, a0, a1, a2, xyz, caxis, p):
    """Tip distance (mm) and axis angle (deg) of a block against CL point p."""
    return _tip_dist(tx, ty, tz, xyz, p), _axis_dev(a0, a1, a2, caxis, p)


@njit(cache=True, error_model="numpy", inline="always")
def _matches(tx, ty, tz, a0, a1, a2, xyz, caxis, p, tol_mm, ptol):
    # the angle only where the tip is near (most blocks tested against a point are far from it)
    return _tip_dist(tx, ty, tz, xyz, p) <= tol_mm and _axis_dev(a0, a1, a2, caxis, p) <= ptol[p]


@njit(cache=True, error_model="numpy", inline="always")
def _inner_of(tx, ty, tz, a0, a1, a2, xyz, caxis, contour, repeat, p, tol_mm, ptol, tip_tol):
    """The segment q (>= p, past repeats) of which a laser-on block not at CL point p is an inner
    block: on the chord into q within ``tip_tol``, q - 1 and q of one contour; else -1."""
    n = xyz.shape[0]
    if p <= 0 or p >= n or _matches(tx, ty, tz, a0, a1, a2, xyz, caxis, p, tol_mm, ptol):
        return -1
    q = p
    while q < n and repeat[q]:
        q += 1
    if q != p and q < n and _matches(tx, ty, tz, a0, a1, a2, xyz, caxis, q, tol_mm, ptol):   # (p: seen above)
        return -1
    return _on_chord_into(tx, ty, tz, xyz, contour, repeat, p, tip_tol)


@njit(cache=True, error_model="numpy", inline="always")
def _on_chord_into(tx, ty, tz, xyz, contour, repeat, p, tip_tol):
    """The segment q (>= p, past repeats) on whose chord a block's tip lies within ``tip_tol``,
    q - 1 and q of one contour; else -1."""
    n = xyz.shape[0]
    if p <= 0 or p >= n:
        return -1
    q = p
    while q < n and repeat[q]:
        q += 1
    if q >= n or contour[q] < 0 or contour[q] != contour[q - 1]:
        return -1
    if chord_distance(tx, ty, tz, xyz[q - 1], xyz[q]) > tip_tol:
        return -1
    return q


@njit(cache=True, error_model="numpy")
def _match_blocks(tip, ax, pose, laser, xyz, caxis, contour, repeat, tol_mm, tol_deg, ptol, tip_tol, between_check,
                  mv_anchor, mv_where, mv_lift, mv_pose, mv_type):
    """The CL point of every block, in block order (each block's depends on the ones before; see the
    module notes): ``match`` as :func:`_replay_kernel`, whether a block is a detour (``stray``) or
    the return after a re-pose (``back``), the first CL point no block reached, the laser-off moves
    of ``mv_*``, the blocks left over and the first of them (-1)."""
    m = tip.shape[0]
    n = xyz.shape[0]
    match = np.empty(m, np.int64)
    stray = np.zeros(m, np.bool_)
    back = np.zeros(m, np.bool_)
    n_marker = 0
    n_extra = 0
    first_extra = -1
    p = 0
    for b in range(m):
        tx, ty, tz = tip[b, 0], tip[b, 1], tip[b, 2]
        a0, a1, a2 = ax[b, 0], ax[b, 1], ax[b, 2]
        pp = p
        fits = False
        if pp < n:
            if repeat[pp]:
                q = pp
                while q < n and repeat[q]:
                    q += 1
                ok_p, d_p = _within(tip, ax, b, xyz, caxis, pp, tol_mm, ptol)
                if q < n:
                    ok_q, d_q = _within(tip, ax, b, xyz, caxis, q, tol_mm, ptol)
                    if not ok_p or (ok_q and d_q <= d_p):
                        pp = q
            fits, _ = _within(tip, ax, b, xyz, caxis, pp, tol_mm, ptol)
        inner = -1
        if (fits and pp == p and between_check and laser[b] and b + 1 < m and laser[b + 1]
                and _within(tip, ax, b + 1, xyz, caxis, pp, tol_mm, ptol)[0]
                and _azimuth_dev(ax[b + 1, 0], ax[b + 1, 1], ax[b + 1, 2], caxis, pp, ptol[pp]) + AZIMUTH_MARGIN_DEG
                < _azimuth_dev(a0, a1, a2, caxis, pp, ptol[pp])):
            # near the pole a block may turn C by a degree and move tip and axis by less than the
            # tolerance: of two consecutive fits, the one whose C is nearer the point's is the point
            inner = _on_chord_into(tx, ty, tz, xyz, contour, repeat, p, tip_tol)
            fits = inner < 0
        kind = -1
        if not fits and not laser[b]:
            kind = _laser_off_move(tip, ax, pose, b, xyz, caxis, contour, repeat, p - 1, pp, mv_anchor,
                                   mv_where, mv_lift, mv_pose, mv_type, tol_mm, tol_deg, ptol)
        if kind < 0 and inner < 0 and pp < n and between_check and laser[b] and not (fits and pp == p):   # (fits: at p)
            inner = _inner_of(tx, ty, tz, a0, a1, a2, xyz, caxis, contour, repeat, p, tol_mm, ptol, tip_tol)
        if kind >= 0:
            mb = MARKER
            n_marker += 1
            back[b] = mv_type[kind] == BACK
        elif pp >= n:
            mb = EXTRA
            n_extra += 1
            if first_extra < 0:
                first_extra = b
        elif inner > 0:
            # an inner block of segment q (SPEC 9 linearisation); repeats before q have no block
            p = inner
            mb = -3 - p
        elif not fits and not laser[b] and b + 1 < m and (
                _within(tip, ax, b + 1, xyz, caxis, pp, tol_mm, ptol)[0]
                or (not laser[b + 1] and _laser_off_move(tip, ax, pose, b + 1, xyz, caxis, contour, repeat, p - 1,
                                                         pp, mv_anchor, mv_where, mv_lift, mv_pose, mv_type,
                                                         tol_mm, tol_deg, ptol) >= 0)):
            mb = MARKER   # a detour: the next block goes on as this one should have
            stray[b] = True
        else:
            mb = pp
            p = pp + 1
        match[b] = mb
    return match, stray, back, p, n_marker, n_extra, first_extra

@njit(cache=True, error_model="numpy", inline="always")
def _within(tip, ax, b, xyz, caxis, p, tol_mm, ptol):
    d = _tip_dist(tip[b, 0], tip[b, 1], tip[b, 2], xyz, p)
    return d <= tol_mm and _axis_dev(ax[b, 0], ax[b, 1], ax[b, 2], caxis, p) <= ptol[p], d


@njit(cache=True, error_model="numpy")
def _laser_off_move(tip, ax, pose, b, xyz, caxis, contour, repeat, last, nxt, mv_anchor, mv_where, mv_lift,
                    mv_pose, mv_type, tol_mm, tol_deg, ptol):
    """The first laser-off move kind (index into ``mv_*``) that block b is, or -1.

    A kind stands where its anchor CL point (the last reached, or the next) is what ``mv_where``
    allows: a contour's last, first or an interior point, the program's first or last point. By its
    shape (``mv_type``): ``ALONG``, the block's tip on the line from the anchor along the anchor's
    tool axis, ``mv_lift`` mm long (beyond the point itself), with the anchor's axis; ``FIXED``, the
    block's words are ``mv_pose``; ``REPOSE``, the tip at the end of that line, any axis;
    ``BACK``, at the anchor again (tip and axis). The last point reached stands for the repeats
    after it (they have no block)."""
    n = xyz.shape[0]
    while 0 <= last < n - 1 and repeat[last + 1]:
        last += 1
    for k in range(mv_anchor.shape[0]):
        a = last if mv_anchor[k] == 0 else nxt
        if a < 0 or a >= n:
            continue
        w = mv_where[k]
        ok = (w & AT_PROGRAM_START and a == 0 and last < 0) or (w & AT_PROGRAM_END and a == n - 1 and a == last)
        if contour[a] >= 0:
            end = a == n - 1 or contour[a + 1] != contour[a]
            start = a == 0 or contour[a - 1] != contour[a]
            ok = ok or (w & AT_CONTOUR_END and end) or (w & AT_CONTOUR_START and start)
            ok = ok or (w & AT_INTERIOR and not end and not start)
        if not ok:
            continue
        if mv_type[k] == BACK:
            if _within(tip, ax, b, xyz, caxis, a, tol_mm, ptol)[0]:
                return k
            continue
        if mv_type[k] == FIXED:
            same = True
            for q in range(5):
                if not abs(pose[b, q] - mv_pose[k, q]) <= (tol_mm if q < 3 else tol_deg):
                    same = False
            if same:
                return k
            continue
        s = 0.0
        for q in range(3):
            s += (tip[b, q] - xyz[a, q]) * caxis[a, q]
        if s < tol_mm or s > mv_lift[k] + tol_mm or (mv_type[k] == REPOSE and s < mv_lift[k] - tol_mm):
            continue
        off = 0.0
        for q in range(3):
            e = tip[b, q] - xyz[a, q] - s * caxis[a, q]
            off += e * e
        _, ang = _dev(tip[b, 0], tip[b, 1], tip[b, 2], ax[b, 0], ax[b, 1], ax[b, 2], xyz, caxis, a)
        if math.sqrt(off) <= tol_mm and (ang <= ptol[a] or mv_type[k] == REPOSE):
            return k
    return -1


@dataclass(frozen=True)
class LaserOffMove:
    """A laser-off move that reaches no CL point, as SPEC 8/9 write it: its tip on the line from a
    CL point along that point's tool axis (``lift_mm`` long), the head at that point's axis; or a
    fixed pose (``pose``, NC words X Y Z B C).

    Attributes
    ----------
    name : str
    anchor : {"last", "next"}
        The CL point reached last (a retract leaves it) or the one to reach next (an approach
        starts above it).
    where : int
        Where the anchor may stand: ``AT_CONTOUR_END``, ``AT_CONTOUR_START``,
        ``AT_PROGRAM_START``, ``AT_PROGRAM_END`` bits.
    lift_mm : float
    pose : tuple of 5 floats, optional
    """

    name: str
    anchor: str
    where: int
    lift_mm: float
    pose: tuple | None = None
    shape: int = ALONG


def laser_off_moves(machine: Machine) -> list[LaserOffMove]:
    """The laser-off moves a program for ``machine`` may have besides the moves to CL points: the
    retract from a contour's last point and the approach to its first (``[nc] retract_mm``,
    SPEC 8), the approach from the clearance above the first point and the retract to the clearance
    above the last (``[nc] clearance_mm``), the park pose (``[nc] park``), and a reconfiguration's
    retract, re-pose and return at an interior point (SPEC 9, ``reconfigure_mm``). A new move of the
    writer joins this list."""
    nc = machine.nc
    moves = []
    if nc.retract_mm > 0:
        moves += [LaserOffMove("retract", "last", AT_CONTOUR_END, nc.retract_mm),
                  LaserOffMove("approach", "next", AT_CONTOUR_START, nc.retract_mm)]
    h = getattr(nc, "clearance_mm", 0.0)
    if h > 0:
        moves += [LaserOffMove("approach from clearance", "next", AT_PROGRAM_START, h),
                  LaserOffMove("retract to clearance", "last", AT_PROGRAM_END, h)]
    if getattr(nc, "park", None) is not None:
        moves.append(LaserOffMove("park", "last", AT_PROGRAM_END, 0.0, tuple(float(v) for v in nc.park), FIXED))
    r = machine.reconfigure_mm
    if r > 0:    # SPEC 9 reconfiguration at an interior point: retract, re-pose about the tip, back
        moves += [LaserOffMove("reconfiguration retract", "last", AT_INTERIOR, r),
                  LaserOffMove("re-pose", "last", AT_INTERIOR, r, None, REPOSE),
                  LaserOffMove("reconfiguration approach", "last", AT_INTERIOR, 0.0, None, BACK)]
    return moves


@njit(cache=True)
def _pair_blocks(laser, match, flags, contour, unknown):
    """The laser-on cutting blocks b of :func:`_inadmissible` (matched to CL point p = match[b] from
    p - 1, both of one contour, of known poses) with the blocks whose poses start their pairs, and
    their points: ``(blocks, starts, points)``. A pair is of the segment's end poses (SPEC 9): its
    start is the block before b, or, where the segment is split, the block before its inner blocks
    (the pose at p - 1, from which SPEC 9 tracks; an inner block's pose is not one of a(0))."""
    m = match.shape[0]
    first = np.full(m, -1, np.int64)
    cnt = 0
    for b in range(1, m):
        p = match[b]
        if not (laser[b] and p > 0 and (flags[b] & unknown) == 0 and contour[p] >= 0
                and contour[p - 1] == contour[p]):
            continue
        k = b - 1
        while k > 0 and match[k] == -3 - p:    # the segment's inner blocks
            k -= 1
        if (flags[k] & unknown) == 0:
            first[b] = k
            cnt += 1
    blk = np.empty(cnt, np.int64)
    start = np.empty(cnt, np.int64)
    pts = np.empty(cnt, np.int64)
    k = 0
    for b in range(1, m):
        if first[b] >= 0:
            blk[k] = b
            start[k] = first[b]
            pts[k] = match[b]
            k += 1
    return blk, start, pts
