"""The two methods of SPEC 4 (and 8): ``global`` is exact, ``local`` is the paper's baseline.

Oracles: brute force over every candidate sequence (tests/reference.py) on short paths, a
networkx shortest path over pair states on long ones, and SPEC 4 spelled out by hand.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import reference as ref
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laserpose.core.energy import Dynamics, evaluate
from laserpose.core.kinematics import forward
from laserpose.core.model import CLData
from laserpose.core.program import build_plan, optimize
from laserpose.core.solver import global_kernel, solve_global, solve_local
from laserpose.errors import InfeasibleError, InputError

MODES = ("absolute", "positive", "signed")


def setup(machine, xyz, axis, contour=None):
    """CL data, plan, and the reference's SegmentTables over the reference's own candidates
    (asserted equal to the plan's, so brute force enumerates the same sequences)."""
    if contour is None:
        contour = [0] * len(xyz)
    cl = CLData.from_arrays(xyz, axis, contour)
    plan = build_plan(cl, machine)
    assert plan.n_nodes == len(xyz)        # the test paths have no repeated points
    xyz_n = [tuple(p) for p in cl.xyz]
    axis_n = [tuple(a) for a in cl.axis]
    cands = ref.path_candidates(xyz_n, axis_n, ref.groups_of(list(contour)), machine)
    for p, want in enumerate(cands):
        s = plan.cands.of(p)
        got = np.column_stack([plan.cands.b[s], plan.cands.c[s], plan.cands.x[s], plan.cands.y[s],
                               plan.cands.z[s]])
        np.testing.assert_allclose(got, np.array(want), rtol=0, atol=1e-9)
    tables = ref.SegmentTables(xyz_n, list(contour), cands, machine)
    return cl, plan, tables


def run_global(machine, plan, mode):
    dyn = Dynamics.of(machine)
    choice, total = solve_global(plan.cands, plan.kind, plan.d2, plan.feed, dyn, mode)
    idx = plan.cands.offsets[:-1] + choice
    ev = evaluate(plan.kind, plan.d2, plan.feed, plan.extra_time, plan.cands.b[idx], plan.cands.c[idx], dyn, mode)
    # the energy solve_global returns is that of its own choice
    assert total == pytest.approx(ev.total, rel=1e-9, abs=1e-12)
    assert ev.feasible.all()
    return choice, total


def rel_close(a, b, rel=1e-9):
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-12)


# ----------------------------------------------------------------------------------------------
# global == brute force

def test_brute_force_implementations_agree(esamo, heavy, rng):
    for m in (esamo, heavy):
        xyz, axis = ref.random_path(rng, 5)
        _, _, t = setup(m, xyz, axis)
        for mode in MODES:
            a, _ = ref.brute_force(t, mode)
            b, _ = ref.brute_force_np(t, mode)
            assert rel_close(a, b, 1e-12)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("machine_name", ["esamo", "heavy", "weak"])
def test_global_equals_brute_force_on_short_paths(request, machine_name, mode):
    machine = request.getfixturevalue(machine_name)
    rng = np.random.default_rng(11 + MODES.index(mode) + 100 * ["esamo", "heavy", "weak"].index(machine_name))
    seen_infeasible = 0
    seen_partly = 0     # feasible cases where brute force had to skip some infeasible sequences
    for trial in range(14):
        n = int(rng.integers(2, 8))
        kw = {}
        if machine_name == "weak":
            # small angle steps on long tip steps: some sequences feasible, some not
            kw = dict(step_mm=(60.0, 200.0), az_step_deg=25.0, beta_deg=(10.0, 13.0), z_slope=0.05)
        xyz, axis = ref.random_path(rng, n, **kw)
        cl, plan, t = setup(machine, xyz, axis)
        best, _ = ref.brute_force_np(t, mode)
        if best is None:
            seen_infeasible += 1
            with pytest.raises(InfeasibleError):
                run_global(machine, plan, mode)
            with pytest.raises(InputError):
                optimize(cl, machine, "global", mode)
            continue
        _, total = run_global(machine, plan, mode)
        assert rel_close(total, best), (trial, total, best)
        seen_partly += any(not ok for k in range(1, n) for row in t.ok[k] for ok in row)
        res = optimize(cl, machine, "global", mode)
        assert rel_close(float(res.energy.sum()), best)
        # the chosen poses are feasible and reproduce the path
        r = ref.program_energy(xyz, axis, [0] * n, np.radians(res.B), np.radians(res.C), machine, mode)
        assert r["feasible"] and rel_close(r["total"], best)
        tip, ax = forward(res.X, res.Y, res.Z, np.radians(res.B), np.radians(res.C), machine.l1_mm, machine.l2_mm)
        assert np.max(np.abs(tip - cl.xyz)) <= 1e-9 and np.max(np.abs(ax - cl.axis)) <= 1e-12
    if machine_name == "weak":
        assert seen_infeasible >= 1 and seen_partly >= 3, (seen_infeasible, seen_partly)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(1, 5), mode=st.sampled_from(MODES),
       k_dl=st.floats(20.0, 600.0), jb=st.floats(0.001, 10.0), jc=st.floats(0.001, 30.0),
       mb=st.floats(0.05, 20.0), mc=st.floats(0.05, 40.0), keb=st.floats(0.001, 5.0), kec=st.floats(0.001, 5.0),
       feed=st.floats(1000.0, 40000.0))
def test_global_equals_brute_force_on_random_machines(esamo, seed, n, mode, k_dl, jb, jc, mb, mc, keb, kec, feed):
    m = esamo.with_changes(k_dl_mm_per_rad=k_dl, inertia_b_kgm2=jb, inertia_c_kgm2=jc, torque_b_max_nm=mb,
                           torque_c_max_nm=mc, k_e_b_nms=keb, k_e_c_nms=kec, feed_mm_min=feed, rapid_mm_min=feed)
    rng = np.random.default_rng(seed)
    xyz, axis = ref.random_path(rng, n, step_mm=(0.5, 150.0), az_step_deg=90.0)
    cl, plan, t = setup(m, xyz, axis)
    best, _ = ref.brute_force_np(t, mode)
    if best is None:
        with pytest.raises(InfeasibleError):
            run_global(m, plan, mode)
        return
    _, total = run_global(m, plan, mode)
    assert abs(total - best) <= 1e-9 * max(abs(best), 1e-9) + 1e-12


def test_one_point_path(esamo):
    cl, plan, t = setup(esamo, [ref.CENTER], [ref.axis_of(10, 20)])
    _, total = run_global(esamo, plan, "absolute")
    assert total == 0.0


def test_single_state_dijkstra_is_not_exact_when_kinetic_energy_dominates(heavy):
    """SPEC 4: a Dijkstra over single candidates with one weight per segment (Wf_s + E_s) is not
    exact; the pair-state optimum is. On the heavy machine (kinetic >> friction) it loses."""
    rng = np.random.default_rng(4)
    worse = []
    for trial in range(25):
        xyz, axis = ref.random_path(rng, 6, az_step_deg=150.0, step_mm=(0.5, 30.0))
        cl, plan, t = setup(heavy, xyz, axis)
        best, _ = ref.brute_force_np(t, "absolute")
        _, total = run_global(heavy, plan, "absolute")
        assert rel_close(total, best)
        seq = ref.single_state_dijkstra(t)
        naive = t.total(seq, "absolute")
        assert naive >= best * (1 - 1e-12)
        if naive > best * (1 + 1e-6):
            worse.append((trial, naive, best))
    assert worse, "expected a seeded case where the single-state Dijkstra is worse than the optimum"
    # and a clear one: more than 1 % worse
    assert max(n / b for _, n, b in worse) > 1.01


def test_no_feasible_sequence_raises(weak):
    # the tip moves 0.1 mm while the tool axis turns 90 deg in azimuth: every candidate pair turns
    # C by at least 90 deg (or B by 2 beta) at about F/k_dl = 2 rad/s > 1 rad/s: infeasible
    xyz = [(2000.0, 1200.0, 0.0), (2050.0, 1200.0, 0.0), (2050.1, 1200.0, 0.0), (2150.0, 1200.0, 0.0)]
    axis = [ref.axis_of(20.0, 0.0), ref.axis_of(20.0, 5.0), ref.axis_of(20.0, 95.0), ref.axis_of(20.0, 100.0)]
    cl, plan, t = setup(weak, xyz, axis)
    assert ref.brute_force_np(t, "absolute")[0] is None
    for mode in MODES:
        with pytest.raises(InfeasibleError) as ei:
            run_global(weak, plan, mode)
        assert ei.value.index == 2
    with pytest.raises(InputError) as ei:
        optimize(cl, weak, "global")
    msg = str(ei.value)
    assert "contour '0'" in msg and "line" in msg and ei.value.line == 3


# ----------------------------------------------------------------------------------------------
# Programs of several contours and via points (SPEC 8) against brute force

@pytest.mark.parametrize("mode", MODES)
def test_program_with_contours_and_via_points_equals_brute_force(esamo, heavy, mode):
    rng = np.random.default_rng(31 + MODES.index(mode))
    machines = (esamo, esamo.with_changes(rapid_mm_min=60000.0), heavy.with_changes(rapid_mm_min=9000.0))
    for m in machines:
        for trial in range(5):
            via = trial % 2 == 1
            xyz, axis, contour = ref.random_program(rng, 2 + (trial % 3 == 2), via, n_per=(1, 4))
            if len(xyz) > 8:
                xyz, axis, contour = xyz[:8], axis[:8], contour[:8]
            cl, plan, t = setup(m, xyz, axis, contour)
            best, _ = ref.brute_force_np(t, mode)
            _, total = run_global(m, plan, mode)
            assert rel_close(total, best), (trial, total, best)
            res = optimize(cl, m, "global", mode)
            r = ref.program_energy(xyz, axis, contour, np.radians(res.B), np.radians(res.C), m, mode)
            assert rel_close(r["total"], best)


def test_program_on_a_weak_machine_equals_brute_force(weak):
    """Rapid moves can be infeasible too (at the rapid feed); brute force skips them."""
    rng = np.random.default_rng(77)
    m = weak.with_changes(rapid_mm_min=9000.0)
    seen = {"none": 0, "some": 0}
    for trial in range(12):
        xyz, axis, contour = ref.random_program(rng, 2, trial % 2 == 1, n_per=(2, 4), step_mm=(60.0, 200.0),
                                                 az_step_deg=25.0, beta_deg=(10.0, 13.0), z_slope=0.05)
        cl, plan, t = setup(m, xyz, axis, contour)
        for mode in MODES:
            best, _ = ref.brute_force_np(t, mode)
            if best is None:
                seen["none"] += mode == "absolute"
                with pytest.raises(InfeasibleError):
                    run_global(m, plan, mode)
                continue
            seen["some"] += mode == "absolute"
            _, total = run_global(m, plan, mode)
            assert rel_close(total, best), (trial, mode, total, best)
    assert seen["some"] >= 3 and seen["none"] >= 1, seen


@pytest.mark.parametrize("mode", MODES)
def test_long_program_equals_networkx(esamo, heavy, mode):
    """Three contours of 40 points, via points between them: global minimises the whole program."""
    rng = np.random.default_rng(40)
    for m in (esamo, heavy.with_changes(rapid_mm_min=30000.0)):
        xyz, axis, contour = [], [], []
        for k in range(3):
            if k:
                xyz.append((1700.0 + 300 * k, 1500.0, 100.0))
                axis.append(ref.axis_of(25.0, rng.uniform(-180, 180)))
                contour.append(-1)
            p, a = ref.random_path(rng, 40, center=(1500.0 + 300 * k, 1200.0, 0.0), step_mm=(0.5, 15.0),
                                   az_step_deg=40.0)
            xyz += p
            axis += a
            contour += [k] * 40
        cl, plan, t = setup(m, xyz, axis, contour)
        _, total = run_global(m, plan, mode)
        assert rel_close(total, networkx_optimum(t, mode)), (total, mode)


def test_singular_via_point_takes_c_from_its_own_run(esamo):
    # contour 0 | via (vertical), via (azimuth 70) | contour 1: the vertical via point takes its
    # C values from the other via point only, not from contour 0's last point.
    xyz = [(2000.0, 1200.0, 0.0), (2030.0, 1200.0, 0.0), (2100.0, 1300.0, 150.0), (2200.0, 1300.0, 150.0),
           (2300.0, 1200.0, 0.0), (2330.0, 1200.0, 0.0)]
    axis = [ref.axis_of(20, 10), ref.axis_of(20, 15), (0.0, 0.0, 1.0), ref.axis_of(20, 70), ref.axis_of(20, 150),
            ref.axis_of(20, 160)]
    contour = [0, 0, -1, -1, 1, 1]
    cl, plan, t = setup(esamo, xyz, axis, contour)      # checks every point against the reference
    np.testing.assert_allclose(sorted(np.degrees(plan.cands.c[plan.cands.of(2)])), [-290, -110, 70, 250],
                               atol=1e-9)
    for mode in MODES:
        _, total = run_global(esamo, plan, mode)
        assert rel_close(total, ref.brute_force_np(t, mode)[0])


def test_rapid_segment_decouples_contours(heavy):
    """Rest to rest: with a rapid move between them, two contours are optimised independently
    except for the rapid segment's own cost; check the split against brute force."""
    rng = np.random.default_rng(5)
    xyz1, axis1 = ref.random_path(rng, 3)
    xyz2, axis2 = ref.random_path(rng, 3, center=(2600.0, 1300.0, 0.0))
    xyz, axis, contour = xyz1 + xyz2, axis1 + axis2, [0] * 3 + [1] * 3
    cl, plan, t = setup(heavy, xyz, axis, contour)
    best, seq = ref.brute_force_np(t, "absolute")
    res = optimize(cl, heavy, "global", "absolute")
    assert rel_close(float(res.energy.sum()), best)
    assert list(res.rapid) == [False, False, False, True, False, False]
    assert rel_close(float(res.rapid_energy.sum()), float(res.rapid_energy[3]))


# ----------------------------------------------------------------------------------------------
# global == networkx shortest path over pair states on long paths

def long_path(n, turns=2.0, beta=(6.0, 30.0), seed=0):
    """A wavy closed-ish path of n points whose azimuth winds ``turns`` times (so the C range
    matters), with noise so that steps differ."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)
    x = 2000.0 + 400.0 * np.cos(2 * np.pi * s) + rng.normal(0, 2, n)
    y = 1200.0 + 250.0 * np.sin(2 * np.pi * s) + rng.normal(0, 2, n)
    z = -50.0 + 30.0 * np.sin(6 * np.pi * s)
    az = 360.0 * turns * s + 25.0 * np.sin(10 * np.pi * s) + rng.normal(0, 4, n)
    b = beta[0] + (beta[1] - beta[0]) * (0.5 + 0.5 * np.sin(4 * np.pi * s + rng.normal(0, 0.3, n)))
    xyz = [tuple(v) for v in np.column_stack([x, y, z])]
    axis = [ref.axis_of(bb, aa) for bb, aa in zip(b, az)]
    return xyz, axis


def networkx_optimum(t, mode):
    g0, _ = ref.pair_state_graph(t, mode)
    shift = 0.0
    if mode == "signed":
        shift = max(0.0, -min(w for _, _, w in g0.edges(data="weight")))
    g, edges = ref.pair_state_graph(t, mode, shift)
    assert all(w >= 0 for _, _, w in g.edges(data="weight"))
    length = nx.dijkstra_path_length(g, "s", "t")
    # all source-to-sink paths have the same number of edges
    path = nx.dijkstra_path(g, "s", "t")
    assert len(path) - 1 == edges
    return length - edges * shift


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("machine_name, n", [("esamo", 300), ("heavy", 250)])
def test_global_equals_networkx_on_long_paths(request, machine_name, n, mode):
    machine = request.getfixturevalue(machine_name)
    xyz, axis = long_path(n, seed=n)
    cl, plan, t = setup(machine, xyz, axis)
    want = networkx_optimum(t, mode)
    _, total = run_global(machine, plan, mode)
    assert rel_close(total, want), (total, want)


def test_pair_state_graph_equals_brute_force(heavy):
    # the networkx oracle itself, checked on a short path
    rng = np.random.default_rng(9)
    for mode in MODES:
        xyz, axis = ref.random_path(rng, 5)
        _, _, t = setup(heavy, xyz, axis)
        assert rel_close(networkx_optimum(t, mode), ref.brute_force_np(t, mode)[0], 1e-12)


def test_bellman_ford_agrees_in_signed_mode(esamo):
    xyz, axis = long_path(60, seed=3)
    cl, plan, t = setup(esamo, xyz, axis)
    g, _ = ref.pair_state_graph(t, "signed")
    want = nx.bellman_ford_path_length(g, "s", "t")
    _, total = run_global(esamo, plan, "signed")
    assert rel_close(total, want)


# ----------------------------------------------------------------------------------------------
# The compiled kernel against plain Python on raw node arrays: ragged candidate lists (1..8),
# infeasible segments, rapid segments (contour changes, via points), zero-length segments and
# exact ties, in every kinetic mode

def random_nodes(rng, n, kmax, four=False):
    """A made-up program for :class:`reference.SegmentTables`: xyz (mm), contour labels (via
    points -1) and ragged (B, C) candidate lists of 1..kmax. Some candidates repeat an earlier
    one of their point exactly (exact ties); some points repeat the previous point and its
    candidates (zero-length segments). With ``four``, most points have the 4 candidates of
    real kinematics, (B, C), (B, C + 2 pi), (-B, C +- pi), whose sequences tie to rounding."""
    xyz, contour, cands = [], [], []
    p = np.array([1500.0, 1200.0, 0.0])
    b, c = rng.uniform(-1.0, 1.0), rng.uniform(-3.0, 3.0)
    label = 0
    for k in range(n):
        r = rng.random()
        if k and r < 0.06:
            contour.append(-1)
        else:
            label += k > 0 and r < 0.12
            contour.append(label)
        if k and contour[k] == contour[k - 1] and contour[k] >= 0 and rng.random() < 0.08:
            xyz.append(xyz[-1])
            cands.append(list(cands[-1]))
            continue
        p = p + rng.normal(0.0, rng.choice([0.05, 1.0, 20.0]), 3)
        xyz.append(tuple(p))
        b += rng.normal(0.0, 0.05)
        c += rng.normal(0.0, 0.3)
        own = [(b + rng.choice([0.0, 0.0, 0.02, -0.4, 0.8]),
                c + rng.choice([0.0, 0.05, -2 * math.pi, 2 * math.pi, math.pi, 0.3]))
               for _ in range(int(rng.integers(1, kmax + 1)))]
        if four and rng.random() < 0.9:
            own = [(b, c), (b, c + 2 * math.pi), (-b, c - math.pi), (-b, c + math.pi)]
            if rng.random() < 0.5:
                # a near copy of an earlier candidate: sequences through it cost within
                # 1e-12 relative (the earlier wins) or lower by more (the later wins)
                q = own[int(rng.integers(0, 3))]
                own[3] = (q[0], q[1] + rng.choice([-1e-7, -1e-9, -1e-14, 1e-14, 1e-9]))
        elif len(own) < kmax and rng.random() < 0.3:
            own.insert(int(rng.integers(1, len(own) + 1)), own[int(rng.integers(0, len(own)))])
        cands.append(own)
    return xyz, contour, cands


def kernel_arrays(t, xyz, machine):
    """The arrays global_kernel takes, with the reference's own d2, feeds and dynamics."""
    d = ref.Dyn(machine)
    offsets = np.concatenate([[0], np.cumsum([len(c) for c in t.cands])]).astype(np.int64)
    cb = np.array([q[0] for c in t.cands for q in c])
    cc = np.array([q[1] for c in t.cands for q in c])
    kind = np.array([0 if cut else 1 for cut in t.cut], np.int8)
    d2 = np.array([0.0] + [ref._d2(xyz[k - 1], xyz[k]) for k in range(1, t.n)])
    feed = np.array([d.F if cut else d.F_rapid for cut in t.cut])
    return offsets, cb, cc, kind, d2, feed, np.array([d.k_dl, d.j_b, d.j_c, d.m_b, d.m_c, d.k_eb, d.k_ec])


def tie_rule_dp(t, mode):
    """SPEC 4 ``global`` in plain Python over the reference's segment terms.

    A dynamic programme over pair states along a contour and single states after a rapid
    move, with the tie rule: over candidates in canonical order, a later one replaces the best
    so far only if lower by more than 1e-12 relative. Its sums are formed in the order the
    kernel forms them, so the two give the same choice. Returns ``(choice, total, fail)`` as
    the kernel does (``fail`` -1, or the first node that no feasible sequence reaches).
    """
    inf = math.inf

    def kap(x):
        return ref.kappa(x, mode)

    def argbest(pairs):
        best, arg = inf, None
        for key, v in pairs:
            if v < (best - 1e-12 * abs(best) if best < inf else inf):
                best, arg = v, key
        return best, arg

    n, K, E = t.n, [len(c) for c in t.cands], t.E
    single = [0.0] * K[0]       # rest: cost by candidate of the last node
    pair = None                 # along a contour: cost by (candidate of k-1, candidate of k)
    back = [None] * n
    for k in range(1, n):
        if t.cut[k]:
            new, arg = {}, {}
            for b in range(K[k - 1]):
                for c in range(K[k]):
                    e, wf = E[k][b][c], t.Wf[k][b][c]
                    if not t.ok[k][b][c]:
                        new[b, c] = inf
                    elif pair is None:
                        new[b, c] = single[b] + kap(e) + wf
                    else:
                        new[b, c], arg[b, c] = argbest((a, pair[a, b] + kap(e - E[k - 1][a][b]) + wf)
                                                       for a in range(K[k - 2]))
            pair, back[k] = new, arg
            alive = min(new.values()) < inf
        else:
            close = None
            if pair is not None:    # the head comes to rest at node k-1
                close = [argbest((a, pair[a, b] + kap(-E[k - 1][a][b])) for a in range(K[k - 2]))
                         for b in range(K[k - 1])]
                single = [v for v, _ in close]
            new = [argbest((b, single[b] + t.Wf[k][b][c] + kap(E[k][b][c]) + kap(-E[k][b][c]))
                           for b in range(K[k - 1]) if single[b] < inf and t.ok[k][b][c])
                   for c in range(K[k])]
            single, pair = [v for v, _ in new], None
            back[k] = ([a for _, a in new], close and [a for _, a in close])
            alive = min(single) < inf
        if not alive:
            return None, inf, k
    choice = [0] * n
    if pair is not None:
        total, (choice[n - 2], choice[n - 1]) = argbest(((b, c), pair[b, c] + kap(-E[n - 1][b][c]))
                                                         for b in range(K[n - 2]) for c in range(K[n - 1]))
    else:
        total, choice[n - 1] = argbest(enumerate(single))
    for k in range(n - 1, 0, -1):
        if t.cut[k]:
            if k >= 2 and t.cut[k - 1]:
                choice[k - 2] = back[k][choice[k - 1], choice[k]]
        else:
            from_b, close = back[k]
            choice[k - 1] = from_b[choice[k]]
            if close is not None:
                choice[k - 2] = close[choice[k - 1]]
    return choice, total, -1


@pytest.mark.parametrize("mode", MODES)
def test_global_kernel_equals_plain_python(esamo, heavy, weak, mode):
    """global_kernel gives the plain-Python DP's choice (tie rule included), total and failing
    node; its optimum is the brute force's (short programs) or networkx's (long ones)."""
    rng = np.random.default_rng(70 + MODES.index(mode))
    machines = (esamo, heavy.with_changes(rapid_mm_min=30000.0), weak)
    for m in machines:
        d = ref.Dyn(m)
        assert d.k_dl ** 2 == d.k_dl * d.k_dl     # the reference's terms are the kernel's, bit for bit
    seen = {"infeasible": 0, "rapid": 0, "tie": 0, "zero": 0, "long": 0, "four": 0, "four, infeasible": 0}
    for trial in range(100):
        m = machines[trial % 3 if trial % 5 else (trial // 5) % 3]
        long = trial % 5 == 0
        n = int(rng.integers(40, 80)) if long else int(rng.integers(1, 6))
        xyz, contour, cands = random_nodes(rng, n, kmax=int(rng.choice([4, 6, 8])) if long else 8,
                                           four=long and trial % 10 == 0)
        t = ref.SegmentTables(xyz, contour, cands, m)
        args = kernel_arrays(t, xyz, m)
        choice, total, fail = global_kernel(*args, MODES.index(mode))
        want_choice, want_total, want_fail = tie_rule_dp(t, mode)
        assert fail == want_fail, (trial, fail, want_fail)
        if long:
            seen["long"] += 1
            try:
                best = networkx_optimum(t, mode)
            except nx.NetworkXNoPath:
                best = None
        else:
            best, _ = ref.brute_force_np(t, mode)
        assert (best is None) == (fail >= 0), (trial, best, fail)
        four = sum(len(c) == 4 for c in cands) > 0.8 * n > 30
        if fail >= 0:
            seen["infeasible"] += 1
            seen["four, infeasible"] += four
            continue
        assert list(choice) == want_choice, trial
        assert rel_close(total, want_total, 1e-12)
        assert rel_close(total, best) and rel_close(t.total(list(choice), mode), best), (trial, total, best)
        # exact duplicates tie exactly: the earlier one is taken
        for k, q in enumerate(choice):
            assert cands[k].index(cands[k][q]) == q, (trial, k)
        seen["rapid"] += not all(t.cut[1:])
        seen["tie"] += any(len(set(c)) < len(c) for c in cands)
        seen["zero"] += any(xyz[k] == xyz[k - 1] for k in range(1, n))
        seen["four"] += four
    assert min(seen.values()) >= 3, seen


# ----------------------------------------------------------------------------------------------
# The singular rule in use (SPEC 2)

def flat_stretch_path(az, n_flat=3):
    """Two tilted points (azimuths az[0], az[1]), n_flat vertical ones, two tilted (az[2], az[3])."""
    xyz = [(1800.0 + 40.0 * q, 1200.0 + 5.0 * q, 0.0) for q in range(4 + n_flat)]
    axis = [ref.axis_of(12.0, az[0]), ref.axis_of(9.0, az[1])] + [(0.0, 0.0, 1.0)] * n_flat + \
        [ref.axis_of(9.0, az[2]), ref.axis_of(12.0, az[3])]
    return xyz, axis


@pytest.mark.parametrize("mode", MODES)
def test_flat_stretch_forces_no_c_motion(esamo, mode):
    xyz, axis = flat_stretch_path([40.0, 40.0, 40.0, 40.0])
    cl, plan, t = setup(esamo, xyz, axis)
    assert list(plan.cands.singular) == [False, False, True, True, True, False, False]
    best, _ = ref.brute_force_np(t, mode)
    res = optimize(cl, esamo, "global", mode)
    assert rel_close(float(res.energy.sum()), best)
    # B = 0 on the flat stretch, and C does not move across it (nor anywhere: the azimuth is
    # 40 deg at every tilted point)
    assert np.all(res.B[2:5] == 0.0)
    assert np.sum(np.abs(np.diff(res.C))) <= 1e-9
    # forward kinematics reproduces the path (tool axis exactly +Z on the flat stretch)
    tip, ax = forward(res.X, res.Y, res.Z, np.radians(res.B), np.radians(res.C), esamo.l1_mm, esamo.l2_mm)
    assert np.max(np.abs(tip - cl.xyz)) <= 1e-9 and np.max(np.abs(ax - cl.axis)) <= 1e-12
    # an arbitrary C on the flat stretch (C = 0 there) would cost more
    pinned = [c if p not in (2, 3, 4) else [(0.0, 0.0)] for p, c in enumerate(t.cands)]
    t0 = ref.SegmentTables([tuple(p) for p in cl.xyz], [0] * 7, pinned, esamo)
    worse, _ = ref.brute_force_np(t0, mode)
    assert worse > best * (1 + 1e-3)


@pytest.mark.parametrize("mode", MODES)
def test_flat_stretch_between_different_azimuths(esamo, heavy, mode):
    for m in (esamo, heavy):
        xyz, axis = flat_stretch_path([40.0, 42.0, 128.0, 130.0])
        cl, plan, t = setup(m, xyz, axis)
        # the singular points may take any C of their neighbours, and nothing else
        for p in (2, 3, 4):
            cs = np.degrees(plan.cands.c[plan.cands.of(p)])
            np.testing.assert_allclose(sorted(cs), sorted([-318, -138, 42, 222, -232, -52, 128, 308]), atol=1e-9)
        best, _ = ref.brute_force_np(t, mode)
        res = optimize(cl, m, "global", mode)
        assert rel_close(float(res.energy.sum()), best)
        if m is heavy:
            continue    # (there the optimum may even move C to and fro: brute force agrees)
        # on the paper's machine C changes by no more than the azimuth does (86 deg from point
        # 1 to 5, 90 in all)
        assert np.sum(np.abs(np.diff(res.C[1:6]))) == pytest.approx(86.0, abs=1e-9)
        assert np.sum(np.abs(np.diff(res.C))) == pytest.approx(90.0, abs=1e-9)


def test_wholly_singular_contour_in_a_program(esamo):
    xyz = [(2000.0 + 30 * q, 1200.0, 0.0) for q in range(6)]
    axis = [ref.axis_of(20, 50), ref.axis_of(20, 60), ref.axis_of(20, 70)] + [(0.0, 0.0, 1.0)] * 3
    contour = [0, 0, 0, 1, 1, 1]
    m = esamo.with_changes(c_deg=(-300.0, 300.0))
    cl, plan, t = setup(m, xyz, axis, contour)
    res = optimize(cl, m, "global")
    np.testing.assert_array_equal(res.C[3:], [0.0, 0.0, 0.0])
    assert rel_close(float(res.energy.sum()), ref.brute_force_np(t, "absolute")[0])


# ----------------------------------------------------------------------------------------------
# local: SPEC 4 step by step

def azimuth_path(azimuths, beta=20.0, step=30.0):
    xyz = [(1500.0 + step * q, 1200.0, 0.0) for q in range(len(azimuths))]
    axis = [ref.axis_of(beta, a) for a in azimuths]
    return xyz, axis


def run_local(machine, plan):
    return list(solve_local(plan.cands, plan.kind, plan.d2, plan.feed, Dynamics.of(machine))[0])


def test_local_flips_b_when_c_reaches_the_limit(esamo):
    # azimuth 30, 90, ..., 570 deg. Candidates (canonical): for azimuth 30 deg
    # [(+20, -330), (+20, 30), (-20, -150), (-20, 210)], and so on.
    # Start: B >= 0, least |C| -> (+20, 30), index 1. Then C follows +60 each step
    # (index 1) up to (+20, 330). At 390 = 30 deg, C = 390 is out of range; the least
    # |dB| + |dC| is (-20, 210): 40 + 120 = 160 (vs (+20, 30): 300) -> index 3, a swing.
    # Then (-20, 270) and (-20, 330), index 3. At 570 = 210 deg: (-20, 30) costs 300, while
    # (+20, 210) costs 40 + 120 = 160 -> index 1 again.
    az = [30.0 + 60.0 * q for q in range(10)]
    xyz, axis = azimuth_path(az)
    cl, plan, t = setup(esamo, xyz, axis)
    choice = run_local(esamo, plan)
    assert choice == [1, 1, 1, 1, 1, 1, 3, 3, 3, 1]
    res = optimize(cl, esamo, "local")
    np.testing.assert_allclose(res.B, [20] * 6 + [-20] * 3 + [20], atol=1e-9)
    np.testing.assert_allclose(res.C, [30, 90, 150, 210, 270, 330, 210, 270, 330, 210], atol=1e-9)
    assert ref.local_reference(t) == (choice, None)
    # global needs no swing here: C runs from -330 up, one way
    g = optimize(cl, esamo, "global")
    assert np.max(np.abs(np.diff(g.C))) <= 60.0 + 1e-9
    assert float(g.energy.sum()) < float(res.energy.sum())


def test_local_start_rule(esamo):
    # azimuth 10: [(+,-350), (+,10), (-,-170), (-,190)] -> index 1
    # azimuth 170: B >= 0 only: (+,170) beats (-,-10) -> index 1 of [(+,-190),(+,170),(-,-10),(-,350)]
    # azimuth 180 (j = 0, i < 0): [(+,-180), (+,180), (-,-360), (-,0), (-,360)]: |C| tie -> index 0
    for azimuth, want in ((10.0, 1), (170.0, 1), (180.0, 0)):
        if azimuth == 180.0:
            axis = [(-math.sin(math.radians(20.0)), 0.0, math.cos(math.radians(20.0)))]
        else:
            axis = [ref.axis_of(20.0, azimuth)]
        xyz = [(2000.0, 1200.0, 0.0), (2040.0, 1200.0, 0.0)]
        cl, plan, t = setup(esamo, xyz, axis * 2)
        choice = run_local(esamo, plan)
        assert choice[0] == want, azimuth
        assert ref.local_reference(t)[0] == choice
    # no candidate with B >= 0: all of them; least |C|
    m = esamo.with_changes(b_deg=(-90.0, -5.0))
    xyz = [(2000.0, 1200.0, 0.0), (2040.0, 1200.0, 0.0)]
    cl, plan, t = setup(m, xyz, [ref.axis_of(20.0, 10.0)] * 2)     # [(-20, -170), (-20, 190)]
    assert run_local(m, plan)[0] == 0
    assert math.degrees(plan.cands.c[0]) == pytest.approx(-170.0)


def test_local_ties_go_to_the_earlier_candidate(esamo):
    # From (+20, 0) to azimuth 180 at the same beta: (+20, -180) and (+20, 180) both cost 180;
    # the earlier in canonical order, (+20, -180), wins. (B flips cost 40 + 0/360.)
    s = math.sin(math.radians(20.0))
    c = math.cos(math.radians(20.0))
    xyz = [(2000.0, 1200.0, 0.0), (2100.0, 1200.0, 0.0)]
    cl, plan, t = setup(esamo, xyz, [(s, 0.0, c), (-s, 0.0, c)])
    # point 1: [(+,-180), (+,180), (-,-360), (-,0), (-,360)]; (-20, 0) costs 40 -> index 3
    assert run_local(esamo, plan) == [1, 3]
    m = esamo.with_changes(b_deg=(0.0, 135.0))
    cl, plan, t = setup(m, xyz, [(s, 0.0, c), (-s, 0.0, c)])
    assert run_local(m, plan) == [1, 0]


def test_local_infeasible_step(weak):
    # weak: |omega| <= 1 rad/s. The azimuth advances 20 deg per 100 mm step: feasible
    # (omega_C = 0.93 rad/s). Local starts at C = 10 and climbs to 350 at node 17; node 18
    # needs C = 370 (out of range) or a big jump (|omega_C| > 1.9 rad/s): infeasible there.
    # global starts at C = -350 and gets through.
    az = [10.0 + 20.0 * q for q in range(20)]
    xyz, axis = azimuth_path(az, beta=10.0, step=100.0)
    cl, plan, t = setup(weak, xyz, axis)
    with pytest.raises(InfeasibleError) as ei:
        run_local(weak, plan)
    assert ei.value.index == 18
    assert ref.local_reference(t)[1] == 18
    with pytest.raises(InputError) as ei:
        optimize(cl, weak, "local")
    assert ei.value.line == 19 and "line" in str(ei.value) and "local" in str(ei.value)
    g = optimize(cl, weak, "global")
    assert math.degrees(plan.cands.c[plan.cands.offsets[0] + 0]) == pytest.approx(-350.0)
    assert g.C[0] == pytest.approx(-350.0)
    assert rel_close(float(g.energy.sum()), networkx_optimum(t, "absolute"))


def test_local_matches_reference_on_random_paths(esamo, weak, rng):
    for m in (esamo, weak):
        for _ in range(30):
            xyz, axis = ref.random_path(rng, int(rng.integers(2, 25)), step_mm=(5.0, 120.0), az_step_deg=70.0)
            cl, plan, t = setup(m, xyz, axis)
            want, fail = ref.local_reference(t)
            if fail is None:
                assert run_local(m, plan) == want
            else:
                with pytest.raises(InfeasibleError) as ei:
                    run_local(m, plan)
                assert ei.value.index == fail


def test_local_over_contours_uses_the_step_rule_at_each_start(esamo):
    # contour 0 ends at (+20, 330); contour 1's first point has azimuth 20: from (+20, 330) the
    # step rule picks (+20, 380)? out of range -> (-20, 200) (40 + 130 = 170) over (+20, 20) (310).
    xyz = [(1500.0 + 30 * q, 1200.0, 0.0) for q in range(6)]
    az = [210.0, 270.0, 330.0, 20.0, 40.0, 60.0]
    axis = [ref.axis_of(20.0, a) for a in az]
    contour = [0, 0, 0, 1, 1, 1]
    cl, plan, t = setup(esamo, xyz, axis, contour)
    # start: azimuth 210: [(+,-150), (+,210), (-,-330), (-,30)] -> B >= 0, least |C| -> (+,-150)
    res = optimize(cl, esamo, "local")
    np.testing.assert_allclose(res.C, [-150, -90, -30, 20, 40, 60], atol=1e-9)
    np.testing.assert_allclose(res.B, [20] * 6, atol=1e-9)
    assert ref.local_reference(t)[0] == list(res.choice)
