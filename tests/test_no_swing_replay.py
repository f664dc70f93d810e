"""No laser-on block of a written program is inadmissible (SPEC 9).

The replay shares no code with the solver, the admissibility kernel or ``verify``: a small G-code
reader written here (laser codes, modal X Y Z B C words, the retract/approach comments of SPEC 8's
blocks), the plain-Python tracking reference (tests/ref_tracking.py) and the reference
kinematics (tests/reference.py) for the limits at every tracked knot.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import reference as ref
from ref_tracking import track_ref
from test_reconfigure import helix

from laserpose.core.demo import demo_cl
from laserpose.core.model import CLData
from laserpose.core.program import optimize
from laserpose.nc.post import DIALECTS, NCOptions, write_program
from laserpose.nc.verify import verify_program
from laserpose.nc.parser import parse_nc

WORD = re.compile(r"([XYZBCF])(-?\d+(?:\.\d*)?)")


def laser_on_blocks(text: str, laser_on="M3", laser_off="M5", cl=None, machine=None, output="joint"):
    """[(pose at the CL point before, end pose, CL point)] of the laser-on motion blocks that end at
    a CL point. Without ``cl`` every block but the retract/approach ones ends at the next CL point
    (programs that are not linearised); with it (linearised programs) a block ends at the next CL
    point where its tip (reference forward kinematics; the X Y Z words in tcp mode) is within
    1e-3 mm of it and its tool axis within 1e-3 deg, and the blocks between are the segment's inner
    blocks."""
    pose = [math.nan] * 5
    start = list(pose)
    laser = False
    point = -1
    out = []
    for raw in text.splitlines():
        comment = " ".join(re.findall(r"\(([^)]*)\)", raw)).lower()
        code = re.sub(r"\([^)]*\)", "", raw).upper().split()
        if laser_on in code:
            laser = True
        if laser_off in code:
            laser = False
        if not any(w in ("G0", "G1") for w in code) and not WORD.search(" ".join(code)):
            continue
        before = list(pose)
        for w in code:
            mt = WORD.fullmatch(w)
            if mt and mt.group(1) != "F":
                pose["XYZBC".index(mt.group(1))] = float(mt.group(2))
        if "retract" in comment or "approach" in comment:
            start = list(pose)          # laserpose's retract/approach blocks reach no CL point
            continue
        if cl is not None and point >= 0:
            if point + 1 >= cl.n:
                continue
            X, Y, Z, B, C = pose
            if output == "tcp":
                tip, ax = (X, Y, Z), ref.forward_tip_axis(0, 0, 0, math.radians(B), math.radians(C), 0, 0)[1]
            else:
                tip, ax = ref.forward_tip_axis(X, Y, Z, math.radians(B), math.radians(C), machine.l1_mm, machine.l2_mm)
            q = cl.xyz[point + 1]
            d = math.dist(tip, q)
            ang = math.degrees(math.acos(min(1.0, sum(a * b for a, b in zip(ax, cl.axis[point + 1])))))
            if not (d <= 1e-3 and ang <= 1e-3):
                continue                # an inner block of the segment
        point += 1
        if laser and point > 0:
            out.append((start, list(pose), point))
        start = list(pose)
    if cl is not None:
        assert point == cl.n - 1, (point, cl.n)     # every CL point reached, in order
    return out


def inadmissible(text: str, cl: CLData, machine, linearised: bool = False, output: str = "joint"):
    """CL points reached by a laser-on block whose pose pair SPEC 9 does not admit."""
    tol = math.radians(machine.singular_tol_deg)
    lim = ref._limits(machine)
    bad = []
    blocks = laser_on_blocks(text, cl=cl if linearised else None, machine=machine, output=output)
    for (X0, Y0, Z0, B0, C0), (X1, Y1, Z1, B1, C1), p in blocks:
        a0, a1 = tuple(cl.axis[p - 1]), tuple(cl.axis[p])
        b0 = 0.0 if abs(math.radians(B0)) <= tol else math.radians(B0)
        knots, c_reg, jump = track_ref(a0, a1, b0, math.radians(C0), tol)
        ok = not jump
        for u, B, C in knots:
            tip = [cl.xyz[p - 1][q] + u * (cl.xyz[p][q] - cl.xyz[p - 1][q]) for q in range(3)]
            X, Y, Z = ref.pivot(*tip, B, C, machine.l1_mm, machine.l2_mm)
            ok &= (ref._inside(B, *lim["b"], 1e-9) and ref._inside(C, *lim["c"], 1e-9)
                   and ref._travel_ok(X, Y, Z, lim))
        if ref.polar(a1) <= tol:
            ok &= abs(B1) <= 1e-5 and abs(math.radians(C1) - c_reg) <= math.pi / 2
        else:
            # the written words have 5 decimals
            ok &= abs(math.degrees(knots[-1][1]) - B1) <= 1e-4 and abs(math.degrees(knots[-1][2]) - C1) <= 1e-4
        if not ok:
            bad.append(p)
    return bad


def program(res):
    return write_program(res, DIALECTS["linuxcnc"], NCOptions()).decode()


def cases(esamo_strict):
    m = esamo_strict
    rng = np.random.default_rng(5)
    out = [("demo", demo_cl(), m), ("helix 800", helix(800.0), m), ("helix 1500", helix(1500.0), m),
           ("helix 800, retract", helix(800.0), m.with_changes(nc=type(m.nc)(retract_mm=5.0)))]
    short = m.with_changes(c_deg=(-200.0, 200.0))
    xyz, axis, contour = [], [], []
    for k in range(3):
        az0 = rng.uniform(-180, 180)
        for q in range(12):
            xyz.append((1600.0 + 300 * k + 15 * q, 1200.0 + 40 * math.sin(q), 20.0))
            axis.append(ref.axis_of(25.0, az0 + 35.0 * q * (1 if k % 2 else -1)))
            contour.append(k)
    out.append(("three contours, short C", CLData.from_arrays(xyz, axis, contour), short))
    return out


@pytest.mark.parametrize("method", ["global", "local"])
def test_no_laser_on_block_is_inadmissible(esamo_strict, method):
    seen_rc = 0
    for name, cl, m in cases(esamo_strict):
        res = optimize(cl, m, method)
        text = program(res)
        assert len(laser_on_blocks(text)) >= cl.n - len(cl.labels) - 1, name   # the replay reads the blocks
        assert inadmissible(text, cl, m) == [], name
        seen_rc += len(res.reconf)
        # and verify, which checks it with the compiled kernel, agrees
        rep = verify_program(parse_nc(text.encode(), name), cl, m)
        assert rep.ok, (name, rep.problems[:3])
    assert seen_rc >= 4


def test_the_replay_sees_the_swings_of_the_papers_model(esamo):
    """Under allow_swings the same programs swing: the replay (and verify without allow_swings)
    finds the blocks."""
    from laserpose.machine import CutSettings
    for name, cl, m in cases(esamo)[:3]:
        free = m.with_changes(cut=CutSettings(allow_swings=True))
        res = optimize(cl, free, "local" if name == "demo" else "global")
        text = program(res)
        bad = inadmissible(text, cl, free)
        swings = np.flatnonzero(np.abs(res.dc) > 90.0)
        assert len(bad) >= 1 and set(swings) <= set(bad), (name, bad, swings)
        strict = m.with_changes(cut=CutSettings(allow_swings=False))
        rep = verify_program(parse_nc(text.encode(), name), cl, strict)
        assert not rep.ok and any("not admissible" in p for p in rep.problems)
        named = {int(re.match(r"line (\d+)", p).group(1)) for p in rep.problems if "not admissible" in p}
        lines = text.splitlines()
        # each named line is a laser-on block that arrives at a swing point
        assert all(lines[k - 1].startswith("G1") for k in named) and len(named) == len(bad)
        assert verify_program(parse_nc(text.encode(), name), cl, free).ok


@pytest.mark.parametrize("output", ["joint", "tcp"])
@pytest.mark.parametrize("method", ["global", "local"])
def test_written_programs_of_the_cli_have_no_inadmissible_block(tmp_path, esamo_strict, output, method):
    """The real path: ``optimize --nc`` (linearised in joint mode, tool tip words in tcp mode), then
    the replay of the file."""
    from laserpose.cli import main
    cl = helix(800.0)
    csv = tmp_path / "helix.csv"
    csv.write_text("x,y,z,i,j,k\n" + "".join(",".join(repr(float(v)) for v in (*p, *a)) + "\n"
                                             for p, a in zip(cl.xyz, cl.axis)))
    nc = tmp_path / "h.ngc"
    assert main(["optimize", str(csv), "--method", method, "--output", output, "--nc", str(nc)]) == 0
    text = nc.read_text()
    cl2 = CLData.from_arrays(cl.xyz, cl.axis)
    assert inadmissible(text, cl2, esamo_strict, linearised=True, output=output) == []
    n_rc = text.count("reconfigure: approach")
    assert n_rc == (1 if method == "global" else 2)
    blocks = laser_on_blocks(text, cl=cl2, machine=esamo_strict, output=output)
    assert len(blocks) == cl.n - 1         # every cutting segment, laser on (after each re-pose too)
