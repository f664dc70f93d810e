"""The demo loop (a closed loop like the paper's Fig. 4): global avoids the swing local makes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref

from laserpose.core.demo import demo_cl, demo_csv_text, demo_loop
from laserpose.core.kinematics import forward
from laserpose.core.program import build_plan, optimize
from laserpose.core.summary import summarize


@pytest.fixture(scope="module")
def results():
    """Both methods on the demo under the paper's model (``allow_swings``)."""
    from laserpose.machine import CutSettings, load_machine
    m = load_machine("esamo-2545").with_changes(cut=CutSettings(allow_swings=True))
    cl = demo_cl()
    return m, cl, {k: optimize(cl, m, k) for k in ("global", "local")}


@pytest.fixture(scope="module")
def strict():
    """Both methods on the demo by default: admissible pairs, reconfigurations (SPEC 9)."""
    from laserpose.machine import load_machine
    m = load_machine("esamo-2545")
    cl = demo_cl()
    return m, cl, {k: optimize(cl, m, k) for k in ("global", "local")}


def test_by_default_global_neither_swings_nor_reconfigures_local_reconfigures_where_it_swung(results, strict):
    m, cl, res = strict
    g, loc = summarize(res["global"]), summarize(res["local"])
    assert g["swings"] == 0 and g["reconfigurations"] == 0
    # global's poses are those of the paper's model (its optimum makes no swing)
    assert g["total_energy_j"] == pytest.approx(summarize(results[2]["global"])["total_energy_j"], rel=1e-12)
    assert loc["swings"] == 0 and loc["reconfigurations"] == 1
    # the paper's local swings into point s; the default one reconfigures at s - 1, at the C limit
    paper = results[2]["local"]
    s = int(np.flatnonzero(np.abs(paper.dc) > 90.0)[0])
    (point,) = loc["reconfigure_points"]
    assert point["index"] == s - 1 and point["contour"] == 0
    assert point["c_before_deg"] == pytest.approx(paper.C[s - 1], abs=1e-9)
    assert point["c_before_deg"] < -350.0
    # after it, every step is small; the axes CSV row of the point holds the pose after it
    assert np.max(np.abs(res["local"].dc)) < 10.0
    assert abs(res["local"].C[s - 1] - point["c_before_deg"]) > 90.0
    # the local energy counts the re-pose: more than the paper's local with its swing
    assert loc["total_energy_j"] > summarize(paper)["total_energy_j"]


def test_demo_loop_shape():
    pts = demo_loop()
    assert pts.shape == (101, 6)
    np.testing.assert_array_equal(pts[0], pts[-1])            # closed: the first point repeated
    norms = np.linalg.norm(pts[:, 3:], axis=1)
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)
    tilt = np.degrees(np.arccos(pts[:, 5]))
    assert tilt.min() > 3.0 and tilt.max() < 15.0             # a few degrees off vertical
    az = np.unwrap(np.arctan2(pts[:, 4], pts[:, 3]))
    assert abs(math.degrees(az[-1] - az[0])) == pytest.approx(360.0, abs=1e-6)   # winds once round


def test_demo_csv_text_holds_the_loop():
    lines = [ln for ln in demo_csv_text().splitlines() if ln and not ln.startswith("#")]
    assert lines[0] == "x,y,z,i,j,k"
    vals = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    np.testing.assert_array_equal(vals, demo_loop())


def test_global_makes_no_swing_local_does(results):
    m, cl, res = results
    g, loc = summarize(res["global"]), summarize(res["local"])
    assert g["swings"] == 0
    assert loc["swings"] >= 1
    # the swing is a large C step, as in the paper's points 43 and 92
    assert loc["max_step_c_deg"] > 90.0
    assert g["max_step_c_deg"] < 90.0
    # independently of summarize(): |dC| along the path
    assert np.max(np.abs(np.diff(res["global"].C))) < 90.0
    assert np.max(np.abs(np.diff(res["local"].C))) > 90.0


def test_global_saves_at_least_a_quarter(results):
    m, cl, res = results
    eg = float(res["global"].energy.sum())
    el = float(res["local"].energy.sum())
    assert eg <= 0.75 * el, (eg, el)
    # both totals are what the reference makes of the chosen poses
    for r in res.values():
        want = ref.program_energy([tuple(p) for p in cl.xyz], [tuple(a) for a in cl.axis], list(cl.contour),
                                  np.radians(r.B), np.radians(r.C), m)
        assert float(r.energy.sum()) == pytest.approx(want["total"], rel=1e-9)


def test_local_starts_by_the_start_rule_and_hits_the_c_limit(results):
    m, cl, res = results
    loc = res["local"]
    plan = build_plan(cl, m)
    s = plan.cands.of(0)
    b0, c0 = np.degrees(plan.cands.b[s]), np.degrees(plan.cands.c[s])
    pool = np.flatnonzero(b0 >= 0)
    assert loc.B[0] == pytest.approx(b0[pool[np.argmin(np.abs(c0[pool]))]])
    assert loc.C[0] == pytest.approx(c0[pool[np.argmin(np.abs(c0[pool]))]])
    assert loc.C[0] == pytest.approx(-60.0, abs=15.0)
    # it runs towards -360 and swings when it would pass the limit
    assert loc.C.min() < -300.0


def test_demo_poses_reproduce_the_loop(results):
    m, cl, res = results
    for r in res.values():
        tip, ax = forward(r.X, r.Y, r.Z, np.radians(r.B), np.radians(r.C), m.l1_mm, m.l2_mm)
        assert np.max(np.abs(tip - cl.xyz)) <= 1e-9
        assert np.max(np.abs(ax - cl.axis)) <= 1e-12
