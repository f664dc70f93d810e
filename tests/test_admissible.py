"""Admissible pairs (SPEC 9): the compiled mask against every pair tracked by the plain-Python
reference (tests/ref_tracking.py, one track per pair, no use of winding invariance), with the
limits checked at every tracked knot."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
from ref_tracking import track_ref

from laserpose.core.admissible import admissible_kernel
from laserpose.core.model import CLData
from laserpose.core.program import build_plan


def reference_mask(plan, xyz, axis, machine):
    """({(node, a, b): admissible} by SPEC 9 read literally, pairs refused by a limit alone)."""
    tol = math.radians(machine.singular_tol_deg)
    blo, bhi = (math.radians(v) for v in machine.b_deg)
    clo, chi = (math.radians(v) for v in machine.c_deg)
    out = {}
    limited = 0
    for i in range(1, plan.n_nodes):
        if plan.kind[i] != 0:
            continue
        s0, s1 = plan.cands.of(i - 1), plan.cands.of(i)
        B0s, C0s = plan.cands.b[s0], plan.cands.c[s0]
        B1s, C1s = plan.cands.b[s1], plan.cands.c[s1]
        for a in range(len(B0s)):
            knots, c_reg, jump = track_ref(tuple(axis[i - 1]), tuple(axis[i]), float(B0s[a]), float(C0s[a]), tol)
            inside = not jump
            for u, B, C in knots:
                tip = [xyz[i - 1][q] + u * (xyz[i][q] - xyz[i - 1][q]) for q in range(3)]
                X, Y, Z = ref.pivot(*tip, B, C, machine.l1_mm, machine.l2_mm)
                inside &= (blo - 1e-9 <= B <= bhi + 1e-9 and clo - 1e-9 <= C <= chi + 1e-9
                           and ref._travel_ok(X, Y, Z, ref._limits(machine)))
            end_sing = ref.polar(axis[i]) <= tol
            for b in range(len(B1s)):
                if end_sing:
                    hit = B1s[b] == 0.0 and abs(C1s[b] - c_reg) <= math.pi / 2
                else:
                    hit = (abs(B1s[b] - knots[-1][1]) <= math.radians(1e-6)
                           and abs(C1s[b] - knots[-1][2]) <= math.radians(1e-6))
                out[(i, a, b)] = bool(inside and hit)
                limited += hit and not inside
    return out, limited


def kernel_mask(plan, cl, m):
    xyz = np.ascontiguousarray(cl.xyz[plan.first_point])
    ax = np.ascontiguousarray(cl.axis[plan.first_point])
    lim = np.array([*m.x_mm, *m.y_mm, *m.z_mm], float)
    adm, aoff, _ = admissible_kernel(plan.cands.offsets, plan.cands.b, plan.cands.c, plan.kind.astype(np.int8),
                                     xyz, ax, math.radians(m.singular_tol_deg), m.l1_mm, m.l2_mm, lim,
                                     np.radians(np.array(m.b_deg, float)), np.radians(np.array(m.c_deg, float)))
    K = np.diff(plan.cands.offsets)
    out = {}
    for i in range(1, plan.n_nodes):
        if plan.kind[i] == 0:
            for a in range(K[i - 1]):
                for b in range(K[i]):
                    out[(i, a, b)] = bool(adm[aoff[i] + a * K[i] + b])
    return out


def _path(rng, n):
    """Random cuts: small and large axis turns, passes near and through the pole."""
    xyz, axis = [], []
    x, y, z = 2000.0, 1200.0, 0.0
    a = np.array(ref.axis_of(rng.uniform(2, 60), rng.uniform(-180, 180)))
    for _ in range(n):
        xyz.append((x, y, z))
        axis.append(tuple(a))
        r = rng.random()
        if r < 0.2:
            a = np.array([-a[0], -a[1], a[2]]) + rng.normal(size=3) * rng.choice([1e-7, 1e-3, 0.05])
        elif r < 0.3:
            a = np.array([0.0, 0.0, 1.0]) + rng.normal(size=3) * rng.choice([0.0, 1e-8])
        else:
            a = a + rng.normal(size=3) * rng.choice([0.01, 0.2, 0.8])
        a[2] = abs(a[2]) + 0.05
        a /= np.linalg.norm(a)
        x += rng.uniform(-60, 60)
        y += rng.uniform(-60, 60)
        z += rng.uniform(-20, 20)
    return xyz, axis


@pytest.mark.parametrize("limits", ["esamo", "short_c", "narrow_b", "tight_xyz"])
def test_mask_equals_reference(esamo, limits):
    m = {"esamo": esamo, "short_c": esamo.with_changes(c_deg=(-200.0, 170.0)),
         "narrow_b": esamo.with_changes(b_deg=(12.0, 80.0)),
         "tight_xyz": esamo.with_changes(x_mm=(1500.0, 2500.0), y_mm=(700.0, 1700.0), z_mm=(0.0, 850.0))}[limits]
    rng = np.random.default_rng(["esamo", "short_c", "narrow_b", "tight_xyz"].index(limits))
    seen = {True: 0, False: 0}
    limited = 0
    for trial in range(80):
        xyz, axis = _path(rng, int(rng.integers(2, 6)))
        cl = CLData.from_arrays(xyz, axis)
        try:
            plan = build_plan(cl, m)
        except Exception:
            continue            # a point no pose reaches
        got = kernel_mask(plan, cl, m)
        want, lim = reference_mask(plan, [tuple(p) for p in cl.xyz], [tuple(v) for v in cl.axis], m)
        assert got == want, trial
        limited += lim
        for v in got.values():
            seen[v] += 1
    assert seen[True] > 30 and seen[False] > 30, seen
    # some pair tracks to its end but leaves the limits (C limits rarely: C is monotone on a track
    # clear of the pole, and both ends are candidates)
    assert limits != "narrow_b" or limited > 0


def test_pivot_over_the_z_limit_between_the_points(esamo):
    """A tool axis turning 120 deg in azimuth at 40 deg tilt: its arc passes 25 deg from the pole,
    its arc passes 22.7 deg from the pole, so the pivot (z + L2 cos B) rises 125 mm between the
    points, where it stands at 612.8 mm. A Z limit 100 mm above the ends refuses the pair; 150 mm
    above, it is admissible."""
    xyz = [(2000.0, 1200.0, 0.0), (2010.0, 1200.0, 0.0)]
    axis = [ref.axis_of(40.0, 0.0), ref.axis_of(40.0, 120.0)]
    cl = CLData.from_arrays(xyz, axis)
    z_end = 800.0 * math.cos(math.radians(40.0))
    for dz, want in ((100.0, False), (150.0, True)):
        m = esamo.with_changes(z_mm=(0.0, z_end + dz))
        plan = build_plan(cl, m)
        got = kernel_mask(plan, cl, m)
        ref_mask, limited = reference_mask(plan, [tuple(p) for p in cl.xyz], [tuple(v) for v in cl.axis], m)
        assert got == ref_mask
        # the pair that keeps B positive and turns C by +120 deg
        a = int(np.flatnonzero(plan.cands.b[plan.cands.of(0)] > 0)[0])
        c0 = plan.cands.c[plan.cands.of(0)][a]
        b = int(np.flatnonzero((plan.cands.b[plan.cands.of(1)] > 0)
                               & np.isclose(plan.cands.c[plan.cands.of(1)], c0 + math.radians(120.0)))[0])
        assert got[(1, a, b)] is want
        assert limited == (0 if want else 4)        # both B signs, two C windings each
