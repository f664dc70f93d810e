"""The two methods of SPEC section 4, as compiled kernels over plain arrays.

``global``: the exact minimum of W_total (eq 22). Kinetic energy couples three
consecutive points through dE (eq 17), so the dynamic programme keeps the pair
(previous candidate, current candidate) as its state along a contour; rapid
moves between contours run from rest to rest, which collapses the state to a
single candidate there (SPEC 8). The step of the programme is written once (``_relax`` and the
helpers beside it), for both paths of this kernel and the lexicographic one of SPEC 9
(:func:`laserpose.core.reconfigure.lex_kernel`).

``local``: the baseline of the paper's refs 8-9: fixed start pose, then the
feasible candidate with the least |dB| + |dC| at every step.
"""

from __future__ import annotations

import numpy as np
from laserpose.core.jit import njit

from laserpose.core.admissible import pair_layout
from laserpose.core.energy import Dynamics, kappa, mode_code, segment
from laserpose.core.kinematics import Candidates
from laserpose.errors import InfeasibleError

_REL_TIE = 1e-12


#: The count of an unreached state in the lexicographic programme (SPEC 9): more than any path has.
NO_COUNT = 1 << 40


# The DP's step, written once for the three programmes that run it: the 4 x 4 fast path and the
# general path of the global kernel, and the lexicographic one (core/reconfigure.py's lex_kernel).
# They compute the same minimum and differed only in how they reach it (before these helpers):
#
# - 4 x 4 (_pair4): states q = b * 4 + c, the predecessors (a, b) read from the expanded DX, EX at
#   a * 16 + q, all four a taken in order (an unreached one has D inf, an infeasible or inadmissible
#   segment Wf inf: the sum is inf and never wins), the running threshold carried (_take);
# - general (_global): the predecessors a of a reached (a, b) only (alive_a), the mask tested
#   before the segment, the threshold worked out again from the best at each candidate (_better:
#   the same values as a carried one);
# - lexicographic (lex_kernel): keys (count, energy), fewer reconfigurations first, then the same
#   tie rule, an infinite energy never replacing (_lex); every a (unreached ones never win); one more
#   predecessor after them, the rest state at b after a re-pose at node i-1 (pointer -2); the start
#   of a contour assigned without a comparison where S[b] < inf.
#
# Now: _take is the rule (lex a literal: counts compared or not read), _relax the step into one
# pair state (predecessors dense or listed, and a rest state), _cut the step over a cutting segment
# of any size, _close the end of a path at rest (before a rapid move, a re-pose, at the end),
# _rapid the step over a rapid segment (SPEC 8), _end the final state. A boolean or count given
# as a constant (lex, dense, rest) is folded away by LLVM where the helper is inlined, as mode is
# in kappa. The same sums in the same order as before, so the same bits and the same choices
# (for values that are not NaN: NaN is never taken now, the plain programme stored a NaN sum at a
# contour's start).


@njit(cache=True, inline="always")
def _take(v, n, best, thr, bn, arg, a, lex):
    """One step of a minimum under SPEC 4's tie rule (and SPEC 9's count first where ``lex``).

    The earlier candidate wins unless a later one is lower by more than 1e-12 relative. With
    nothing held (``best``, ``thr`` inf) any finite value wins (``inf - 1e-12 * inf`` would be
    NaN, which nothing is below: hence ``thr`` is carried, inf at first).

    Parameters
    ----------
    v, n : float, int
        Value (J) and, where ``lex``, count of reconfigurations of candidate ``a``.
    best, thr, bn, arg : float, float, int, int
        The best so far, the value a later candidate must be below to replace it, its count and
        its candidate.
    a : int
    lex : bool (literal)
        Keys (count, value), compared lexicographically: a lower count wins whatever the values,
        except an infinite value (an unreached state) never replaces; equal counts: the tie rule
        on the values. False: the value alone (``n`` and ``bn`` not compared).

    Returns
    -------
    best, thr, bn, arg
        Updated. Branch-free for a literal ``lex``: LLVM turns this into selects.
    """
    if lex and n != bn:
        if v != np.inf and n < bn:
            return v, v - _REL_TIE * abs(v), n, a
        return best, thr, bn, arg
    if v < thr:
        return v, v - _REL_TIE * abs(v), n, a
    return best, thr, bn, arg


@njit(cache=True, inline="always")
def _relax(D, N, Ep, r0, stride, alive, na, dense, R, Rn, rest, rarg, e, wf, mode, lex):
    """The DP step into one pair state (b, c) over a cutting segment (eq 22, the kinetic term of eq 17).

    The value of the state (b, c) is the least, over its predecessors, of
    ``D(a, b) + kappa(E(b, c) - E(a, b)) + Wf(b, c)`` (the segment into node i-1 from a, into node i
    from b; the tie rule of :func:`_take`, predecessors in order), or, from rest at b (a contour's
    first segment, or after a re-pose at node i-1, SPEC 9), ``R + kappa(E(b, c)) + Wf(b, c)``.

    Parameters
    ----------
    D, N, Ep : float64[:], int64[:], float64[:]
        Value, count (read only where ``lex``) and E of the states (a, b): that of predecessor a at
        ``r0 + a * stride``.
    r0, stride : int
    alive, na, dense : int64[:], int, bool (literal)
        The predecessors: a = 0 .. na - 1 where ``dense``, else ``alive[:na]`` (in order).
    R, Rn, rest, rarg : float, int, bool, int
        The rest state's value and count, whether it is a predecessor (taken after the others),
        and the pointer it gives (-1 at a contour's start, -2 after a re-pose).
    e, wf : float
        E (eq 15-16) and Wf (eq 18-20) of the segment (b, c); ``wf`` inf makes the state unreached.
    mode : int
        Kinetic mode (:func:`laserpose.core.energy.kappa`).
    lex : bool (literal)

    Returns
    -------
    best, bn, arg
        Value (inf: unreached), count (:data:`NO_COUNT` where unreached) and pointer (the a
        taken, ``rarg`` or -1 for none).
    """
    best, thr, bn, arg = np.inf, np.inf, NO_COUNT, -1
    for t in range(na):
        a = t if dense else alive[t]
        r = np.uint64(a * stride) + np.uint64(r0)
        best, thr, bn, arg = _take(D[r] + kappa(e - Ep[r], mode) + wf, N[r] if lex else 0, best, thr, bn, arg,
                                   a, lex)
    if rest:
        best, thr, bn, arg = _take(R + kappa(e, mode) + wf, Rn, best, thr, bn, arg, rarg, lex)
    return best, bn, arg


@njit(cache=True, inline="always")
def _cut(kp, kc, ka, op, oc, base, pair, rc, cb, cc, d2i, feedi, dyn, adm, ao, D, N, Ep, D2, N2, E2, ptr, R, Rn,
         alive_a, mode, lex):
    """The DP step over the cutting segment into node i, any number of candidates (SPEC 4, 9).

    Parameters
    ----------
    kp, kc, ka : int
        Candidates of nodes i-1, i and i-2 (``ka`` read only where ``pair``).
    op, oc, base : int
        Offsets of the candidates of nodes i-1 and i, and of node i's pointers in ``ptr``.
    pair, rc : bool
        Whether node i-1 is in pair state (inside a contour) and, where ``lex``, whether the head
        may re-pose at it (then ``R``, ``Rn`` hold the values and counts at rest after one).
    cb, cc, d2i, feedi, dyn
        As in :func:`global_kernel`, ``d2i``, ``feedi`` those of node i (the arguments are fewer
        than 31: CPython passes more as a tuple, which numba cannot inline).
    adm, ao : bool[:], int
        Admissibility of the pairs (SPEC 9), pair q = b * kc + c at ``ao + q``.
    D, N, Ep : float64[:], int64[:], float64[:]
        Value, count and E of the states (a, b) of node i-1 at ``a * kp + b``.
    D2, N2, E2 : float64[:], int64[:], float64[:]
        Out: those of the states (b, c) of node i at ``b * kc + c`` (``N2`` only where ``lex``; E
        0 where not computed, read only beside an inf value).
    ptr : int16[:]
        Out: at ``base + q``, the a taken (-1 none, -2 the rest state after a re-pose).
    R, Rn : float64[:], int64[:]
        Where not ``pair``: the values (and counts) at rest at node i-1 (the contour starts
        there); where ``rc``: at rest after a re-pose.
    alive_a : int64[:]
        Scratch (at least ka).
    mode : int
    lex : bool (literal)
        The lexicographic programme (counts); False: the plain one (``N``, ``N2``, ``Rn`` unused).

    Returns
    -------
    bool
        Whether any state of node i is reached.
    """
    inf = np.inf
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    alive = False
    for b in range(kp):
        # the states (a, b) reached, in order: an unreached one (D inf) never wins, so the minimum
        # over these alone is the same, tie rule included (many candidates near the pole, SPEC 12,
        # reach few states)
        na = 0
        if pair:
            for a in range(ka):
                if D[a * kp + b] < inf:
                    alive_a[na] = a
                    na += 1
        rest = (not pair) or (rc and R[b] < inf)
        for c in range(kc):
            # (unsigned indices: no negative-index wraparound code in the hot loop)
            uc = np.uint64(oc + c)
            ub = np.uint64(op + b)
            q = np.uint64(b * kc + c)
            pq = np.uint64(base) + q   # uint64 + uint64: an index under numba and NumPy alike
            best, bn, arg = inf, NO_COUNT, -1
            e = 0.0        # (read only beside an inf value)
            if (na > 0 or rest) and adm[np.uint64(ao) + q]:
                _, _, _, e, wf, ok = segment(d2i, cb[uc] - cb[ub], cc[uc] - cc[ub], feedi, kdl, jb, jc, mb, mc, keb,
                                             kec)
                if ok:
                    best, bn, arg = _relax(D, N, Ep, b, kp, alive_a, na, False, R[b], Rn[b] if lex else 0, rest,
                                           -2 if pair else -1, e, wf, mode, lex)
            E2[q] = e
            D2[q] = best
            if lex:
                N2[q] = bn
            ptr[pq] = arg
            if best < inf:
                alive = True
    return alive


# Not inlined into the global kernel: there the general path runs at few nodes (a contour's start
# after a node of other than 4 candidates, the singular points), and inlined it made the kernel's
# 4 x 4 path about 25 % slower (LLVM's optimisation of the node loop as a whole). The call's
# constant ``mode`` and ``lex`` are literals here (numba compiles a callee for them), so folded
# as if inlined. The lexicographic kernel, where it runs at every node, inlines :func:`_cut`.
@njit(cache=True)
def _cut_call(kp, kc, ka, op, oc, base, pair, rc, cb, cc, d2i, feedi, dyn, adm, ao, D, N, Ep, D2, N2, E2, ptr, R, Rn,
              alive_a, mode, lex):
    """:func:`_cut` as a function of its own."""
    return _cut(kp, kc, ka, op, oc, base, pair, rc, cb, cc, d2i, feedi, dyn, adm, ao, D, N, Ep, D2, N2, E2, ptr, R,
                Rn, alive_a, mode, lex)


@njit(cache=True, inline="always")
def _close(D, N, Ep, r0, stride, na, mode, lex):
    """The best of the states ``r0 + a * stride``, a = 0 .. na - 1, the path ending at rest there
    (the head stops: ``kappa(0 - E)``, SPEC 8): before a rapid move, a re-pose (SPEC 9) or at
    the end. Returns ``(value, count, a)`` (a 0 where none is reached), the tie rule of :func:`_take`."""
    best, thr, bn, arg = np.inf, np.inf, NO_COUNT, 0
    for a in range(na):
        r = np.uint64(a * stride) + np.uint64(r0)
        v = D[r] + kappa(-Ep[r], mode)
        best, thr, bn, arg = _take(v, N[r] if lex else 0, best, thr, bn, arg, a, lex)
    return best, bn, arg


@njit(cache=True, inline="always")
def _rapid(c, kp, op, oc, cb, cc, d2i, feedi, kdl, jb, jc, mb, mc, keb, kec, S, Sn, mode, lex):
    """The DP step over a rapid segment into candidate c of node i (SPEC 8: rest to rest, so
    single states): the least ``S[b] + Wf + kappa(E) + kappa(-E)`` over the feasible segments from
    the states b reached at rest at node i-1, the tie rule of :func:`_take`. Returns ``(value,
    count, b)`` (b 0 where none)."""
    best, thr, bn, arg = np.inf, np.inf, NO_COUNT, 0
    for b in range(kp):
        if S[b] == np.inf:
            continue
        _, _, _, e, wf, ok = segment(d2i, cb[oc + c] - cb[op + b], cc[oc + c] - cc[op + b], feedi,
                                     kdl, jb, jc, mb, mc, keb, kec)
        if not ok:
            continue
        best, thr, bn, arg = _take(S[b] + wf + kappa(e, mode) + kappa(-e, mode), Sn[b] if lex else 0, best, thr,
                                   bn, arg, b, lex)
    return best, bn, arg


@njit(cache=True, inline="always")
def _end(D, N, Ep, S, Sn, kp, kc, pair, mode, lex):
    """The best final state: where ``pair`` the pair state (b, c) of the last two nodes, the path
    ending at rest (:func:`_close`), else the single state c. Returns ``(value, count, b, c)``
    (b 0 where not ``pair``)."""
    if pair:
        best, bn, q = _close(D, N, Ep, 0, 1, kp * kc, mode, lex)
        return best, bn, q // kc, q % kc
    best, thr, bn, arg = np.inf, np.inf, NO_COUNT, 0
    for c in range(kc):
        best, thr, bn, arg = _take(S[c], Sn[c] if lex else 0, best, thr, bn, arg, c, lex)
    return best, bn, 0, arg


# The fast path: a CUT segment between nodes of 4 candidates, after one from a node of 4 (the
# common case). Numba turns LLVM's SLP vectoriser off, so the work is laid out as loops over
# the 16 pair states q = b * 4 + c, on contiguous arrays with affine indices, which the loop
# vectoriser runs 4 lanes at a time. A lane needs D and E of the states (a, b), a = 0..3:
# ``DX``, ``EX`` hold them expanded, ``DX[a * 16 + q] = D[a * 4 + (q >> 2)]``, written
# alongside D and E (4 copies of each). Same sums in the same order as the general path, so
# the same bits and the same choices.

@njit(cache=True, inline="always")
def _table4(op, oc, cb, cc, d2i, feedi, kdl, jb, jc, mb, mc, keb, kec, DB, DC, E2, EX2, W, adm, ao):
    """E and Wf of the 4 x 4 segments into a node.

    Parameters
    ----------
    op, oc : int
        Offsets of the candidates of the previous and this node.
    cb, cc, d2i, feedi, kdl ... kec
        As in :func:`global_kernel`, ``d2i``, ``feedi`` those of this node.
    DB, DC : float64[16]
        Scratch: the angle steps, so that the segments are one loop over contiguous arrays.
    E2, EX2, W : float64[16], float64[64], float64[16]
        Out: E by ``q = b * 4 + c``, E expanded, and Wf, inf where infeasible or not admissible.
        An inf Wf makes every sum through the segment inf, so the minimum needs no feasibility
        branch and still gets the D (inf) and pointer (-1) the general path gives such a segment.
    adm, ao : bool[:], int
        Admissibility of the pairs (SPEC 9), pair q at ``ao + q``.
    """
    for b in range(4):
        ub = np.uint64(op + b)
        bb = cb[ub]
        bc = cc[ub]
        for c in range(4):
            uc = np.uint64(oc + c)
            q = np.uint64(b * 4 + c)
            DB[q] = cb[uc] - bb
            DC[q] = cc[uc] - bc
    for uq in range(16):
        q = np.uint64(uq)
        _, _, _, e, wf, ok = segment(d2i, DB[q], DC[q], feedi, kdl, jb, jc, mb, mc, keb, kec)
        E2[q] = e
        W[q] = wf if ok and adm[np.uint64(ao) + q] else np.inf
        for k in range(4):
            EX2[q * np.uint64(4) + np.uint64(k)] = e


# Not inlined: as a function of its own LLVM vectorises the loop (checking at run time that
# the arrays do not overlap); inlined, the swapped buffers of the node loop defeat its alias
# analysis and the loop stays scalar. A call per node costs far less than that.
@njit(cache=True)
def _pair4(DX, EX, E2, W, D2, DX2, ptr, base, mode, none):
    """The pair-state step into a node, from the expanded D, E of the previous one.

    Parameters
    ----------
    DX, EX : float64[64]
        D and E of the states (a, b), expanded.
    E2, W : float64[16]
        From :func:`_table4`.
    D2, DX2 : float64[16], float64[64]
        Out: D of the states (b, c) (the sums and tie rule, a = 0..3 in order, of the
        general path), and expanded.
    ptr : int16[:]
        Out: at ``base + q``, the a taken, -1 if none.
    base : int
    mode : int (literal)
    none : int64[:]
        Stands for the counts and the predecessor list of :func:`_relax` (not read).

    Returns
    -------
    bool
        Whether any state is reached.
    """
    inf = np.inf
    ub = np.uint64(base)
    reached = 0
    for uq in range(16):
        q = np.uint64(uq)
        best, _, arg = _relax(DX, none, EX, q, 16, none, 4, True, 0.0, 0, False, -1, E2[q], W[q], mode, False)
        D2[q] = best
        for k in range(4):
            DX2[q * np.uint64(4) + np.uint64(k)] = best
        ptr[ub + q] = arg
        # (a count, not a bool "or": an integer sum is a reduction LLVM vectorises)
        reached += best < inf
    return reached > 0


@njit(cache=True, inline="always")
def _expand(D, DX):
    """``DX[a * 16 + b * 4 + c] = D[a * 4 + b]``, for a fast step after a general one."""
    for r in range(16):
        for k in range(4):
            DX[r * 4 + k] = D[r]


@njit(cache=True, inline="always")
def _global(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff, mode):
    """Body of :func:`global_kernel`, inlined into one kernel per kinetic mode (literal ``mode``)."""
    n = offsets.shape[0] - 1
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    K = np.empty(n, np.int64)
    kmax = 4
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
    W = np.empty(16)
    DB = np.empty(16)
    DC = np.empty(16)
    DX = np.empty(64)
    EX = np.empty(64)
    DX2 = np.empty(64)
    EX2 = np.empty(64)
    expanded = False        # (while ``pair``) DX, EX hold D, Ep expanded
    S = np.zeros(kmax)
    S2 = np.empty(kmax)
    alive_a = np.empty(kmax, np.int64)
    none = np.zeros(1, np.int64)     # the counts of the lexicographic programme, which this one has not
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
            if kp == 4 and kc == 4 and (ka == 4 or not pair):
                _table4(op, oc, cb, cc, d2[i], feed[i], kdl, jb, jc, mb, mc, keb, kec, DB, DC, E2, EX2, W,
                        adm, aoff[i])
                if pair:
                    if not expanded:
                        _expand(D, DX)
                        _expand(Ep, EX)
                    alive = _pair4(DX, EX, E2, W, D2, DX2, ptr, base, mode, none)
                else:
                    for b in range(4):
                        for c in range(4):
                            q = b * 4 + c
                            v, _, arg = _relax(D, none, Ep, b, 4, none, 0, True, S[b], 0, True, -1, E2[q], W[q],
                                               mode, False)
                            D2[q] = v
                            ptr[base + q] = arg
                            alive |= v < inf
                    _expand(D2, DX2)
                DX, DX2 = DX2, DX
                EX, EX2 = EX2, EX
                expanded = True
            else:
                alive = _cut_call(kp, kc, ka, op, oc, base, pair, False, cb, cc, d2[i], feed[i], dyn, adm, aoff[i], D,
                                  none, Ep, D2, none, E2, ptr, S, none, alive_a, mode, False)
                expanded = False
            D, D2 = D2, D
            Ep, E2 = E2, Ep
            pair = True
        else:
            if pair:
                for b in range(kp):
                    S[b], _, arg = _close(D, none, Ep, b, kp, K[i - 2], mode, False)
                    ptr[base + kc + b] = arg
            for c in range(kc):
                best, _, arg = _rapid(c, kp, op, oc, cb, cc, d2[i], feed[i], kdl, jb, jc, mb, mc, keb, kec, S, none,
                                      mode, False)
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
    best, _, b, c = _end(D, none, Ep, S, none, K[last - 1] if pair else 0, K[last], pair, mode, False)
    choice[last] = c
    if pair:
        choice[last - 1] = b        # the pair state (b at last-1, c at last)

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


# One compiled kernel per kinetic mode: with ``mode`` a literal, kappa has no branch left in
# the inner loops. error_model="numpy": see energy.segment.
@njit(cache=True, error_model="numpy")
def _global_absolute(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff):
    return _global(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff, 0)


@njit(cache=True, error_model="numpy")
def _global_positive(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff):
    return _global(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff, 1)


@njit(cache=True, error_model="numpy")
def _global_signed(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff):
    return _global(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff, 2)


_GLOBAL_KERNELS = (_global_absolute, _global_positive, _global_signed)


@njit(cache=True)
def all_admissible(offsets, kind):
    """The mask of :func:`global_kernel` with every cutting pair admissible (the paper's model,
    SPEC 3-8 alone): ``(adm, aoff)``."""
    aoff, tot = pair_layout(offsets, kind)
    return np.ones(tot + 1, np.bool_), aoff


def global_kernel(offsets, cb, cc, kind, d2, feed, dyn, mode, adm=None, aoff=None):
    """Exact minimum of W_total over all candidate sequences.

    A plain function choosing the kernel of ``mode``, so that a run compiles only the kernel
    of the mode it uses (numba compiles every callee of a kernel, used or not).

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
    adm : bool[:], optional
        Admissibility of the cutting pairs (SPEC 9): the pair (candidate b of node i-1, c of
        node i) of a CUT node i at ``aoff[i] + b * K[i] + c``. None: all (the paper's model).
    aoff : int64[n], optional

    Returns
    -------
    choice : int64[n]
        Index of the chosen candidate within each node.
    total : float
        W_total of that sequence, J.
    fail : int
        -1, or the first node that no feasible (and admissible) sequence reaches.
    """
    if adm is None:
        adm, aoff = all_admissible(offsets, kind)
    return _GLOBAL_KERNELS[mode](offsets, cb, cc, kind, d2, feed, dyn, adm, aoff)


@njit(cache=True, inline="always")
def _local_step(i, prev, offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff):
    """SPEC 4's step rule into node i from candidate ``prev`` (a flat index): the feasible (and on a
    cutting segment admissible) candidate with the least |dB| + |dC| in degrees, earlier on ties.
    Returns the candidate index within node i, or -1."""
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    best = np.inf
    arg = -1
    o = offsets[i]
    kc = offsets[i + 1] - o
    p0 = prev - offsets[i - 1]
    for c in range(kc):
        if kind[i] == 0 and not adm[aoff[i] + p0 * kc + c]:
            continue
        _, _, _, e, wf, ok = segment(d2[i], cb[o + c] - cb[prev], cc[o + c] - cc[prev], feed[i], kdl, jb, jc, mb, mc, keb, kec)
        if not ok:
            continue
        v = abs(bdeg[o + c] - bdeg[prev]) + abs(cdeg[o + c] - cdeg[prev])
        if v < best:
            best = v
            arg = c
    return arg


@njit(cache=True, error_model="numpy")
def local_kernel_rc(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff, roff, rw, rule, start, choice, pre):
    """The baseline with admissible pairs and SPEC 9's reconfiguration rule.

    SPEC 4's start and step rules, a cutting step taking only admissible, feasible candidates.
    Where none is left at node i: if node i-1 is interior to its contour (``roff[i-1] >= 0``), the
    head reconfigures there to the candidate (other than the current one, with a possible re-pose)
    of least |C| from which node i has one; if node i-1 starts its contour, that start pose is
    chosen again instead: the one of least |C| (reached by a feasible rapid move, unless it is
    node 0) from which node i has one. Ties: canonical order. ``rule`` False: neither (SPEC 4).

    The re-pose table is filled lazily: ``roff[j] == -2`` marks an interior node whose table is
    not there yet; the kernel then returns ``fail = -2 - j`` and the caller, having filled it, calls
    again with ``start`` = the node to go on from (``choice``, ``pre`` as returned; ``start`` 0: from
    the start rule). Returns ``(choice, pre, fail)`` as
    :func:`laserpose.core.reconfigure.lex_kernel`; ``fail`` is -1 or the first node that has no
    candidate even so.
    """
    n = offsets.shape[0] - 1
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    if start > 0:
        return _local_from(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff, roff, rw, rule, start,
                           choice, pre)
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
    return _local_from(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff, roff, rw, rule, 1, choice, pre)


@njit(cache=True, inline="always")
def _local_from(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff, roff, rw, rule, start, choice, pre):
    """The steps of :func:`local_kernel_rc` from node ``start`` on."""
    n = offsets.shape[0] - 1
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    prev = offsets[start - 1] + choice[start - 1]
    for i in range(start, n):
        arg = _local_step(i, prev, offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff)
        if arg < 0 and kind[i] == 0 and rule:
            j = i - 1
            oj = offsets[j]
            kj = offsets[i] - oj
            cur = prev - oj
            best = np.inf
            alt = -1
            if kind[j] == 0:
                # reconfigure at node j (interior: its arriving and leaving segments cut)
                if roff[j] == -2:
                    return choice, pre, -2 - j          # the caller fills node j's re-pose table
                if roff[j] >= 0:
                    for p in range(kj):
                        if p == cur or rw[roff[j] + cur * kj + p] == np.inf:
                            continue
                        if abs(cdeg[oj + p]) < best and _local_step(
                                i, oj + p, offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff) >= 0:
                            best = abs(cdeg[oj + p])
                            alt = p
                    if alt >= 0:
                        pre[j] = cur
            else:
                # node j starts its contour: choose its start pose again
                for p in range(kj):
                    if abs(cdeg[oj + p]) >= best:
                        continue
                    if j > 0:
                        q = offsets[j - 1] + choice[j - 1]
                        _, _, _, e, wf, ok = segment(d2[j], cb[oj + p] - cb[q], cc[oj + p] - cc[q], feed[j],
                                         kdl, jb, jc, mb, mc, keb, kec)
                        if not ok:
                            continue
                    if _local_step(i, oj + p, offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff) >= 0:
                        best = abs(cdeg[oj + p])
                        alt = p
            if alt >= 0:
                choice[j] = alt
                prev = oj + alt
                arg = _local_step(i, prev, offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff)
        if arg < 0:
            return choice, pre, i
        choice[i] = arg
        prev = offsets[i] + arg
    return choice, pre, -1


@njit(cache=True, error_model="numpy")
def local_kernel(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn):
    """The baseline (SPEC 4): start rule, then least |dB| + |dC| (degrees) per step.

    Arguments as :func:`global_kernel`, plus ``bdeg``, ``cdeg``: the candidate
    angles in degrees. Returns ``(choice, fail)``; ``fail`` is -1 or the first
    node with no feasible candidate. Every pair admissible, no reconfiguration
    (the paper's model): :func:`local_kernel_rc` with those inputs.
    """
    adm, aoff = all_admissible(offsets, kind)
    n = offsets.shape[0] - 1
    roff = np.full(n, -1, np.int64)
    choice, pre, fail = local_kernel_rc(offsets, cb, cc, bdeg, cdeg, kind, d2, feed, dyn, adm, aoff, roff,
                                        np.empty(0), False, 0, np.zeros(n, np.int64), np.full(n, -1, np.int64))
    return choice, fail


def solve_global(cands: Candidates, kind, d2, feed, dyn: Dynamics, mode: str = "absolute", adm=None, aoff=None):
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
    adm, aoff : ndarray, optional
        Admissible cutting pairs (:func:`global_kernel`); None: all (the paper's model).

    Returns
    -------
    choice : ndarray of int64, shape (n,)
        Chosen candidate index within each node.
    total : float
        The minimum W_total, J.

    Raises
    ------
    InfeasibleError
        When every sequence needs an infeasible (or inadmissible) segment.
    """
    if int(np.max(np.diff(cands.offsets), initial=0)) > np.iinfo(np.int16).max:
        raise ValueError("too many candidates per point")
    kind = np.ascontiguousarray(kind, np.int8)
    choice, total, fail = global_kernel(cands.offsets, cands.b, cands.c, kind, np.ascontiguousarray(d2, float),
                                        np.ascontiguousarray(feed, float), dyn.vector(), mode_code(mode), adm, aoff)
    if fail >= 0:
        raise InfeasibleError(fail, "global")
    return choice, float(total)


def solve_local(cands: Candidates, kind, d2, feed, dyn: Dynamics, adm=None, aoff=None, roff=None, rw=None,
                fill=None):
    """The baseline sequence (SPEC 4 ``local``, SPEC 9's rule with ``adm``); arguments as
    :func:`solve_global`, plus ``roff``, ``rw`` (the re-pose table of
    :func:`laserpose.core.reconfigure.repose_table`; None: no reconfiguration) or, with ``roff``
    -2 at the interior nodes, ``fill(j)``: the table of node j (K x K), computed where the rule
    first needs it.

    Returns ``(choice, pre)``: the chosen candidate index within each node, and the one before
    a reconfiguration there (-1: none); raises :class:`InfeasibleError` at the first node with
    no feasible (admissible) step.
    """
    kind = np.ascontiguousarray(kind, np.int8)
    rule = roff is not None
    if adm is None:
        adm, aoff = all_admissible(cands.offsets, kind)
    if roff is None:
        roff, rw = np.full(len(kind), -1, np.int64), np.empty(0)
    n = len(kind)
    choice, pre = np.zeros(n, np.int64), np.full(n, -1, np.int64)
    bdeg, cdeg = np.degrees(cands.b), np.degrees(cands.c)
    d2, feed, v = np.ascontiguousarray(d2, float), np.ascontiguousarray(feed, float), dyn.vector()
    start = 0
    while True:
        choice, pre, fail = local_kernel_rc(cands.offsets, cands.b, cands.c, bdeg, cdeg, kind, d2, feed, v, adm,
                                            aoff, roff, rw, rule, start, choice, pre)
        if fail > -2:
            break
        j = -2 - fail
        roff[j] = len(rw)
        rw = np.concatenate([rw, fill(j)])
        start = j + 1
    if fail >= 0:
        exc = InfeasibleError(fail, "local")
        exc.choice, exc.pre = choice, pre      # the poses chosen up to the node before (SPEC 10a: why)
        raise exc
    return choice, pre
