"""Admissible pairs and reconfiguration (SPEC 9): the exact lexicographic solver and local's rule.

Where a contour has no admissible, feasible candidate sequence, the head reconfigures at an
interior CL point n: laser off, retract along the tool axis, re-pose about the retracted tip in
three moves from rest to rest (B to 0, C, B; each costed as a rapid segment of SPEC 8 with
dxyz = 0 in eq 12), approach, laser on. The contour is then costed as two paths that meet at n,
the first ending and the second starting at rest.

``global`` minimises (number of reconfigurations, W_total) lexicographically over the whole
program (:func:`lex_kernel`); ``local`` follows SPEC 9's rule (:func:`local_rc_kernel`).
Angles in rad, lengths in mm (m in the energy terms), energies in J, times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.core.energy import Dynamics, Evaluation, evaluate, kappa, mode_code, path_length, segment
from laserpose.core.kinematics import Candidates, pivot_of, plain, trig
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.solver import NO_COUNT, _close, _cut, _end, _rapid, _take
from laserpose.errors import InfeasibleError


@njit(cache=True, inline="always")
def _move(delta, feed, kdl, j, m, ke, mode):
    """One re-pose move of one axis by ``delta`` rad, rest to rest, with no tip motion: a rapid
    segment of SPEC 8 with dxyz = 0 in eq 12 (:func:`segment`, the other axis still), so
    |omega| = F / k_dl. Returns (Wf (eq 18-20), kappa(E) + kappa(-E), time s, feasible); a move
    of zero length is left out (all zero)."""
    if delta == 0.0:
        return 0.0, 0.0, 0.0, True
    L, _, _, e, wf, ok = segment(0.0, delta, 0.0, feed, kdl, j, 0.0, m, 0.0, ke, 0.0)
    return wf, kappa(e, mode) + kappa(-e, mode), L / feed, ok


@njit(cache=True, inline="always")
def _inside(v, lo, hi, tol):
    return v >= lo - tol and v <= hi + tol


@njit(cache=True)
def _sin_range(c0, c1):
    """min, max of sin over the closed interval between c0 and c1 (rad)."""
    lo, hi = min(c0, c1), max(c0, c1)
    smin = min(math.sin(lo), math.sin(hi))
    smax = max(math.sin(lo), math.sin(hi))
    k = math.ceil((lo - 0.5 * math.pi) / (2 * math.pi))
    if 0.5 * math.pi + 2 * math.pi * k <= hi:
        smax = 1.0
    k = math.ceil((lo + 0.5 * math.pi) / (2 * math.pi))
    if -0.5 * math.pi + 2 * math.pi * k <= hi:
        smin = -1.0
    return smin, smax


@njit(cache=True)
def _pivot_ok(tx, ty, tz, B, C, l1, l2, lim):
    sb, cb, sc, cc = trig(B, C)
    X, Y, Z = pivot_of(tx, ty, tz, sb, cb, sc, cc, l1, l2)
    return (_inside(X, lim[0], lim[1], 1e-6) and _inside(Y, lim[2], lim[3], 1e-6)
            and _inside(Z, lim[4], lim[5], 1e-6))


@njit(cache=True)
def _b_move_ok(tx, ty, tz, b0, b1, C, l1, l2, lim):
    """The pivot stays in travel while B runs from b0 to b1 at C about the fixed tip: the pivot is
    linear in (sin B, cos B), so its extremes are at the ends or at B = +-90 deg inside."""
    if not (_pivot_ok(tx, ty, tz, b0, C, l1, l2, lim) and _pivot_ok(tx, ty, tz, b1, C, l1, l2, lim)):
        return False
    lo, hi = min(b0, b1), max(b0, b1)
    for q in (-0.5 * math.pi, 0.5 * math.pi):
        if lo < q < hi and not _pivot_ok(tx, ty, tz, q, C, l1, l2, lim):
            return False
    return True


@njit(cache=True)
def _c_move_ok(tx, ty, tz, c0, c1, l1, l2, lim):
    """The pivot stays in travel while C runs from c0 to c1 at B = 0: it runs on a circle of radius
    L1 about (tx, ty), X = tx + L1 sin C, Y = ty - L1 cos C, Z = tz + L2."""
    smin, smax = _sin_range(c0, c1)
    # -cos C = sin(C - pi/2)
    kmin, kmax = _sin_range(c0 - 0.5 * math.pi, c1 - 0.5 * math.pi)
    xs = (tx + l1 * smin, tx + l1 * smax)
    ys = (ty + l1 * kmin, ty + l1 * kmax)
    for X in xs:
        if not _inside(X, lim[0], lim[1], 1e-6):
            return False
    for Y in ys:
        if not _inside(Y, lim[2], lim[3], 1e-6):
            return False
    return _inside(tz + l2, lim[4], lim[5], 1e-6)


@njit(cache=True)
def repose(x, y, z, i, j, k, B0, C0, B1, C1, r_mm, l1, l2, lim, blim, feed, dyn, mode):
    """The re-pose of SPEC 9 at CL point (x, y, z) with tool axis (i, j, k), from (B0, C0) to
    (B1, C1): retract by ``r_mm``, B to 0, C to C1, B to B1 about the retracted tip, approach.

    Parameters
    ----------
    x, y, z, i, j, k : float
        CL point (mm) and unit tool axis.
    B0, C0, B1, C1 : float
        Poses before and after, rad.
    r_mm : float
        Retract (``[cut] reconfigure_mm``).
    l1, l2 : float
        L1, L2, mm.
    lim : float64[6]
        X, Y, Z travel (min, max pairs; +-inf where free), mm.
    blim : float64[2]
        B limits, rad.
    feed : float
        Rapid feed, m/s.
    dyn : float64[7]
    mode : int

    Returns
    -------
    wf, kin, t : float
        Friction energy (J), kinetic terms (J) of the three moves, time (s, retract and approach
        included).
    ok : bool
        False where it cannot be done: B = 0 outside the B limits, a move over its torque, or the
        pivot out of travel on the way (choices.md).
    """
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    tx = x + r_mm * i
    ty = y + r_mm * j
    tz = z + r_mm * k
    w1, k1, t1, ok1 = _move(-B0, feed, kdl, jb, mb, keb, mode)
    w2, k2, t2, ok2 = _move(C1 - C0, feed, kdl, jc, mc, kec, mode)
    w3, k3, t3, ok3 = _move(B1, feed, kdl, jb, mb, keb, mode)
    ok = (ok1 and ok2 and ok3 and _inside(0.0, blim[0], blim[1], 1e-9)
          and _b_move_ok(tx, ty, tz, B0, 0.0, C0, l1, l2, lim)
          and _c_move_ok(tx, ty, tz, C0, C1, l1, l2, lim)
          and _b_move_ok(tx, ty, tz, 0.0, B1, C1, l1, l2, lim))
    return w1 + w2 + w3, k1 + k2 + k3, 2.0 * r_mm / 1000.0 / feed + t1 + t2 + t3, ok


@njit(cache=True)
def _repose_into(out, base, offsets, cb, cc, xyz, axis, p, r_mm, l1, l2, lim, blim, feed, dyn, mode, scratch):
    """Write node ``p``'s K x K re-pose energies (:func:`repose`'s ``wf + kin``, inf where not
    ok or b' = b) into ``out[base:base + K * K]``.

    The same sums as :func:`repose`, term for term, with each candidate's B move (between it and
    B = 0 at its C, about the retracted tip) worked out once instead of once per pair: the move
    down from a pose and the move up to it cost the same (eq 12-20 take |dB|) and pass the same
    travel check (both ends and B = +-90 deg between). ``scratch`` is float64[3, >= K].
    """
    o = offsets[p]
    kk = offsets[p + 1] - o
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    x, y, z, i, j, k = xyz[p, 0], xyz[p, 1], xyz[p, 2], axis[p, 0], axis[p, 1], axis[p, 2]
    tx = x + r_mm * i
    ty = y + r_mm * j
    tz = z + r_mm * k
    for q in range(kk * kk):
        out[base + q] = np.inf
    if not _inside(0.0, blim[0], blim[1], 1e-9):
        return
    for b in range(kk):
        B, C = cb[o + b], cc[o + b]
        w, kin, _, ok = _move(B, feed, kdl, jb, mb, keb, mode)
        scratch[0, b] = w
        scratch[1, b] = kin
        scratch[2, b] = 1.0 if ok and _b_move_ok(tx, ty, tz, 0.0, B, C, l1, l2, lim) else 0.0
    # the pivot's whole circle at B = 0 inside the travel: every C turn passes _c_move_ok
    a1 = abs(l1)
    free = (_inside(tx - a1, lim[0], lim[1], 1e-6) and _inside(tx + a1, lim[0], lim[1], 1e-6)
            and _inside(ty - a1, lim[2], lim[3], 1e-6) and _inside(ty + a1, lim[2], lim[3], 1e-6)
            and _inside(tz + l2, lim[4], lim[5], 1e-6))
    for b in range(kk):
        if scratch[2, b] == 0.0:
            continue
        C0 = cc[o + b]
        for b2 in range(kk):
            if b2 == b or scratch[2, b2] == 0.0:
                continue
            C1 = cc[o + b2]
            w2, k2, _, ok2 = _move(C1 - C0, feed, kdl, jc, mc, kec, mode)
            if ok2 and (free or _c_move_ok(tx, ty, tz, C0, C1, l1, l2, lim)):
                out[base + b * kk + b2] = ((scratch[0, b] + w2 + scratch[0, b2])
                                           + (scratch[1, b] + k2 + scratch[1, b2]))


@njit(cache=True)
def repose_node(offsets, cb, cc, xyz, axis, p, r_mm, l1, l2, lim, blim, feed, dyn, mode):
    """The K x K re-pose energies of node ``p`` (:func:`repose_table`'s entries of one node)."""
    kk = offsets[p + 1] - offsets[p]
    out = np.empty(kk * kk)
    _repose_into(out, 0, offsets, cb, cc, xyz, axis, p, r_mm, l1, l2, lim, blim, feed, dyn, mode,
                 np.empty((3, kk)))
    return out


@njit(cache=True, parallel=True)
def repose_table(offsets, cb, cc, xyz, axis, interior, r_mm, l1, l2, lim, blim, feed, dyn, mode):
    """Energy of every re-pose (:func:`repose`) at the interior nodes.

    Parameters
    ----------
    offsets, cb, cc
        Candidates (rad), as :func:`laserpose.core.solver.global_kernel`.
    xyz, axis : float64[n, 3]
        CL point (mm) and unit tool axis of each node.
    interior : bool[n]
        Nodes where a reconfiguration may happen (interior points of a contour).
    r_mm, l1, l2, lim, blim, feed, dyn, mode
        As :func:`repose`.

    Returns
    -------
    roff : int64[n]
        Offset of node i's K x K table (-1: no reconfiguration there).
    rw : float64[:]
        W (J) of the re-pose from candidate b to b' at ``roff[i] + b * K + b'``; inf where it
        cannot be done or b' = b (SPEC 9: another pose).
    """
    n = offsets.shape[0] - 1
    roff = np.full(n, -1, np.int64)
    tot = 0
    for p in range(n):
        if interior[p]:
            kk = offsets[p + 1] - offsets[p]
            roff[p] = tot
            tot += kk * kk
    rw = np.empty(tot)
    kmax = 0
    for p in range(n):
        kmax = max(kmax, offsets[p + 1] - offsets[p])
    for q in prange(CHUNKS):   # on all cores (core/parallel.py), a scratch a chunk
        scratch = np.empty((3, kmax))
        start, stop = chunk(q, 0, n)
        for p in range(start, stop):
            if roff[p] >= 0:
                _repose_into(rw, roff[p], offsets, cb, cc, xyz, axis, p, r_mm, l1, l2, lim, blim, feed, dyn,
                             mode, scratch)
    return roff, rw


@njit(cache=True, error_model="numpy")
def lex_kernel(offsets, cb, cc, kind, d2, feed, dyn, mode, adm, aoff, roff, rw):
    """Exact lexicographic minimum of (reconfigurations, W_total) (SPEC 9 with SPEC 3, 4, 8).

    Pair-state dynamic programme of SPEC 4 whose cutting pairs are masked by admissibility, with a
    reconfiguration allowed at every node i with ``roff[i] >= 0``: the path closes at rest at node
    i in candidate b, the head re-poses to b' (cost ``rw``), and the next segment starts at rest
    from b'. The value of a state is (count, energy), compared lexicographically (count is
    additive, so the programme stays exact). The steps are the global kernel's own
    (:mod:`laserpose.core.solver`'s ``_cut``, ``_close``, ``_rapid``, ``_end`` with ``lex``: the
    keys (count, energy)); the re-pose step alone is this kernel's.

    Parameters
    ----------
    offsets, cb, cc, kind, d2, feed, dyn, mode
        As :func:`laserpose.core.solver.global_kernel`.
    adm : bool[:]
        Admissibility of the cutting pairs: segment into CUT node i from candidate b of node i-1
        to c of node i at ``aoff[i] + b * K[i] + c``.
    aoff : int64[n]
    roff, rw : from :func:`repose_table`.

    Returns
    -------
    choice : int64[n]
        Candidate after the node (the pose the axes CSV holds).
    pre : int64[n]
        Candidate before a reconfiguration at the node, -1 where there is none.
    count : int
    total : float
    fail : int
        -1, or the first node that no sequence reaches.
    """
    n = offsets.shape[0] - 1
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    inf = np.inf
    K = np.empty(n, np.int64)
    kmax = 1
    for i in range(n):
        K[i] = offsets[i + 1] - offsets[i]
        kmax = max(kmax, K[i])
    pstart = np.zeros(n + 1, np.int64)
    for i in range(1, n):
        if kind[i] == 0:
            pstart[i + 1] = pstart[i] + K[i - 1] * K[i]
        else:
            pstart[i + 1] = pstart[i] + K[i] + K[i - 1]
    ptr = np.empty(pstart[n], np.int16)
    nc_all = offsets[n]
    rca = np.full(nc_all, -1, np.int16)      # node i, pre candidate b: the a of the closing state
    rcb = np.full(nc_all, -1, np.int16)      # node i, post candidate b': the pre candidate b
    choice = np.zeros(n, np.int64)
    pre = np.full(n, -1, np.int64)

    D = np.empty(kmax * kmax)
    Dn = np.empty(kmax * kmax, np.int64)
    Ep = np.empty(kmax * kmax)
    D2 = np.empty(kmax * kmax)
    Dn2 = np.empty(kmax * kmax, np.int64)
    E2 = np.empty(kmax * kmax)
    S = np.zeros(kmax)
    Sn = np.zeros(kmax, np.int64)
    S2 = np.empty(kmax)
    Sn2 = np.empty(kmax, np.int64)
    T = np.empty(kmax)
    Tn = np.empty(kmax, np.int64)
    U = np.empty(kmax)
    Un = np.empty(kmax, np.int64)
    alive_a = np.empty(kmax, np.int64)
    pair = False
    for i in range(1, n):
        kp = K[i - 1]
        kc = K[i]
        op = offsets[i - 1]
        oc = offsets[i]
        base = pstart[i]
        alive = False
        if pair:
            # close the path at node i-1 (at rest): needed by a rapid move or a reconfiguration
            for b in range(kp):
                T[b], Tn[b], arg = _close(D, Dn, Ep, b, kp, K[i - 2], mode, True)
                rca[op + b] = arg
        if kind[i] == 0:
            rc = pair and roff[i - 1] >= 0
            if rc:
                ro = roff[i - 1]
                for b2 in range(kp):
                    best, thr, bn, arg = inf, inf, NO_COUNT, -1
                    for b in range(kp):
                        w = rw[ro + b * kp + b2]
                        if T[b] == inf or w == inf:
                            continue
                        best, thr, bn, arg = _take(T[b] + w, Tn[b] + 1, best, thr, bn, arg, b, True)
                    U[b2] = best
                    Un[b2] = bn
                    rcb[op + b2] = arg
            alive = _cut(kp, kc, K[i - 2] if pair else 1, op, oc, base, pair, rc, cb, cc, d2[i], feed[i], dyn, adm,
                         aoff[i], D, Dn, Ep, D2, Dn2, E2, ptr, U if pair else S, Un if pair else Sn, alive_a, mode,
                         True)
            D, D2 = D2, D
            Dn, Dn2 = Dn2, Dn
            Ep, E2 = E2, Ep
            pair = True
        else:
            if pair:
                for b in range(kp):
                    S[b] = T[b]
                    Sn[b] = Tn[b]
                    ptr[base + kc + b] = rca[op + b]
            for c in range(kc):
                best, bn, arg = _rapid(c, kp, op, oc, cb, cc, d2[i], feed[i], kdl, jb, jc, mb, mc, keb, kec, S, Sn,
                                       mode, True)
                S2[c] = best
                Sn2[c] = bn
                ptr[base + c] = arg
                if best < inf:
                    alive = True
            S, S2 = S2, S
            Sn, Sn2 = Sn2, Sn
            pair = False
        if not alive:
            return choice, pre, 0, inf, i

    last = n - 1
    # the state at node last: (candidate after node last-1, candidate before node last) x, y where
    # pair (st = 1), else the single state y (st = 0)
    best, bn, x, y = _end(D, Dn, Ep, S, Sn, K[last - 1] if pair else 0, K[last], pair, mode, True)
    st = 1 if pair else 0
    count = bn
    # Walk back. st = 1: node i is in pair state (x, y); st = 0: single state y.
    i = last
    choice[i] = y
    while i > 0:
        if st == 1:
            # (y = the candidate of node i before any reconfiguration there; choice[i] is set)
            p = ptr[pstart[i] + x * K[i] + y]
            j = i - 1
            choice[j] = x
            if p >= 0:
                y = x
                x = p
                st = 1
            elif p == -2:
                b = rcb[offsets[j] + x]
                pre[j] = b
                y = b
                x = rca[offsets[j] + b]
                st = 1
            else:
                y = x
                st = 0
            i = j
        else:
            b = ptr[pstart[i] + y]
            j = i - 1
            choice[j] = b
            if j >= 1 and kind[j] == 0:
                x = ptr[pstart[i] + K[i] + b]
                y = b
                st = 1
            else:
                y = b
                st = 0
            i = j
    return choice, pre, count, best, -1


def solve_lex(cands: Candidates, kind, d2, feed, dyn: Dynamics, mode: str, adm, aoff, roff, rw):
    """The fewest reconfigurations, then the least W_total (:func:`lex_kernel`).

    Returns ``(choice, pre, count, total)``; raises :class:`InfeasibleError` at the first node
    no sequence reaches even with reconfigurations.
    """
    choice, pre, count, total, fail = lex_kernel(cands.offsets, cands.b, cands.c, np.ascontiguousarray(kind, np.int8),
                                                 np.ascontiguousarray(d2, float), np.ascontiguousarray(feed, float),
                                                 dyn.vector(), mode_code(mode), adm, aoff, roff, rw)
    if fail >= 0:
        raise InfeasibleError(fail, "global")
    return choice, pre, int(count), float(total)


@dataclass
class Reconfigurations:
    """The reconfigurations of a result, one entry each, in program order.

    ``node`` and ``point`` (the axes-CSV index) of the CL point; ``X, Y, Z, b, c`` the pose
    before it (mm, rad; the axes CSV holds the pose after); ``friction``, ``kinetic`` (J) and
    ``time`` (s, retract and approach included) of the re-pose.
    """

    node: np.ndarray
    point: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    b: np.ndarray
    c: np.ndarray
    friction: np.ndarray
    kinetic: np.ndarray
    time: np.ndarray

    @property
    def B(self) -> np.ndarray:
        """B before, deg."""
        return np.degrees(self.b)

    @property
    def C(self) -> np.ndarray:
        """C before, deg."""
        return np.degrees(self.c)

    @classmethod
    def none(cls) -> "Reconfigurations":
        e = np.zeros(0)
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), e, e, e, e, e, e, e, e)

    def __len__(self) -> int:
        return len(self.node)


def reconfigurations(cands: Candidates, first_point, xyz, axis, pre, choice, r_mm, l1, l2, lim, blim, feed,
                     dyn: Dynamics, mode: str) -> Reconfigurations:
    """The record of the reconfigurations where ``pre >= 0`` (costs by :func:`repose`)."""
    nodes = np.flatnonzero(pre >= 0)
    if len(nodes) == 0:
        return Reconfigurations.none()
    o = cands.offsets[nodes]
    q0 = o + pre[nodes]
    q1 = o + choice[nodes]
    wf = np.empty(len(nodes))
    kin = np.empty(len(nodes))
    t = np.empty(len(nodes))
    code = mode_code(mode)
    v = dyn.vector()
    for k, p in enumerate(nodes):
        wf[k], kin[k], t[k], _ = repose(*xyz[p], *axis[p], cands.b[q0[k]], cands.c[q0[k]], cands.b[q1[k]],
                                        cands.c[q1[k]], r_mm, l1, l2, lim, blim, feed, v, code)
    return Reconfigurations(nodes, first_point[nodes], cands.x[q0], cands.y[q0], cands.z[q0],
                            cands.b[q0], cands.c[q0], wf, kin, t)


def evaluate_with(kind, d2, feed, extra_time, B, C, dyn: Dynamics, mode: str, rc: Reconfigurations) -> Evaluation:
    """:func:`laserpose.core.energy.evaluate` of a sequence with reconfigurations (SPEC 9).

    ``B``, ``C`` (rad) are the poses after each node; at a reconfiguration node the arriving
    segment ends in the pose before it (``rc.B``, ``rc.C``). The contour is costed as two paths
    meeting there, the first ending and the second starting at rest; the re-pose's energy and
    time belong to that node.
    """
    if len(rc) == 0:
        return evaluate(kind, d2, feed, extra_time, B, C, dyn, mode)
    n = len(B)
    bounds = [0, *(int(p) for p in rc.node), n - 1]
    parts = []
    for k in range(len(bounds) - 1):
        lo, hi = bounds[k], bounds[k + 1]
        Bp = np.array(B[lo:hi + 1], dtype=float)
        Cp = np.array(C[lo:hi + 1], dtype=float)
        if k < len(rc):
            Bp[-1] = rc.b[k]
            Cp[-1] = rc.c[k]
        parts.append(evaluate(kind[lo:hi + 1], d2[lo:hi + 1], feed[lo:hi + 1], extra_time[lo:hi + 1], Bp, Cp,
                              dyn, mode))
    names = ("energy", "friction", "kinetic", "time", "wb", "wc", "db", "dc", "rapid", "rapid_energy", "feasible")
    out = {}
    for name in names:
        first = getattr(parts[0], name)
        arr = np.empty(n, dtype=first.dtype)
        arr[:len(first)] = first
        for k in range(1, len(parts)):
            lo, hi = bounds[k], bounds[k + 1]
            arr[lo + 1:hi + 1] = getattr(parts[k], name)[1:]
        out[name] = arr
    for k in range(len(rc)):
        p = int(rc.node[k])
        start = parts[k + 1]            # the second path starts at rest at p: kappa(E_{p+1})
        out["kinetic"][p] += start.kinetic[0] + rc.kinetic[k]
        out["friction"][p] += rc.friction[k]
        out["energy"][p] = out["friction"][p] + out["kinetic"][p]
        out["time"][p] += rc.time[k]
    return Evaluation(**out)


def repose_blocks(x, y, z, i, j, k, B0, C0, B1, C1, r_mm, l1, l2, feed, kdl, tip_tol_mm):
    """The moves of one reconfiguration as blocks (SPEC 9): retract, B to 0, C, B, approach.

    Parameters
    ----------
    x, y, z, i, j, k : float
        CL point (mm) and unit tool axis.
    B0, C0, B1, C1 : float
        Poses before and after, rad.
    r_mm, l1, l2 : float
        Retract and head offsets, mm.
    feed, kdl : float
        Rapid feed (m/s) and k_dl (m/rad).
    tip_tol_mm : float
        In joint mode the pivot moves on a straight line within a block while B or C turn about
        the retracted tip, which then leaves it by the sagitta L (1 - cos(delta / 2)) of the
        block's turn delta (L = L2 for B, L1 for C at B = 0): each turn is split into equal blocks
        that keep it within this tolerance.

    Returns
    -------
    poses : ndarray, shape (m, 5)
        X, Y, Z (pivot, mm), B, C (deg) at the end of each block.
    times : ndarray, shape (m,)
        Block times, s (retract, turns by eq 12 with dxyz = 0, approach; their sum is the
        re-pose time of :func:`repose`).
    what : list of str
        ``retract``, ``B to 0``, ``C``, ``B``, ``approach``, per block.
    """
    tip = np.array([x + r_mm * i, y + r_mm * j, z + r_mm * k])

    def pivot(B, C):
        sb, cb, sc, cc = math.sin(B), math.cos(B), math.sin(C), math.cos(C)
        return np.array(plain(pivot_of)(tip[0], tip[1], tip[2], sb, cb, sc, cc, l1, l2))

    poses, times, what = [], [], []

    def add(B, C, t, label, at=None):
        p = pivot(B, C) if at is None else at
        poses.append([p[0], p[1], p[2], math.degrees(B), math.degrees(C)])
        times.append(t)
        what.append(label)

    t_r = r_mm / 1000.0 / feed
    add(B0, C0, t_r, "retract")
    for a0, a1, b_axis, label in ((B0, 0.0, True, "B to 0"), (C0, C1, False, "C"), (0.0, B1, True, "B")):
        delta = a1 - a0
        if delta == 0.0:
            continue
        lever = l2 if b_axis else abs(l1)
        step = 2.0 * math.acos(max(-1.0, 1.0 - tip_tol_mm / lever)) if lever > 0 else abs(delta)
        parts = max(1, math.ceil(abs(delta) / step - 1e-12))
        t = path_length(0.0, delta, 0.0, kdl) / feed / parts   # eq 12 with dxyz = 0, t = L / F, equal shares
        for q in range(1, parts + 1):
            a = a0 + delta * q / parts
            if b_axis:
                add(a, C0 if label == "B to 0" else C1, t, label)
            else:
                add(0.0, a, t, label)
    p1 = pivot(B1, C1) - r_mm * np.array([i, j, k])
    add(B1, C1, t_r, "approach", at=p1)
    return np.array(poses), np.array(times), what
