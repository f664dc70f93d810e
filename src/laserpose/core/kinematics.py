"""Kinematics of the head-head B/C machine (SPEC section 2; paper eq 1-11).

All functions work on numpy arrays: positions in mm, angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.core.parallel import CHUNKS, chunk
from laserpose.errors import PointError

ANGLE_TOL = 1e-9   # rad, inclusive limit tolerance for B and C
TRAVEL_TOL = 1e-6  # mm, inclusive limit tolerance for X, Y, Z
TWO_PI = 2.0 * np.pi


# The pose equations (SPEC 2, eq 5-7), written here once for every kernel and every numpy function.
# They take the sines and cosines of B and C (``sb, cb, sc, cc``: a kernel often has them already,
# one sin and cos of B for all its C values, or one set for the tip and the axis) and only multiply
# and add, so that the one function also serves whole numpy arrays through :func:`plain`, with the
# same operations in the same order element by element (the same bits as a kernel's). Inlined
# into the kernels that call them, as the expressions they replace were.

@njit(cache=True, inline="always")
def tip_of(X, Y, Z, sb, cb, sc, cc, l1, l2):
    """Nozzle tip (mm) of the pose with pivot (X, Y, Z) and angles B, C (eq 5); ``sb ... cc`` are
    sin B, cos B, sin C, cos C."""
    return X - l2 * sb * cc - l1 * sc, Y - l2 * sb * sc + l1 * cc, Z - l2 * cb


@njit(cache=True, inline="always")
def axis_of(sb, cb, sc, cc):
    """Unit tool axis (from the tip towards the head) at angles B, C (eq 6), from their sines and
    cosines."""
    return sb * cc, sb * sc, cb


@njit(cache=True, inline="always")
def pivot_of(x, y, z, sb, cb, sc, cc, l1, l2):
    """Pivot X, Y, Z (mm) that puts the tip at (x, y, z) at angles B, C (eq 7), from their sines
    and cosines."""
    return x + l2 * sb * cc + l1 * sc, y + l2 * sb * sc - l1 * cc, z + l2 * cb


@njit(cache=True, inline="always")
def trig(b, c):
    """``sin B, cos B, sin C, cos C`` of angles in rad: the arguments of the pose equations."""
    return math.sin(b), math.cos(b), math.sin(c), math.cos(c)


def plain(f):
    """The Python function of a kernel (numba's ``py_func``; the function itself where the kernels
    run as plain Python): the pose equations on numpy arrays."""
    return getattr(f, "py_func", f)


def forward(X, Y, Z, B, C, l1: float, l2: float):
    """Tip point and tool axis of poses (eq 5, 6).

    Parameters
    ----------
    X, Y, Z : array_like
        Pivot position, mm.
    B, C : array_like
        Rotary angles, rad.
    l1, l2 : float
        Head offsets L1, L2, mm.

    Returns
    -------
    tip : ndarray, shape (n, 3)
        Nozzle tip, mm.
    axis : ndarray, shape (n, 3)
        Unit tool axis (from the tip towards the head).
    """
    X, Y, Z, B, C = (np.asarray(a, dtype=float) for a in (X, Y, Z, B, C))
    sb, cb, sc, cc = np.sin(B), np.cos(B), np.sin(C), np.cos(C)
    tip = np.stack(plain(tip_of)(X, Y, Z, sb, cb, sc, cc, l1, l2), axis=-1)
    axis = np.stack(plain(axis_of)(sb, cb, sc, cc), axis=-1)
    return tip, axis


def pivot(xyz, B, C, l1: float, l2: float):
    """Pivot position X, Y, Z (mm) of a CL point at angles B, C (eq 7).

    ``xyz`` has shape (..., 3); ``B`` and ``C`` broadcast against ``xyz[..., 0]``.
    """
    xyz = np.asarray(xyz, dtype=float)
    sb, cb, sc, cc = np.sin(B), np.cos(B), np.sin(C), np.cos(C)
    return plain(pivot_of)(xyz[..., 0], xyz[..., 1], xyz[..., 2], sb, cb, sc, cc, l1, l2)


@dataclass
class Candidates:
    """The candidate poses of n points, ragged, in canonical order (B descending, C ascending).

    Attributes
    ----------
    offsets : ndarray of int64, shape (n + 1,)
        Candidates of point p are ``offsets[p]:offsets[p + 1]``.
    b, c : ndarray of float64
        Angles, rad.
    x, y, z : ndarray of float64
        Pivot position, mm.
    singular : ndarray of bool, shape (n,)
        Points whose tool axis is within ``singular_tol_deg`` of +Z.
    """

    offsets: np.ndarray
    b: np.ndarray
    c: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    singular: np.ndarray

    @property
    def counts(self) -> np.ndarray:
        return np.diff(self.offsets)

    def of(self, p: int) -> slice:
        return slice(int(self.offsets[p]), int(self.offsets[p + 1]))


def _in(v, lo, hi, tol):
    return (v >= lo - tol) & (v <= hi + tol)


def _c_branches(c0, c_lo, c_hi):
    """All C = c0 + 2 pi m inside [c_lo, c_hi] (tolerance ANGLE_TOL), padded with NaN.

    ``c0`` has shape (...); returns shape (..., M), ascending along the last axis.
    """
    m_lo = np.ceil((c_lo - ANGLE_TOL - c0) / TWO_PI)
    m_hi = np.floor((c_hi + ANGLE_TOL - c0) / TWO_PI)
    width = int(np.max(m_hi - m_lo)) + 1 if c0.size else 1
    width = max(width, 1)
    m = m_lo[..., None] + np.arange(width)
    c = c0[..., None] + TWO_PI * m
    ok = (m <= m_hi[..., None]) & _in(c, c_lo, c_hi, ANGLE_TOL)
    return np.where(ok, c, np.nan)


def _travel_ok(x, y, z, lim):
    (x0, x1), (y0, y1), (z0, z1) = lim
    return _in(x, x0, x1, TRAVEL_TOL) & _in(y, y0, y1, TRAVEL_TOL) & _in(z, z0, z1, TRAVEL_TOL)


def _singular_neighbours(singular, group):
    """For each singular point: the nearest regular points before and after it in its run.

    Returns ``(sp, prev, has_prev, nxt, has_next)``: the singular points' indices, the
    indices of the neighbours, and whether each lies in the same run of ``group`` (SPEC 2).
    """
    n = len(singular)
    sp = np.flatnonzero(singular)
    idx = np.arange(n)
    run_id = np.cumsum(np.r_[True, group[1:] != group[:-1]]) - 1
    prev = np.maximum.accumulate(np.where(~singular, idx, -1))[sp]
    nxt = np.minimum.accumulate(np.where(~singular, idx, n)[::-1])[::-1][sp]
    has_prev = (prev >= 0) & (run_id[np.maximum(prev, 0)] == run_id[sp])
    has_next = (nxt < n) & (run_id[np.minimum(nxt, n - 1)] == run_id[sp])
    return sp, prev, has_prev, nxt, has_next


def _finish_pool(pool, alone, c_lim):
    """The singular points' C values: neighbours' union, sorted, duplicates within 1e-9 rad merged;
    a point with no regular neighbour in its run takes the in-range C nearest 0. NaN pads."""
    pool[alone, 0] = min(max(0.0, c_lim[0]), c_lim[1])
    pool.sort(axis=1)                                  # NaN last
    dup = np.zeros_like(pool, dtype=bool)
    dup[:, 1:] = np.abs(np.diff(pool, axis=1)) <= ANGLE_TOL
    pool[dup] = np.nan
    pool.sort(axis=1)
    return pool


def _travel_reason(xs, ys, zs, lim) -> str:
    names = ("X", "Y", "Z")
    for name, v, (lo, hi) in zip(names, (xs, ys, zs), lim):
        v = np.asarray(v)
        if v.size and not np.any(_in(v, lo, hi, TRAVEL_TOL)):
            need = ", ".join(f"{u:.3f}" for u in v[:4])
            return f"{name} travel [{lo:g}, {hi:g}] mm is in the way ({name} would be {need})"
    return "X/Y/Z travel is in the way (no pose is inside all three at once)"


def inverse(xyz, axis, group, l1: float, l2: float, x_lim, y_lim, z_lim, b_lim, c_lim,
            singular_tol: float) -> Candidates:
    """Every pose that reaches each CL point, inside every limit (eq 7-11, SPEC 2).

    Parameters
    ----------
    xyz : ndarray, shape (n, 3)
        Cut points, mm.
    axis : ndarray, shape (n, 3)
        Unit tool axes.
    group : ndarray of int, shape (n,)
        Contour of each point; a singular point takes its C values from the
        nearest regular points before and after it with the same group value
        in an unbroken run.
    l1, l2 : float
        Head offsets, mm.
    x_lim, y_lim, z_lim : (float, float)
        Travel limits, mm (infinite for none).
    b_lim, c_lim : (float, float)
        Rotary limits, rad.
    singular_tol : float
        Polar angle (rad) at or below which a tool axis counts as vertical.

    Returns
    -------
    Candidates

    Raises
    ------
    PointError
        For the first point no pose reaches, naming the limit in the way.
    """
    xyz = np.ascontiguousarray(np.asarray(xyz, dtype=float).reshape(-1, 3))
    axis = np.asarray(axis, dtype=float).reshape(-1, 3)
    group = np.asarray(group).reshape(-1)
    i, j, k = axis[:, 0], axis[:, 1], axis[:, 2]
    beta = np.arctan2(np.hypot(i, j), k)
    singular = beta <= singular_tol
    c0p = np.arctan2(j, i)
    c0m = np.arctan2(-j, -i)
    lim = np.array([*x_lim, *y_lim, *z_lim], dtype=float)
    roff, rb, rc, rx, ry, rz, ok = _regular_kernel(xyz, beta, c0p, c0m, singular, float(l1), float(l2), lim,
                                                   float(b_lim[0]), float(b_lim[1]), float(c_lim[0]),
                                                   float(c_lim[1]))
    args = (xyz, axis, group, l1, l2, x_lim, y_lim, z_lim, b_lim, c_lim, singular_tol)
    if not ok:
        return _inverse_numpy(*args)      # a point no pose reaches: the numpy path words the error
    if not singular.any():
        return Candidates(roff, rb, rc, rx, ry, rz, singular)
    if not _in(0.0, b_lim[0], b_lim[1], ANGLE_TOL):
        return _inverse_numpy(*args)

    # Singular points: B = 0, C from the nearest regular neighbours of the same run (as in
    # _inverse_numpy, with the neighbours' kept C values taken from the compact arrays).
    sp, prev_s, has_prev, next_s, has_next = _singular_neighbours(singular, group)
    pool = _finish_pool(_neighbour_pool(roff, rc, prev_s, has_prev, next_s, has_next),
                        ~has_prev & ~has_next, c_lim)
    sx, sy, sz = np.broadcast_arrays(*pivot(xyz[sp][:, None, :], 0.0, np.nan_to_num(pool), l1, l2))
    sok = ~np.isnan(pool) & _travel_ok(sx, sy, sz, (x_lim, y_lim, z_lim))
    if not sok.any(axis=1).all():
        return _inverse_numpy(*args)
    return Candidates(*_merge_singular(roff, rb, rc, rx, ry, rz, sp, np.ascontiguousarray(pool),
                                       np.ascontiguousarray(sx), np.ascontiguousarray(sy),
                                       np.ascontiguousarray(sz), np.ascontiguousarray(sok)), singular)


@njit(cache=True, inline="always")
def _branch(beta, c0p, c0m, p, s, b_lo, b_hi, c_lo, c_hi):
    """Branch s (0: +beta, 1: -beta) of regular point p (eq 9-10): ``(ok, B, C0, m_lo, m_hi)``,
    ok if B is inside its limits; C = C0 + 2 pi m for m_lo <= m <= m_hi may be inside C's."""
    bb = beta[p] if s == 0 else -beta[p]
    if not (bb >= b_lo - ANGLE_TOL and bb <= b_hi + ANGLE_TOL):
        return False, bb, 0.0, 0, -1
    c0 = c0p[p] if s == 0 else c0m[p]
    m_lo = math.ceil((c_lo - ANGLE_TOL - c0) / TWO_PI)
    m_hi = math.floor((c_hi + ANGLE_TOL - c0) / TWO_PI)
    return True, bb, c0, m_lo, m_hi


@njit(cache=True, inline="always")
def _regular_point(xyz, beta, c0p, c0m, p, l1, l2, lim, b_lo, b_hi, c_lo, c_hi, ob, oc, ox, oy, oz, q):
    """Write the candidates of regular point p from ``q`` on (canonical order, the travel
    filter applied); returns the next free place."""
    x = xyz[p, 0]
    y = xyz[p, 1]
    z = xyz[p, 2]
    for s in range(2):
        in_b, bb, c0, m_lo, m_hi = _branch(beta, c0p, c0m, p, s, b_lo, b_hi, c_lo, c_hi)
        if not in_b:
            continue
        sb = math.sin(bb)
        cb = math.cos(bb)
        m = m_lo
        while m <= m_hi:
            c = c0 + TWO_PI * m
            m += 1.0
            if not (c >= c_lo - ANGLE_TOL and c <= c_hi + ANGLE_TOL):
                continue
            sc = math.sin(c)
            cc = math.cos(c)
            X, Y, Z = pivot_of(x, y, z, sb, cb, sc, cc, l1, l2)
            if not (X >= lim[0] - TRAVEL_TOL and X <= lim[1] + TRAVEL_TOL and Y >= lim[2] - TRAVEL_TOL
                    and Y <= lim[3] + TRAVEL_TOL and Z >= lim[4] - TRAVEL_TOL and Z <= lim[5] + TRAVEL_TOL):
                continue
            ob[q] = bb
            oc[q] = c
            ox[q] = X
            oy[q] = Y
            oz[q] = Z
            q += 1
    return q


@njit(cache=True, inline="always")
def _move(b, c, x, y, z, a, tb, tc, tx, ty, tz, o, k):
    """Candidates ``a .. a + k - 1`` of (b, c, x, y, z) to ``o .. o + k - 1`` of (tb, ...)."""
    for u in range(k):
        tb[o + u] = b[a + u]
        tc[o + u] = c[a + u]
        tx[o + u] = x[a + u]
        ty[o + u] = y[a + u]
        tz[o + u] = z[a + u]


@njit(cache=True, inline="always")
def _room_range(lo, hi, beta, c0p, c0m, singular, b_lo, b_hi, c_lo, c_hi, room):
    """The first pass of :func:`_regular_kernel` over points ``lo:hi``: each regular point's
    candidates before the travel filter into ``room[p + 1]``. (One chunk's work, inlined into the
    parallel kernel: called, it and :func:`_regular_range` made the 1e6-point candidates 12-14 %
    slower, benchmarks/README.md.)"""
    for p in range(lo, hi):
        if singular[p]:
            continue
        k = 0
        for s in range(2):
            in_b, bb, c0, m_lo, m_hi = _branch(beta, c0p, c0m, p, s, b_lo, b_hi, c_lo, c_hi)
            if in_b and m_hi >= m_lo:
                k += int(m_hi - m_lo) + 1
        room[p + 1] = k


@njit(cache=True, inline="always")
def _regular_range(lo, hi, xyz, beta, c0p, c0m, singular, l1, l2, lim, b_lo, b_hi, c_lo, c_hi, ob, oc, ox, oy, oz, room,
                   counts):
    """The second pass of :func:`_regular_kernel` over points ``lo:hi``: their candidates at their
    places, their counts into ``counts[p + 1]``; returns whether a regular point has none."""
    bad = False
    for p in range(lo, hi):
        if singular[p]:
            continue
        q = _regular_point(xyz, beta, c0p, c0m, p, l1, l2, lim, b_lo, b_hi, c_lo, c_hi,
                           ob, oc, ox, oy, oz, room[p])
        counts[p + 1] = q - room[p]
        if q == room[p]:
            bad = True
    return bad


@njit(cache=True, parallel=True)
def _regular_kernel(xyz, beta, c0p, c0m, singular, l1, l2, lim, b_lo, b_hi, c_lo, c_hi):
    """Candidates of the regular points, compact and in canonical order (singular ones get none).

    The same operations, in the same order, as :func:`_inverse_numpy` (so the same numbers), on
    all cores: each chunk of points (core/parallel.py) writes at the places its points' C
    branches would take before the travel filter; only where that filter dropped candidates are
    the chunks moved together. Returns ``(offsets, b, c, x, y, z, ok)``; ``ok`` is False if a
    regular point has none.
    """
    n = xyz.shape[0]
    room = np.zeros(n + 1, np.int64)          # before the travel filter: an upper bound
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        _room_range(lo, hi, beta, c0p, c0m, singular, b_lo, b_hi, c_lo, c_hi, room)
    for p in range(n):
        room[p + 1] += room[p]
    cap = room[n]
    ob = np.empty(cap)
    oc = np.empty(cap)
    ox = np.empty(cap)
    oy = np.empty(cap)
    oz = np.empty(cap)
    counts = np.zeros(n + 1, np.int64)
    bad = np.zeros(CHUNKS, np.bool_)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        bad[ch] = _regular_range(lo, hi, xyz, beta, c0p, c0m, singular, l1, l2, lim, b_lo, b_hi, c_lo, c_hi, ob, oc, ox,
                                 oy, oz, room, counts)
    offsets = counts
    for p in range(n):
        offsets[p + 1] += offsets[p]
    ok = not bad.any()
    q = offsets[n]
    if q == cap:                              # nothing dropped: every point is at its place
        return offsets, ob, oc, ox, oy, oz, ok
    tb = np.empty(q)
    tc = np.empty(q)
    tx = np.empty(q)
    ty = np.empty(q)
    tz = np.empty(q)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        for p in range(lo, hi):
            _move(ob, oc, ox, oy, oz, room[p], tb, tc, tx, ty, tz, offsets[p], offsets[p + 1] - offsets[p])
    return offsets, tb, tc, tx, ty, tz, ok


@njit(cache=True)
def _neighbour_pool(roff, rc, prev_s, has_prev, next_s, has_next):
    """Per singular point: the kept C values of its regular neighbours, NaN-padded."""
    m = prev_s.shape[0]
    width = 1
    for p in range(roff.shape[0] - 1):
        width = max(width, roff[p + 1] - roff[p])
    pool = np.full((m, 2 * width), np.nan)
    for t in range(m):
        if has_prev[t]:
            r = prev_s[t]
            for u in range(roff[r], roff[r + 1]):
                pool[t, u - roff[r]] = rc[u]
        if has_next[t]:
            r = next_s[t]
            for u in range(roff[r], roff[r + 1]):
                pool[t, width + u - roff[r]] = rc[u]
    return pool


@njit(cache=True)
def _merge_singular(roff, rb, rc, rx, ry, rz, sp, pool, sx, sy, sz, sok):
    """The regular candidates with the singular points' (B = 0) put in their places."""
    n = roff.shape[0] - 1
    counts = np.empty(n, np.int64)
    for p in range(n):
        counts[p] = roff[p + 1] - roff[p]
    for t in range(sp.shape[0]):
        k = 0
        for u in range(pool.shape[1]):
            if sok[t, u]:
                k += 1
        counts[sp[t]] = k
    offsets = np.zeros(n + 1, np.int64)
    for p in range(n):
        offsets[p + 1] = offsets[p] + counts[p]
    total = offsets[n]
    ob = np.empty(total)
    oc = np.empty(total)
    ox = np.empty(total)
    oy = np.empty(total)
    oz = np.empty(total)
    for p in range(n):
        _move(rb, rc, rx, ry, rz, roff[p], ob, oc, ox, oy, oz, offsets[p], roff[p + 1] - roff[p])
    for t in range(sp.shape[0]):
        o = offsets[sp[t]]
        for u in range(pool.shape[1]):
            if sok[t, u]:
                ob[o] = 0.0
                oc[o] = pool[t, u]
                ox[o] = sx[t, u]
                oy[o] = sy[t, u]
                oz[o] = sz[t, u]
                o += 1
    return offsets, ob, oc, ox, oy, oz


def _inverse_numpy(xyz, axis, group, l1: float, l2: float, x_lim, y_lim, z_lim, b_lim, c_lim,
            singular_tol: float) -> Candidates:
    """:func:`inverse` in whole-array numpy: the reference of the compiled path, and the one
    that words the errors (the compiled path hands every failing input to it)."""
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    axis = np.asarray(axis, dtype=float).reshape(-1, 3)
    group = np.asarray(group).reshape(-1)
    n = len(xyz)
    lim = (x_lim, y_lim, z_lim)
    i, j, k = axis[:, 0], axis[:, 1], axis[:, 2]
    beta = np.arctan2(np.hypot(i, j), k)
    singular = beta <= singular_tol

    # Regular points: B = +beta then -beta, each with its C branches (canonical order).
    c0 = np.stack([np.arctan2(j, i), np.arctan2(-j, -i)], axis=1)        # (n, 2)
    bb = np.stack([beta, -beta], axis=1)
    b_ok = _in(bb, b_lim[0], b_lim[1], ANGLE_TOL)                         # (n, 2)
    cs = _c_branches(c0, c_lim[0], c_lim[1])                              # (n, 2, M)
    M = cs.shape[2]
    bs = np.broadcast_to(bb[:, :, None], cs.shape)
    angle_ok = b_ok[:, :, None] & ~np.isnan(cs) & ~singular[:, None, None]
    csafe = np.where(angle_ok, cs, 0.0)
    X, Y, Z = pivot(xyz[:, None, None, :], bs, csafe, l1, l2)
    keep = angle_ok & _travel_ok(X, Y, Z, lim)
    keep2 = keep.reshape(n, 2 * M)
    counts = keep2.sum(axis=1)

    first_bad = n
    reason = ""
    bad = np.flatnonzero((counts == 0) & ~singular)
    if bad.size:
        p = int(bad[0])
        first_bad = p
        if not b_ok[p].any():
            reason = (f"B limits [{np.degrees(b_lim[0]):g}, {np.degrees(b_lim[1]):g}] deg are in the way "
                      f"(the tool axis needs B = +/-{np.degrees(beta[p]):.4f} deg)")
        elif not angle_ok[p].any():
            reason = (f"C limits [{np.degrees(c_lim[0]):g}, {np.degrees(c_lim[1]):g}] deg are in the way "
                      f"(the tool axis needs C = {np.degrees(c0[p, 0]):.4f} or {np.degrees(c0[p, 1]):.4f} "
                      f"deg + k*360)")
        else:
            sel = angle_ok[p]
            reason = _travel_reason(X[p][sel], Y[p][sel], Z[p][sel], lim)

    # Regular candidates, flattened (row-major keeps canonical order).
    reg_b = bs.reshape(n, 2 * M)
    reg_c = csafe.reshape(n, 2 * M)
    reg_x, reg_y, reg_z = (a.reshape(n, 2 * M) for a in (X, Y, Z))

    # Singular points: B = 0, C from the nearest regular neighbours of the same run.
    sing_c = None
    if singular.any():
        sp = np.flatnonzero(singular)
        if not _in(0.0, b_lim[0], b_lim[1], ANGLE_TOL):
            p = int(sp[0])
            if p < first_bad:
                first_bad = p
                reason = (f"B limits [{np.degrees(b_lim[0]):g}, {np.degrees(b_lim[1]):g}] deg are in the way "
                          "(a vertical tool axis needs B = 0)")
        _, prev_s, has_prev, next_s, has_next = _singular_neighbours(singular, group)
        pool = np.full((len(sp), 4 * M), np.nan)
        kp = np.where(keep2[np.maximum(prev_s, 0)], reg_c[np.maximum(prev_s, 0)], np.nan)
        kn = np.where(keep2[np.minimum(next_s, n - 1)], reg_c[np.minimum(next_s, n - 1)], np.nan)
        pool[:, :2 * M] = np.where(has_prev[:, None], kp, np.nan)
        pool[:, 2 * M:] = np.where(has_next[:, None], kn, np.nan)
        pool = _finish_pool(pool, ~has_prev & ~has_next, c_lim)
        sx, sy, sz = np.broadcast_arrays(*pivot(xyz[sp][:, None, :], 0.0, np.nan_to_num(pool), l1, l2))
        sok = ~np.isnan(pool) & _travel_ok(sx, sy, sz, lim)
        scount = sok.sum(axis=1)
        # An empty pool means the neighbours are unreachable: their own error is the one to report.
        sbad = np.flatnonzero((scount == 0) & ~np.isnan(pool).all(axis=1))
        if sbad.size and sp[sbad[0]] < first_bad:
            q = int(sbad[0])
            first_bad = int(sp[q])
            valid = ~np.isnan(pool[q])
            reason = _travel_reason(sx[q][valid], sy[q][valid], sz[q][valid], lim)
        counts[sp] = scount
        sing_c = (sp, pool, sx, sy, sz, sok)

    if first_bad < n:
        raise PointError(first_bad, f"no pose reaches this point: {reason}")

    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    total = int(offsets[-1])
    out = {name: np.empty(total) for name in "bcxyz"}
    rk = keep2.copy()
    if sing_c is not None:
        rk[sing_c[0]] = False
    # Scatter regular candidates, then singular ones, by their flat positions.
    reg_rank = np.cumsum(rk, axis=1) - 1
    pos = offsets[:-1, None] + reg_rank
    for name, arr in zip("bcxyz", (reg_b, reg_c, reg_x, reg_y, reg_z)):
        out[name][pos[rk]] = arr[rk]
    if sing_c is not None:
        sp, pool, sx, sy, sz, sok = sing_c
        rank = np.cumsum(sok, axis=1) - 1
        spos = offsets[sp][:, None] + rank
        out["b"][spos[sok]] = 0.0
        for name, arr in zip("cxyz", (pool, sx, sy, sz)):
            out[name][spos[sok]] = arr[sok]
    return Candidates(offsets, out["b"], out["c"], out["x"], out["y"], out["z"], singular)
