"""Tracking of the tool axis between two CL points (SPEC 9).

A cutting segment from CL point s-1 to s has the reference axis ``a(u) = slerp(a0, a1, u)``.
Tracking follows it from a start pose in steps of 1/64 of u, each step halved while C changes by
more than 5 deg (down to 2^-26), taking at each step the pose of a(u) nearest the previous one
(least |dB| + |dC|, ties in canonical order). Where a(u) is singular, B = 0 and C is carried on
linearly from the last regular pose to the next regular one (or to ``c_end`` at u = 1). A step
that enters or leaves a singular stretch is halved down to 2^-26 too, so the regular poses around
a stretch lie at its borders (to 2^-26 of u): the tracked pose is then continuous in u (B aside,
which steps by at most singular_tol there), and refining the tracking to include any u (SPEC 9's
inner block ends) leaves the stretch's carried C as it is.

Positions along a segment are integers in units of 2^-26 of u (``U_ONE = 2**26``), so every knot of
the tracking and of the linearisation (at most 16 bisection levels) is exact.

Angles in rad (model angles of SPEC 2), axes unit 3-vectors.
"""

from __future__ import annotations

import math

import numpy as np
from laserpose.core.jit import njit

TWO_PI = 2.0 * math.pi
U_ONE = 1 << 26            # u = 1 in knot units
U_BASE = 1 << 20           # the base step 1/64
MAX_DC = math.radians(5.0)  # larger C steps are halved

# flags returned by track
END_SINGULAR = 1           # a1 is singular: the end C was carried to c_end (or held, c_end NaN)
JUMP = 2                   # a step at the smallest size still turned C by more than 5 deg
CLOSED_FORM = 4            # computed in closed form (no knots stored)


@njit(cache=True, inline="always")
def arc_angle(a0, a1):
    """Angle between two unit vectors, rad (atan2 of |a0 x a1| and a0 . a1: exact near 0 and pi)."""
    cx = a0[1] * a1[2] - a0[2] * a1[1]
    cy = a0[2] * a1[0] - a0[0] * a1[2]
    cz = a0[0] * a1[1] - a0[1] * a1[0]
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), a0[0] * a1[0] + a0[1] * a1[1] + a0[2] * a1[2])


@njit(cache=True, inline="always")
def slerp(a0, a1, theta, u):
    """The reference axis a(u) of SPEC 9 as (x, y, z); linear and normalised below 1e-9 rad."""
    if theta < 1e-9:
        x = a0[0] + u * (a1[0] - a0[0])
        y = a0[1] + u * (a1[1] - a0[1])
        z = a0[2] + u * (a1[2] - a0[2])
        n = math.sqrt(x * x + y * y + z * z)
        return x / n, y / n, z / n
    s = math.sin(theta)
    w0 = math.sin((1.0 - u) * theta) / s
    w1 = math.sin(u * theta) / s
    return w0 * a0[0] + w1 * a1[0], w0 * a0[1] + w1 * a1[1], w0 * a0[2] + w1 * a1[2]


@njit(cache=True, inline="always")
def nearest_pose(x, y, z, bp, cp):
    """Among all poses of axis (x, y, z) (both signs of B, every C + 2 pi m), the one with the least
    |B - bp| + |C - cp|; ties go to the earlier in canonical order (B descending, C ascending).
    Returns ``(B, C)``. The C values are formed as in :func:`laserpose.core.kinematics.inverse`."""
    beta = math.atan2(math.hypot(x, y), z)
    best_b = 0.0
    best_c = 0.0
    best = math.inf
    for s in range(2):
        if s == 0:
            bb = beta
            c0 = math.atan2(y, x)
        else:
            bb = -beta
            c0 = math.atan2(-y, -x)
        m = math.floor((cp - c0) / TWO_PI)
        for k in range(2):
            c = c0 + TWO_PI * (m + k)
            cost = abs(bb - bp) + abs(c - cp)
            if cost < best:
                best = cost
                best_b = bb
                best_c = c
    return best_b, best_c


@njit(cache=True, inline="always")
def lowbit(v):
    return v & -v


@njit(cache=True)
def track(a0, a1, b0, c0, singular_tol, c_end, ku, kb, kc):
    """Track the reference axis of one cutting segment from a start pose (SPEC 9).

    Parameters
    ----------
    a0, a1 : ndarray, shape (3,)
        Unit tool axes of the segment's CL points s-1 and s.
    b0, c0 : float
        Start pose (model angles, rad): a pose of ``a0`` (a candidate of point s-1).
    singular_tol : float
        Polar angle (rad) at or below which an axis is singular (SPEC 2).
    c_end : float
        C (rad) to which a singular stretch that reaches u = 1 carries C (the end pose's C);
        NaN: hold the C of the last regular pose.
    ku : ndarray of int64, shape (cap,)
        Out: knot positions in units of 2^-26 of u (``U_ONE`` is u = 1). With ``cap == 0`` no
        knot is stored and, where the arc keeps clear of the pole (see :func:`closed_form`) and the
        start pose is regular, the end pose is found in closed form, equal to the stepped one.
    kb, kc : ndarray of float64, shape (cap,)
        Out: tracked B and C (rad) at the knots.

    Returns
    -------
    n : int
        Number of knots (u = 0 and u = 1 included; 0 in closed form). Only the first ``cap`` are
        stored: call again with larger arrays if ``n > cap``.
    b1, c1 : float
        Tracked pose at u = 1, rad.
    c_reg : float
        C of the last regular tracked pose (the end pose's own C where a1 is regular; SPEC 9's
        admissibility test for a singular a1 compares the end pose's C with it).
    flags : int
        ``END_SINGULAR | JUMP | CLOSED_FORM``.
    """
    cap = ku.shape[0]
    theta = arc_angle(a0, a1)
    if cap == 0:
        ok, b1, c1 = closed_form(a0, a1, theta, b0, c0, singular_tol)
        if ok:
            return 0, b1, c1, c1, CLOSED_FORM
    flags = 0
    n = 0
    if cap > 0:
        ku[0] = 0
        kb[0] = b0
        kc[0] = c0
    n = 1
    pos = 0
    bp = b0                  # previous tracked pose
    cp = c0
    ra_u = 0                 # the last regular pose (anchor of a singular stretch)
    ra_c = c0
    ra_n = 0
    x, y, z = a0[0], a0[1], a0[2]
    sing_prev = math.atan2(math.hypot(x, y), z) <= singular_tol and b0 == 0.0
    while pos < U_ONE:
        h = U_BASE if pos == 0 else min(U_BASE, lowbit(pos))
        while True:
            nxt = pos + h
            x, y, z = slerp(a0, a1, theta, nxt / U_ONE)
            sing = math.atan2(math.hypot(x, y), z) <= singular_tol
            if sing != sing_prev and h > 1:
                # a step into or out of a singular stretch is halved down to the smallest: the
                # stretch's end poses are the regular poses at its borders, so C carried between
                # them is continuous in u and stays so however the tracking is refined
                h >>= 1
                continue
            if sing:
                nb = 0.0
                nc = ra_c
                break
            nb, nc = nearest_pose(x, y, z, bp, cp)
            if sing_prev or abs(nc - cp) <= MAX_DC:
                break
            if h == 1:
                flags |= JUMP
                break
            h >>= 1
        if not sing and sing_prev and cap > 0:
            # The singular stretch after the anchor: C linear in u from the anchor to this pose.
            for k in range(ra_n + 1, min(n, cap)):
                kc[k] = ra_c + (nc - ra_c) * ((ku[k] - ra_u) / (nxt - ra_u))
        if cap > n:
            ku[n] = nxt
            kb[n] = nb
            kc[n] = nc
        if not sing:
            ra_u = nxt
            ra_c = nc
            ra_n = n
        n += 1
        pos = nxt
        bp = nb              # a singular pose: B = 0, C (for the next choice) that of the anchor
        cp = nc
        sing_prev = sing
    if sing_prev:
        flags |= END_SINGULAR
        if not math.isnan(c_end) and ra_u < U_ONE:
            if cap > 0:
                for k in range(ra_n + 1, min(n, cap)):
                    kc[k] = ra_c + (c_end - ra_c) * ((ku[k] - ra_u) / (U_ONE - ra_u))
            return n, 0.0, c_end, ra_c, flags
        return n, 0.0, ra_c, ra_c, flags
    return n, bp, cp, cp, flags


@njit(cache=True, inline="always")
def closed_form(a0, a1, theta, b0, c0, singular_tol):
    """End pose of a track from a regular start pose whose arc keeps away from the pole: ``(ok, B1,
    C1)`` (:func:`closed_arc`, then :func:`closed_end`), as :func:`track` returns it (with n = 0, C1
    as ``c_reg``, flags ``CLOSED_FORM``) where ok."""
    if not abs(b0) > singular_tol:
        return False, 0.0, 0.0
    ok, d, beta1 = closed_arc(a0, a1, theta, singular_tol)
    if not ok:
        return False, 0.0, 0.0
    b1, c1 = closed_end(a1, b0, c0, d, beta1)
    return True, b1, c1


@njit(cache=True, inline="always")
def closed_arc(a0, a1, theta, singular_tol):
    """Whether the tracks of a segment have a closed form, and its shared terms: ``(ok, d, beta1)``.

    Along a great-circle arc shorter than half a turn the azimuth moves monotonically by less than
    half a turn, so by the principal value of its change. A step of angular length l at least
    beta_min from the pole turns the azimuth by less than 175 deg when l < 45 beta_min, and then the
    nearest pose of a step that C does not halve is always on the same branch (same B sign, C
    continuous): the end pose is that branch's. ok is False where the arc comes within
    ``max(2 singular_tol, theta / 2048)`` of the pole (1/64 of the arc over 32) or the azimuth change
    is within 1e-6 rad of half a turn: the caller steps then. ``d`` is the azimuth change (rad),
    ``beta1`` the polar angle of a1; both serve the tracks of either B sign (:func:`closed_end`).
    """
    r0 = math.hypot(a0[0], a0[1])          # sines of the end polar angles
    r1 = math.hypot(a1[0], a1[1])
    s_min = min(r0, r1)
    if theta >= 1e-9:
        # z along the arc is R cos(t - t*); it peaks (or troughs) inside the arc where it rises
        # (falls) at a0 and falls (rises) at a1, and there the sine of the polar angle is |n_z|
        # (n the arc plane's unit normal): the arc's nearest approach to the pole (or antipole).
        ct = a0[0] * a1[0] + a0[1] * a1[1] + a0[2] * a1[2]
        p = a1[2] - ct * a0[2]
        q = a0[2] - ct * a1[2]
        if (p > 0.0 and q > 0.0) or (p < 0.0 and q < 0.0):
            s_min = abs(a0[0] * a1[1] - a0[1] * a1[0]) / math.sin(theta)
    lim = max(2.0 * singular_tol, theta / 2048.0, 1e-12)
    if lim >= 1.5 or s_min <= math.sin(lim):
        return False, 0.0, 0.0
    # the azimuth change, principal value (the angle between the axes' xy projections)
    d = math.atan2(a0[0] * a1[1] - a0[1] * a1[0], a0[0] * a1[0] + a0[1] * a1[1])
    if abs(d) > math.pi - 1e-6:
        return False, 0.0, 0.0
    return True, d, math.atan2(r1, a1[2])


@njit(cache=True, inline="always")
def closed_end(a1, b0, c0, d, beta1):
    """End pose (B1, C1) of the closed-form track from (b0, c0) (see :func:`closed_arc`)."""
    if b0 > 0.0:
        b1 = beta1
        c01 = math.atan2(a1[1], a1[0])
    else:
        b1 = -beta1
        c01 = math.atan2(-a1[1], -a1[0])
    m = math.floor((c0 + d - c01) / TWO_PI + 0.5)
    return b1, c01 + TWO_PI * m


@njit(cache=True)
def track_ends(a0s, a1s, b0s, c0s, singular_tol, c_ends):
    """:func:`track` for many (segment, start pose) rows, end poses only.

    Parameters
    ----------
    a0s, a1s : ndarray, shape (m, 3)
        Axes of each row's segment ends.
    b0s, c0s : ndarray, shape (m,)
        Start poses, rad. A track does not depend on the C winding it starts from (a start
        C + 2 pi k gives every tracked C + 2 pi k), so one row per segment and B sign serves
        every candidate pair of that segment.
    singular_tol : float
    c_ends : ndarray, shape (m,)
        As ``c_end`` of :func:`track` (NaN: none).

    Returns
    -------
    b1, c1, c_reg : ndarray, shape (m,)
    flags : ndarray of int64, shape (m,)
    """
    m = a0s.shape[0]
    b1 = np.empty(m)
    c1 = np.empty(m)
    cr = np.empty(m)
    fl = np.empty(m, np.int64)
    ku = np.empty(0, np.int64)
    kf = np.empty(0)
    for r in range(m):
        _, b1[r], c1[r], cr[r], fl[r] = track(a0s[r], a1s[r], b0s[r], c0s[r], singular_tol, c_ends[r],
                                              ku, kf, kf)
    return b1, c1, cr, fl


@njit(cache=True, inline="always")
def continuous_pose(a0, a1, theta, b0, c0, u):
    """The tracked pose (B, C) at u of a track that :func:`track` finds in closed form (its
    ``CLOSED_FORM`` flag): the branch of the start pose (b0, c0), C continuous along the azimuth
    (which moves by the principal value of its change over any part of the arc)."""
    x, y, z = slerp(a0, a1, theta, u)
    beta = math.atan2(math.hypot(x, y), z)
    if b0 > 0.0:
        cs = math.atan2(y, x)
    else:
        beta = -beta
        cs = math.atan2(-y, -x)
    d = math.atan2(a0[0] * y - a0[1] * x, a0[0] * x + a0[1] * y)
    m = math.floor((c0 + d - cs) / TWO_PI + 0.5)
    return beta, cs + TWO_PI * m
