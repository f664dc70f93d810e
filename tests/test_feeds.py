"""Feeds from the CL data (SPEC 10a, issue 22): each cutting segment at its own F.

APT ``FEDRAT`` (MMPM, IPM x 25.4) in force for its move and a CSV column ``feed_mm_min`` (the feed
of the point a segment arrives at); ``--feed machine`` is the paper's constant F. The energies and
times of sections 3 and 8 are checked against tests/reference.py (plain Python, eq 12-22) given
each segment's feed, the written program by ``verify`` (its eq-12 times per block).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import reference as ref
from clirun import read_axes_csv
from clirun import run_main as cli

from laserpose.io.apt import AptOptions, parse_apt
from laserpose.io.readers import read_cl
from laserpose.machine import load_machine

ESAMO = load_machine("esamo-2545")


def _pts(n, x0, y0):
    """n points of a gentle curve with a tool axis tilting and turning (B and C move)."""
    out = []
    for q in range(n):
        t = q / (n - 1)
        b, c = math.radians(5 + 10 * t), math.radians(20 + 60 * t)
        out.append((x0 + 40 * t, y0 + 10 * math.sin(3 * t), 100.0,
                    math.sin(b) * math.cos(c), math.sin(b) * math.sin(c), math.cos(b)))
    return out


def _goto(p):
    return "GOTO/" + ",".join(repr(float(v)) for v in p)


APT = "\n".join(["UNITS/MM", _goto(_pts(6, 2000, 1200)[0])]
                + [_goto(p) for p in _pts(6, 2000, 1200)[1:3]]        # before any FEDRAT: the machine's
                + ["FEDRAT/1000,MMPM"] + [_goto(p) for p in _pts(6, 2000, 1200)[3:]]
                + ["RAPID", _goto(_pts(6, 2100, 1300)[0]), "FEDRAT/IPM,100"]
                + [_goto(p) for p in _pts(6, 2100, 1300)[1:4]] + ["FEDRAT/4000"]
                + [_goto(p) for p in _pts(6, 2100, 1300)[4:]]) + "\n"
WANT_FEED = [np.nan] * 3 + [1000.0] * 3 + [1000.0] + [2540.0] * 3 + [4000.0] * 2


def _run(capsys, tmp_path, text, name, *extra):
    p = tmp_path / name
    p.write_text(text)
    axes, summ, nc = tmp_path / "a.csv", tmp_path / "s.json", tmp_path / "p.ngc"
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", axes, "--summary-json", summ, "--nc", nc, *extra)
    assert code == 0, err
    return p, read_axes_csv(axes), json.loads(summ.read_text()), nc, err


def _check_against_reference(cl, a, s, feeds):
    B, C = np.radians(a["b_deg"]), np.radians(a["c_deg"])
    r = ref.program_energy([tuple(p) for p in cl.xyz], [tuple(x) for x in cl.axis], list(cl.contour), B, C,
                           ESAMO, "absolute", feeds=feeds)
    assert r["feasible"]
    np.testing.assert_allclose(a["segment_time_s"], r["time"], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(a["energy_j"], r["energy"], rtol=1e-9, atol=1e-12)
    assert s["total_energy_j"] == pytest.approx(r["total"], rel=1e-9)
    assert s["cycle_time_s"] == pytest.approx(r["time_total"], rel=1e-9)
    return r


# case: `apt-feeds` `cli-feed-machine`
def test_apt_feeds_per_segment(capsys, tmp_path):
    cl = parse_apt(APT, "p.apt")
    np.testing.assert_array_equal(cl.feed, WANT_FEED)
    p, a, s, nc, err = _run(capsys, tmp_path, APT, "f.apt")
    head = nc.read_text().splitlines()[2]
    assert "CL feed(s) 1000, 2540, 4000 mm/min used" in err
    _check_against_reference(read_cl(str(p)), a, s, WANT_FEED)
    # a cut at 1000 mm/min: eq 12 at its own F (the tip path alone gives a lower bound on the time)
    q = 4
    assert a["segment_time_s"][q] >= np.linalg.norm(cl.xyz[q] - cl.xyz[q - 1]) / 1000.0 / (1000.0 / 60000.0)
    code, _, err = cli(capsys, "verify", nc, p)                   # the program's times are the CL feeds'
    assert code == 0, err
    code, _, err = cli(capsys, "verify", nc, p, "--feed", "machine")
    assert code == 3 and "F word or feed mode wrong" in err, err
    # --feed machine: the paper's constant F, as before SPEC 10a
    _, a2, s2, nc2, err2 = _run(capsys, tmp_path, APT, "f.apt", "--feed", "machine")
    assert "the machine's feed is used (--feed machine)" in err2
    _check_against_reference(read_cl(str(p)), a2, s2, None)
    assert s2["cycle_time_s"] < s["cycle_time_s"]
    # the header says which feed: the CL data's (before, the machine's 18000 mm/min either way)
    assert "feeds of the CL data 1000-4000 mm/min [the machine's 18000 mm/min where it gives none], G93" in head
    assert "feed 18000 mm/min, G93" in nc2.read_text().splitlines()[2]


# case: `csv-feed-column`
def test_csv_feed_column(capsys, tmp_path):
    pts = _pts(8, 2000, 1200)
    feeds = [500.0, 500.0, 700.0, 900.0, 900.0, 1200.0, 3000.0, 3000.0]
    rows = ["x,y,z,i,j,k,feed_mm_min"] + [",".join(repr(float(v)) for v in (*p, f)) for p, f in zip(pts, feeds)]
    p, a, s, nc, err = _run(capsys, tmp_path, "\n".join(rows) + "\n", "f.csv")
    cl = read_cl(str(p))
    np.testing.assert_array_equal(cl.feed, feeds)
    _check_against_reference(cl, a, s, feeds)
    assert cli(capsys, "verify", nc, p)[0] == 0
    assert "(total energy" in nc.read_text().splitlines()[2]
    assert "feeds of the CL data 500-3000 mm/min, G93" in nc.read_text().splitlines()[2]
    # the same points without the column: the paper's numbers (the machine's feed)
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(["x,y,z,i,j,k"] + [",".join(repr(float(v)) for v in q) for q in pts]) + "\n")
    assert read_cl(str(plain)).feed is None
    _, a0, s0, _, _ = _run(capsys, tmp_path, plain.read_text(), "plain.csv")
    _check_against_reference(read_cl(str(plain)), a0, s0, None)


def test_csv_feed_column_fast_parser_equals_precise(tmp_path):
    from laserpose.io.clcsv import parse_cl_csv_fast, parse_cl_csv_precise
    rng = np.random.default_rng(3)
    n = 3000
    pts = np.column_stack([2000 + rng.uniform(0, 50, n), 1200 + rng.uniform(0, 50, n), np.full(n, 100.0),
                           np.zeros(n), np.zeros(n), np.ones(n)])
    f = rng.uniform(100, 20000, n)
    text = "x,y,z,i,j,k,feed_mm_min\n" + "".join(f"{a!r},{b!r},{c!r},0,0,1,{g!r}\n" for a, b, c, _, _, _, g in
                                                  zip(*pts.T.tolist(), f.tolist()))
    fast = parse_cl_csv_fast(text, "f.csv")
    assert fast is not None
    np.testing.assert_array_equal(fast.feed, f)
    np.testing.assert_array_equal(parse_cl_csv_precise(text, "f.csv").feed, f)
    assert parse_cl_csv_fast(text.replace(f"{float(f[7])!r}\n", "0\n", 1), "f.csv") is None   # the precise one refuses


# case: `apt-feed-per-revolution`
def test_per_revolution_feed_names_feed_machine(capsys, tmp_path):
    text = APT.replace("FEDRAT/4000", "FEDRAT/0.1,MMPR")
    p = tmp_path / "r.apt"
    p.write_text(text)
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", tmp_path / "a.csv")
    line = next(q for q, ln in enumerate(text.splitlines(), 1) if "MMPR" in ln)
    assert code == 2 and f"r.apt:{line}: FEDRAT/0.1,MMPR: a feed per revolution (MMPR)" in err
    assert "--feed machine runs the file" in err and not (tmp_path / "a.csv").exists()
    code, _, err = cli(capsys, "optimize", p, "--axes-csv", tmp_path / "a.csv", "--feed", "machine")
    assert code == 0, err
    assert parse_apt(text, "r.apt", AptOptions(feed="machine")).feed is None


def test_inch_file_feeds_are_inches_per_minute_unless_mmpm():
    """SPEC 10, 10a: in a file in inches (``UNITS/INCHES``) a FEDRAT without a unit is in the file's
    units, inches per minute (x 25.4 to mm/min), as is one with IPM; MMPM stays mm/min."""
    pts = [(80.0 + q, 47.0, 4.0, 0.0, 0.0, 1.0) for q in range(4)]
    text = "\n".join(["UNITS/INCHES", _goto(pts[0]), "FEDRAT/10", _goto(pts[1]), "FEDRAT/20,MMPM", _goto(pts[2]),
                      "FEDRAT/IPM,5", _goto(pts[3])]) + "\n"
    cl = parse_apt(text, "inch.cls")
    np.testing.assert_allclose(cl.xyz[:, 0], [25.4 * p[0] for p in pts])
    np.testing.assert_allclose(cl.feed[1:], [254.0, 20.0, 127.0])
    assert math.isnan(cl.feed[0])
