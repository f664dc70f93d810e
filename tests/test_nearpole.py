"""Tool axes just above the singular cone (SPEC 2, 9; issue 23 item 5, the CI failure of f59604a).

CAM noise in a vertical tool axis tilts it 0.001-0.004 deg at random azimuths, just above
``singular_tol_deg``; the arc between two such axes passes through the cone. Its track carries C
linearly across the singular stretch, and that must be continuous in u at the stretch's borders,
or the bisection of SPEC 9 never splits the jump (a block of 2.67 deg of C, its tip 0.07 mm off
the chord in joint output). And verify checks a split segment's pair from the pose at its start
point, not from the last inner block's pose (which is no pose of a(0)).

The programs are checked here independently: their blocks parsed with a regular expression, the
tip and axis by SPEC 2's forward kinematics at v = k/64 (5 % slack, plus the words' rounding).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from clirun import run_main as cli
from test_robustness import _noisy_line_csv

import laserpose as lp

G1 = re.compile(r"^G1 X(\S+) Y(\S+) Z(\S+) B(\S+) C(\S+)")


def _slerp(a0, a1, u):
    th = math.atan2(np.linalg.norm(np.cross(a0, a1)), float(np.dot(a0, a1)))
    if th < 1e-9:
        v = a0 + u * (a1 - a0)
        return v / np.linalg.norm(v)
    return (math.sin((1 - u) * th) * a0 + math.sin(u * th) * a1) / math.sin(th)


def _angle(a, b):
    return math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b)))


def _fk(x, y, z, b, c, m, output):
    """Tip and axis of a pose (model angles, rad; SPEC 2 eq 5, 6); tcp words are the tip."""
    axis = np.array([math.sin(b) * math.cos(c), math.sin(b) * math.sin(c), math.cos(b)])
    if output == "tcp":
        return np.array([x, y, z]), axis
    return np.array([x - m.l2_mm * axis[0] - m.l1_mm * math.sin(c), y - m.l2_mm * axis[1] + m.l1_mm * math.cos(c),
                     z - m.l2_mm * axis[2]]), axis


def _chord(p, p0, p1):
    """Distance of p from the segment p0 p1, and the parameter of its projection."""
    d = p1 - p0
    t = min(1.0, max(0.0, float(np.dot(p - p0, d) / np.dot(d, d))))
    return float(np.linalg.norm(p - p0 - t * d)), t


def _parse(text, m, output):
    """The G1 blocks of a program: (pose in model rad, laser on) each."""
    laser, blocks = False, []
    for line in text.splitlines():
        if line.startswith(m.nc.laser_on):
            laser = True
        elif line.startswith(m.nc.laser_off):
            laser = False
        g = G1.match(line)
        if g:
            x, y, z, b, c = (float(v) for v in g.groups())
            blocks.append(((x, y, z, math.radians(m.b_direction * b), math.radians(m.c_direction * c)), laser, line))
    return blocks


def _at_points(blocks, xyz, axes, m, output):
    """The laser-on blocks that reach the CL points: of each run of consecutive laser-on blocks
    within 1e-3 mm and 1e-3 deg of the next point, the nearest (near the pole a block that turns C
    by a degree stays within both of the point it ends beside)."""
    def dist(i, s):
        tip, ax = _fk(*blocks[i][0], m, output)
        return max(np.linalg.norm(tip - xyz[s]) / 1e-3, _angle(ax, axes[s]) / math.radians(1e-3))

    at, s, i = set(), 1, 0
    while i < len(blocks) and s < len(xyz):
        if blocks[i][1] and dist(i, s) <= 1.0:
            j = i
            while j + 1 < len(blocks) and blocks[j + 1][1] and dist(j + 1, s) <= 1.0:
                j += 1
            i = min(range(i, j + 1), key=lambda k: dist(k, s))
            at.add(i)
            s += 1
        i += 1
    return at


def check_program(text, cl_path, output, m):
    """Every laser-on block of the program within the tolerances of its CL segment at v = k/64,
    every CL point reached in order, each block after the one before it along the chord (up to the
    words' rounding, twice); returns the number of laser-on blocks."""
    cl = lp.read_cl(str(cl_path))
    xyz, axes = np.asarray(cl.xyz, float), np.asarray(cl.axis, float)
    tip_tol, ax_tol = m.cut.tip_tol_mm, math.radians(m.cut.axis_tol_deg)
    slack_mm = 0.05 * tip_tol + 2e-4          # words: 1e-4 mm, 1e-5 deg (x L2 = 1.4e-4 mm)
    slack_rad = 0.05 * ax_tol + math.radians(2e-5)
    rounding_mm = 2e-4 if output == "tcp" else 2e-4 + (abs(m.l1_mm) + 2 * abs(m.l2_mm)) * math.radians(1e-5)
    blocks = _parse(text, m, output)
    at = _at_points(blocks, xyz, axes, m, output)
    prev, s, n = None, 1, 0
    for i, (q, laser, line) in enumerate(blocks):
        if laser and prev is not None:
            n += 1
            assert s < len(xyz), line
            p0, p1, a0, a1 = xyz[s - 1], xyz[s], axes[s - 1], axes[s]
            ua = _chord(_fk(*prev, m, output)[0], p0, p1)[1]
            ub = _chord(_fk(*q, m, output)[0], p0, p1)[1]
            assert ub >= ua - max(1e-6, rounding_mm / np.linalg.norm(p1 - p0)), (line, ua, ub)
            for k in range(65):
                v = k / 64
                tip, ax = _fk(*(pa + v * (pb - pa) for pa, pb in zip(prev, q)), m, output)
                dt = _chord(tip, p0, p1)[0]
                da = _angle(ax, _slerp(a0, a1, ua + v * (ub - ua)))
                assert dt <= tip_tol + slack_mm, (line, k, dt)
                assert da <= ax_tol + slack_rad, (line, k, math.degrees(da))
            if i in at:
                s += 1
        prev = q
    assert s == len(xyz), "not every CL point reached"
    return n


def _tilted(tmp_path, tilt_deg, azimuths_deg):
    """Points 10 mm apart on a line, each tilted ``tilt_deg`` from vertical at its azimuth."""
    t = math.radians(tilt_deg)
    rows = "".join(f"{2000.0 + 10 * q!r},1200.0,100.0,{math.sin(t) * math.cos(math.radians(a))!r},"
                   f"{math.sin(t) * math.sin(math.radians(a))!r},{math.cos(t)!r}\n" for q, a in enumerate(azimuths_deg))
    p = tmp_path / "tilted.csv"
    p.write_text("x,y,z,i,j,k\n" + rows)
    return p


PARTS = {
    "noisy-line": _noisy_line_csv,
    # issue 23 item 5: two points tilted 0.002 deg from vertical, at azimuths 0 and 90 deg
    "two-points": lambda d: _tilted(d, 0.002, (0.0, 90.0)),
    # 0.0010004 deg is written B0.00100, at singular_tol_deg: a regular end all the same
    "at-the-tolerance": lambda d: _tilted(d, 0.0010004, (0.0, 90.0, 180.0)),
}


@pytest.mark.parametrize("output", ["joint", "tcp"])
@pytest.mark.parametrize("part", sorted(PARTS))
def test_noise_just_above_the_singular_cone_gives_a_program_that_verifies(capsys, tmp_path, output, part):
    """The noisy line (199 mm, tilts 0.001-0.004 deg) and the two points of issue 23 item 5 exited 3
    ("the written program fails verification") in joint output: a C jump at the border of a singular
    stretch, and verify tracking a split segment from its last inner block's pose. Tilts just above
    singular_tol_deg, whose B words round to it, exited 3 in both outputs: verify took the rounded
    end for a singular pose (B = 0)."""
    cl = PARTS[part](tmp_path)
    nc = tmp_path / "o.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--nc", nc, "--output", output)
    assert code == 0, err
    code, _, err = cli(capsys, "verify", nc, cl, "--output", output)
    assert code == 0, err
    m = lp.load_machine()
    n = check_program(nc.read_text(), cl, output, m)
    assert n >= len(lp.read_cl(str(cl)).xyz) - 1


def _border(a0, a1, tol, lo, hi):
    """The first knot position in (lo, hi] whose axis is on the other side of the cone's edge than
    lo's (bisection on the polar angle of a(u))."""
    from laserpose.core.tracking import U_ONE

    def sing(u):
        a = _slerp(a0, a1, u / U_ONE)
        return math.atan2(math.hypot(a[0], a[1]), a[2]) <= tol
    s0 = sing(lo)
    assert sing(hi) != s0
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if sing(mid) == s0:
            lo = mid
        else:
            hi = mid
    return hi


def test_the_tracked_pose_is_continuous_at_the_borders_of_a_singular_stretch(tmp_path):
    """C carried across a singular stretch starts and ends at the regular poses at its borders: at
    every border of every segment of the noisy line, the tracked C one knot unit on either side
    (the tracking refined to include them, SPEC 9) differs by less than 1e-6 rad. Before, it jumped
    by up to 2.7 deg where a 1/64 step had crossed the border."""
    from laserpose.core.linearise import pose_at
    from laserpose.core.tracking import U_ONE, arc_angle, track
    cl = lp.read_cl(str(_noisy_line_csv(tmp_path)))
    m = lp.load_machine()
    res = lp.optimize(cl, m).result
    tol = math.radians(m.singular_tol_deg)
    axes = np.asarray(cl.axis, float)
    ku, kb, kc = np.empty(1 << 14, np.int64), np.empty(1 << 14), np.empty(1 << 14)
    borders = 0
    for s in range(1, cl.n):
        a0, a1 = axes[s - 1], axes[s]
        n, *_ = track(a0, a1, math.radians(res.B[s - 1]), math.radians(res.C[s - 1]), tol, math.radians(res.C[s]),
                      ku, kb, kc)
        assert n <= ku.shape[0]
        theta = arc_angle(a0, a1)
        grid = np.arange(0, U_ONE + 1, 1 << 12)
        pol = [math.atan2(math.hypot(*_slerp(a0, a1, u / U_ONE)[:2]), _slerp(a0, a1, u / U_ONE)[2]) <= tol
               for u in grid]
        for k in range(len(grid) - 1):
            if pol[k] != pol[k + 1]:
                u = _border(a0, a1, tol, int(grid[k]), int(grid[k + 1]))
                b_in, c_in = pose_at(a0, a1, theta, tol, ku, kb, kc, n, u - 1)
                b_out, c_out = pose_at(a0, a1, theta, tol, ku, kb, kc, n, u)
                assert abs(c_out - c_in) < 1e-6, (s, u, math.degrees(c_out - c_in))
                assert abs(b_out - b_in) <= 1.01 * tol, (s, u)
                borders += 1
    assert borders >= 50


@pytest.mark.parametrize("seed,output", [(0, "joint"), (4, "joint"), (4, "tcp")])
def test_a_noisy_vertical_axis_whose_blocks_turn_c_beside_a_point_verifies(capsys, tmp_path, seed, output):
    """A flat line with CAM noise of 0.01-0.3 deg in its vertical axis (40 points, 1 mm apart, no
    cone): a segment whose slerp passes by the pole turns C by 0.5-0.8 deg a block while the tip
    moves by less than the words' rounding, and ends with blocks within 0.001 mm and 0.001 deg of
    its point. Joint programs exited 3: verify took such an inner block for the point (and the
    point's own block for the next segment's), and the rounding for a block out of order."""
    from test_cli import write_path_csv
    from test_cone import noisy_flat
    cl = noisy_flat(40, np.random.default_rng(seed), length_mm=40.0)
    path = tmp_path / "flat.csv"
    write_path_csv(path, cl.xyz, cl.axis)
    nc = tmp_path / "o.ngc"
    code, _, err = cli(capsys, "optimize", path, "--nc", nc, "--output", output)
    assert code == 0, err
    code, _, err = cli(capsys, "verify", nc, path, "--output", output)
    assert code == 0, err
    n = check_program(nc.read_text(), path, output, lp.load_machine())
    assert n >= (2 * 39 if output == "joint" else 39)     # joint: C turns take more blocks than segments
