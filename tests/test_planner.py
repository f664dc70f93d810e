"""The planner model ``linuxcnc-2.9`` (SPEC 11) without LinuxCNC: analytic profiles, the
compiled kernel against its plain-Python run, and the outputs that carry it.
(tests/test_lcnc_planner.py holds it against LinuxCNC's own planner.)"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from clirun import run_main

from laserpose.machine import load_machine
from laserpose.nc.parser import parse_nc
from laserpose.nc.planner import PLANNERS, plan
from laserpose.nc.planner.motion import TASK_LATENCY_S

ESAMO = load_machine("esamo-2545")


def _prog(body: str, head: str = "G21 G90 G64 P0.01\nG0 X100 Y100 Z100 B0 C0\n") -> str:
    return head + body + "M2\n"


def test_registry_names_the_machine_files_planner():
    assert list(PLANNERS) == ["linuxcnc-2.9"] and ESAMO.controller.planner in PLANNERS


@pytest.mark.parametrize("length, feed, acc", [(100.0, 6000.0, 20000.0), (5.0, 18000.0, 20000.0),
                                                (200.0, 30000.0, 5000.0), (0.3, 600.0, 20000.0)])
def test_a_lone_block_runs_its_trapezoid_at_half_the_acceleration(length, feed, acc):
    """A G64 block blends parabolically, so LinuxCNC halves its acceleration (tpGetScaledAccel) even
    with nothing to blend into: rest to rest at a/2, cruise at F. The analytic time, within 3 periods
    (one of the discrete trapezoid, two of the joint interpolation that ``time_s`` is measured on)."""
    m = ESAMO.with_changes(axes=type(ESAMO.axes)(x_acc_mm_s2=acc))
    nc = parse_nc(_prog(f"G94 G1 X{100 + length} F{feed}\n"), "p.ngc")
    p = plan(nc, m)
    v, a = feed / 60.0, acc / 2.0
    t = length / v + v / a if length > v * v / a else 2.0 * math.sqrt(length / a)
    assert abs(p.time_s - t) <= 3 * m.controller.period_s + 1e-12, (p.time_s, t)


def test_axis_limits_bound_each_block_by_its_share():
    """A block that moves X and C: its speed is the smaller of F and the C limit's share
    (emccanon's getStraightVelocity), its time at least the C travel over the C limit."""
    m = ESAMO.with_changes(axes=type(ESAMO.axes)(c_vel_deg_s=10.0))
    nc = parse_nc(_prog("G94 G1 X200 C100 F60000\n"), "p.ngc")     # 100 deg at 10 deg/s: >= 10 s
    p = plan(nc, m)
    assert 10.0 <= p.time_s <= 10.0 + 0.1, p.time_s
    assert p.inp.programmed_s[0] == pytest.approx(0.1)             # 100 mm at 1000 mm/s asked for


def test_waits_stand_the_task_latency_and_the_dwell():
    nc = parse_nc(_prog("G94 G1 X110 F6000\nM3\nG4 P0.25\nG1 X120 F6000\nM5\nG1 X130 F6000\n"), "p.ngc")
    p = plan(nc, ESAMO)
    assert p.standstill_s == pytest.approx(0.25 + 2 * TASK_LATENCY_S)     # two waits: before X120 and X130
    one = plan(parse_nc(_prog("G94 G1 X110 F6000\n"), "q.ngc"), ESAMO).time_s
    assert p.time_s == pytest.approx(3 * one + p.standstill_s, abs=0.01)
    assert p.summary()["contours"][0]["first_line"] == 6


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    from laserpose.cli import main
    d = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(d / "out")]) == 0
    return d / "out"


def test_summary_has_the_controller_block(demo_dir):
    s = json.loads((demo_dir / "global-summary.json").read_text())
    c = s["controller"]
    assert c["planner"] == "linuxcnc-2.9" and c["period_s"] == 0.001
    assert c["programmed_time_s"] > s["cycle_time_s"]      # the cut and the approach and retract at F
    # LinuxCNC ran this program in 11.87 s (docs/linuxcnc.md); the model agrees within 1 %
    assert c["time_s"] == pytest.approx(11.87 + c["standstill_s"], rel=0.01)
    assert c["laser_on_s"] < c["time_s"] and len(c["contours"]) == 1
    assert c["energy_j"] == pytest.approx(c["friction_energy_j"] + c["kinetic_energy_j"])
    assert c["energy_j"] > s["total_energy_j"]         # kinetic 20-35 times on the controller (SPEC 11)


def test_compiled_kernel_equals_its_plain_python_run(demo_dir):
    """The same plan, bit for bit, with numba's kernels and with NUMBA_DISABLE_JIT=1 (the plain
    Python they are compiled from)."""
    code = ("import json, sys; from laserpose.nc.parser import read_nc; from laserpose.nc.planner import plan; "
            "from laserpose.machine import load_machine; p = plan(read_nc(sys.argv[1]), load_machine('esamo-2545'));"
            "print(json.dumps([p.n_cycles, p.cycles.tolist(), p.friction_j.tolist(), p.kinetic_j.tolist(), "
            "p.first.tolist(), p.last.tolist()]))")
    prog = str(demo_dir / "global.ngc")
    outs = []
    for jit in ("0", "1"):
        env = dict(os.environ, NUMBA_DISABLE_JIT=jit)
        r = subprocess.run([sys.executable, "-c", code, prog], capture_output=True, text=True, env=env, timeout=900)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads(r.stdout))
    assert outs[0] == outs[1]


def test_samples_and_the_parallel_run_agree(demo_dir):
    from laserpose.nc.parser import read_nc
    nc = read_nc(str(demo_dir / "local.ngc"))           # a reconfiguration: several stretches
    a, b = plan(nc, ESAMO), plan(nc, ESAMO, samples=True)
    assert a.n_cycles == b.n_cycles and np.array_equal(a.cycles, b.cycles)
    assert np.array_equal(a.first, b.first) and np.array_equal(a.last, b.last)
    assert a.energy_j == pytest.approx(b.energy_j, rel=1e-12)
    assert b.samples.shape == (b.n_cycles, 5)
    # the last planned pose is the program's last
    assert np.allclose(b.samples[-1], nc.pose[-1])


def test_estimate_command(demo_dir, capsys):
    code, out, err = run_main(capsys, "estimate", demo_dir / "global.ngc")
    assert code == 0, err
    assert "time on the controller" in out and "the blocks that lose the most time" in out
    rows = [ln for ln in out.splitlines() if ln.strip()[:1].isdigit()]
    assert len(rows) == 10


def test_estimate_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.ngc"
    bad.write_text("G0 X0 Y0 Z0 B0 C0\nG1 X1 Q3 F100\n")
    code, out, err = run_main(capsys, "estimate", bad)
    assert code == 2 and "bad.ngc" in err and "Traceback" not in err
    code, out, err = run_main(capsys, "estimate", tmp_path / "missing.ngc")
    assert code == 2 and "missing.ngc" in err


@pytest.fixture(scope="module")
def tilt_tcp(tmp_path_factory):
    """The tilt in one segment (tests/paths.py) as a tcp program on the 5axiskins preset: its B tilt
    in one short block beside blocks that move only X, where LinuxCNC's parabolic blend lets the
    tool axis lag (0.49 deg on LinuxCNC, docs/linuxcnc.md)."""
    import paths
    from laserpose.cli import main
    d = tmp_path_factory.mktemp("tilt")
    cl = np.column_stack(paths.tilt_in_one_segment())
    csv = d / "tilt.csv"
    csv.write_text("x,y,z,i,j,k\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in cl) + "\n")
    args = ["--machine", "linuxcnc-5axiskins", "--output", "tcp", "--work-offset=-1060,-1200,-100"]
    assert main(["optimize", str(csv), "--nc", str(d / "t.ngc"), "--summary-json", str(d / "t.json"), *args]) == 0
    return d, csv, args


def test_joins_that_would_leave_the_path_stop(tilt_tcp):
    d, csv, args = tilt_tcp
    text = (d / "t.ngc").read_text()
    c = json.loads((d / "t.json").read_text())["controller"]
    assert c["exact_stops"] and "G61" in text
    assert c["max_axis_deviation_deg"] <= 2 * 0.05 and c["max_tip_deviation_mm"] <= 0.01 + 0.01
    # G61 before the first stopping block's line, the path tolerance again after the last one
    lines = text.splitlines()
    g61 = [k + 1 for k, ln in enumerate(lines) if ln == "G61"]
    assert g61 and all(lines[k].startswith("G1") for k in g61)          # a block follows it


def test_verify_refuses_a_blend_that_leaves_the_path(tilt_tcp, capsys):
    d, csv, args = tilt_tcp
    code, out, err = run_main(capsys, "verify", d / "t.ngc", csv, *args)
    assert code == 0, err
    assert "planned motion (linuxcnc-2.9)" in out
    blended = d / "blended.ngc"
    blended.write_text("".join(ln for ln in (d / "t.ngc").read_text().splitlines(keepends=True)
                               if ln.strip() != "G61" and not (ln.startswith("G64") and blended.exists())))
    text = blended.read_text().splitlines(keepends=True)
    first = next(k for k, ln in enumerate(text) if ln.startswith("G64"))
    blended.write_text("".join(ln for k, ln in enumerate(text) if not (ln.startswith("G64") and k > first)))
    code, out, err = run_main(capsys, "verify", blended, csv, *args)
    assert code == 3, (out, err)
    assert "the blended motion on the controller leaves the path" in err and "tool axis" in err
    import re
    line = int(re.search(r"line (\d+): the blended motion", err).group(1))
    assert blended.read_text().splitlines()[line - 1].startswith("G1")
