"""A plain-Python reference implementation of SPEC sections 2-4 and 8, for test oracles.

Written from the SPEC alone, in scalar ``math`` code, sharing nothing with
``laserpose`` except the :class:`~laserpose.machine.Machine` record it reads its
numbers from. Angles in radians, lengths in mm unless a name says otherwise.

Contents
--------
``forward_tip_axis``     eq 5, 6 for one pose.
``pivot``                eq 7 for one CL point and (B, C).
``point_candidates``     the candidates of one regular CL point (SPEC 2).
``path_candidates``      the candidates of every point of a program, singular rule included.
``segment``              eq 12-20 for one segment.
``program_energy``       per-point energies, times, feasibility of a chosen pose sequence
                         (SPEC 3 and 8: contours start and end at rest, rapid moves rest to rest).
``SegmentTables``        per-segment terms for every pair of candidates (brute force, graphs).
``brute_force``          the least W_total over every candidate sequence.
``single_state_dijkstra``  a Dijkstra over single candidates, weight Wf_s + E_s (NOT exact).
``pair_state_graph``     the exact shortest-path graph over pairs of consecutive candidates.
``local_reference``      the baseline of SPEC 4 step by step.
"""

from __future__ import annotations

import itertools
import math

ANGLE_TOL = 1e-9    # rad (SPEC 2)
TRAVEL_TOL = 1e-6   # mm (SPEC 2)
TWO_PI = 2.0 * math.pi


def kappa(de: float, mode: str) -> float:
    """SPEC 3: cost of a kinetic-energy change."""
    if mode == "absolute":
        return abs(de)
    if mode == "positive":
        return de if de > 0.0 else 0.0
    if mode == "signed":
        return de
    raise ValueError(mode)


# ----------------------------------------------------------------------------------------------
# Kinematics (SPEC 2)

def forward_tip_axis(X, Y, Z, B, C, l1, l2):
    """Tip (mm) and tool axis of one pose, eq 5 and 6."""
    sb, cb, sc, cc = math.sin(B), math.cos(B), math.sin(C), math.cos(C)
    tip = (X - l2 * sb * cc - l1 * sc, Y - l2 * sb * sc + l1 * cc, Z - l2 * cb)
    axis = (sb * cc, sb * sc, cb)
    return tip, axis


def pivot(x, y, z, B, C, l1, l2):
    """Pivot position of a CL point at (B, C), eq 7."""
    sb, cb, sc, cc = math.sin(B), math.cos(B), math.sin(C), math.cos(C)
    return (x + l2 * sb * cc + l1 * sc, y + l2 * sb * sc - l1 * cc, z + l2 * cb)


def _inside(v, lo, hi, tol):
    return lo - tol <= v <= hi + tol


def _limits(machine):
    rad = math.radians
    return dict(b=(rad(machine.b_deg[0]), rad(machine.b_deg[1])),
                c=(rad(machine.c_deg[0]), rad(machine.c_deg[1])),
                x=machine.x_mm, y=machine.y_mm, z=machine.z_mm)


def _travel_ok(X, Y, Z, lim):
    return (_inside(X, *lim["x"], TRAVEL_TOL) and _inside(Y, *lim["y"], TRAVEL_TOL)
            and _inside(Z, *lim["z"], TRAVEL_TOL))


def polar(axis) -> float:
    i, j, k = axis
    return math.atan2(math.hypot(i, j), k)


def is_singular(axis, machine) -> bool:
    return polar(axis) <= math.radians(machine.singular_tol_deg)


def c_branches(c0, c_lo, c_hi):
    """Every c0 + 360 deg * m inside [c_lo, c_hi] (tolerance ANGLE_TOL), ascending."""
    out = []
    for m in range(-10, 11):
        c = c0 + TWO_PI * m
        if _inside(c, c_lo, c_hi, ANGLE_TOL):
            out.append(c)
    return sorted(out)


def point_candidates(xyz, axis, machine):
    """Kept candidates ``(B, C, X, Y, Z)`` of one regular CL point, in canonical order.

    An empty list means that no pose reaches the point.
    """
    lim = _limits(machine)
    x, y, z = xyz
    i, j, k = axis
    beta = polar(axis)
    out = []
    for B in (beta, -beta):                       # B descending (beta > 0 for a regular point)
        if not _inside(B, *lim["b"], ANGLE_TOL):
            continue
        s = math.sin(B)
        c0 = math.atan2(j / s, i / s)
        for C in c_branches(c0, *lim["c"]):       # C ascending
            X, Y, Z = pivot(x, y, z, B, C, machine.l1_mm, machine.l2_mm)
            if _travel_ok(X, Y, Z, lim):
                out.append((B, C, X, Y, Z))
    return out


def path_candidates(xyz, axis, group, machine):
    """Candidates of every point; ``group`` labels contours (singular rule of SPEC 2).

    Singular points (polar angle <= singular_tol_deg) get B = 0 and the union of the
    kept C values of the nearest regular point before and after them in the same group,
    merged within 1e-9 rad; a wholly singular group takes the in-range C nearest 0.
    """
    n = len(xyz)
    lim = _limits(machine)
    sing = [is_singular(a, machine) for a in axis]
    regular = [None if sing[p] else point_candidates(xyz[p], axis[p], machine) for p in range(n)]
    out = []
    for p in range(n):
        if not sing[p]:
            out.append(regular[p])
            continue
        if not _inside(0.0, *lim["b"], ANGLE_TOL):
            out.append([])
            continue
        pool = []
        q = p - 1
        while q >= 0 and group[q] == group[p] and sing[q]:
            q -= 1
        before = q if q >= 0 and group[q] == group[p] else None
        q = p + 1
        while q < n and group[q] == group[p] and sing[q]:
            q += 1
        after = q if q < n and group[q] == group[p] else None
        for nb in (before, after):
            if nb is not None:
                pool.extend(cand[1] for cand in regular[nb])
        if before is None and after is None:
            c_lo, c_hi = lim["c"]
            pool = [min(max(0.0, c_lo), c_hi)]
        pool.sort()
        merged = []
        for c in pool:
            if not merged or abs(c - merged[-1]) > ANGLE_TOL:
                merged.append(c)
        cands = []
        for C in merged:
            X, Y, Z = pivot(*xyz[p], 0.0, C, machine.l1_mm, machine.l2_mm)
            if _travel_ok(X, Y, Z, lim):
                cands.append((0.0, C, X, Y, Z))
        out.append(cands)
    return out


# ----------------------------------------------------------------------------------------------
# Energy (SPEC 3 and 8)

class Dyn:
    """The energy numbers of a machine in SI."""

    def __init__(self, machine):
        self.F = machine.feed_mm_min / 60000.0
        self.F_rapid = machine.rapid_mm_min / 60000.0
        self.k_dl = machine.k_dl_mm_per_rad / 1000.0
        self.j_b = machine.inertia_b_kgm2
        self.j_c = machine.inertia_c_kgm2
        self.m_b = machine.torque_b_max_nm
        self.m_c = machine.torque_c_max_nm
        self.k_eb = machine.k_e_b_nms
        self.k_ec = machine.k_e_c_nms

    @classmethod
    def of_si(cls, k_dl, j_b, j_c, m_b, m_c, k_eb, k_ec):
        """The segment numbers alone (no feeds), in the order of the kernels' ``dyn`` array."""
        dyn = cls.__new__(cls)
        dyn.k_dl, dyn.j_b, dyn.j_c, dyn.m_b, dyn.m_c, dyn.k_eb, dyn.k_ec = k_dl, j_b, j_c, m_b, m_c, k_eb, k_ec
        return dyn


def segment(d2_m2, dB, dC, feed, dyn: Dyn):
    """eq 12-20 for one segment: dict of L (m), t (s), wb, wc (rad/s), E, Wf (J), feasible."""
    L = math.sqrt(d2_m2 + dyn.k_dl ** 2 * (dB * dB + dC * dC))
    if L == 0.0:
        return dict(L=0.0, t=0.0, wb=0.0, wc=0.0, E=0.0, Wf=0.0, feasible=True)
    wb = feed * dB / L
    wc = feed * dC / L
    E = 0.5 * dyn.j_b * wb * wb + 0.5 * dyn.j_c * wc * wc
    tb = dyn.m_b - dyn.k_eb * abs(wb)
    tc = dyn.m_c - dyn.k_ec * abs(wc)
    Wf = tb * abs(dB) + tc * abs(dC)
    return dict(L=L, t=L / feed, wb=wb, wc=wc, E=E, Wf=Wf, feasible=(tb >= 0.0 and tc >= 0.0))


def _d2(a, b):
    return sum(((b[q] - a[q]) / 1000.0) ** 2 for q in range(3))


def nodes_of(xyz, axis, contour):
    """Indices of the points that are not repeats of the previous one (SPEC 2)."""
    keep = []
    for p in range(len(xyz)):
        if p > 0 and tuple(xyz[p]) == tuple(xyz[p - 1]) and tuple(axis[p]) == tuple(axis[p - 1]) \
                and contour[p] == contour[p - 1]:
            continue
        keep.append(p)
    return keep


def is_cut(contour, a, b):
    """The segment from point a to point b joins two points of one contour."""
    return contour[a] == contour[b] and contour[a] >= 0


def program_energy(xyz, axis, contour, B, C, machine, mode="absolute", feeds=None):
    """Energies of a chosen pose sequence, per point (SPEC 3 and 8).

    Parameters: CL points ``xyz`` (mm) and ``axis``, ``contour`` (-1 for via points),
    angles ``B``, ``C`` (rad) per point. With ``machine.nc.retract_mm`` = r > 0 a rapid move
    leaving a contour point starts from its tip moved r along its tool axis, one arriving at a
    contour point ends at its tip moved likewise, and each retract / approach adds
    r / F_rapid to the rapid segment's time (no B/C energy).

    Returns a dict: ``energy``, ``friction``, ``kinetic``, ``time`` (lists per point),
    ``total``, ``friction_total``, ``kinetic_total``, ``time_total``, ``rapid_energy``,
    ``feasible`` (every used segment feasible).

    ``feeds`` (SPEC 10a): per point the CL data's feed (mm/min) of the cut arriving at it; NaN or
    None: the machine's ``feed_mm_min``.
    """
    r = machine.nc.retract_mm
    dyn = Dyn(machine)
    n = len(xyz)
    nodes = nodes_of(xyz, axis, contour)
    m = len(nodes)
    seg = [None] * m            # seg[k]: segment arriving at node k
    cut = [False] * m
    for k in range(1, m):
        a, b = nodes[k - 1], nodes[k]
        cut[k] = is_cut(contour, a, b)
        pa, pb, extra = xyz[a], xyz[b], 0.0
        if not cut[k] and r > 0:
            if contour[a] >= 0:
                pa = tuple(xyz[a][q] + r * axis[a][q] for q in range(3))
                extra += r / 1000.0 / dyn.F_rapid
            if contour[b] >= 0:
                pb = tuple(xyz[b][q] + r * axis[b][q] for q in range(3))
                extra += r / 1000.0 / dyn.F_rapid
        f_cut = dyn.F if feeds is None or math.isnan(feeds[b]) else feeds[b] / 60000.0
        seg[k] = segment(_d2(pa, pb), B[b] - B[a], C[b] - C[a], f_cut if cut[k] else dyn.F_rapid, dyn)
        seg[k]["t"] += extra
    energy = [0.0] * n
    friction = [0.0] * n
    kinetic = [0.0] * n
    time = [0.0] * n
    rapid_energy = 0.0
    feasible = True
    for k in range(m):
        p = nodes[k]
        e_in = seg[k]["E"] if k > 0 and cut[k] else 0.0
        e_out = seg[k + 1]["E"] if k + 1 < m and cut[k + 1] else 0.0
        f = seg[k]["Wf"] if k > 0 else 0.0
        kin = kappa(e_out - e_in, mode)
        if k > 0 and not cut[k]:
            rk = kappa(seg[k]["E"], mode) + kappa(-seg[k]["E"], mode)
            kin += rk
            rapid_energy += f + rk
        if k > 0:
            time[p] = seg[k]["t"]
            feasible = feasible and seg[k]["feasible"]
        friction[p] = f
        kinetic[p] = kin
        energy[p] = f + kin
    return dict(energy=energy, friction=friction, kinetic=kinetic, time=time, total=sum(energy),
                friction_total=sum(friction), kinetic_total=sum(kinetic), time_total=sum(time),
                rapid_energy=rapid_energy, feasible=feasible)


# ----------------------------------------------------------------------------------------------
# Oracles over candidate sequences (SPEC 4)

class SequenceCost:
    """W_total (eq 22) of candidate sequences, from the per-segment terms of a subclass:
    ``n``, ``feasible(k, a, b)``, ``e_in(k, a, b)`` and ``arrival(k, a, b, mode)``."""

    def total(self, seq, mode):
        """W_total of a sequence of candidate indices, or None if a segment is infeasible."""
        n = self.n
        if any(not self.feasible(k, seq[k - 1], seq[k]) for k in range(1, n)):
            return None
        tot = 0.0
        for k in range(n):
            e_in = self.e_in(k, seq[k - 1], seq[k]) if k > 0 else 0.0
            e_out = self.e_in(k + 1, seq[k], seq[k + 1]) if k + 1 < n else 0.0
            tot += kappa(e_out - e_in, mode)
            if k > 0:
                tot += self.arrival(k, seq[k - 1], seq[k], mode)
        return tot


class SegmentTables(SequenceCost):
    """For a program of distinct nodes with candidate lists, the terms of every segment and
    every pair of candidates: ``E[k][a][b]``, ``Wf[k][a][b]``, ``ok[k][a][b]`` for the segment
    arriving at node k from candidate a of node k-1 to candidate b of node k; ``cut[k]``.

    ``cands[k]`` is a list of ``(B, C, ...)`` tuples; ``xyz``, ``contour`` per node.
    """

    def __init__(self, xyz, contour, cands, machine):
        dyn = Dyn(machine)
        self.n = len(xyz)
        self.cands = cands
        self.cut = [False] + [is_cut(contour, k - 1, k) for k in range(1, self.n)]
        self.E = [None]
        self.Wf = [None]
        self.ok = [None]
        for k in range(1, self.n):
            d2 = _d2(xyz[k - 1], xyz[k])
            feed = dyn.F if self.cut[k] else dyn.F_rapid
            E, W, O = [], [], []
            for a in cands[k - 1]:
                row = [segment(d2, b[0] - a[0], b[1] - a[1], feed, dyn) for b in cands[k]]
                E.append([r["E"] for r in row])
                W.append([r["Wf"] for r in row])
                O.append([r["feasible"] for r in row])
            self.E.append(E)
            self.Wf.append(W)
            self.ok.append(O)

    def e_in(self, k, a, b):
        """Kinetic energy arriving at node k (0 for a rapid arrival or node 0)."""
        return self.E[k][a][b] if k > 0 and self.cut[k] else 0.0

    def arrival(self, k, a, b, mode):
        """Wf of the arriving segment, plus kappa(E) + kappa(-E) if it is a rapid move."""
        w = self.Wf[k][a][b]
        if not self.cut[k]:
            e = self.E[k][a][b]
            w += kappa(e, mode) + kappa(-e, mode)
        return w

    def feasible(self, k, a, b):
        return self.ok[k][a][b]


def brute_force(tables: SegmentTables, mode):
    """(least W_total, one best sequence) over every feasible sequence; (None, None) if none."""
    best, arg = None, None
    for seq in itertools.product(*[range(len(c)) for c in tables.cands]):
        v = tables.total(seq, mode)
        if v is not None and (best is None or v < best):
            best, arg = v, seq
    return best, arg


def single_state_dijkstra(tables: SegmentTables):
    """The tempting but inexact method of SPEC 4: a shortest path over single candidates with
    one weight per segment, Wf_s + E_s. Returns the chosen sequence (or None)."""
    import networkx as nx
    g = nx.DiGraph()
    n = tables.n
    for a in range(len(tables.cands[0])):
        g.add_edge("s", (0, a), weight=0.0)
    for k in range(1, n):
        for a in range(len(tables.cands[k - 1])):
            for b in range(len(tables.cands[k])):
                if tables.ok[k][a][b]:
                    g.add_edge((k - 1, a), (k, b), weight=tables.Wf[k][a][b] + tables.E[k][a][b])
    for b in range(len(tables.cands[n - 1])):
        g.add_edge((n - 1, b), "t", weight=0.0)
    try:
        path = nx.dijkstra_path(g, "s", "t")
    except nx.NetworkXNoPath:
        return None
    return [node[1] for node in path[1:-1]]


def pair_state_graph(tables: SegmentTables, mode, shift=0.0):
    """The exact shortest-path graph of SPEC 4 over pair states.

    State ``(k, a, b)``: node k-1 took candidate a, node k took b (``a`` is None for k = 0).
    The edge (k, a, b) -> (k+1, b, c) carries the arrival energy of node k+1 (its Wf, plus
    the rest-to-rest kinetic terms of a rapid move) and the kinetic term kappa(dE_k) of node
    k, which needs both segments; the edge into ``"t"`` carries node N-1's kappa(0 - E_in).
    Every source-to-sink path has N + 1 edges, so adding ``shift`` to every edge (signed mode)
    changes every path length by the same (N + 1) * shift. Returns (graph, edges per path).
    """
    import networkx as nx
    g = nx.DiGraph()
    n = tables.n
    K = [len(c) for c in tables.cands]
    for b in range(K[0]):
        g.add_edge("s", (0, None, b), weight=0.0 + shift)

    def e_in(k, a, b):
        return tables.e_in(k, a, b) if k > 0 else 0.0

    prev_states = [(None, b) for b in range(K[0])]
    for k in range(1, n):
        states = []
        for a, b in prev_states:
            for c in range(K[k]):
                if not tables.ok[k][b][c]:
                    continue
                w = tables.arrival(k, b, c, mode) + kappa(tables.e_in(k, b, c) - e_in(k - 1, a, b), mode)
                g.add_edge((k - 1, a, b), (k, b, c), weight=w + shift)
                states.append((b, c))
        prev_states = sorted(set(states), key=lambda s: (s[0] if s[0] is not None else -1, s[1]))
    for a, b in prev_states:
        g.add_edge((n - 1, a, b), "t", weight=kappa(-e_in(n - 1, a, b), mode) + shift)
    return g, n + 1


def local_reference(tables: SegmentTables):
    """SPEC 4 ``local``: (choice, None) or (partial choice, failing node)."""
    cands = tables.cands
    first = cands[0]
    pool = [q for q in range(len(first)) if math.degrees(first[q][0]) >= 0.0] or list(range(len(first)))
    start = pool[0]
    for q in pool:
        if abs(math.degrees(first[q][1])) < abs(math.degrees(first[start][1])):
            start = q
    choice = [start]
    for k in range(1, tables.n):
        a = choice[-1]
        pa = cands[k - 1][a]
        best, arg = math.inf, None
        for b, pb in enumerate(cands[k]):
            if not tables.ok[k][a][b]:
                continue
            v = abs(math.degrees(pb[0]) - math.degrees(pa[0])) + abs(math.degrees(pb[1]) - math.degrees(pa[1]))
            if v < best:
                best, arg = v, b
        if arg is None:
            return choice, k
        choice.append(arg)
    return choice, None


# ----------------------------------------------------------------------------------------------
# Test data

CENTER = (2000.0, 1200.0, 100.0)   # well inside the ESAMO travel (pivot Z = z + 800 cos B <= 1000)
PATH_START = (2000.0, 1200.0, 0.0)  # random paths wander +-200 mm in z from here


def unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return tuple(x / n for x in v)


def axis_of(beta_deg, azimuth_deg):
    """Unit tool axis of polar angle beta and azimuth (degrees)."""
    b, a = math.radians(beta_deg), math.radians(azimuth_deg)
    return (math.sin(b) * math.cos(a), math.sin(b) * math.sin(a), math.cos(b))


def random_path(rng, n, beta_deg=(3.0, 40.0), step_mm=(0.5, 60.0), az_step_deg=120.0, center=PATH_START,
                z_slope=0.2):
    """A random cutting path near ``center``: (xyz list, axis list).

    The tip makes random steps; the tool axis has a random polar angle and an azimuth that
    random-walks by up to ``az_step_deg`` a step (large steps make B flips worth while).
    """
    x, y, z = center
    az = rng.uniform(-180.0, 180.0)
    xyz, axis = [], []
    for _ in range(n):
        xyz.append((x, y, z))
        axis.append(axis_of(rng.uniform(*beta_deg), az))
        d = rng.uniform(*step_mm)
        t = rng.uniform(0.0, TWO_PI)
        x += d * math.cos(t)
        y += d * math.sin(t)
        z += rng.uniform(-z_slope, z_slope) * d
        az += rng.uniform(-az_step_deg, az_step_deg)
    return xyz, axis


def random_program(rng, n_contours, via_between, n_per=(2, 6), **path_kw):
    """CL data of several contours with optional via points between them."""
    xyz, axis, contour = [], [], []
    x0 = 1500.0
    for k in range(n_contours):
        if k > 0 and via_between:
            for _ in range(int(rng.integers(1, 3))):
                p, a = random_path(rng, 1, center=(x0 + rng.uniform(-300, 300), 1200.0, 150.0))
                xyz += p
                axis += a
                contour.append(-1)
        p, a = random_path(rng, int(rng.integers(*n_per)), center=(x0, 1000.0 + 100 * k, 0.0), **path_kw)
        xyz += p
        axis += a
        contour += [k] * len(p)
        x0 += 200.0
    return xyz, axis, contour


def groups_of(contour):
    """Group labels for the singular rule: the contour, or one label per run of via points."""
    out, label, prev = [], 0, None
    for c in contour:
        if c >= 0:
            out.append(c)
        else:
            if prev is None or prev >= 0:
                label -= 1
            out.append(label)
        prev = c
    return out


def brute_force_np(tables: SegmentTables, mode):
    """As :func:`brute_force`, every sequence enumerated, the sums vectorised with numpy."""
    import numpy as np

    def kap(x):
        return np.abs(x) if mode == "absolute" else (np.maximum(x, 0.0) if mode == "positive" else x)

    n = tables.n
    seqs = np.array(list(itertools.product(*[range(len(c)) for c in tables.cands])), dtype=np.int64)
    seqs = seqs.reshape(-1, n)
    total = np.zeros(len(seqs))
    ok = np.ones(len(seqs), dtype=bool)
    ein = np.zeros((len(seqs), n + 1))
    for k in range(1, n):
        a, b = seqs[:, k - 1], seqs[:, k]
        E = np.array(tables.E[k])[a, b]
        ok &= np.array(tables.ok[k])[a, b]
        total += np.array(tables.Wf[k])[a, b]
        if tables.cut[k]:
            ein[:, k] = E
        else:
            total += kap(E) + kap(-E)
    for k in range(n):
        total += kap(ein[:, k + 1] - ein[:, k])
    if not ok.any():
        return None, None
    total[~ok] = np.inf
    i = int(np.argmin(total))
    return float(total[i]), tuple(int(v) for v in seqs[i])
