"""The beam's tolerance cone near the pole (SPEC 12), against independent oracles: every sequence of
the cone's candidates enumerated, SPEC 9's tracking in plain Python along the chosen axes' slerp,
forward kinematics of the chosen poses, and the optimum without the cone."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import reference as ref
from clirun import run_main
from ref_tracking import track_ref

from laserpose.core.model import CLData
from laserpose.core.program import admissible_pairs, build_plan, cone_plan, optimize
from laserpose.core.summary import summarize
from laserpose.machine import load_machine


def with_cone(machine, deg):
    return machine.with_changes(cut=replace(machine.cut, cone_deg=deg))


def pole_pass(n, tilt_deg=0.3, turn_deg=180.0, length_mm=120.0):
    """A straight cut whose tool axis stays ``tilt_deg`` from the pole while its azimuth turns by
    ``turn_deg``: C must follow the azimuth (114 deg/s at 0.3 deg) unless the beam may tilt."""
    t = np.linspace(0.0, 1.0, n)
    xyz = np.column_stack([1000.0 + length_mm * t, np.full(n, 1000.0), np.full(n, 100.0)])
    psi = np.radians(turn_deg * t)
    b = math.radians(tilt_deg)
    axis = np.column_stack([math.sin(b) * np.cos(psi), math.sin(b) * np.sin(psi), np.full(n, math.cos(b))])
    return CLData.from_arrays(xyz, axis)


def noisy_flat(n, rng, lo=0.01, hi=0.3, length_mm=200.0):
    """A flat line with CAM noise in its vertical tool axis: tilts of lo-hi deg at random azimuths."""
    t = np.linspace(0.0, 1.0, n)
    xyz = np.column_stack([1500.0 + length_mm * t, np.full(n, 1200.0), np.full(n, 80.0)])
    tilt = np.radians(rng.uniform(lo, hi, n))
    psi = rng.uniform(0.0, 2.0 * np.pi, n)
    axis = np.column_stack([np.sin(tilt) * np.cos(psi), np.sin(tilt) * np.sin(psi), np.cos(tilt)])
    return CLData.from_arrays(xyz, axis)


def angle(a, b):
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def c_travel(res):
    return float(np.abs(np.diff(res.C)).sum())


# ----------------------------------------------------------------------------------------------
# The candidates

def test_candidates_are_the_spec_12_axes(esamo_strict):
    """Every candidate of a cone point reaches the CL point (forward kinematics) with an axis within
    delta of the nominal; the nominal candidates come first and are SPEC 2's; the meridian axes of
    the 15 deg grid are there where their circle passes within delta, the pole where it lies within
    delta, and two rings of 8."""
    m = with_cone(esamo_strict, 0.5)
    rng = np.random.default_rng(7)
    cl = noisy_flat(12, rng, 0.05, 1.2)
    plan = build_plan(cl, m)
    cp = cone_plan(plan, cl, m)
    delta = math.radians(0.5)
    beta = np.arctan2(np.hypot(plan.axis[:, 0], plan.axis[:, 1]), plan.axis[:, 2])
    assert np.array_equal(cp.cone.node, beta <= delta + math.radians(1.0))
    for i in range(plan.n_nodes):
        nom, s = plan.cands.of(i), cp.cands.of(i)
        k0 = nom.stop - nom.start
        assert np.array_equal(cp.cands.b[s][:k0], plan.cands.b[nom])
        assert np.array_equal(cp.cands.c[s][:k0], plan.cands.c[nom])
        assert (cp.cone.aid[s][:k0] == 0).all()
        B, C = cp.cands.b[s], cp.cands.c[s]
        tip, ax = zip(*(ref.forward_tip_axis(x, y, z, b, c, m.l1_mm, m.l2_mm)
                        for x, y, z, b, c in zip(cp.cands.x[s], cp.cands.y[s], cp.cands.z[s], B, C)))
        np.testing.assert_allclose(np.array(tip), np.broadcast_to(plan.xyz[i], (len(B), 3)), atol=1e-6)
        ax = np.array(ax)
        tilt = angle(ax, np.broadcast_to(plan.axis[i], ax.shape))
        assert tilt.max() <= delta * (1 + 1e-9) + 1e-12
        np.testing.assert_allclose(cp.cone.cax[s][k0:], ax[k0:], atol=1e-15)
        if not cp.cone.node[i]:
            assert len(B) == k0
            continue
        aids = set(cp.cone.aid[s].tolist())
        # rings of 8 at delta / 2 and delta (those reaching the point: all, on this part)
        ring_tilts = np.sort(np.unique(np.round(np.degrees(tilt[k0:]), 9)))
        assert np.isclose(ring_tilts[-1], 0.5)
        assert np.any(np.isclose(np.degrees(tilt), 0.25))
        # the meridians of the grid within delta: C constant on them, so C is a multiple of 15 deg
        # for the regular poses of those axes
        a = plan.axis[i]
        for phi in np.radians(np.arange(0, 180, 15)):
            dist = math.asin(min(1.0, abs(-a[0] * math.sin(phi) + a[1] * math.cos(phi))))
            on = np.isclose(np.mod(C - phi, np.pi), 0, atol=1e-9) | np.isclose(np.mod(C - phi, np.pi), np.pi,
                                                                              atol=1e-9)
            b_on = abs(math.atan2(a[0] * math.cos(phi) + a[1] * math.sin(phi), a[2]))
            if dist <= delta and b_on > math.radians(m.singular_tol_deg):
                assert np.any(on & (B != 0.0)), (i, math.degrees(phi))
            elif dist <= delta:     # the circle's nearest axis is the pole: the pole takes its C
                assert np.any(on & (B == 0.0)), (i, math.degrees(phi))
        has_pole = np.any((B == 0.0) & (cp.cone.aid[s] != 0))
        assert has_pole == (beta[i] <= delta and not plan.cands.singular[i])
        assert len(aids) >= 1 + 16


# ----------------------------------------------------------------------------------------------
# Admissibility along the chosen axes' slerp

def _slerp(a0, a1, u):
    a0, a1 = np.asarray(a0), np.asarray(a1)
    th = math.atan2(np.linalg.norm(np.cross(a0, a1)), float(a0 @ a1))
    if th < 1e-9:
        v = a0 + u * (a1 - a0)
        return v / np.linalg.norm(v)
    return (math.sin((1 - u) * th) * a0 + math.sin(u * th) * a1) / math.sin(th)


def reference_pair(cp, m, i, a, b):
    """SPEC 9 and 12 for the pair (candidate a of node i-1, candidate b of node i), in plain Python:
    tracked along slerp of the two candidates' own axes, inside every limit, hitting b, and that
    slerp within delta of the nominal one at u = k/32; None for an exact tie of the track's branch."""
    s0, s1 = cp.cands.of(i - 1), cp.cands.of(i)
    B0, C0 = float(cp.cands.b[s0][a]), float(cp.cands.c[s0][a])
    B1, C1 = float(cp.cands.b[s1][b]), float(cp.cands.c[s1][b])
    a0 = tuple(cp.cone.cax[s0][a])
    a1 = tuple(cp.cone.cax[s1][b])
    delta = cp.cone.delta
    if cp.cone.aid[s0][a] or cp.cone.aid[s1][b]:
        for k in range(33):
            g = angle(_slerp(a0, a1, k / 32), _slerp(cp.axis[i - 1], cp.axis[i], k / 32))[0]
            if g > delta + 1e-12:
                return False
    tol = math.radians(m.singular_tol_deg)
    if B0 == 0.0 and a0 == (0.0, 0.0, 1.0) and ref.polar(a1) > tol:
        # from the pole both branches of a1's azimuth cost the same |dB|: where their |dC| tie too
        # (C0 90 deg from both, as grid meridians are), SPEC 4's canonical order decides in exact
        # arithmetic and rounding in either implementation: no test of that pair
        d = [abs((C0 - c + math.pi) % (2 * math.pi) - math.pi)
             for c in (math.atan2(a1[1], a1[0]), math.atan2(-a1[1], -a1[0]))]
        if abs(d[0] - d[1]) < 1e-9:
            return None
    knots, c_reg, jump = track_ref(a0, a1, B0, C0, tol)
    if jump:
        return False
    lim = ref._limits(m)
    for u, B, C in knots:
        tip = [cp.xyz[i - 1][q] + u * (cp.xyz[i][q] - cp.xyz[i - 1][q]) for q in range(3)]
        X, Y, Z = ref.pivot(*tip, B, C, m.l1_mm, m.l2_mm)
        if not (lim["b"][0] - 1e-9 <= B <= lim["b"][1] + 1e-9 and lim["c"][0] - 1e-9 <= C <= lim["c"][1] + 1e-9
                and ref._travel_ok(X, Y, Z, lim)):
            return False
    if ref.polar(a1) <= tol:
        return B1 == 0.0 and abs(C1 - c_reg) <= math.pi / 2
    return abs(B1 - knots[-1][1]) <= math.radians(1e-6) and abs(C1 - knots[-1][2]) <= math.radians(1e-6)


def test_cone_test_is_the_sampled_gap():
    """The kernels' cone test (its bound and its shortcuts past atan2) answers as the sampled gap of
    :func:`slerp_gap` at u = k/32 against delta + 1e-12, on near-pole pairs built to lie at the
    cone's edge: ends at delta exactly (the outer ring), midpoints pushed out by the arcs' bend,
    nominal arcs from 0 to 6 deg, and ends off the cone."""
    from laserpose.core.cone import SLERP_SAMPLES, _nominal_samples, _within_cone, slerp_gap
    rng = np.random.default_rng(25)

    def unit(v):
        return v / np.linalg.norm(v)

    def tilt(n, ang, w=None):
        """An axis at angle ``ang`` from n, towards w (projected on n's tangent plane), else at a
        random azimuth about n."""
        if w is not None:
            e = unit(w - (w @ n) * n)
            return math.cos(ang) * n + math.sin(ang) * e
        e = unit(np.cross(n, rng.normal(size=3)))
        f = np.cross(n, e)
        p = rng.uniform(0, 2 * np.pi)
        return math.cos(ang) * n + math.sin(ang) * (math.cos(p) * e + math.sin(p) * f)

    counts = {True: 0, False: 0}
    ns = np.empty((SLERP_SAMPLES + 1, 3))
    for k in range(8000):
        delta = math.radians(rng.choice([0.1, 0.5, 2.0]))
        n0 = tilt(np.array([0.0, 0.0, 1.0]), math.radians(rng.uniform(0, 1.5)))
        n1 = tilt(n0, math.radians(rng.choice([0.0, 1e-9, 0.01, 0.5, 3.0, 6.0]) * rng.uniform(0.5, 1.0)))
        if k % 2:
            # the ends at delta exactly, inside, or just past it, at random azimuths
            r0, r1 = (delta * rng.choice([1.0, 1.0 - 1e-13, 1.0 + 1e-13, rng.uniform(0, 1), 1.02]) for _ in range(2))
            a0, a1 = tilt(n0, r0), tilt(n1, r1)
        else:
            # both ends just inside, tilted the same way: the arcs' bend decides the middle
            r = delta * (1.0 - rng.choice([1e-3, 1e-4, 1e-5, 1e-6]) * rng.uniform(0.0, 2.0))
            w = rng.normal(size=3)
            a0, a1 = tilt(n0, r, w), tilt(n1, r, w)
        tn = _nominal_samples(n0, n1, ns)
        got = _within_cone(a0, a1, n0, n1, tn, ns, delta, 2.0 * math.sin(0.5 * delta * (1.0 - 1e-9)))
        want = slerp_gap(a0, a1, n0, n1, SLERP_SAMPLES, delta + 1e-12) <= delta + 1e-12
        assert got == want, (k, a0, a1, n0, n1, delta)
        counts[bool(want)] += 1
    assert min(counts.values()) > 1500, counts


@pytest.mark.parametrize("seed", [1, 2])
def test_cone_mask_equals_reference(esamo_strict, seed):
    """The compiled mask of a cone plan against the plain-Python reference, on pairs drawn at random
    (and every pair of nominal candidates), over passes near and through the pole."""
    m = with_cone(esamo_strict, 0.5)
    rng = np.random.default_rng(seed)
    cl = pole_pass(5, tilt_deg=0.3, turn_deg=150.0, length_mm=3.0) if seed == 1 else noisy_flat(4, rng, 0.0, 0.6,
                                                                                                 length_mm=2.0)
    plan = build_plan(cl, m)
    cp = cone_plan(plan, cl, m)
    adm, aoff = admissible_pairs(cp, m)
    K = np.diff(cp.cands.offsets)
    seen = 0
    for i in range(1, cp.n_nodes):
        pairs = {(a, b) for a in range(K[i - 1]) for b in range(K[i])
                 if cp.cone.aid[cp.cands.offsets[i - 1] + a] == 0 and cp.cone.aid[cp.cands.offsets[i] + b] == 0}
        pairs |= {(int(rng.integers(K[i - 1])), int(rng.integers(K[i]))) for _ in range(150)}
        # the pairs that keep C on one meridian (the pole pass), drawn where they are
        same_c = [(a, b) for a in range(K[i - 1]) for b in range(K[i])
                  if abs(cp.cands.c[cp.cands.offsets[i - 1] + a] - cp.cands.c[cp.cands.offsets[i] + b]) < 1e-9]
        pairs |= {same_c[q] for q in rng.choice(len(same_c), size=min(60, len(same_c)), replace=False)}
        # from the pole (its tracks have a closed form of their own) and into it
        o0, o1 = cp.cands.offsets[i - 1], cp.cands.offsets[i]
        pole0 = [a for a in range(K[i - 1]) if cp.cands.b[o0 + a] == 0.0 and cp.cone.cax[o0 + a][2] == 1.0]
        pole1 = [b for b in range(K[i]) if cp.cands.b[o1 + b] == 0.0 and cp.cone.cax[o1 + b][2] == 1.0]
        pairs |= {(a, int(b)) for a in pole0 for b in rng.choice(K[i], size=min(25, K[i]), replace=False)}
        pairs |= {(a, b) for a in pole0 for b in pole1}
        pairs |= {(int(a), b) for b in pole1 for a in rng.choice(K[i - 1], size=min(10, K[i - 1]), replace=False)}
        for a, b in sorted(pairs):
            want = reference_pair(cp, m, i, a, b)
            if want is None:
                continue
            got = bool(adm[aoff[i] + a * K[i] + b])
            assert got == want, (i, a, b)
            seen += want
    assert seen > 50


# ----------------------------------------------------------------------------------------------
# The optimum: every sequence of the cone's candidates

def brute_force_energy(cp, m, adm, aoff, mode="absolute"):
    """The least W_total over every sequence of the cone's candidates of a one-contour path (every
    node a cutting segment from the one before), enumerated in numpy: for each candidate of node 0,
    the totals of all sequences at once; energies by reference.segment (plain Python)."""
    dyn = ref.Dyn(m)
    n = cp.n_nodes
    K = np.diff(cp.cands.offsets)
    E, W, OK = [None], [None], [None]
    for i in range(1, n):
        s0, s1 = cp.cands.of(i - 1), cp.cands.of(i)
        d2 = float(np.sum(((cp.xyz[i] - cp.xyz[i - 1]) / 1000.0) ** 2))
        e = np.empty((K[i - 1], K[i]))
        w = np.empty_like(e)
        ok = np.empty(e.shape, bool)
        for a in range(K[i - 1]):
            for b in range(K[i]):
                r = ref.segment(d2, cp.cands.b[s1][b] - cp.cands.b[s0][a], cp.cands.c[s1][b] - cp.cands.c[s0][a],
                                dyn.F, dyn)
                e[a, b], w[a, b] = r["E"], r["Wf"]
                ok[a, b] = r["feasible"] and adm[aoff[i] + a * K[i] + b]
        E.append(e)
        W.append(np.where(ok, w, np.inf))
        OK.append(ok)

    def kap(x):
        return ref_kappa(x, mode)

    best = math.inf
    for a0 in range(K[0]):
        # tot[..., b]: every sequence (a0, ..., b) so far; last: the kinetic energy of its last segment
        tot = kap(E[1][a0]) + W[1][a0]
        last = E[1][a0]
        for i in range(2, n):
            tot = tot[..., None] + kap(E[i] - last[..., None]) + W[i]
            last = np.broadcast_to(E[i], tot.shape)
        tot = tot + kap(-last)
        best = min(best, float(np.min(tot)))
    return best


def ref_kappa(x, mode):
    x = np.asarray(x, float)
    if mode == "absolute":
        return np.abs(x)
    if mode == "positive":
        return np.maximum(x, 0.0)
    return x


@pytest.mark.parametrize("n, mode, kind", [(3, "absolute", "pass"), (4, "absolute", "noise"),
                                           (3, "positive", "noise"), (4, "signed", "pass")])
def test_global_equals_brute_force(esamo_strict, n, mode, kind):
    """``global`` over the cone's candidates equals the least W_total of every sequence of them."""
    m = with_cone(esamo_strict, 0.5)
    rng = np.random.default_rng(n)
    cl = pole_pass(n, 0.3, 40.0, length_mm=0.6) if kind == "pass" else noisy_flat(n, rng, 0.01, 0.4, length_mm=1.0)
    res = optimize(cl, m, "global", mode)
    cp = res.plan
    assert cp.cone is not None and cp.cone.node.all()
    adm, aoff = admissible_pairs(cp, m)
    want = brute_force_energy(cp, m, adm, aoff, mode)
    got = float(res.energy.sum())
    assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    # and never more than without the cone
    plain = optimize(cl, esamo_strict, "global", mode)
    assert got <= float(plain.energy.sum()) * (1 + 1e-9) + 1e-12


def test_zero_cone_is_todays_optimum(esamo_strict, esamo):
    """delta = 0 is the CAM's axis: the same choice and energy, bit for bit; so is a cone that opens
    nowhere (every axis more than delta + 1 deg from the pole)."""
    rng = np.random.default_rng(3)
    for cl in (noisy_flat(40, rng), pole_pass(30)):
        for m in (esamo_strict, esamo):
            a = optimize(cl, m)
            b = optimize(cl, with_cone(m, 0.0))
            assert np.array_equal(a.choice, b.choice) and np.array_equal(a.energy, b.energy)
            assert b.nominal_axis is None
    t = np.linspace(0, 1, 30)
    tilt = np.radians(20 + 5 * t)
    axis = np.column_stack([np.sin(tilt) * np.cos(3 * t), np.sin(tilt) * np.sin(3 * t), np.cos(tilt)])
    cl = CLData.from_arrays(np.column_stack([1000 + 50 * t, 1000 + 20 * t, 100 + 0 * t]), axis)
    a = optimize(cl, esamo_strict)
    b = optimize(cl, with_cone(esamo_strict, 2.0))
    assert b.plan.cone is None and b.nominal_axis is None
    assert np.array_equal(a.B, b.B) and np.array_equal(a.C, b.C) and np.array_equal(a.energy, b.energy)


# ----------------------------------------------------------------------------------------------
# Near the pole

def test_pole_pass_goes_through_the_pole_with_c_still(esamo_strict):
    """Axis 0.3 deg from the pole, azimuth turning half a round over 121 points: without the cone C
    follows the azimuth (180 deg); with a cone of 0.5 deg the optimum passes through the pole (B
    changes sign) with C nearly still, at a fraction of the energy and time."""
    cl = pole_pass(121)
    plain = optimize(cl, esamo_strict)
    cone = optimize(cl, with_cone(esamo_strict, 0.5))
    e0, e1 = float(plain.energy.sum()), float(cone.energy.sum())
    assert c_travel(plain) > 170.0
    assert c_travel(cone) < 1.0
    assert e1 <= 0.2 * e0
    assert float(cone.time.sum()) < float(plain.time.sum())
    assert np.degrees(np.abs(cone.wc).max()) < 5.0
    assert cone.B.min() < -0.1 and cone.B.max() > 0.1          # through the pole
    s = summarize(cone)
    assert s["cone_deg"] == 0.5 and s["cone_points"] == 121
    assert 0.0 < s["max_beam_tilt_deg"] <= 0.5 + 1e-9


def test_noisy_flat_line(esamo_strict):
    """A flat line whose vertical axis carries CAM noise (0.01-0.3 deg at random azimuths): C spins
    without the cone; with 0.5 deg it stands nearly still (at least 80 % less energy and C travel)."""
    cl = noisy_flat(200, np.random.default_rng(11))
    plain = optimize(cl, esamo_strict)
    cone = optimize(cl, with_cone(esamo_strict, 0.5))
    assert float(cone.energy.sum()) <= 0.2 * float(plain.energy.sum())
    assert c_travel(cone) <= 0.2 * c_travel(plain)
    assert float(cone.time.sum()) <= float(plain.time.sum())


def test_used_axes_within_the_cone_by_forward_kinematics(esamo_strict):
    """Every chosen pose puts the tip on its CL point and the beam within delta of its CL axis,
    by forward kinematics of the result's X Y Z B C (not the solver's own axes)."""
    rng = np.random.default_rng(5)
    for delta in (0.2, 0.5, 2.0):
        cl = noisy_flat(60, rng, 0.0, delta + 1.2)
        res = optimize(cl, with_cone(esamo_strict, delta))
        tip, ax = zip(*(ref.forward_tip_axis(*q, esamo_strict.l1_mm, esamo_strict.l2_mm)
                        for q in zip(res.X, res.Y, res.Z, np.radians(res.B), np.radians(res.C))))
        np.testing.assert_allclose(np.array(tip), cl.xyz, atol=1e-6)
        tilt = np.degrees(angle(np.array(ax), cl.axis))
        assert tilt.max() <= delta + 1e-9
        np.testing.assert_allclose(np.array(ax), res.cl.axis, atol=1e-12)   # the used axes are the poses'
        assert np.array_equal(res.nominal_axis, cl.axis)
        assert summarize(res)["max_beam_tilt_deg"] == pytest.approx(tilt.max(), abs=1e-9)


# ----------------------------------------------------------------------------------------------
# The command line

def _write_csv(path, cl):
    np.savetxt(path, np.c_[cl.xyz, cl.axis], delimiter=",", header="x,y,z,i,j,k", comments="", fmt="%.15g")


def test_cli_optimize_and_verify_with_cone(capsys, tmp_path):
    """``optimize --cone`` writes a program that ``verify --cone`` passes (exit 0); without the cone,
    or with a smaller one, verify finds the tilted beam and exits 3 naming a line."""
    cl = pole_pass(61)
    src = tmp_path / "pole.csv"
    _write_csv(src, cl)
    nc, js = tmp_path / "p.ngc", tmp_path / "s.json"
    code, out, err = run_main(capsys, "optimize", src, "--cone", "0.5", "--nc", nc, "--summary-json", js)
    assert code == 0, err
    s = json.loads(js.read_text())
    assert s["cone_deg"] == 0.5 and s["cone_points"] == 61 and 0 < s["max_beam_tilt_deg"] <= 0.5
    code, out, err = run_main(capsys, "verify", nc, src, "--cone", "0.5")
    assert code == 0, out + err
    assert "beam tilt" in out
    code, out, err = run_main(capsys, "verify", nc, src)
    assert code == 3
    code, out, err = run_main(capsys, "verify", nc, src, "--cone", "0.1")
    assert code == 3 and "line " in err and "cone of 0.1 deg" in err
    code, out, err = run_main(capsys, "optimize", src, "--summary-json", js)
    assert code == 0
    s = json.loads(js.read_text())
    assert s["cone_deg"] == 0.0 and s["cone_points"] == 0 and s["max_beam_tilt_deg"] == 0.0


def test_compare_and_report_with_cone(capsys, tmp_path):
    """``compare --cone`` prints global with and without the cone (energy, C travel, peak omega_C,
    time; the numbers of the two runs' summaries) and the report plots the beam's tilt; without a
    cone neither appears."""
    import re
    cl = pole_pass(41)
    src = tmp_path / "pole.csv"
    _write_csv(src, cl)
    rep = tmp_path / "r.html"
    code, out, err = run_main(capsys, "compare", src, "--cone", "0.5", "--report", rep)
    assert code == 0, err
    rows = {}
    for line in out.splitlines()[out.splitlines().index(next(s for s in out.splitlines() if "without cone" in s)):]:
        m = re.match(r"(total energy \[J\]|C travel \[deg\]|peak \|omega_C\| \[deg/s\]|cycle time \[s\])\s+(\S+)\s+(\S+)",
                     line)
        if m:
            rows[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    assert len(rows) == 4, out
    m = with_cone(load_machine("esamo-2545"), 0.5)
    plain, cone = summarize(optimize(cl, with_cone(m, 0.0))), summarize(optimize(cl, m))
    for label, key in (("total energy [J]", "total_energy_j"), ("C travel [deg]", "c_travel_deg"),
                       ("peak |omega_C| [deg/s]", "max_omega_c_deg_s"), ("cycle time [s]", "cycle_time_s")):
        assert rows[label] == (pytest.approx(plain[key], abs=1e-3), pytest.approx(cone[key], abs=1e-3)), label
    assert rows["total energy [J]"][1] <= 0.2 * rows["total energy [J]"][0]
    assert rows["C travel [deg]"][1] <= 0.2 * rows["C travel [deg]"][0]
    assert 'id="fig-tilt"' in rep.read_text()
    code, out, err = run_main(capsys, "compare", src, "--report", rep)
    assert code == 0 and "without cone" not in out and 'id="fig-tilt"' not in rep.read_text()


def test_cli_estimate_with_cone_measures_from_the_reached_axes(capsys, tmp_path):
    """``estimate PROGRAM CL --cone`` measures the planned (blended) path against the tool axes the
    blocks reach, as ``verify --cone`` does: the beam's tilt within the cone is no deviation. The
    oracle: the planned path's deviation from the axes of the axes CSV's B and C (eq 6, no block
    matching); without the cone the tilt itself is counted."""
    import re

    from laserpose.api import estimate
    from laserpose.nc.parser import read_nc
    from laserpose.nc.planner import plan_on_path
    cl = pole_pass(61)
    src = tmp_path / "pole.csv"
    _write_csv(src, cl)
    nc, js, ax = tmp_path / "p.ngc", tmp_path / "s.json", tmp_path / "a.csv"
    code, out, err = run_main(capsys, "optimize", src, "--cone", "0.5", "--nc", nc, "--summary-json", js,
                              "--axes-csv", ax)
    assert code == 0, err
    tilt = json.loads(js.read_text())["max_beam_tilt_deg"]
    assert 0.25 < tilt <= 0.5
    m = load_machine("esamo-2545")
    t = np.genfromtxt(ax, delimiter=",", names=True)
    b, c = np.radians(m.b_direction * t["b_deg"]), np.radians(m.c_direction * t["c_deg"])
    used = np.column_stack([np.sin(b) * np.cos(c), np.sin(b) * np.sin(c), np.cos(b)])
    assert angle(used, cl.axis).max() == pytest.approx(math.radians(tilt), abs=1e-9)
    prog = read_nc(str(nc), laser_on=m.nc.laser_on, laser_off=m.nc.laser_off)
    _, dev, _, _ = plan_on_path(prog, m, replace(cl, axis=used), m.nc.output)
    oracle = dev["max_axis_deviation_deg"]
    assert oracle < 0.01            # the blended path keeps to the blocks' own axes

    def printed(*extra):
        code, out, err = run_main(capsys, "estimate", nc, src, *extra)
        assert code == 0, err
        g = re.search(r"planned deviation, laser on: tip (\S+) mm \(line \d+\), axis (\S+) deg", out)
        return float(g.group(1)), float(g.group(2)), out

    tip, axis_dev, out = printed("--cone", "0.5")
    assert axis_dev == pytest.approx(oracle, abs=1e-4) and "(cone 0.5 deg, SPEC 12" in out
    assert tip == pytest.approx(dev["max_tip_deviation_mm"], abs=1e-4)
    got = estimate(str(nc), with_cone(m, 0.5), cl)
    # (the program's B, C words have 5 decimals: its axes are the CSV's within 1e-5 deg)
    assert got["max_axis_deviation_deg"] == pytest.approx(oracle, abs=2e-5)
    assert got["max_tip_deviation_mm"] == pytest.approx(dev["max_tip_deviation_mm"], abs=1e-4)
    # without the cone the CL axes are the reference: the tilt is counted
    _, axis_plain, out = printed()
    assert axis_plain == pytest.approx(tilt, abs=2e-3) and "SPEC 12" not in out
    assert estimate(str(nc), m, cl)["max_axis_deviation_deg"] == pytest.approx(tilt, abs=1e-3)
