"""C turns about a standing tip at a vertical CL point (issue 23 item 5, "valid parts refused").

One vertical CL point between tilted ones whose azimuths differ: the pole's C comes from one
neighbour, so the segment into it (or out of it) carries C by up to 90 deg across its singular
stretch (SPEC 9's tracking), a few 1e-5 of u wide, while the tip stands. In joint output the
pivot must follow L1's circle there: 16 bisection levels gave blocks of 16 deg of C (the tip
2.9 mm off, exit 3), and verify took the first of the blocks that all fit the vertical point for
the point. Checked here independently of verify: the program's G1 blocks parsed by a regular
expression, SPEC 2's forward kinematics at v = k/256 (the tip within the tip tolerance of the CL
chord, and within it of the vertical point itself while C turns there), the blocks' times (G93)
against the model's cycle time, and LinuxCNC's interpreter reading the same moves.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from clirun import run_main as cli
from test_nearpole import _chord, _fk, _parse, check_program

import laserpose as lp

F93 = re.compile(r"^G1 .* F(\S+)")


def _axis(tilt_deg, azimuth_deg):
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    return (math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t))


def _write(path, rows):
    path.write_text("x,y,z,i,j,k\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows))
    return path


def _pole90(d):
    """The smallest part of the issue: 0.2 tilt at azimuth 0, vertical, 0.2 tilt at azimuth 90."""
    a = 0.9797958971132712
    return _write(d / "pole90.csv", [(0, 0, 0, 0.2, 0, a), (5, 0, 0, 0, 0, 1), (10, 0, 0, 0, 0.2, a)])


def _step_into_pole(d, first_az, second_az, tilt=19.0, step=4.2):
    """4.2 mm steps at 19 deg of tilt, azimuth ``first_az``; ONE vertical point; then azimuth
    ``second_az``."""
    rows = [(1000 + step * q, 1000, 0) + _axis(tilt, first_az) for q in range(5)]
    rows.append((1000 + step * 5, 1000, 0, 0.0, 0.0, 1.0))
    rows += [(1000 + step * (6 + q), 1000, 0) + _axis(tilt, second_az) for q in range(6)]
    return _write(d / f"step-{first_az:g}-{second_az:g}.csv", rows)


def _noise_pair(d):
    """Two points tilted 0.002 deg (just above singular_tol_deg) at azimuths 0 and 90."""
    return _write(d / "pair.csv", [(1000, 1000, 0) + _axis(0.002, 0.0), (1005, 1000, 0) + _axis(0.002, 90.0)])


PARTS = {
    "pole90": _pole90,
    "step-90-0": lambda d: _step_into_pole(d, 90.0, 0.0),
    "step-0-90": lambda d: _step_into_pole(d, 0.0, 90.0),
    "pair-0.002": _noise_pair,
}


def _dense_check(text, cl_path, output, m):
    """Every laser-on block at v = k/256: the tip within the tip tolerance (plus the words'
    rounding) of the contour's chords; where a block has B = 0 at an end and both ends stand at a
    vertical CL point, within it of that point itself. Returns the largest C turn (deg) made
    by blocks with B = 0 at an end and an end at one point (the longest steps end the turn in
    the block that leaves the point, its tip within the tolerance of the chord), and the largest
    tip distance seen."""
    cl = lp.read_cl(str(cl_path))
    xyz, axes = np.asarray(cl.xyz, float), np.asarray(cl.axis, float)
    vertical = [s for s in range(len(xyz)) if math.hypot(axes[s, 0], axes[s, 1]) <= math.sin(math.radians(1e-3))]
    slack = 0.05 * m.cut.tip_tol_mm + 2e-4 + (0 if output == "tcp" else (m.l1_mm + 2 * m.l2_mm) * math.radians(1e-5))
    blocks = _parse(text, m, output)
    turn = {s: 0.0 for s in vertical}
    worst = 0.0
    prev = None
    for q, laser, line in blocks:
        if laser and prev is not None:
            pts = [_fk(*(pa + v * (pb - pa) for pa, pb in zip(prev, q)), m, output)[0] for v in np.linspace(0, 1, 257)]
            for tip in pts:
                d = min(_chord(tip, xyz[s - 1], xyz[s])[0] for s in range(1, len(xyz)))
                worst = max(worst, d)
                assert d <= m.cut.tip_tol_mm + slack, (line, d)
            if prev[3] == 0.0 or q[3] == 0.0:
                for s in vertical:
                    at = [np.linalg.norm(_fk(*e, m, output)[0] - xyz[s]) <= 1e-3 for e in (prev, q)]
                    if all(at):
                        held = max(np.linalg.norm(t - xyz[s]) for t in pts)
                        assert held <= m.cut.tip_tol_mm + slack, (line, "tip leaves the point", held)
                    if any(at):       # (the block leaving the point may end the turn: issue 21 item 5)
                        turn[s] += abs(math.degrees(q[4] - prev[4]))
        prev = q
    return max(turn.values(), default=0.0), worst


# case: `accept-c-turn-at-vertical-point`
@pytest.mark.parametrize("output", ["joint", "tcp"])
@pytest.mark.parametrize("part", sorted(PARTS))
def test_a_c_turn_at_a_vertical_point_gives_a_program_that_verifies(capsys, tmp_path, output, part):
    """optimize writes (it verifies the program itself) and verify accepts; on main the joint
    runs of the three parts with one vertical point exited 3 ("tip 1.32 mm off the chord", "an
    inner block out of order", "runs 0.0839868 s (G93), the model 0.138817 s")."""
    cl = PARTS[part](tmp_path)
    nc, summary = tmp_path / "o.ngc", tmp_path / "s.json"
    code, _, err = cli(capsys, "optimize", cl, "--nc", nc, "--output", output, "--summary-json", summary)
    assert code == 0, err
    code, out, err = cli(capsys, "verify", nc, cl, "--output", output)
    assert code == 0, out + err
    m = lp.load_machine()
    text = nc.read_text()
    assert check_program(text, cl, output, m) >= lp.read_cl(str(cl)).n - 1
    turn, worst = _dense_check(text, cl, output, m)
    if part != "pair-0.002" and output == "joint":
        # the head turns C by 90 deg about the standing tip (the pole's C is one neighbour's)
        assert turn == pytest.approx(90.0, abs=1e-4)
    assert worst <= m.cut.tip_tol_mm
    # the blocks' G93 times add up to the model's cycle time (each segment keeps its t_s)
    import json
    s = json.loads(summary.read_text())
    lines = text.splitlines()
    on = False
    total = 0.0
    for line in lines:
        on = True if line.startswith(m.nc.laser_on) else False if line.startswith(m.nc.laser_off) else on
        f = F93.match(line)
        if on and f:
            total += 60.0 / float(f.group(1))
    assert total == pytest.approx(s["cycle_time_s"], rel=1e-6, abs=1e-7)
    # the planned (blended) motion: within SPEC 11's tip bound
    assert s["controller"]["max_tip_deviation_mm"] <= m.cut.tip_tol_mm + m.cut.tip_tol_mm


@pytest.mark.parametrize("part", ["pole90", "step-0-90"])
def test_linuxcnc_reads_the_c_turn_as_written(tmp_path, part, capsys):
    """LinuxCNC's interpreter (rs274) reads the joint program without an error, its moves the
    parsed blocks (X Y Z 4 decimals, B C as programmed)."""
    from rs274 import require_rs274, run_rs274
    require_rs274()
    cl = PARTS[part](tmp_path)
    nc = tmp_path / "o.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--nc", nc)
    assert code == 0, err
    moves = run_rs274(nc)
    m = lp.load_machine()
    blocks = _parse(nc.read_text(), m, "joint")
    feeds = [v for k, v in moves if k == "STRAIGHT_FEED"]
    assert len(feeds) == len(blocks)
    for (q, _, line), v in zip(blocks, feeds):
        words = (q[0], q[1], q[2], math.degrees(q[3]) * m.b_direction, math.degrees(q[4]) * m.c_direction)
        assert np.allclose(v, words, atol=1e-4), (line, v)


def test_the_singular_stretch_is_split_beyond_16_levels():
    """The linearisation of the 3-point part: the segment that turns C at the pole is split into
    blocks whose C steps keep L1's sagitta within the tolerance (16 levels gave 15.8 deg blocks),
    and its status is OK (it was UNSPLIT)."""
    from laserpose.core.linearise import OK
    m = lp.load_machine()
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        cl = lp.read_cl(str(_pole90(Path(d))), m)
        opt = lp.optimize(cl, m)
        lin = opt.linearisation
    assert (lin.status == OK).all()
    k = int(np.argmax(lin.nblk))
    rows = lin.blocks_of(k)
    b = np.concatenate(([np.radians(opt.result.B[lin.seg[k] - 1])], rows[:, 4]))
    c = np.concatenate(([np.radians(opt.result.C[lin.seg[k] - 1])], rows[:, 5]))
    dc = np.abs(np.diff(c))[(b[1:] == 0.0) | (b[:-1] == 0.0)]
    assert math.degrees(dc.sum()) == pytest.approx(90.0, abs=1e-3)
    assert (m.l1_mm * (1 - np.cos(dc / 2)) <= m.cut.tip_tol_mm).all()
