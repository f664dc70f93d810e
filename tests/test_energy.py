"""Energy model (SPEC 3 and 8; paper eq 12-22) against the paper's speeds and tests/reference.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref

from laserpose.core.energy import CUT, KINETIC_MODES, RAPID, Dynamics, evaluate, kappa, mode_code, segment
from laserpose.core.model import CLData
from laserpose.core.program import build_plan, optimize, result_of

MODES = ("absolute", "positive", "signed")


def segment_terms(d2, db, dc, feed, dyn: Dynamics) -> dict:
    """The compiled eq 12-20 helper of the core, its values by name (``t`` = L / F)."""
    L, wb, wc, E, Wf, ok = segment(float(d2), float(db), float(dc), float(feed), *dyn.vector().tolist())
    return {"L": L, "t": L / feed, "wb": wb, "wc": wc, "E": E, "Wf": Wf, "feasible": ok}


def deg_speeds(machine, b0, c0, b1, c1, d2=0.0):
    s = segment_terms(d2, math.radians(b1 - b0), math.radians(c1 - c0), machine.feed_si, Dynamics.of(machine))
    return abs(math.degrees(float(s["wb"]))), abs(math.degrees(float(s["wc"])))


# ----------------------------------------------------------------------------------------------
# The paper's angular speeds (section 5.2)

def test_paper_step_42_43(esamo):
    # (7.97, 355.51) -> (-7.41, 180.12), the tip not moving: omega = F/k_dl * dtheta/|dtheta|.
    wb, wc = deg_speeds(esamo, 7.97, 355.51, -7.41, 180.12)
    assert wc == pytest.approx(114.15, abs=0.01)
    # The published angles are rounded to 0.01 deg; from them eq 12-14 give 10.010 deg/s,
    # and the paper prints 10.00. Its inputs, each +-0.005 deg, allow omega_B in
    # [10.0037, 10.0167], which meets the printed 10.00 +- 0.005: consistent with the paper.
    assert wb == pytest.approx(10.00, abs=0.011)
    lo = min(deg_speeds(esamo, 0, 0, -(15.38 + s * 0.01), -(175.39 + t * 0.01))[0]
             for s in (-1, 1) for t in (-1, 1))
    assert lo <= 10.005


def test_paper_step_91_92(esamo):
    wb, wc = deg_speeds(esamo, 0.0, 0.0, 25.95, -177.96)
    assert wb == pytest.approx(16.54, abs=0.01)
    assert wc == pytest.approx(113.39, abs=0.01)


def test_pure_rotation_speed_is_feed_over_kdl(esamo):
    # with the tip still, |omega| = F / k_dl = 0.3 / 0.15 = 2 rad/s along the rotation
    s = segment_terms(0.0, 0.3, 0.4, esamo.feed_si, Dynamics.of(esamo))
    assert math.hypot(float(s["wb"]), float(s["wc"])) == pytest.approx(2.0, rel=1e-14)
    assert float(s["t"]) == pytest.approx(0.15 * 0.5 / 0.3, rel=1e-14)


def test_segment_by_hand(esamo):
    # tip 30 mm, dB = 0.1 rad, dC = -0.2 rad on the paper's machine
    L = math.sqrt(0.03 ** 2 + 0.15 ** 2 * (0.01 + 0.04))
    wb, wc = 0.3 * 0.1 / L, 0.3 * -0.2 / L
    E = 0.5 * 0.06 * wb ** 2 + 0.5 * 0.4 * wc ** 2
    Wf = (8.0 - 0.8 * abs(wb)) * 0.1 + (18.0 - 1.8 * abs(wc)) * 0.2
    s = segment_terms(0.03 ** 2, 0.1, -0.2, esamo.feed_si, Dynamics.of(esamo))
    for key, v in (("L", L), ("t", L / 0.3), ("wb", wb), ("wc", wc), ("E", E), ("Wf", Wf)):
        assert float(s[key]) == pytest.approx(v, rel=1e-13), key
    assert bool(s["feasible"])


def test_segment_terms_match_reference(esamo, weak, heavy, rng):
    for m in (esamo, weak, heavy):
        d = ref.Dyn(m)
        n = 500
        d2 = rng.uniform(0, 0.01, n) * (rng.random(n) < 0.8)
        db = rng.normal(0, 0.5, n) * (rng.random(n) < 0.7)
        dc = rng.normal(0, 2.0, n) * (rng.random(n) < 0.7)
        for q in range(n):
            s = segment_terms(d2[q], db[q], dc[q], m.feed_si, Dynamics.of(m))
            r = ref.segment(d2[q], db[q], dc[q], d.F, d)
            for key in ("L", "t", "wb", "wc", "E", "Wf"):
                assert float(s[key]) == pytest.approx(r[key], rel=1e-12, abs=1e-15), key
            assert bool(s["feasible"]) == r["feasible"]


def test_infeasible_segments_are_flagged(weak):
    # weak: M/k_E = 1 rad/s on both axes, below F/k_dl = 2 rad/s
    dyn = Dynamics.of(weak)
    F = weak.feed_si
    # tip still, C turning: |omega_C| = 2 rad/s > 1: infeasible
    assert not bool(segment_terms(0.0, 0.0, 0.5, F, dyn)["feasible"])
    # tip 100 mm, dC = 20 deg: omega_C = 0.3 * 0.349 / 0.1129 = 0.928 rad/s: feasible
    s = segment_terms(0.1 ** 2, 0.0, math.radians(20.0), F, dyn)
    assert float(s["wc"]) == pytest.approx(0.3 * math.radians(20) / math.hypot(0.1, 0.15 * math.radians(20)))
    assert bool(s["feasible"])
    # the B axis alone can make it infeasible too
    assert not bool(segment_terms(0.0, 0.5, 0.0, F, dyn)["feasible"])
    # exactly at the limit is feasible (torque >= 0): dC with L such that omega = 1 rad/s
    dc = 0.2
    d = math.sqrt((0.3 * dc) ** 2 - (0.15 * dc) ** 2)   # L = 0.3 dc -> omega = 1
    s = segment_terms(d * d, 0.0, dc, F, dyn)
    assert float(s["wc"]) == pytest.approx(1.0, rel=1e-12)


def test_torque_exactly_zero_is_feasible():
    """SPEC 3: infeasible only where a torque is below zero. Powers of two make the B torque
    exactly 0 (L = k_dl |dB| = 0.125 m, omega_B = F dB / L = 1 rad/s, M_Bmax = k_EB = 1)."""
    L, wb, wc, E, Wf, ok = segment(0.0, 0.25, 0.0, 0.5, 0.5, 0.06, 0.4, 1.0, 5.0, 1.0, 1.0)
    assert (L, wb, wc) == (0.125, 1.0, 0.0) and Wf == 0.0 and ok
    assert not segment(0.0, 0.25, 0.0, 0.5, 0.5, 0.06, 0.4, 0.999, 5.0, 1.0, 1.0)[5]


def test_zero_length_segment_is_zero(esamo):
    s = segment_terms(0.0, 0.0, 0.0, esamo.feed_si, Dynamics.of(esamo))
    for key in ("L", "t", "wb", "wc", "E", "Wf"):
        assert float(s[key]) == 0.0
    assert bool(s["feasible"])


def test_kappa():
    want = {"absolute": [2.0, 0.0, 3.0], "positive": [0.0, 0.0, 3.0], "signed": [-2.0, 0.0, 3.0]}
    for mode, values in want.items():
        assert [kappa(de, mode_code(mode)) for de in (-2.0, 0.0, 3.0)] == values
    assert [mode_code(m) for m in KINETIC_MODES] == [0, 1, 2]
    with pytest.raises(ValueError, match="unknown kinetic mode 'nope'"):
        mode_code("nope")


@pytest.mark.parametrize("mode", MODES)
def test_kappa_keeps_nan(mode):
    """SPEC 3's max(dE, 0) of an undefined dE is undefined: NaN in every mode, never a cost of 0
    (the solver's and evaluate's kinetic terms are this one helper)."""
    assert math.isnan(kappa(math.nan, mode_code(mode)))
    assert kappa(-math.inf, mode_code(mode)) == {"absolute": math.inf, "positive": 0.0, "signed": -math.inf}[mode]


def test_evaluate_kinetic_term_keeps_nan():
    """A NaN angle makes the energy NaN in positive mode too (no silent zero)."""
    B = np.array([0.0, math.nan, 0.1])
    C = np.zeros(3)
    kind = np.array([CUT, CUT, CUT], np.int8)
    dyn = Dynamics(0.15, 0.06, 0.4, 8.0, 18.0, 0.8, 1.8)
    for mode in MODES:
        ev = evaluate(kind, 1e-4, 0.3, 0.0, B, C, dyn, mode)
        assert math.isnan(ev.total), mode


# ----------------------------------------------------------------------------------------------
# evaluate() against the reference, on random candidate sequences

def check_evaluate(machine, xyz, axis, contour, rng, mode, trials=5):
    cl = CLData.from_arrays(xyz, axis, contour)
    plan = build_plan(cl, machine)
    cands = plan.cands
    counts = cands.counts
    for _ in range(trials):
        choice = np.array([rng.integers(0, k) for k in counts])
        idx = cands.offsets[:-1] + choice
        B, C = cands.b[idx], cands.c[idx]
        ev = evaluate(plan.kind, plan.d2, plan.feed, plan.extra_time, B, C, Dynamics.of(machine), mode)
        res = result_of(cl, plan, machine, choice, "global", mode)
        Bp, Cp = np.radians(res.B), np.radians(res.C)
        r = ref.program_energy([tuple(p) for p in cl.xyz], [tuple(a) for a in cl.axis], list(cl.contour),
                               Bp, Cp, machine, mode)
        assert ev.total == pytest.approx(r["total"], rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(res.energy, r["energy"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.friction, r["friction"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.kinetic, r["kinetic"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.time, r["time"], rtol=1e-12, atol=1e-15)
        assert float(res.rapid_energy.sum()) == pytest.approx(r["rapid_energy"], rel=1e-9, abs=1e-12)
        assert bool(ev.feasible.all()) == r["feasible"]


@pytest.mark.parametrize("mode", MODES)
def test_evaluate_single_path_matches_reference(esamo, heavy, weak, rng, mode):
    for m in (esamo, heavy, weak):
        for _ in range(4):
            xyz, axis = ref.random_path(rng, int(rng.integers(2, 12)))
            check_evaluate(m, xyz, axis, [0] * len(xyz), rng, mode)


@pytest.mark.parametrize("mode", MODES)
def test_evaluate_program_matches_reference(esamo, rng, mode):
    fast = esamo.with_changes(rapid_mm_min=60000.0)
    for m in (esamo, fast):
        for via in (False, True):
            for _ in range(3):
                xyz, axis, contour = ref.random_program(rng, int(rng.integers(2, 4)), via)
                check_evaluate(m, xyz, axis, contour, rng, mode)


def test_evaluate_one_point_is_zero(esamo):
    cl = CLData.from_arrays([ref.CENTER], [ref.axis_of(10, 10)])
    res = optimize(cl, esamo)
    assert res.energy.tolist() == [0.0] and res.time.tolist() == [0.0]


def test_signed_mode_telescopes(esamo, rng):
    # the paper's eq 17 read literally: kinetic terms of a path sum to zero
    xyz, axis = ref.random_path(rng, 9)
    res = optimize(CLData.from_arrays(xyz, axis), esamo, "global", "signed")
    assert abs(float(res.kinetic.sum())) <= 1e-12 * max(1.0, float(np.abs(res.kinetic).sum()))
    assert float(res.energy.sum()) == pytest.approx(float(res.friction.sum()), rel=1e-12)


def test_node_energies_by_hand(esamo):
    """Three points, one contour: spell out eq 17 and 21 with the head at rest at both ends."""
    xyz = [(2000.0, 1200.0, 100.0), (2030.0, 1200.0, 100.0), (2030.0, 1240.0, 100.0)]
    axis = [ref.axis_of(10.0, 0.0), ref.axis_of(15.0, 20.0), ref.axis_of(12.0, 60.0)]
    cl = CLData.from_arrays(xyz, axis)
    plan = build_plan(cl, esamo)
    choice = np.array([1, 1, 1])       # the B > 0, C in (-180, 180] candidate each
    idx = plan.cands.offsets[:-1] + choice
    B, C = plan.cands.b[idx], plan.cands.c[idx]
    np.testing.assert_allclose(np.degrees(B), [10, 15, 12], atol=1e-9)
    np.testing.assert_allclose(np.degrees(C), [0, 20, 60], atol=1e-9)
    d = ref.Dyn(esamo)
    s1 = ref.segment(0.03 ** 2, B[1] - B[0], C[1] - C[0], d.F, d)
    s2 = ref.segment(0.04 ** 2, B[2] - B[1], C[2] - C[1], d.F, d)
    for mode in MODES:
        k = lambda x: ref.kappa(x, mode)  # noqa: E731
        want = [k(s1["E"]), s1["Wf"] + k(s2["E"] - s1["E"]), s2["Wf"] + k(-s2["E"])]
        res = result_of(cl, plan, esamo, choice, "global", mode)
        np.testing.assert_allclose(res.energy, want, rtol=1e-12)
        np.testing.assert_allclose(res.time, [0.0, s1["t"], s2["t"]], rtol=1e-12)


def test_rapid_segment_is_rest_to_rest(esamo):
    """Two one-segment contours: the rapid move costs Wf + kappa(E) + kappa(-E) at the rapid feed."""
    m = esamo.with_changes(rapid_mm_min=36000.0)
    xyz = [(2000.0, 1200.0, 100.0), (2010.0, 1200.0, 100.0), (2300.0, 1300.0, 100.0), (2310.0, 1300.0, 100.0)]
    axis = [ref.axis_of(10.0, 0.0), ref.axis_of(10.0, 5.0), ref.axis_of(30.0, 90.0), ref.axis_of(30.0, 95.0)]
    cl = CLData.from_arrays(xyz, axis, [0, 0, 1, 1])
    plan = build_plan(cl, m)
    assert list(plan.kind[1:]) == [CUT, RAPID, CUT]
    choice = np.array([1, 1, 1, 1])
    idx = plan.cands.offsets[:-1] + choice
    B, C = plan.cands.b[idx], plan.cands.c[idx]
    d = ref.Dyn(m)
    assert d.F_rapid == pytest.approx(0.6)
    r = ref.segment(((2300 - 2010) / 1000) ** 2 + (0.1) ** 2, B[2] - B[1], C[2] - C[1], 0.6, d)
    for mode in MODES:
        res = result_of(cl, plan, m, choice, "global", mode)
        rk = ref.kappa(r["E"], mode) + ref.kappa(-r["E"], mode)
        assert float(res.rapid_energy[2]) == pytest.approx(r["Wf"] + rk, rel=1e-12)
        assert float(res.time[2]) == pytest.approx(r["L"] / 0.6, rel=1e-12)
        assert bool(res.rapid[2]) and not res.rapid[1] and not res.rapid[3]
        # point 1 ends contour 0 (kappa(0 - E_1)); point 2 starts contour 1 (kappa(E_3 - 0))
        s1 = ref.segment(0.01 ** 2, B[1] - B[0], C[1] - C[0], d.F, d)
        s3 = ref.segment(0.01 ** 2, B[3] - B[2], C[3] - C[2], d.F, d)
        assert float(res.energy[1]) == pytest.approx(s1["Wf"] + ref.kappa(-s1["E"], mode), rel=1e-12)
        assert float(res.energy[2]) == pytest.approx(r["Wf"] + rk + ref.kappa(s3["E"], mode), rel=1e-12)


def test_repeated_points_cost_nothing(esamo, rng):
    xyz, axis = ref.random_path(rng, 6)
    xyz2 = xyz[:3] + [xyz[2], xyz[2]] + xyz[3:]
    axis2 = axis[:3] + [axis[2], axis[2]] + axis[3:]
    for mode in MODES:
        a = optimize(CLData.from_arrays(xyz, axis), esamo, "global", mode)
        b = optimize(CLData.from_arrays(xyz2, axis2), esamo, "global", mode)
        assert float(b.energy.sum()) == pytest.approx(float(a.energy.sum()), rel=1e-12)
        assert b.energy[3] == 0.0 and b.energy[4] == 0.0 and b.time[3] == 0.0 and b.time[4] == 0.0
        assert list(b.repeat) == [False, False, False, True, True, False, False, False]
        for arr in (b.X, b.Y, b.Z, b.B, b.C):
            assert arr[3] == arr[2] and arr[4] == arr[2]
        assert float(b.time.sum()) == pytest.approx(float(a.time.sum()), rel=1e-12)


@pytest.mark.parametrize("mode", MODES)
def test_retract_and_approach(esamo, rng, mode):
    """SPEC 8: with retract_mm > 0 the rapid segment joins the retracted tip points, and each
    retract / approach takes retract_mm / F_rapid."""
    m = esamo.with_changes(rapid_mm_min=30000.0,
                           nc=esamo.nc.__class__(dialect="linuxcnc", retract_mm=5.0))
    for via in (False, True):
        xyz, axis, contour = ref.random_program(rng, 3, via)
        cl = CLData.from_arrays(xyz, axis, contour)
        res = optimize(cl, m, "global", mode)
        r = ref.program_energy([tuple(p) for p in cl.xyz], [tuple(a) for a in cl.axis], contour,
                               np.radians(res.B), np.radians(res.C), m, mode)
        np.testing.assert_allclose(res.energy, r["energy"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.time, r["time"], rtol=1e-12, atol=1e-15)


def test_retract_by_hand(esamo):
    # two one-segment contours with vertical-ish axes, B and C identical across the rapid move:
    # the rapid segment runs between the retracted tips, 300 mm apart in x, 0 in z
    m = esamo.with_changes(rapid_mm_min=30000.0, nc=esamo.nc.__class__(retract_mm=5.0))
    a = ref.axis_of(10.0, 0.0)
    xyz = [(2000.0, 1200.0, 0.0), (2010.0, 1200.0, 0.0), (2310.0, 1200.0, 0.0), (2320.0, 1200.0, 0.0)]
    cl = CLData.from_arrays(xyz, [a] * 4, [0, 0, 1, 1])
    res = optimize(cl, m)
    assert np.all(np.diff(res.B) == 0) and np.all(np.diff(res.C) == 0)
    assert res.time[2] == pytest.approx(0.300 / 0.5 + 2 * 0.005 / 0.5, rel=1e-12)
    assert res.energy[2] == 0.0
