"""laserpose's programs on LinuxCNC 2.9's own task and motion controller (issue 10, item 6).

Written by the CLI, run headless in real time by the interpreter, trajectory planner and motion
controller of ``linuxcnc-uspace`` (tests/lcnc_motion.py), the joints sampled at the servo period
and replayed through the machine's forward kinematics (SPEC 2 with its b/c directions).
``joint`` programs run on trivkins XYZBC with the ESAMO-2545's limits, ``tcp`` programs on
5axiskins with the ``linuxcnc-5axiskins`` preset. Few, short paths (a slice of the demo loop, a
tilt within one segment, a pass 0.3 deg from the pole), one LinuxCNC session per kinematics:
each program runs in real time.
"""

from __future__ import annotations

import os
from pathlib import Path

import lcnc_motion as lm
import numpy as np
import paths
import pytest

import laserpose.machine
from laserpose.cli import main
from laserpose.core.demo import demo_loop

PRESETS = Path(laserpose.machine.__file__).with_name("presets")

#: The tip tolerance the programs are linearised to (SPEC 9's default), mm.
TIP_TOL = 0.01

#: Rounding of the samples (halsampler prints 6 decimals: 1e-6 deg at 800 mm is 1.4e-5 mm) and
#: of the words (4 decimals): the slack on top of a tolerance, mm.
SLACK_MM = 1e-4


def _paths() -> dict[str, np.ndarray]:
    """CL points (x y z i j k) of the short paths the programs cut."""
    demo = demo_loop()[:16]                                 # about 1.1 s of cutting
    return {"demo": demo,
            "tilt": np.column_stack(paths.tilt_in_one_segment()),
            "pole": np.column_stack(paths.near_pole(0.3)),
            "pass": _pole_pass(), "pass-cone": _pole_pass(), "vertex": _vertex()}


def _vertex() -> np.ndarray:
    """Issue 23 item 5: one vertical CL point between tilts of 11.5 deg at azimuths 0 and 90 deg,
    5 mm apart: C turns 90 deg about the standing tip there (X and Y follow L1's circle in joint
    output)."""
    k = 0.9797958971132712
    return np.array([[2000.0, 1200.0, 100.0, 0.2, 0.0, k], [2005.0, 1200.0, 100.0, 0.0, 0.0, 1.0],
                     [2010.0, 1200.0, 100.0, 0.0, 0.2, k]])


#: SPEC 12: the programs cut with the beam's tolerance cone (``--cone``, deg).
CONES = {"pass-cone": 0.5}


def _pole_pass(n: int = 41) -> np.ndarray:
    """A 40 mm cut whose tool axis stays 0.3 deg from the pole while its azimuth turns half a round:
    C follows it by 180 deg, unless the beam may tilt through the pole (SPEC 12)."""
    t = np.linspace(0.0, 1.0, n)
    b, psi = np.radians(0.3), np.radians(180.0 * t)
    return np.column_stack([2000.0 + 40.0 * t, np.full(n, 1200.0), np.full(n, 100.0), np.sin(b) * np.cos(psi),
                            np.sin(b) * np.sin(psi), np.full(n, np.cos(b))])


def _write_cl(path: Path, pts: np.ndarray) -> Path:
    rows = ["x,y,z,i,j,k"] + [",".join(repr(float(v)) for v in p) for p in pts]
    path.write_text("\n".join(rows) + "\n")
    return path


class Case:
    """A program written by the CLI, its CL points, the controller's set-up and its LinuxCNC run."""

    def __init__(self, name: str, d: Path, cl: np.ndarray, machine_file: Path, kins: str,
                 output: str, offset: np.ndarray):
        self.name, self.cl, self.offset = name, cl, offset
        self.nc = d / f"{name}-{output}.ngc"
        args = ["optimize", str(_write_cl(d / f"{name}.csv", cl)), "--nc", str(self.nc),
                "--machine", str(machine_file), "--output", output, "--tip-tol", str(TIP_TOL),
                "--work-offset=" + ",".join(repr(float(v)) for v in offset)]
        if name in CONES:
            args += ["--cone", str(CONES[name])]
        code = main(args)
        assert code == 0, f"laserpose {' '.join(args)} exited {code}"
        self.text = self.nc.read_text()
        self.machine = lm.SimMachine.from_machine_file(machine_file, kins)
        # the controller: LinuxCNC's start-up blending (the program sets its own G64 P) and
        # the work offset in G54, as the program's header asks
        self.mdi = ["G64", lm.work_offset_mdi(offset)]
        self.targets = lm.motion_targets(self.text)
        self.run: lm.ProgramRun | None = None

    def cut_targets(self) -> list[dict[str, float]]:
        """The poses of the laser-on blocks, from the pose before the first one."""
        laser = lm.laser_lines(self.text)
        first = next(i for i, (n, _) in enumerate(self.targets) if laser[n])
        return [self.targets[first - 1][1]] + [t for n, t in self.targets[first:] if laser[n]]

    def joints_at(self, pose: dict[str, float]) -> dict[str, float]:
        """Joint positions of an NC pose (part-frame words + the work offset)."""
        return lm.home_at(self.machine, pose, self.offset)


def _session(cases: list[Case], workdir: Path) -> dict[str, Case]:
    runs = lm.run_programs([c.nc for c in cases], cases[0].machine, workdir / "run",
                           home=cases[0].joints_at(cases[0].targets[0][1]), mdi=[c.mdi for c in cases])
    for c, r in zip(cases, runs):
        c.run = r
    return {c.name: c for c in cases}


@pytest.fixture(scope="module")
def joint_cases(tmp_path_factory):
    """Joint programs on trivkins XYZBC with the ESAMO-2545's limits."""
    lm.require_linuxcnc()
    d = tmp_path_factory.mktemp("lcnc-joint")
    return _session([Case(n, d, cl, PRESETS / "esamo-2545.toml", "trivkins", "joint", np.zeros(3))
                     for n, cl in _paths().items()], d)


@pytest.fixture(scope="module")
def tcp_cases(tmp_path_factory):
    """Tcp programs on 5axiskins with the linuxcnc-5axiskins preset; each path moved into its
    +-500 mm travel by the work offset (G54)."""
    lm.require_linuxcnc()
    d = tmp_path_factory.mktemp("lcnc-tcp")
    cases = []
    for n, cl in _paths().items():
        offset = -np.round(cl[:, :3].mean(axis=0))        # the part's middle at the machine's zero
        cases.append(Case(n, d, cl, PRESETS / "linuxcnc-5axiskins.toml", "5axiskins", "tcp", offset))
    return _session(cases, d)


def _assert_ran_to_end(c: Case) -> None:
    r = c.run
    assert r.errors == [], f"{c.name}: LinuxCNC error channel: {r.errors}"
    assert r.finished, f"{c.name}: the program did not run to its end"
    assert r.sample_gaps == 0 and r.overruns == 0, (r.sample_gaps, r.overruns)
    # every motion block ran, in order, and the machine stopped at the program's last pose. Not
    # seen in the samples may be: a block shorter than 3 servo cycles, and one that moves no
    # rotary axis and lies on a line with the next (LinuxCNC's "naive CAM detector" joins such
    # blocks within G64's Q tolerance, which defaults to P)
    ran = r.line[np.r_[True, np.diff(r.line) != 0]]
    times = lm.block_times(c.text)
    seen = [n for n in ran if n in times]
    assert seen == sorted(set(seen)), f"{c.name}: motion lines out of order: {seen}"
    poses = dict(c.targets)
    lines = [n for n, _ in c.targets]
    missed = [n for i, n in enumerate(lines) if n not in seen and i > 0
              and (times[n] is None or times[n] >= 3 * r.period_s)
              and not (poses[n]["B"] == poses[lines[i - 1]]["B"] and poses[n]["C"] == poses[lines[i - 1]]["C"]
                       and i + 1 < len(lines))]
    assert not missed, f"{c.name}: blocks at lines {missed} never ran"
    assert seen[-1] == lines[-1], f"{c.name}: the last block (line {lines[-1]}) never ran"
    end = c.joints_at(c.targets[-1][1])
    np.testing.assert_allclose(r.joints[-1], [end[a] for a in "XYZBC"], atol=1e-6)


def _assert_tip_on_path(c: Case, tip_tol: float) -> None:
    """Laser on, the tip keeps within tip_tol + P of the CL chords and passes every CL point."""
    r = c.run
    p = lm.blend_tolerance(c.text, c.mdi)
    assert p is not None and p > 0, f"{c.name}: the program sets no path tolerance G64 P"
    bound = tip_tol + p + SLACK_MM
    tip, _ = lm.tip_and_axis(r.joints[r.laser], c.machine)
    assert len(tip) > 0.3 / r.period_s, f"{c.name}: only {len(tip)} laser-on samples"
    cl = c.cl[:, :3] + c.offset
    dev = lm.polyline_distance(tip, cl)
    worst = int(np.argmax(dev))
    assert dev[worst] <= bound, (
        f"{c.name}: tip {dev[worst]:.4f} mm from the CL path at line {r.line[r.laser][worst]} "
        f"(laser-on sample {worst}), allowed {tip_tol} + P {p}")
    # every CL point is reached, in order (by the tip's path through the samples, 1 ms apart)
    near, at = lm.polyline_nearest(cl, tip)
    assert near.max() <= bound, f"{c.name}: CL point {np.argmax(near)} missed by {near.max():.4f} mm"
    assert np.all(np.diff(at) >= 0), f"{c.name}: CL points reached out of order: {at}"


NAMES = ["demo", "tilt", "pole", "pass", "pass-cone", "vertex"]


@pytest.mark.parametrize("name", NAMES)
def test_joint_program_runs_to_its_end_on_trivkins(joint_cases, name):
    _assert_ran_to_end(joint_cases[name])


@pytest.mark.parametrize("name", NAMES)
def test_joint_program_keeps_the_tip_within_tolerance_plus_blend(joint_cases, name):
    c = joint_cases[name]
    # as written, its blocks interpolated in the joints (SPEC 9) keep within the tolerance (5 %
    # slack, as verify's); on LinuxCNC the blends add at most P
    replay = lm.joint_replay(c.machine, c.cut_targets())
    assert lm.polyline_distance(replay, c.cl[:, :3]).max() <= 1.05 * TIP_TOL
    _assert_tip_on_path(c, TIP_TOL)


@pytest.mark.parametrize("name", NAMES)
def test_tcp_program_runs_to_its_end_on_5axiskins(tcp_cases, name):
    _assert_ran_to_end(tcp_cases[name])


@pytest.mark.parametrize("name", NAMES)
def test_tcp_program_keeps_the_tip_within_tolerance_plus_blend(tcp_cases, name):
    _assert_tip_on_path(tcp_cases[name], TIP_TOL)


def _motion_time(r) -> float:
    """Time of the sampled run in motion (servo cycles on a program line), s."""
    return float(np.sum(r.line > 0) * r.period_s)


@pytest.mark.parametrize("mode", ["joint", "tcp"])
def test_cone_on_the_controller(joint_cases, tcp_cases, mode):
    """SPEC 12 on LinuxCNC 2.9 (issue 25, item 5): the near-pole pass with a cone of 0.5 deg runs
    with C nearly still (the sampled C joint) and in less controller time than without it; both
    keep the tip on the path (the tests above). docs/choices.md records the times."""
    cases = joint_cases if mode == "joint" else tcp_cases
    plain, cone = cases["pass"], cases["pass-cone"]
    c_plain = np.abs(np.diff(plain.run.joints[plain.run.laser, 4])).sum()
    c_cone = np.abs(np.diff(cone.run.joints[cone.run.laser, 4])).sum()
    assert c_plain > 170.0 and c_cone < 0.2 * c_plain, (c_plain, c_cone)
    t_plain, t_cone = _motion_time(plain.run), _motion_time(cone.run)
    on_plain = float(plain.run.laser.sum() * plain.run.period_s)
    on_cone = float(cone.run.laser.sum() * cone.run.period_s)
    print(f"{mode}: motion {t_plain:.3f} -> {t_cone:.3f} s, laser on {on_plain:.3f} -> {on_cone:.3f} s, "
          f"C joint travel {c_plain:.2f} -> {c_cone:.2f} deg")
    assert t_cone < t_plain and on_cone < on_plain


def test_5axiskins_replay_is_linuxcncs_own_kinematics(tcp_cases):
    """The harness's forward kinematics of the sampled joints (SPEC 2, b_direction -1, pivot =
    joint + (0, 0, l2)) is LinuxCNC's own tip, axis.*.pos-cmd: the joint interpolator outputs
    the average (p[k-1] + 4 p[k] + p[k+1]) / 6 of the planner's points, JOINT_LAG cycles late
    (measured; 1.3e-4 mm left where C turns fast, since it averages joints, not tips)."""
    for c in tcp_cases.values():
        r, lag = c.run, lm.JOINT_LAG
        tip, _ = lm.tip_and_axis(r.joints[lag + 1:], c.machine)
        w = r.world
        smooth = (w[:-2] + 4.0 * w[1:-1] + w[2:]) / 6.0        # centred on cycle k + 1
        n = min(len(tip), len(smooth))
        assert np.abs(tip[:n] - smooth[:n]).max() < 1e-3, c.name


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


SAMPLE_5AXIS = Path("/usr/share/doc/linuxcnc/examples/sample-configs/sim/axis/vismach/5axis/bridgemill/5axis.ini")


def _ini_values(path: Path) -> dict[tuple[str, str], str]:
    """[SECTION] KEY = value of a LinuxCNC INI file (the first of repeated keys)."""
    out, section = {}, ""
    for raw in path.read_text().splitlines():
        ln = raw.split("#", 1)[0].strip()
        if ln.startswith("[") and ln.endswith("]"):
            section = ln[1:-1]
        elif "=" in ln:
            k, v = (t.strip() for t in ln.split("=", 1))
            out.setdefault((section, k), v)
    return out


def test_5axiskins_preset_is_linuxcncs_sample():
    """The linuxcnc-5axiskins preset against the bridge-mill sample that linuxcnc-uspace installs:
    X/Y its joints' limits, Z its joint Z limits + the pivot length (the pivot Z), B its B axis."""
    if not SAMPLE_5AXIS.exists():
        lm.require_linuxcnc()
        msg = f"{SAMPLE_5AXIS} (LinuxCNC's sample configurations) is missing"
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " -- required when CI=true", pytrace=False)
        pytest.skip(msg)
    ini = _ini_values(SAMPLE_5AXIS)
    assert ini[("KINS", "KINEMATICS")].split()[0] == "5axiskins"
    m = lm.SimMachine.from_machine_file(PRESETS / "linuxcnc-5axiskins.toml", "5axiskins")
    assert (m.l1, m.l2, m.b_direction, m.c_direction) == (0.0, 250.0, -1, 1)   # 5axisgui pivot_len 250

    def lim(section):
        return float(ini[(section, "MIN_LIMIT")]), float(ini[(section, "MAX_LIMIT")])
    for n, a in enumerate("XYZ"):
        assert m.joints_xyz[a] == lim(f"JOINT_{n}")              # pivot - (0, 0, L) for Z
        assert (m.axes[a].lo, m.axes[a].hi) == lim(f"AXIS_{a}")  # the tip: LinuxCNC's X Y Z
    assert (m.axes["B"].lo, m.axes["B"].hi) == lim("AXIS_B") == lim("JOINT_3")
    assert (m.axes["C"].lo, m.axes["C"].hi) == (-360.0, 360.0)  # the sample's +-36000 is beyond 20 turns


def test_harness_axis_deviation_against_slerp():
    b = np.radians([0.0, 20.0, 20.0])
    cl = np.column_stack([[0.0, 10.0, 30.0], np.zeros(3), np.zeros(3), 2 * np.sin(b), np.zeros(3), 2 * np.cos(b)])
    tips = np.array([[5.0, 0.0, 0.0], [5.0, 0.3, 0.0], [20.0, 0.0, 0.1], [2.5, 0.0, 0.0]])
    tilt = np.radians([10.0, 11.0, 20.0, 5.0 + 0.5])      # slerp: 10 deg at u = 0.5, 5 at u = 0.25
    axes = np.column_stack([np.sin(tilt), np.zeros(4), np.cos(tilt)])
    np.testing.assert_allclose(lm.axis_deviation(tips, axes, cl), [0.0, 1.0, 0.0, 0.5], atol=1e-9)
