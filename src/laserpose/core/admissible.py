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
from numba import njit

from laserpose.core.tracking import CLOSED_FORM, END_SINGULAR, JUMP, U_ONE, arc_angle, closed_arc, closed_end, track

END_TOL = math.radians(1e-6)     # rad, the tracked end against q1
ANGLE_TOL = 1e-9                 # rad, limits (SPEC 2)
TRAVEL_TOL = 1e-6                # mm


@njit(cache=True, inline="always")
def _in(v, lo, hi, tol):
    return v >= lo - tol and v <= hi + tol


@njit(cache=True, inline="always")
def _box_ok(p0, p1, a0, a1, theta, sgn, dc, l1, l2, lim):
    """A bound on the pivot over a track that keeps one B sign (``sgn``) with C monotone over
    ``dc`` (|dc| < pi): pivot(u) = tip(u) + L2 a(u) + L1 (sin C, -cos C, 0), the tip on the chord,
    a(u) on the great circle arc (within L2 (1 - cos(theta / 2)) <= L2 theta^2 / 8 of its chord)
    and the L1 term on a circle arc (likewise with dc). True when the sum of the three terms'
    boxes, widened by those bounds, is inside the X/Y/Z limits (then every tracked pivot is).
    (sin C, cos C) = sgn (a_y, a_x) / |a_xy|: no trigonometry."""
    s = 0.125 * (l2 * theta * theta + abs(l1) * dc * dc)
    r0 = sgn / math.sqrt(a0[0] * a0[0] + a0[1] * a0[1])        # (math.hypot is 10x slower)
    r1 = sgn / math.sqrt(a1[0] * a1[0] + a1[1] * a1[1])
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
        lo = min(p0[q], p1[q]) + l2 * min(a0[q], a1[q]) + min(e0, e1) - s
        hi = max(p0[q], p1[q]) + l2 * max(a0[q], a1[q]) + max(e0, e1) + s
        if lo < lim[2 * q] - TRAVEL_TOL or hi > lim[2 * q + 1] + TRAVEL_TOL:
            return False
    return True


@njit(cache=True, inline="always")
def _b_inside(a0, a1, theta, sgn, blim):
    """Every B = sgn * beta(u) on the great circle arc from a0 to a1 inside the B limits, given
    that both ends are (they are candidates). beta has at most one interior extremum: a minimum
    where the arc bulges towards the pole (z rises at a0 and falls at a1), a maximum where it
    bulges towards the antipole; it is computed only where a limit could be crossed by it."""
    if theta < 1e-9:
        return True
    ct = a0[0] * a1[0] + a0[1] * a1[1] + a0[2] * a1[2]
    p = a1[2] - ct * a0[2]
    q = a0[2] - ct * a1[2]
    toward_pole = p > 0.0 and q > 0.0
    if not (toward_pole or (p < 0.0 and q < 0.0)):
        return True
    # the limit on |B| on the side of the extremum: |B| >= bound towards the pole, <= away
    if sgn > 0.0:
        bound = blim[0] if toward_pole else blim[1]
    else:
        bound = -blim[1] if toward_pole else -blim[0]
    if toward_pole and bound <= 0.0:
        return True
    nz = abs(a0[0] * a1[1] - a0[1] * a1[0]) / math.sin(theta)
    r = math.sqrt(max(0.0, 1.0 - nz * nz))
    if toward_pole:
        return math.atan2(nz, r) >= bound - ANGLE_TOL
    return math.atan2(nz, -r) <= bound + ANGLE_TOL


@njit(cache=True)
def _knots_ok(p0, p1, n, ku, kb, kc, l1, l2, lim, blim):
    """B limits and pivots of stored knots (C limits are checked per winding by the caller)."""
    for k in range(n):
        B = kb[k]
        C = kc[k]
        if not _in(B, blim[0], blim[1], ANGLE_TOL):
            return False
        u = ku[k] / U_ONE
        sb, cb, sc, cc = math.sin(B), math.cos(B), math.sin(C), math.cos(C)
        for q in range(3):
            t = p0[q] + u * (p1[q] - p0[q])
            if q == 0:
                v = t + l2 * sb * cc + l1 * sc
            elif q == 1:
                v = t + l2 * sb * sc - l1 * cc
            else:
                v = t + l2 * cb
            if not _in(v, lim[2 * q], lim[2 * q + 1], TRAVEL_TOL):
                return False
    return True


@njit(cache=True, inline="always")
def _row(a0, a1, p0, p1, theta, arc_ok, d, beta1, B0, C0, singular_tol, l1, l2, lim, blim, ku, kb, kc):
    """The track of one segment from (B0, C0) and what admissibility needs of it.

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
        0, or the knots a stepped track needs when the buffers ``ku, kb, kc`` hold fewer (the
        caller grows them and calls again).
    """
    closed = arc_ok and abs(B0) > singular_tol
    b1 = 0.0
    c1 = 0.0
    if closed:
        b1, c1 = closed_end(a1, B0, C0, d, beta1)
    creg = c1
    flags = CLOSED_FORM
    cmin = min(C0, c1) - C0
    cmax = max(C0, c1) - C0
    ok = False
    if closed:
        # C is monotone on a closed-form track, so its extremes are the ends
        sgn = 1.0 if B0 > 0.0 else -1.0
        ok = (_b_inside(a0, a1, theta, sgn, blim)
              and _box_ok(p0, p1, a0, a1, theta, sgn, abs(c1 - C0), l1, l2, lim))
    need = 0
    if not ok:
        # the knots themselves (SPEC 9 asks that every tracked pose lies inside)
        nk, b1, c1, creg, flags = track(a0, a1, B0, C0, singular_tol, math.nan, ku, kb, kc)
        if nk > ku.shape[0]:
            return False, b1, c1, creg, flags, 0.0, 0.0, nk
        cmin = 0.0
        cmax = 0.0
        for k in range(nk):
            cmin = min(cmin, kc[k] - C0)
            cmax = max(cmax, kc[k] - C0)
        ok = (flags & JUMP) == 0 and _knots_ok(p0, p1, nk, ku, kb, kc, l1, l2, lim, blim)
    return ok, b1, c1, creg, flags, cmin, cmax, need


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


@njit(cache=True)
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
    ku = np.empty(256, np.int64)
    kb = np.empty(256)
    kc = np.empty(256)
    tracks = 0
    for i in range(1, n):
        if kind[i] != 0:
            continue
        a0 = axis[i - 1]
        a1 = axis[i]
        op = offsets[i - 1]
        kp = offsets[i] - op
        oc = offsets[i]
        kc_n = offsets[i + 1] - oc
        theta = arc_angle(a0, a1)
        arc_ok, d, beta1 = closed_arc(a0, a1, theta, singular_tol)
        a = 0
        while a < kp:
            B0 = cb[op + a]
            C0 = cc[op + a]
            g = a + 1               # the candidates a..g-1 share B (C0 + 2 pi k): one track
            if B0 != 0.0:
                while g < kp and cb[op + g] == B0:
                    g += 1
            tracks += 1
            while True:
                ok, b1, c1, creg, flags, cmin, cmax, need = _row(
                    a0, a1, xyz[i - 1], xyz[i], theta, arc_ok, d, beta1, B0, C0, singular_tol, l1, l2, lim, blim,
                    ku, kb, kc)
                if need == 0:
                    break
                ku, kb, kc = np.empty(need, np.int64), np.empty(need), np.empty(need)
            if ok:
                for s in range(a, g):
                    if not (_in(cmin + cc[op + s], clim[0], clim[1], ANGLE_TOL)
                            and _in(cmax + cc[op + s], clim[0], clim[1], ANGLE_TOL)):
                        continue
                    base = aoff[i] + s * kc_n
                    shift = cc[op + s] - C0
                    for c in range(kc_n):
                        adm[base + c] = _hit(flags, b1, c1, creg, shift, cb[oc + c], cc[oc + c], END_TOL)
            a = g
    return adm, aoff, tracks


@njit(cache=True)
def block_admissible(a0s, a1s, p0s, p1s, B0s, C0s, B1s, C1s, end_tol, singular_tol, l1, l2, lim, blim, clim):
    """Admissibility (SPEC 9) of given pose pairs, one a row: what ``verify`` checks of the laser-on
    blocks of a written program, whose angles are rounded (hence ``end_tol``, rad).

    Parameters
    ----------
    a0s, a1s, p0s, p1s : float64[m, 3]
        Tool axes and tips of the CL points the block runs between.
    B0s, C0s, B1s, C1s : float64[m]
        Poses of the block's start and end, rad.
    end_tol : float
        The tracked end against the block's end pose, rad.
    singular_tol, l1, l2, lim, blim, clim
        As :func:`admissible_kernel`.

    Returns
    -------
    bool[m]
    """
    m = a0s.shape[0]
    out = np.zeros(m, np.bool_)
    ku = np.empty(256, np.int64)
    kb = np.empty(256)
    kc = np.empty(256)
    for r in range(m):
        a0 = a0s[r]
        a1 = a1s[r]
        theta = arc_angle(a0, a1)
        arc_ok, d, beta1 = closed_arc(a0, a1, theta, singular_tol)
        B0 = B0s[r]
        C0 = C0s[r]
        if abs(B0) <= singular_tol:
            B0 = 0.0                # (a rounded B of a singular pose)
        while True:
            ok, b1, c1, creg, flags, cmin, cmax, need = _row(
                a0, a1, p0s[r], p1s[r], theta, arc_ok, d, beta1, B0, C0, singular_tol, l1, l2, lim, blim, ku, kb, kc)
            if need == 0:
                break
            ku, kb, kc = np.empty(need, np.int64), np.empty(need), np.empty(need)
        B1 = B1s[r] if abs(B1s[r]) > singular_tol else 0.0
        out[r] = (ok and _in(cmin + C0, clim[0], clim[1], ANGLE_TOL) and _in(cmax + C0, clim[0], clim[1], ANGLE_TOL)
                  and _hit(flags, b1, c1, creg, 0.0, B1, C1s[r], end_tol))
    return out
