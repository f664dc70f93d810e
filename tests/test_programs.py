"""Programs of several contours: APT CLDATA in, via points and retract checked by hand (SPEC 8)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from clirun import read_axes_csv
from energy_numpy import segment_terms

from laserpose.cli import main
from laserpose.core.energy import Dynamics
from laserpose.core.model import CLData
from laserpose.core.program import optimize
from laserpose.errors import InputError
from laserpose.io.apt import parse_apt
from laserpose.machine import load_machine
from laserpose.nc.parser import parse_nc
from laserpose.nc.post import DIALECTS, NCOptions, write_program
from laserpose.nc.verify import verify_program

ESAMO = load_machine()
S = math.sin(math.radians(5.0))
K = math.cos(math.radians(5.0))

APT = f"""PARTNO/BRACKET $$ from the CAM system
MACHIN/LASER,1
UNITS/MM
CUTTER/0.2
FEDRAT/12000.0,MMPM
TLAXIS/{S},0,{K}
GOTO/2000,1200,100
GOTO/2010,1200,100
GOTO/2020,$
1205,100
SPINDL/ON
RAPID
GOTO/2100,1300,150,0,0,1
RAPID
GOTO/2200,1300,100,0,{S},$
{K}
GOTO/2200,1310,100
CUTCOM/LEFT
CUTCOM/OFF
AIR/ON
END
FINI
"""


def test_apt_contours_continuations_three_value_gotos_and_warnings():
    cl = parse_apt(APT, "part.apt")
    np.testing.assert_array_equal(cl.contour, [0, 0, 0, -1, 1, 1])
    np.testing.assert_allclose(cl.xyz[2], [2020, 1205, 100])
    np.testing.assert_allclose(cl.xyz[3], [2100, 1300, 150])
    # three-value GOTOs keep the last tool axis
    np.testing.assert_allclose(cl.axis[1], [S, 0, K], atol=1e-15)
    np.testing.assert_allclose(cl.axis[5], [0, S, K], atol=1e-15)
    np.testing.assert_array_equal(cl.lines, [7, 8, 9, 13, 15, 17])
    assert cl.info["cl_feed_mm_min"] == [12000.0]
    kinds = [w.split(": ")[1].split()[0] for w in cl.warnings]
    assert kinds == ["CUTCOM", "AIR"]           # one warning per kind, silent statements silent
    assert cl.warnings[0].startswith("part.apt:18:")
    # a statement of neither list is refused at its line (SPEC 10a: never skipped)
    with pytest.raises(InputError, match="FROB: unknown statement") as exc:
        parse_apt(APT.replace("AIR/ON", "FROB/1"), "part.apt")
    assert exc.value.line == 20


def test_apt_inches_are_converted():
    cl = parse_apt("UNITS/INCHES\nGOTO/1,2,3,0,0,1\nFEDRAT/100,IPM\n", "i.apt")
    np.testing.assert_allclose(cl.xyz[0], [25.4, 50.8, 76.2])
    assert cl.info["cl_feed_mm_min"] == [2540.0]


def test_cli_reads_apt_and_warns_about_the_feed(tmp_path, capsys):
    p = tmp_path / "part.apt"
    p.write_text(APT)
    out = tmp_path / "s.json"
    assert main(["optimize", str(p), "--summary-json", str(out), "--nc", str(tmp_path / "p.ngc")]) == 0
    err = capsys.readouterr().err
    assert "CL feed(s) 12000 mm/min used" in err and "CUTCOM statements are skipped" in err
    s = json.loads(out.read_text())
    assert s["cl_feed_mm_min"] == [12000.0]
    assert [c["points"] for c in s["contours"]] == [3, 2]
    assert math.isclose(s["total_energy_j"], sum(c["total_energy_j"] for c in s["contours"]) + s["rapid_energy_j"],
                        rel_tol=1e-12)


def small_program():
    """Two contours of two points each and a via point between them, all hand-sized."""
    ax = [S, 0.0, K]
    xyz = [[2000, 1200, 100], [2010, 1200, 100], [2100, 1300, 150], [2200, 1300, 100], [2200, 1310, 100]]
    axis = [ax, ax, [0, 0, 1], ax, ax]
    return CLData.from_arrays(xyz, axis, contour=[0, 0, -1, 1, 1], labels=["a", "b"], path="small")


def test_via_point_and_retract_by_hand():
    r = 10.0
    m = ESAMO.with_changes(rapid_mm_min=30000.0, nc=ESAMO.nc.__class__(retract_mm=r))
    res = optimize(small_program(), m, "global")
    cl = res.cl
    # One tool axis on both contours: the optimum keeps B and C fixed on them.
    assert np.ptp(res.B[[0, 1, 3, 4]]) == 0 and np.ptp(res.C[[0, 1, 3, 4]]) == 0
    # The via point is vertical and alone in its run: B = 0, C nearest 0 (SPEC 2).
    assert res.B[2] == 0.0 and res.C[2] == 0.0
    # The rapid segments, by hand.
    f_cut = m.feed_mm_min / 60.0     # mm/s
    f_rap = m.rapid_mm_min / 60.0
    dyn = Dynamics.of(m)
    # segment 0->1: 10 mm at the cutting feed, no rotation
    assert math.isclose(res.time[1], 10.0 / f_cut, rel_tol=1e-12)
    # segment 1->2 (rapid): from the retracted tip of point 1 to the via point
    tip_from = cl.xyz[1] + r * cl.axis[1]
    d_mm = np.linalg.norm(cl.xyz[2] - tip_from)
    db = math.radians(res.B[2] - res.B[1])
    dc = math.radians(res.C[2] - res.C[1])
    seg = segment_terms((d_mm / 1000) ** 2, db, dc, f_rap / 1000.0, dyn)
    assert math.isclose(res.time[2], float(seg["t"]) + r / f_rap, rel_tol=1e-12)
    e = float(seg["E"])
    assert math.isclose(res.energy[2], float(seg["Wf"]) + 2 * e, rel_tol=1e-12)
    # segment 2->3 (rapid): from the via point to the point r above contour b's start
    tip_to = cl.xyz[3] + r * cl.axis[3]
    d_mm = np.linalg.norm(tip_to - cl.xyz[2])
    seg = segment_terms((d_mm / 1000) ** 2, math.radians(res.B[3] - res.B[2]),
                        math.radians(res.C[3] - res.C[2]), f_rap / 1000.0, dyn)
    assert math.isclose(res.time[3], float(seg["t"]) + r / f_rap, rel_tol=1e-12)

    # The NC program: retract, rapid to the via point, rapid to the approach start, approach.
    text = write_program(res, DIALECTS["linuxcnc"], NCOptions(retract_mm=r)).decode()
    blocks = [ln for ln in text.splitlines() if ln.startswith(("G0 ", "G1 "))]
    assert len(blocks) == 7      # G0, cut, retract, via, approach start, approach, cut

    def pose(line):
        return [float(w[1:]) for w in line.split("(")[0].split()[1:6]]
    up = np.r_[cl.xyz[1] + r * cl.axis[1] - cl.xyz[1] + [res.X[1], res.Y[1], res.Z[1]], res.B[1], res.C[1]]
    np.testing.assert_allclose(pose(blocks[2]), up, atol=5e-5)
    assert "(retract)" in blocks[2]
    np.testing.assert_allclose(pose(blocks[3])[:3], [res.X[2], res.Y[2], res.Z[2]], atol=5e-5)
    above = np.r_[np.array([res.X[3], res.Y[3], res.Z[3]]) + r * cl.axis[3], res.B[3], res.C[3]]
    np.testing.assert_allclose(pose(blocks[4]), above, atol=5e-5)
    assert "approach" in blocks[4]
    np.testing.assert_allclose(pose(blocks[5]), [res.X[3], res.Y[3], res.Z[3], res.B[3], res.C[3]], atol=5e-5)
    # F of the retract and approach blocks: r at the rapid feed
    f_of = lambda line: float(line.split(" F")[1].split()[0])
    assert math.isclose(f_of(blocks[2]), 60.0 / (r / f_rap), rel_tol=1e-6)
    assert math.isclose(f_of(blocks[5]), 60.0 / (r / f_rap), rel_tol=1e-6)
    # Laser: off before the retract, on after the approach.
    lines = text.splitlines()
    i_ret = lines.index(blocks[2])
    i_app = lines.index(blocks[5])
    assert lines[i_ret - 1] == "M5" and "M3" in lines[i_app + 1:i_app + 3]

    # The verifier reads it back: every CL point matched, the times equal t_s.
    rep = verify_program(parse_nc(text, "small.ngc"), cl, m)
    assert rep.ok, rep.problems
    assert math.isclose(rep.total_time_s, float(res.time.sum()), rel_tol=1e-4)


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso", "sinumerik"])
def test_every_dialect_reads_back_with_times_equal_to_the_model(dialect, tmp_path):
    from laserpose.core.demo import demo_loop
    a = demo_loop(20)
    b = a.copy()
    b[:, 1] += 500.0
    pts = np.vstack([a, b])
    cl = CLData.from_arrays(pts[:, :3], pts[:, 3:], contour=np.r_[np.zeros(len(a)), np.ones(len(b))])
    m = ESAMO.with_changes(nc=ESAMO.nc.__class__(dialect=dialect, pierce_dwell_s=0.5, retract_mm=5.0))
    res = optimize(cl, m, "global")
    text = write_program(res, DIALECTS[dialect], NCOptions(pierce_dwell_s=0.5, retract_mm=5.0,
                                                           block_numbers=True)).decode()
    if dialect == "iso":
        assert text.startswith("%\nO1000\n") and "G04 P500" in text and text.rstrip().endswith("M30\n%")
    if dialect == "sinumerik":
        assert text.startswith("; laserpose") and "G4 F0.500" in text and "M30" in text
    prog = parse_nc(text, "p", dialect=dialect)
    rep = verify_program(prog, cl, m)
    assert rep.ok, rep.problems
    # Block times equal t_s (cut blocks) and the program time equals the model's cycle time.
    assert math.isclose(rep.total_time_s, float(res.time.sum()), rel_tol=1e-4)
    assert math.isclose(prog.dwell_time_s, 1.0, rel_tol=1e-9)
    cut = (res.plan.kind[res.plan.node_of_point] == 0) & ~res.repeat
    cut[0] = False
    matched = rep.match >= 0
    bt = rep.block_times[matched]
    pts_of = rep.match[matched]
    sel = cut[pts_of]
    np.testing.assert_allclose(bt[sel], res.time[pts_of[sel]], rtol=1e-4)


def test_verifier_catches_one_pose_altered(tmp_path, capsys):
    from laserpose.core.demo import demo_csv_text
    cl_path = tmp_path / "loop.csv"
    cl_path.write_text(demo_csv_text(40))
    nc = tmp_path / "loop.ngc"
    assert main(["optimize", str(cl_path), "--nc", str(nc)]) == 0
    assert main(["verify", str(nc), str(cl_path)]) == 0
    good = nc.read_text().splitlines()
    k = next(i for i, ln in enumerate(good) if ln.startswith("G1 X")) + 7
    # line k may be an inner block of a linearised segment (SPEC 9), checked against its chord
    # with the [cut] tolerances 0.01 mm / 0.05 deg: the changes exceed those (X by 3 x, C moves
    # the tip by about (L1 + L2 sin B) x 0.12 deg = 0.8 mm)
    for word, delta in (("X", 0.03), ("C", 0.12)):
        lines = list(good)
        parts = lines[k].split()
        q = next(i for i, w in enumerate(parts) if w.startswith(word))
        dec = 4 if word == "X" else 5
        parts[q] = f"{word}{float(parts[q][1:]) + delta:.{dec}f}"
        lines[k] = " ".join(parts)
        bad = tmp_path / f"bad-{word}.ngc"
        bad.write_text("\n".join(lines) + "\n")
        capsys.readouterr()
        assert main(["verify", str(bad), str(cl_path)]) == 3
        out, err = capsys.readouterr()
        assert f"line {k + 1}" in out and len(err.strip().splitlines()) == 1


def test_axes_csv_marks_via_points(tmp_path):
    p = tmp_path / "part.apt"
    p.write_text(APT)
    ax = tmp_path / "ax.csv"
    assert main(["optimize", str(p), "--axes-csv", str(ax)]) == 0
    cols = read_axes_csv(str(ax))
    np.testing.assert_array_equal(cols["contour"], [0, 0, 0, -1, 1, 1])


def _three_holes():
    """Three small holes, the axis of the middle one mirrored in x: the rapid moves into and out
    of it turn the head further than any step of a cut."""
    from laserpose.core.demo import demo_loop
    a = demo_loop(16)
    b = a.copy()
    b[:, 0] += 800.0
    b[:, 3] *= -1.0
    c = a.copy()
    c[:, 1] += 500.0
    pts = np.vstack([a, b, c])
    contour = np.repeat([0, 1, 2], len(a))
    return CLData.from_arrays(pts[:, :3], pts[:, 3:], contour=contour, labels=["a", "b", "c"])


def test_summary_steps_and_swings_count_cutting_segments_only():
    from laserpose.core.summary import summarize
    cl = _three_holes()
    res = optimize(cl, ESAMO, "global")
    s = summarize(res)
    # Written from SPEC 6 and 8: a cutting step arrives at a point of the same contour as the one
    # before it (a repeated point makes no step).
    p = np.arange(1, cl.n)
    cut = p[(cl.contour[p] == cl.contour[p - 1]) & ~res.repeat[p]]
    rapid = p[cl.contour[p] != cl.contour[p - 1]]
    assert s["max_step_c_deg"] == float(np.abs(res.dc[cut]).max())
    assert s["max_step_b_deg"] == float(np.abs(res.db[cut]).max())
    assert s["swings"] == int(np.sum(np.abs(res.dc[cut]) > 90.0))
    # The rapid moves turn the head further than any cut does: counting them would show.
    assert np.abs(res.dc[rapid]).max() > s["max_step_c_deg"] + 30.0


def test_summary_dwell_is_one_pierce_a_contour():
    from laserpose.core.summary import summarize
    m = ESAMO.with_changes(nc=ESAMO.nc.__class__(pierce_dwell_s=0.25))
    s = summarize(optimize(_three_holes(), m, "global"))
    assert s["dwell_time_s"] == 0.75
    assert s["cycle_time_s"] > 0.0 and len(s["contours"]) == 3


def test_a_step_of_60_degrees_in_c_is_no_swing():
    """SPEC 6: a swing is a cutting step with |dC| > 90 deg; 60 deg is a big step, not a swing."""
    from laserpose.core.summary import summarize
    s10, c10 = math.sin(math.radians(10.0)), math.cos(math.radians(10.0))
    axes = [[s10 * math.cos(math.radians(a)), s10 * math.sin(math.radians(a)), c10] for a in (0.0, 60.0, 60.0)]
    cl = CLData.from_arrays(np.array([[2000.0, 1200.0, 100.0], [2050.0, 1200.0, 100.0], [2100.0, 1200.0, 100.0]]),
                            np.array(axes))
    s = summarize(optimize(cl, ESAMO, "global"))
    assert s["max_step_c_deg"] == pytest.approx(60.0, abs=1e-6) and s["swings"] == 0
    s = summarize(optimize(cl, ESAMO, "local"))
    assert s["max_step_c_deg"] == pytest.approx(60.0, abs=1e-6) and s["swings"] == 0


@pytest.mark.parametrize("output", ["joint", "tcp"])
@pytest.mark.parametrize("method", ["global", "local"])
def test_released_candidates_change_nothing_after_the_solve(method, output):
    """``laserpose optimize`` lets go of the candidates' poses after the solve
    (Result.release_candidates): the linearisation, the program, its check and the summary must
    not need them. Two contours, both methods (local reconfigures twice here), both output modes."""
    from laserpose.core.linearise import linearise_result
    from laserpose.core.summary import cutting_mask, summarize
    from laserpose.nc.checks import check_written_program
    from laserpose.core.demo import demo_loop
    m = load_machine("esamo-2545")
    loop = demo_loop(60)
    pts = np.vstack([loop, loop + [900.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    cl = CLData.from_arrays(pts[:, :3], pts[:, 3:], contour=np.repeat([0, 1], len(loop)))

    def written(release):
        res = optimize(cl, m, method, "absolute")
        if release:
            res.release_candidates()
            assert res.plan.cands.b.size == 0 and res.plan.cands.x.size == 0
        lin = linearise_result(res, output, 0.01, 0.05, cutting=cutting_mask(res))
        opts = NCOptions.of(m, output=output, tip_tol_mm=0.01)
        data = write_program(res, DIALECTS["linuxcnc"], opts, lin)
        check_written_program(data, res, "t.ngc", "linuxcnc", output, 0.01, 0.05)
        return data, json.dumps(summarize(res), sort_keys=True)

    kept, released = written(False), written(True)
    assert released == kept
    assert json.loads(kept[1])["reconfigurations"] == (2 if method == "local" else 0)
    assert (b"reconfigure at point" in kept[0]) == (method == "local")


def test_c_travel_of_the_summary_counts_cutting_segments_only():
    """The summary's ``c_travel_deg`` (SPEC 12's comparison row, docs/choices.md) is the sum of
    |dC| over the cutting segments: two straight contours whose tool axes lean 20 deg towards +X
    and towards +Y (C differs by 90 deg between them, so the rapid move turns C) and turn by 30 deg
    of azimuth along each; the oracle sums |C_i - C_(i-1)| of the result's poses over the pairs of
    points of one contour, from the poses alone."""
    n = 21
    t = np.linspace(0.0, 1.0, n)
    tilt = math.radians(20.0)
    parts = []
    for k, (y, psi0) in enumerate(((1000.0, 0.0), (1200.0, 90.0))):
        psi = np.radians(psi0 + 30.0 * t)
        xyz = np.column_stack([1000.0 + 100.0 * t, np.full(n, y), np.full(n, 100.0)])
        axis = np.column_stack([math.sin(tilt) * np.cos(psi), math.sin(tilt) * np.sin(psi), np.full(n, math.cos(tilt))])
        parts.append((xyz, axis, np.full(n, k)))
    cl = CLData.from_arrays(np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts]),
                            contour=np.concatenate([p[2] for p in parts]), labels=["a", "b"], path="two")
    from laserpose.core.summary import summarize
    res = optimize(cl, load_machine("esamo-2545"))
    s = summarize(res)
    c = np.asarray(res.C, dtype=float)
    contour = np.asarray(res.cl.contour)
    same = (contour[1:] == contour[:-1]) & (contour[1:] >= 0)
    cut = float(np.abs(np.diff(c)[same]).sum())
    rapid = float(np.abs(np.diff(c)[~same]).sum())
    assert rapid > 45.0, (rapid, c)   # the rapid move turns C: counting it would change the sum
    assert cut == pytest.approx(60.0, abs=0.5)   # each contour's azimuth turns by 30 deg
    assert s["c_travel_deg"] == pytest.approx(cut, abs=1e-9)
