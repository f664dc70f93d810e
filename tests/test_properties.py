"""Property-based tests of the invariants of SPEC sections 2-4 and 8 (hypothesis).

* forward(inverse(p)) reproduces every CL point and tool axis (singular ones within
  ``singular_tol_deg``); the candidate set is exactly the one SPEC 2 defines, in canonical order;
* every candidate and every chosen pose lies inside its limits;
* ``global`` <= ``local`` and <= every feasible candidate sequence (brute force on small
  programs, random sequences on larger ones), and equals the brute-force minimum;
* the kernel's total, the evaluation, an independent SPEC-3 reference and the summary agree:
  totals are sums of point energies;
* the optimal energy does not depend on the order in which candidates are listed.

The reference here (``ref_energy``) is written from the SPEC, vectorised over many candidate
sequences, and shares no code with ``laserpose.core.energy``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from laserpose.core.energy import CUT, KINETIC_MODES, Dynamics, evaluate
from laserpose.core.kinematics import forward
from laserpose.core.model import CLData
from laserpose.core.program import build_plan, choose, optimize, result_of
from laserpose.core.solver import global_kernel
from laserpose.core.summary import summarize
from laserpose.errors import InfeasibleError, InputError
from laserpose.machine import CutSettings, load_machine

ESAMO = load_machine("esamo-2545").with_changes(cut=CutSettings(allow_swings=True))   # the paper's model
MACHINES = {
    "esamo": ESAMO,
    # Kinetic energy outweighs friction: the pair state of the exact method matters.
    "heavy": ESAMO.with_changes(inertia_b_kgm2=4.0, inertia_c_kgm2=12.0, torque_b_max_nm=0.3,
                                torque_c_max_nm=0.3, k_e_b_nms=0.01, k_e_c_nms=0.01),
    # M_max / k_E = 1 rad/s < F / k_dl = 2 rad/s: fast turns are infeasible.
    "weak": ESAMO.with_changes(torque_b_max_nm=0.8, k_e_b_nms=0.8, torque_c_max_nm=1.8, k_e_c_nms=1.8),
    # Narrower limits, a separate rapid feed: limits prune candidates, rapid moves cost differently.
    "narrow": ESAMO.with_changes(b_deg=(-100.0, 120.0), c_deg=(-250.0, 300.0), rapid_mm_min=30000.0),
}
ANGLE_TOL = 1e-9
TRAVEL_TOL = 1e-6
REL = 1e-9

SETTINGS = settings(max_examples=50, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# ----------------------------------------------------------------------------------------------
# Strategies: CL programs inside the ESAMO-2545 work space

@st.composite
def axes(draw, max_polar=60.0):
    kind = draw(st.sampled_from(["free", "free", "free", "vertical", "near-vertical", "j0"]))
    if kind == "vertical":
        return (0.0, 0.0, 1.0)
    if kind == "near-vertical":
        theta = math.radians(draw(st.floats(0.0, 0.0009)))        # inside singular_tol_deg = 0.001
    else:
        theta = math.radians(draw(st.floats(0.5, max_polar)))
    if kind == "j0":
        phi = draw(st.sampled_from([0.0, math.pi]))
        return (math.sin(theta) * (1.0 if phi == 0.0 else -1.0), 0.0, math.cos(theta))
    phi = math.radians(draw(st.one_of(st.floats(-180.0, 180.0), st.sampled_from([-180.0, -90.0, 0.0, 90.0]))))
    return (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta))


@st.composite
def points(draw):
    return (draw(st.floats(1300.0, 3200.0)), draw(st.floats(1100.0, 1400.0)), draw(st.floats(0.0, 150.0)))


@st.composite
def programs(draw, max_points=7, contours=True):
    """(xyz, axis, contour): consecutive repeats, rotations on the spot, contours and via points."""
    n = draw(st.integers(1, max_points))
    xyz, ax = [draw(points())], [draw(axes())]
    for _ in range(n - 1):
        move = draw(st.sampled_from(["step", "step", "step", "repeat", "rotate", "jump"]))
        if move == "repeat":
            xyz.append(xyz[-1])
            ax.append(ax[-1])
        elif move == "rotate":
            xyz.append(xyz[-1])
            ax.append(draw(axes()))
        elif move == "jump":
            xyz.append(draw(points()))
            ax.append(draw(axes()))
        else:
            x, y, z = xyz[-1]
            d = draw(st.floats(0.5, 40.0))
            a = draw(st.floats(0.0, 2 * math.pi))
            xyz.append((min(max(x + d * math.cos(a), 1300.0), 3200.0),
                        min(max(y + d * math.sin(a), 1100.0), 1400.0), z))
            ax.append(draw(axes()) if draw(st.booleans()) else ax[-1])
    contour = [0] * n
    if contours and n > 1:
        k = 0
        for p in range(1, n):
            r = draw(st.sampled_from(["same", "same", "same", "next", "via"]))
            if r == "next":
                k += 1
                contour[p] = k
            elif r == "via":
                contour[p] = -1
            else:
                contour[p] = k if contour[p - 1] >= 0 else (k := k + 1)
        if contour[0] < 0:
            contour[0] = 0
        # labels must be numbered in order of first appearance and contiguous
        seen, relabel = {}, []
        for c in contour:
            if c < 0:
                relabel.append(-1)
                continue
            if c not in seen:
                seen[c] = len(seen)
            relabel.append(seen[c])
        contour = relabel
    return np.array(xyz, dtype=float), np.array(ax, dtype=float), np.array(contour, dtype=np.int64)


def make_cl(prog):
    xyz, ax, contour = prog
    return CLData.from_arrays(xyz, ax, contour)


# ----------------------------------------------------------------------------------------------
# Independent reference: candidates (SPEC 2) and energy (SPEC 3, 8)

def ref_regular_candidates(p, a, m):
    """Candidates of a regular CL point by SPEC 2, canonical order: list of (B, C, X, Y, Z)."""
    i, j, k = a
    beta = math.atan2(math.hypot(i, j), k)
    b_lo, b_hi = map(math.radians, m.b_deg)
    c_lo, c_hi = map(math.radians, m.c_deg)
    out = []
    for B in (beta, -beta):
        if not (b_lo - ANGLE_TOL <= B <= b_hi + ANGLE_TOL):
            continue
        sb = math.sin(B)
        c0 = math.atan2(j / sb, i / sb)
        cs = []
        for mm in range(-10, 11):
            C = c0 + 2 * math.pi * mm
            if c_lo - ANGLE_TOL <= C <= c_hi + ANGLE_TOL:
                cs.append(C)
        for C in sorted(cs):
            X = p[0] + m.l2_mm * sb * math.cos(C) + m.l1_mm * math.sin(C)
            Y = p[1] + m.l2_mm * sb * math.sin(C) - m.l1_mm * math.cos(C)
            Z = p[2] + m.l2_mm * math.cos(B)
            ok = all(lo - TRAVEL_TOL <= v <= hi + TRAVEL_TOL
                     for v, (lo, hi) in zip((X, Y, Z), (m.x_mm, m.y_mm, m.z_mm)))
            if ok:
                out.append((B, C, X, Y, Z))
    return out


def kappa(de, mode):
    if mode == "absolute":
        return np.abs(de)
    if mode == "positive":
        return np.maximum(de, 0.0)
    return de


def ref_nodes(cl: CLData, m):
    """Nodes by SPEC 2 (consecutive identical points of one contour or via run merged), with the
    arriving segment's kind, squared tip-path length (m^2) and feed (m/s)."""
    pts = np.concatenate([cl.xyz, cl.axis], axis=1)
    first = [0]
    for p in range(1, cl.n):
        if not (np.all(pts[p] == pts[p - 1]) and cl.contour[p] == cl.contour[p - 1]):
            first.append(p)
    first = np.array(first)
    con = cl.contour[first]
    kind = np.ones(len(first), dtype=np.int8)
    kind[1:] = np.where((con[1:] == con[:-1]) & (con[1:] >= 0), 0, 1)
    d2 = np.zeros(len(first))
    d2[1:] = np.sum((np.diff(cl.xyz[first], axis=0) / 1000.0) ** 2, axis=1)
    feed = np.where(kind == 0, m.feed_mm_min, m.rapid_mm_min) / 60000.0
    return first, kind, d2, feed


def ref_energy(kind, d2, feed, B, C, m, mode):
    """Per-node energies (S, n), times (S, n) and feasibility (S,) of S sequences of angles (rad)."""
    B = np.atleast_2d(B)
    C = np.atleast_2d(C)
    S, n = B.shape
    kdl = m.k_dl_mm_per_rad / 1000.0
    jb, jc = m.inertia_b_kgm2, m.inertia_c_kgm2
    energy = np.zeros((S, n))
    time = np.zeros((S, n))
    feasible = np.ones(S, dtype=bool)
    if n == 1:
        return energy, time, feasible
    db = np.diff(B, axis=1)
    dc = np.diff(C, axis=1)
    L = np.sqrt(d2[1:] + kdl ** 2 * (db ** 2 + dc ** 2))
    F = feed[1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        wb = np.where(L > 0, F * db / L, 0.0)
        wc = np.where(L > 0, F * dc / L, 0.0)
    E = 0.5 * jb * wb ** 2 + 0.5 * jc * wc ** 2
    tb = m.torque_b_max_nm - m.k_e_b_nms * np.abs(wb)
    tc = m.torque_c_max_nm - m.k_e_c_nms * np.abs(wc)
    feasible = np.all((tb >= 0) & (tc >= 0), axis=1)
    Wf = tb * np.abs(db) + tc * np.abs(dc)
    cut = kind[1:] == CUT
    e_in = np.zeros((S, n))
    e_in[:, 1:] = np.where(cut, E, 0.0)          # E of the cutting segment arriving at node
    e_out = np.zeros((S, n))
    e_out[:, :-1] = e_in[:, 1:]                  # E of the cutting segment leaving node
    energy += kappa(e_out - e_in, mode)
    energy[:, 1:] += Wf
    energy[:, 1:] += np.where(cut, 0.0, kappa(E, mode) + kappa(-E, mode))
    time[:, 1:] = L / F
    return energy, time, feasible


def all_sequences(offsets, limit):
    counts = np.diff(offsets)
    if np.prod(counts.astype(float)) > limit:
        return None
    return np.array(list(itertools.product(*[range(c) for c in counts])), dtype=np.int64).reshape(-1, len(counts))


def angles_of(plan, seqs):
    idx = plan.cands.offsets[:-1][None, :] + seqs
    return plan.cands.b[idx], plan.cands.c[idx]


def plan_or_reject(cl, m):
    try:
        return build_plan(cl, m)
    except InputError:
        # the generators stay inside the work space; only the narrow machine refuses points
        assume(False)


# ----------------------------------------------------------------------------------------------
# Kinematics

@SETTINGS
@given(prog=programs(max_points=6), mname=st.sampled_from(["esamo", "narrow"]))
def test_forward_of_inverse_round_trip(prog, mname):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    cands = plan.cands
    assert cands.counts.min() >= 1
    for node, p in enumerate(plan.first_point):
        sl = cands.of(node)
        tip, axis = forward(cands.x[sl], cands.y[sl], cands.z[sl], cands.b[sl], cands.c[sl], m.l1_mm, m.l2_mm)
        np.testing.assert_allclose(tip, np.broadcast_to(cl.xyz[p], tip.shape), rtol=0, atol=1e-9)
        if cands.singular[node]:
            cosang = np.clip(axis @ cl.axis[p], -1.0, 1.0)
            assert np.all(np.degrees(np.arccos(cosang)) <= m.singular_tol_deg + 1e-12)
            assert np.all(cands.b[sl] == 0.0)
        else:
            np.testing.assert_allclose(axis, np.broadcast_to(cl.axis[p], axis.shape), rtol=0, atol=1e-12)


@SETTINGS
@given(p=points(), a=axes(), mname=st.sampled_from(["esamo", "narrow"]))
def test_regular_candidates_are_exactly_the_spec_set(p, a, mname):
    m = MACHINES[mname]
    cl = CLData.from_arrays([p], [a])
    beta = math.atan2(math.hypot(cl.axis[0, 0], cl.axis[0, 1]), cl.axis[0, 2])
    assume(beta > math.radians(m.singular_tol_deg))
    ref = ref_regular_candidates(cl.xyz[0], cl.axis[0], m)
    if not ref:
        with pytest.raises(InputError):
            build_plan(cl, m)
        return
    cands = build_plan(cl, m).cands
    got = np.column_stack([cands.b, cands.c, cands.x, cands.y, cands.z])
    np.testing.assert_allclose(got, np.array(ref), rtol=0, atol=1e-9)
    # canonical order: B descending, then C ascending
    keys = list(zip(-cands.b, cands.c))
    assert keys == sorted(keys)


@SETTINGS
@given(prog=programs(max_points=7), mname=st.sampled_from(list(MACHINES)),
       method=st.sampled_from(["global", "local"]), mode=st.sampled_from(KINETIC_MODES))
def test_every_pose_inside_its_limits(prog, mname, method, mode):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    c = plan.cands
    b_lo, b_hi = map(math.radians, m.b_deg)
    c_lo, c_hi = map(math.radians, m.c_deg)
    assert np.all((c.b >= b_lo - ANGLE_TOL) & (c.b <= b_hi + ANGLE_TOL))
    assert np.all((c.c >= c_lo - ANGLE_TOL) & (c.c <= c_hi + ANGLE_TOL))
    for v, (lo, hi) in zip((c.x, c.y, c.z), (m.x_mm, m.y_mm, m.z_mm)):
        assert np.all((v >= lo - TRAVEL_TOL) & (v <= hi + TRAVEL_TOL))
    try:
        res = optimize(cl, m, method, mode, plan=plan)
    except InputError:
        return
    assert np.all((np.radians(res.B) >= b_lo - ANGLE_TOL) & (np.radians(res.B) <= b_hi + ANGLE_TOL))
    assert np.all((np.radians(res.C) >= c_lo - ANGLE_TOL) & (np.radians(res.C) <= c_hi + ANGLE_TOL))
    for v, (lo, hi) in zip((res.X, res.Y, res.Z), (m.x_mm, m.y_mm, m.z_mm)):
        assert np.all((v >= lo - TRAVEL_TOL) & (v <= hi + TRAVEL_TOL))
    # repeated points keep the pose of the point they repeat
    rep = np.flatnonzero(res.repeat)
    for col in (res.X, res.Y, res.Z, res.B, res.C):
        assert np.all(col[rep] == col[rep - 1])


# ----------------------------------------------------------------------------------------------
# Optimality

@SETTINGS
@given(prog=programs(max_points=6), mname=st.sampled_from(list(MACHINES)), mode=st.sampled_from(KINETIC_MODES))
def test_global_is_the_brute_force_minimum(prog, mname, mode):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    seqs = all_sequences(plan.cands.offsets, 20000)
    assume(seqs is not None)
    first, kind, d2, feed = ref_nodes(cl, m)
    np.testing.assert_array_equal(first, plan.first_point)
    B, C = angles_of(plan, seqs)
    energy, _, feasible = ref_energy(kind, d2, feed, B, C, m, mode)
    totals = energy.sum(axis=1)
    try:
        res = optimize(cl, m, "global", mode, plan=plan)
    except InputError:
        assert not feasible.any(), "global refused a program that has a feasible sequence"
        return
    assert feasible.any()
    best = totals[feasible].min()
    got = res.energy.sum()
    assert got <= best + REL * abs(best) + 1e-12
    assert got >= best - REL * abs(best) - 1e-12
    # the chosen sequence is itself feasible
    gB, gC = angles_of(plan, res.choice[None, :])
    _, _, ok = ref_energy(kind, d2, feed, gB, gC, m, mode)
    assert ok[0]


@SETTINGS
@given(prog=programs(max_points=30), mname=st.sampled_from(list(MACHINES)), mode=st.sampled_from(KINETIC_MODES),
       seed=st.integers(0, 2 ** 32 - 1))
def test_global_beats_local_and_random_sequences(prog, mname, mode, seed):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    first, kind, d2, feed = ref_nodes(cl, m)
    rng = np.random.default_rng(seed)
    counts = plan.cands.counts
    seqs = (rng.random((400, len(counts))) * counts).astype(np.int64)
    B, C = angles_of(plan, seqs)
    energy, _, feasible = ref_energy(kind, d2, feed, B, C, m, mode)
    try:
        g = optimize(cl, m, "global", mode, plan=plan)
    except InputError:
        assert not feasible.any()
        with pytest.raises(InputError):
            optimize(cl, m, "local", mode, plan=plan)
        return
    gt = g.energy.sum()
    if feasible.any():
        best_random = energy.sum(axis=1)[feasible].min()
        assert gt <= best_random + REL * abs(best_random) + 1e-12
    try:
        loc = optimize(cl, m, "local", mode, plan=plan)
    except InputError:
        return
    lt = loc.energy.sum()
    assert gt <= lt + REL * abs(lt) + 1e-12


# ----------------------------------------------------------------------------------------------
# Totals

@SETTINGS
@given(prog=programs(max_points=12), mname=st.sampled_from(list(MACHINES)), mode=st.sampled_from(KINETIC_MODES),
       method=st.sampled_from(["global", "local"]), seed=st.integers(0, 2 ** 32 - 1))
def test_totals_are_sums_of_point_energies(prog, mname, mode, method, seed):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    dyn = Dynamics.of(m)
    try:
        choice, _ = choose(plan, m, method, mode)
    except InfeasibleError:
        # a random sequence stands in: totals must add up for any sequence
        choice = (np.random.default_rng(seed).random(plan.n_nodes) * plan.cands.counts).astype(np.int64)
    res = result_of(cl, plan, m, choice, method, mode)
    s = summarize(res)
    # per point vs per node: repeats carry nothing, every node's energy is at its first point
    assert np.all(res.energy[res.repeat] == 0.0) and np.all(res.time[res.repeat] == 0.0)
    # independent reference, per node
    first, kind, d2, feed = ref_nodes(cl, m)
    B, C = angles_of(plan, choice[None, :])
    ref_e, ref_t, _ = ref_energy(kind, d2, feed, B, C, m, mode)
    np.testing.assert_allclose(res.energy[first], ref_e[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.time[first], ref_t[0], rtol=1e-12, atol=1e-15)
    total = float(np.sum(res.energy))
    scale = max(1.0, abs(total))
    assert s["total_energy_j"] == pytest.approx(total, rel=1e-12, abs=1e-12)
    assert s["friction_energy_j"] + s["kinetic_energy_j"] == pytest.approx(total, rel=1e-9, abs=1e-12 * scale)
    assert s["cycle_time_s"] == pytest.approx(float(res.time.sum()), rel=1e-12, abs=1e-15)
    contours = sum(c["total_energy_j"] for c in s["contours"])
    assert contours + s["rapid_energy_j"] == pytest.approx(total, rel=1e-9, abs=1e-12 * scale)
    ctime = sum(c["cycle_time_s"] for c in s["contours"])
    assert ctime + s["rapid_time_s"] == pytest.approx(s["cycle_time_s"], rel=1e-9, abs=1e-12)
    assert s["points"] == cl.n
    # evaluate() of the same angles gives the same node energies
    ev = evaluate(plan.kind, plan.d2, plan.feed, plan.extra_time, B[0], C[0], dyn, mode)
    np.testing.assert_allclose(ev.energy, ref_e[0], rtol=1e-9, atol=1e-12)
    if len(cl.xyz) == 1:
        assert total == 0.0 and s["cycle_time_s"] == 0.0


@SETTINGS
@given(prog=programs(max_points=12), mname=st.sampled_from(list(MACHINES)), mode=st.sampled_from(KINETIC_MODES))
def test_kernel_total_is_the_evaluated_total(prog, mname, mode):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    dyn = Dynamics.of(m)
    c = plan.cands
    choice, total, fail = global_kernel(c.offsets, c.b, c.c, plan.kind.astype(np.int8), plan.d2, plan.feed,
                                        dyn.vector(), KINETIC_MODES.index(mode))
    if fail >= 0:
        return
    B, C = angles_of(plan, np.asarray(choice)[None, :])
    ev = evaluate(plan.kind, plan.d2, plan.feed, plan.extra_time, B[0], C[0], dyn, mode)
    assert ev.feasible.all()
    assert total == pytest.approx(ev.total, rel=1e-9, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# Order of candidates

@SETTINGS
@given(prog=programs(max_points=14), mname=st.sampled_from(list(MACHINES)), mode=st.sampled_from(KINETIC_MODES),
       seed=st.integers(0, 2 ** 32 - 1))
def test_optimum_independent_of_candidate_order(prog, mname, mode, seed):
    m = MACHINES[mname]
    cl = make_cl(prog)
    plan = plan_or_reject(cl, m)
    dyn = Dynamics.of(m).vector()
    c = plan.cands
    kind = plan.kind.astype(np.int8)
    code = KINETIC_MODES.index(mode)
    choice, total, fail = global_kernel(c.offsets, c.b, c.c, kind, plan.d2, plan.feed, dyn, code)
    rng = np.random.default_rng(seed)
    perm = np.concatenate([c.offsets[i] + rng.permutation(int(c.counts[i])) for i in range(plan.n_nodes)])
    pb = np.ascontiguousarray(c.b[perm])
    pc = np.ascontiguousarray(c.c[perm])
    pchoice, ptotal, pfail = global_kernel(c.offsets, pb, pc, kind, plan.d2, plan.feed, dyn, code)
    assert (fail >= 0) == (pfail >= 0)
    if fail >= 0:
        assert pfail == fail
        return
    assert ptotal == pytest.approx(total, rel=1e-9, abs=1e-12)
    # the permuted choice, mapped back, is a sequence of the same energy
    idx = c.offsets[:-1] + np.asarray(pchoice)
    ev = evaluate(plan.kind, plan.d2, plan.feed, plan.extra_time, pb[idx], pc[idx], Dynamics.of(m), mode)
    assert ev.total == pytest.approx(total, rel=1e-9, abs=1e-12)
