"""APT CL data as real CAM systems write it (SPEC 10; issue 12).

The real files are read from ``<repo>/../shared/real-cases/cl/`` (or where ``tests/realcases.py``
finds them; sources in its SOURCES.md); the tests that need them skip where the folder is missing, except
under ``CI=true``. Counts and coordinates are checked against the independent
reader of ``tests/aptref.py``; poses by forward kinematics (SPEC 2, eq 5, 6,
written out here); arcs by their circles; arc senses by tangent continuity.
"""

from __future__ import annotations

import csv
import math
import os
import re
from pathlib import Path

import aptref
import numpy as np
import pytest
from clirun import run_main as cli
from realcases import real_cases_dir

from laserpose.io.apt import AptOptions, parse_apt
from laserpose.io.readers import format_of, read_cl
from laserpose.machine import load_machine

ROOT = Path(__file__).resolve().parents[1]
REAL = (real_cases_dir() or ROOT.parent / "shared" / "real-cases") / "cl"
ESAMO = load_machine("esamo-2545")
FILES = ["creo_profile_circles.ncl", "nx_inch_contour_chamfer_5ax.cls", "nx_inch_variable_axis.cls",
         "nx_planar_contour_circle.cls", "nx_variable_contour_ust_a.cls", "nx_variable_contour_ust_a2.cls",
         "proe_4axis_inch_multax_HEAD.ncl", "swcam_mixed_3ax_side.apt", "swcam_tilt_then_3axis_drill.apt",
         "swcam_tilted_3plus2.apt"]
ABSOLUTE = {"nx_variable_contour_ust_a.cls", "nx_variable_contour_ust_a2.cls"}   # their MCS points the tool down


def real(name: str) -> Path:
    p = REAL / name
    if not p.is_file():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{p} is missing (CI=true: the real CAM files must be there)")
        pytest.skip(f"{p} is missing")
    return p


def frame_of(name):
    return "absolute" if name in ABSOLUTE else "mcs"


def read_both(name):
    p = real(name)
    text = p.read_text("utf-8")
    opts = AptOptions(cl_frame=frame_of(name))
    return text, parse_apt(text, str(p), opts), aptref.read(text, frame_of(name))


# ----------------------------------------------------------------------------------------------
# Counts, coordinates, frames, units

@pytest.mark.parametrize("name", FILES)
def test_real_counts_and_points_match_the_independent_reader(name):
    _, cl, (pts, arcs, fulls) = read_both(name)
    n, contours, via, n_arcs = aptref.counts(pts, arcs)
    assert (cl.n, len(cl.labels), int(np.sum(cl.contour < 0)), cl.info.get("apt_arcs", 0)) == \
        (n, contours, via, n_arcs)
    ref = np.array([p[:6] for p in pts])
    np.testing.assert_allclose(cl.xyz, ref[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cl.axis, ref[:, 3:], rtol=0, atol=1e-12)
    assert list(cl.lines) == [p[7] for p in pts]
    assert len(cl.reader["full_circles"]) == len(fulls)


# The counts measured by tests/aptref.py (points, contours, via points, arcs): a change shows here.
COUNTS = {
    "creo_profile_circles.ncl": (232, 2, 0, 20), "nx_inch_contour_chamfer_5ax.cls": (325, 2, 2, 0),
    "nx_inch_variable_axis.cls": (348, 1, 2, 0), "nx_planar_contour_circle.cls": (685, 1, 2, 19),
    "nx_variable_contour_ust_a.cls": (546, 11, 27, 0), "nx_variable_contour_ust_a2.cls": (20057, 428, 31, 0),
    "proe_4axis_inch_multax_HEAD.ncl": (61, 2, 5, 0), "swcam_mixed_3ax_side.apt": (2833, 31, 61, 65),
    "swcam_tilt_then_3axis_drill.apt": (683, 5, 21, 28), "swcam_tilted_3plus2.apt": (184, 9, 31, 0),
}


@pytest.mark.parametrize("name", FILES)
def test_real_counts(name):
    text = real(name).read_text("utf-8")
    pts, arcs, _ = aptref.read(text, frame_of(name))
    assert aptref.counts(pts, arcs) == COUNTS[name]


@pytest.mark.parametrize("name", sorted(ABSOLUTE))
def test_real_ust_a_needs_absolute_frame(capsys, tmp_path, name):
    """Their MSYS has Z = (0, 0, -1): in the MCS the tool points down; the error names MSYS and the option."""
    p = real(name)
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", tmp_path / "a.csv")
    assert code == 2 and "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert re.match(rf"laserpose: error: {re.escape(str(p))}:11: tool axis \(0, 0, -1\)", line), line
    assert "MSYS at line 3" in line and "--cl-frame absolute" in line
    assert not (tmp_path / "a.csv").exists()


@pytest.mark.parametrize("name", ["nx_inch_variable_axis.cls", "nx_inch_contour_chamfer_5ax.cls"])
def test_real_nx_inch_files_come_out_in_mm(name):
    p = real(name)
    text = p.read_text("utf-8")
    inch = parse_apt(text, str(p))
    mm = parse_apt(text, str(p), AptOptions(units="mm"))
    np.testing.assert_array_equal(inch.xyz, mm.xyz * 25.4)
    # the first GOTO as written, times 25.4
    first = re.search(r"(?m)^GOTO/([^\r\n]*)", text).group(1).split(",")
    np.testing.assert_array_equal(inch.xyz[0], [float(v) * 25.4 for v in first[:3]])
    assert any("no UNITS statement and FEDRAT/IPM" in w and "inches" in w for w in inch.warnings)
    assert any("Tool Path Listing" in w and "ignored" in w for w in inch.warnings)


# nx_inch_contour_chamfer_5ax.cls ends with a departure at feed (no RAPID): its last point cuts.
@pytest.mark.parametrize("name", [f for f in FILES if f.startswith(("nx_", "swcam_")) and "chamfer" not in f])
def test_real_final_retract_is_a_via_point(name):
    _, cl, _ = read_both(name)
    assert cl.contour[-1] == -1
    assert np.all(np.bincount(cl.contour[cl.contour >= 0]) >= 2)    # no one-point contour (laser on at park)


def test_real_msys_absolute_maps_by_origin_and_rotation():
    p = real("nx_planar_contour_circle.cls")
    text = p.read_text("utf-8")
    mcs = parse_apt(text, str(p))
    ab = parse_apt(text, str(p), AptOptions(cl_frame="absolute"))
    R = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])   # columns X = (0,1,0), Y = (1,0,0), Z = X x Y
    np.testing.assert_allclose(ab.xyz, np.array([393.0, -297.5, 3.0]) + mcs.xyz @ R.T, atol=1e-9)
    np.testing.assert_allclose(ab.axis, mcs.axis @ R.T, atol=1e-12)
    assert any("MSYS" in w and "kept in its frame" in w and "(0, 0, -1)" in w for w in mcs.warnings)


def test_real_solidworks_3_value_gotos_take_the_csys_axis():
    """After CSYS is reset to identity the drilling GOTOs have 3 values: +Z, not the tilted 0.29 deg axis."""
    p = real("swcam_tilt_then_3axis_drill.apt")
    cl = parse_apt(p.read_text("utf-8"), str(p))
    tilted = cl.lines < 36
    assert np.allclose(cl.axis[tilted], [0.005061, 0, 0.999987], atol=1e-6)
    assert np.allclose(cl.axis[~tilted], [0, 0, 1], atol=0)


def test_real_cycles_are_lifted_via_points():
    p = real("swcam_tilted_3plus2.apt")
    cl = parse_apt(p.read_text("utf-8"), str(p))
    a = np.array([-0.173648, 0, 0.984808])
    a /= np.linalg.norm(a)
    for line, goto in ((324, (15.756924, 10.0, -6.156343)), (345, (15.756924, 30.0, -6.156343))):
        (q,) = np.flatnonzero(cl.lines == line)
        assert cl.contour[q] == -1
        np.testing.assert_allclose(cl.xyz[q], np.array(goto) + 10.0 * a, atol=1e-9)   # RTRCTO 10
    assert sum("CYCLE" in w and "324, 325, 344, 345" in w for w in cl.warnings) == 1


# ----------------------------------------------------------------------------------------------
# Arcs: on their circles, chords within --arc-tol, full circles whole, senses tangent

@pytest.mark.parametrize("name", ["nx_planar_contour_circle.cls", "creo_profile_circles.ncl",
                                  "swcam_mixed_3ax_side.apt", "swcam_tilt_then_3axis_drill.apt"])
@pytest.mark.parametrize("tol", [0.005, 0.05])
def test_real_arcs_lie_on_their_circles(name, tol):
    p = real(name)
    text = p.read_text("utf-8")
    cl = parse_apt(text, str(p), AptOptions(arc_tol_mm=tol))
    pts, arcs, fulls = aptref.read(text, "mcs", arc_tol=tol)
    assert len(cl.xyz) == len(pts)
    k = 0
    for arc in arcs:
        c, nrm, r = np.array(arc["centre"]), np.array(arc["normal"]), arc["radius"]
        end = int(np.flatnonzero(cl.lines == arc["end_line"])[0])
        inner = np.flatnonzero(cl.lines == arc["line"])
        inner = inner[inner < end]
        inner = inner[inner >= end - arc["points"]]
        seg = cl.xyz[end - arc["points"]:end + 1]          # start, inner points, end
        assert len(inner) == arc["points"] - 1
        d = seg - c
        h = d @ nrm
        radial = np.linalg.norm(d - h[:, None] * nrm, axis=1)
        assert np.all(np.abs(radial[1:-1] - r) <= 1e-9) and np.all(np.abs(h) <= 0.01)
        mid = 0.5 * (seg[1:] + seg[:-1]) - c                # chord midpoints: the farthest from the arc
        hm = mid @ nrm
        sag = r - np.linalg.norm(mid - hm[:, None] * nrm, axis=1)
        assert np.all(sag <= tol + 1e-9), (arc["line"], sag.max())
        k += 1
    assert k == cl.info.get("apt_arcs", 0)
    for f in fulls:                                         # the hole is cut whole, with its length
        end = int(np.flatnonzero(cl.lines == f["end_line"])[0])
        loop = cl.xyz[end - f["points"]:end + 1]
        assert np.allclose(loop[0], loop[-1], atol=1e-4)
        length = np.sum(np.linalg.norm(np.diff(loop, axis=0), axis=1))
        m = f["points"]
        assert length == pytest.approx(2 * m * f["radius"] * math.sin(math.pi / m), rel=1e-6)
        assert length >= 2 * math.pi * f["radius"] * (1 - tol / f["radius"]) - 1e-9
        assert np.all(cl.contour[end - m + 1:end + 1] == cl.contour[end]) and cl.contour[end] >= 0


def _unit(v):
    return v / np.linalg.norm(v)


TANGENT_DEG = 5.0    # a join within 5 deg of one sense's tangent decides the sense (SPEC 10)
# Arcs with a decidable join, of all arcs: NX 19/19, Creo 20/20, SolidWorks 31/65 and 20/28 (the
# corner loops of swcam_mixed's side operation meet their lines at 12.6 deg whichever the sense; full
# circles entered by a plunge have no tangent join). Flipping any system's sense fails this test.
DECIDED = {"nx_planar_contour_circle.cls": 19, "creo_profile_circles.ncl": 20,
           "swcam_mixed_3ax_side.apt": 31, "swcam_tilt_then_3axis_drill.apt": 20}


@pytest.mark.parametrize("name", sorted(DECIDED))
def test_real_arc_senses_are_tangent(name):
    """At every decidable join of an arc with the move before or after it, the reader's arc runs on tangentially.

    The raw CL data (tests/aptref.py, without its senses) gives each arc's circle and the
    neighbouring moves; a join decides where the neighbouring move lies within 5 deg of
    one of the two tangents. The reader's sense is read off its own output points.
    """
    p = real(name)
    text = p.read_text("utf-8")
    cl = parse_apt(text, str(p))
    _, arcs, _ = aptref.read(text, "mcs")
    P = cl.xyz
    decided_arcs = 0
    for arc in arcs:
        c, nrm = np.array(arc["centre"]), np.array(arc["normal"])
        end = int(np.flatnonzero(cl.lines == arc["end_line"])[0])
        start = end - arc["points"]
        # the reader's sense: where its first inner point (or the end) lies from the start
        t_start = _unit(np.cross(nrm, P[start] - c))
        sense = 1.0 if (P[start + 1] - P[start]) @ t_start > 0 else -1.0
        decided = False
        joins = []
        if start >= 1 and np.linalg.norm(P[start] - P[start - 1]) > 1e-9:
            joins.append((_unit(P[start] - P[start - 1]), t_start))
        if end + 1 < cl.n and np.linalg.norm(P[end + 1] - P[end]) > 1e-9:
            joins.append((_unit(P[end + 1] - P[end]), _unit(np.cross(nrm, P[end] - c))))
        for d, t in joins:
            ang = math.degrees(math.acos(max(-1.0, min(1.0, float(d @ t)))))
            if min(ang, 180.0 - ang) <= TANGENT_DEG:       # decidable: one sense is tangent
                decided = True
                # within 5 deg of the reader's sense (its chords turn by at most half a chord angle more)
                assert float(d @ (sense * t)) > 0, (name, arc["line"], ang)
        decided_arcs += decided
    assert decided_arcs == DECIDED[name]


# ----------------------------------------------------------------------------------------------
# The whole way: a real part in its own frame + a work offset -> poses that give back every CL point

def _offset_for(cl):
    """A work offset that puts the part in the middle of the preset's X/Y travel, its top 150 mm up."""
    lo, hi = cl.xyz.min(axis=0), cl.xyz.max(axis=0)
    return (float(2250.0 - 0.5 * (lo[0] + hi[0])), float(1250.0 - 0.5 * (lo[1] + hi[1])), float(150.0 - hi[2]))


def _axes_csv_tips(axes):
    """Rows of an axes CSV, its X, Y, Z, and the tips its poses give by forward kinematics (eq 5)."""
    with open(axes, newline="") as fh:
        rows = list(csv.DictReader(fh))
    X, Y, Z, B, C = (np.array([float(r[k]) for r in rows]) for k in ("x_mm", "y_mm", "z_mm", "b_deg", "c_deg"))
    b, c = np.radians(B), np.radians(C)
    L1, L2 = ESAMO.l1_mm, ESAMO.l2_mm
    tip = np.column_stack([X - L2 * np.sin(b) * np.cos(c) - L1 * np.sin(c),
                           Y - L2 * np.sin(b) * np.sin(c) + L1 * np.cos(c), Z - L2 * np.cos(b)])
    return rows, (X, Y, Z), tip


@pytest.mark.parametrize("name", FILES)
def test_real_axes_csv_replays_every_cl_point(capsys, tmp_path, name):
    p = real(name)
    _, cl, (pts, _, fulls) = read_both(name)
    off = _offset_for(cl)
    axes = tmp_path / "a.csv"
    args = ["optimize", p, "--method", "local", "--axes-csv", axes, "--cl-frame", frame_of(name),
            "--work-offset", ",".join(repr(v) for v in off)]
    if name == "nx_variable_contour_ust_a2.cls":
        # its tool axis turns by up to 120 deg/mm, so since db25edb (issue 23) the preset's
        # axis_tol_deg 0.05 is refused as below what the written program can meet (0.061 deg)
        args += ["--axis-tol", "0.1"]
    code, _, err = cli(capsys, *args)
    assert code == 0, err
    rows, (X, Y, Z), tip = _axes_csv_tips(axes)
    ref = np.array([q[:3] for q in pts])
    np.testing.assert_allclose(tip, ref, rtol=0, atol=1e-6)      # the part frame: NC words and CSV stay there
    assert [int(r["contour"]) for r in rows] == list(cl.contour)
    for f in fulls:       # each full circle's hole is in the program, whole, with its length
        end = next(q for q, pt in enumerate(pts) if pt[7] == f["end_line"])
        loop = tip[end - f["points"]:end + 1]
        m = f["points"]
        assert np.sum(np.linalg.norm(np.diff(loop, axis=0), axis=1)) == \
            pytest.approx(2 * m * f["radius"] * math.sin(math.pi / m), rel=1e-6)
        assert len({int(rows[q]["contour"]) for q in range(end - m, end + 1)}) == 1 and int(rows[end]["contour"]) >= 0
    # X/Y/Z travel was checked at part + offset (SPEC 10)
    for v, (lo, hi), o in zip((X, Y, Z), (ESAMO.x_mm, ESAMO.y_mm, ESAMO.z_mm), off):
        assert np.all(v + o >= lo - 1e-6) and np.all(v + o <= hi + 1e-6)


def test_work_offset_from_the_machine_file_equals_the_option(capsys, tmp_path):
    p = real("swcam_tilted_3plus2.apt")
    preset = (ROOT / "src" / "laserpose" / "machine" / "presets" / "esamo-2545.toml").read_text("utf-8")
    m = tmp_path / "m.toml"
    m.write_text(preset + "\n[work]\noffset_mm = [2000.0, 1200.0, -200]\n")
    a1, a2 = tmp_path / "a1.csv", tmp_path / "a2.csv"
    assert cli(capsys, "optimize", p, "--machine", m, "--axes-csv", a1)[0] == 0
    assert cli(capsys, "optimize", p, "--work-offset", "2000,1200,-200", "--axes-csv", a2)[0] == 0
    assert a1.read_bytes() == a2.read_bytes()
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", tmp_path / "a3.csv")   # offset 0: off the table
    assert code == 2 and "X travel [0, 4500] mm" in err and not (tmp_path / "a3.csv").exists()


# ----------------------------------------------------------------------------------------------
# Refusals and accepted cases of SPEC 10 (rows of docs/errors.md)

G = "GOTO/2000,1200,100,0,0,1\n"


def refused(capsys, tmp_path, text, *extra, name="part.apt"):
    """Run optimize on ``text``; returns the one error line (exit 2, no traceback, no output)."""
    cl = tmp_path / name
    cl.write_text(text)
    out = tmp_path / "o.csv"
    code, _, err = cli(capsys, "optimize", cl, "--axes-csv", out, *extra)
    lines = [ln for ln in err.splitlines() if not ln.startswith("laserpose: warning: ")]
    assert code == 2 and "Traceback" not in err and len(lines) == 1, err
    assert not out.exists()
    return lines[0], str(cl)


APT_REFUSED_10 = [
    ("apt-arc-end-off-circle", G + "CIRCLE/2000,1190,100,0,0,1,10\nGOTO/2010.02,1190,100\n", 3, ["arc end", "off the circle"]),
    ("apt-arc-start-off-circle", G + "CIRCLE/2000,1190,100,0,0,1,9.98\nGOTO/2009.98,1190,100\n", 2,
     ["arc start", "off the circle"]),
    ("apt-circle-no-start", "CIRCLE/2000,1190,100,0,0,1,10\nGOTO/2010,1190,100\n", 1, ["no start"]),
    ("apt-circle-no-end", G + "CIRCLE/2000,1190,100,0,0,1,10\n", 2, ["no GOTO after it"]),
    ("apt-circle-zero-axis", G + "CIRCLE/2000,1190,100,0,0,0,10\nGOTO/2010,1190,100\n", 2, ["axis", "zero"]),
    ("apt-circle-radius", G + "CIRCLE/2000,1190,100,0,0,1,-10\nGOTO/2010,1190,100\n", 2, ["radius", "positive"]),
    ("apt-circle-count", G + "CIRCLE/2000,1190,100\nGOTO/2010,1190,100\n", 2, ["at least 6 values"]),
    ("apt-frame-zero-axis", "MSYS/0,0,0,0,0,0,0,1,0\n" + G, 1, ["MSYS", "X axis is zero"]),
    ("apt-frame-parallel", "MSYS/0,0,0,1,0,0,2,0,0\n" + G, 1, ["MSYS", "parallel"]),
    ("apt-csys-parallel", "TRNTYP/WORLD,0,0,0\nCSYS/1,1,0,0,0,0,0,0,0,0,1,0\n" + G, 2, ["CSYS", "parallel"]),
    ("apt-msys-count", "MSYS/0,0,0,1,0,0\n" + G, 1, ["MSYS needs 9 values"]),
    ("apt-csys-count", "CSYS/1,0,0\n" + G, 1, ["CSYS needs 12 values"]),
    ("apt-frame-unreachable", "MSYS/0,0,0,0,1,0,1,0,0\nGOTO/2000,1200,100,0,0,-1\n", 2,
     ["MSYS at line 1", "--cl-frame absolute"]),
    ("apt-cycle-no-value", G + "CYCLE/DRILL,RTRCTO\nGOTO/2010,1200,100\n", 2, ["RTRCTO without a value"]),
    ("apt-circle-start-at-centre", G + "CIRCLE/2000,1200,100,0,0,1\nGOTO/2000,1200,100\n", 2,
     ["start is at its centre"]),
    ("apt-arc-beyond-travel", "GOTO/0,1e8,0,0,0,1\nCIRCLE/0,0,0,0,0,1\nGOTO/0,1e8,0\n", 2,
     ["reaches X = -1e+08 mm, beyond the X travel", "reach L1 + L2 = 1100", "not expanded", "--work-offset"], ["--arc-tol", "0.0001"]),
    # 720 turns of r = 1000 mm at 1e-4 mm: 720 x 7025 chords > 5e6, refused before any is made
    ("apt-too-many-points", "GOTO/3250,1250,100,0,0,1\nCIRCLE/2250,1250,100,0,0,1,1000,TIMES,720\n"
     "GOTO/3250,1250,100\n", 2, ["more than 5000000 CL points", "--arc-tol 0.0001"], ["--arc-tol", "0.0001"]),
    ("apt-unknown-motion-statement", G + "GODLTA/0,0,10\n" + G, 2, ["GODLTA: unknown statement"]),
    ("apt-gohome-no-from", G + "GOHOME\n", 2, ["GOHOME with no FROM before it"]),
    ("apt-fedrat-zero", "FEDRAT/0,MMPM\n" + G, 1, ["FEDRAT/0", "above 0"]),
    ("apt-fedrat-negative", "FEDRAT/-100\n" + G, 1, ["FEDRAT/-100", "above 0"]),
    ("apt-cycle-negative-retract", G + "CYCLE/DRILL,RTRCTO,-50\nGOTO/2010,1200,100\n", 2,
     ["RTRCTO -50 is below 0"]),
    ("apt-cycle-negative-rapto", G + "CYCLE/DRILL,RAPTO,-2,FEDTO,-5\nGOTO/2010,1200,100\n", 2, ["RAPTO -2 is below 0"]),
    ("apt-arc-antipodal", G + "CIRCLE/2000,1190,100,0,0,1,10\nGOTO/2010,1190,100,0,0,-1\n", 2,
     ["tool axes at its ends", "opposite (antipodal)"]),
    ("apt-circle-times-bad", G + "CIRCLE/2000,1190,100,0,0,1,10,TIMES,0\nGOTO/2000,1200,100\n", 2,
     ["TIMES must be a whole number"]),
    ("apt-circle-unknown-word", G + "CIRCLE/2000,1190,100,0,0,1,10,TURNS,2\nGOTO/2000,1200,100\n", 2,
     ["unknown word 'TURNS'"]),
    ("apt-helix-end-off", G + "CIRCLE/2000,1190,100,0,0,1,10,TIMES,2\nGOTO/2000,1200.05,90\n", 3,
     ["arc end is 0.05 mm off the circle"]),
    ("apt-from-after-circle", G + "CIRCLE/2000,1190,100,0,0,1,10\nFROM/2000,1200,200\n", 2,
     ["CIRCLE with no GOTO after it", "FROM at line 3"]),
    ("apt-nurbs-knot-count", G + "NURBS/\nKNOT/1,2,3\nCNTRL/2010,1200,100\nCNTRL/2020,1210,100\n"
     "CNTRL/2030,1200,100\nGOTO/2040,1200,100\n", 3, ["KNOT gives 3 values for 3 CNTRL points", "takes 1"]),
    ("apt-nurbs-values", G + "NURBS/3,4\nKNOT/1\nCNTRL/2010,1200,100\n", 2, ["cannot evaluate"]),
    ("apt-nurbs-too-few", G + "NURBS/\nKNOT/1\nCNTRL/2010,1200,100\nGOTO/2040,1200,100\n", 2,
     ["1 CNTRL point(s)", "at least 3"]),
    ("apt-nurbs-knots-decrease", G + "NURBS/\nKNOT/2,1\nCNTRL/2010,1200,100\nCNTRL/2020,1210,100\n"
     "CNTRL/2030,1200,100\nCNTRL/2040,1200,100\n", 3, ["must not decrease"]),
    ("apt-knot-without-nurbs", G + "KNOT/1,2\n", 2, ["KNOT without a NURBS/"]),
    ("apt-cntrl-count", G + "NURBS/\nKNOT/1\nCNTRL/2010,1200\n", 4, ["CNTRL needs 3 or 6 values, got 2"]),
    ("apt-from-wrong-count", "FROM/1,2\n" + G, 1, ["FROM needs 3 or 6 values, got 2"]),
]


@pytest.mark.parametrize("case, text, line, phrases, extra", [(*c, ()) if len(c) == 4 else c for c in APT_REFUSED_10],
                         ids=[c[0] for c in APT_REFUSED_10])
def test_apt_spec10_refused(capsys, tmp_path, case, text, line, phrases, extra):
    msg, path = refused(capsys, tmp_path, text, *extra)
    assert re.match(rf"laserpose: error: {re.escape(path)}:{line}(:\d+)?: ", msg), msg
    for p in phrases:
        assert p in msg, msg


OPTION_REFUSED = [
    ("cli-work-offset-bad", ["--work-offset", "1,2"], "--work-offset"),
    ("cli-work-offset-nan", ["--work-offset", "1,nan,2"], "--work-offset"),
    ("cli-arc-tol-bad", ["--arc-tol", "0"], "--arc-tol"),
]


@pytest.mark.parametrize("case, extra, phrase", OPTION_REFUSED, ids=[c[0] for c in OPTION_REFUSED])
def test_apt_options_refused(capsys, tmp_path, case, extra, phrase):
    msg, _ = refused(capsys, tmp_path, G, *extra)
    assert msg.startswith("laserpose: error: ") and phrase in msg, msg


# case: `cli-bad-units` `cli-bad-cl-frame` `cli-arc-tol-not-a-number`
@pytest.mark.parametrize("extra", [["--units", "feet"], ["--cl-frame", "wcs"], ["--arc-tol", "fine"]])
def test_apt_option_values_are_usage_errors(capsys, tmp_path, extra):
    cl = tmp_path / "p.apt"
    cl.write_text(G)
    code, _, err = cli(capsys, "optimize", cl, *extra)
    assert code == 2 and f"argument {extra[0]}" in err and "Traceback" not in err


# case: `machine-work-offset-bad`
@pytest.mark.parametrize("value", ["[1.0, 2.0]", "[1.0, 2.0, inf]", "\"0,0,0\""])
def test_machine_work_offset_refused(capsys, tmp_path, value):
    preset = (ROOT / "src" / "laserpose" / "machine" / "presets" / "esamo-2545.toml").read_text("utf-8")
    m = tmp_path / "m.toml"
    m.write_text(preset + f"\n[work]\noffset_mm = {value}\n")
    msg, _ = refused(capsys, tmp_path, G, "--machine", m)
    assert msg.startswith(f"laserpose: error: {m}: key 'work.offset_mm': "), msg


# case: `apt-goto3-default-axis` `apt-by-content` `apt-units-override` `apt-nx-listing-footer`
def test_apt_three_value_goto_before_any_axis_is_plus_z():
    cl = parse_apt("GOTO/2000,1200,100\nGOTO/2010,1200,100\n", "p.apt")
    assert np.array_equal(cl.axis, [[0, 0, 1], [0, 0, 1]]) and cl.warnings == []


@pytest.mark.parametrize("text, fmt", [("$$ made by hand\nPARTNO FOO\nGOTO/1,2,3\n", "apt"),
                                       ("TOOL PATH/OP,TOOL,T1\nGOTO/1,2,3\n", "apt"),
                                       ("UNITS/MM\nGOTO/1,2,3\n", "apt"), ("x,y,z,i,j,k\n1,2,3,0,0,1\n", "csv"),
                                       ("1 2 3 0 0 1\n", "csv")])
def test_format_by_content(tmp_path, text, fmt):
    p = tmp_path / "part.txt"
    p.write_text(text)
    assert format_of(str(p), None, text) == fmt
    assert read_cl(str(p)).n == 1
    for ext in (".apt", ".aptsource", ".cl", ".cls", ".clsf", ".ncl"):
        assert format_of("x" + ext.upper(), None, "1 2 3 0 0 1\n") == "apt"


def test_apt_units_override_warns_where_the_file_disagrees():
    text = "UNITS/INCHES\nGOTO/1,2,3,0,0,1\n"
    cl = parse_apt(text, "p.apt", AptOptions(units="mm"))
    assert np.array_equal(cl.xyz[0], [1, 2, 3])
    assert any("UNITS/INCHES overridden by --units mm" in w for w in cl.warnings)
    assert np.array_equal(parse_apt(text, "p.apt").xyz[0], np.array([1, 2, 3]) * 25.4)
    assert np.array_equal(parse_apt("GOTO/1,2,3\nFEDRAT/IPM,10\nGOTO/1,2,4\n", "p.apt").xyz[1],
                          np.array([1, 2, 4]) * 25.4)


def test_apt_continued_comment_and_statements_without_slash():
    text = ("$$* Pro/CLfile\nPARTNO CORE_WORK\n$$-> CSYS / 1, 0, 0, 0,  $\n  0, 1, 0, 0,  $\n  0, 0, 1, 0\n"
            "GOTO / 1, 2, $\n3\nPPRINT no slash at all\nINSERT text/with/slashes\nGOTO/1,2,4\n"
            "Tool Path Listing has 10 lines.\n")
    cl = parse_apt(text, "p.ncl")
    assert cl.n == 2 and list(cl.lines) == [6, 10]
    assert any("Tool Path Listing has 10 lines." in w and "ignored" in w for w in cl.warnings)


def test_program_selects_g54_and_names_the_offset(capsys, tmp_path):
    p = real("swcam_tilted_3plus2.apt")
    nc = tmp_path / "o.ngc"
    code, _, err = cli(capsys, "optimize", p, "--work-offset", "2000,1200,-200", "--nc", nc)
    assert code == 0, err                 # written and verified in the part frame
    text = nc.read_text()
    assert "work offset G54 must hold X2000.0000 Y1200.0000 Z-200.0000 mm" in text
    lines = text.splitlines()
    assert "G54" in lines and lines.index("G54") < next(q for q, ln in enumerate(lines) if ln.startswith("G0"))


@pytest.mark.parametrize("name", FILES)
def test_real_bulk_path_equals_statement_path(name):
    """Lower-case ``goto/`` sends every GOTO through the per-statement path: the same CL data."""
    p = real(name)
    text = p.read_text("utf-8")
    opts = AptOptions(cl_frame=frame_of(name))
    bulk = parse_apt(text, str(p), opts)
    slow = parse_apt(re.sub(r"(?m)^GOTO/", "goto/", text), str(p), opts)
    for a, b in ((bulk.xyz, slow.xyz), (bulk.axis, slow.axis), (bulk.contour, slow.contour),
                 (bulk.lines, slow.lines)):
        assert np.array_equal(a, b)
    assert bulk.warnings == slow.warnings


# case: `apt-csys-local` `apt-tlaxis-in-frame`
def test_csys_without_trntyp_world_is_a_frame_like_msys():
    text = "CSYS/0,-1,0,10,1,0,0,20,0,0,1,30\nGOTO/1,0,0,1,0,0\nTLAXIS/0,1,0\nGOTO/2,0,0\n"
    mcs = parse_apt(text, "p.apt")
    ab = parse_apt(text, "p.apt", AptOptions(cl_frame="absolute"))
    assert np.array_equal(mcs.xyz, [[1, 0, 0], [2, 0, 0]]) and np.array_equal(mcs.axis, [[1, 0, 0], [0, 1, 0]])
    # columns X = (0, 1, 0), Y = (-1, 0, 0), Z = (0, 0, 1); origin (10, 20, 30)
    np.testing.assert_allclose(ab.xyz, [[10, 21, 30], [10, 22, 30]], atol=1e-12)
    np.testing.assert_allclose(ab.axis, [[0, 1, 0], [-1, 0, 0]], atol=1e-12)
    assert any("CSYS" in w and "absolute frame" in w for w in ab.warnings)


# ----------------------------------------------------------------------------------------------
# SPEC 10a (issue 22): moves executed or refused, helices, arc sense by tangency, NURBS, listings

def _ref_matches(text, cl, name="p.apt", **kw):
    pts, arcs, fulls = aptref.read(text, **kw)
    ref = np.array([p[:6] for p in pts])
    assert cl.n == len(pts)
    np.testing.assert_allclose(cl.xyz, ref[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cl.axis, ref[:, 3:], rtol=0, atol=1e-12)
    assert list(cl.lines) == [p[7] for p in pts]
    n, contours, via, n_arcs = aptref.counts(pts, arcs)
    assert (len(cl.labels), int(np.sum(cl.contour < 0))) == (contours, via)
    return pts, arcs


# case: `apt-gohome` `apt-rapid-goto`
def test_gohome_is_a_via_point_at_the_from_point():
    text = ("FROM/2000,1200,300\nRAPID\nGOTO/2000,1200,100\nGOTO/2010,1200,100\nGOTO/2010,1210,100\n"
            "GOHOME\nRAPID,GOTO/2100,1200,150\nGOTO/2110,1200,150\n")
    cl = parse_apt(text, "p.apt")
    _ref_matches(text, cl)
    (q,) = np.flatnonzero(cl.lines == 6)
    assert np.array_equal(cl.xyz[q], [2000, 1200, 300]) and cl.contour[q] == -1
    assert cl.contour[-1] == 1 and cl.contour[-2] == 1            # RAPID, GOTO/ starts the next contour
    assert any("GOHOME" in w and "FROM point of line 1" in w for w in cl.warnings)
    assert not any("skipped" in w for w in cl.warnings)


# case: `apt-no-move-statements`
def test_statements_that_move_nothing_are_listed_and_others_refused():
    from laserpose.io.apt import SILENT, SKIPPED
    for w in ("GODLTA/1,0,0", "GOFWD/L1", "INDIRV/1,0,0", "ROTABL/90", "RETRCT", "MOVARC/1,2,3"):
        with pytest.raises(Exception, match="unknown statement"):
            parse_apt(G + w + "\n" + G, "p.apt")
    for w in sorted(SILENT | SKIPPED):
        cl = parse_apt(G + f"{w}/ON\n" + G, "p.apt")
        assert cl.n == 2
        skipped = [x for x in cl.warnings if "skipped" in x]
        assert skipped == ([f"p.apt:2: {w} statements are skipped (nothing in them moves the head)"]
                           if w in SKIPPED else [])


# case: `apt-listing-header`
def test_nx_listing_header_is_skipped_in_a_txt_file(tmp_path):
    body = "TOOL PATH/PLANAR,TOOL,T1\nGOTO/2000,1200,100,0,0,1\nGOTO/2010,1200,100\nEND-OF-PATH\n"
    head = ("==============================================================\n"
            "Information listing created by :  someone\nDate                           :  03.12.2024 10:15:32\n"
            "Current work part              :  C:\\parts\\plate.prt\nNode name                      :  ws-17\n"
            "==============================================================\n\n")
    p = tmp_path / "listing.txt"
    p.write_text(head + body + "Tool Path Listing has 4 lines.\n")
    assert format_of(str(p), None, p.read_text()) == "apt"
    cl = read_cl(str(p))
    assert list(cl.lines) == [9, 10] and np.array_equal(cl.xyz[1], [2010, 1200, 100])
    assert sum("header of an NX information listing" in w and "lines 1-7" in w for w in cl.warnings) == 1
    assert any("footer" in w for w in cl.warnings)


def _helix_check(cl, arc, turns_deg):
    """The points of one helix: on its cylinder, height linear in the swept angle, the whole sweep."""
    c, n, r = np.array(arc["centre"]), np.array(arc["normal"]), arc["radius"]
    end = int(np.flatnonzero(cl.lines == arc["end_line"])[0])
    seg = cl.xyz[end - arc["points"]:end + 1]
    d = seg - c
    h = d @ n
    rad = d - h[:, None] * n
    assert np.all(np.abs(np.linalg.norm(rad, axis=1) - r) <= 1e-6)
    u = rad / np.linalg.norm(rad, axis=1)[:, None]
    turn = np.arctan2(np.cross(u[:-1], u[1:]) @ n, np.sum(u[:-1] * u[1:], axis=1))
    assert np.all(np.sign(turn) == np.sign(turn[0]))
    swept = np.concatenate([[0], np.cumsum(turn)])
    assert math.degrees(abs(swept[-1])) == pytest.approx(turns_deg, abs=1e-6)
    np.testing.assert_allclose(h, h[0] + (h[-1] - h[0]) * swept / swept[-1], atol=1e-9)
    return seg


# case: `apt-helix`
def test_nx_helices_times_and_ramps():
    # NX: clockwise about (i, j, k); TIMES,2 with the end straight below the start: 2 whole turns
    text = ("TOOL PATH/HELIX,TOOL,T1\nGOTO/2010,1200,110,0,0,1\n"
            "CIRCLE/2000,1200,100,0,0,1,10,0.01,20,10,TIMES,2\nGOTO/2010,1200,100\n"
            # a single-turn ramp: end 90 deg on (clockwise) and 2 mm lower, centre at the end's height
            "CIRCLE/2000,1200,98,0,0,1,10\nGOTO/2000,1190,98\nGOTO/1990,1190,98\nEND-OF-PATH\n")
    cl = parse_apt(text, "p.cls")
    pts, arcs = _ref_matches(text, cl)
    assert cl.info["apt_helices"] == 2 and len(arcs) == 2
    s1 = _helix_check(cl, arcs[0], 720.0)
    assert np.allclose(s1[0], [2010, 1200, 110]) and np.allclose(s1[-1], [2010, 1200, 100])
    s2 = _helix_check(cl, arcs[1], 90.0)
    assert s2[1][1] < 1200                         # clockwise about +Z from (10, 0): y goes down
    assert any("2 of them helices" in w for w in cl.warnings)


# case: `apt-arc-sense-tangent`
def test_arc_sense_is_the_tangent_one_where_only_one_is():
    # SolidWorks-like (counter-clockwise rule) arcs about (0, 0, -1), opposite to the tool axis, from
    # (10, 0) off the centre to 33.5 deg on (about +Z). The first lead-in arrives along -y: the rule's
    # sense (clockwise about +Z) is the tangent one, a 326.5 deg loop; the second arrives along +y:
    # only the other sense is tangent, 33.5 deg (the rule would reverse the lead-in there).
    c = np.array([2000.0, 1200.0, 100.0])
    end = c + 10 * np.array([math.cos(math.radians(33.5)), math.sin(math.radians(33.5)), 0])
    text = ("UNIT/MM\nGOTO/2010,1210,100,0,0,1\nGOTO/2010,1200,100\n"
            f"CIRCLE/2000,1200,100,0,0,-1,10\nGOTO/{float(end[0])!r},{float(end[1])!r},100\n"
            "RAPID\nGOTO/2010,1190,100\nGOTO/2010,1200,100\n"
            f"CIRCLE/2000,1200,100,0,0,-1,10\nGOTO/{float(end[0])!r},{float(end[1])!r},100\n")
    cl = parse_apt(text, "p.apt")
    pts, arcs = _ref_matches(text, cl)
    assert [round(math.degrees(a["sweep"]), 6) for a in arcs] == [360 - 33.5, -33.5]   # about (0, 0, -1)
    assert any("the other sense at line(s) 9" in w for w in cl.warnings)
    assert not any("reversing" in w for w in cl.warnings)
    # the second lead-in 30 deg off +y: no sense is tangent, the rule holds and the reversal is named
    bent = text.replace("GOTO/2010,1190,100\n", "GOTO/2004.226497308104,1190,100\n", 1)
    cl2 = parse_apt(bent, "p.apt")
    _, arcs2 = _ref_matches(bent, cl2)
    assert round(math.degrees(arcs2[1]["sweep"]), 6) == 360 - 33.5
    assert any("line(s) 9 " in w and "reversing it by more than 90 deg" in w for w in cl2.warnings)
    assert not any("the other sense" in w for w in cl2.warnings)


def _cubic_file(P, knots, head="TOOL PATH/CURVE,TOOL,T1\n", tail="END-OF-PATH\n"):
    P = [[float(v) for v in p] for p in P]
    lines = [head + f"GOTO/{P[0][0]!r},{P[0][1]!r},{P[0][2]!r},0,0,1\nNURBS/\n",
             "KNOT/" + ",".join(repr(float(k)) for k in knots) + "\n"]
    lines += [f"CNTRL/{p[0]!r},{p[1]!r},{p[2]!r}\n" for p in P[1:]]
    return "".join(lines) + tail


# case: `apt-nurbs`
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tol", [0.005, 0.05])
def test_nurbs_is_the_clamped_cubic_within_arc_tol(seed, tol):
    from scipy.interpolate import BSpline
    rng = np.random.default_rng(seed)
    m = 4 + 3 * seed
    P = np.array([2000.0, 1200.0, 100.0]) + np.cumsum(rng.normal(0, 20, (m, 3)), axis=0)
    inner = np.sort(rng.uniform(0, 7, m - 4))
    if seed == 2:
        inner[2] = inner[1]                          # a double knot
    knots = list(inner) + [7.0]
    text = _cubic_file(P, knots)
    cl = parse_apt(text, "p.cls", AptOptions(arc_tol_mm=tol))
    _ref_matches(text, cl, arc_tol=tol)
    assert cl.info["apt_curves"] == 1
    t = np.r_[[0.0] * 4, inner, [7.0] * 4]
    spl = BSpline(t, P, 3)
    dense = spl(np.linspace(0, 7, 20001))
    seg = cl.xyz                                      # the GOTO, then the curve's points
    assert np.allclose(seg[0], P[0]) and np.array_equal(seg[-1], P[-1])
    # (every point on the curve: _ref_matches compared them with scipy's at 1e-9); the curve within tol of
    # the chords, at 20001 parameters
    a, b = seg[:-1], seg[1:]
    ab = b - a
    worst = 0.0
    for chunk in np.array_split(dense, 40):
        w = np.clip(np.einsum("kj,ikj->ik", ab, chunk[:, None, :] - a[None]) / np.sum(ab * ab, axis=1), 0, 1)
        d = np.linalg.norm(a[None] + w[..., None] * ab[None] - chunk[:, None, :], axis=2).min(axis=1)
        worst = max(worst, float(d.max()))
    assert worst <= tol + 1e-9
    assert worst >= 0.2 * tol            # (not needlessly many points)


def test_nurbs_exact_parabola_and_rational_conic():
    from laserpose.io.apt import bspline_eval
    # y = x^2 / 100 on x in [0, 60], as a quadratic Bezier (0,0), (30,0), (60,36), raised to a cubic:
    # (0,0), (20,0), (40,12), (60,36); two spans after a knot inserted at 0.5: still exactly the parabola
    Q = np.array([[0, 0, 0], [20, 0, 0], [40, 12, 0], [60, 36, 0]], float)
    # the knot 0.5 inserted (Boehm, all three alphas 1/2): knots 0,0,0,0,0.5,1,1,1,1, i.e. KNOT/0.5,1
    P = np.array([2000.0, 1200.0, 100.0]) + np.array([Q[0], 0.5 * (Q[0] + Q[1]), 0.5 * (Q[1] + Q[2]),
                                                      0.5 * (Q[2] + Q[3]), Q[3]])
    text = _cubic_file(P, [0.5, 1.0])
    cl = parse_apt(text, "p.cls", AptOptions(arc_tol_mm=0.001))
    x, y = cl.xyz[:, 0] - 2000, cl.xyz[:, 1] - 1200
    np.testing.assert_allclose(y, x * x / 100.0, atol=1e-9)
    assert x[-1] == 60 and np.all(np.diff(x) > 0)
    # a chord's midpoint is off the parabola by at most the tolerance (y'' = 1/50: sagitta (dx)^2 / 400)
    assert np.max(np.diff(x)) ** 2 / 400 <= 0.001 + 1e-12
    # the evaluator with weights: a quarter circle as a rational quadratic is exact
    C = np.array([[1.0, 0], [1, 1], [0, 1]])
    u = np.linspace(0, 1, 101)
    pts = bspline_eval(C, [0, 0, 0, 1, 1, 1], 2, u, weights=[1, math.sqrt(0.5), 1])
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), 1.0, atol=1e-15)
    assert np.allclose(pts[0], [1, 0]) and np.allclose(pts[-1], [0, 1])


def test_nurbs_through_the_cli_replays(capsys, tmp_path):
    rng = np.random.default_rng(5)
    P = np.array([2000.0, 1200.0, 100.0]) + np.cumsum(rng.normal(0, 15, (7, 3)) * [1, 1, 0.1], axis=0)
    text = _cubic_file(P, [1.0, 2.0, 2.5, 4.0])
    p = tmp_path / "curve.cls"
    p.write_text(text)
    axes = tmp_path / "a.csv"
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", axes)
    assert code == 0, err
    assert "NURBS" in err and "clamped cubic" in err
    pts, _, _ = aptref.read(text)
    rows, (X, Y, Z), tip = _axes_csv_tips(axes)
    np.testing.assert_allclose(tip, np.array([q[:3] for q in pts]), rtol=0, atol=1e-6)


def test_total_points_are_bounded_across_statements():
    text = ("GOTO/3250,1250,100,0,0,1\nCIRCLE/2250,1250,100,0,0,1,1000,TIMES,400\nGOTO/3250,1250,100\n"
            "CIRCLE/2250,1250,100,0,0,1,1000,TIMES,400\nGOTO/3250,1250,100\n")
    from laserpose.errors import InputError
    per_turn = math.ceil(2 * math.pi / (2 * math.acos(1 - 1e-4 / 1000)) - 1e-12)
    with pytest.raises(InputError) as exc:
        parse_apt(text, "p.apt", AptOptions(arc_tol_mm=1e-4))
    assert exc.value.line == 4
    m = math.ceil(400 * 2 * math.pi / (2 * math.acos(1 - 1e-4 / 1000)) - 1e-12)
    assert f"({m} before this statement, {m} for it)" in str(exc.value) and m > 400 * (per_turn - 1)


# case: `apt-work-offset-hint`
@pytest.mark.parametrize("name", ["swcam_tilted_3plus2.apt", "nx_planar_contour_circle.cls", "creo_profile_circles.ncl"])
def test_travel_error_names_a_work_offset_that_works(capsys, tmp_path, name):
    p = real(name)
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", tmp_path / "a.csv")
    last = err.strip().splitlines()[-1]
    assert code == 2 and "travel" in last and "CL data is in the part frame" in last, last
    m = re.search(r"e\.g\. --work-offset (\S+) puts every pose of the file inside the X/Y/Z travel", last)
    assert m, last
    off = m.group(1)
    assert re.fullmatch(r"-?\d+(\.\d+)?,-?\d+(\.\d+)?,-?\d+(\.\d+)?", off)
    code, _, err = cli(capsys, "optimize", p, "--work-offset", off, "--axes-csv", tmp_path / "a.csv",
                       "--nc", tmp_path / "p.ngc")
    assert code == 0, err                           # the suggested offset works, program verified
    rows, (X, Y, Z), _ = _axes_csv_tips(tmp_path / "a.csv")
    o = [float(v) for v in off.split(",")]
    for v, (lo, hi), ov in zip((X, Y, Z), (ESAMO.x_mm, ESAMO.y_mm, ESAMO.z_mm), o):
        assert np.all(v + ov >= lo - 1e-6) and np.all(v + ov <= hi + 1e-6)


# case: `apt-work-offset-none`
def test_travel_error_says_when_no_offset_fits(capsys, tmp_path):
    cl = tmp_path / "wide.apt"
    cl.write_text("GOTO/0,0,0,0,0,1\nGOTO/6000,0,0\n")     # 6 m apart: wider than the 4.5 m X travel
    code, _, err = cli(capsys, "optimize", cl)
    assert code == 2 and "no single work offset puts every pose inside the X/Y/Z travel" in err, err


def test_plain_number_lists_are_those_the_regex_reads():
    """The reader's fast test of a list of plain numbers (a character set, then float()) accepts what
    the regex of plain numbers accepts, with the same values, and nothing else (300,000 random texts
    over the characters of numbers, words and separators; issue 22 item 11)."""
    import random

    from laserpose.io.apt import _NUM_LIST, _plain_numbers
    rnd = random.Random(22)
    chars = "0123456789.,eE+- \t_xinfa"
    for q in range(300_000):
        s = "".join(rnd.choice(chars) for _ in range(rnd.randint(0, 10)))
        want = None
        if _NUM_LIST.match(s):
            v = [float(x) for x in s.split(",")]
            want = v if all(math.isfinite(x) for x in v) else None
        assert _plain_numbers(s) == want, s
    assert _plain_numbers("1e999,2") is None and _plain_numbers("1_0,2") is None
    assert _plain_numbers(" 1.5 , -.25e1,+3.") == [1.5, -2.5, 3.0]
