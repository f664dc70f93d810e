"""Brute-force oracle of SPEC 9's reconfiguration and local's rule, from the SPEC alone.

A program with reconfigurations is a sequence of (pre, post) candidate pairs, one per node:
pre == post where the head does not reconfigure; at an interior point of a contour, pre != post
is a reconfiguration (laser off, retract, B to 0, C, B, approach). The contour is costed as two
paths meeting at that point (the first ends at rest, the second starts at rest), and each of the
three re-pose moves as a rapid segment of SPEC 8 with dxyz = 0 in eq 12.
"""

from __future__ import annotations

import itertools
import math

import reference as ref


def _lim_ok(X, Y, Z, machine):
    t = ref.TRAVEL_TOL
    return (machine.x_mm[0] - t <= X <= machine.x_mm[1] + t and machine.y_mm[0] - t <= Y <= machine.y_mm[1] + t
            and machine.z_mm[0] - t <= Z <= machine.z_mm[1] + t)


def _critical(lo, hi, step):
    """Multiples of ``step`` strictly between lo and hi, plus lo and hi."""
    out = [lo, hi]
    k = math.ceil(lo / step)
    while k * step < hi:
        out.append(k * step)
        k += 1
    return out


def repose(xyz, axis, pa, pb, machine, mode, r):
    """(W, t) of the re-pose at a CL point from candidate pa to pb (tuples (B, C, ...)), or None
    where it cannot be done: B = 0 outside the B limits, a move over its torque, or a pivot out of
    travel anywhere on the way (the pivot is a sum of sines and cosines of the moving angle, so its
    extremes lie at the ends or at multiples of 90 deg)."""
    dyn = ref.Dyn(machine)
    b_lo, b_hi = (math.radians(v) for v in machine.b_deg)
    if not (b_lo - ref.ANGLE_TOL <= 0.0 <= b_hi + ref.ANGLE_TOL):
        return None
    tip = tuple(xyz[q] + r * axis[q] for q in range(3))
    B0, C0, B1, C1 = pa[0], pa[1], pb[0], pb[1]
    # poses on the way: (B, C) samples at every critical angle of each move
    on_way = [(b, C0) for b in _critical(min(B0, 0.0), max(B0, 0.0), math.pi / 2)]
    on_way += [(0.0, c) for c in _critical(min(C0, C1), max(C0, C1), math.pi / 2)]
    on_way += [(b, C1) for b in _critical(min(B1, 0.0), max(B1, 0.0), math.pi / 2)]
    for B, C in on_way:
        if not _lim_ok(*ref.pivot(*tip, B, C, machine.l1_mm, machine.l2_mm), machine):
            return None
    t = 2.0 * r / 1000.0 / dyn.F_rapid
    W = 0.0
    for dB, dC in ((-B0, 0.0), (0.0, C1 - C0), (B1, 0.0)):
        if dB == 0.0 and dC == 0.0:
            continue
        s = ref.segment(0.0, dB, dC, dyn.F_rapid, dyn)
        if not s["feasible"]:
            return None
        W += s["Wf"] + ref.kappa(s["E"], mode) + ref.kappa(-s["E"], mode)
        t += s["t"]
    return W, t


class ReconfTables:
    """SegmentTables plus admissibility and the re-pose table of every interior node."""

    def __init__(self, tables, xyz, axis, contour, adm, machine, mode, r=10.0, reconfigure=True):
        self.t = tables
        self.adm = adm                    # adm[k][a][b] for cutting segments k
        n = tables.n
        self.interior = [0 < k < n - 1 and tables.cut[k] and tables.cut[k + 1] for k in range(n)]
        self.rep = [None] * n
        for k in range(n):
            if self.interior[k] and reconfigure:
                cands = tables.cands[k]
                self.rep[k] = [[None if a == b else repose(xyz[k], axis[k], cands[a], cands[b], machine, mode, r)
                                for b in range(len(cands))] for a in range(len(cands))]

    def options(self, k):
        K = len(self.t.cands[k])
        out = [(c, c) for c in range(K)]
        if self.rep[k] is not None:
            out += [(a, b) for a in range(K) for b in range(K) if a != b and self.rep[k][a][b] is not None]
        return out

    def cost(self, seq, mode):
        """(count, W_total) of a sequence of (pre, post), or None if it uses a forbidden move."""
        t = self.t
        n = t.n
        for k in range(1, n):
            a, b = seq[k - 1][1], seq[k][0]
            if not t.ok[k][a][b] or (t.cut[k] and not self.adm[k][a][b]):
                return None
        tot = 0.0
        count = 0
        for k in range(n):
            pre, post = seq[k]
            e_in = t.e_in(k, seq[k - 1][1], pre) if k > 0 else 0.0
            e_out = t.e_in(k + 1, post, seq[k + 1][0]) if k + 1 < n else 0.0
            if pre != post:
                count += 1
                tot += ref.kappa(-e_in, mode) + ref.kappa(e_out, mode) + self.rep[k][pre][post][0]
            else:
                tot += ref.kappa(e_out - e_in, mode)
            if k > 0:
                tot += t.arrival(k, seq[k - 1][1], pre, mode)
        return count, tot

    def sequences(self):
        return itertools.product(*[self.options(k) for k in range(self.t.n)])

    def size(self):
        p = 1
        for k in range(self.t.n):
            p *= len(self.options(k))
        return p


def brute_force_rc(rt: ReconfTables, mode):
    """((count, W_total), sequence) of the lexicographic least, or (None, None)."""
    best, arg = None, None
    for seq in rt.sequences():
        v = rt.cost(seq, mode)
        if v is None:
            continue
        if best is None or v[0] < best[0] or (v[0] == best[0] and v[1] < best[1]):
            best, arg = v, seq
    return best, arg


def local_rc_reference(rt: ReconfTables):
    """SPEC 9 ``local``: [(pre, post)] per node and None, or (partial, failing node)."""
    t = rt.t
    cands = t.cands
    deg = math.degrees

    def step_from(k, a, admissible):
        best, arg = math.inf, None
        pa = cands[k - 1][a]
        for b, pb in enumerate(cands[k]):
            if not t.ok[k][a][b] or (admissible and t.cut[k] and not rt.adm[k][a][b]):
                continue
            v = abs(deg(pb[0]) - deg(pa[0])) + abs(deg(pb[1]) - deg(pa[1]))
            if v < best:
                best, arg = v, b
        return arg

    def least_c(pool):
        arg = None
        for q in pool:
            if arg is None or abs(deg(cands_k[q][1])) < abs(deg(cands_k[arg][1])):
                arg = q
        return arg

    first = cands[0]
    pool = [q for q in range(len(first)) if deg(first[q][0]) >= 0.0] or list(range(len(first)))
    cands_k = first
    seq = [[least_c(pool)] * 2]
    for k in range(1, t.n):
        a = seq[-1][1]
        b = step_from(k, a, True)
        if b is None and t.cut[k]:
            cands_k = cands[k - 1]
            if t.cut[k - 1]:
                # reconfigure at k-1 to the pose of least |C| from which k has a step
                pool = [p for p in range(len(cands_k)) if p != a and rt.rep[k - 1] is not None
                        and rt.rep[k - 1][a][p] is not None and step_from(k, p, True) is not None]
                p = least_c(pool)
                if p is not None:
                    seq[-1][1] = p
            else:
                # k-1 starts the contour: its start pose of least |C| from which k has a step
                pool = [p for p in range(len(cands_k))
                        if (k - 1 == 0 or t.ok[k - 1][seq[-2][1]][p]) and step_from(k, p, True) is not None]
                p = least_c(pool)
                if p is not None:
                    seq[-1] = [p, p]
            if p is not None:
                b = step_from(k, p, True)
        if b is None:
            return seq, k
        seq.append([b, b])
    return [tuple(s) for s in seq], None
