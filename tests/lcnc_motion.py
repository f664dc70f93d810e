"""Run NC programs through LinuxCNC 2.9's own task and motion controller, headless.

The tests use this to run laserpose programs through the real interpreter
(``milltask``), trajectory planner (``tpmod``) and motion controller
(``motmod``) of the Debian package ``linuxcnc-uspace``, with ideal simulated
servos (feedback = command) and no X display, and to sample the joints at the
servo period.  See docs/linuxcnc.md for what was found out and why it is done
this way.

API
---
``require_linuxcnc()``
    Skip the test if LinuxCNC (the ``linuxcnc`` script and the ``linuxcnc``
    module of ``/usr/bin/python3``) is missing -- fail instead under ``CI=true``.
``SimMachine.from_machine_file(path, kins)``
    The simulated machine: ``trivkins`` (joints = the program's X Y Z B C) or
    ``5axiskins`` (X Y Z = tool tip, joints = pivot - (0, 0, pivot length)),
    soft limits from the machine file, velocity and acceleration limits as
    described in docs/linuxcnc.md.
``run_programs(programs, machine, workdir, timeout=60) -> list[ProgramRun]``
    One LinuxCNC session (start-up ~2 s) that runs every program in turn, each
    in real time.  Sessions are serialised by a lock, one LinuxCNC at a time.
``ProgramRun``
    ``errors`` (error channel), ``finished`` (ran to its end), and per servo
    cycle: ``joints`` (n, 5: X Y Z B C joint commands, mm / deg),
    ``world`` (n, 3: LinuxCNC's own X Y Z), ``line`` (program line of the
    motion, already shifted by ``JOINT_LAG`` to match the joints; 0 between motions),
    ``laser`` (the line lies between a laser-on and a laser-off word of the program; between
    motions: as for the next one).
``home_at(machine, pose, offset)``, ``work_offset_mdi(offset)``
    Joint positions of a program's pose; the MDI that sets the work offset (G54).
``tip_and_axis(joints, machine)``
    Forward kinematics of the sampled joints (SPEC 2 with ``b_direction``,
    ``c_direction``; for 5axiskins pivot = joint + (0, 0, l2)).
``polyline_distance(points, vertices)``, ``polyline_nearest``
    Distance of each point from a polyline (the CL chords, or the sampled tip path), and the
    nearest segment.

Pitfalls handled here (see docs/linuxcnc.md): ``rtapi_app`` refuses plain root
(``RTAPI_UID``, its own FIFO folder), the ``linuxcnc`` script without a
terminal (``-r``, ``HOME`` = run folder) and its lock file (it would "clean up"
another instance on its own), HAL's ``sampler`` (at most 21 columns, enabled
only once ``halsampler`` reads), the Debian ``python3`` for the driver.
"""

from __future__ import annotations

import fcntl
import itertools
import json
import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

LINUXCNC: str | None = shutil.which("linuxcnc")
SYS_PYTHON = "/usr/bin/python3"
LOCKFILE = Path("/tmp/linuxcnc.lock")               # the linuxcnc script's own
OUR_LOCK = Path("/tmp/laserpose-linuxcnc.flock")     # serialises our sessions
DRIVER = Path(__file__).with_name("lcnc_driver.py")
SYS_PATH = "/usr/bin:/bin:/usr/sbin:/sbin"

#: X/Y/Z joint limits of the simulated machine (the machine file has none).
LINEAR_VEL_MM_S = 1000.0
LINEAR_ACC_MM_S2 = 20000.0

#: Servo cycles by which the joint commands lag ``motion.program-line`` (the
#: joint cubic interpolator), measured.
JOINT_LAG = 2

#: Sampled each servo cycle (halsampler -t adds the sample number first).
COLUMNS = (
    [("f", f"joint.{j}.pos-cmd") for j in range(5)]
    + [("f", f"axis.{a}.pos-cmd") for a in "xyz"]
    + [("s", "motion.program-line")]
)


def _linuxcnc_missing() -> str | None:
    if LINUXCNC is None:
        return "linuxcnc (Debian package linuxcnc-uspace) is not installed"
    if not os.access(SYS_PYTHON, os.X_OK):
        return f"{SYS_PYTHON} (with LinuxCNC's python module) is missing"
    r = subprocess.run([SYS_PYTHON, "-c", "import linuxcnc"], capture_output=True,
                       env={"PATH": SYS_PATH}, timeout=30)
    if r.returncode != 0:
        return f"{SYS_PYTHON} cannot import LinuxCNC's module 'linuxcnc'"
    return None


def require_linuxcnc() -> None:
    """Skip the test where LinuxCNC is missing (fail under CI=true)."""
    msg = _linuxcnc_missing()
    if msg:
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " -- required when CI=true", pytrace=False)
        pytest.skip(msg)


@dataclass(frozen=True)
class Axis:
    lo: float
    hi: float
    vel: float        # mm/s or deg/s
    acc: float        # mm/s^2 or deg/s^2


@dataclass(frozen=True)
class SimMachine:
    """A simulated LinuxCNC machine and the geometry of its head (SPEC 2, 9)."""

    kins: str                           # "trivkins" or "5axiskins"
    axes: dict[str, Axis]               # X Y Z B C: NC values (tip X Y Z for 5axiskins)
    joints_xyz: dict[str, tuple[float, float]]   # X Y Z joint limits
    l1: float
    l2: float
    b_direction: int = 1
    c_direction: int = 1
    servo_period_ns: int = 1_000_000

    @classmethod
    def from_machine_file(cls, path: str | os.PathLike[str], kins: str = "trivkins",
                          tip_limits: dict[str, tuple[float, float]] | None = None,
                          linear_acc: float = LINEAR_ACC_MM_S2) -> SimMachine:
        """The simulated machine of a laserpose machine file.

        Soft limits: the file's X/Y/Z (pivot) and B/C (NC values) limits.
        Velocity and acceleration limits: the file's ``[axes]`` (SPEC 11); where it has none,
        B and C get M_max / k_E (where the friction torque of eq 18-20 reaches the motor's)
        and M_max / J, X/Y/Z ``LINEAR_VEL_MM_S`` and ``linear_acc`` (which, given, wins).  For ``5axiskins`` the X/Y/Z
        joints are the pivot minus (0, 0, l2), so their limits are the file's
        shifted by that, and ``tip_limits`` (default: the joint limits) bounds
        the tip, LinuxCNC's X Y Z axes there.
        """
        with open(path, "rb") as f:
            m = tomllib.load(f)
        kin, lim, dyn = m["kinematics"], m["limits"], m["dynamics"]
        l1, l2 = float(kin["l1_mm"]), float(kin["l2_mm"])
        joints = {a: tuple(map(float, lim.get(f"{a.lower()}_mm", (-1e5, 1e5)))) for a in "XYZ"}
        if kins == "5axiskins":
            joints["Z"] = (joints["Z"][0] - l2, joints["Z"][1] - l2)
        elif kins != "trivkins":
            raise ValueError(kins)
        tips = dict(tip_limits or joints) if kins == "5axiskins" else joints
        ax = m.get("axes", {})        # SPEC 11's [axes], where the file has them
        axes = {a: Axis(*tips[a], float(ax.get(f"{a.lower()}_vel_mm_s", LINEAR_VEL_MM_S)),
                        float(ax.get(f"{a.lower()}_acc_mm_s2", linear_acc)) if linear_acc == LINEAR_ACC_MM_S2
                        else linear_acc) for a in "XYZ"}
        for a in "BC":
            torque = float(dyn[f"torque_{a.lower()}_max_nm"])
            axes[a] = Axis(*map(float, lim[f"{a.lower()}_deg"]),
                           float(ax.get(f"{a.lower()}_vel_deg_s",
                                        math.degrees(torque / float(dyn[f"k_e_{a.lower()}_nms"])))),
                           float(ax.get(f"{a.lower()}_acc_deg_s2",
                                        math.degrees(torque / float(dyn[f"inertia_{a.lower()}_kgm2"])))))
        return cls(kins=kins, axes=axes, joints_xyz=joints, l1=l1, l2=l2,
                   b_direction=int(kin.get("b_direction", 1)),
                   c_direction=int(kin.get("c_direction", 1)))

    @property
    def period_s(self) -> float:
        return self.servo_period_ns * 1e-9


@dataclass
class ProgramRun:
    program: Path
    errors: list[str]
    messages: list[str]
    finished: bool
    period_s: float
    joints: np.ndarray = field(repr=False)      # (n, 5) X Y Z B C joint commands
    world: np.ndarray = field(repr=False)       # (n, 3) LinuxCNC's X Y Z
    line: np.ndarray = field(repr=False)        # (n,) program line
    laser: np.ndarray = field(repr=False)       # (n,) bool: the joints are on a laser-on line
    sample_gaps: int = 0
    overruns: int | None = None

    @property
    def motion_time_s(self) -> float:
        """Servo cycles from the first to the last in which a joint command changes."""
        moving = np.flatnonzero(np.any(np.abs(np.diff(self.joints, axis=0)) > 1e-9, axis=1))
        return 0.0 if len(moving) == 0 else (moving[-1] - moving[0] + 1) * self.period_s


# ---------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return repr(float(x))


def _ini(m: SimMachine, display: Path, home: dict[str, float]) -> str:
    five = m.kins == "5axiskins"
    letters = "XYZBCW" if five else "XYZBC"
    kinematics = "5axiskins coordinates=XYZBCW" if five else "trivkins coordinates=XYZBC"
    ang_vel = max(m.axes["B"].vel, m.axes["C"].vel)
    parts = [f"""# written by tests/lcnc_motion.py
[EMC]
VERSION = 1.1
MACHINE = laserpose test ({m.kins})

[DISPLAY]
DISPLAY = {display}
CYCLE_TIME = 0.100
POSITION_OFFSET = RELATIVE
POSITION_FEEDBACK = COMMANDED

[TASK]
TASK = milltask
CYCLE_TIME = 0.001

[RS274NGC]
PARAMETER_FILE = sim.var

[EMCMOT]
EMCMOT = motmod
COMM_TIMEOUT = 1.0
SERVO_PERIOD = {m.servo_period_ns}

[EMCIO]
EMCIO = io
CYCLE_TIME = 0.100
TOOL_TABLE = sim.tbl

[HAL]
HALFILE = sim.hal

[KINS]
JOINTS = {len(letters)}
KINEMATICS = {kinematics}

[TRAJ]
COORDINATES = {letters}
LINEAR_UNITS = mm
ANGULAR_UNITS = degree
DEFAULT_LINEAR_VELOCITY = {_fmt(LINEAR_VEL_MM_S)}
MAX_LINEAR_VELOCITY = {_fmt(LINEAR_VEL_MM_S)}
DEFAULT_LINEAR_ACCELERATION = {_fmt(m.axes["X"].acc)}
MAX_LINEAR_ACCELERATION = {_fmt(m.axes["X"].acc)}
DEFAULT_ANGULAR_VELOCITY = {_fmt(ang_vel)}
MAX_ANGULAR_VELOCITY = {_fmt(ang_vel)}
NO_FORCE_HOMING = 1
"""]
    for n, a in enumerate(letters):
        if a == "W":        # 5axiskins needs a joint for W only to show it
            ax, jlim = Axis(-1000.0, 1000.0, m.axes["X"].vel, m.axes["X"].acc), (-1000.0, 1000.0)
        else:
            ax = m.axes[a]
            jlim = m.joints_xyz[a] if a in "XYZ" else (ax.lo, ax.hi)
        kind = "ANGULAR" if a in "BC" else "LINEAR"
        # homed at once where asked (so that a test needs no long first move),
        # else at 0 if the travel allows, else at the limit nearest 0
        at = min(max(home.get(a, 0.0), jlim[0]), jlim[1])
        parts.append(f"""
[AXIS_{a}]
MIN_LIMIT = {_fmt(ax.lo)}
MAX_LIMIT = {_fmt(ax.hi)}
MAX_VELOCITY = {_fmt(ax.vel)}
MAX_ACCELERATION = {_fmt(ax.acc)}

[JOINT_{n}]
TYPE = {kind}
HOME = {_fmt(at)}
MIN_LIMIT = {_fmt(jlim[0])}
MAX_LIMIT = {_fmt(jlim[1])}
MAX_VELOCITY = {_fmt(ax.vel)}
MAX_ACCELERATION = {_fmt(ax.acc)}
FERROR = 1e9
MIN_FERROR = 1e9
HOME_SEARCH_VEL = 0
HOME_LATCH_VEL = 0
HOME_SEQUENCE = 0
""")
    return "".join(parts)


def _hal(m: SimMachine) -> str:
    njoints = 6 if m.kins == "5axiskins" else 5
    lines = [
        "# written by tests/lcnc_motion.py (tpmod and homemod are loaded by the linuxcnc script)",
        "loadrt [KINS]KINEMATICS",
        "loadrt [EMCMOT]EMCMOT servo_period_nsec=[EMCMOT]SERVO_PERIOD num_joints=[KINS]JOINTS",
        "addf motion-command-handler servo-thread",
        "addf motion-controller servo-thread",
        "# ideal servos: feedback = command",
    ]
    lines += [f"net j{j}pos joint.{j}.motor-pos-cmd => joint.{j}.motor-pos-fb" for j in range(njoints)]
    if m.kins == "5axiskins":
        lines.append(f"setp 5axiskins.pivot-length {_fmt(m.l2)}")
    lines += [
        "net estop-loop iocontrol.0.user-enable-out => iocontrol.0.emc-enable-in",
        "net tool-prep-loop iocontrol.0.tool-prepare => iocontrol.0.tool-prepared",
        "net tool-change-loop iocontrol.0.tool-change => iocontrol.0.tool-changed",
        "setp spindle.0.at-speed 1",
        "# one sample per servo cycle, read by halsampler; enabled by the driver",
        f"loadrt sampler depth=20000 cfg={''.join(t for t, _ in COLUMNS)}",
        "addf sampler.0 servo-thread",
        "net lp-sample => sampler.0.enable",
        "sets lp-sample 0",
    ]
    lines += [f"net lp-col{k} {pin} => sampler.0.pin.{k}" for k, (_, pin) in enumerate(COLUMNS)]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------
def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


#: Programs of a LinuxCNC session (what the linuxcnc script's Cleanup looks for).
_LINUXCNC_PROGRAMS = frozenset({"rtapi_app", "milltask", "linuxcncsvr"})


def _linuxcnc_processes() -> list[int]:
    """PIDs of running LinuxCNC programs on this machine (by /proc/PID/comm; zombies left out)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if d.joinpath("comm").read_text().strip() in _LINUXCNC_PROGRAMS and _alive(int(d.name)):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def _session(rundir: Path, env: dict[str, str], hard_timeout: float) -> tuple[int | None, str | None]:
    """Start ``linuxcnc -r run.ini`` and bound it; stop only what it started."""
    with open(rundir / "linuxcnc.log", "w") as log:
        proc = subprocess.Popen([LINUXCNC, "-r", str(rundir / "run.ini")], cwd=rundir, env=env,
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            return proc.wait(hard_timeout), None
        except subprocess.TimeoutExpired:
            pass
        # 1) end the driver: the linuxcnc script then runs its own Cleanup
        pidf = rundir / "driver.pid"
        if pidf.exists() and _alive(int(pidf.read_text())):
            os.kill(int(pidf.read_text()), signal.SIGTERM)
        for step in (2, 3):
            try:
                proc.wait(30)
                break
            except subprocess.TimeoutExpired:
                if step == 2:       # 2) the script itself (its trap runs Cleanup)
                    proc.send_signal(signal.SIGTERM)
                else:               # 3) our session, then HAL's own unload
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(10)
                    subprocess.run(["halrun", "-U"], env=env, stdout=log,
                                   stderr=subprocess.STDOUT, timeout=60)
                    LOCKFILE.unlink(missing_ok=True)
        return proc.returncode, f"LinuxCNC session stopped after {hard_timeout:.0f} s"


def _read_samples(path: Path, period: float, program: Path, errors: list[str],
                  messages: list[str], finished: bool, overruns: int | None) -> ProgramRun:
    rows = []
    if path.exists():
        for ln in path.read_text().splitlines():
            if ln.strip() and not ln.startswith("overrun"):
                rows.append(ln.split())
    d = np.array(rows, dtype=float).reshape(-1, len(COLUMNS) + 1)
    gaps = int(np.sum(np.diff(d[:, 0]) != 1)) if len(d) else 0
    # the joint commands lag motion.program-line by JOINT_LAG cycles
    line = d[:, 9].astype(int)
    line = np.concatenate([line[:1].repeat(min(JOINT_LAG, len(line))), line])[:len(line)]
    # between motions (line 0: at rest, M3/M5 run then) the laser is as for the next motion,
    # so that the cut starts at rest on its first CL point
    laser = laser_lines(program.read_text())
    moving = np.flatnonzero(line != 0)
    nxt = moving[np.minimum(np.searchsorted(moving, np.arange(len(line))), len(moving) - 1)] \
        if len(moving) else np.zeros(len(line), dtype=np.int64)
    return ProgramRun(program=program, errors=errors, messages=messages, finished=finished,
                      period_s=period, joints=d[:, 1:6], world=d[:, 6:9],
                      line=line, laser=laser[line[nxt]] if len(line) else np.zeros(0, bool),
                      sample_gaps=gaps, overruns=overruns)


def run_programs(programs: list[str | os.PathLike[str]], machine: SimMachine,
                 workdir: str | os.PathLike[str], *, home: dict[str, float] | None = None,
                 mdi: list[list[str]] | None = None, timeout: float = 60.0, lock_timeout: float = 600.0) -> list[ProgramRun]:
    """Run ``programs`` in turn in one headless LinuxCNC session of ``machine``.

    ``home``: joint positions (letters X Y Z B C) the machine is homed at, e.g.
    ``home_at(machine, first pose)``; default 0 (within the joint limits).
    ``mdi``: per program, the MDI commands run before it (the controller's modal
    state, e.g. ``["G64 P0.01"]``; a program's own G64 overrides it); default
    ``["G64"]``, LinuxCNC's start-up blending, so that no program inherits the
    G64 P of the one before.  (``RS274NGC_STARTUP_CODE`` would not do: its G64 P
    never reaches the motion controller.)

    Waits (up to ``lock_timeout`` s) for any other LinuxCNC on this machine to
    end; raises AssertionError if the session cannot be brought up.
    """
    require_linuxcnc()
    rundir = Path(workdir).resolve()
    rundir.mkdir(parents=True, exist_ok=True)
    programs = [Path(p).resolve() for p in programs]
    mdi = mdi if mdi is not None else [["G64"]] * len(programs)
    if len(mdi) != len(programs):
        raise ValueError("one list of MDI commands per program")
    (rundir / "programs.json").write_text(json.dumps([[str(p), list(c)] for p, c in zip(programs, mdi)]))
    display = rundir / "driver.sh"
    display.write_text(f"#!/bin/sh\nexec {SYS_PYTHON} {DRIVER} \"$@\"\n")
    display.chmod(0o755)
    (rundir / "run.ini").write_text(_ini(machine, display, home or {}))
    (rundir / "sim.hal").write_text(_hal(machine))
    (rundir / "sim.tbl").write_text("T1 P1 Z0 D0 ;laser\n")
    for f in ("driver.json", "driver.pid"):
        (rundir / f).unlink(missing_ok=True)
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "DISPLAY")}
    env.update({"PATH": SYS_PATH, "HOME": str(rundir), "LC_ALL": "C",
                "LP_LCNC_RUNDIR": str(rundir), "LP_LCNC_TIMEOUT": str(timeout)})
    fifo = None
    if os.geteuid() == 0:
        # rtapi_app (setuid) refuses plain root; as 'nobody' it needs a folder it
        # may bind its socket in, on a path it can reach (not pytest's 0700 tmp)
        fifo = Path(tempfile.mkdtemp(prefix="laserpose-rtapi-"))
        fifo.chmod(0o1777)
        env.update({"RTAPI_UID": "65534", "RTAPI_FIFO_PATH": str(fifo / "rtapi_fifo")})
    hard = 30.0 + len(programs) * (timeout + 15.0)
    with open(OUR_LOCK, "a") as lockf:
        t_end = time.monotonic() + lock_timeout
        while True:
            try:
                fcntl.flock(lockf, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pass
            else:
                if not LOCKFILE.exists():
                    break
                if not _linuxcnc_processes():
                    # a lock left by a session that died: the linuxcnc script
                    # would "clean up" with no tty (kill by name); remove it
                    time.sleep(2.0)
                    if not _linuxcnc_processes():
                        LOCKFILE.unlink(missing_ok=True)
                        continue
                fcntl.flock(lockf, fcntl.LOCK_UN)
            if time.monotonic() > t_end:
                raise AssertionError(f"another LinuxCNC kept running for {lock_timeout:.0f} s "
                                     f"({LOCKFILE} or {OUR_LOCK} held)")
            time.sleep(0.5)
        try:
            rc, forced = _session(rundir, env, hard)
        finally:
            if fifo is not None:
                shutil.rmtree(fifo, ignore_errors=True)
    log = (rundir / "linuxcnc.log").read_text(errors="replace")
    if not (rundir / "driver.json").exists():
        raise AssertionError(f"LinuxCNC session failed (rc {rc}{', ' + forced if forced else ''}); "
                             f"log {rundir / 'linuxcnc.log'}:\n{log[-3000:]}")
    res = json.loads((rundir / "driver.json").read_text())
    session_errors = list(res["errors"]) + ([forced] if forced else [])
    runs = []
    for n, p in enumerate(programs):
        r = res["programs"][n] if n < len(res["programs"]) else {
            "errors": ["not run"], "messages": [], "finished": False}
        errors = list(r["errors"]) + session_errors
        runs.append(_read_samples(rundir / f"samples-{n}.txt", machine.period_s, p, errors,
                                  r["messages"], bool(r["finished"]) and not session_errors,
                                  r.get("sampler_overruns")))
    return runs


# ---------------------------------------------------------------------------
# analysis
# ---------------------------------------------------------------------------
_COMMENT = re.compile(r"\([^)]*\)|;.*$")
_WORD = re.compile(r"([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def _words(line: str) -> list[tuple[str, float]]:
    return [(k, float(v)) for k, v in _WORD.findall(_COMMENT.sub("", line.upper()))]


def laser_lines(text: str) -> np.ndarray:
    """Per program line (index = LinuxCNC's 1-based line; 0 = none): laser on?

    The laser is the spindle: on from M3/M4, off from M5, both before the
    motion of their own block (rs274ngc's order of execution), and off after
    M2/M30.  (LinuxCNC's ``spindle.0.on`` pin cannot tell: it stays false for
    an M3 without an S word.)
    """
    lines = text.splitlines()
    state = np.zeros(len(lines) + 2, dtype=bool)
    laser = False
    for n, ln in enumerate(lines, 1):
        m = {v for k, v in _words(ln) if k == "M"}
        if m & {3.0, 4.0}:
            laser = True
        if 5.0 in m:
            laser = False
        state[n] = laser
        if m & {2.0, 30.0}:
            laser = False
    state[-1] = laser
    return state


def motion_targets(text: str) -> list[tuple[int, dict[str, float]]]:
    """(line, modal X Y Z B C after it) of each block that moves an axis."""
    pos: dict[str, float] = {}
    out = []
    for n, ln in enumerate(text.splitlines(), 1):
        w = [(k, v) for k, v in _words(ln) if k in "XYZBC"]
        if w:
            pos.update(w)
            out.append((n, dict(pos)))
    return out


def block_times(text: str) -> dict[int, float | None]:
    """Programmed time (s) of each motion block: 60 / F under G93, else None."""
    g93, out = False, {}
    for n, ln in enumerate(text.splitlines(), 1):
        w = _words(ln)
        g = {v for k, v in w if k == "G"}
        g93 = (g93 or 93.0 in g) and 94.0 not in g
        if any(k in "XYZBC" for k, _ in w):
            f = [v for k, v in w if k == "F"]
            out[n] = 60.0 / f[0] if g93 and f and 0.0 not in g else None
    return out


def home_at(m: SimMachine, pose: dict[str, float], offset=(0.0, 0.0, 0.0)) -> dict[str, float]:
    """Joint positions of the NC pose ``pose`` (X Y Z B C words of a program, in the part frame
    that the work offset ``offset`` (mm, in G54) places in the machine's).

    ``5axiskins`` (LinuxCNC's inverse, src/emc/kinematics/5axiskins.c with W =
    0): joint = tip - L (sinB cosC, sinB sinC, 1 - cosB), L = pivot length.
    """
    j = {a: float(pose[a]) + (float(offset["XYZ".index(a)]) if a in "XYZ" else 0.0) for a in "XYZBC"}
    if m.kins == "5axiskins":
        b, c = math.radians(j["B"]), math.radians(j["C"])
        j["X"] -= m.l2 * math.sin(b) * math.cos(c)
        j["Y"] -= m.l2 * math.sin(b) * math.sin(c)
        j["Z"] -= m.l2 * (1.0 - math.cos(b))
    return j


def work_offset_mdi(offset) -> str:
    """The MDI command that puts the work offset ``offset`` (mm) into G54."""
    return "G10 L2 P1 X{} Y{} Z{}".format(*(repr(float(v)) for v in offset))


def tip_and_axis(joints: np.ndarray, m: SimMachine) -> tuple[np.ndarray, np.ndarray]:
    """Tool tip (mm) and tool axis of sampled joints (n, 5), by SPEC 2.

    NC values are direction x model angles (SPEC 9).  ``trivkins``: the joints
    are the program's X Y Z (the pivot) B C.  ``5axiskins``: its joints X Y Z
    are the pivot minus (0, 0, pivot length), with pivot length = l2.
    """
    j = np.asarray(joints, dtype=float)
    b = np.radians(j[:, 3] * m.b_direction)
    c = np.radians(j[:, 4] * m.c_direction)
    pivot = j[:, :3].copy()
    if m.kins == "5axiskins":
        pivot[:, 2] += m.l2
    sb, cb, sc, cc = np.sin(b), np.cos(b), np.sin(c), np.cos(c)
    axis = np.column_stack([sb * cc, sb * sc, cb])
    tip = pivot - m.l2 * axis - m.l1 * np.column_stack([sc, -cc, np.zeros_like(c)])
    return tip, axis


def polyline_nearest(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (mm) of each of ``points`` (n, 3) from the polyline ``vertices`` (k, 3), and the
    index of the nearest segment (vertices i, i + 1; the first of equals)."""
    p = np.asarray(points, dtype=float)
    v = np.asarray(vertices, dtype=float)
    best = np.full(len(p), np.inf)
    seg = np.zeros(len(p), dtype=np.int64)
    for i, (a, b) in enumerate(itertools.pairwise(v)):
        d = b - a
        dd = float(d @ d)
        u = np.clip(((p - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(p))
        dist = np.linalg.norm(p - (a + u[:, None] * d), axis=1)
        closer = dist < best
        best[closer], seg[closer] = dist[closer], i
    return best, seg


def polyline_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance (mm) of each of ``points`` (n, 3) from the polyline ``vertices`` (k, 3)."""
    return polyline_nearest(points, vertices)[0]


def blend_tolerance(text: str, mdi: list[str] = ()) -> float | None:
    """The path tolerance P in force at the program's end: its last ``G64 P..``, or the MDI's.

    0 after G61; None where G64 has no P (LinuxCNC then blends without a bound).
    """
    p = None
    for ln in list(mdi) + text.splitlines():
        w = _words(ln)
        for i, (k, v) in enumerate(w):
            if k == "G" and v == 64.0:
                p = next((pv for pk, pv in w[i + 1:] if pk == "P"), None)
            elif k == "G" and v in (61.0, 61.1):
                p = 0.0
    return p


def joint_replay(m: SimMachine, targets: list[dict[str, float]], per_block: int = 256) -> np.ndarray:
    """Tips (mm) of blocks interpolated linearly in the joints, ``per_block`` points each.

    What the controller does within a block without blending: in ``trivkins`` the
    program's X Y Z B C move linearly (SPEC 9, ``joint`` mode).
    """
    q = np.array([[t[a] for a in "XYZBC"] for t in targets], dtype=float)
    v = np.linspace(0.0, 1.0, per_block + 1)[:, None]
    dense = np.concatenate([q[i] + v * (q[i + 1] - q[i]) for i in range(len(q) - 1)])
    return tip_and_axis(dense, m)[0]


def axis_deviation(tip: np.ndarray, axis: np.ndarray, cl: np.ndarray) -> np.ndarray:
    """Angle (deg) between each sampled tool axis and the reference axis of SPEC 9,
    slerp(a0, a1, u), at the u where its tip projects onto its nearest CL chord.

    ``cl``: CL points (k, 6), x y z and the tool axis (any length).
    """
    p = np.asarray(cl[:, :3], dtype=float)
    a = np.asarray(cl[:, 3:], dtype=float)
    a = a / np.linalg.norm(a, axis=1)[:, None]
    _, seg = polyline_nearest(tip, p)
    d = p[seg + 1] - p[seg]
    u = np.clip(np.einsum("ij,ij->i", tip - p[seg], d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
    a0, a1 = a[seg], a[seg + 1]
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", a0, a1), -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-12
    w0 = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / np.where(small, 1.0, s))
    w1 = np.where(small, u, np.sin(u * theta) / np.where(small, 1.0, s))
    ref = w0[:, None] * a0 + w1[:, None] * a1
    ref /= np.linalg.norm(ref, axis=1)[:, None]
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", axis, ref), -1.0, 1.0)))
