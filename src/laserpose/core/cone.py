"""The beam's tolerance cone near the pole (SPEC 12).

With ``[cut] cone_deg`` = delta > 0, a CL point of a contour whose nominal tool axis lies within
delta + 1 deg of the pole may take any tool axis within delta of it (its tip stays on the CL
point). Its candidate axes, in this order (the SPEC 4 tie rule prefers the earlier):

1. the nominal axis (its candidates as SPEC 2 gives them);
2. on each great circle through the pole (C constant) at the azimuths of the neighbouring points'
   candidates and every 15 deg, the axis nearest the nominal, where it lies within delta;
3. the pole itself where it lies within delta: B = 0 and, as SPEC 2's singular rule, the C values
   of the neighbouring points' (nominal) candidates;
4. rings of 8 axes at delta / 2 and delta about the nominal.

Each axis gets its poses by SPEC 2 (both B signs, every C winding, every limit). The candidates of
a node are then no longer one axis's: each carries its own (``ConeData.cax``), and the reference
axis of a segment is the slerp of the two chosen axes (SPEC 9 and 12). A pair is admissible when
SPEC 9 admits it along that slerp and the slerp stays within delta of the nominal one.

Angles in rad, lengths in mm, axes unit 3-vectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from laserpose.core.admissible import (_closed_ok, _fill_range, _group_end_axis, _segment_terms, _stepped_grown,
                                       pair_layout)
from laserpose.core.jit import njit
from laserpose.core.kinematics import (
    ANGLE_TOL, TRAVEL_TOL, Candidates, _c_branches, _regular_kernel, axis_of, pivot, pivot_of, plain, trig,
)
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.tracking import CLOSED_FORM, END_SINGULAR, TWO_PI, arc_angle, closed_arc, closed_end, slerp

#: Largest cone (SPEC 12), degrees.
MAX_CONE_DEG = 5.0
#: A point's nominal axis within delta + this of the pole opens its cone (SPEC 12), degrees.
NEAR_POLE_DEG = 1.0
#: Azimuth step of the meridian candidates, degrees (great circles at 0, 15, ..., 165 deg).
MERIDIAN_STEP_DEG = 15.0
#: Axes per ring, and the rings' radii as fractions of delta.
RING_AXES = 8
RING_RADII = (0.5, 1.0)
#: Samples of u per segment where the chosen slerp is held within delta of the nominal one.
SLERP_SAMPLES = 32
#: Two candidate axes of one point closer than this (rad) are one.
SAME_AXIS = 1e-12


def _bisection_order(samples: int) -> np.ndarray:
    """k = 0 .. samples, the middle first, then the quarters, eighths, ...; the ends (within the
    cone by construction) last."""
    return np.array(sorted(range(samples + 1), key=lambda k: (k in (0, samples), -(k & -k), k)), np.int64)


#: The order the cone test takes its samples in (:func:`_within_cone`): a pair that leaves the
#: cone leaves it mostly near the middle, and the test's answer does not depend on the order.
SAMPLE_ORDER = _bisection_order(SLERP_SAMPLES)

AID_NOMINAL = 0


@dataclass
class ConeData:
    """The cone of a plan (SPEC 12).

    Attributes
    ----------
    delta : float
        Cone half-angle, rad.
    node : ndarray of bool, shape (n_nodes,)
        Nodes whose cone is open (they may tilt).
    cax : ndarray, shape (n_cands, 3)
        Tool axis of every candidate (the nominal axis, exactly, for the nominal candidates).
    aid : ndarray of int64, shape (n_cands,)
        Axis of every candidate within its node: 0 nominal, increasing in the order above;
        candidates of one axis are consecutive.
    """

    delta: float
    node: np.ndarray
    cax: np.ndarray
    aid: np.ndarray


def _mod_pi(c):
    """An azimuth modulo half a turn, in [0, pi): the great circle through the pole it lies on."""
    return np.mod(c, np.pi)


def _neighbour_c(cands: Candidates, kind, nodes, width: int = 4):
    """C values (rad) of the candidates of the nodes before and after each of ``nodes`` in the same
    contour (joined to it by a cutting segment), NaN-padded: shape (len(nodes), 2 * width)."""
    n = len(kind)
    out = np.full((len(nodes), 2 * width), np.nan)
    off = cands.offsets
    prev_ok = (nodes >= 1) & (kind[nodes] == 0)
    next_ok = (nodes + 1 < n) & (kind[np.minimum(nodes + 1, n - 1)] == 0)
    for side, nb, link in ((0, np.maximum(nodes - 1, 0), prev_ok), (1, np.minimum(nodes + 1, n - 1), next_ok)):
        for k in range(width):
            have = link & (off[nb] + k < off[nb + 1])
            out[have, side * width + k] = cands.c[off[nb[have]] + k]
    return out


def cone_nodes(plan_axis, contour, delta: float) -> np.ndarray:
    """Nodes whose cone opens: contour points (not via points) within delta + 1 deg of the pole."""
    if delta <= 0.0:
        return np.zeros(len(plan_axis), dtype=bool)
    beta = np.arctan2(np.hypot(plan_axis[:, 0], plan_axis[:, 1]), plan_axis[:, 2])
    return (beta <= delta + math.radians(NEAR_POLE_DEG)) & (contour >= 0)


def _slot_axes(a, nbc, delta: float, singular_tol: float):
    """The tilted candidate axes of cone nodes with nominal axes ``a`` (m, 3): meridian and ring
    axes, shape (m, S, 3), with (m, S) ``beta``, ``c0p``, ``c0m`` (SPEC 2's polar angle and the two
    branches' C0) and ``ok`` (inside the cone, regular, not a repeat of an earlier axis)."""
    m = a.shape[0]
    grid = np.radians(np.arange(0.0, 180.0, MERIDIAN_STEP_DEG))
    phis = np.concatenate([np.broadcast_to(grid, (m, grid.size)), _mod_pi(nbc)], axis=1)   # (m, G)
    # a neighbour's azimuth already on the grid (or another neighbour's) is no new circle
    dup_phi = np.zeros(phis.shape, dtype=bool)
    for q in range(grid.size, phis.shape[1]):
        d = np.abs(phis[:, :q] - phis[:, q:q + 1])
        d = np.minimum(d, np.pi - d)
        dup_phi[:, q] = np.isnan(phis[:, q]) | np.any(d <= ANGLE_TOL, axis=1)
    phis = np.where(dup_phi, 0.0, phis)
    cp, sp = np.cos(phis), np.sin(phis)
    # the nearest axis on the circle: its signed polar angle b along (cos phi, sin phi, 0)
    b = np.arctan2(a[:, 0:1] * cp + a[:, 1:2] * sp, a[:, 2:3])
    mer = np.stack(plain(axis_of)(np.sin(b), np.cos(b), sp, cp), axis=-1)    # (eq 6 at C = phi)
    mer_beta = np.abs(b)
    c_pos = np.where(b >= 0.0, phis, phis - np.pi)          # C0 of the B > 0 branch, in (-pi, pi]
    c_pos = np.where(c_pos <= -np.pi, c_pos + 2 * np.pi, c_pos)
    c_neg = np.where(c_pos > 0.0, c_pos - np.pi, c_pos + np.pi)
    mer_ok = ~dup_phi

    # rings about the nominal: a tangent frame (towards larger polar angle, and along the azimuth)
    r = np.hypot(a[:, 0], a[:, 1])
    far = r > 1e-12
    psi = np.arctan2(a[:, 1], a[:, 0])
    beta0 = np.arctan2(r, a[:, 2])
    e1 = np.where(far[:, None], np.stack([np.cos(beta0) * np.cos(psi), np.cos(beta0) * np.sin(psi), -np.sin(beta0)], 1),
                  np.array([1.0, 0.0, 0.0]))
    e2 = np.where(far[:, None], np.stack([-np.sin(psi), np.cos(psi), np.zeros(m)], 1), np.array([0.0, 1.0, 0.0]))
    ang = np.radians(np.arange(RING_AXES) * (360.0 / RING_AXES))
    rings = []
    for f in RING_RADII:
        rho = f * delta
        d = np.cos(ang)[None, :, None] * e1[:, None, :] + np.sin(ang)[None, :, None] * e2[:, None, :]
        rings.append(math.cos(rho) * a[:, None, :] + math.sin(rho) * d)
    ring = np.concatenate(rings, axis=1)
    ring /= np.linalg.norm(ring, axis=2, keepdims=True)
    ring_beta = np.arctan2(np.hypot(ring[..., 0], ring[..., 1]), ring[..., 2])

    axes = np.concatenate([mer, ring], axis=1)
    beta = np.concatenate([mer_beta, ring_beta], axis=1)
    c0p = np.concatenate([c_pos, np.arctan2(ring[..., 1], ring[..., 0])], axis=1)
    c0m = np.concatenate([c_neg, np.arctan2(-ring[..., 1], -ring[..., 0])], axis=1)
    ok = np.concatenate([mer_ok, np.ones(ring_beta.shape, dtype=bool)], axis=1)
    # inside the cone (rings by construction, meridians where the circle passes within delta)
    dist = np.arccos(np.clip(np.einsum("msk,mk->ms", axes, a), -1.0, 1.0))
    cross = np.linalg.norm(np.cross(axes, a[:, None, :]), axis=2)
    dist = np.where(dist < 1e-4, np.arcsin(np.minimum(cross, 1.0)), dist)
    ok &= dist <= delta * (1.0 + 1e-12) + 1e-15
    # a circle whose nearest axis is the pole: the pole takes its C values (and so a pass over
    # the pole keeps C)
    n_mer = mer.shape[1]
    at_pole = ok[:, :n_mer] & (beta[:, :n_mer] <= singular_tol)
    pole_phi = np.where(at_pole, phis, np.nan)
    ok &= beta > singular_tol                                 # the pole is a candidate of its own
    # not the nominal axis, nor an earlier slot's
    ok &= dist > SAME_AXIS
    S = axes.shape[1]
    for q in range(1, S):
        d = np.linalg.norm(axes[:, :q, :] - axes[:, q:q + 1, :], axis=2)
        ok[:, q] &= ~np.any(ok[:, :q] & (d <= SAME_AXIS), axis=1)
    return axes, beta, c0p, c0m, ok, pole_phi


def cone_candidates(cands: Candidates, kind, xyz, axis, contour, delta: float, l1: float, l2: float,
                    x_lim, y_lim, z_lim, b_lim, c_lim, singular_tol: float):
    """The candidates of SPEC 12: each cone node's nominal candidates, then those of its tilted
    axes, in the order of the module docstring; other nodes keep theirs.

    Returns
    -------
    cands : Candidates
    cone : ConeData or None
        None where no cone opens (``cands`` is then the one given).
    """
    kind = np.asarray(kind)
    node = cone_nodes(axis, contour, delta)
    cn = np.flatnonzero(node)
    if cn.size == 0:
        return cands, None
    a = axis[cn]
    nbc = _neighbour_c(cands, kind, cn)
    axes, beta, c0p, c0m, ok, pole_phi = _slot_axes(a, nbc, delta, singular_tol)
    m, S = ok.shape
    lim = np.array([*x_lim, *y_lim, *z_lim], dtype=float)
    pxyz = np.ascontiguousarray(np.repeat(xyz[cn], S, axis=0))
    poff, pb, pc, px, py, pz, _ = _regular_kernel(pxyz, beta.ravel(), c0p.ravel(), c0m.ravel(), ~ok.ravel(),
                                                  float(l1), float(l2), lim, float(b_lim[0]), float(b_lim[1]),
                                                  float(c_lim[0]), float(c_lim[1]))
    slot_counts = np.diff(poff).reshape(m, S)

    # the pole: B = 0 with the neighbours' C values (SPEC 2's singular rule), where within delta
    beta_n = np.arctan2(np.hypot(a[:, 0], a[:, 1]), a[:, 2])
    pole = (beta_n <= delta) & ~cands.singular[cn] & (b_lim[0] - ANGLE_TOL <= 0.0 <= b_lim[1] + ANGLE_TOL)
    phi = np.concatenate([pole_phi, pole_phi - np.pi], axis=1)
    phi_c = _c_branches(np.where(np.isnan(phi), 0.0, phi), c_lim[0], c_lim[1])
    phi_c[np.isnan(phi)] = np.nan
    pool = np.where(pole[:, None], np.concatenate([nbc, phi_c.reshape(len(cn), -1)], axis=1), np.nan)
    alone = pole & np.isnan(pool).all(axis=1)
    pool[alone, 0] = min(max(0.0, c_lim[0]), c_lim[1])
    pool.sort(axis=1)
    dup = np.zeros_like(pool, dtype=bool)
    dup[:, 1:] = np.abs(np.diff(pool, axis=1)) <= ANGLE_TOL
    pool[dup] = np.nan
    pool.sort(axis=1)
    pc_ok = ~np.isnan(pool)
    with np.errstate(invalid="ignore"):
        pc_ok &= (pool >= c_lim[0] - ANGLE_TOL) & (pool <= c_lim[1] + ANGLE_TOL)
    cpool = np.nan_to_num(pool)
    qx, qy, qz = pivot(xyz[cn][:, None, :], 0.0, cpool, l1, l2)      # B = 0 (eq 7)
    qz = np.broadcast_to(qz, cpool.shape)
    pc_ok &= _inside(qx, x_lim) & _inside(qy, y_lim) & _inside(qz, z_lim)
    pole_counts = pc_ok.sum(axis=1)

    return _assemble(cands, axis, cn, slot_counts, poff, pb, pc, px, py, pz, axes.reshape(m * S, 3),
                     pole_counts, pc_ok, cpool, qx, qy, qz, S, delta, node)


def _inside(v, lim):
    return (v >= lim[0] - TRAVEL_TOL) & (v <= lim[1] + TRAVEL_TOL)


def _assemble(cands, axis, cn, slot_counts, poff, pb, pc, px, py, pz, slot_axes, pole_counts, pc_ok, cpool,
              qx, qy, qz, S, delta, node):
    """Every node's candidates in one array, in the order nominal, meridians, pole, rings."""
    n = len(cands.offsets) - 1
    counts0 = np.diff(cands.offsets)
    n_mer = S - RING_AXES * len(RING_RADII)
    mer_counts = slot_counts[:, :n_mer].sum(axis=1)
    ring_counts = slot_counts[:, n_mer:].sum(axis=1)
    counts = counts0.copy()
    counts[cn] += mer_counts + pole_counts + ring_counts
    offsets = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    tot = int(offsets[-1])
    ob, oc, ox, oy, oz = (np.empty(tot) for _ in range(5))
    cax = np.empty((tot, 3))
    aid = np.empty(tot, np.int64)

    # nominal candidates first
    node_of = np.repeat(np.arange(n), counts0)
    rank0 = np.arange(len(cands.b)) - cands.offsets[node_of]
    pos = offsets[node_of] + rank0
    for dst, src in ((ob, cands.b), (oc, cands.c), (ox, cands.x), (oy, cands.y), (oz, cands.z)):
        dst[pos] = src
    cax[pos] = axis[node_of]
    aid[pos] = AID_NOMINAL

    # the tilted axes' candidates: pseudo-point r = t * S + s is slot s of cone node cn[t]
    m = len(cn)
    pcount = np.diff(poff)
    pnode = np.repeat(np.arange(m * S), pcount)                      # pseudo-point of each candidate
    t_of, s_of = pnode // S, pnode % S
    rank = np.arange(len(pb)) - poff[pnode]
    # place within the node: after the nominal ones, meridian slots, the pole, then rings
    before = np.zeros((m, S), np.int64)
    cum = np.cumsum(slot_counts, axis=1) - slot_counts               # earlier slots of the node
    before[:] = cum
    before[:, n_mer:] += pole_counts[:, None]
    pos = offsets[cn[t_of]] + counts0[cn[t_of]] + before[t_of, s_of] + rank
    for dst, src in ((ob, pb), (oc, pc), (ox, px), (oy, py), (oz, pz)):
        dst[pos] = src
    cax[pos] = np.column_stack(plain(axis_of)(np.sin(pb), np.cos(pb), np.sin(pc), np.cos(pc)))   # the pose's own axis
    aid[pos] = 1 + s_of + (s_of >= n_mer)

    # the pole's
    tt, uu = np.nonzero(pc_ok)
    prank = np.cumsum(pc_ok, axis=1)[tt, uu] - 1
    pos = offsets[cn[tt]] + counts0[cn[tt]] + mer_counts[tt] + prank
    ob[pos] = 0.0
    oc[pos] = cpool[tt, uu]
    ox[pos] = qx[tt, uu]
    oy[pos] = qy[tt, uu]
    oz[pos] = qz[tt, uu]
    cax[pos] = (0.0, 0.0, 1.0)
    aid[pos] = 1 + n_mer
    out = Candidates(offsets, ob, oc, ox, oy, oz, cands.singular)
    return out, ConeData(delta, node, cax, aid)


@njit(cache=True, inline="always")
def slerp_gap(a0, a1, n0, n1, samples, bound):
    """The largest angle (rad) between slerp(a0, a1, u) and slerp(n0, n1, u) at u = k / samples,
    k = 0 .. samples; it stops at the first above ``bound`` (inf: none) and returns that one."""
    ta = arc_angle(a0, a1)
    tn = arc_angle(n0, n1)
    worst = 0.0
    for k in range(samples + 1):
        u = k / samples
        ax, ay, az = slerp(a0, a1, ta, u)
        nx, ny, nz = slerp(n0, n1, tn, u)
        cx = ay * nz - az * ny
        cy = az * nx - ax * nz
        cz = ax * ny - ay * nx
        g = math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ax * nx + ay * ny + az * nz)
        if g > worst:
            worst = g
            if g > bound:
                return g
    return worst


@njit(cache=True, inline="always")
def _nominal_samples(n0, n1, out):
    """The nominal slerp n0 -> n1 at u = k / SLERP_SAMPLES, k in :data:`SAMPLE_ORDER`'s order, into
    ``out`` (SLERP_SAMPLES + 1, 3): what :func:`slerp_gap` computes of it, once a segment. Returns
    the arc's angle."""
    tn = arc_angle(n0, n1)
    for j in range(SAMPLE_ORDER.shape[0]):
        out[j, 0], out[j, 1], out[j, 2] = slerp(n0, n1, tn, SAMPLE_ORDER[j] / SLERP_SAMPLES)
    return tn


#: Arcs up to this angle (rad) take the bound of :func:`_within_cone` (its constants hold there).
BOUND_ARC = 0.1


@njit(cache=True, inline="always")
def _within_cone(a0, a1, n0, n1, tn, ns, delta, chord_lim):
    """The slerp of the chosen axes a0 -> a1 stays within delta (rad) of the nominal slerp n0 -> n1
    (angle ``tn``, samples ``ns`` of :func:`_nominal_samples`) at u = k / SLERP_SAMPLES (SPEC 12).

    The answer of ``slerp_gap(a0, a1, n0, n1, SLERP_SAMPLES, bound) <= bound``, bound = delta +
    1e-12, for every input: a sample is computed as there (the same vectors, their angle atan2(s, d)
    against the bound) unless a bound proves it within delta (1 - 1e-9), far inside the bound:

    - the chord |A(u) - N(u)| <= w0a |a0 - n0| + w1a |a1 - n1| + |w0a - w0n| + |w1a - w1n| (the
      slerp weights w0 = sin((1 - u) theta) / sin theta, w1 = sin(u theta) / sin theta of the two
      arcs); w0a <= (1 - u) theta / sin theta <= (1 - u)(1 + theta^2 / 5), w1a likewise with u; and
      d w1 / d theta = u (1 - u^2) theta / 3 (1 + O(theta^2)) <= 1.1 u (1 - u^2) theta / 3 (w0 with
      1 - u), so the last two terms are <= 1.1 max(theta) |theta_a - theta_n| u (1 - u), for arcs
      up to :data:`BOUND_ARC` rad; the angle is 2 asin(chord / 2), ``chord_lim`` the chord of
      delta (1 - 1e-9). A quadratic in u: its largest value on [0, 1] clears every sample at once,
      else each sample's value clears it or the sample is computed;
    - where d > 0, q = s / d decides without the atan2 when clear of the bound by 1e-9 relative
      (atan q <= q, and atan q >= q - q^3 / 3).
    The margins (1e-9, 1e-12 relative) are far beyond the rounding of these sums and of the samples.
    """
    ta = arc_angle(a0, a1)
    lin0 = 0.0
    lin1 = 0.0
    curv = 0.0
    bounded = ta <= BOUND_ARC and tn <= BOUND_ARC
    if bounded:
        d0x = a0[0] - n0[0]
        d0y = a0[1] - n0[1]
        d0z = a0[2] - n0[2]
        d1x = a1[0] - n1[0]
        d1y = a1[1] - n1[1]
        d1z = a1[2] - n1[2]
        kap = 1.0 + ta * ta / 5.0
        lin0 = kap * math.sqrt(d0x * d0x + d0y * d0y + d0z * d0z)
        lin1 = kap * math.sqrt(d1x * d1x + d1y * d1y + d1z * d1z)
        curv = 1.1 * max(ta, tn) * abs(ta - tn)
        # the largest of lin0 + u (lin1 - lin0) + curv u (1 - u) on [0, 1]
        slope = lin1 - lin0 + curv
        if curv > 0.0:
            us = min(max(slope / (2.0 * curv), 0.0), 1.0)
        else:
            us = 1.0 if lin1 > lin0 else 0.0
        if (lin0 + us * slope - curv * us * us) * (1.0 + 1e-12) <= chord_lim:
            return True
    bound = delta + 1e-12
    below = bound * (1.0 - 1e-9)
    above = bound * (1.0 + 1e-9)
    for j in range(SAMPLE_ORDER.shape[0]):
        u = SAMPLE_ORDER[j] / SLERP_SAMPLES
        if bounded and (lin0 + u * (lin1 - lin0) + curv * u * (1.0 - u)) * (1.0 + 1e-12) <= chord_lim:
            continue
        ax, ay, az = slerp(a0, a1, ta, u)
        nx = ns[j, 0]
        ny = ns[j, 1]
        nz = ns[j, 2]
        cx = ay * nz - az * ny
        cy = az * nx - ax * nz
        cz = ax * ny - ay * nx
        sn = math.sqrt(cx * cx + cy * cy + cz * cz)
        d = ax * nx + ay * ny + az * nz
        if d > 0.0:
            q = sn / d
            if q <= below:
                continue
            if q <= 1.0 and q - q * q * q / 3.0 >= above:
                return False
        if math.atan2(sn, d) > bound:
            return False
    return True


@njit(cache=True, parallel=True)
def segment_gaps(used, nominal, seg, samples):
    """:func:`slerp_gap` of the segments into the points ``seg`` (from point p - 1 to p), deg."""
    m = seg.shape[0]
    out = np.empty(m)
    for r in prange(m):
        p = seg[r]
        out[r] = math.degrees(slerp_gap(used[p - 1], used[p], nominal[p - 1], nominal[p], samples, math.inf))
    return out


@njit(cache=True, inline="always")
def _from_pole(a1, C0, p0, p1, l1, l2, lim, blim, singular_tol):
    """SPEC 9's track from the pole pose (B = 0, C0) along slerp(pole, a1), in closed form.

    The arc is a1's meridian: the track is singular (B = 0, C carried) up to where it leaves the
    singular cone, takes there the pose of a1's azimuth nearest (0, C0) (least |dC|; both B signs
    cost the same |dB|), and keeps that branch, C constant, to a1. Every pose has |B| <= beta1 and
    C between C0 and the branch's; the pivots lie in the tip chord's box widened by L2 sin(beta1)
    + |L1| in x, y and [L2 cos(beta1), L2] in z.

    Returns ``(settled, ok, b1, c1, flags, cmin, cmax)`` as :func:`_stepped`'s (C range relative to
    C0); ``settled`` False where the stepped track must decide: a tie between the branches (within
    1e-9 rad), a box not clear inside the travel.
    """
    r1 = math.sqrt(a1[0] * a1[0] + a1[1] * a1[1])
    beta1 = math.atan2(r1, a1[2])
    if beta1 <= singular_tol:           # pole to (near) pole: singular all along, C held
        sb, cb, sc, cc = trig(0.0, C0)
        for e in range(2):
            t = p0 if e == 0 else p1
            v = pivot_of(t[0], t[1], t[2], sb, cb, sc, cc, l1, l2)
            for q in range(3):
                if not (v[q] >= lim[2 * q] - TRAVEL_TOL and v[q] <= lim[2 * q + 1] + TRAVEL_TOL):
                    return False, False, 0.0, 0.0, 0, 0.0, 0.0
        return True, True, 0.0, C0, END_SINGULAR, 0.0, 0.0
    cp = math.atan2(a1[1], a1[0])
    cn = math.atan2(-a1[1], -a1[0])
    cp += TWO_PI * math.floor((C0 - cp) / TWO_PI + 0.5)
    cn += TWO_PI * math.floor((C0 - cn) / TWO_PI + 0.5)
    dp = abs(cp - C0)
    dn = abs(cn - C0)
    if abs(dp - dn) < 1e-9 or abs(dp - math.pi) < 1e-9 or abs(dn - math.pi) < 1e-9:
        return False, False, 0.0, 0.0, 0, 0.0, 0.0
    if dp < dn:
        b1, c1 = beta1, cp
    else:
        b1, c1 = -beta1, cn
    if not (b1 >= blim[0] - ANGLE_TOL and b1 <= blim[1] + ANGLE_TOL):
        return True, False, 0.0, 0.0, 0, 0.0, 0.0
    w = l2 * math.sin(beta1) + abs(l1)
    for q in range(3):
        lo = min(p0[q], p1[q])
        hi = max(p0[q], p1[q])
        if q < 2:
            lo -= w
            hi += w
        else:
            lo += l2 * math.cos(beta1)
            hi += l2
        if not (lo >= lim[2 * q] - TRAVEL_TOL and hi <= lim[2 * q + 1] + TRAVEL_TOL):
            return False, False, 0.0, 0.0, 0, 0.0, 0.0
    return True, True, b1, c1, 0, min(0.0, c1 - C0), max(0.0, c1 - C0)


@njit(cache=True, inline="always")
def _on_meridian(a0, a1, B0, C0, p0, p1, l1, l2, lim, blim, singular_tol):
    """SPEC 9's track from the regular pose (B0, C0) of a0 where a0 and a1 lie on one great circle
    through the pole (within 1e-15: the meridian candidates) and the arc reaches the pole: into it
    (a1 singular) or through it (a1 on the other side). C stays C0 all along: the poses of the arc
    keep the branch (its other branch is half a turn away), the singular stretch carries C0, and
    beyond it the pose nearest (0, C0) is the one of B's other sign at C0.

    Returns ``(settled, ok, b1, flags)``: the end pose (b1, C0) (b1 = 0 and ``END_SINGULAR`` into
    the pole); ``settled`` False where the arc is no such arc or the pivot box (the chord's,
    widened by the poses at B0, 0 and b1 about C0) is not clear inside the travel.
    """
    nz = a0[0] * a1[1] - a0[1] * a1[0]
    if abs(nz) > 1e-15:
        return False, False, 0.0, 0
    r1 = math.sqrt(a1[0] * a1[0] + a1[1] * a1[1])
    beta1 = math.atan2(r1, a1[2])
    if beta1 <= singular_tol:
        b1 = 0.0
        flags = END_SINGULAR
    elif a0[0] * a1[0] + a0[1] * a1[1] < 0.0:
        b1 = -beta1 if B0 > 0.0 else beta1
        flags = 0
    else:
        return False, False, 0.0, 0
    if a0[2] <= 0.0 or a1[2] <= 0.0:
        return False, False, 0.0, 0
    if not (0.0 >= blim[0] - ANGLE_TOL and 0.0 <= blim[1] + ANGLE_TOL
            and b1 >= blim[0] - ANGLE_TOL and b1 <= blim[1] + ANGLE_TOL):
        return True, False, 0.0, 0
    sc = math.sin(C0)
    cc = math.cos(C0)
    xlo = ylo = zlo = math.inf          # the pivot's offsets from the tip (eq 7 at the tip 0)
    xhi = yhi = -math.inf
    for bb in (B0, 0.0, b1):
        ox, oy, oz = pivot_of(0.0, 0.0, 0.0, math.sin(bb), math.cos(bb), sc, cc, l1, l2)
        xlo, xhi = min(xlo, ox), max(xhi, ox)
        ylo, yhi = min(ylo, oy), max(yhi, oy)
        zlo = min(zlo, oz)
    zhi = l2                  # (cos B peaks at B = 0, one of the three)
    for q in range(3):
        lo = min(p0[q], p1[q])
        hi = max(p0[q], p1[q])
        if q == 0:
            olo, ohi = xlo, xhi
        elif q == 1:
            olo, ohi = ylo, yhi
        else:
            olo, ohi = zlo, zhi
        if not (lo + olo >= lim[2 * q] - TRAVEL_TOL and hi + ohi <= lim[2 * q + 1] + TRAVEL_TOL):
            return False, False, 0.0, 0
    return True, True, b1, flags


@njit(cache=True, parallel=True)
def cone_admissible_kernel(offsets, cb, cc, cax, aid, ctip, kind, nax, delta, singular_tol, l1, l2, lim, blim,
                           clim):
    """:func:`laserpose.core.admissible.admissible_kernel` where every candidate has its own tool
    axis ``cax`` (SPEC 12): the pair (b, c) is tracked along slerp(cax[b], cax[c]), and the pairs
    whose slerp leaves the cone about the nominal one (``nax``, per node) are not admissible.

    One track serves a group of start candidates of one axis and B sign and all end candidates of
    one axis (``aid``). ``ctip`` is the CL point of each candidate's node (the stepped track reads
    tips by candidate). Returns ``(adm, aoff)`` as the solver takes them.
    """
    n = offsets.shape[0] - 1
    aoff, tot = pair_layout(offsets, kind)
    adm = np.zeros(tot + 1, np.bool_)
    # (start candidate, end axis class) left to the stepped track: marked, run after (on all cores)
    pend = np.zeros(tot + 1, np.bool_)
    chord_lim = 2.0 * math.sin(0.5 * delta * (1.0 - 1e-9))
    for q in prange(CHUNKS):
        box = np.empty((3, 4))
        ns = np.empty((SLERP_SAMPLES + 1, 3))
        start, stop = chunk(q, 1, n)
        for i in range(start, stop):
            if kind[i] != 0:
                continue
            op = offsets[i - 1]
            oc = offsets[i]
            kp = oc - op
            kc = offsets[i + 1] - oc
            n0 = nax[i - 1]
            n1 = nax[i]
            tn = _nominal_samples(n0, n1, ns)
            lo = 0
            while lo < kc:
                hi = lo + 1
                while hi < kc and aid[oc + hi] == aid[oc + lo]:
                    hi += 1
                a1 = cax[oc + lo]
                a = 0
                seen_aid = -1          # the start axis whose cone test is held in `inside`
                inside = False
                while a < kp:
                    g = _group_end_axis(cb, aid, op, kp, a)
                    a0 = cax[op + a]
                    if aid[op + a] != seen_aid:
                        seen_aid = aid[op + a]
                        inside = (seen_aid == 0 and aid[oc + lo] == 0) or _within_cone(a0, a1, n0, n1, tn, ns, delta,
                                                                                       chord_lim)
                    if not inside:
                        a = g
                        continue
                    B0 = cb[op + a]
                    C0 = cc[op + a]
                    if B0 == 0.0 and a0[0] == 0.0 and a0[1] == 0.0:
                        # from the pole itself: along a1's meridian (:func:`_from_pole`)
                        settled, ok, b1, c1, flags, cmin, cmax = _from_pole(a1, C0, ctip[op + a], ctip[oc + lo], l1,
                                                                            l2, lim, blim, singular_tol)
                        if ok:
                            _fill_range(adm, aoff[i], a, g, offsets, i, lo, hi, cb, cc, flags, b1, c1, c1, cmin, cmax,
                                        C0, clim)
                        elif not settled:
                            pend[aoff[i] + a * kc + lo] = True
                        a = g
                        continue
                    theta = arc_angle(a0, a1)
                    arc_ok, d, beta1 = closed_arc(a0, a1, theta, singular_tol)
                    ok = False
                    b1 = 0.0
                    c1 = 0.0
                    if arc_ok and abs(B0) > singular_tol:
                        side = _segment_terms(a0, a1, ctip[op + a], ctip[oc + lo], theta, l1, l2, box)
                        b1, c1 = closed_end(a1, B0, C0, d, beta1)
                        sgn = 1.0 if B0 > 0.0 else -1.0
                        ok, _ = _closed_ok(a0, a1, theta, box, side, math.nan, sgn, abs(B0), beta1, abs(c1 - C0),
                                           l1, l2, lim, blim)
                    elif abs(B0) > singular_tol:
                        # on one meridian through (or into) the pole: C constant (:func:`_on_meridian`)
                        settled, ok, b1, flags = _on_meridian(a0, a1, B0, C0, ctip[op + a], ctip[oc + lo], l1, l2,
                                                              lim, blim, singular_tol)
                        if settled and flags == END_SINGULAR:
                            for c in range(lo, hi):     # the pi/2 window of a singular end: no tie
                                if abs(abs(cc[oc + c] - C0) - 0.5 * math.pi) < 1e-9:
                                    settled = False
                        if settled:
                            if ok:
                                _fill_range(adm, aoff[i], a, g, offsets, i, lo, hi, cb, cc, flags, b1, C0, C0, 0.0,
                                            0.0, C0, clim)
                            a = g
                            continue
                        ok = False
                    if ok:
                        _fill_range(adm, aoff[i], a, g, offsets, i, lo, hi, cb, cc, CLOSED_FORM, b1, c1, c1,
                                    min(C0, c1) - C0, max(C0, c1) - C0, C0, clim)
                    else:
                        pend[aoff[i] + a * kc + lo] = True
                    a = g
                lo = hi
    marked = np.flatnonzero(pend)
    # (each marked track fills its own start group and end axis of one segment: the chunks write
    # apart, the same bits on any number of threads)
    for q in prange(CHUNKS):
        start, stop = chunk(q, 0, marked.shape[0])
        _stepped_marked(marked, start, stop, adm, aoff, offsets, cb, cc, cax, aid, ctip, singular_tol, l1, l2, lim,
                        blim, clim)
    return adm, aoff


@njit(cache=True)
def _stepped_marked(marked, start, stop, adm, aoff, offsets, cb, cc, cax, aid, ctip, singular_tol, l1, l2, lim, blim,
                    clim):
    """The stepped tracks of :func:`cone_admissible_kernel`'s marked (start candidate, end axis)
    pairs ``marked[start:stop]``, filled into ``adm``."""
    ku = np.empty(256, np.int64)
    kb = np.empty(256)
    kc_ = np.empty(256)
    for k in range(start, stop):
        r = marked[k]
        # the last node whose pairs start at or before r: the cutting node that holds it (a rapid
        # node holds none and shares its offset with the next node)
        i = np.searchsorted(aoff, r, side="right") - 1
        op = offsets[i - 1]
        oc = offsets[i]
        kc = offsets[i + 1] - oc
        a = (r - aoff[i]) // kc
        lo = (r - aoff[i]) % kc
        hi = lo + 1
        while hi < kc and aid[oc + hi] == aid[oc + lo]:
            hi += 1
        B0 = cb[op + a]
        C0 = cc[op + a]
        ok, b1, c1, creg, flags, cmin, cmax, ku, kb, kc_ = _stepped_grown(cax, ctip, op + a, cax, ctip, oc + lo, B0, C0,
                                                                          singular_tol, l1, l2, lim, blim, ku, kb, kc_)
        if ok:
            _fill_range(adm, aoff[i], a, _group_end_axis(cb, aid, op, oc - op, a), offsets, i, lo, hi, cb, cc,
                        flags, b1, c1, creg, cmin, cmax, C0, clim)


def cone_admissible(cands: Candidates, cone: ConeData, kind, xyz, axis, singular_tol, l1, l2, lim, blim, clim):
    """``(adm, aoff)`` of a plan with a cone (:func:`cone_admissible_kernel`)."""
    node_of = np.repeat(np.arange(len(kind)), np.diff(cands.offsets))
    ctip = np.ascontiguousarray(xyz[node_of])
    return cone_admissible_kernel(cands.offsets, cands.b, cands.c, np.ascontiguousarray(cone.cax), cone.aid, ctip,
                                  np.ascontiguousarray(kind, np.int8), np.ascontiguousarray(axis, float),
                                  float(cone.delta), float(singular_tol), float(l1), float(l2), lim, blim, clim)
