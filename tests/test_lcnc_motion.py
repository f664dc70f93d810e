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
    # every motion block ran, in order, and the machine stopped at the last pose
    ran = r.line[np.r_[True, np.diff(r.line) != 0]]
    blocks = [n for n, _ in c.targets]
    seen = [n for n in ran if n in set(blocks)]
    assert seen == blocks, f"{c.name}: motion lines {seen} != program blocks {blocks}"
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
    near = np.array([np.min(np.linalg.norm(tip - q, axis=1)) for q in c.cl[:, :3]])
    at = np.array([np.argmin(np.linalg.norm(tip - q, axis=1)) for q in c.cl[:, :3]])
    assert near.max() <= bound, f"{c.name}: CL point {np.argmax(near)} missed by {near.max():.4f} mm"
    assert np.all(np.diff(at) >= 0), f"{c.name}: CL points reached out of order: {at}"
    return {"max_dev": float(dev.max()), "median_dev": float(np.median(dev)), "bound": bound}


def test_joint_program_runs_to_its_end_on_trivkins(trivkins_cases):
    _assert_ran_to_end(trivkins_cases["global"])


def test_joint_program_tip_within_its_block_deviation_plus_blend_tolerance(trivkins_cases):
    """Today's joint program: the tip tolerance is the program's own largest block
    deviation, from a dense replay of its blocks interpolated in the joints (SPEC 9)."""
    c = trivkins_cases["global"]
    replay = lm.joint_replay(c.machine, c.cut_targets())
    own = float(lm.polyline_distance(replay, c.cl[:, :3]).max())
    assert 0.05 < own < 0.5      # the demo's joint blocks leave the chord (issue 10)
    _assert_tip_on_path(c, own)
