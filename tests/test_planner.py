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
    # LinuxCNC ran this program in 11.697 s (docs/linuxcnc.md, `python benchmarks/linuxcnc.py`,
    # 284 blocks); the model agrees within 1 %
    assert c["time_s"] == pytest.approx(11.697 + c["standstill_s"], rel=0.01)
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


# ---------------------------------------------------------------------------------------------
# The servo loop's shortcuts and the packed queue (issue 20, item 6): the same numbers as the
# plain work, on random programs that take every kind of join.
# ---------------------------------------------------------------------------------------------
def _random_program(rng, blocks: int) -> str:
    """A random LinuxCNC program: X/Y/Z-only runs (tangent joins, corners, blend arcs), rotary-only
    and five-axis blocks of every length down to a micron, G93 and G94 feeds, rapids, the three
    path controls, dwells and laser starts and stops."""
    out = ["G21 G90 G64 P0.01", "G0 X100 Y100 Z100 B0 C0"]
    pos = np.array([100.0, 100.0, 100.0, 0.0, 0.0])
    direction = rng.normal(size=3)
    for _ in range(blocks):
        r = rng.random()
        if r < 0.04:
            out.append(rng.choice(["G61", "G61.1", "G64", "G64 P0.05", "G64 P0.001"]))
        elif r < 0.07:
            out.append(rng.choice(["M3", "M5", "G4 P0.01", "G4 P0.002"]))
        step = np.zeros(5)
        scale = 10.0 ** rng.uniform(-3, 1)
        kind = rng.random()
        if kind < 0.45:                       # X/Y/Z only, mostly along a slowly turning direction
            direction = direction + rng.normal(scale=rng.choice([0.02, 0.3, 2.0]), size=3)
            step[:3] = direction / np.linalg.norm(direction) * scale
        elif kind < 0.6:                      # B/C only
            step[3:] = rng.normal(scale=scale, size=2)
        else:                                 # five axes
            step[:3] = rng.normal(scale=scale, size=3)
            step[3:] = rng.normal(scale=scale * rng.uniform(0.01, 2.0), size=2)
        pos = pos + np.round(step, 4)
        words = " ".join(f"{a}{v:.4f}" for a, v in zip("XYZBC", pos))
        g = rng.random()
        if g < 0.08:
            out.append(f"G0 {words}")
        elif g < 0.55:
            out.append(f"G93 G1 {words} F{rng.uniform(200.0, 60000.0):.4f}")
        else:
            out.append(f"G94 G1 {words} F{rng.uniform(60.0, 30000.0):.4f}")
    out.append("M2")
    return "\n".join(out) + "\n"


def _fresh_queue(nc, machine):
    from laserpose.nc.planner import linuxcnc29
    from laserpose.nc.planner.motion import plan_input, queue
    inp = plan_input(nc, machine)
    return inp, linuxcnc29, queue(inp, machine, linuxcnc29)


def _run_all(mod, q, inp, machine, shortcuts):
    geo, fs, fl, blk = q[0], q[1].copy(), q[2].copy(), q[3]
    n = len(inp.rapid)
    cap = 200_000
    buf, seg = np.zeros((cap, 5)), np.zeros(cap, np.int64)
    cycles, blk_e, span = np.zeros(n, np.int64), np.zeros((n, 2)), np.full((n, 2), -1, np.int64)
    econst = np.array([machine.inertia_b_kgm2, machine.inertia_c_kgm2, machine.torque_b_max_nm,
                       machine.torque_c_max_nm, machine.k_e_b_nms, machine.k_e_c_nms])
    v_limit = float(max(machine.axis_limits()[0][:3]))
    c = mod.run(geo, fs, fl, blk, 0, len(blk), inp.wait_s, v_limit, machine.controller.period_s, buf, seg, cycles,
                econst, 0, blk_e, span, 0, shortcuts)
    assert c <= cap
    return c, cycles, blk_e, span, buf[:c], seg[:c], fs, fl


@pytest.mark.parametrize("seed", range(12))
def test_the_servo_loops_shortcuts_change_no_bit(seed):
    """The servo loop with its shortcuts (the trapezoid's root left out where the target speed
    bounds it, the end-of-segment check where the end is out of a period's reach) against the same
    loop doing all the work: every period's pose and reported block, each block's periods, energy
    and span, and the queue's final state, bit for bit; and the parallel run of plan() the same
    (its stretches between waits start from the head at rest: the energy to float rounding)."""
    rng = np.random.default_rng(seed)
    m = ESAMO if seed % 3 else ESAMO.with_changes(axes=type(ESAMO.axes)(x_acc_mm_s2=5000.0, c_acc_deg_s2=500.0))
    nc = parse_nc(_random_program(rng, 60), f"r{seed}.ngc")
    inp, mod, q = _fresh_queue(nc, m)
    fast = _run_all(mod, q, inp, m, True)
    slow = _run_all(mod, q, inp, m, False)
    assert fast[0] == slow[0] and fast[0] > 100
    for a, b in zip(fast[1:], slow[1:]):
        assert np.array_equal(a, b)
    p = plan(nc, m)
    assert p.n_cycles == fast[0] and np.array_equal(p.cycles, fast[1])
    assert p.friction_j == pytest.approx(fast[2][:, 0], rel=1e-12, abs=1e-15)
    assert p.kinetic_j == pytest.approx(fast[2][:, 1], rel=1e-12, abs=1e-15)
    assert np.array_equal(p.first, fast[3][:, 0]) and np.array_equal(p.last, fast[3][:, 1])


def _blend_velocities_numpy(fs, fl, geo, v_limit):
    """tpComputeBlendVelocity of every segment and the next, written with numpy's array operations
    (what linuxcnc29._pack_kernel computes segment by segment)."""
    from laserpose.nc.planner import linuxcnc29 as L
    m = len(fs)
    this, nxt = np.zeros(m), np.zeros(m)
    if m < 2:
        return this, nxt
    acc = fs[:, L.F_MAXACC] * np.where((fl[:, L.B_TERM] == L.PARABOLIC) | (fl[:, L.B_BPREV] != 0), 0.5, 1.0) \
        * np.where(fl[:, L.B_KIND] == L.ARC, L.BLEND_ACC_RATIO_TANGENTIAL, 1.0)
    tv = np.minimum(fs[:, L.F_REQVEL], fs[:, L.F_MAXVEL])
    tv = np.where(fl[:, L.B_PROT] != 0, tv, np.minimum(tv, v_limit))
    length = fs[:, L.F_TARGET] * np.where(fl[:, L.B_FINAL] != 0, 1.0, 0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        vr = np.minimum(np.sqrt(acc * length), tv)
        a1, a2, vr1, vr2 = acc[:-1], acc[1:], vr[:-1], vr[1:]
        t_reach = np.minimum(fs[:-1, L.F_TARGET] / vr1, fs[1:, L.F_TARGET] / vr2)
        t_blend = np.minimum(t_reach, np.maximum(vr1 / a1, vr2 / a2))
        vb1, vb2 = np.minimum(vr1, t_blend * a1), np.minimum(vr2, t_blend * a2)
        dot = np.clip((geo[:-1, L.G_UV:L.G_UV + 3] * geo[1:, L.G_UV:L.G_UV + 3]).sum(axis=1), -1.0, 1.0)
        cos_t = np.cos(np.arccos(-dot) / 2.0)
        tol = fs[:-1, L.F_TOL]
        vt = np.where((tol > 0.0) & (cos_t > L._MIN_COS_THETA), 2.0 * np.sqrt(a1 * tol / cos_t), np.inf)
    this[:-1], nxt[:-1] = np.minimum(vb1, vt), np.minimum(vb2, vt)
    return this, nxt


@pytest.mark.parametrize("seed", range(6))
def test_packed_queue_and_its_reset(seed):
    """pack's kernel: the blend speeds as numpy's array operations give them (NaN where a speed is
    0, as there), the flags from prepare's arrays; and reset() after a run gives the queue back
    as pack made it, bit for bit (plan_on_path runs each stretch again from it)."""
    from laserpose.nc.planner import linuxcnc29 as L
    rng = np.random.default_rng(100 + seed)
    nc = parse_nc(_random_program(rng, 80), f"q{seed}.ngc")
    inp, mod, q = _fresh_queue(nc, ESAMO)
    geo, fs, fl, blk, term, kind = q
    this, nxt = _blend_velocities_numpy(fs, fl, geo, float(max(ESAMO.axis_limits()[0][:3])))
    np.testing.assert_array_equal(fs[:, L.F_BV_THIS], this)
    np.testing.assert_array_equal(fs[:, L.F_BV_NEXT], nxt)
    assert np.array_equal(fl[:, L.B_TERM], term) and np.array_equal(fl[:, L.B_KIND], kind)
    assert np.array_equal(fl[:, L.B_RAPID], inp.rapid[blk]) and np.all(fs[:, L.F_CYCLE] == 0.001)
    f0, l0 = fs.copy(), fl.copy()
    _run_all(mod, q, inp, ESAMO, True)
    ran = _run_all(mod, (geo, fs, fl, blk), inp, ESAMO, True)
    f1, l1 = ran[6], ran[7]
    assert not np.array_equal(f1, f0)
    L.reset(f1, l1, 0, len(blk), 0.001)
    assert np.array_equal(f1, f0) and np.array_equal(l1, l0)


def _brute_deviation(tip, axis, p0, p1, a01):
    """The nearest of the given chords by brute force, and the axis angle from slerp at its u."""
    best, bu, bq = math.inf, 0.0, -1
    for q in range(len(p0)):
        d = p1[q] - p0[q]
        u = float(np.clip((tip - p0[q]) @ d / (d @ d), 0.0, 1.0))
        e = float(np.linalg.norm(tip - (p0[q] + u * d)))
        if e < best:
            best, bu, bq = e, u, q
    a0, a1 = a01[bq]
    om = math.acos(min(1.0, float(a0 @ a1)))
    ref = a0 if om < 1e-12 else (math.sin((1 - bu) * om) * a0 + math.sin(bu * om) * a1) / math.sin(om)
    return best, math.degrees(math.acos(min(1.0, float(ref @ axis) / (np.linalg.norm(ref) * np.linalg.norm(axis)))))


def test_the_path_search_keeps_to_the_contour_it_cuts():
    """Two contours over the same edge, 0.004 mm apart, the second with its axis tilted 10 deg (a
    second pass, as NX's multi-depth contours): a tip of the first pass that wanders 0.003 mm
    toward the second is still measured against its own contour. The search took the second
    pass's chord there and kept it for the rest of the run (ptr - 2 never reaches back): 10 deg
    of axis and, on nx_variable_contour_ust_a2.cls, a tip 3.6 mm off. Oracle: the nearest chord of
    the run's own contour by brute force."""
    from types import SimpleNamespace

    from laserpose.nc.planner.deviation import cut_path, cut_segments, path_deviation
    xs = np.linspace(0.0, 100.0, 11)
    tilt = np.array([math.sin(math.radians(10)), 0.0, math.cos(math.radians(10))])
    xyz = np.concatenate([np.c_[xs, np.zeros(11), np.zeros(11)], np.c_[xs, np.full(11, 0.004), np.zeros(11)]])
    axes = np.concatenate([np.tile([0.0, 0.0, 1.0], (11, 1)), np.tile(tilt, (11, 1))])
    cl = SimpleNamespace(xyz=xyz, axis=axes, contour=np.repeat([0, 1], 11))
    p0, p1, a01, span = cut_segments(cl)
    assert span.tolist() == [[0, 10]] * 10 + [[10, 20]] * 10
    rng = np.random.default_rng(7)
    m = 400
    tip = np.c_[np.linspace(0.0, 100.0, m), rng.uniform(-0.003, 0.003, m), np.zeros(m)]
    tip[150, 1] = 0.0035   # nearer the second pass than the first
    axis = np.tile([0.0, 0.0, 1.0], (m, 1))
    t, a, seg = _search(tip, axis, np.ones(m, np.bool_), cut_path(cl))
    want = np.array([_brute_deviation(tip[s], axis[s], p0[:10], p1[:10], a01[:10]) for s in range(m)])
    assert np.all(seg < 10), np.flatnonzero(seg >= 10)[:5]
    np.testing.assert_allclose(t, want[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a, want[:, 1], rtol=0, atol=1e-9)
    assert t.max() <= 0.0035 + 1e-12 and a.max() < 1e-6


def _search(tip, axis, laser, path, window=64):
    from laserpose.nc.planner.deviation import _deviations
    m = len(tip)
    t, a, seg = np.zeros(m), np.zeros(m), np.zeros(m, np.int64)
    _deviations(tip, axis, laser, *path[:4], window, *path[4:], t, a, seg)
    return t, a, seg


def _search_every_chord(tip, axis, laser, p0, p1, a01, span, window=64):
    """The plain twin of the search: every chord of the range measured (no bound leaves one out)."""
    from laserpose.nc.planner.deviation import _chord
    chord = getattr(_chord, "py_func", _chord)
    m, k = len(tip), len(p0)
    t, a, seg = np.zeros(m), np.zeros(m), np.full(m, -1, np.int64)
    ptr, was_on = 0, False
    for s in range(m):
        if not laser[s]:
            was_on = False
            continue
        lo, hi = (max(ptr - 2, span[ptr, 0]), min(ptr + window, span[ptr, 1])) if was_on else (max(ptr - 2, 0), k)
        was_on = True
        best, bu, bq = math.inf, 0.0, ptr
        for q in range(lo, hi):
            d, u = chord(tip, s, p0, p1, q)
            if d < best:
                best, bu, bq = d, u, q
        ptr = bq
        t[s], seg[s] = best, bq
        _, ax = _brute_deviation(tip[s], axis[s], p0[bq:bq + 1], p1[bq:bq + 1], a01[bq:bq + 1])
        a[s] = ax
    return t, a, seg


@pytest.mark.parametrize("seed", range(6))
def test_the_bounded_search_is_the_search_of_every_chord(seed):
    """The path search leaves out chords by lower bounds (their last distance less the tip's motion
    since; their group's bounding sphere). Against the plain search that measures every chord of
    the range: the same chord, distance and axis for every sample, over stretches that share the
    search's memory, laser on and off, and contours that cross and run over each other."""
    from types import SimpleNamespace

    from laserpose.nc.planner.deviation import BIG_GROUP, cut_path
    rng = np.random.default_rng(seed)
    pts, axes, contour = [], [], []
    for c in range(int(rng.integers(3, 7))):
        n = int(rng.integers(2, 3 * BIG_GROUP))
        start = rng.uniform(-5, 5, 3) if c % 2 else np.zeros(3)   # every other one over the first
        step = rng.normal(0, 1, (n, 3)) * rng.choice([0.05, 1.0, 3.0])
        pts.append(start + np.cumsum(step, axis=0))
        ax = rng.normal(0, 0.3, (n, 3)) + [0, 0, 1]
        axes.append(ax / np.linalg.norm(ax, axis=1)[:, None])
        contour += [c] * n
    cl = SimpleNamespace(xyz=np.concatenate(pts), axis=np.concatenate(axes), contour=np.array(contour))
    path = cut_path(cl)
    p0, p1, a01, span = path[:4]
    # samples: along the CL points, with noise, jumps and laser-off stretches; three calls
    idx = np.sort(rng.integers(0, len(cl.xyz) - 1, 3000))
    w = rng.uniform(0, 1, 3000)[:, None]
    tip = (1 - w) * cl.xyz[idx] + w * cl.xyz[idx + 1] + rng.normal(0, rng.choice([1e-3, 0.2]), (3000, 3))
    axis = cl.axis[idx] + rng.normal(0, 0.01, (3000, 3))
    laser = rng.uniform(0, 1, 3000) > 0.03
    laser[rng.integers(0, 3000, 20)] = False
    for a, b in ((0, 1000), (1000, 1001), (1001, 3000)):
        got = _search(np.ascontiguousarray(tip[a:b]), np.ascontiguousarray(axis[a:b]), laser[a:b], path)
        want = _search_every_chord(tip[a:b], axis[a:b], laser[a:b], p0, p1, a01, span)
        np.testing.assert_array_equal(got[2], want[2])
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-9)


def test_a_long_program_is_checked_on_the_path_as_verify_checks_it(tmp_path, capsys):
    """``optimize`` checked the planned motion only up to 5e6 servo periods (83 minutes on the
    machine); ``verify`` always did. On the NX file nx_variable_contour_ust_a2.cls with
    benchmarks/big-travel.toml (4.8e7 periods) optimize said nothing and wrote a program that
    verify refused (exit 3, the blend 0.25 deg off the axis at line 4382; 2521 blocks). Now both
    check every program: here the tilt in one segment at 1.2 mm/min, 6e6 periods."""
    import paths
    xyz, axis = paths.tilt_in_one_segment()
    csv = tmp_path / "slow.csv"
    csv.write_text("x,y,z,i,j,k,feed_mm_min\n" + "".join(
        ",".join(repr(float(v)) for v in [*p, *a, 1.2]) + "\n" for p, a in zip(xyz, axis)))
    args = ["--machine", "linuxcnc-5axiskins", "--output", "tcp", "--work-offset=-1060,-1200,-100"]
    code, out, err = run_main(capsys, "optimize", csv, "--nc", tmp_path / "s.ngc", "--summary-json",
                              tmp_path / "s.json", *args)
    assert code == 0, err
    c = json.loads((tmp_path / "s.json").read_text())["controller"]
    assert c["time_s"] > 5e3 and "path_check" not in c, c.get("path_check")
    assert c["max_tip_deviation_mm"] <= 0.01 + 0.01 and c["max_axis_deviation_deg"] <= 2 * 0.05
    code, out, err = run_main(capsys, "verify", tmp_path / "s.ngc", csv, *args)
    assert code == 0, err
    assert "planned motion (linuxcnc-2.9)" in out


def test_stretches_met_again_are_not_planned_again(tmp_path):
    """``optimize``'s exact-stop rounds plan the program again; a stretch between waits whose
    queue rows are what they were is taken from the round before (``plan_on_path(known=...)``).
    Oracle: the plan of the same program without it, to the bit: every block's planned tip and
    axis deviation and the maxima, with every stretch met again and with one of them changed (the
    exact stops of the first contour taken out)."""
    import paths

    import laserpose
    from laserpose.nc.parser import parse_nc, tcp_lines
    from laserpose.nc.planner import plan_on_path
    xyz, axis = paths.tilt_in_one_segment()
    rows = [(*p, *a, c) for c, off in ((0, 0.0), (1, 30.0)) for p, a in zip(xyz + [0, off, 0], axis)]
    csv = tmp_path / "two.csv"
    csv.write_text("x,y,z,i,j,k,contour\n" + "".join(",".join(repr(float(v)) for v in r[:6]) + f",{r[6]}\n"
                                                     for r in rows))
    m = laserpose.load_machine("linuxcnc-5axiskins", work_offset_mm=(-1060, -1200, -100))
    cl = laserpose.read_cl(str(csv), m)
    opt = laserpose.optimize(cl, m, output="tcp")
    text = opt.nc_program().decode()
    assert opt.summary["controller"]["exact_stops"] and text.count("G61") >= 2

    def parse(t):
        return parse_nc(t, "p.ngc", laser_on=m.nc.laser_on, laser_off=m.nc.laser_off, tcp_lines=tcp_lines(m.nc))

    first_g61 = text.index("G61\n")
    changed = text[:first_g61] + text[first_g61 + 4:]     # the first contour's stop taken out
    for other in (text, changed):
        known: dict = {}
        plan_on_path(parse(text), m, opt.result.cl, "tcp", known=known)
        assert known
        _, dev, bt, ba = plan_on_path(parse(other), m, opt.result.cl, "tcp", known=known)
        _, dev0, bt0, ba0 = plan_on_path(parse(other), m, opt.result.cl, "tcp")
        assert dev == dev0
        np.testing.assert_array_equal(bt, bt0)
        np.testing.assert_array_equal(ba, ba0)
    assert bt0.max() > 0 and ba0.max() > 0
