"""NC programs through LinuxCNC's own interpreter (rs274 -g): no error, moves equal the poses."""

from __future__ import annotations

import numpy as np
import pytest
from rs274 import require_rs274, run_rs274, run_rs274_events

from laserpose.core.demo import demo_cl
from laserpose.core.model import CLData
from laserpose.core.program import optimize
from laserpose.machine import CutSettings, load_machine
from laserpose.nc.post import DIALECTS, NCOptions, write_program

MACHINE = load_machine().with_changes(cut=CutSettings(allow_swings=True))   # the paper's model


def expected_moves(res):
    """Pose of point 0 (G0), then the pose of every later point that is not a repeat."""
    pose = np.column_stack([res.X, res.Y, res.Z, res.B, res.C])
    keep = ~res.repeat
    return pose[keep]


def two_contours(retract=0.0):
    from laserpose.core.demo import demo_loop
    a = demo_loop(24)
    b = a.copy()
    b[:, 0] += 700.0
    via = np.array([[2400.0, 1300.0, 120.0, 0.0, 0.0, 1.0]])
    pts = np.vstack([a, via, b])
    contour = np.r_[np.zeros(len(a)), -1, np.ones(len(b))].astype(np.int64)
    cl = CLData.from_arrays(pts[:, :3], pts[:, 3:], contour=contour, labels=["hole 1", "hole (2)"])
    return cl


@pytest.mark.parametrize("method", ["global", "local"])
@pytest.mark.parametrize("dialect", ["linuxcnc", "iso"])
def test_demo_program_runs_in_rs274(tmp_path, method, dialect):
    require_rs274()
    res = optimize(demo_cl(), MACHINE, method)
    path = tmp_path / "p.ngc"
    path.write_bytes(write_program(res, DIALECTS[dialect], NCOptions()))
    moves = run_rs274(path)
    exp = expected_moves(res)
    assert len(moves) == len(exp)
    assert moves[0][0] == "STRAIGHT_TRAVERSE"
    assert all(name == "STRAIGHT_FEED" for name, _ in moves[1:])
    got = np.array([v for _, v in moves])
    assert np.max(np.abs(got - exp)) <= 1e-4 + 1e-9


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso"])
@pytest.mark.parametrize("rapid", ["g1", "g0"])
def test_program_of_contours_runs_in_rs274(tmp_path, dialect, rapid):
    require_rs274()
    res = optimize(two_contours(), MACHINE, "global")
    path = tmp_path / "p.ngc"
    path.write_bytes(write_program(res, DIALECTS[dialect], NCOptions(rapid=rapid, block_numbers=True,
                                                                      pierce_dwell_s=0.25)))
    events = run_rs274_events(path)
    moves = [e for e in events if e[0] in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED")]
    exp = expected_moves(res)
    got = np.array([v for _, v in moves])
    assert got.shape == exp.shape
    assert np.max(np.abs(got - exp)) <= 1e-4 + 1e-9
    # Rapid moves: into the via point and into the second contour, as G0 only with --rapid g0.
    first_b = int(np.flatnonzero(res.cl.contour == 1)[0])
    via = int(np.flatnonzero(res.cl.contour == -1)[0])
    names = [m[0] for m in moves]
    k_via = int(np.sum(~res.repeat[:via]))
    k_b = int(np.sum(~res.repeat[:first_b]))
    want = "STRAIGHT_TRAVERSE" if rapid == "g0" else "STRAIGHT_FEED"
    assert names[k_via] == want and names[k_b] == want
    # The laser is off for both rapid moves and on for every cutting move; one pierce dwell a contour.
    laser = False
    state = []
    for name, _ in events:
        if name.startswith("START_SPINDLE"):
            laser = True
        elif name == "STOP_SPINDLE_TURNING":
            laser = False
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            state.append(laser)
    rapid_idx = {k_via, k_b}
    assert [state[k] for k in sorted(rapid_idx)] == [False, False]
    assert all(state[k] for k in range(1, len(state)) if k not in rapid_idx)
    assert [e[0] for e in events].count("DWELL") == 2


def test_one_list_of_dialect_names():
    """The machine file's dialects are the post-processors, the reader's (plus auto) and the CLI's."""
    from laserpose.cli.commands import _parser
    from laserpose.machine import DIALECTS as NAMES
    from laserpose.nc.parser import DIALECTS as READ
    assert tuple(DIALECTS) == NAMES and READ == ("auto", *NAMES)
    sub = {a.dest: a for a in _parser()._subparsers._group_actions[0].choices["verify"]._actions}
    assert tuple(sub["dialect"].choices) == READ
    sub = {a.dest: a for a in _parser()._subparsers._group_actions[0].choices["optimize"]._actions}
    assert tuple(sub["dialect"].choices) == NAMES
