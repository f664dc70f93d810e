"""The two methods of SPEC section 4, as compiled kernels over plain arrays.

``global``: the exact minimum of W_total (eq 22). Kinetic energy couples three
consecutive points through dE (eq 17), so the dynamic programme keeps the pair
(previous candidate, current candidate) as its state along a contour; rapid
moves between contours run from rest to rest, which collapses the state to a
single candidate there (SPEC 8).

``local``: the baseline of the paper's refs 8-9: fixed start pose, then the
feasible candidate with the least |dB| + |dC| at every step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from laserpose.energy import KINETIC_MODES, Dynamics
from laserpose.errors import InfeasibleError
from laserpose.kinematics import Candidates

_REL_TIE = 1e-12


@njit(cache=True, inline="always")
def _seg(d2, db, dc, feed, kdl, jb, jc, mb, mc, keb, kec):
    """E (eq 15-16), Wf (eq 18-20, magnitudes) and feasibility of one segment."""
    L = math.sqrt(d2 + kdl * kdl * (db * db + dc * dc))
    if L <= 0.0:
        return 0.0, 0.0, True
    wb = feed * db / L
    wc = feed * dc / L
    e = 0.5 * jb * wb * wb + 0.5 * jc * wc * wc
    tb = mb - keb * abs(wb)
    tc = mc - kec * abs(wc)
    wf = tb * abs(db) + tc * abs(dc)
    return e, wf, (tb >= 0.0) and (tc >= 0.0)


@njit(cache=True, inline="always")
def _kap(x, mode):
    if mode == 0:
        return abs(x)
    if mode == 1:
        return x if x > 0.0 else 0.0
    return x


@njit(cache=True, inline="always")
def _better(v, best):
    # The earlier candidate wins unless a later one is lower by > 1e-12 relative.
    if best == np.inf:
        return v < np.inf
    return v < best - _REL_TIE * abs(best)


@njit(cache=True)
def global_kernel(offsets, cb, cc, kind, d2, feed, dyn, mode):
    """Exact minimum of W_total over all candidate sequences.

    Parameters
    ----------
    offsets : int64[n + 1]
        Candidates of node i are ``offsets[i]:offsets[i + 1]`` in ``cb``, ``cc``.
    cb, cc : float64[:]
        Candidate angles B, C, rad.
    kind : int8[n]
        0 (CUT) or 1 (RAPID) for the segment arriving at node i.
    d2, feed : float64[n]
        Squared tip-path length (m^2) and feed (m/s) of that segment.
    dyn : float64[7]
        k_dl, J_B, J_Cz, M_Bmax, M_Cmax, k_EB, k_EC (SI).
    mode : int
        0 absolute, 1 positive, 2 signed.

    Returns
    -------
    choice : int64[n]
        Index of the chosen candidate within each node.
    total : float
        W_total of that sequence, J.
    fail : int
        -1, or the first node that no feasible sequence reaches.
    """
    n = offsets.shape[0] - 1
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    K = np.empty(n, np.int64)
    kmax = 1
    for i in range(n):
        K[i] = offsets[i + 1] - offsets[i]
        if K[i] > kmax:
            kmax = K[i]
    pstart = np.zeros(n + 1, np.int64)
    for i in range(1, n):
        if kind[i] == 0:
            pstart[i + 1] = pstart[i] + K[i - 1] * K[i]
        else:
            pstart[i + 1] = pstart[i] + K[i] + K[i - 1]
    ptr = np.empty(pstart[n], np.int16)
    choice = np.zeros(n, np.int64)

    D = np.empty(kmax * kmax)
    Ep = np.empty(kmax * kmax)
    D2 = np.empty(kmax * kmax)
    E2 = np.empty(kmax * kmax)
    S = np.zeros(kmax)
    S2 = np.empty(kmax)
    pair = False
    inf = np.inf
    for i in range(1, n):
        kp = K[i - 1]
        kc = K[i]
        op = offsets[i - 1]
        oc = offsets[i]
        base = pstart[i]
        alive = False
        if kind[i] == 0:
            ka = K[i - 2] if pair else 1
            for b in range(kp):
                for c in range(kc):
                    # (unsigned indices: no negative-index wraparound code in the hot loop)
                    uc = np.uint64(oc + c)
                    ub = np.uint64(op + b)
                    e, wf, ok = _seg(d2[i], cb[uc] - cb[ub], cc[uc] - cc[ub], feed[i],
                                     kdl, jb, jc, mb, mc, keb, kec)
                    q = np.uint64(b * kc + c)
                    E2[q] = e
                    if not ok:
                        D2[q] = inf
                        ptr[base + q] = -1
                        continue
                    if pair:
                        best = inf
                        arg = -1
                        for a in range(ka):
                            r = np.uint64(a * kp + b)
                            v = D[r] + _kap(e - Ep[r], mode) + wf
                            if _better(v, best):
                                best = v
                                arg = a
                        D2[q] = best
                        ptr[base + q] = arg
                    else:
                        D2[q] = S[b] + _kap(e, mode) + wf
                        ptr[base + q] = -1
                    if D2[q] < inf:
                        alive = True
            D, D2 = D2, D
            Ep, E2 = E2, Ep
            pair = True
        else:
            if pair:
                ka = K[i - 2]
                for b in range(kp):
                    best = inf
                    arg = 0
                    for a in range(ka):
                        r = a * kp + b
                        v = D[r] + _kap(-Ep[r], mode)
                        if _better(v, best):
                            best = v
                            arg = a
                    S[b] = best
                    ptr[base + kc + b] = arg
            for c in range(kc):
                best = inf
                arg = 0
                for b in range(kp):
                    if S[b] == inf:
                        continue
                    e, wf, ok = _seg(d2[i], cb[oc + c] - cb[op + b], cc[oc + c] - cc[op + b], feed[i],
                                     kdl, jb, jc, mb, mc, keb, kec)
                    if not ok:
                        continue
                    v = S[b] + wf + _kap(e, mode) + _kap(-e, mode)
                    if _better(v, best):
                        best = v
                        arg = b
                S2[c] = best
                ptr[base + c] = arg
                if best < inf:
                    alive = True
            S, S2 = S2, S
            pair = False
        if not alive:
            return choice, inf, i

    # Close the last contour (the head ends at rest) and pick the best end state.
    last = n - 1
    best = inf
    if pair:
        kp = K[last - 1]
        kc = K[last]
        barg = 0
        aarg = 0
        for b in range(kp):
            for c in range(kc):
                q = b * kc + c
                v = D[q] + _kap(-Ep[q], mode)
                if _better(v, best):
                    best = v
                    barg = b
                    aarg = c
        # In the pair state (b at last-1, c at last): store both.
        choice[last] = aarg
        choice[last - 1] = barg
    else:
        arg = 0
        for c in range(K[last]):
            if _better(S[c], best):
                best = S[c]
                arg = c
        choice[last] = arg

    i = last
    while i > 0:
        if kind[i] == 0:
            if i >= 2 and kind[i - 1] == 0:
                choice[i - 2] = ptr[pstart[i] + choice[i - 1] * K[i] + choice[i]]
        else:
            b = ptr[pstart[i] + choice[i]]
            choice[i - 1] = b
            if i >= 2 and kind[i - 1] == 0:
                choice[i - 2] = ptr[pstart[i] + K[i] + b]
        i -= 1
    return choice, best, -1


@njit(cache=True)
def local_kernel(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn):
    """The baseline (SPEC 4): start rule, then least |dB| + |dC| (degrees) per step.

    Arguments as :func:`global_kernel`, plus ``bdeg``, ``cdeg``: the candidate
    angles in degrees. Returns ``(choice, fail)``; ``fail`` is -1 or the first
    node with no feasible candidate.
    """
    n = offsets.shape[0] - 1
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    choice = np.zeros(n, np.int64)
    o0 = offsets[0]
    any_pos = False
    for c in range(o0, offsets[1]):
        if bdeg[c] >= 0.0:
            any_pos = True
    best = np.inf
    arg = 0
    for c in range(o0, offsets[1]):
        if any_pos and bdeg[c] < 0.0:
            continue
        v = abs(cdeg[c])
        if v < best:
            best = v
            arg = c - o0
    choice[0] = arg
    prev = o0 + arg
    for i in range(1, n):
        best = np.inf
        arg = -1
        for c in range(offsets[i], offsets[i + 1]):
            e, wf, ok = _seg(d2[i], cb[c] - cb[prev], cc[c] - cc[prev], feed[i],
                             kdl, jb, jc, mb, mc, keb, kec)
            if not ok:
                continue
            v = abs(bdeg[c] - bdeg[prev]) + abs(cdeg[c] - cdeg[prev])
            if v < best:
                best = v
                arg = c - offsets[i]
        if arg < 0:
            return choice, i
        choice[i] = arg
        prev = offsets[i] + arg
    return choice, -1


def _mode_code(mode: str) -> int:
    if mode not in KINETIC_MODES:
        raise ValueError(f"unknown kinetic mode {mode!r}")
    return KINETIC_MODES.index(mode)


def solve_global(cands: Candidates, kind, d2, feed, dyn: Dynamics, mode: str = "absolute"):
    """Exact minimum-energy candidate sequence (SPEC 4 ``global``, eq 22).

    Parameters
    ----------
    cands : Candidates
        Candidates of the n nodes.
    kind, d2, feed : ndarray, shape (n,)
        Arriving segment of each node: CUT/RAPID, squared tip-path length
        (m^2), feed (m/s).
    dyn : Dynamics
    mode : str
        Kinetic mode.

    Returns
    -------
    choice : ndarray of int64, shape (n,)
        Chosen candidate index within each node.
    total : float
        The minimum W_total, J.

    Raises
    ------
    InfeasibleError
        When every sequence needs an infeasible segment.
    """
    if int(np.max(np.diff(cands.offsets), initial=0)) > np.iinfo(np.int16).max:
        raise ValueError("too many candidates per point")
    choice, total, fail = global_kernel(cands.offsets, cands.b, cands.c, np.ascontiguousarray(kind, np.int8),
                                        np.ascontiguousarray(d2, float), np.ascontiguousarray(feed, float),
                                        dyn.vector(), _mode_code(mode))
    if fail >= 0:
        raise InfeasibleError(fail, "global")
    return choice, float(total)


def solve_local(cands: Candidates, kind, d2, feed, dyn: Dynamics):
    """The baseline sequence (SPEC 4 ``local``); same arguments as :func:`solve_global`.

    Returns the chosen candidate index within each node; raises
    :class:`InfeasibleError` at the first node with no feasible step.
    """
    choice, fail = local_kernel(cands.offsets, cands.b, cands.c, np.degrees(cands.b), np.degrees(cands.c),
                                np.ascontiguousarray(kind, np.int8), np.ascontiguousarray(d2, float),
                                np.ascontiguousarray(feed, float), dyn.vector())
    if fail >= 0:
        raise InfeasibleError(fail, "local")
    return choice
