"""laserpose's programs on LinuxCNC 2.9's own task and motion controller (issue 10, item 6).

Written by the CLI, run headless in real time by the interpreter, trajectory
planner and motion controller of ``linuxcnc-uspace`` (tests/lcnc_motion.py),
the joints sampled at the servo period and replayed through the machine's
forward kinematics (SPEC 2).  Few, short programs (slices of the demo loop),
one LinuxCNC session per kinematics: each program runs in real time.
"""

from __future__ import annotations

from pathlib import Path

import lcnc_motion as lm
import numpy as np
import pytest

import laserpose.machine
from laserpose.cli import main
from laserpose.core.demo import demo_loop

PRESETS = Path(laserpose.machine.__file__).with_name("presets")

#: The slice of the demo loop the programs cut: 16 points, about 1.1 s of cutting.
SLICE = slice(0, 16)

#: Rounding of the samples (halsampler prints 6 decimals: 1e-6 deg at 800 mm
#: is 1.4e-5 mm) and of the replay: the slack on top of a tolerance, mm.
SLACK_MM = 1e-4


def _write_cl(path: Path, pts: np.ndarray) -> Path:
    rows = ["x,y,z,i,j,k"] + [",".join(repr(float(v)) for v in p) for p in pts]
    path.write_text("\n".join(rows) + "\n")
    return path


def _optimize(cl: Path, nc: Path, *args: str) -> str:
    code = main(["optimize", str(cl), "--nc", str(nc), *args])
    assert code == 0, f"laserpose optimize exited {code}"
    return nc.read_text()


class Case:
    """A program, its CL points, the MDI run before it and its LinuxCNC run."""

    def __init__(self, name: str, text: str, cl: np.ndarray, machine: lm.SimMachine,
                 mdi: list[str]):
        self.name, self.text, self.cl, self.machine, self.mdi = name, text, cl, machine, mdi
        self.targets = lm.motion_targets(text)
        self.run: lm.ProgramRun | None = None

    def cut_targets(self) -> list[dict[str, float]]:
        """The poses of the laser-on blocks, from the pose before the first one."""
        laser = lm.laser_lines(self.text)
        first = next(i for i, (n, _) in enumerate(self.targets) if laser[n])
        return [self.targets[first - 1][1]] + [t for n, t in self.targets[first:] if laser[n]]


def _session(cases: list[Case], workdir: Path) -> None:
    m = cases[0].machine
    runs = lm.run_programs([workdir / f"{c.name}.ngc" for c in cases], m, workdir / "run",
                           home=lm.home_at(m, cases[0].targets[0][1]), mdi=[c.mdi for c in cases])
    for c, r in zip(cases, runs):
        c.run = r


@pytest.fixture(scope="module")
def trivkins_cases(tmp_path_factory):
    """Joint programs on trivkins XYZBC with the ESAMO-2545 machine's limits."""
    lm.require_linuxcnc()
    d = tmp_path_factory.mktemp("lcnc-trivkins")
    machine_file = PRESETS / "esamo-2545.toml"
    m = lm.SimMachine.from_machine_file(machine_file, "trivkins")
    pts = demo_loop()[SLICE]
    cl = _write_cl(d / "slice.csv", pts)
    text = _optimize(cl, d / "global.ngc", "--machine", str(machine_file))
    # today's joint program sets no path tolerance: the controller does (MDI)
    cases = [Case("global", text, pts, m, ["G64 P0.01"])]
    _session(cases, d)
    return {c.name: c for c in cases}


def _assert_ran_to_end(c: Case) -> None:
    r = c.run
    assert r.errors == [], f"{c.name}: LinuxCNC error channel: {r.errors}"
    assert r.finished, f"{c.name}: the program did not run to its end"
    assert r.sample_gaps == 0 and r.overruns == 0, (r.sample_gaps, r.overruns)
    # every motion block ran, in order (one shorter than 3 servo cycles may pass between
    # two samples), and the machine stopped at the last pose
    ran = r.line[np.r_[True, np.diff(r.line) != 0]]
    times = lm.block_times(c.text)
    seen = [n for n in ran if n in times]
    assert seen == sorted(set(seen)), f"{c.name}: motion lines out of order: {seen}"
    missed = [n for n in times if n not in seen and (times[n] is None or times[n] >= 3 * r.period_s)]
    assert not missed, f"{c.name}: blocks at lines {missed} never ran"
    end = lm.home_at(c.machine, c.targets[-1][1])
    np.testing.assert_allclose(r.joints[-1], [end[a] for a in "XYZBC"], atol=1e-6)


def _assert_tip_on_path(c: Case, tip_tol: float) -> dict[str, float]:
    """Laser on, the tip keeps within tip_tol + P of the CL chords and passes every CL point."""
    r = c.run
    p = lm.blend_tolerance(c.text, c.mdi)
    assert p is not None and p > 0, f"{c.name}: no path tolerance G64 P set"
    bound = tip_tol + p + SLACK_MM
    tip, _ = lm.tip_and_axis(r.joints[r.laser], c.machine)
    assert len(tip) > 0.5 / r.period_s, f"{c.name}: only {len(tip)} laser-on samples"
    dev = lm.polyline_distance(tip, c.cl[:, :3])
    worst = int(np.argmax(dev))
    assert dev[worst] <= bound, (
        f"{c.name}: tip {dev[worst]:.4f} mm from the CL path at laser-on sample {worst} "
        f"(line {r.line[r.laser][worst]}), allowed {tip_tol} + P {p}")
    # every CL point is reached, in order
    # (distance to the sampled path, not to the nearest sample: at full feed the tip moves 0.3 mm
    # a servo period, and linearised programs pass their CL points without stopping)
    near = lm.polyline_distance(c.cl[:, :3], tip)
    at = np.array([np.argmin(np.linalg.norm(tip - q, axis=1)) for q in c.cl[:, :3]])
    assert near.max() <= bound, f"{c.name}: CL point {np.argmax(near)} missed by {near.max():.4f} mm"
    assert np.all(np.diff(at) >= 0), f"{c.name}: CL points reached out of order: {at}"
    return {"max_dev": float(dev.max()), "median_dev": float(np.median(dev)), "bound": bound}


def test_joint_program_runs_to_its_end_on_trivkins(trivkins_cases):
    _assert_ran_to_end(trivkins_cases["global"])


def test_joint_program_tip_within_its_block_deviation_plus_blend_tolerance(trivkins_cases):
    """The joint program: the tip tolerance is the program's own largest block deviation, from a
    dense replay of its blocks interpolated in the joints (SPEC 9)."""
    c = trivkins_cases["global"]
    replay = lm.joint_replay(c.machine, c.cut_targets())
    own = float(lm.polyline_distance(replay, c.cl[:, :3]).max())
    # the demo's joint program is linearised to [cut] tip_tol_mm = 0.01 (issue 10 item 3; before,
    # its blocks left the chord by 0.17 mm)
    assert own <= 0.01 * 1.05
    _assert_tip_on_path(c, own)


# --- the harness's own reading of programs and kinematics (no LinuxCNC needed) ---

def test_harness_trivkins_kinematics_is_laserpose_forward(rng):
    from laserpose.core.kinematics import forward

    m = lm.SimMachine.from_machine_file(PRESETS / "esamo-2545.toml", "trivkins")
    q = np.column_stack([rng.uniform(0, 4500, 50), rng.uniform(0, 2500, 50), rng.uniform(0, 1000, 50),
                         rng.uniform(-135, 135, 50), rng.uniform(-360, 360, 50)])
    tip, axis = lm.tip_and_axis(q, m)
    want_tip, want_axis = forward(*q[:, :3].T, *np.radians(q[:, 3:]).T, 300.0, 800.0)
    np.testing.assert_allclose(tip, want_tip, atol=1e-9)
    np.testing.assert_allclose(axis, want_axis, atol=1e-12)


def test_harness_5axiskins_joints_replay_to_the_tip(rng):
    """LinuxCNC's 5axiskins inverse (home_at) and SPEC 2 with b_direction = -1, l1 = 0 and
    pivot = joint + (0, 0, L) (tip_and_axis) agree: the SPEC 9 conventions for 5axiskins."""
    m = lm.SimMachine(kins="5axiskins", axes={}, joints_xyz={}, l1=0.0, l2=250.0, b_direction=-1)
    for _ in range(20):
        pose = dict(zip("XYZBC", [*rng.uniform(-400, 400, 3), rng.uniform(-120, 120), rng.uniform(-360, 360)]))
        j = lm.home_at(m, pose)
        tip, axis = lm.tip_and_axis(np.array([[j[a] for a in "XYZBC"]]), m)
        np.testing.assert_allclose(tip[0], [pose["X"], pose["Y"], pose["Z"]], atol=1e-9)
        b, c = np.radians(pose["B"]), np.radians(pose["C"])
        # 5axiskins' tool axis, tip towards the head: (-sinB cosC, -sinB sinC, cosB)
        np.testing.assert_allclose(axis[0], [-np.sin(b) * np.cos(c), -np.sin(b) * np.sin(c), np.cos(b)],
                                   atol=1e-12)


def test_harness_reads_laser_state_and_path_tolerance():
    text = "\n".join(["G21 G90 G64 P0.02 (line 1)", "G0 X1 Y2 Z3 B4 C5", "M3", "G93",
                      "G1 X2 F100", "M5 (laser off)", "G1 X3 F100", "M3 S1", "G1 X4 F9", "M2"])
    laser = lm.laser_lines(text)
    assert laser[1:11].tolist() == [False, False, True, True, True, False, False, True, True, True]
    assert not laser[-1]                     # off after M2
    assert lm.blend_tolerance(text) == 0.02
    assert lm.blend_tolerance(text, ["G64 P0.5"]) == 0.02   # the program's own wins
    assert lm.blend_tolerance("G64\nG1 X1", ["G64 P0.5"]) is None
    assert lm.blend_tolerance("G1 X1", ["G64 P0.5"]) == 0.5
    assert lm.blend_tolerance("G61\nG1 X1") == 0.0
    assert [n for n, _ in lm.motion_targets(text)] == [2, 5, 7, 9]
    assert lm.block_times(text) == {2: None, 5: 0.6, 7: 0.6, 9: 60 / 9}
    assert lm.motion_targets(text)[-1][1] == {"X": 4.0, "Y": 2.0, "Z": 3.0, "B": 4.0, "C": 5.0}
