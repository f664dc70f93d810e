"""Issue 10 / SPEC 9 through the writer and verify: output modes, linearised programs verified
between their blocks, tcp tip words, the program's way into and out of the cut."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import paths
import pytest
from rs274 import require_rs274, run_rs274

from laserpose.cli import main
from laserpose.core.demo import demo_cl, demo_loop
from laserpose.core.linearise import linearise_result
from laserpose.core.model import CLData
from laserpose.core.program import optimize
from laserpose.core.summary import between_summary, cutting_mask, summarize
from laserpose.errors import InputError
from laserpose.io.readers import read_cl
from laserpose.nc.parser import parse_nc
from laserpose.nc.post import DIALECTS, NCOptions, program_blocks
from laserpose.nc.verify import verify_program

TIP, AX = 0.01, 0.05


def _program(res, output, dialect="linuxcnc", **kw):
    lin = linearise_result(res, output, TIP, AX, cutting=cutting_mask(res))
    opts = NCOptions.of(res.machine, output=output, tip_tol_mm=TIP, **kw)
    blocks = program_blocks(res, DIALECTS[dialect], opts, lin)
    return blocks.text().tobytes().decode(), lin, blocks.n


def _verify(text, res, output, **kw):
    prog = parse_nc(text.encode(), "p.ngc", dialect="linuxcnc")
    return verify_program(prog, res.cl, res.machine, tol_deg=0.001, output=output, tip_tol=TIP, axis_tol=AX, **kw)


@pytest.fixture(scope="module")
def demo_global(esamo):
    return optimize(demo_cl(), esamo, "global")


@pytest.mark.parametrize("output", ["joint", "tcp"])
def test_written_linearised_program_verifies(demo_global, output):
    text, lin, n = _program(demo_global, output)
    rep = _verify(text, demo_global, output)
    assert rep.ok, rep.problems[:3]
    assert rep.n_blocks == n
    # inner blocks are matched to their segments, each segment's end block to its CL point
    inner = np.count_nonzero(rep.match <= -3)
    assert inner == lin.inserted_blocks
    assert np.nanmax(rep.between_tip_mm) <= TIP * 1.05


def _cut_lines(text):
    lines = text.splitlines()
    on = lines.index("M3")
    off = len(lines) - 1 - lines[::-1].index("M5")
    return lines, [k for k in range(on + 1, off) if lines[k].startswith("G1 ")]


def _inner_line(text, res, lin):
    """The line index of an inner block in the middle of a split segment."""
    lines, cut = _cut_lines(text)
    k = int(np.flatnonzero(lin.nblk > 2)[0])
    before = int(np.sum(lin.nblk[:k]))       # blocks of the cutting segments before segment k
    return lines, cut[before + 1]             # its second block (an inner one)


def test_verify_catches_an_inner_block_off_its_chord(demo_global, esamo):
    """An inner block moved off its chord by 2 x the tip tolerance: exit 3 naming its line."""
    text, lin, _ = _program(demo_global, "joint")
    lines, k = _inner_line(text, demo_global, lin)
    w = dict(re.findall(r"([XYZBCF])(-?\d+\.\d+)", lines[k]))
    s = int(lin.seg[np.flatnonzero(lin.nblk > 2)[0]])
    d = demo_global.cl.xyz[s] - demo_global.cl.xyz[s - 1]
    side = np.cross(d, [0.0, 0.0, 1.0])
    side *= 2 * TIP / np.linalg.norm(side)          # across the chord, 2 x tolerance
    moved = {a: float(w[a]) + side[q] for q, a in enumerate("XYZ")}
    lines[k] = f"G1 X{moved['X']:.4f} Y{moved['Y']:.4f} Z{moved['Z']:.4f} B{w['B']} C{w['C']} F{w['F']}"
    rep = _verify("\n".join(lines) + "\n", demo_global, "joint")
    assert not rep.ok
    assert rep.problems[0].startswith(f"line {k + 1}:")
    assert re.search(r"off the chord of its CL segment by 0\.0[12]\d* mm", rep.problems[0])   # 2 x 0.01 mm


def test_verify_catches_two_blocks_swapped(demo_global):
    text, lin, _ = _program(demo_global, "joint")
    lines, k = _inner_line(text, demo_global, lin)
    lines[k], lines[k + 1] = lines[k + 1], lines[k]
    rep = _verify("\n".join(lines) + "\n", demo_global, "joint")
    assert not rep.ok
    assert any(p.startswith(f"line {k + 1}:") or p.startswith(f"line {k + 2}:") for p in rep.problems[:3])
    assert any("out of order" in p or "between its ends" in p for p in rep.problems)


def test_verify_between_catches_an_unlinearised_program(demo_global):
    """The demo's global program as one block a segment leaves the chord by 0.17 mm: exit 3 in
    joint mode; in tcp mode the same poses are within tolerance."""
    opts = NCOptions.of(demo_global.machine, output="joint")
    text = program_blocks(demo_global, DIALECTS["linuxcnc"], opts, None).text().tobytes().decode()
    rep = _verify(text, demo_global, "joint")
    assert not rep.ok and "between its ends" in rep.problems[0]
    assert np.nanmax(rep.between_tip_mm) == pytest.approx(0.1718, abs=0.002)


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso", "sinumerik"])
def test_tcp_tip_words_are_the_cl_points(demo_global, dialect):
    text, lin, _ = _program(demo_global, "tcp", dialect)
    assert lin.inserted_blocks == 0            # tcp keeps the tip on the chord: no block added
    moves = [dict(re.findall(r"([XYZBC])(-?\d+\.\d+)", ln)) for ln in text.splitlines()
             if re.match(r"(N\d+ )?G1 X", ln) and "clearance" not in ln]
    xyz = np.array([[float(m[a]) for a in "XYZ"] for m in moves])
    np.testing.assert_allclose(xyz, demo_global.cl.xyz, rtol=0, atol=1e-4 * 0.51)
    on = {"linuxcnc": "5axiskins", "iso": "G43.4 H1", "sinumerik": "TRAORI"}[dialect]
    off = {"linuxcnc": None, "iso": "G49", "sinumerik": "TRAFOOF"}[dialect]
    assert on in text
    if off:
        body = text.splitlines()
        assert body.index(off) > max(k for k, ln in enumerate(body) if ln.startswith("G1 "))


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso", "sinumerik"])
@pytest.mark.parametrize("numbers", [False, True])
def test_tcp_programs_of_every_dialect_are_written_and_verify(tmp_path, capsys, esamo, dialect, numbers):
    """``optimize --output tcp`` in each dialect (its tool-centre point lines: ISO ``G43.4 H1`` ...
    ``G49``, Sinumerik ``TRAORI``, ``ORIAXES`` ... ``TRAFOOF``, block numbers or not) writes a program
    that its own check and ``verify`` (the dialect named, and detected) read and pass; the same
    lines in another dialect are refused, naming them."""
    cl = tmp_path / "demo.csv"
    cl.write_text("x,y,z,i,j,k\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in demo_loop()) + "\n")
    nc = tmp_path / "p.ngc"
    extra = ["--block-numbers"] if numbers else []
    assert main(["optimize", str(cl), "--output", "tcp", "--dialect", dialect, "--nc", str(nc), *extra]) == 0
    text = nc.read_text()
    on = {"linuxcnc": None, "iso": "G43.4 H1", "sinumerik": "TRAORI"}[dialect]
    if on:
        assert on in text
    cl_data = read_cl(str(cl))
    for read_as in (dialect, "auto"):
        prog = parse_nc(text, "p.ngc", dialect=read_as)
        rep = verify_program(prog, cl_data, esamo, tol_deg=0.001, output="tcp", tip_tol=TIP, axis_tol=AX)
        assert rep.ok and rep.n_blocks > 100, (read_as, rep.problems[:3])
    assert main(["verify", str(nc), str(cl), "--output", "tcp"]) == 0
    capsys.readouterr()
    if on:
        other = "linuxcnc"
        with pytest.raises(InputError) as info:
            parse_nc(text, "p.ngc", dialect=other)
        assert ("TRAORI is a Sinumerik command" if dialect == "sinumerik" else "unknown G code G43.4") in str(info.value)


def test_the_machines_own_tcp_lines_are_read_as_nothing(esamo):
    """``[nc] tcp_on`` / ``tcp_off`` of the machine (a cycle the dialect does not write, here
    Sinumerik's ``TRAORI(2)``): the written program's check and ``verify`` read them as the switches
    they are (issue 23: not blanked as any line the machine names; another dialect refuses them)."""
    from dataclasses import replace

    from laserpose.nc.checks import check_written_program
    from laserpose.nc.parser import tcp_lines
    m = esamo.with_changes(nc=replace(esamo.nc, tcp_on="TRAORI({tool})", tcp_off="TRAFOOF ; off", tool=2))
    res = optimize(demo_cl(), m, "global")
    text, lin, _ = _program(res, "tcp", "sinumerik")
    assert "\nTRAORI(2)\n" in text and "\nTRAFOOF ; off\n" in text
    assert tcp_lines(m.nc) == ("TRAORI(2)", "TRAFOOF ; off")
    check_written_program(text.encode(), res, "p.mpf", "sinumerik", "tcp", TIP, AX)   # no error
    p = parse_nc(text, "p.mpf", dialect="sinumerik")
    assert p.tcp_word == ["TRAORI(2)", "TRAFOOF"] and p.tcp_on.tolist() == [True, False]
    assert p.tcp_line[0] < p.line[0] and p.tcp_line[1] > p.line[-1]
    with pytest.raises(InputError, match="p.mpf:.*TRAORI.2. is a Sinumerik command"):
        parse_nc(text, "p.mpf", dialect="iso")


def test_tool_centre_point_words_only_where_they_belong():
    """ISO's H word needs G43.4 on its line; a Sinumerik command must stand alone on its line (an
    N word before it, a comment after it)."""
    assert parse_nc("G21\nG43.4 H1\nG0 X1 Y2 Z3 B0 C0\nG49\nM30\n", "p.ngc", dialect="iso").n_blocks == 1
    for text, where, message in [("G21\nG0 X1 H1\n", "p.ngc:2:7", "H word without G43.4"),
                                 ("G21\nTRAORI X1\n", "p.ngc:2:2", "malformed number after T"),
                                 ("G21\nG43.4 H1 H2\n", "p.ngc:2:10", "more than one H word")]:
        with pytest.raises(InputError) as info:
            parse_nc(text, "p.ngc", dialect="iso" if "TRAORI" not in text else "sinumerik")
        assert str(info.value).startswith(where + ": ") and message in str(info.value), str(info.value)
    p = parse_nc("N10 G21\nN20   TRAORI ; on\n  ORIAXES\r\nG0 X1 Y2 Z3 B0 C0\nTRAFOOF\nM30\n", "p.ngc",
                 dialect="sinumerik")
    assert p.n_blocks == 1 and p.line.tolist() == [4]


def test_directions_write_nc_values(esamo):
    """b_direction = -1: the B words are minus the model angles, and verify reads them back."""
    m = esamo.with_changes(b_direction=-1, b_deg=(-135.0, 135.0))
    res = optimize(demo_cl(), m, "global")
    text, _, _ = _program(res, "joint")
    b = [float(v) for v in re.findall(r"^G1 X\S+ Y\S+ Z\S+ B(-?\d+\.\d+)", text, re.M)]
    assert b[0] == pytest.approx(-res.B[0], abs=1e-5)          # the descent to point 0
    assert b[-1] == pytest.approx(-res.B[-1], abs=1e-5)        # the last point
    assert _verify(text, res, "joint").ok


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso"])
@pytest.mark.parametrize("output", ["joint", "tcp"])
def test_rs274_reads_the_programs(tmp_path, demo_global, dialect, output):
    """LinuxCNC's interpreter runs the linuxcnc and iso programs (G43.4, which it does not know,
    left out): its moves are the program's blocks."""
    require_rs274()
    text, lin, n = _program(demo_global, output, dialect)
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith(("G43.4", "O1000")))
    path = tmp_path / "p.ngc"
    path.write_text(text + "\n")
    moves = run_rs274(path)
    assert len(moves) == n
    words = [dict(re.findall(r"([XYZBC])(-?\d+\.\d+)", ln)) for ln in text.splitlines() if ln.startswith(("G0 ", "G1 "))]
    for (_, v), w in zip(moves, words):
        assert v == pytest.approx([float(w[a]) for a in "XYZBC"], abs=1e-4)


def test_way_into_and_out_of_the_cut(demo_global):
    """Preamble, G0 above point 0 at the clearance along its axis, descent, laser on; at the end
    laser off, retract to the clearance, park."""
    text, _, _ = _program(demo_global, "joint", park=(0.0, 0.0, 900.0, 0.0, 0.0))
    lines = [ln for ln in text.splitlines() if not ln.startswith("(")]
    assert lines[:3] == ["G17 G40 G49 G80 G90 G94 G21", "G54", "G64 P0.0100"]
    g0 = dict(re.findall(r"([XYZBC])(-?\d+\.\d+)", lines[3]))
    res = demo_global
    lifted = np.array([res.X[0], res.Y[0], res.Z[0]]) + 10.0 * res.cl.axis[0]
    assert lines[3].startswith("G0 ") and [float(g0[a]) for a in "XYZ"] == pytest.approx(lifted, abs=1e-4)
    assert lines[4] == "G93" and lines[5].startswith("G1 ") and lines[6] == "M3"
    assert lines[-5] == "M5" and "retract to clearance" in lines[-4] and "park" in lines[-3]
    assert "non-wrapping" in text


def test_summary_and_model_unchanged(tmp_path, capsys):
    """The linearised program keeps the model's energy and cycle time (issue 10); blocks,
    inserted_blocks and the deviations as written."""
    from laserpose.core.demo import demo_csv_text
    cl = tmp_path / "d.csv"
    cl.write_text(demo_csv_text())
    out = {}
    for output in ("joint", "tcp"):
        js = tmp_path / f"{output}.json"
        assert main(["optimize", str(cl), "--output", output, "--nc", str(tmp_path / f"{output}.ngc"),
                     "--summary-json", str(js)]) == 0
        out[output] = json.loads(js.read_text())
    j, t = out["joint"], out["tcp"]
    assert j["total_energy_j"] == t["total_energy_j"] == pytest.approx(104.2006, abs=1e-3)
    assert j["cycle_time_s"] == t["cycle_time_s"]
    assert j["inserted_blocks"] > 0 and t["inserted_blocks"] == 0
    assert j["blocks"] == 100 + 3 + j["inserted_blocks"] and t["blocks"] == 103
    assert j["max_tip_deviation_mm"] <= TIP and t["max_tip_deviation_mm"] < 1e-9
    assert t["output"] == "tcp" and j["output"] == "joint"
    nc_text = (tmp_path / "joint.ngc").read_text()
    times = [60.0 / float(f) for f in re.findall(r"^G1 .* F(\d+\.\d+)$", nc_text, re.M)]
    assert sum(times[1:]) == pytest.approx(j["cycle_time_s"], rel=1e-6)   # the descent apart (the
    # retract has a comment)


def test_cli_tolerance_options(tmp_path, capsys):
    from laserpose.core.demo import demo_csv_text
    cl = tmp_path / "d.csv"
    cl.write_text(demo_csv_text())
    n = {}
    for tol in ("0.05", "0.005"):
        js = tmp_path / f"{tol}.json"
        assert main(["optimize", str(cl), "--tip-tol", tol, "--nc", str(tmp_path / f"{tol}.ngc"),
                     "--summary-json", str(js)]) == 0
        s = json.loads(js.read_text())
        assert s["max_tip_deviation_mm"] <= float(tol)
        n[tol] = s["inserted_blocks"]
    assert n["0.005"] > n["0.05"]
    # verify with a tolerance tighter than the program's: exit 3, naming a line
    capsys.readouterr()
    assert main(["verify", str(tmp_path / "0.05.ngc"), str(cl), "--tip-tol", "0.005"]) == 3
    assert main(["verify", str(tmp_path / "0.05.ngc"), str(cl), "--tip-tol", "0.05"]) == 0


def test_report_between_figure(demo_global):
    """The report's figure holds each cutting segment's deviation as one block and as written, and
    its blocks (issue 10 item 3)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from laserpose.report.html import _fig_between
    lin = linearise_result(demo_global, "joint", TIP, AX, measure=True, cutting=cutting_mask(demo_global))
    fig = _fig_between(go, make_subplots, [("global", lin)], 10_000)
    one, written, blocks = fig.data
    assert max(one.y) == pytest.approx(0.1718, abs=0.002) and max(written.y) <= TIP
    np.testing.assert_array_equal(one.x, lin.seg)
    assert sum(blocks.y) == lin.cutting_blocks == 100 + lin.inserted_blocks


def test_tcp_travel_limits_hold_for_the_pivot_not_the_tip_words(tmp_path, capsys):
    """In tcp mode X Y Z are the tip: the travel limits (at part + work offset) are checked on the pivot
    (eq 7). A part 5 mm above its frame's origin with the frame at Z -200 puts the tip at machine Z -195,
    below the Z travel [0, 1000], while the pivot (800 mm above it) is inside: a valid program. A Z word
    raised so that the pivot leaves the travel is refused, naming the pivot."""
    cl = tmp_path / "part.csv"
    cl.write_text("x,y,z,i,j,k\n100,100,5,0.2,0,0.979796\n140,100,5,0.2,0.05,0.978519\n180,110,5,0.2,0.1,0.974679\n")
    nc = tmp_path / "p.ngc"
    common = ["--work-offset", "2000,1200,-200", "--output", "tcp"]
    assert main(["optimize", str(cl), "--nc", str(nc), *common]) == 0, capsys.readouterr().err
    assert main(["verify", str(nc), str(cl), *common]) == 0
    capsys.readouterr()
    text = nc.read_text()
    moved = re.sub(r"(G1 X140\.\d+ Y100\.\d+ )Z5\.0000", r"\1Z500.0000", text, count=1)
    assert moved != text
    nc.write_text(moved)
    assert main(["verify", str(nc), str(cl), *common]) == 3
    out = capsys.readouterr()
    assert re.search(r"pivot Z 1\d{3}\.\d{4} mm outside \[200, 1200\]", out.out + out.err), out
