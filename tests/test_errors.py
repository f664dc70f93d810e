"""Bad input and edge cases through the CLI (SPEC 2, 3, 6, 7, 8; table in docs/errors.md).

Every row of the table in ``docs/errors.md`` has a case id in backticks; the
tests below use the same ids (``test_docs_table_matches_tests`` holds the two
together). Refused inputs must exit 2 with exactly one line on stderr that
names the file (and the line and column, or the key, where there is one),
with no traceback, and must leave every output file as it was: no output
created, none changed, no ``.laserpose-*.tmp`` left behind.

Tests run as root, where ``chmod 000`` stops nothing: the permission rows run
the CLI in a subprocess under ``setpriv`` with CAP_DAC_OVERRIDE and
CAP_DAC_READ_SEARCH dropped from the bounding set (so root obeys file
modes), and skip when that is not possible.
"""

from __future__ import annotations

import glob
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from clirun import run_main as cli

from laserpose.core.demo import demo_csv_text
from laserpose.core.kinematics import forward
from laserpose.machine import load_machine

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "errors.md"
PRESET_TOML = (ROOT / "src" / "laserpose" / "machine" / "presets" / "esamo-2545.toml").read_text("utf-8")
KEEP = b"KEEP: an earlier output that a refused run must not touch\n"
ESAMO = load_machine("esamo-2545")

# Valid CL lines: inside the ESAMO-2545 work space, tool axis 5.7 deg off vertical.
P0 = "2000,1200,100,0.1,0,0.99498743710662"
P1 = "2010,1200,100,0.1,0,0.99498743710662"
P2 = "2020,1205,100,0.1,0,0.99498743710662"
GOOD_CSV = f"{P0}\n{P1}\n{P2}\n"


# ----------------------------------------------------------------------------------------------
# Helpers

def run_py(*argv, cwd=None, prefix=(), timeout=120):
    """``python -m laserpose ...`` in a subprocess (a real run: tracebacks would show)."""
    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    return subprocess.run([*prefix, sys.executable, "-m", "laserpose", *map(str, argv)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


def where(path, line=None, col=None):
    """Regex of the location prefix ``path[:line[:col]]: `` of a message.

    With a line but no column given, a column in the message is allowed.
    """
    s = re.escape(str(path))
    if line is not None:
        s += f":{line}"
        s += f":{col}" if col is not None else r"(:\d+)?"
    return s + ": "


def assert_refused(code, err, loc, *phrases):
    """Exit 2, one line on stderr ``laserpose: error: <loc>...`` holding every phrase."""
    assert code == 2, f"exit {code}, stderr: {err!r}"
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got: {err!r}"
    msg = lines[0]
    assert msg.startswith("laserpose: error: "), msg
    body = msg[len("laserpose: error: "):]
    if loc is not None:
        assert re.match(loc, body), f"{body!r} does not start with the location /{loc}/"
    for p in phrases:
        assert p.lower() in msg.lower(), f"{p!r} not in {msg!r}"


def temp_files(folder):
    return glob.glob(os.path.join(str(folder), ".laserpose-*.tmp"))


class Outputs:
    """Output paths in a folder, the NC one pre-created with known content."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.nc = folder / "out.ngc"
        self.csv = folder / "out-axes.csv"
        self.json = folder / "out.json"
        self.nc.write_bytes(KEEP)

    def args(self):
        return ["--nc", self.nc, "--axes-csv", self.csv, "--summary-json", self.json]

    def assert_untouched(self):
        assert self.nc.read_bytes() == KEEP, "an existing output was changed"
        assert not self.csv.exists(), "an output was created"
        assert not self.json.exists(), "an output was created"
        assert temp_files(self.folder) == [], "temporary files were left behind"


@pytest.fixture
def outs(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    return Outputs(d)


def toml_with(**changes) -> str:
    """The preset's TOML with ``key = value`` lines replaced (value given as TOML text)."""
    text = PRESET_TOML
    for key, value in changes.items():
        text, n = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
        assert n == 1, key
    return text


def toml_without(key) -> str:
    text, n = re.subn(rf"(?m)^{key} = .*\n", "", PRESET_TOML)
    assert n == 1
    return text


def can_drop_dac() -> bool:
    return shutil.which("setpriv") is not None


SETPRIV = ("setpriv", "--inh-caps=-dac_override,-dac_read_search",
           "--bounding-set=-dac_override,-dac_read_search")


def as_unprivileged():
    """A command prefix under which file modes apply, or skip the test."""
    if os.geteuid() != 0:
        return ()
    if not can_drop_dac():
        pytest.skip("running as root and setpriv is missing: chmod 000 cannot stop root")
    probe = subprocess.run([*SETPRIV, "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"running as root and setpriv cannot drop CAP_DAC_OVERRIDE: {probe.stderr!r}")
    return SETPRIV


def read_axes(path):
    from clirun import read_axes_csv
    return read_axes_csv(str(path))


def g1_blocks(nc_text: str) -> list[str]:
    return [ln for ln in nc_text.splitlines() if ln.startswith("G1 ")]   # not G17


def motion_and_m_lines(nc_text: str) -> list[str]:
    """Every line that is not a comment: what the controller executes."""
    return [ln for ln in nc_text.splitlines() if ln and not ln.startswith("(")]


# ----------------------------------------------------------------------------------------------
# Refused CL CSV files: (id, file bytes, line, column, phrases, machine TOML or None)

MACHINE_C_0_10 = toml_with(c_deg="[0.0, 10.0]")
MACHINE_B_10_20 = toml_with(b_deg="[10.0, 20.0]")
# M_max / k_E far below F / k_dl = 2 rad/s on both axes: any rotation is infeasible.
# (the paper's model, SPEC 3-8 alone: these rows are about torque, not about swings)
MACHINE_WEAK = toml_with(torque_b_max_nm="0.1", torque_c_max_nm="0.1") + "\n[cut]\nallow_swings = true\n"

ROT = "2010,1200,100,0,0.1,0.99498743710662"   # P1's point, tool axis turned by 90 deg about Z

CSV_REFUSED = [
    ("csv-empty", b"", None, None, ["no CL points"], None),
    ("csv-only-comments", b"# made by CAM\n\n   \n# nothing else\n", None, None, ["no CL points"], None),
    ("csv-only-header", b"x,y,z,i,j,k\n", None, None, ["no CL points"], None),
    ("csv-feed-zero", f"x,y,z,i,j,k,feed_mm_min\n{P0},1000\n{P1},0\n".encode(), 3, 7,
     ["feed_mm_min is '0': a feed must be above 0"], None),
    ("csv-feed-not-a-number", f"x,y,z,i,j,k,feed_mm_min\n{P0},fast\n{P1},1000\n".encode(), 2, 7,
     ["feed_mm_min is 'fast': not a number"], None),
    ("csv-too-few-columns", f"{P0}\n2010,1200,100,0.1,0\n".encode(), 2, None, ["5 values", "6"], None),
    ("csv-too-many-columns", f"{P0}\n{P1},7\n".encode(), 2, None, ["7 values", "6"], None),
    ("csv-too-few-whitespace", f"{P0}\n2010 1200 100 0.1 0\n".encode(), 2, None, ["5 values"], None),
    ("csv-row-longer-than-header", f"x,y,z,i,j,k\n{P0}\n{P1},3\n".encode(), 3, None,
     ["7 values", "header has 6"], None),
    ("csv-row-shorter-than-header", f"x,y,z,i,j,k,contour\n{P0},a\n{P1}\n".encode(), 3, None,
     ["6 values", "header has 7"], None),
    ("csv-malformed-number", f"{P0}\n2010,1200,1o0,0.1,0,0.995\n".encode(), 2, 3, ["z", "'1o0'", "not a number"], None),
    ("csv-malformed-two-points", f"{P0}\n2010,1200.5.1,100,0.1,0,0.995\n".encode(), 2, 2, ["y", "not a number"], None),
    ("csv-malformed-underscore", f"{P0}\n2_010,1200,100,0.1,0,0.995\n".encode(), 2, 1, ["x", "not a number"], None),
    ("csv-malformed-hex", f"{P0}\n2010,1200,100,0x1,0,0.995\n".encode(), 2, 4, ["i", "not a number"], None),
    ("csv-empty-field", f"{P0}\n2010,,100,0.1,0,0.995\n".encode(), 2, 2, ["y", "empty"], None),
    ("csv-nan", f"{P0}\n2010,1200,nan,0.1,0,0.995\n".encode(), 2, 3, ["z", "nan", "finite"], None),
    ("csv-nan-in-axis", f"{P0}\n2010,1200,100,NaN,0,0.995\n".encode(), 2, 4, ["i", "finite"], None),
    ("csv-inf", f"{P0}\n2010,1200,100,0.1,0,inf\n".encode(), 2, 6, ["k", "inf", "finite"], None),
    ("csv-minus-infinity", f"{P0}\n-Infinity,1200,100,0.1,0,0.995\n".encode(), 2, 1, ["x", "finite"], None),
    ("csv-zero-axis", f"{P0}\n2010,1200,100,0,0,0\n".encode(), 2, None, ["zero tool axis"], None),
    ("csv-axis-too-long", f"{P0}\n2010,1200,100,0,0,1.0011\n".encode(), 2, None, ["tool axis length", "0.001"], None),
    ("csv-axis-too-short", f"{P0}\n2010,1200,100,0,0,0.998\n".encode(), 2, None, ["tool axis length"], None),
    ("csv-header-missing-k", b"x,y,z,i,j\n1,2,3,0,0\n", 1, None, ["k"], None),
    ("csv-header-duplicate", b"x,y,z,i,j,k,X\n1,2,3,0,0,1,4\n", 1, 7, ["duplicate", "'x'"], None),
    ("csv-contour-not-contiguous", f"x,y,z,i,j,k,contour\n{P0},a\n{P1},b\n{P2},a\n".encode(), 4, None,
     ["contour 'a'", "contiguous"], None),
    ("unreachable-b", f"{P0}\n2010,1200,100,0,0,-1\n".encode(), 2, None, ["no pose", "B limits"], None),
    ("unreachable-b-vertical", b"2000,1200,100,0,0,1\n", 1, None, ["no pose", "B limits", "B = 0"],
     MACHINE_B_10_20),
    ("unreachable-c", f"{P0}\n{ROT}\n".encode(), 2, None, ["no pose", "C limits"], MACHINE_C_0_10),
    ("unreachable-x", f"{P0}\n-5000,1200,100,0.1,0,0.995\n".encode(), 2, None, ["no pose", "X travel"], None),
    ("unreachable-y", f"{P0}\n2000,9000,100,0.1,0,0.995\n".encode(), 2, None, ["no pose", "Y travel"], None),
    ("unreachable-z", f"{P0}\n2000,1200,900,0.1,0,0.995\n".encode(), 2, None, ["no pose", "Z travel"], None),
    ("infeasible-path", f"{P0}\n{P1}\n{ROT}\n".encode(), 3, None,
     ["no feasible candidate sequence", "contour '0'", "stopped by the B and C motor torques", "last CL line reached: 2",
      "where the last candidate was lost", "from the 5 poses that reach line 2",
      "20 need a C motor torque M_max - k_E*|w| below zero (|w_C| up to 114.6 deg/s, the motor allows 3.183)"],
     MACHINE_WEAK),
    ("csv-latin1", b"x,y,z,i,j,k\n# G\xe9om\xe9trie\n" + P0.encode() + b"\n", 2, 4, ["not UTF-8", "0xe9"], None),
    ("csv-utf16", "x,y,z,i,j,k\n".encode("utf-16"), 1, 1, ["not UTF-8"], None),
]


@pytest.mark.parametrize("case, data, line, col, phrases, machine", CSV_REFUSED,
                         ids=[c[0] for c in CSV_REFUSED])
def test_csv_refused(capsys, tmp_path, outs, case, data, line, col, phrases, machine):
    cl = tmp_path / "part.csv"
    cl.write_bytes(data)
    extra = []
    if machine is not None:
        m = tmp_path / "machine.toml"
        m.write_text(machine)
        extra = ["--machine", m]
    code, out, err = cli(capsys, "optimize", cl, *extra, *outs.args())
    loc = where(cl, line, col)
    assert_refused(code, err, loc, *phrases)
    assert out == ""
    outs.assert_untouched()
    assert cl.read_bytes() == data


@pytest.mark.parametrize("case", ["csv-nan", "unreachable-x", "infeasible-path", "csv-latin1", "csv-empty"])
def test_csv_refused_in_a_real_run(tmp_path, case):
    """The same rows through ``python -m laserpose``: no traceback, one line, nothing written."""
    _, data, line, col, phrases, machine = next(c for c in CSV_REFUSED if c[0] == case)
    cl = tmp_path / "part.csv"
    cl.write_bytes(data)
    o = Outputs(tmp_path)
    extra = []
    if machine is not None:
        (tmp_path / "machine.toml").write_text(machine)
        extra = ["--machine", tmp_path / "machine.toml"]
    r = run_py("optimize", cl, *extra, *o.args())
    assert_refused(r.returncode, r.stderr, where(cl, line, col), *phrases)
    o.assert_untouched()


def test_refused_with_every_method_and_command(capsys, tmp_path, outs):
    """A bad number is refused by ``optimize --method local`` and ``compare`` alike."""
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n2010,1200,1o0,0.1,0,0.995\n")
    code, _, err = cli(capsys, "optimize", cl, "--method", "local", *outs.args())
    assert_refused(code, err, where(cl, 2, 3), "not a number")
    code, out, err = cli(capsys, "compare", cl)
    assert_refused(code, err, where(cl, 2, 3), "not a number")
    assert out == ""
    outs.assert_untouched()


def test_local_infeasible_is_refused(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n{P1}\n{ROT}\n")
    m = tmp_path / "machine.toml"
    m.write_text(MACHINE_WEAK)
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "local", *outs.args())
    assert_refused(code, err, where(cl, 3), "local", "no feasible")
    outs.assert_untouched()


# M_Cmax/k_EC = 1.39 rad/s: no 360 deg swing on a short step (the paper's model, where local swings)
MACHINE_C_SLOW = toml_with(torque_c_max_nm="2.5") + "\n[cut]\nallow_swings = true\n"


def helix_csv(wind_deg: float) -> str:
    """A helix whose tool axis (30 deg tilt) winds ``wind_deg`` from azimuth 0, 5 deg a point."""
    rows = []
    for q in range(int(wind_deg / 5) + 1):
        a = math.radians(5.0 * q)
        rows.append(f"{2000 + 200 * math.cos(a)!r},{1200 + 200 * math.sin(a)!r},{q * 0.5!r},"
                    f"{0.5 * math.cos(a)!r},{0.5 * math.sin(a)!r},{math.sqrt(0.75)!r}")
    return "\n".join(rows) + "\n"


# case: `no-sequence-with-reconfigurations`
def test_no_sequence_even_with_reconfigurations(capsys, tmp_path, outs):
    """SPEC 9: B limits [5, 135] deg forbid the vertical re-pose, so an 800 deg winding (C range
    720 deg) has no admissible sequence even with reconfigurations; both methods refuse it naming
    the contour and a CL line; --allow-swings (the paper's model) runs it."""
    cl = tmp_path / "helix.csv"
    cl.write_text(helix_csv(800.0))
    m = tmp_path / "machine.toml"
    m.write_text(toml_with(b_deg="[5.0, 135.0]"))
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    line = int(re.search(r"helix\.csv:(\d+):", err).group(1))
    assert_refused(code, err, where(cl, line), "global: no admissible, feasible candidate sequence in contour '0'",
                   "even with reconfigurations: stopped by the C limits [-360, 360] deg", "last CL line reached",
                   "where the last candidate was lost", f"the one pose that reaches line {line - 1}",
                   "leaves the C limits [-360, 360] deg on the way", "C would reach 365 deg")
    # SPEC 10a: the limit alone, no swing, no torque. C winds 5 deg a point; the pose that starts at
    # C = -360 deg (line 1) is the one that lasts: 720 deg later (line 1 + 720 / 5) it stands at +360
    assert "swing with the laser on (" not in err and "torque" not in err.split("(--allow-swings")[0]
    assert line == 1 + 720 // 5 + 1, line
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "local", *outs.args())
    line = int(re.search(r"helix\.csv:(\d+):", err).group(1))
    assert_refused(code, err, where(cl, line), "local: no admissible, feasible step in contour '0'",
                   "stopped by the C limits [-360, 360] deg", f"from the pose the baseline chose at line {line - 1}")
    outs.assert_untouched()
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--allow-swings")
    assert code == 0, err


def _axes_csv(rows) -> str:
    return "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)


# case: `no-sequence-travel`
def test_no_sequence_stopped_by_the_travel(capsys, tmp_path, outs):
    """SPEC 10a: both ends inside the Z travel, the path between them not. The tool axis turns from
    60 deg tilt at azimuth 0 to 60 deg at azimuth 120 at a tip 500 mm up: the pivot's Z is
    tip + L2 a_z, 900 mm at the ends, and the slerp's middle axis (a0 + a1) / |a0 + a1| stands
    higher. Every pose that reaches line 2 leaves the Z travel on the way; the message names the Z
    travel and how far it is left (computed here from the axes alone), no swing and no torque."""
    s = math.sin(math.radians(60.0))
    a0 = np.array([s, 0.0, 0.5])
    a1 = np.array([s * math.cos(math.radians(120.0)), s * math.sin(math.radians(120.0)), 0.5])
    cl = tmp_path / "bulge.csv"
    cl.write_text(_axes_csv([[2000, 1200, 500, *a0], [2010, 1200, 500, *a0], [2020, 1200, 500, *a1]]))
    mid = (a0 + a1) / np.linalg.norm(a0 + a1)
    z_top = 500.0 + ESAMO.l2_mm * mid[2]          # 1104.7 > 1000; the ends: 500 + 800 * 0.5 = 900
    assert 500.0 + ESAMO.l2_mm * 0.5 <= ESAMO.z_mm[1] < z_top
    code, _, err = cli(capsys, "optimize", cl, *outs.args())
    assert_refused(code, err, where(cl, 3), "global: no admissible, feasible candidate sequence in contour '0'",
                   "stopped by the Z travel [0, 1000] mm", "from the 5 poses that reach line 2",
                   "5 leave the Z travel [0, 1000] mm on the way", f"the pivot would reach Z = {z_top:.6g} mm")
    assert "swing with the laser on" not in err and "torque" not in err
    outs.assert_untouched()


# case: `no-sequence-swing`
def test_no_sequence_stopped_by_a_swing(capsys, tmp_path, outs):
    """SPEC 10a, 9: the tool axis crosses the pole 1e-9 rad beside it (5.7 deg tilt to +X, then to
    -X). With ``singular_tol_deg = 0`` no stretch of the path is singular, and following it turns C
    by half a turn in an instant: every step into line 3 is a swing with the laser on, which the
    message names (no limit, no torque); with the default 0.001 deg the crossing is a singular
    stretch and the file runs, as it does with --allow-swings."""
    k = math.sqrt(1.0 - 0.01)
    cl = tmp_path / "pole.csv"
    cl.write_text(_axes_csv([[1990, 1200, 100, 0.1, 0.0, k], [2000, 1200, 100, 0.1, 1e-9, k],
                             [2010, 1200, 100, -0.1, 1e-9, k]]))
    m = tmp_path / "machine.toml"
    m.write_text(toml_with(singular_tol_deg="0.0"))
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    assert_refused(code, err, where(cl, 3), "global: no admissible, feasible candidate sequence in contour '0'",
                   "stopped by a swing with the laser on", "from the 4 poses that reach line 2",
                   "4 need a swing with the laser on", "the tool axis turns C by more than 5 deg")
    assert "limits" not in err.split("(--allow-swings")[0] and "travel" not in err and "torque" not in err
    outs.assert_untouched()
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--allow-swings")
    assert code == 0, err
    code, _, err = cli(capsys, "optimize", cl)
    assert code == 0, err


# case: `no-sequence-mixed`
def test_no_sequence_stopped_by_a_limit_and_a_torque(capsys, tmp_path, outs):
    """SPEC 10a: the 90 deg turn of the axis on the spot of ``infeasible-path`` with weak motors,
    swings not admitted (SPEC 9). Of the 5 poses that reach line 2, the one at C = 360 deg would
    wind C to 450 deg, beyond the C limits; the 4 others' tracks reach poses of line 3 at a C motor
    torque below zero. The message names both, each with its numbers, and --method local the
    torque of the pose it chose."""
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n{P1}\n{ROT}\n")
    m = tmp_path / "machine.toml"
    m.write_text(toml_with(torque_b_max_nm="0.1", torque_c_max_nm="0.1"))
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    assert_refused(code, err, where(cl, 3), "stopped by the C motor torque and the C limits [-360, 360] deg",
                   "from the 5 poses that reach line 2", "1 leaves the C limits [-360, 360] deg on the way",
                   "C would reach 450 deg", "of the 4 steps into line 3 along the tracks, 4 need a C motor torque",
                   "the motor allows 3.183")
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "local", *outs.args())
    assert_refused(code, err, where(cl, 3), "local: no admissible, feasible step", "stopped by the C motor torque",
                   "from the pose the baseline chose at line 2")
    outs.assert_untouched()


# case: `no-sequence-local-start`
def test_local_stuck_at_a_contours_start_names_every_start_pose_it_may_take(capsys, tmp_path, outs):
    """SPEC 10a, 9: the 90 deg turn of the axis in the first segment of a contour, with weak motors.
    Stuck there, local's rule takes the contour's start pose again, any of them (line 1: no move
    before it), so the message follows the step from each of the start poses -- as many as the
    inverse kinematics gives within the limits -- and names what ``global`` names: the C limits
    for the pose at C = 360 deg (C would reach 450 deg), the C motor torque for the others."""
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n{ROT}\n")
    m = tmp_path / "machine.toml"
    m.write_text(toml_with(torque_b_max_nm="0.1", torque_c_max_nm="0.1"))
    # P0's axis: 5.74 deg tilt towards +X, the poses (B, C) = (5.74, 0 + 360 k) and (-5.74, 180 + 360 k)
    (clo, chi), (blo, bhi) = ESAMO.c_deg, ESAMO.b_deg
    tilt = math.degrees(math.acos(float(P0.split(",")[5])))
    n = sum(clo <= c0 + 360 * k <= chi for k in range(-3, 4) for c0, b in ((0, tilt), (180, -tilt)) if blo <= b <= bhi)
    assert n == 5, n
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "local", *outs.args())
    assert_refused(code, err, where(cl, 2), "local: no admissible, feasible step in contour '0', even with another "
                   "start pose for the contour", "stopped by the C motor torque and the C limits [-360, 360] deg",
                   f"from the {n} start poses the baseline may take at line 1",
                   "1 leaves the C limits [-360, 360] deg on the way", "C would reach 450 deg",
                   f"of the {n - 1} steps into line 2 along the tracks, {n - 1} need a C motor torque")
    outs.assert_untouched()
    code, _, gerr = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    assert "stopped by the C motor torque and the C limits [-360, 360] deg" in gerr, gerr


def test_local_stuck_where_global_is_not(capsys, tmp_path, outs):
    """SPEC 4: on the demo loop the local baseline runs into the C limit and needs a swing that is
    infeasible here; ``compare`` shows local as infeasible and goes on (exit 0), ``--method local``
    is refused naming the line, ``global`` succeeds. SPEC 10a: under its table ``compare`` says
    what stopped local, word for word the error of ``--method local``: the C motor torque, whose
    limit M_max / k_E (2.5 N m over the preset's k_E,C) the message states."""
    cl = tmp_path / "demo.csv"
    cl.write_text(demo_csv_text())
    m = tmp_path / "machine.toml"
    m.write_text(MACHINE_C_SLOW)
    code, out, err = cli(capsys, "compare", cl, "--machine", m)
    assert code == 0, err
    assert re.search(r"infeasible at line \d+", out), out
    line = int(re.search(r"infeasible at line (\d+)", out).group(1))
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "local", *outs.args())
    assert_refused(code, err, where(cl, line), "local", "stopped by the C motor torque",
                   f"the motor allows {math.degrees(2.5 / ESAMO.k_e_c_nms):.4g}")
    outs.assert_untouched()
    said = err.strip().split("error: ", 1)[1]
    assert said.startswith(f"{cl}:{line}: local: ") and said in out.splitlines(), (said, out)
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "global")
    assert code == 0, err


def test_local_stuck_message_is_true(capsys, tmp_path):
    cl = tmp_path / "demo.csv"
    cl.write_text(demo_csv_text())
    m = tmp_path / "machine.toml"
    m.write_text(MACHINE_C_SLOW)
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--method", "local")
    assert code == 2
    assert "every pose sequence" not in err, err


# --- huge and overflowing numbers in the CSV reader ----------------------------------------------

def test_csv_overflowing_number_is_refused(capsys, tmp_path, outs):
    m = tmp_path / "free.toml"
    m.write_text(toml_without("x_mm"))
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n1e400,1200,100,0.1,0,0.995\n")
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    assert_refused(code, err, where(cl, 2, 1), "x", "finite")
    outs.assert_untouched()


def test_csv_huge_axis_gives_one_line(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n2010,1200,100,1e200,1e200,1e200\n")
    r = run_py("optimize", cl, *outs.args())
    assert_refused(r.returncode, r.stderr, where(cl, 2), "tool axis length")
    outs.assert_untouched()


@pytest.mark.parametrize("machine", ["esamo-2545", "no-travel-limits"])
def test_huge_coordinates(tmp_path, machine):
    """x = 1e160 mm: refused naming the line (exit 2, one line on stderr), or handled (exit 0)."""
    if machine == "no-travel-limits":
        m = tmp_path / "free.toml"
        m.write_text(toml_without("x_mm"))
        machine = str(m)
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n1e160,1200,100,0.1,0,0.995\n")
    o = Outputs(tmp_path)
    r = run_py("optimize", cl, "--machine", machine, *o.args())
    assert r.returncode in (0, 2), r.stderr
    if r.returncode == 2:
        assert_refused(r.returncode, r.stderr, where(cl, 2))
        o.assert_untouched()
    else:
        assert r.stderr == ""


def test_csv_form_feed_in_comment(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(f"# made by CAM\x0c page 2\n{P0}\n{P1}\n")
    code, out, err = cli(capsys, "optimize", cl, *outs.args())
    assert code == 0, err


def test_csv_line_numbers_count_newlines_only(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(f"# note\u2028# more\n{P0}\n2010,1200,1o0,0.1,0,0.995\n", encoding="utf-8")
    code, _, err = cli(capsys, "optimize", cl, *outs.args())
    assert_refused(code, err, where(cl, 3, 3), "not a number")


def test_csv_message_wording(capsys, tmp_path):
    """The column-count message is one clear sentence."""
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n2010,1200,100,0.1,0\n")
    code, _, err = cli(capsys, "optimize", cl)
    assert code == 2
    assert "the a line" not in err, f"garbled message: {err!r} (clcsv.parse_cl_csv: 'the {{what}}')"


def test_singular_point_next_to_unreachable_one(capsys, tmp_path, outs):
    """A vertical (singular) point takes its C values from its neighbours; when the neighbour is
    unreachable, the message names that neighbour's line and its limit (X travel)."""
    cl = tmp_path / "part.csv"
    cl.write_text("2000,1200,100,0,0,1\n-9000,1200,100,0.1,0,0.995\n")
    code, _, err = cli(capsys, "optimize", cl, *outs.args())
    assert_refused(code, err, where(cl, 2), "X travel")
    outs.assert_untouched()


# ----------------------------------------------------------------------------------------------
# Files that cannot be read, outputs that cannot be written

def test_cl_file_missing(capsys, tmp_path, outs):
    cl = tmp_path / "no-such.csv"
    code, _, err = cli(capsys, "optimize", cl, *outs.args())
    assert_refused(code, err, where(cl), "not found")
    outs.assert_untouched()


def test_cl_file_is_a_directory(capsys, tmp_path, outs):
    d = tmp_path / "folder.csv"
    d.mkdir()
    code, _, err = cli(capsys, "optimize", d, *outs.args())
    assert_refused(code, err, where(d), "directory")
    outs.assert_untouched()


def test_cl_file_no_permission(tmp_path):
    prefix = as_unprivileged()
    cl = tmp_path / "secret.csv"
    cl.write_text(GOOD_CSV)
    cl.chmod(0)
    os.chmod(tmp_path, 0o755)
    o = Outputs(tmp_path)
    os.chmod(o.nc, 0o666)
    try:
        r = run_py("optimize", cl, *o.args(), prefix=prefix)
    finally:
        cl.chmod(0o644)
    assert_refused(r.returncode, r.stderr, where(cl), "permission")
    o.assert_untouched()


def test_machine_file_no_permission(tmp_path):
    prefix = as_unprivileged()
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_text(PRESET_TOML)
    m.chmod(0)
    try:
        r = run_py("optimize", cl, "--machine", m, prefix=prefix)
    finally:
        m.chmod(0o644)
    assert_refused(r.returncode, r.stderr, where(m), "permission")


def test_output_folder_not_writable(tmp_path):
    prefix = as_unprivileged()
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        r = run_py("optimize", cl, "--nc", ro / "out.ngc", prefix=prefix)
    finally:
        ro.chmod(0o755)
    assert_refused(r.returncode, r.stderr, where(ro / "out.ngc"))
    assert os.listdir(ro) == []


@pytest.mark.parametrize("limit", [200_000, 500_000], ids=["first-output-fails", "second-output-fails"])
def test_output_write_fails(tmp_path, limit):
    """A write that fails half-way (RLIMIT_FSIZE: EFBIG, as a full disk gives ENOSPC): exit 2 naming
    the output, nothing moved into place, no temporary file left (the NC program of 5001 points is
    about 340 kB, the axes CSV about 730 kB)."""
    import resource
    cl = tmp_path / "mid.csv"
    cl.write_text(demo_csv_text(5000))
    o = Outputs(tmp_path)

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    # the same run without the limit first: a kernel compiled for the first time in the limited
    # run could not write its cache file (numba's own write, not an output's)
    warm = tmp_path / "warm"
    warm.mkdir()
    w = subprocess.run([sys.executable, "-m", "laserpose", "optimize", str(cl), "--nc", str(warm / "a.ngc"),
                        "--axes-csv", str(warm / "a.csv")], capture_output=True, text=True, env=env, timeout=600)
    assert w.returncode == 0, w.stderr
    r = subprocess.run([sys.executable, "-m", "laserpose", "optimize", str(cl), *map(str, o.args())],
                       capture_output=True, text=True, preexec_fn=small_files, env=env, timeout=120)
    failed = o.nc if limit < 300_000 else o.csv
    assert_refused(r.returncode, r.stderr, where(failed), "cannot write the output")
    o.assert_untouched()


def test_written_program_failing_verification_moves_nothing(capsys, tmp_path, monkeypatch):
    """An NC program that does not reproduce the CL data (an internal fault, simulated here by
    moving one block's X by 0.01 mm) is refused with exit 3 naming its line; its temporary file,
    already being written while it is verified, is removed; no output is moved into place."""
    from laserpose.api import Optimization
    cl = tmp_path / "part.csv"
    cl.write_text(demo_csv_text(200))
    o = Outputs(tmp_path)
    good = Optimization.nc_unchecked

    def nudged(self):
        lines = bytes(good(self)).split(b"\n")
        k = next(i for i, t in enumerate(lines) if t.startswith(b"G1 X"))
        x = float(lines[k].split(b" ")[1][1:])
        lines[k] = lines[k].replace(b"X%.4f" % x, b"X%.4f" % (x + 0.01), 1)
        return b"\n".join(lines)

    monkeypatch.setattr(Optimization, "nc_unchecked", nudged)
    code, out, err = cli(capsys, "optimize", cl, *o.args())
    assert code == 3, err
    assert "fails verification" in err and "line" in err and "Traceback" not in err
    o.assert_untouched()


def test_output_in_missing_folder(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    bad = tmp_path / "no-such-folder" / "out.ngc"
    code, _, err = cli(capsys, "optimize", cl, *outs.args()[:2], "--axes-csv", bad)
    assert_refused(code, err, where(bad), "folder does not exist")
    assert not bad.parent.exists()
    assert outs.nc.read_bytes() == KEEP
    assert temp_files(outs.folder) == []


def test_output_is_a_directory(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    code, _, err = cli(capsys, "optimize", cl, "--nc", outs.folder)
    assert_refused(code, err, where(outs.folder), "directory")
    outs.assert_untouched()


@pytest.mark.parametrize("how", ["same-path", "other-spelling", "symlink", "hardlink"])
def test_output_would_overwrite_input(capsys, tmp_path, monkeypatch, how):
    monkeypatch.chdir(tmp_path)
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    if how == "same-path":
        out = str(cl)
    elif how == "other-spelling":
        (tmp_path / "sub").mkdir()
        out = "sub/../part.csv"
    elif how == "symlink":
        os.symlink(cl, tmp_path / "link.ngc")
        out = "link.ngc"
    else:
        os.link(cl, tmp_path / "hard.ngc")
        out = "hard.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--nc", out)
    assert_refused(code, err, where(out), "overwrite the input")
    assert cl.read_text() == GOOD_CSV
    assert temp_files(tmp_path) == []


def test_output_would_overwrite_machine_file(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_text(PRESET_TOML)
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", m)
    assert m.read_text() == PRESET_TOML, "the machine file was overwritten"
    assert_refused(code, err, where(m), "overwrite")


def test_two_outputs_same_file(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    code, _, err = cli(capsys, "optimize", cl, "--nc", outs.nc, "--axes-csv", outs.folder / "." / "out.ngc")
    assert_refused(code, err, None, "same file")
    outs.assert_untouched()


def test_demo_out_in_missing_folder(capsys, tmp_path):
    out = tmp_path / "a" / "b"
    code, _, err = cli(capsys, "demo", "--out", out)
    assert_refused(code, err, where(out), "does not exist")
    assert not (tmp_path / "a").exists()


def test_demo_out_is_a_file(capsys, tmp_path):
    out = tmp_path / "demo"
    out.write_bytes(KEEP)
    code, _, err = cli(capsys, "demo", "--out", out)
    assert_refused(code, err, where(out), "not a folder")
    assert out.read_bytes() == KEEP


def test_output_mode_follows_umask(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    old = os.umask(0o022)
    try:
        code, _, err = cli(capsys, "optimize", cl, "--nc", tmp_path / "out.ngc")
    finally:
        os.umask(old)
    assert code == 0, err
    assert (tmp_path / "out.ngc").stat().st_mode & 0o777 == 0o644


def test_success_replaces_an_existing_output(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    code, out, err = cli(capsys, "optimize", cl, *outs.args())
    assert code == 0, err
    assert err == ""
    assert outs.nc.read_bytes() != KEEP
    # the descent from the clearance, the two segments (their blocks) and the retract (issue 10)
    s = json.loads(outs.json.read_text())
    assert outs.nc.read_text().count("\nG1 ") == 2 + 2 + s["inserted_blocks"]
    assert outs.csv.exists() and outs.json.exists()
    assert temp_files(outs.folder) == []


# ----------------------------------------------------------------------------------------------
# Machine files: (id, TOML text, key, phrases)

MACHINE_REFUSED = [
    ("machine-not-toml", PRESET_TOML + "\n[[[\n", None, ["not valid TOML"]),
    ("machine-empty", "", "kinematics.type", ["missing"]),
    ("machine-unknown-top-key", "colour = 'red'\n" + PRESET_TOML, "colour", ["unknown key"]),
    ("machine-unknown-table", PRESET_TOML + "\n[spindle]\nrpm = 1\n", "spindle", ["unknown key"]),
    ("machine-unknown-key", PRESET_TOML.replace("l2_mm = 800.0", "l2_mm = 800.0\nl3_mm = 5.0"),
     "kinematics.l3_mm", ["unknown key"]),
    ("machine-missing-key", toml_without("l2_mm"), "kinematics.l2_mm", ["missing"]),
    ("machine-missing-table", PRESET_TOML.split("[dynamics]")[0], "dynamics.feed_mm_min", ["missing"]),
    ("machine-not-a-table", "kinematics = 3\n" + re.sub(r"(?s)\[kinematics\].*?(?=\[limits\])", "", PRESET_TOML),
     "kinematics", ["table"]),
    ("machine-string-for-number", toml_with(l1_mm='"300"'), "kinematics.l1_mm", ["number", "str"]),
    ("machine-bool-for-number", toml_with(feed_mm_min="true"), "dynamics.feed_mm_min", ["number", "bool"]),
    ("machine-date-for-number", toml_with(l1_mm="1979-05-27"), "kinematics.l1_mm", ["number"]),
    ("machine-nan", toml_with(l1_mm="nan"), "kinematics.l1_mm", ["finite"]),
    ("machine-inf", toml_with(inertia_b_kgm2="inf"), "dynamics.inertia_b_kgm2", ["finite"]),
    ("machine-limit-inf", toml_with(x_mm="[-inf, 4500.0]"), "limits.x_mm", ["finite"]),
    ("machine-min-above-max", toml_with(x_mm="[4500.0, 0.0]"), "limits.x_mm", ["greater than max"]),
    ("machine-c-min-above-max", toml_with(c_deg="[10.0, -10.0]"), "limits.c_deg", ["greater than max"]),
    ("machine-range-one-value", toml_with(y_mm="[0.0]"), "limits.y_mm", ["two numbers"]),
    ("machine-range-not-numbers", toml_with(z_mm='["a", 1.0]'), "limits.z_mm", ["numbers"]),
    ("machine-range-bool", toml_with(z_mm='[false, 1.0]'), "limits.z_mm", ["numbers"]),
    ("machine-b-at-180", toml_with(b_deg="[-180.0, 135.0]"), "limits.b_deg", ["(-180, 180)"]),
    ("machine-b-above-180", toml_with(b_deg="[-135.0, 200.0]"), "limits.b_deg", ["(-180, 180)"]),
    ("machine-kinematics-type", toml_with(type='"table-ac"'), "kinematics.type", ["head-bc"]),
    ("machine-name-not-string", toml_with(name="5"), "name", ["string"]),
    ("machine-feed-zero", toml_with(feed_mm_min="0"), "dynamics.feed_mm_min", ["positive"]),
    ("machine-feed-negative", toml_with(feed_mm_min="-18000.0"), "dynamics.feed_mm_min", ["positive"]),
    ("machine-rapid-zero", PRESET_TOML.replace("[dynamics]\n", "[dynamics]\nrapid_mm_min = 0.0\n"),
     "dynamics.rapid_mm_min", ["positive"]),
    ("machine-kdl-zero", toml_with(k_dl_mm_per_rad="0.0"), "dynamics.k_dl_mm_per_rad", ["positive"]),
    ("machine-inertia-b-zero", toml_with(inertia_b_kgm2="0.0"), "dynamics.inertia_b_kgm2", ["positive"]),
    ("machine-inertia-c-negative", toml_with(inertia_c_kgm2="-0.4"), "dynamics.inertia_c_kgm2", ["positive"]),
    ("machine-torque-b-zero", toml_with(torque_b_max_nm="0"), "dynamics.torque_b_max_nm", ["positive"]),
    ("machine-torque-c-negative", toml_with(torque_c_max_nm="-18.0"), "dynamics.torque_c_max_nm", ["positive"]),
    ("machine-ke-b-zero", toml_with(k_e_b_nms="0.0"), "dynamics.k_e_b_nms", ["positive"]),
    ("machine-ke-c-negative", toml_with(k_e_c_nms="-1.8"), "dynamics.k_e_c_nms", ["positive"]),
    ("machine-mass-negative", toml_with(mass_b_kg="-6.0"), "dynamics.mass_b_kg", ["negative"]),
    ("machine-singular-tol-negative", toml_with(singular_tol_deg="-0.001"), "kinematics.singular_tol_deg",
     ["negative"]),
    ("machine-nc-unknown-key", PRESET_TOML + "\n[nc]\npower = 3\n", "nc.power", ["unknown key"]),
    ("machine-nc-dialect", PRESET_TOML + '\n[nc]\ndialect = "fanuc"\n', "nc.dialect", ["dialect"]),
    ("machine-nc-dwell-negative", PRESET_TOML + "\n[nc]\npierce_dwell_s = -1.0\n", "nc.pierce_dwell_s",
     ["negative"]),
    ("machine-nc-retract-negative", PRESET_TOML + "\n[nc]\nretract_mm = -2\n", "nc.retract_mm", ["negative"]),
    ("machine-nc-laser-two-lines", PRESET_TOML + '\n[nc]\nlaser_on = "M3\\nM5"\n', "nc.laser_on", ["one line"]),
    ("machine-nc-laser-not-string", PRESET_TOML + "\n[nc]\nlaser_off = 5\n", "nc.laser_off", ["string"]),
    ("machine-cut-unknown-key", PRESET_TOML + "\n[cut]\nkerf_mm = 0.2\n", "cut.kerf_mm", ["unknown key"]),
    ("machine-cut-tip-tol-zero", PRESET_TOML + "\n[cut]\ntip_tol_mm = 0\n", "cut.tip_tol_mm", ["positive"]),
    ("machine-cut-axis-tol-negative", PRESET_TOML + "\n[cut]\naxis_tol_deg = -0.05\n", "cut.axis_tol_deg",
     ["positive"]),
    ("machine-cut-tol-string", PRESET_TOML + '\n[cut]\ntip_tol_mm = "0.01"\n', "cut.tip_tol_mm", ["number"]),
    ("machine-b-direction", PRESET_TOML.replace("l2_mm = 800.0", "l2_mm = 800.0\nb_direction = 2"),
     "kinematics.b_direction", ["1 or -1"]),
    ("machine-c-direction-float", PRESET_TOML.replace("l2_mm = 800.0", "l2_mm = 800.0\nc_direction = -1.0"),
     "kinematics.c_direction", ["integer"]),
    ("machine-nc-output", PRESET_TOML + '\n[nc]\noutput = "pivot"\n', "nc.output", ["unknown output"]),
    ("machine-nc-tool-negative", PRESET_TOML + "\n[nc]\ntool = -1\n", "nc.tool", ["negative"]),
    ("machine-nc-tool-float", PRESET_TOML + "\n[nc]\ntool = 1.5\n", "nc.tool", ["integer"]),
    ("machine-nc-tcp-on-two-lines", PRESET_TOML + '\n[nc]\ntcp_on = "TRAORI\\nM30"\n', "nc.tcp_on",
     ["one line"]),
    ("machine-nc-clearance-negative", PRESET_TOML + "\n[nc]\nclearance_mm = -5\n", "nc.clearance_mm",
     ["negative"]),
    ("machine-nc-park-four", PRESET_TOML + "\n[nc]\npark = [0, 0, 900, 0]\n", "nc.park", ["five numbers"]),
    ("machine-nc-park-nan", PRESET_TOML + "\n[nc]\npark = [0, 0, nan, 0, 0]\n", "nc.park", ["finite"]),
    ("machine-cut-allow-swings-not-bool", PRESET_TOML + "\n[cut]\nallow_swings = 1\n", "cut.allow_swings",
     ["true or false"]),
    ("machine-cut-reconfigure-zero", PRESET_TOML + "\n[cut]\nreconfigure_mm = 0.0\n", "cut.reconfigure_mm",
     ["positive"]),
    ("machine-cut-cone-negative", PRESET_TOML + "\n[cut]\ncone_deg = -0.5\n", "cut.cone_deg", ["negative"]),
    ("machine-cut-cone-too-large", PRESET_TOML + "\n[cut]\ncone_deg = 6\n", "cut.cone_deg",
     ["out of range", "at most 5 degrees"]),
]


@pytest.mark.parametrize("case, text, key, phrases", MACHINE_REFUSED, ids=[c[0] for c in MACHINE_REFUSED])
def test_machine_refused(capsys, tmp_path, outs, case, text, key, phrases):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_text(text)
    code, out, err = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    loc = where(m) + (re.escape(f"key '{key}': ") if key else "")
    assert_refused(code, err, loc, *phrases)
    outs.assert_untouched()


def test_machine_toml_error_names_line(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_text(PRESET_TOML.replace("l1_mm = 300.0", "l1_mm = = 300.0"))
    code, _, err = cli(capsys, "optimize", cl, "--machine", m)
    line = PRESET_TOML.splitlines().index("l1_mm = 300.0") + 1
    assert_refused(code, err, where(m), f"line {line}")


def test_machine_integers_accepted(capsys, tmp_path):
    """SPEC 5: integers are accepted where floats are written."""
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_text(toml_with(l1_mm="300", feed_mm_min="18000", x_mm="[0, 4500]"))
    code, out1, err = cli(capsys, "optimize", cl, "--machine", m)
    assert code == 0, err
    code, out2, err = cli(capsys, "optimize", cl)
    assert out1 == out2


def test_machine_file_missing(capsys, tmp_path, outs):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "nope.toml"
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, *outs.args())
    assert_refused(code, err, where(m), "not found", "esamo-2545")
    outs.assert_untouched()


def test_machine_unknown_preset(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    code, _, err = cli(capsys, "optimize", cl, "--machine", "esamo-9999")
    assert_refused(code, err, where("esamo-9999"), "not found", "esamo-2545")


def test_machine_file_is_a_directory(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    code, _, err = cli(capsys, "optimize", cl, "--machine", tmp_path)
    assert_refused(code, err, where(tmp_path), "directory")


def test_machine_file_latin1(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_bytes(PRESET_TOML.replace('name = "ESAMO-2545"', 'name = "Schwei\xdfanlage"').encode("latin-1"))
    code, _, err = cli(capsys, "optimize", cl, "--machine", m)
    line = PRESET_TOML.splitlines().index('name = "ESAMO-2545"') + 1
    assert_refused(code, err, where(m, line, 15), "not UTF-8")


@pytest.mark.parametrize("span", ["[-1e7, 1e7]", "[-1e12, 1e12]"])
def test_machine_huge_c_range(tmp_path, span):
    """A C range of millions of turns: handled or refused naming limits.c_deg, never exit 1."""
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    m = tmp_path / "machine.toml"
    m.write_text(toml_with(c_deg=span))
    r = run_py("optimize", cl, "--machine", m)
    assert r.returncode in (0, 2), r.stderr
    if r.returncode == 2:
        assert_refused(r.returncode, r.stderr, where(m), "c_deg")


# ----------------------------------------------------------------------------------------------
# Command-line usage: argparse exits 2 (SystemExit) with the usage and one error line

USAGE_REFUSED = [
    ("cli-unknown-option", ["optimize", "{cl}", "--bogus"], "--bogus"),
    ("cli-bad-method", ["optimize", "{cl}", "--method", "best"], "--method"),
    ("cli-bad-kinetic", ["optimize", "{cl}", "--kinetic", "total"], "--kinetic"),
    ("cli-bad-feed", ["optimize", "{cl}", "--feed", "fast"], "--feed"),
    ("cli-bad-format", ["optimize", "{cl}", "--format", "dxf"], "--format"),
    ("cli-bad-dialect", ["optimize", "{cl}", "--dialect", "fanuc"], "--dialect"),
    ("cli-bad-rapid", ["optimize", "{cl}", "--rapid", "g2"], "--rapid"),
    ("cli-bad-output", ["optimize", "{cl}", "--output", "pivot"], "--output"),
    ("cli-option-without-value", ["optimize", "{cl}", "--nc"], "--nc"),
    ("cli-unknown-command", ["frobnicate", "{cl}"], "frobnicate"),
    ("cli-no-command", [], "COMMAND"),
    ("cli-no-cl-file", ["optimize"], "cl_file"),
    ("cli-option-of-other-command", ["compare", "{cl}", "--nc", "x.ngc"], "--nc"),
]


@pytest.mark.parametrize("case, argv, named", USAGE_REFUSED, ids=[c[0] for c in USAGE_REFUSED])
def test_usage_refused(capsys, tmp_path, outs, case, argv, named):
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    argv = [a.format(cl=cl) for a in argv] + (outs.args() if argv[:1] == ["optimize"] and "--nc" not in argv
                                               else [])
    code, out, err = cli(capsys, *argv)
    assert code == 2
    assert "Traceback" not in err
    last = err.splitlines()[-1]
    assert re.match(r"laserpose( \w+)?: error: ", last), err
    assert named in last, err
    assert err.startswith("usage: ")
    outs.assert_untouched()


# case: `cli-tip-tol-zero` `cli-axis-tol-nan` `verify-tip-tol-negative`
# case: `cli-tip-tol-too-large` `verify-axis-tol-too-large`
# case: `cli-cone-negative` `verify-cone-too-large`
POSITIVE = "a finite number > 0"
BETWEEN_REFUSED = [
    ("cli-tip-tol-zero", ["optimize", "{cl}", "--tip-tol", "0"], "--tip-tol", POSITIVE),
    ("cli-axis-tol-nan", ["demo", "--out", "{dir}", "--axis-tol", "nan"], "--axis-tol", POSITIVE),
    ("verify-tip-tol-negative", ["verify", "{nc}", "{cl}", "--tip-tol", "-0.01"], "--tip-tol", POSITIVE),
    # the options obey the bounds of the machine file's [cut] keys (<= 1 mm, <= 1 deg)
    ("cli-tip-tol-too-large", ["optimize", "{cl}", "--tip-tol", "5"], "--tip-tol", "at most 1 (a tip more than 1 mm"),
    ("verify-axis-tol-too-large", ["verify", "{nc}", "{cl}", "--axis-tol", "90"], "--axis-tol",
     "at most 1 (a beam more than 1 degree"),
    # SPEC 12: 0 <= delta <= 5
    ("cli-cone-negative", ["compare", "{cl}", "--cone", "-1"], "--cone", "a finite number >= 0"),
    ("verify-cone-too-large", ["verify", "{nc}", "{cl}", "--cone", "6"], "--cone", "at most 5 (SPEC 12"),
]


@pytest.mark.parametrize("case, argv, named, phrase", BETWEEN_REFUSED, ids=[c[0] for c in BETWEEN_REFUSED])
def test_between_tolerances_refused(capsys, tmp_path, outs, case, argv, named, phrase):
    """SPEC 9's tolerances must be finite, > 0 and at most the [cut] keys' bounds: one line naming the
    option, exit 2, nothing written."""
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    nc = tmp_path / "p.ngc"
    nc.write_bytes(KEEP)
    argv = [a.format(cl=cl, dir=tmp_path / "demo", nc=nc) for a in argv]
    argv += outs.args() if argv[0] == "optimize" else []
    code, out, err = cli(capsys, *argv)
    assert_refused(code, err, "", f"{named} must be {phrase}")
    outs.assert_untouched()
    assert not (tmp_path / "demo").exists() and nc.read_bytes() == KEEP


def test_usage_refused_in_a_real_run(tmp_path):
    r = run_py("optimize", tmp_path / "x.csv", "--method", "best")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert "--method" in r.stderr.splitlines()[-1]


def test_format_option_forces_reader(capsys, tmp_path):
    """``--format apt`` reads a .csv name as APT (and refuses CSV text as APT, naming the line)."""
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    code, _, err = cli(capsys, "optimize", cl, "--format", "apt")
    assert_refused(code, err, where(cl, 1), "statement")


# ----------------------------------------------------------------------------------------------
# Accepted CSV edge cases

def optimize_files(capsys, tmp_path, text_or_bytes, name="part.csv", extra=()):
    cl = tmp_path / name
    if isinstance(text_or_bytes, bytes):
        cl.write_bytes(text_or_bytes)
    else:
        cl.write_text(text_or_bytes)
    d = tmp_path / (name + ".out")
    d.mkdir()
    code, out, err = cli(capsys, "optimize", cl, "--nc", d / "o.ngc", "--axes-csv", d / "a.csv",
                         "--summary-json", d / "s.json", *extra)
    assert code == 0, err
    assert temp_files(d) == []
    return (read_axes(d / "a.csv"), (d / "o.ngc").read_text(), json.loads((d / "s.json").read_text()), err)


def test_accept_one_point(capsys, tmp_path):
    ax, nc, s, err = optimize_files(capsys, tmp_path, f"{P0}\n")
    assert err == ""
    assert len(ax["index"]) == 1
    assert ax["energy_j"][0] == 0.0 and ax["segment_time_s"][0] == 0.0
    assert s["points"] == 1 and s["total_energy_j"] == 0.0 and s["cycle_time_s"] == 0.0
    assert s["max_step_b_deg"] == 0.0 and s["max_step_c_deg"] == 0.0 and s["swings"] == 0
    # one point: the G0 above it at the clearance, the G1 descent, the G1 retract (issue 10)
    assert len(g1_blocks(nc)) == 2 and g1_blocks(nc)[1].endswith("(retract to clearance)")
    assert sum(ln.startswith("G0 ") for ln in nc.splitlines()) == 1


def test_accept_axis_off_unit_length_within_tolerance(capsys, tmp_path):
    text = ("2000,1200,100,0.1,0,0.99498743710662\n"
            "2010,1200,100,0.1001,0,0.9959\n"             # length 1.0009
            "2020,1200,100,0,0,0.9991\n"                  # length 0.9991
            "2030,1200,100,0,0,1.001\n")                  # length 1.001: |1.001 - 1| <= 1e-3
    ax, nc, s, _ = optimize_files(capsys, tmp_path, text)
    assert s["normalized_axes"] == 3
    tip, axis = forward(ax["x_mm"], ax["y_mm"], ax["z_mm"], np.radians(ax["b_deg"]), np.radians(ax["c_deg"]),
                        ESAMO.l1_mm, ESAMO.l2_mm)
    raw = np.array([[0.1, 0, 0.99498743710662], [0.1001, 0, 0.9959], [0, 0, 0.9991], [0, 0, 1.001]])
    unit = raw / np.linalg.norm(raw, axis=1)[:, None]
    np.testing.assert_allclose(tip[:, 0], [2000, 2010, 2020, 2030], atol=1e-9)
    np.testing.assert_allclose(axis[:2], unit[:2], atol=1e-12)
    # vertical (singular) axes: within singular_tol_deg of the CL axis
    assert np.all(np.degrees(np.arccos(np.clip(np.sum(axis[2:] * unit[2:], axis=1), -1, 1)))
                  <= ESAMO.singular_tol_deg + 1e-9)


def test_accept_exactly_unit_axes_not_counted(capsys, tmp_path):
    _, _, s, _ = optimize_files(capsys, tmp_path, GOOD_CSV.replace("0.99498743710662", "0.99498743710662"))
    assert s["normalized_axes"] == 0


def _without_header_comments(nc: str) -> list[str]:
    return [ln for ln in motion_and_m_lines(nc)]


def test_accept_repeated_point_in_contour(capsys, tmp_path):
    """A repeat inside a contour: same pose, energy 0, time 0, and the same NC program."""
    ax, nc, s, _ = optimize_files(capsys, tmp_path, f"{P0}\n{P1}\n{P1}\n{P2}\n")
    for col in ("x_mm", "y_mm", "z_mm", "b_deg", "c_deg"):
        assert ax[col][2] == ax[col][1]
    assert ax["energy_j"][2] == 0.0 and ax["segment_time_s"][2] == 0.0
    ax0, nc0, s0, _ = optimize_files(capsys, tmp_path, f"{P0}\n{P1}\n{P2}\n", name="plain.csv")
    assert _without_header_comments(nc) == _without_header_comments(nc0)
    assert s["total_energy_j"] == pytest.approx(s0["total_energy_j"], rel=1e-12, abs=0)
    assert s["cycle_time_s"] == pytest.approx(s0["cycle_time_s"], rel=1e-12, abs=0)
    assert s["points"] == 4


def test_accept_repeated_first_point(capsys, tmp_path):
    ax, nc, s, _ = optimize_files(capsys, tmp_path, f"{P0}\n{P0}\n{P1}\n{P2}\n")
    assert ax["energy_j"][1] == 0.0 and ax["segment_time_s"][1] == 0.0
    ax0, nc0, s0, _ = optimize_files(capsys, tmp_path, f"{P0}\n{P1}\n{P2}\n", name="plain.csv")
    assert _without_header_comments(nc) == _without_header_comments(nc0)


def test_accept_repeated_contour_start_with_retract(capsys, tmp_path):
    """Two contours, the second one's first point repeated, retract_mm > 0: the repeat adds no
    block, no laser switch, no retract or approach."""
    m = tmp_path / "machine.toml"
    m.write_text(PRESET_TOML + "\n[nc]\nretract_mm = 5.0\npierce_dwell_s = 0.5\n")
    rows = ["x,y,z,i,j,k,contour", f"{P0},a", f"{P1},a", f"{P2.replace('2020', '2200')},b",
            f"{P2.replace('2020', '2210')},b"]
    plain = "\n".join(rows) + "\n"
    rep = "\n".join(rows[:4] + rows[3:]) + "\n"
    ax0, nc0, s0, _ = optimize_files(capsys, tmp_path, plain, name="plain.csv", extra=["--machine", m])
    ax, nc, s, _ = optimize_files(capsys, tmp_path, rep, name="rep.csv", extra=["--machine", m])
    assert _without_header_comments(nc) == _without_header_comments(nc0)
    assert ax["energy_j"][3] == 0.0 and ax["segment_time_s"][3] == 0.0
    assert s["total_energy_j"] == pytest.approx(s0["total_energy_j"], rel=1e-12, abs=0)
    assert s["dwell_time_s"] == s0["dwell_time_s"]


def test_accept_rotation_on_the_spot(capsys, tmp_path):
    """The same point twice with different axes: a pure rotation, time k_dl*|dB,dC|/F, one G1 block."""
    ax, nc, s, _ = optimize_files(capsys, tmp_path, f"{P0}\n{P1}\n{ROT}\n")
    tip, axis = forward(ax["x_mm"], ax["y_mm"], ax["z_mm"], np.radians(ax["b_deg"]), np.radians(ax["c_deg"]),
                        ESAMO.l1_mm, ESAMO.l2_mm)
    np.testing.assert_allclose(tip[1], tip[2], atol=1e-9)
    np.testing.assert_allclose(axis[2], [0, 0.1, 0.99498743710662], atol=1e-12)
    db = math.radians(ax["b_deg"][2] - ax["b_deg"][1])
    dc = math.radians(ax["c_deg"][2] - ax["c_deg"][1])
    assert dc != 0.0
    expect_t = ESAMO.k_dl_si * math.hypot(db, dc) / ESAMO.feed_si
    assert ax["segment_time_s"][2] == pytest.approx(expect_t, rel=1e-12)
    assert ax["energy_j"][2] > 0
    # two segments, the descent and the retract (issue 10); in joint mode the turn on the spot
    # is linearised (the pivot swings round the tip), the straight segment is not
    assert len(g1_blocks(nc)) == 2 + 2 + s["inserted_blocks"] and s["inserted_blocks"] > 0
    assert s["max_step_c_deg"] == pytest.approx(abs(math.degrees(dc)), rel=1e-12)


def test_accept_bom_and_crlf(capsys, tmp_path):
    plain = optimize_files(capsys, tmp_path, f"x,y,z,i,j,k\n{GOOD_CSV}", name="plain.csv")
    bom = optimize_files(capsys, tmp_path, b"\xef\xbb\xbf" + f"x,y,z,i,j,k\n{GOOD_CSV}".encode(), name="bom.csv")
    crlf = optimize_files(capsys, tmp_path, f"x,y,z,i,j,k\n{GOOD_CSV}".replace("\n", "\r\n").encode(),
                          name="crlf.csv")
    both = optimize_files(capsys, tmp_path, b"\xef\xbb\xbf" + f"{GOOD_CSV}".replace("\n", "\r\n").encode(),
                          name="both.csv")
    for other in (bom, crlf, both):
        for col in plain[0]:
            np.testing.assert_array_equal(other[0][col], plain[0][col])
        assert _without_header_comments(other[1]) == _without_header_comments(plain[1])


def test_bom_and_crlf_keep_line_numbers(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_bytes(b"\xef\xbb\xbfx,y,z,i,j,k\r\n" + P0.encode() + b"\r\n2010,1200,1o0,0.1,0,0.995\r\n")
    code, _, err = cli(capsys, "optimize", cl)
    assert_refused(code, err, where(cl, 3, 3), "'1o0'")


def test_accept_header_by_name_and_whitespace(capsys, tmp_path):
    text = "note, K , J, I ,Z,y,x,Contour\n" + "".join(
        f"hello,{p.split(',')[5]},{p.split(',')[4]},{p.split(',')[3]},{p.split(',')[2]},{p.split(',')[1]},"
        f"{p.split(',')[0]}, loop \n" for p in (P0, P1, P2))
    ax, _, s, _ = optimize_files(capsys, tmp_path, text, name="named.csv")
    ws = optimize_files(capsys, tmp_path, GOOD_CSV.replace(",", " \t "), name="ws.csv")
    plain = optimize_files(capsys, tmp_path, GOOD_CSV, name="plain.csv")
    for col in ("x_mm", "y_mm", "z_mm", "b_deg", "c_deg", "energy_j"):
        np.testing.assert_array_equal(ax[col], plain[0][col])
        np.testing.assert_array_equal(ws[0][col], plain[0][col])
    assert s["contours"][0]["label"] == "loop"


# ----------------------------------------------------------------------------------------------
# APT CLDATA

APT_REFUSED = [
    ("apt-goto-wrong-count", "GOTO/2000,1200,100,0,0\n", 1, None, ["3 or 6 values", "5"]),
    ("apt-tlaxis-wrong-count", "TLAXIS/0,0\nGOTO/2000,1200,100\n", 1, None, ["TLAXIS", "3 values"]),
    ("apt-malformed-number", "GOTO/2000,1200,100,0,0,1\nGOTO/2010,12o0,100,0,0,1\n", 2, 2, ["y", "not a number"]),
    ("apt-nan", "GOTO/2000,1200,100,0,0,1\nGOTO/2010,1200,NAN,0,0,1\n", 2, 3, ["z", "finite"]),
    ("apt-inf-axis", "TLAXIS/0,0,inf\n", 1, 3, ["k", "finite"]),
    # a bad TLAXIS is named at its own line, not at the GOTO that uses it
    ("apt-zero-axis", "TLAXIS/0,0,0\nGOTO/2000,1200,100\n", 1, None, ["zero tool axis"]),
    ("apt-tlaxis-too-long", "GOTO/2000,1200,100,0,0,1\n$$ tilt\nTLAXIS/0,0,1.01\nGOTO/2010,1200,100\n"
     "GOTO/2020,1200,100\n", 3, None, ["tool axis length 1.01"]),
    ("apt-axis-too-long", "GOTO/2000,1200,100,0,0,1.01\n", 1, None, ["tool axis length"]),
    ("apt-unfinished-continuation", "GOTO/2000,1200,100,0,0,1\nGOTO/2010,1200,$\n", 2, None, ["'$'"]),
    ("apt-unknown-units", "UNITS/FEET\nGOTO/2000,1200,100,0,0,1\n", 1, None, ["UNITS"]),
    ("apt-fedrat-without-value", "FEDRAT/MMPM\nGOTO/2000,1200,100,0,0,1\n", 1, None, ["FEDRAT"]),
    ("apt-no-goto", "$$ only a comment\nPARTNO/TEST\nFINI\n", None, None, ["no GOTO"]),
    ("apt-empty", "", None, None, ["no GOTO"]),
    ("apt-unreadable-statement", "GOTO/2000,1200,100,0,0,1\nGOTO 2010,1200,100\n", 2, None, ["cannot read"]),
    ("apt-unreachable", "GOTO/2000,1200,100,0,0,1\nGOTO/-9000,1200,100,0,0.1,0.995\n", 2, None, ["X travel"]),
]


@pytest.mark.parametrize("case, text, line, col, phrases", APT_REFUSED, ids=[c[0] for c in APT_REFUSED])
def test_apt_refused(capsys, tmp_path, outs, case, text, line, col, phrases):
    cl = tmp_path / "part.apt"
    cl.write_text(text)
    code, out, err = cli(capsys, "optimize", cl, *outs.args())
    assert_refused(code, err, where(cl, line, col), *phrases)
    outs.assert_untouched()


def test_apt_latin1(capsys, tmp_path, outs):
    cl = tmp_path / "part.cls"
    cl.write_bytes(b"PARTNO/TEST\n$$ Geh\xe4use\nGOTO/2000,1200,100,0,0,1\n")
    code, _, err = cli(capsys, "optimize", cl, *outs.args())
    assert_refused(code, err, where(cl, 2, 7), "not UTF-8")
    outs.assert_untouched()


def test_apt_refused_in_a_real_run(tmp_path):
    cl = tmp_path / "part.apt"
    cl.write_text("GOTO/2000,1200,100\nCIRCLE/2000,1190,100,0,0,1,10\nGOTO/2010.02,1190,100\n")
    o = Outputs(tmp_path)
    r = run_py("optimize", cl, *o.args())
    assert_refused(r.returncode, r.stderr, where(cl, 3), "off the circle")
    o.assert_untouched()


APT_GOOD = """\
$$ made by a CAM system
PARTNO/LASERPOSE TEST
UNITS/MM
FEDRAT/18000,MMPM
TLAXIS/0.1,0,0.99498743710662
GOTO/2000,1200,100
GOTO/2010,$
1200,100  $$ continued
GOTO/2020,1205,100,0.1,0,0.99498743710662
FINI
"""


def test_apt_accepted_matches_csv(capsys, tmp_path):
    apt = optimize_files(capsys, tmp_path, APT_GOOD, name="part.apt")
    csv = optimize_files(capsys, tmp_path, GOOD_CSV, name="part.csv")
    for col in apt[0]:
        np.testing.assert_array_equal(apt[0][col], csv[0][col])
    assert apt[3] == ""     # FEDRAT equal to the machine feed: no warning


def test_apt_inches_and_feed_warning(capsys, tmp_path):
    text = ("UNITS/INCHES\nFEDRAT/100\nTLAXIS/0.1,0,0.99498743710662\n"
            f"GOTO/{2000 / 25.4!r},{1200 / 25.4!r},{100 / 25.4!r}\n"
            f"GOTO/{2010 / 25.4!r},{1200 / 25.4!r},{100 / 25.4!r}\n")
    ax, nc, s, err = optimize_files(capsys, tmp_path, text, name="inch.apt")
    tip, _ = forward(ax["x_mm"], ax["y_mm"], ax["z_mm"], np.radians(ax["b_deg"]), np.radians(ax["c_deg"]),
                     ESAMO.l1_mm, ESAMO.l2_mm)
    np.testing.assert_allclose(tip[:, 0], [2000, 2010], atol=1e-9)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("laserpose: warning: ") and "2540" in lines[0]
    assert s["cl_feed_mm_min"] == [2540.0]


def test_apt_unknown_statements_warn_once_per_kind(capsys, tmp_path):
    text = ("GOTO/2000,1200,100,0.1,0,0.99498743710662\nCUTCOM/LEFT\nAIR/ON\nCUTCOM/OFF\n"
            "GOTO/2010,1200,100,0.1,0,0.99498743710662\n")
    _, _, _, err = optimize_files(capsys, tmp_path, text, name="warn.apt")
    lines = err.splitlines()
    assert len(lines) == 2, err
    assert all(ln.startswith("laserpose: warning: ") for ln in lines)
    assert "CUTCOM" in lines[0] and ":2:" in lines[0]
    assert "AIR" in lines[1] and ":3:" in lines[1]


def test_apt_rapid_contours_and_via_points(capsys, tmp_path):
    text = ("GOTO/2000,1200,100,0.1,0,0.99498743710662\nGOTO/2010,1200,100,0.1,0,0.99498743710662\n"
            "RAPID\nGOTO/2100,1300,150,0,0,1\n"            # via point: another RAPID follows
            "RAPID\nGOTO/2200,1200,100,0.1,0,0.99498743710662\nGOTO/2210,1200,100,0.1,0,0.99498743710662\n")
    ax, nc, s, _ = optimize_files(capsys, tmp_path, text, name="prog.apt")
    assert list(ax["contour"]) == [0, 0, -1, 1, 1]
    assert [c["points"] for c in s["contours"]] == [2, 2]
    assert s["rapid_energy_j"] >= 0 and s["rapid_time_s"] > 0
    assert s["total_energy_j"] == pytest.approx(sum(c["total_energy_j"] for c in s["contours"])
                                                + s["rapid_energy_j"], rel=1e-12)


def test_apt_lowercase_and_comment_after_statement(capsys, tmp_path):
    text = "goto/2000,1200,100,0.1,0,0.99498743710662 $$ first\ngoto/2010,1200,100,0.1,0,0.99498743710662\n"
    ax, _, _, err = optimize_files(capsys, tmp_path, text, name="low.apt")
    assert len(ax["index"]) == 2 and err == ""


# ----------------------------------------------------------------------------------------------
# Interrupted runs leave nothing behind (SIGINT and SIGTERM)

BIG_POINTS = 300_000


@pytest.fixture(scope="module")
def big_csv(tmp_path_factory):
    d = tmp_path_factory.mktemp("big")
    p = d / "BIG.csv"
    p.write_text(demo_csv_text(BIG_POINTS))
    return p


def _rchar(pid):
    """Bytes read by process ``pid`` and its children (the ``laserpose`` program runs its work in
    a child, laserpose.cli.supervise); -1 where unknown."""
    total = -1
    try:
        with open(f"/proc/{pid}/io") as fh:
            for line in fh:
                if line.startswith("rchar:"):
                    total = int(line.split()[1])
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            kids = [int(k) for k in fh.read().split()]
    except OSError:
        return total
    for k in kids:
        total += max(0, _rchar(k))
    return total


@pytest.mark.parametrize("sig, phase", [
    pytest.param(signal.SIGINT, "computing", id="SIGINT-computing"),
    pytest.param(signal.SIGINT, "writing", id="SIGINT-writing"),
    pytest.param(signal.SIGTERM, "computing", id="SIGTERM-computing"),
    pytest.param(signal.SIGTERM, "writing", id="SIGTERM-writing"),
])
def test_interrupted_run_leaves_no_output(tmp_path, big_csv, sig, phase):
    """Signal a long run after it has read its input (``computing``), or while an output's
    temporary file holds data (``writing``): no output, no temporary file, non-zero exit within a
    second, no traceback."""
    if not os.path.exists("/proc/self/io"):
        pytest.skip("needs /proc/<pid>/io to see that the process is past start-up")
    work = tmp_path / "w"
    work.mkdir()
    nc, axes = work / "out.ngc", work / "out.csv"
    size = big_csv.stat().st_size
    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    proc = subprocess.Popen([sys.executable, "-m", "laserpose", "optimize", str(big_csv), "--nc", str(nc),
                             "--axes-csv", str(axes)], cwd=work, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    sent = False
    deadline = time.monotonic() + 120
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            if phase == "computing":
                ready = _rchar(proc.pid) >= size
            else:
                # a temporary file with data in it: registered, being written or complete
                ready = any(os.path.getsize(t) > 0 for t in temp_files(work) if os.path.exists(t))
            if ready:
                if phase == "computing":
                    time.sleep(0.2)
                proc.send_signal(sig)
                sent = time.monotonic()
                break
            time.sleep(0.001)
        out, err = proc.communicate(timeout=120)
        took = time.monotonic() - sent if sent else 0.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if not sent:
        pytest.fail(f"the run ended (exit {proc.returncode}) before the {phase} phase was seen")
    assert proc.returncode != 0, f"the run finished despite the signal: {out!r}"
    assert took < 1.0, f"the run took {took:.2f} s to end after the signal"   # (issue 23)
    assert "Traceback" not in err, err
    assert not nc.exists() and not axes.exists(), "an output was moved into place"
    assert temp_files(work) == [], "temporary files were left behind"
    assert os.listdir(work) == []


@pytest.fixture(scope="module")
def mid_csv(tmp_path_factory):
    p = tmp_path_factory.mktemp("mid") / "MID.csv"
    p.write_text(demo_csv_text(30_000))
    return p


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_when_temp_file_appears(tmp_path, mid_csv, sig):
    """The moment a temporary file appears is the riskiest for a signal: it must still be removed.
    Several runs, each signalled as soon as its first temporary file shows in the folder."""
    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    for k in range(4):
        work = tmp_path / f"w{k}"
        work.mkdir()
        proc = subprocess.Popen([sys.executable, "-m", "laserpose", "optimize", str(mid_csv), "--nc", "o.ngc",
                                 "--axes-csv", "a.csv"], cwd=work, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            if any(n.startswith(".laserpose-") for n in os.listdir(work)):
                proc.send_signal(sig)
                break
        out, err = proc.communicate(timeout=120)
        assert "Traceback" not in err
        assert os.listdir(work) == [] or proc.returncode == 0, f"left behind: {os.listdir(work)}"


def test_main_after_an_interrupted_main(tmp_path, big_csv):
    """main() is a function (SPEC 7 exit codes): an interrupted call does not poison the next one."""
    script = tmp_path / "twice.py"
    script.write_text(
        "import os, signal, sys\n"
        "import laserpose.core.program\n"
        "from laserpose.cli import main\n"
        "big, small, d = sys.argv[1:4]\n"
        "orig, calls = laserpose.core.program.optimize, []\n"
        "def first_interrupted(*a, **k):\n"
        "    # a SIGINT in the middle of the first run, whatever the machine's speed\n"
        "    if not calls:\n"
        "        calls.append(1)\n"
        "        os.kill(os.getpid(), signal.SIGINT)\n"
        "    return orig(*a, **k)\n"
        "laserpose.core.program.optimize = first_interrupted\n"
        "rc1 = main(['optimize', big, '--nc', os.path.join(d, 'o1.ngc')])\n"
        "rc2 = main(['optimize', small, '--nc', os.path.join(d, 'o2.ngc')])\n"
        "print('RC', rc1, rc2)\n")
    small = tmp_path / "part.csv"
    small.write_text(GOOD_CSV)
    out = tmp_path / "out"
    out.mkdir()
    r = subprocess.run([sys.executable, str(script), str(big_csv), str(small), str(out)], capture_output=True,
                       text=True, timeout=120)
    rc = r.stdout.split("RC", 1)[1].split()
    assert rc[0] == "130", r.stderr
    assert rc[1] == "0", r.stderr
    assert sorted(os.listdir(out)) == ["o2.ngc"]


# ----------------------------------------------------------------------------------------------
# verify PROGRAM CL_FILE (exit 3 out of tolerance, 2 unreadable)

@pytest.fixture
def written(capsys, tmp_path):
    cl = tmp_path / "part.csv"
    cl.write_text(f"{P0}\n{P1}\n{P2}\n")
    nc = tmp_path / "part.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--nc", nc)
    assert code == 0, err
    return cl, nc


def test_verify_accepts_written_program(capsys, written):
    cl, nc = written
    code, out, err = cli(capsys, "verify", nc, cl)
    assert code == 0, err


def test_verify_out_of_tolerance_exits_3(capsys, tmp_path, written):
    cl, nc = written
    lines = nc.read_text().splitlines()
    k = next(q for q, ln in enumerate(lines) if ln.startswith("G1 "))
    lines[k] = re.sub(r"X(-?\d+\.\d+)", lambda m: f"X{float(m.group(1)) + 1.0:.4f}", lines[k])
    bad = tmp_path / "bad.ngc"
    bad.write_text("\n".join(lines) + "\n")
    code, out, err = cli(capsys, "verify", bad, cl)
    assert code == 3, err
    assert "Traceback" not in err
    assert str(bad) in err


VERIFY_UNREADABLE = [
    ("verify-program-missing", None, None),
    ("verify-program-latin1", b"(caf\xe9)\nG0 X1 Y2 Z3 B0 C0\n", 1),
    ("verify-program-bad-word", b"G0 X1 Y2 Z3 B0 C0\nG1 X1e5 F10\n", 2),
    ("verify-program-unknown-gcode", b"G0 X1 Y2 Z3 B0 C0\nG2 X1 Y2 I1 J0\n", 2),
]


@pytest.mark.parametrize("case, data, line", VERIFY_UNREADABLE, ids=[c[0] for c in VERIFY_UNREADABLE])
def test_verify_unreadable_program_exits_2(capsys, tmp_path, written, case, data, line):
    cl, _ = written
    prog = tmp_path / "prog.ngc"
    if data is not None:
        prog.write_bytes(data)
    code, _, err = cli(capsys, "verify", prog, cl)
    assert_refused(code, err, where(prog, line))


VERIFY_MISMATCH = [
    ("verify-program-empty", "", "no motion block"),
    ("verify-program-other-cl", "other", "no CL point"),
    ("verify-program-b-out-of-limits", "b200", "B 140.00000 deg outside [-135, 135]"),
    ("verify-tolerance-zero", "tol0", "tolerance 0 mm"),
]


@pytest.mark.parametrize("case, how, phrase", VERIFY_MISMATCH, ids=[c[0] for c in VERIFY_MISMATCH])
def test_verify_mismatch_exits_3(capsys, tmp_path, written, case, how, phrase):
    """Readable programs that do not run the CL data within tolerance: exit 3, the last stderr
    line ``laserpose: verify: PROGRAM: ...`` names the program; no traceback."""
    cl, nc = written
    prog = tmp_path / "prog.ngc"
    extra = []
    text = nc.read_text()
    if how == "":
        text = ""
    elif how == "other":
        cl = tmp_path / "other.csv"
        cl.write_text(f"{P0}\n{P1}\n")
    elif how == "b200":
        text = re.sub(r"(?m)^(G1 .*)B-?\d+\.\d+", r"\1B140.00000", text, count=1)
    else:
        extra = ["--tol-mm", "0"]
    prog.write_text(text)
    code, out, err = cli(capsys, "verify", prog, cl, *extra)
    assert code == 3, err
    assert "Traceback" not in err
    last = err.splitlines()[-1]
    assert last.startswith(f"laserpose: verify: {prog}: "), err
    assert phrase in out + err


VERIFY_USAGE = [
    ("verify-tol-nan", ["--tol-mm", "nan"], 2, "--tol-mm"),
    ("verify-tol-negative", ["--tol-mm", "-1"], 2, "--tol-mm"),
    ("verify-tol-inf", ["--tol-deg", "inf"], 2, "--tol-deg"),
    ("verify-tol-too-large", ["--tol-mm", "50"], 2, "--tol-mm must be at most 1"),
    ("verify-tol-not-a-number", ["--tol-mm", "abc"], 2, "--tol-mm"),
    ("verify-bad-dialect", ["--dialect", "fanuc"], 2, "--dialect"),
]


@pytest.mark.parametrize("case, extra, code_expected, named", VERIFY_USAGE, ids=[c[0] for c in VERIFY_USAGE])
def test_verify_bad_options(capsys, written, case, extra, code_expected, named):
    cl, nc = written
    code, out, err = cli(capsys, "verify", nc, cl, *extra)
    assert code == code_expected
    assert "Traceback" not in err
    last = err.splitlines()[-1]
    assert last.startswith("laserpose") and "error: " in last and named in last, err


def test_verify_program_is_a_directory(capsys, tmp_path, written):
    cl, _ = written
    code, _, err = cli(capsys, "verify", tmp_path, cl)
    assert_refused(code, err, where(tmp_path), "directory")


def test_verify_unreadable_cl_file_exits_2(capsys, tmp_path, written):
    _, nc = written
    cl = tmp_path / "missing.csv"
    code, _, err = cli(capsys, "verify", nc, cl)
    assert_refused(code, err, where(cl), "not found")


def test_verify_in_a_real_run(tmp_path, written):
    cl, nc = written
    r = run_py("verify", nc, cl)
    assert r.returncode == 0, r.stderr
    r = run_py("verify", tmp_path / "nope.ngc", cl)
    assert_refused(r.returncode, r.stderr, where(tmp_path / "nope.ngc"))


# ----------------------------------------------------------------------------------------------
# The table in docs/errors.md and these tests name the same cases

def _ids_in_tests() -> set[str]:
    ids = {c[0] for c in CSV_REFUSED} | {c[0] for c in MACHINE_REFUSED} | {c[0] for c in USAGE_REFUSED}
    ids |= {c[0] for c in APT_REFUSED} | {c[0] for c in VERIFY_UNREADABLE} | {c[0] for c in VERIFY_MISMATCH}
    ids |= {c[0] for c in VERIFY_USAGE}
    import test_apt   # SPEC 10's cases (tests/test_apt.py)
    ids |= {c[0] for c in test_apt.APT_REFUSED_10} | {c[0] for c in test_apt.OPTION_REFUSED}
    for f in (Path(__file__), Path(test_apt.__file__), Path(__file__).with_name("test_robustness.py"),
              Path(__file__).with_name("test_robustness3.py"), Path(__file__).with_name("test_feeds.py"),
              Path(__file__).with_name("test_verify_modal.py"), Path(__file__).with_name("test_pole_turn.py"),
              Path(__file__).with_name("test_supervise.py")):
        for line in re.findall(r"(?m)^# case: (.*)$", f.read_text("utf-8")):
            ids |= set(re.findall(r"`([a-z0-9-]+)`", line))
    return ids


# case: `csv-overflow` `csv-huge-axis` `huge-coordinates` `csv-form-feed` `csv-line-separator`
# case: `csv-message-wording` `file-missing` `file-directory` `file-no-permission`
# case: `machine-no-permission` `out-folder-not-writable` `out-missing-folder` `out-is-directory`
# case: `out-overwrites-input` `out-overwrites-machine` `out-two-same` `out-mode` `out-replaced`
# case: `demo-out-missing-folder` `demo-out-is-file` `machine-toml-line` `machine-integers`
# case: `machine-missing` `machine-unknown-preset` `machine-directory` `machine-latin1`
# case: `machine-huge-c-range` `cli-format-apt` `local-infeasible` `accept-one-point`
# case: `accept-axis-normalized` `accept-repeated-point` `accept-repeated-first-point`
# case: `accept-rotation-on-the-spot` `accept-bom-crlf` `accept-header-names` `apt-latin1`
# case: `apt-accepted` `apt-inches-feed-warning` `apt-unknown-statement` `apt-rapid-via`
# case: `apt-lowercase` `interrupt-sigint` `interrupt-sigterm` `verify-ok` `verify-out-of-tolerance`
# case: `verify-planned-motion-leaves-path` `estimate-bad-program` `machine-axes-bad` (tests/test_planner.py, test_machine.py)
# case: `cold-cache-compile-note` (tests/test_jit.py)
# case: `local-stuck-compare` `local-stuck-message` `verify-cl-missing` `verify-program-directory` `interrupt-at-temp-creation` `main-after-interrupt` `out-write-fails` `written-program-fails-verify` `singular-next-to-unreachable` `accept-repeated-start-retract`

def test_docs_table_matches_tests():
    text = DOCS.read_text("utf-8")
    in_docs = set(re.findall(r"^\| `([a-z0-9-]+)`", text, flags=re.M))
    in_tests = _ids_in_tests()
    assert in_docs - in_tests == set(), "rows in docs/errors.md without a test"
    assert in_tests - in_docs == set(), "tested cases missing from docs/errors.md"


def _docs_rows() -> dict[str, tuple[str, str]]:
    """Case id -> (Input column, Outcome column) of every row of docs/errors.md."""
    rows = {}
    for line in DOCS.read_text("utf-8").splitlines():
        m = re.match(r"^\| `([a-z0-9-]+)` \| (.*) \| (.*) \|$", line)
        if m:
            rows[m.group(1)] = (m.group(2).replace("\\|", "|"), m.group(3).replace("\\|", "|"))
    return rows


def _literals(cell: str) -> list[str]:
    """Backticked values of an Input cell that stand for literal input (no prose, no placeholder)."""
    return [t for t in re.findall(r"`([^`]+)`", cell) if len(t) > 1 and " " not in t and "..." not in t]


def _table_cases():
    """(id, exit code, phrases of the message, literal input text) of every table-driven case."""
    import test_apt
    out = []
    for case, data, _, _, phrases, _ in CSV_REFUSED:
        out.append((case, 2, phrases, data.decode("latin-1")))
    for case, text, key, phrases in MACHINE_REFUSED:     # (the input: a change to the preset)
        out.append((case, 2, phrases + ([key.rsplit(".", 1)[-1]] if key else []), None))
    for case, text, _, _, phrases in APT_REFUSED:
        out.append((case, 2, phrases, text))
    for case, text, _, phrases, *extra in test_apt.APT_REFUSED_10:
        out.append((case, 2, phrases, " ".join([text, *(extra[0] if extra else ())])))
    for case, argv, option in USAGE_REFUSED + test_apt.OPTION_REFUSED:
        out.append((case, 2, [option], " ".join(map(str, argv))))
    for case, args, code, option in VERIFY_USAGE:
        out.append((case, code, [option], " ".join(args)))
    for case, _, phrase in VERIFY_MISMATCH:
        out.append((case, 3, [phrase], None))
    return out


def test_docs_rows_say_what_the_tests_check():
    """Each table-driven case's row names its outcome, the message phrases its test checks and the
    literal input the test feeds (so a row cannot drift from its test and keep its id)."""
    rows = _docs_rows()
    wrong = []
    for case, code, phrases, data in _table_cases():
        given, outcome = rows[case]
        said = outcome.lower()
        if code == 2 and not any(w in said for w in ("refused", "systemexit(2)", "exit 2", "usage")):
            wrong.append((case, "outcome does not say refused / exit 2"))
        if code == 3 and "exit 3" not in said and "out of tolerance" not in said and "fails" not in said:
            wrong.append((case, "outcome does not say exit 3"))
        wrong += [(case, f"phrase {p!r} not in the row") for p in phrases
                  if p.lower() not in (given + " " + outcome).lower() and not p.isdigit()]
        if data is not None:
            wrong += [(case, f"input {t!r} not in the test's input") for t in _literals(given)
                      if t not in data and t.strip("'\"") not in data]
    assert wrong == []


# case: `verify-beam-out-of-cone`
def test_verify_beam_out_of_cone(capsys, tmp_path):
    """SPEC 12: a program whose beam tilts further than ``verify --cone`` allows exits 3, naming the
    block's line; ``--cone`` as wide as the program's passes it."""
    import math
    n = 31
    t = np.linspace(0.0, 1.0, n)
    b = math.radians(0.3)
    psi = np.radians(180.0 * t)
    rows = np.column_stack([1000 + 30 * t, np.full(n, 1000.0), np.full(n, 100.0), math.sin(b) * np.cos(psi),
                            math.sin(b) * np.sin(psi), np.full(n, math.cos(b))])
    cl = tmp_path / "pole.csv"
    np.savetxt(cl, rows, delimiter=",", header="x,y,z,i,j,k", comments="", fmt="%.15g")
    nc = tmp_path / "p.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--cone", "0.5", "--nc", nc)
    assert code == 0, err
    code, _, err = cli(capsys, "verify", nc, cl, "--cone", "0.5")
    assert code == 0, err
    for extra in (["--cone", "0.1"], []):
        code, _, err = cli(capsys, "verify", nc, cl, *extra)
        assert code == 3, err
        assert "Traceback" not in err and re.search(r"line \d+: ", err), err
        if extra:
            assert "(with the cone of 0.1 deg)" in err


# case: `compile-part-fails`
def test_compile_reports_a_failed_part():
    """``laserpose compile``: a part's process that fails is named, with its stderr's tail, exit 1."""
    import io

    from laserpose.cli.warm import run_compile
    buf = io.StringIO()
    assert run_compile(parts=("nope",), stream=buf) == 1
    text = buf.getvalue()
    assert text.startswith("laserpose: compile: part nope failed (exit 1):\n"), text
    assert "no part 'nope'" in text and "compiled the kernels" not in text
