"""Admissible candidate pairs of the cutting segments (SPEC 9).

(q0, q1) is admissible when the tracked pose at u = 1 from q0 equals q1 (1e-6 deg in B and C; a
singular end: B = 0 and q1's C within 90 deg of the last regular tracked C), and every tracked
pose, and its pivot with the tip on the chord, lies inside the B, C and X/Y/Z limits.

A track does not depend on the C winding it starts from (start C + 2 pi k gives every tracked
C + 2 pi k), and a pivot depends on C only modulo a turn: one track per segment and B sign serves
every candidate pair of the segment (a singular start, B = 0, is tracked per candidate).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from laserpose.core.jit import njit
from laserpose.core.kinematics import pivot_of, trig

from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.tracking import CLOSED_FORM, END_SINGULAR, JUMP, U_ONE, arc_angle, closed_arc, closed_end, track

END_TOL = math.radians(1e-6)     # rad, the tracked end against q1
ANGLE_TOL = 1e-9                 # rad, limits (SPEC 2)
TRAVEL_TOL = 1e-6                # mm


@njit(cache=True, inline="always")
def _in(v, lo, hi, tol):
    return v >= lo - tol and v <= hi + tol


@njit(cache=True, inline="always")
def _segment_terms(a0, a1, p0, p1, theta, l1, l2, box):
    """What the closed-form tracks of both B signs of a segment share (:func:`_closed_ok`).

    ``box`` (out, shape (3, 4)): per axis X, Y, Z the least and largest of tip + L2 a over the
    ends, and of the L1 term L1 (sin C, -cos C, 0) for B > 0 (the negative sign negates it),
    (sin C, cos C) = (a_y, a_x) / |a_xy|: no trigonometry. Only for arcs with a closed form (a_xy
    is not 0 there).

    Returns ``side``: beta(u), the polar angle along the great circle arc, has at most one
    interior extremum, a minimum where the arc bulges towards the pole (z rises at a0 and falls at
    a1, side 1), a maximum where it bulges towards the antipole (side -1); side 0: none.
    """
    r0 = 1.0 / math.sqrt(a0[0] * a0[0] + a0[1] * a0[1])        # (math.hypot is 10x slower)
    r1 = 1.0 / math.sqrt(a1[0] * a1[0] + a1[1] * a1[1])
    for q in range(3):
        if q == 0:
            e0 = l1 * a0[1] * r0
            e1 = l1 * a1[1] * r1
        elif q == 1:
            e0 = -l1 * a0[0] * r0
            e1 = -l1 * a1[0] * r1
        else:
            e0 = 0.0
            e1 = 0.0
        box[q, 0] = min(p0[q], p1[q]) + l2 * min(a0[q], a1[q])
        box[q, 1] = max(p0[q], p1[q]) + l2 * max(a0[q], a1[q])
        box[q, 2] = min(e0, e1)
        box[q, 3] = max(e0, e1)
    if theta < 1e-9:
        return 0
    ct = a0[0] * a1[0] + a0[1] * a1[1] + a0[2] * a1[2]
    p = a1[2] - ct * a0[2]
    q = a0[2] - ct * a1[2]
    if p > 0.0 and q > 0.0:
        return 1
    if p < 0.0 and q < 0.0:
        return -1
    return 0


@njit(cache=True, inline="always")
def _closed_ok(a0, a1, theta, box, side, beta_ext, sgn, b0, b1, dc, l1, l2, lim, blim):
    """A closed-form track of B sign ``sgn`` whose C moves monotonically by ``dc`` (|dc| < pi)
    keeps inside the B and the X/Y/Z limits (given that both ends are: they are candidates; ``b0``,
    ``b1`` are their |B|).
    Returns ``(ok, beta_ext)``: ``beta_ext`` is the extremum of beta (:func:`_segment_terms`),
    computed at its first use (NaN before: the caller passes it on to the other B sign).

    B: the limit on |B| on the side of beta's extremum (|B| >= bound towards the pole, <= away)
    against that extremum, computed only where a limit could be crossed by it. X/Y/Z: pivot(u) =
    tip(u) + L2 a(u) + L1 (sin C, -cos C, 0), the tip on the chord, a(u) on the great circle arc
    (within L2 (1 - cos(theta / 2)) <= L2 theta^2 / 8 of its chord) and the L1 term on a circle arc
    (likewise with dc): the sum of the three terms' boxes, widened by those bounds, inside the
    limits (then every tracked pivot is)."""
    if side != 0:
        if sgn > 0.0:
            bound = blim[0] if side > 0 else blim[1]
        else:
            bound = -blim[1] if side > 0 else -blim[0]
        # every point of the arc is within theta / 2 of an end, whose |B| are b0 and b1: most arcs
        # are settled by that (a test that says no leaves the row to the stepped track)
        near = 0.5 * theta + ANGLE_TOL
        settled = ((side > 0 and (bound <= 0.0 or min(b0, b1) - near >= bound))
                   or (side < 0 and max(b0, b1) + near <= bound))
        if not settled:
            if math.isnan(beta_ext):
                nz = abs(a0[0] * a1[1] - a0[1] * a1[0]) / math.sin(theta)
                r = math.sqrt(max(0.0, 1.0 - nz * nz))
                beta_ext = math.atan2(nz, r) if side > 0 else math.atan2(nz, -r)
            if side > 0 and not beta_ext >= bound - ANGLE_TOL:
                return False, beta_ext
            if side < 0 and not beta_ext <= bound + ANGLE_TOL:
                return False, beta_ext
    s_z = 0.125 * l2 * theta * theta
    s = s_z + 0.125 * abs(l1) * dc * dc
    for q in range(3):
        w = s if q < 2 else s_z        # (the L1 term has no z: its arc widens x and y alone)
        if sgn > 0.0:
            lo = box[q, 0] + box[q, 2] - w
            hi = box[q, 1] + box[q, 3] + w
        else:
            lo = box[q, 0] + -box[q, 3] - w
            hi = box[q, 1] + -box[q, 2] + w
        if lo < lim[2 * q] - TRAVEL_TOL or hi > lim[2 * q + 1] + TRAVEL_TOL:
            return False, beta_ext
    return True, beta_ext


@njit(cache=True)
def _knots_ok(p0, p1, n, ku, kb, kc, l1, l2, lim, blim):
    """B limits and pivots of stored knots (C limits are checked per winding by the caller)."""
    for k in range(n):
        B = kb[k]
        C = kc[k]
        if not _in(B, blim[0], blim[1], ANGLE_TOL):
            return False
        u = ku[k] / U_ONE
        sb, cb, sc, cc = trig(B, C)
        X, Y, Z = pivot_of(p0[0] + u * (p1[0] - p0[0]), p0[1] + u * (p1[1] - p0[1]), p0[2] + u * (p1[2] - p0[2]),
                           sb, cb, sc, cc, l1, l2)
        if not (_in(X, lim[0], lim[1], TRAVEL_TOL) and _in(Y, lim[2], lim[3], TRAVEL_TOL)
                and _in(Z, lim[4], lim[5], TRAVEL_TOL)):
            return False
    return True


@njit(cache=True)
def _stepped(axes0, tips0, r0, axes1, tips1, r1, B0, C0, singular_tol, l1, l2, lim, blim, ku, kb, kc):
    """The stepped track of the segment from row ``r0`` of ``axes0`` (unit axes) and ``tips0`` (mm)
    to row ``r1`` of ``axes1`` and ``tips1``, from (B0, C0), and what admissibility needs of it:
    for the rows the closed form (:func:`_closed_ok`) does not settle (a plain call, kept out of
    the callers' loops).

    Returns
    -------
    ok : bool
        No jump, every tracked pose inside the B limits, every tracked pivot (tip on the chord)
        inside the X/Y/Z limits; shared by every start C0 + 2 pi k.
    b1, c1, creg : float
        End pose and C of the last regular tracked pose (:func:`laserpose.core.tracking.track`).
    flags : int
    cmin, cmax : float
        Least and largest tracked C minus C0 (the C limits are checked per winding).
    need : int
        0, or the knots the track needs when the buffers ``ku, kb, kc`` hold fewer
        (:func:`_stepped_grown` grows them and calls again).
    """
    a0 = axes0[r0]
    a1 = axes1[r1]
    # the knots themselves (SPEC 9 asks that every tracked pose lies inside)
    nk, b1, c1, creg, flags = track(a0, a1, B0, C0, singular_tol, math.nan, ku, kb, kc)
    if nk > ku.shape[0]:
        return False, b1, c1, creg, flags, 0.0, 0.0, nk
    cmin = 0.0
    cmax = 0.0
    for k in range(nk):
        cmin = min(cmin, kc[k] - C0)
        cmax = max(cmax, kc[k] - C0)
    ok = (flags & JUMP) == 0 and _knots_ok(tips0[r0], tips1[r1], nk, ku, kb, kc, l1, l2, lim, blim)
    return ok, b1, c1, creg, flags, cmin, cmax, 0



@njit(cache=True)
def _stepped_grown(axes0, tips0, r0, axes1, tips1, r1, B0, C0, singular_tol, l1, l2, lim, blim, ku, kb, kc):
    """:func:`_stepped` with its knot buffers ``ku, kb, kc`` grown until the track fits: its
    results but ``need``, then the buffers (to pass to the next call)."""
    while True:
        ok, b1, c1, creg, flags, cmin, cmax, need = _stepped(axes0, tips0, r0, axes1, tips1, r1, B0, C0, singular_tol,
                                                             l1, l2, lim, blim, ku, kb, kc)
        if need == 0:
            return ok, b1, c1, creg, flags, cmin, cmax, ku, kb, kc
        ku, kb, kc = np.empty(need, np.int64), np.empty(need), np.empty(need)

@njit(cache=True, inline="always")
def _hit(flags, b1, c1, creg, shift, B1, C1, end_tol):
    """The tracked end (shifted by whole turns) is the end pose (B1, C1) (SPEC 9)."""
    if flags & END_SINGULAR:
        return B1 == 0.0 and abs(C1 - (creg + shift)) <= 0.5 * math.pi
    return abs(B1 - b1) <= end_tol and abs(C1 - (c1 + shift)) <= end_tol


@njit(cache=True)
def pair_layout(offsets, kind):
    """Where the candidate pairs of each cutting segment sit in an admissibility mask: ``(aoff,
    total)``, the pair (b of node i-1, c of node i) of a CUT node i at ``aoff[i] + b * K[i] + c``."""
    n = offsets.shape[0] - 1
    aoff = np.zeros(n, np.int64)
    tot = 0
    for i in range(1, n):
        aoff[i] = tot
        if kind[i] == 0:
            tot += (offsets[i] - offsets[i - 1]) * (offsets[i + 1] - offsets[i])
    return aoff, tot


@njit(cache=True, inline="always")
def _closed_range(start, stop, offsets, cb, cc, kind, xyz, axis, singular_tol, l1, l2, lim, blim, clim, aoff, adm,
                  pend):
    """The closed form of :func:`admissible_kernel` over the segments into nodes ``start:stop``
    (its arguments; ``aoff`` its pair layout): the pairs it settles into ``adm``, the first
    candidate of each group it leaves marked in ``pend``. Returns the groups looked at. (One
    chunk's work, inlined into the parallel kernel: called, it made the 1e6-point tracking 14 %
    slower, benchmarks/README.md.)"""
    box = np.empty((3, 4))
    cnt = 0
    for i in range(start, stop):
        if kind[i] != 0:
            continue
        a0 = axis[i - 1]
        a1 = axis[i]
        op = offsets[i - 1]
        kp = offsets[i] - op
        theta = arc_angle(a0, a1)
        arc_ok, d, beta1 = closed_arc(a0, a1, theta, singular_tol)
        side = 0
        beta_ext = math.nan
        if arc_ok:
            side = _segment_terms(a0, a1, xyz[i - 1], xyz[i], theta, l1, l2, box)
        a = 0
        while a < kp:
            B0 = cb[op + a]
            C0 = cc[op + a]
            g = _group_end(cb, op, kp, a)
            cnt += 1
            ok = False
            b1 = 0.0
            c1 = 0.0
            if arc_ok and abs(B0) > singular_tol:
                b1, c1 = closed_end(a1, B0, C0, d, beta1)
                sgn = 1.0 if B0 > 0.0 else -1.0
                ok, beta_ext = _closed_ok(a0, a1, theta, box, side, beta_ext, sgn, abs(B0), beta1, abs(c1 - C0),
                                          l1, l2, lim, blim)
            if ok:
                _fill(adm, aoff[i], a, g, offsets, i, cb, cc, CLOSED_FORM, b1, c1, c1, min(C0, c1) - C0,
                      max(C0, c1) - C0, C0, clim)
            else:
                pend[op + a] = True
            a = g
    return cnt


@njit(cache=True, parallel=True)
def admissible_kernel(offsets, cb, cc, kind, xyz, axis, singular_tol, l1, l2, lim, blim, clim):
    """Admissibility of every candidate pair of every cutting segment (SPEC 9).

    Parameters
    ----------
    offsets, cb, cc : candidates of the n nodes (rad), as the solver takes them.
    kind : int8[n]
        0 (CUT) or 1 (RAPID) for the segment arriving at node i.
    xyz, axis : float64[n, 3]
        CL point (mm) and unit tool axis of each node.
    singular_tol : float
        rad.
    l1, l2 : float
        mm.
    lim : float64[6]
        X, Y, Z travel (min, max pairs), mm.
    blim, clim : float64[2]
        B and C limits, rad (model angles).

    Returns
    -------
    adm : bool[:]
        For CUT node i, the pair (candidate b of node i-1, candidate c of node i) at
        ``aoff[i] + b * K[i] + c``.
    aoff : int64[n]
    tracks : int
        Tracks run (one per segment and start B sign; per candidate for a singular start).
    """
    n = offsets.shape[0] - 1
    aoff, tot = pair_layout(offsets, kind)
    adm = np.zeros(tot + 1, np.bool_)
    # The segments in a few chunks on all cores (each writes only its own segments' pairs); the
    # groups the closed form leaves are marked by their first candidate and run after, in order.
    pend = np.zeros(offsets[n] + 1, np.bool_)
    counts = np.zeros(CHUNKS, np.int64)
    for q in prange(CHUNKS):
        start, stop = chunk(q, 1, n)
        counts[q] = _closed_range(start, stop, offsets, cb, cc, kind, xyz, axis, singular_tol, l1, l2, lim, blim,
                                  clim, aoff, adm, pend)
    tracks = 0
    for q in range(CHUNKS):
        tracks += counts[q]
    marked = np.flatnonzero(pend)
    n_pend = marked.shape[0]
    ku = np.empty(256, np.int64)
    kb = np.empty(256)
    kc = np.empty(256)
    for k in range(n_pend):
        i = np.searchsorted(offsets, marked[k], side="right")   # the segment into node i starts there
        op = offsets[i - 1]
        a = marked[k] - op
        B0 = cb[op + a]
        C0 = cc[op + a]
        ok, b1, c1, creg, flags, cmin, cmax, ku, kb, kc = _stepped_grown(axis, xyz, i - 1, axis, xyz, i, B0, C0,
                                                                         singular_tol, l1, l2, lim, blim, ku, kb, kc)
        if ok:
            _fill(adm, aoff[i], a, _group_end(cb, op, offsets[i] - op, a), offsets, i, cb, cc, flags, b1, c1, creg,
                  cmin, cmax, C0, clim)
    return adm, aoff, tracks


@njit(cache=True, inline="always")
def _group_end(cb, op, kp, a):
    """End of the group of candidates a, a+1, ... of a node (offset ``op``, ``kp`` candidates) that
    share B (C0 + 2 pi k): one track serves them (a singular start, B = 0, is its own group)."""
    g = a + 1
    B0 = cb[op + a]
    if B0 != 0.0:
        while g < kp and cb[op + g] == B0:
            g += 1
    return g


@njit(cache=True, inline="always")
def _group_end_axis(cb, aid, op, kp, a):
    """:func:`_group_end` where the candidates of a node have several tool axes (``aid``, SPEC 12):
    a group shares B and the axis."""
    g = a + 1
    B0 = cb[op + a]
    if B0 != 0.0:
        while g < kp and cb[op + g] == B0 and aid[op + g] == aid[op + a]:
            g += 1
    return g


@njit(cache=True)
def _fill(adm, base0, a, g, offsets, i, cb, cc, flags, b1, c1, creg, cmin, cmax, C0, clim):
    """The mask entries of the pairs (s, c) of segment i, s in the group a..g-1 of one track from
    candidate a (C0) of node i-1: within the C limits along the track (per winding) and hitting c."""
    _fill_range(adm, base0, a, g, offsets, i, 0, offsets[i + 1] - offsets[i], cb, cc, flags, b1, c1, creg, cmin,
                cmax, C0, clim)


@njit(cache=True, inline="always")
def _fill_range(adm, base0, a, g, offsets, i, c_lo, c_hi, cb, cc, flags, b1, c1, creg, cmin, cmax, C0, clim):
    """:func:`_fill` for the end candidates c_lo..c_hi-1 of node i alone (those of one tool axis
    where the candidates have several, SPEC 12)."""
    op = offsets[i - 1]
    oc = offsets[i]
    kc_n = offsets[i + 1] - oc
    for s in range(a, g):
        if not (_in(cmin + cc[op + s], clim[0], clim[1], ANGLE_TOL)
                and _in(cmax + cc[op + s], clim[0], clim[1], ANGLE_TOL)):
            continue
        base = base0 + s * kc_n
        shift = cc[op + s] - C0
        for c in range(c_lo, c_hi):
            adm[base + c] = _hit(flags, b1, c1, creg, shift, cb[oc + c], cc[oc + c], END_TOL)


@njit(cache=True, inline="always")
def _model(words, k, col, direction):
    """Model angle (rad) of block k's B (col 3) or C (col 4) word (SPEC 9: NC value = direction x
    model angle)."""
    return math.radians(direction * words[k, col])


@njit(cache=True, inline="always")
def _block_closed_range(start, stop, axis, xyz, pts, blk, frm, words, bdir, cdir, end_tol, singular_tol, l1, l2, lim,
                        blim, clim, out, left):
    """The closed form of :func:`block_admissible` over rows ``start:stop`` (its arguments): the rows
    it settles into ``out``, the others marked in ``left``. (One chunk's work, inlined as
    :func:`_closed_range` is.)"""
    box = np.empty((3, 4))
    for r in range(start, stop):
        p = pts[r]
        a0 = axis[p - 1]
        a1 = axis[p]
        theta = arc_angle(a0, a1)
        arc_ok, d, beta1 = closed_arc(a0, a1, theta, singular_tol)
        B0 = _model(words, frm[r], 3, bdir)
        C0 = _model(words, frm[r], 4, cdir)
        ok = False
        b1 = 0.0
        c1 = 0.0
        if arc_ok and abs(B0) > singular_tol:
            side = _segment_terms(a0, a1, xyz[p - 1], xyz[p], theta, l1, l2, box)
            b1, c1 = closed_end(a1, B0, C0, d, beta1)
            ok, _ = _closed_ok(a0, a1, theta, box, side, math.nan, 1.0 if B0 > 0.0 else -1.0, abs(B0), beta1,
                               abs(c1 - C0), l1, l2, lim, blim)
        if ok:
            out[r] = _block_ok(CLOSED_FORM, b1, c1, c1, min(C0, c1) - C0, max(C0, c1) - C0, C0, _model(words, blk[r], 3, bdir),
                               _model(words, blk[r], 4, cdir), end_tol, singular_tol, clim)
        else:
            left[r] = True


@njit(cache=True, parallel=True)
def block_admissible(axis, xyz, pts, blk, frm, words, bdir, cdir, end_tol, singular_tol, l1, l2, lim, blim, clim):
    """Admissibility (SPEC 9) of given pose pairs, one a row: what ``verify`` checks of the laser-on
    blocks of a written program, whose angles are rounded (hence ``end_tol``, rad).

    Parameters
    ----------
    axis, xyz : float64[n, 3]
        Unit tool axes and tips of the CL points.
    pts, blk, frm : int64[m]
        Row r is the pair of the poses of blocks ``frm[r]`` (the pose at point ``pts[r] - 1``)
        and ``blk[r]`` (at point ``pts[r]``), on the CL segment between those points.
    words : float64[k, 5]
        X Y Z B C words of every block of the program (B, C: NC values, degrees).
    bdir, cdir : int
        NC value = direction x model angle (SPEC 9).
    end_tol : float
        The tracked end against the block's end pose, rad.
    singular_tol, l1, l2, lim, blim, clim
        As :func:`admissible_kernel`.

    Returns
    -------
    bool[m]
    """
    m = pts.shape[0]
    out = np.zeros(m, np.bool_)
    # rows in a few chunks on all cores (each writes its own rows); rows left to the stepped track
    # are marked and run after, in order
    left = np.zeros(m, np.bool_)
    for q in prange(CHUNKS):
        start, stop = chunk(q, 0, m)
        _block_closed_range(start, stop, axis, xyz, pts, blk, frm, words, bdir, cdir, end_tol, singular_tol, l1, l2,
                            lim, blim, clim, out, left)
    pend = np.flatnonzero(left)
    n_pend = pend.shape[0]
    ku = np.empty(256, np.int64)
    kb = np.empty(256)
    kc = np.empty(256)
    for k in range(n_pend):
        r = pend[k]
        p = pts[r]
        B0 = _model(words, frm[r], 3, bdir)
        C0 = _model(words, frm[r], 4, cdir)
        if abs(B0) <= singular_tol:
            B0 = 0.0                # (a rounded B of a singular pose)
        ok, b1, c1, creg, flags, cmin, cmax, ku, kb, kc = _stepped_grown(axis, xyz, p - 1, axis, xyz, p, B0, C0,
                                                                         singular_tol, l1, l2, lim, blim, ku, kb, kc)
        out[r] = ok and _block_ok(flags, b1, c1, creg, cmin, cmax, C0, _model(words, blk[r], 3, bdir), _model(words, blk[r], 4, cdir), end_tol, singular_tol,
                                  clim)
    return out


@njit(cache=True, inline="always")
def _block_ok(flags, b1, c1, creg, cmin, cmax, C0, B1, C1, end_tol, singular_tol, clim):
    """A block's track (from C0, C within [C0 + cmin, C0 + cmax]) inside the C limits, its end the
    block's end pose (B1, C1; where the track ends singular, a rounded B is 0). A regular end keeps
    its written B: a pose 0.0010004 deg from the pole is written B0.00100, at singular_tol_deg, and
    is the tracked end to the words' rounding, not a singular pose."""
    if abs(B1) <= singular_tol and flags & END_SINGULAR:
        B1 = 0.0
    return (_in(cmin + C0, clim[0], clim[1], ANGLE_TOL) and _in(cmax + C0, clim[0], clim[1], ANGLE_TOL)
            and _hit(flags, b1, c1, creg, 0.0, B1, C1, end_tol))
