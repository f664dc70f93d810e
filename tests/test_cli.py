"""The command line end to end (SPEC 6, 7, 8): files that parse, and numbers that add up."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import reference as ref

from laserpose.cli import main
from laserpose.core.demo import demo_csv_text
from laserpose.core.kinematics import forward

AXES_HEADER = ["index", "contour", "x_mm", "y_mm", "z_mm", "b_deg", "c_deg", "energy_j", "segment_time_s"]
SUMMARY_KEYS = ["method", "machine", "points", "total_energy_j", "friction_energy_j", "kinetic_energy_j",
                "cycle_time_s", "max_step_b_deg", "max_step_c_deg", "swings", "kinetic_mode", "normalized_axes",
                "contours", "rapid_energy_j", "rapid_time_s"]
WEAK_TOML = """
name = "weak"
[kinematics]
type = "head-bc"
l1_mm = 300.0
l2_mm = 800.0
[limits]
x_mm = [0.0, 4500.0]
y_mm = [0.0, 2500.0]
z_mm = [0.0, 1000.0]
b_deg = [-135.0, 135.0]
c_deg = [-360.0, 360.0]
[dynamics]
feed_mm_min = 18000.0
k_dl_mm_per_rad = 150.0
inertia_b_kgm2 = 0.06
inertia_c_kgm2 = 0.4
torque_b_max_nm = 0.8
torque_c_max_nm = 1.8
k_e_b_nms = 0.8
k_e_c_nms = 1.8
"""


def read_cl_csv(path):
    """The CL points of a CSV we wrote ourselves (header x,y,z,i,j,k[,contour])."""
    rows = [r for r in csv.reader(open(path)) if r and not r[0].startswith("#")]
    head = [h.strip() for h in rows[0]]
    data = rows[1:]
    xyz = [tuple(float(r[head.index(c)]) for c in "xyz") for r in data]
    axis = [ref.unit(tuple(float(r[head.index(c)]) for c in "ijk")) for r in data]
    labels = [r[head.index("contour")].strip() for r in data] if "contour" in head else ["0"] * len(data)
    order = list(dict.fromkeys(labels))
    return xyz, axis, [order.index(lab) for lab in labels]


def read_axes(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == AXES_HEADER
    cols = {name: [r[q] for r in rows[1:]] for q, name in enumerate(rows[0])}
    out = {k: np.array([int(v) for v in cols[k]]) for k in ("index", "contour")}
    out.update({k: np.array([float(v) for v in cols[k]]) for k in AXES_HEADER[2:]})
    return out


NC_WORD = re.compile(r"([XYZBCF])(-?\d+(?:\.\d+)?)")


def read_nc_moves(path):
    """(G-word, {axis: value}) for every motion block of a program, comments dropped."""
    moves = []
    for line in open(path):
        code = re.sub(r"\([^)]*\)", "", line).split(";")[0].strip()
        m = re.match(r"(?:N\d+\s+)?(G0|G1)\b(.*)", code)
        if m and NC_WORD.search(m.group(2)):
            moves.append((m.group(1), {k: float(v) for k, v in NC_WORD.findall(m.group(2))}))
    return moves


def write_path_csv(path, xyz, axis, contour=None):
    with open(path, "w") as fh:
        fh.write("# test path\n")
        fh.write("x,y,z,i,j,k" + (",contour" if contour is not None else "") + "\n")
        for q, (p, a) in enumerate(zip(xyz, axis)):
            vals = [repr(float(v)) for v in (*p, *a)]
            if contour is not None:
                vals.append(f"c{contour[q]}")
            fh.write(",".join(vals) + "\n")


@pytest.fixture
def demo_file(tmp_path):
    p = tmp_path / "loop.csv"
    p.write_text(demo_csv_text())
    return p


def outputs(tmp_path, stem="out"):
    return tmp_path / f"{stem}.ngc", tmp_path / f"{stem}-axes.csv", tmp_path / f"{stem}.json"


def check_outputs(cl_path, nc, axes, summary, machine, method, mode):
    xyz, axis, contour = read_cl_csv(cl_path)
    s = json.loads(summary.read_text())
    for k in SUMMARY_KEYS:
        assert k in s, k
    assert s["method"] == method and s["kinetic_mode"] == mode and s["machine"] == machine.name
    assert s["points"] == len(xyz)
    a = read_axes(axes)
    n = len(xyz)
    np.testing.assert_array_equal(a["index"], np.arange(n))
    np.testing.assert_array_equal(a["contour"], contour)
    # the summary total is the sum of the per-point energies ...
    assert s["total_energy_j"] == pytest.approx(float(np.sum(a["energy_j"])), rel=1e-9)
    assert s["cycle_time_s"] == pytest.approx(float(np.sum(a["segment_time_s"])), rel=1e-9)
    assert s["friction_energy_j"] + s["kinetic_energy_j"] == pytest.approx(s["total_energy_j"], rel=1e-9)
    # ... and what the reference makes of the poses in the axes CSV and the CL points
    B, C = np.radians(a["b_deg"]), np.radians(a["c_deg"])
    r = ref.program_energy(xyz, axis, contour, B, C, machine, mode)
    assert r["feasible"]
    assert s["total_energy_j"] == pytest.approx(r["total"], rel=1e-9)
    np.testing.assert_allclose(a["energy_j"], r["energy"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a["segment_time_s"], r["time"], rtol=1e-9, atol=1e-15)
    assert s["friction_energy_j"] == pytest.approx(r["friction_total"], rel=1e-9)
    assert s["rapid_energy_j"] == pytest.approx(r["rapid_energy"], rel=1e-9, abs=1e-12)
    # contour totals + rapid = total (SPEC 8)
    assert sum(c["total_energy_j"] for c in s["contours"]) + s["rapid_energy_j"] == pytest.approx(
        s["total_energy_j"], rel=1e-9)
    assert sum(c["cycle_time_s"] for c in s["contours"]) + s["rapid_time_s"] == pytest.approx(
        s["cycle_time_s"], rel=1e-9)
    assert sum(c["points"] for c in s["contours"]) == n
    # the largest steps and the swings over cutting segments
    cut = [q for q in range(1, n) if ref.is_cut(contour, q - 1, q)]
    db = np.abs(np.diff(a["b_deg"]))[np.array(cut) - 1] if cut else np.zeros(0)
    dc = np.abs(np.diff(a["c_deg"]))[np.array(cut) - 1] if cut else np.zeros(0)
    assert s["max_step_b_deg"] == pytest.approx(float(db.max(initial=0.0)), rel=1e-12, abs=1e-12)
    assert s["max_step_c_deg"] == pytest.approx(float(dc.max(initial=0.0)), rel=1e-12, abs=1e-12)
    assert s["swings"] == int(np.sum(dc > 90.0))
    # the poses reproduce the CL points by forward kinematics
    tip, ax = forward(a["x_mm"], a["y_mm"], a["z_mm"], B, C, machine.l1_mm, machine.l2_mm)
    assert np.max(np.abs(tip - np.array(xyz))) <= 1e-9
    assert np.max(np.abs(ax - np.array(axis))) <= 1e-12
    # the NC program (SPEC 6, 8, 9 and issue 10's way into and out of the cut): a G0 to point 0's
    # pose lifted by [nc] clearance_mm (10) along its tool axis, a G1 descent at the rapid feed to
    # point 0, then for every later point its segment's blocks in G93 -- the last one at the
    # point's pose, the inner ones (linearisation) before it -- whose times 60 / F sum to t_s;
    # last the retract to the clearance. 4 / 5 decimals, no exponents.
    text = nc.read_text()
    assert "G93" in text
    assert not re.search(r"F-?\d+(\.\d+)?[eE]", text)
    moves = read_nc_moves(nc)
    keys = (("X", "x_mm", 4), ("Y", "y_mm", 4), ("Z", "z_mm", 4), ("B", "b_deg", 5), ("C", "c_deg", 5))
    t_clear = 10.0 / (machine.rapid_mm_min / 60.0)

    def at(w, q, lift=0.0):
        return all(w[key] == pytest.approx(a[col][q] + (lift * axis[q][k] if k < 3 else 0.0),
                                           abs=0.6 * 10 ** -dec) for k, (key, col, dec) in enumerate(keys))

    assert moves[0][0] == "G0" and at(moves[0][1], 0, 10.0)
    assert moves[1][0] == "G1" and at(moves[1][1], 0)
    assert 60.0 / moves[1][1]["F"] == pytest.approx(t_clear, rel=1e-7)
    assert moves[-1][0] == "G1" and at(moves[-1][1], n - 1, 10.0)
    k = 2
    for q in range(1, n):
        t = dt = 0.0
        while True:
            g, w = moves[k]
            assert g == "G1" and "F" in w, (q, k)
            t += 60.0 / w["F"]
            dt += 60.0 / w["F"] ** 2 * 6e-5      # F is written with 4 decimals
            k += 1
            if at(w, q):
                break
        assert t == pytest.approx(a["segment_time_s"][q], abs=dt + 1e-12), q
    assert k == len(moves) - 1
    assert s["blocks"] == len(moves) and s["inserted_blocks"] == len(moves) - (n - 1) - 3
    assert s["output"] == "joint"
    return s, a


# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("method, mode", [("global", "absolute"), ("local", "absolute"), ("global", "signed"),
                                          ("global", "positive")])
def test_optimize_writes_consistent_outputs(tmp_path, demo_file, esamo, method, mode, capsys):
    nc, axes, summary = outputs(tmp_path)
    rc = main(["optimize", str(demo_file), "--method", method, "--kinetic", mode, "--nc", str(nc),
               "--axes-csv", str(axes), "--summary-json", str(summary), "--allow-swings"])
    assert rc == 0
    s, _ = check_outputs(demo_file, nc, axes, summary, esamo, method, mode)
    if method == "global":   # its pairs are admissible: every block within tolerance (local swings)
        assert s["max_tip_deviation_mm"] <= 0.01 and s["max_axis_deviation_deg"] <= 0.05
        assert s["inserted_blocks"] > 0
    out = capsys.readouterr().out
    assert f"{s['total_energy_j']:.3f}" in out


def test_optimize_program_of_several_contours(tmp_path, esamo):
    rng = np.random.default_rng(3)
    xyz, axis, contour = [], [], []
    for k in range(3):
        p, a = ref.random_path(rng, 6, center=(1500.0 + 400 * k, 1200.0, 0.0))
        xyz += p
        axis += a
        contour += [k] * 6
    cl = tmp_path / "prog.csv"
    write_path_csv(cl, xyz, axis, contour)
    nc, axes, summary = outputs(tmp_path)
    assert main(["optimize", str(cl), "--nc", str(nc), "--axes-csv", str(axes), "--summary-json", str(summary)]) == 0
    s, a = check_outputs(cl, nc, axes, summary, esamo, "global", "absolute")
    assert [c["label"] for c in s["contours"]] == ["c0", "c1", "c2"]
    assert [c["points"] for c in s["contours"]] == [6, 6, 6]
    assert s["rapid_energy_j"] > 0.0 and s["rapid_time_s"] > 0.0
    # (test_solver holds global to brute force and networkx on programs; here: no worse than local)
    loc = outputs(tmp_path, "loc")
    assert main(["optimize", str(cl), "--method", "local", "--summary-json", str(loc[2])]) == 0
    assert s["total_energy_j"] <= json.loads(loc[2].read_text())["total_energy_j"] * (1 + 1e-12)


def test_normalized_axes_are_counted(tmp_path, esamo):
    rng = np.random.default_rng(12)
    xyz, axis = ref.random_path(rng, 6)
    long_axis = [tuple(1.0004 * v for v in a) if q in (1, 4) else a for q, a in enumerate(axis)]
    cl = tmp_path / "n.csv"
    write_path_csv(cl, xyz, long_axis)
    nc, axes, summary = outputs(tmp_path)
    assert main(["optimize", str(cl), "--nc", str(nc), "--axes-csv", str(axes), "--summary-json", str(summary)]) == 0
    s, _ = check_outputs(cl, nc, axes, summary, esamo, "global", "absolute")
    assert s["normalized_axes"] == 2


def test_repeated_point_writes_no_block(tmp_path, esamo):
    rng = np.random.default_rng(8)
    xyz, axis = ref.random_path(rng, 5)
    xyz.insert(3, xyz[2])
    axis.insert(3, axis[2])
    cl = tmp_path / "rep.csv"
    write_path_csv(cl, xyz, axis)
    nc, axes, summary = outputs(tmp_path)
    assert main(["optimize", str(cl), "--nc", str(nc), "--axes-csv", str(axes), "--summary-json", str(summary)]) == 0
    a = read_axes(axes)
    assert a["energy_j"][3] == 0.0 and a["segment_time_s"][3] == 0.0
    assert a["b_deg"][3] == a["b_deg"][2] and a["c_deg"][3] == a["c_deg"][2]
    s = json.loads(summary.read_text())
    # G0 above point 0, the descent, 4 segments for 6 rows (one a repeat) and their inner blocks,
    # the retract
    assert len(read_nc_moves(nc)) == 3 + 4 + s["inserted_blocks"]
    s = json.loads(summary.read_text())
    r = ref.program_energy(xyz, axis, [0] * 6, np.radians(a["b_deg"]), np.radians(a["c_deg"]), esamo)
    assert s["total_energy_j"] == pytest.approx(r["total"], rel=1e-9)


BAD_CSV = [
    ("x,y,z,i,j,k\n2000,1200,0,0,0,1\n2010,1200,abc,0,0,1\n", 3),
    ("x,y,z,i,j,k\n2000,1200,0,0,0,1\n\n# comment\n2010,1200,0,nan,0,1\n", 5),
    ("2000 1200 0 0 0 1\n2010 1200 0 0 0 0\n", 2),                      # zero tool axis
    ("2000 1200 0 0 0 1\n2010 1200 0 0 0 1.5\n", 2),                    # length off by 0.5
    ("2000 1200 0 0 0 1\n2010 1200 0 0 0\n", 2),                        # too few columns
    ("x,y,z,i,j,k\n2000,1200,0,0,0,1\n2010,1200,600,0,0,1\n", 3),       # Z travel in the way
    ("x,y,z,i,j,k\n2000,1200,0,0.1,0,0.99498743710662\n9000,1200,0,0.1,0,0.99498743710662\n", 3),  # X
]


@pytest.mark.parametrize("text, line", BAD_CSV)
def test_bad_input_exits_2_with_file_and_line_and_writes_nothing(tmp_path, capsys, text, line):
    cl = tmp_path / "bad.csv"
    cl.write_text(text)
    nc, axes, summary = outputs(tmp_path)
    rc = main(["optimize", str(cl), "--nc", str(nc), "--axes-csv", str(axes), "--summary-json", str(summary)])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"{cl}:{line}" in err, err
    assert "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["bad.csv"]     # no output, no temporary file


@pytest.mark.parametrize("first", ["0.1,0,0.99498743710662", "0,0.1,0.99498743710662"])
def test_unreachable_point_names_the_limit(tmp_path, capsys, first):
    cl = tmp_path / "far.csv"
    cl.write_text(f"x,y,z,i,j,k\n2000,1200,0,{first}\n2010,1200,600,0.1,0,0.99498743710662\n")
    assert main(["optimize", str(cl), "--nc", str(tmp_path / "o.ngc")]) == 2
    err = capsys.readouterr().err
    assert f"{cl}:3" in err and "Z travel" in err


def test_unreachable_point_after_a_vertical_one_names_its_line_and_limit(tmp_path, capsys):
    # line 2 is vertical (singular) and reachable with B = 0, C = 0; line 3 is not reachable
    # (Z travel). The error belongs to line 3.
    cl = tmp_path / "far.csv"
    cl.write_text("x,y,z,i,j,k\n2000,1200,0,0,0,1\n2010,1200,600,0.1,0,0.99498743710662\n")
    assert main(["optimize", str(cl), "--nc", str(tmp_path / "o.ngc")]) == 2
    err = capsys.readouterr().err
    assert f"{cl}:3" in err and "Z travel" in err


def test_missing_file_and_bad_option(tmp_path, capsys):
    missing = tmp_path / "none.csv"
    assert main(["optimize", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
    assert main(["optimize", str(missing), "--machine", str(tmp_path / "no.toml")]) == 2
    assert "no.toml" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        main(["optimize", str(missing), "--method", "nope"])
    assert ei.value.code == 2
    assert "--method" in capsys.readouterr().err


def test_bad_machine_file_exits_2(tmp_path, demo_file, capsys):
    m = tmp_path / "m.toml"
    m.write_text(WEAK_TOML.replace("k_e_c_nms = 1.8", "k_e_c_nms = -1.8"))
    out = tmp_path / "o.ngc"
    assert main(["optimize", str(demo_file), "--machine", str(m), "--nc", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(m) in err and "dynamics.k_e_c_nms" in err
    assert not out.exists()


def test_compare_prints_both_methods_and_a_reduction(demo_file, capsys):
    assert main(["compare", str(demo_file)]) == 0
    out = capsys.readouterr().out
    assert "local" in out and "global" in out and "reduction" in out
    row = next(ln for ln in out.splitlines() if ln.startswith("total energy"))
    loc, glo, red = re.findall(r"(-?\d+\.\d+)", row)[:3]
    assert float(red) == pytest.approx(100.0 * (float(loc) - float(glo)) / float(loc), abs=0.06)
    assert float(red) >= 25.0
    assert "%" in row


def local_infeasible_path():
    # as in test_solver.test_local_infeasible_step: local gets stuck at point 18 (line 20 with a
    # header on line 1), global does not
    xyz = [(1500.0 + 100.0 * q, 1200.0, 0.0) for q in range(20)]
    axis = [ref.axis_of(10.0, 10.0 + 20.0 * q) for q in range(20)]
    return xyz, axis


def test_compare_shows_local_infeasible_and_goes_on(tmp_path, capsys):
    m = tmp_path / "weak.toml"
    m.write_text(WEAK_TOML)
    cl = tmp_path / "p.csv"
    xyz, axis = local_infeasible_path()
    write_path_csv(cl, xyz, axis)
    assert main(["compare", str(cl), "--machine", str(m)]) == 0
    out = capsys.readouterr().out
    assert "infeasible" in out and "global" in out
    # and --method local exits 2, writing nothing, naming file and line
    nc = tmp_path / "o.ngc"
    assert main(["optimize", str(cl), "--machine", str(m), "--method", "local", "--nc", str(nc)]) == 2
    err = capsys.readouterr().err
    assert f"{cl}:21" in err             # "# test path", header, then point 18 on line 21
    assert not nc.exists()
    assert main(["optimize", str(cl), "--machine", str(m), "--nc", str(nc)]) == 0
    assert nc.exists()


def test_demo_writes_its_files(tmp_path, capsys, esamo):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--allow-swings"]) == 0
    names = sorted(os.listdir(out))
    assert names == sorted(["demo-loop.csv", "report.html"] + [f"{m}{s}" for m in ("global", "local")
                                                for s in (".ngc", "-axes.csv", "-summary.json")])
    for method in ("global", "local"):
        check_outputs(out / "demo-loop.csv", out / f"{method}.ngc", out / f"{method}-axes.csv",
                      out / f"{method}-summary.json", esamo, method, "absolute")
    g = json.loads((out / "global-summary.json").read_text())
    loc = json.loads((out / "local-summary.json").read_text())
    assert g["swings"] == 0 and loc["swings"] >= 1
    assert g["total_energy_j"] <= 0.75 * loc["total_energy_j"]
    printed = capsys.readouterr().out
    assert "reduction" in printed


def test_demo_by_default_reconfigures_local_and_prints_the_papers_table(tmp_path, capsys):
    """SPEC 9 by default: global neither swings nor reconfigures, local reconfigures once (where
    the paper's local swings); the paper's comparison (--allow-swings) is printed too."""
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    g = json.loads((out / "global-summary.json").read_text())
    loc = json.loads((out / "local-summary.json").read_text())
    assert (g["swings"], g["reconfigurations"], g["reconfigure_points"]) == (0, 0, [])
    assert (loc["swings"], loc["reconfigurations"]) == (0, 1) and loc["allow_swings"] is False
    (p,) = loc["reconfigure_points"]
    a = read_axes(out / "local-axes.csv")
    assert p["contour"] == 0 and 0 < p["index"] < len(a["index"]) - 1
    # the row of the point holds the pose after it, its energy and time count the re-pose
    assert abs(a["c_deg"][p["index"]] - p["c_before_deg"]) > 300.0
    assert loc["total_energy_j"] == pytest.approx(float(np.sum(a["energy_j"])), rel=1e-12)
    assert loc["cycle_time_s"] == pytest.approx(float(np.sum(a["segment_time_s"])), rel=1e-12)
    text = (out / "local.ngc").read_text()
    assert f"reconfigure at point {p['index']}" in text and "reconfigure: approach" in text
    printed = capsys.readouterr().out
    tables = printed.split("the paper's model (--allow-swings)")
    assert len(tables) == 2
    row = lambda t, name: re.search(rf"(?m)^{re.escape(name)}\s+(.*)$", t).group(1).split()  # noqa: E731
    assert row(tables[0], "reconfigurations") == ["1", "0"] and row(tables[0], "swings (|dC| > 90 deg)") == ["0", "0"]
    assert row(tables[1], "swings (|dC| > 90 deg)") == ["1", "0"]
    # the paper's 31 %
    assert row(tables[1], "total energy [J]")[2] == "31.4"


def test_python_dash_m_end_to_end(tmp_path, demo_file, esamo):
    nc, axes, summary = outputs(tmp_path)
    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    p = subprocess.run([sys.executable, "-m", "laserpose", "optimize", str(demo_file), "--nc", str(nc),
                        "--axes-csv", str(axes), "--summary-json", str(summary)],
                       capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr
    check_outputs(demo_file, nc, axes, summary, esamo, "global", "absolute")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z,i,j,k\n1,2,3,0,0,1\n1,2,x,0,0,1\n")
    p = subprocess.run([sys.executable, "-m", "laserpose", "optimize", str(bad), "--nc", str(tmp_path / "b.ngc")],
                       capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 2 and f"{bad}:3" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "b.ngc").exists()


@pytest.mark.parametrize("user_value, expect", [(None, "None 0 False"), ("1", "1 1 True")])
def test_the_program_turns_numpy_huge_pages_off_unless_the_user_set_them(user_value, expect):
    """The ``laserpose`` program (cli.script) turns huge pages off before numpy loads; importing
    laserpose.cli and running its main() leave the environment alone."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMPY_MADVISE_HUGEPAGE", "_RJEM_MALLOC_CONF")}
    if user_value is not None:
        env["NUMPY_MADVISE_HUGEPAGE"] = user_value
    code = ("import os, sys, laserpose.cli\n"
            "before = dict(os.environ)\n"
            "try:\n    laserpose.cli.main(['--version'])\nexcept SystemExit:\n    pass\n"
            "assert dict(os.environ) == before\n"
            "def run(argv, choose_jit=False):\n"
            "    import numpy\n"
            "    print(before.get('NUMPY_MADVISE_HUGEPAGE'), os.environ['NUMPY_MADVISE_HUGEPAGE'],\n"
            "          numpy._core.multiarray._get_madvise_hugepage(), flush=True)\n"
            "    return 0\n"
            "laserpose.cli._run = run\n"
            "laserpose.cli.script()\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == expect
