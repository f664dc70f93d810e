"""Admissible pairs and reconfiguration (SPEC 9): ``global`` is exact in (count, W_total), ``local``
follows SPEC 9's rule.

Oracles: brute force over every sequence with and without a reconfiguration at each interior
point (tests/reference_reconf.py, written from the SPEC), on masks of two kinds: stubs (any mask
must give the exact optimum, so random ones test the programme) and the real admissibility of
SPEC 9 as the plain-Python tracking reference computes it (tests/test_admissible.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
import reference_reconf as rr
from test_admissible import reference_mask

from laserpose.core.energy import Dynamics
from laserpose.core.model import CLData
from laserpose.core.program import _repose_table, build_plan, interior_nodes, optimize
from laserpose.core.reconfigure import solve_lex
from laserpose.core.solver import solve_local
from laserpose.core.summary import summarize
from laserpose.errors import InfeasibleError, InputError
from laserpose.machine import CutSettings

MODES = ("absolute", "positive", "signed")


def close(a, b, rel=1e-9):
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-12) + 1e-12


def machines(esamo_strict):
    m = esamo_strict
    heavy = m.with_changes(inertia_b_kgm2=4.0, inertia_c_kgm2=12.0, torque_b_max_nm=0.3, torque_c_max_nm=0.3,
                           k_e_b_nms=0.01, k_e_c_nms=0.01)
    # (a slow rapid feed, so that a re-pose turns its axis below M_max / k_E = 1 rad/s)
    weak = m.with_changes(torque_b_max_nm=0.8, k_e_b_nms=0.8, torque_c_max_nm=1.8, k_e_c_nms=1.8,
                          rapid_mm_min=6000.0)
    return {"esamo": m, "heavy": heavy, "weak": weak,
            "short_c": m.with_changes(c_deg=(-200.0, 200.0)),            # too short for most windings
            "short_c_heavy": heavy.with_changes(c_deg=(-250.0, 250.0), rapid_mm_min=9000.0),
            "low_z": m.with_changes(z_mm=(0.0, 905.0))}                   # some re-poses leave the Z travel


def stub_mask(rng, plan, tables, p):
    """A mask to test the programme with: per cutting pair True with probability p, or (p < 0) at
    most one end pose per start, with probability -p, as tracking gives."""
    K = np.diff(plan.cands.offsets)
    adm = {}
    for k in range(1, plan.n_nodes):
        if not tables.cut[k]:
            continue
        if p < 0:
            A = np.zeros((K[k - 1], K[k]), bool)
            for a in range(K[k - 1]):
                if rng.random() < -p:
                    A[a, rng.integers(K[k])] = True
        else:
            A = rng.random((K[k - 1], K[k])) < p
        for a in range(K[k - 1]):
            for b in range(K[k]):
                adm[(k, a, b)] = bool(A[a, b])
    return adm


def flat(plan, adm):
    """The solvers' layout of a {(node, a, b): bool} mask."""
    K = np.diff(plan.cands.offsets)
    aoff = np.zeros(plan.n_nodes, np.int64)
    out = []
    for k in range(1, plan.n_nodes):
        aoff[k] = len(out)
        if plan.kind[k] == 0:
            out += [adm[(k, a, b)] for a in range(K[k - 1]) for b in range(K[k])]
    return np.array(out + [True], bool), aoff


def problem(machine, xyz, axis, contour, mode, adm=None, rng=None, p=1.0):
    cl = CLData.from_arrays(xyz, axis, contour)
    plan = build_plan(cl, machine)
    assert plan.n_nodes == len(xyz)
    xyz_n = [tuple(q) for q in cl.xyz]
    axis_n = [tuple(a) for a in cl.axis]
    cands = ref.path_candidates(xyz_n, axis_n, ref.groups_of(list(contour)), machine)
    tables = ref.SegmentTables(xyz_n, list(contour), cands, machine)
    if adm is None:
        adm = stub_mask(rng, plan, tables, p)
    nested = [None] + [[[adm.get((k, a, b), True) for b in range(len(cands[k]))] for a in range(len(cands[k - 1]))]
                       for k in range(1, len(cands))]
    rt = rr.ReconfTables(tables, xyz_n, axis_n, contour, nested, machine, mode, r=machine.reconfigure_mm)
    return cl, plan, rt, adm


def solve(machine, plan, adm, mode):
    a, aoff = flat(plan, adm)
    roff, rw = _repose_table(plan, machine, mode)
    return solve_lex(plan.cands, plan.kind, plan.d2, plan.feed, Dynamics.of(machine), mode, a, aoff, roff, rw)


def random_case(rng, name, trial):
    if trial % 4 == 3:
        xyz, axis, contour = ref.random_program(rng, 2, trial % 8 == 7, n_per=(2, 5))
        return xyz[:7], axis[:7], contour[:7]
    n = int(rng.integers(2, 8))
    if name == "weak":
        kw = dict(step_mm=(60.0, 200.0), az_step_deg=25.0, beta_deg=(10.0, 13.0), z_slope=0.05)
    else:
        kw = dict(az_step_deg=170.0)
    xyz, axis = ref.random_path(rng, n, **kw)
    if name == "low_z":
        xyz = [(x, y, z + 80.0) for x, y, z in xyz]
    return xyz, axis, [0] * n


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["esamo", "heavy", "weak", "short_c", "short_c_heavy", "low_z"])
def test_global_equals_brute_force_with_stub_masks(esamo_strict, name, mode):
    """Every sequence, with and without a reconfiguration at each interior point (N <= 7)."""
    m = machines(esamo_strict)[name]
    rng = np.random.default_rng(100 * MODES.index(mode) + ["esamo", "heavy", "weak", "short_c", "short_c_heavy",
                                                           "low_z"].index(name))
    seen = {"none": 0, "zero": 0, "one": 0, "more": 0}
    for trial in range(60):
        xyz, axis, contour = random_case(rng, name, trial)
        try:
            cl, plan, rt, adm = problem(m, xyz, axis, contour, mode, rng=rng,
                                        p=[1.0, 0.25, -0.5, 0.35, -0.7, -0.4][trial % 6])
        except InputError:
            continue                # a point no pose reaches
        if rt.size() > 60000:
            continue
        best, _ = rr.brute_force_rc(rt, mode)
        if best is None:
            seen["none"] += 1
            with pytest.raises(InfeasibleError):
                solve(m, plan, adm, mode)
            continue
        choice, pre, count, total = solve(m, plan, adm, mode)
        assert count == best[0] and close(total, best[1]), (trial, count, total, best)
        # the sequence returned has that cost, by the oracle's own arithmetic
        seq = [(int(pre[k]) if pre[k] >= 0 else int(choice[k]), int(choice[k])) for k in range(plan.n_nodes)]
        got = rt.cost(seq, mode)
        assert got is not None and got[0] == count and close(got[1], total)
        seen["zero" if count == 0 else "one" if count == 1 else "more"] += 1
    assert seen["zero"] >= 2, seen
    if name == "weak":          # infeasible segments: often no sequence at all
        assert seen["none"] >= 5, seen
    else:
        assert seen["one"] + seen["more"] >= 1, seen


@pytest.mark.parametrize("mode", MODES)
def test_optimize_equals_brute_force_with_real_admissibility(esamo_strict, mode):
    """optimize() on C ranges too short for the winding and heavy machines, against brute force
    over the SPEC 9 mask of the plain-Python tracking reference; the energies of its result are the
    oracle's."""
    ms = machines(esamo_strict)
    tiny = esamo_strict.with_changes(c_deg=(-130.0, 130.0))
    rng = np.random.default_rng(7 + MODES.index(mode))
    seen_rc = 0
    for trial in range(30):
        m = [tiny, ms["short_c"], ms["short_c_heavy"], ms["heavy"]][trial % 4]
        n = int(rng.integers(3, 8))
        az0 = rng.uniform(-180, 180)
        step = rng.uniform(40.0, 75.0) * rng.choice([1.0, -1.0])
        xyz = [(2000.0 + 80 * q, 1200.0 + 30 * math.sin(q), 0.0) for q in range(n)]
        axis = [ref.axis_of(rng.uniform(15, 35), az0 + step * q + rng.uniform(-8, 8)) for q in range(n)]
        if trial % 5 == 4:          # a rapid move between two contours
            contour = [0] * (n // 2) + [1] * (n - n // 2)
        else:
            contour = [0] * n
        cl0 = CLData.from_arrays(xyz, axis, contour)
        plan0 = build_plan(cl0, m)
        adm, _ = reference_mask(plan0, [tuple(q) for q in cl0.xyz], [tuple(a) for a in cl0.axis], m)
        cl, plan, rt, _ = problem(m, xyz, axis, contour, mode, adm=adm)
        if rt.size() > 60000:
            continue
        best, _ = rr.brute_force_rc(rt, mode)
        if best is None:
            with pytest.raises(InputError):
                optimize(cl, m, "global", mode)
            continue
        res = optimize(cl, m, "global", mode)
        assert len(res.reconf) == best[0]
        assert close(float(res.energy.sum()), best[1]), (trial, float(res.energy.sum()), best)
        assert res.evaluation.feasible.all()
        seen_rc += best[0] > 0
        # the same program under the paper's model never reconfigures
        free = optimize(cl, m.with_changes(cut=CutSettings(allow_swings=True)), "global", mode)
        assert len(free.reconf) == 0
    assert seen_rc >= 3


def test_local_follows_the_rule_of_spec_9(esamo_strict):
    ms = machines(esamo_strict)
    rng = np.random.default_rng(9)
    seen = {"rc": 0, "fail": 0, "ok": 0}
    for trial in range(200):
        m = list(ms.values())[trial % len(ms)]
        if trial % 4 == 3:
            xyz, axis, contour = ref.random_program(rng, 2, trial % 8 == 7, n_per=(2, 6))
        else:
            n = int(rng.integers(2, 12))
            xyz, axis = ref.random_path(rng, n, az_step_deg=170.0)
            contour = [0] * n
        if m is ms["low_z"]:
            xyz = [(x, y, z + 80.0) for x, y, z in xyz]
        try:
            cl, plan, rt, adm = problem(m, xyz, axis, contour, "absolute", rng=rng,
                                        p=[1.0, 0.5, -0.8, 0.7, -0.95, -0.6][trial % 6])
        except InputError:
            continue
        a, aoff = flat(plan, adm)
        roff, rw = _repose_table(plan, m, "absolute")
        want, wfail = rr.local_rc_reference(rt)
        if wfail is not None:
            seen["fail"] += 1
            with pytest.raises(InfeasibleError) as ei:
                solve_local(plan.cands, plan.kind, plan.d2, plan.feed, Dynamics.of(m), a, aoff, roff, rw)
            assert ei.value.index == wfail
            continue
        choice, pre = solve_local(plan.cands, plan.kind, plan.d2, plan.feed, Dynamics.of(m), a, aoff, roff, rw)
        got = [(int(pre[k]) if pre[k] >= 0 else int(choice[k]), int(choice[k])) for k in range(plan.n_nodes)]
        assert got == list(want), trial
        # the table made lazily, node by node where the rule needs it, gives the same
        lazy = np.where(roff >= 0, -2, -1).astype(np.int64)
        K = np.diff(plan.cands.offsets)
        c2, p2 = solve_local(plan.cands, plan.kind, plan.d2, plan.feed, Dynamics.of(m), a, aoff, lazy, np.empty(0),
                             lambda j: rw[roff[j]:roff[j] + K[j] * K[j]])
        assert list(c2) == list(choice) and list(p2) == list(pre)
        seen["rc" if any(p != q for p, q in got) else "ok"] += 1
    assert min(seen.values()) >= 5, seen


def helix(wind_deg, step_deg=5.0, beta_deg=30.0, radius=200.0, rise=100.0):
    """A helical contour whose tool axis (tilted 30 deg outwards) winds ``wind_deg`` from azimuth 0."""
    n = int(round(wind_deg / step_deg)) + 1
    az = np.radians(np.linspace(0.0, wind_deg, n))
    xyz = np.column_stack([2000 + radius * np.cos(az), 1200 + radius * np.sin(az), np.linspace(0.0, rise, n)])
    b = math.radians(beta_deg)
    axis = np.column_stack([np.sin(b) * np.cos(az), np.sin(b) * np.sin(az), np.full(n, math.cos(b))])
    return CLData.from_arrays(xyz, axis, labels=["helix"], path="helix.csv")


def test_helix_of_800_degrees_needs_exactly_one_reconfiguration(esamo_strict):
    """C range 720 deg: a winding of 700 deg fits (from C = -360), 800 deg does not."""
    m = esamo_strict
    for wind, want in ((700.0, 0), (800.0, 1)):
        cl = helix(wind)
        res = optimize(cl, m, "global")
        s = summarize(res)
        assert s["reconfigurations"] == want and s["swings"] == 0, (wind, s["reconfigurations"])
        assert np.max(np.abs(res.dc[1:])) <= 5.0 + 1e-9          # no step turns C more than the path
        if want:
            (p,) = s["reconfigure_points"]
            assert 0 < p["index"] < cl.n - 1 and p["contour"] == 0
            # the pose before it and after it are poses of that point, of C 360 deg or B apart
            assert (abs(res.C[p["index"]] - p["c_before_deg"]) > 170.0
                    or np.sign(res.B[p["index"]]) != np.sign(p["b_before_deg"]))
        # under the paper's model global swings instead
        free = summarize(optimize(cl, m.with_changes(cut=CutSettings(allow_swings=True)), "global"))
        assert free["reconfigurations"] == 0 and free["swings"] == want


def test_no_sequence_even_with_reconfigurations_names_contour_and_line(esamo_strict):
    """B limits that keep B > 0 forbid the vertical re-pose: the 800 deg helix has no sequence."""
    m = esamo_strict.with_changes(b_deg=(5.0, 135.0))
    cl = helix(800.0)
    with pytest.raises(InputError) as ei:
        optimize(cl, m, "global")
    msg = str(ei.value)
    assert "contour 'helix'" in msg and "even with reconfigurations" in msg and ei.value.line is not None
    assert msg.startswith(f"helix.csv:{ei.value.line}: ")
    # 700 deg still fits
    assert summarize(optimize(helix(700.0), m, "global"))["reconfigurations"] == 0
    with pytest.raises(InputError) as ei:
        optimize(cl, m, "local")
    assert "local: no admissible, feasible step in contour 'helix'" in str(ei.value)


def test_interior_nodes_are_inside_contours():
    kind = np.array([1, 0, 0, 1, 0, 1, 0, 0, 0], np.int8)

    class P:
        n_nodes = len(kind)

    P.kind = kind
    assert list(np.flatnonzero(interior_nodes(P))) == [1, 6, 7]


def test_report_and_compare_mark_the_reconfigurations(esamo_strict):
    """compare's table has a reconfigurations row; the HTML report marks each one (C before and
    after, in the angle plot and the 3D path) and counts them beside the swings."""
    from laserpose.core.compare import compare_rows, run_both
    from laserpose.core.demo import demo_cl
    from laserpose.report.html import write_report
    results = run_both(demo_cl(), esamo_strict, "absolute")
    sums = {k: summarize(v) for k, v in results.items()}
    rows = {r[0]: r[1:] for r in compare_rows(sums)}
    assert rows["reconfigurations"][:2] == ["1", "0"] and rows["swings (|dC| > 90 deg)"][:2] == ["0", "0"]
    html = write_report(results, esamo_strict)
    assert html.count("local: reconfiguration (laser off)") == 1
    assert html.count("local reconfigurations (laser off)") == 1
    assert "global: reconfiguration" not in html
    assert "swings 0 · reconfigurations 1" in html and "swings 0 · reconfigurations 0" in html


@pytest.mark.parametrize("mode", MODES)
def test_repose_table_is_repose_entry_by_entry(esamo_strict, mode):
    """The table (each candidate's B moves worked out once) holds exactly what :func:`repose` gives
    pair by pair: the same bits, inf where it is not ok or b' = b; on every machine of the brute-force
    tests and some whose travel, B limits or torques refuse re-poses."""
    from laserpose.core.program import _limits
    from laserpose.core.reconfigure import repose
    from laserpose.core.energy import mode_code
    rng = np.random.default_rng(23 + MODES.index(mode))
    seen = {"ok": 0, "refused": 0}
    ms = dict(machines(esamo_strict), tight_x=esamo_strict.with_changes(x_mm=(1750.0, 4500.0)),
              z_edge=esamo_strict.with_changes(z_mm=(0.0, 805.0)),     # C turns and B = 0 leave the travel
              b_pos=esamo_strict.with_changes(b_deg=(5.0, 135.0)),     # B = 0 outside the B limits
              # a re-pose turns at F / k_dl = 2 rad/s: over M_max / k_E for C, for B
              slow_c=esamo_strict.with_changes(k_e_c_nms=12.0), slow_b=esamo_strict.with_changes(k_e_b_nms=6.0),
              x_edge=esamo_strict)                                     # X travel set per path, below
    for name, m in ms.items():
        for trial in range(6):
            n = int(rng.integers(3, 9))
            xyz, axis = ref.random_path(rng, n, az_step_deg=120.0,
                                        beta_deg=(10.0, 40.0) if name == "b_pos" else (3.0, 40.0))
            if name == "low_z":
                xyz = [(x, y, z + 80.0) for x, y, z in xyz]
            cl = CLData(xyz=np.array(xyz, float), axis=np.array(axis, float), contour=np.zeros(n, np.int64),
                        labels=["0"], lines=np.arange(2, n + 2), path="t.csv")
            try:
                plan = build_plan(cl, m)
            except InputError:
                continue
            if name == "x_edge":
                # the X travel starts between the lowest pivot X of a pose and that pose retracted:
                # every pose stays, its B move about the retracted tip leaves the travel
                c = plan.cands
                xr = c.x + m.reconfigure_mm * np.repeat(plan.axis[:, 0], np.diff(c.offsets))
                if xr.min() >= c.x.min():
                    continue
                m = esamo_strict.with_changes(x_mm=(0.5 * (xr.min() + c.x.min()), 4500.0))
                plan = build_plan(cl, m)
            roff, rw = _repose_table(plan, m, mode)
            lim, blim, _ = _limits(m)
            dyn = Dynamics.of(m).vector()
            o = plan.cands.offsets
            for p in range(plan.n_nodes):
                if roff[p] < 0:
                    continue
                K = o[p + 1] - o[p]
                for b in range(K):
                    for b2 in range(K):
                        got = rw[roff[p] + b * K + b2]
                        if b == b2:
                            assert got == math.inf
                            continue
                        wf, kin, _, ok = repose(*plan.xyz[p], *plan.axis[p], plan.cands.b[o[p] + b],
                                                plan.cands.c[o[p] + b], plan.cands.b[o[p] + b2],
                                                plan.cands.c[o[p] + b2], m.reconfigure_mm, m.l1_mm, m.l2_mm, lim,
                                                blim, m.rapid_si, dyn, mode_code(mode))
                        assert got == (wf + kin if ok else math.inf), (name, p, b, b2)
                        seen["ok" if ok else "refused"] += 1
    assert seen["ok"] > 100 and seen["refused"] > 20, seen
