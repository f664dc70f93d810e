"""Robustness, round 2 (issue 13; rows in docs/errors.md, ids in the ``# case:`` lines here).

Outputs that never harm what they replace, all outputs or none, and signals (Ctrl-C among them)
that end a run at any moment with exit 128 + N, one line and nothing left behind.
"""

from __future__ import annotations

import math
import os
import random
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clirun import run_main as cli
from test_errors import GOOD_CSV, KEEP, Outputs, as_unprivileged, assert_refused, temp_files, where

ROOT = Path(__file__).resolve().parents[1]


def _env():
    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    return env


def _popen(argv, cwd):
    return subprocess.Popen([sys.executable, "-m", "laserpose", *map(str, argv)], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env())


def left_behind(folder) -> list[str]:
    """laserpose's temporary files and replaced-file backups left in a folder."""
    return sorted(n for n in os.listdir(folder) if n.startswith(".laserpose-"))


@pytest.fixture
def part(tmp_path):
    p = tmp_path / "part.csv"
    p.write_text(GOOD_CSV)
    return p


# ----------------------------------------------------------------------------------------------
# Outputs that harm nothing

# case: `out-device` `out-fifo`
@pytest.mark.parametrize("kind", ["device", "fifo"])
def test_output_that_is_no_regular_file_is_refused(capsys, tmp_path, part, kind):
    """``--nc /dev/null`` (as root) replaced the device with a regular file; the same for a FIFO.
    Only regular files are replaced: anything else is refused before any work, left as it was."""
    node = tmp_path / "node"
    if kind == "device":
        try:
            os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))   # a second /dev/null
        except PermissionError:
            pytest.skip("mknod needs root")
    else:
        os.mkfifo(node)
    before = os.lstat(node)
    code, _, err = cli(capsys, "optimize", part, "--nc", node)
    assert_refused(code, err, where(node), "not a regular file")
    after = os.lstat(node)
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode) and after.st_ino == before.st_ino
    assert left_behind(tmp_path) == []


# case: `out-symlink`
def test_symlinked_output_replaces_its_target(capsys, tmp_path, part):
    """A symbolic link as output: the link stays, its target gets the new program (it kept the old
    one while the link was replaced by a file)."""
    target_dir = tmp_path / "programs"
    target_dir.mkdir()
    target = target_dir / "real.ngc"
    target.write_bytes(KEEP)
    link = tmp_path / "current.ngc"
    link.symlink_to(target)
    code, _, err = cli(capsys, "optimize", part, "--nc", link)
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes().startswith(b"(laserpose")
    assert left_behind(tmp_path) == [] and left_behind(target_dir) == []
    # a dangling link: its target is created
    target.unlink()
    code, _, err = cli(capsys, "optimize", part, "--nc", link)
    assert code == 0, err
    assert link.is_symlink() and target.read_bytes().startswith(b"(laserpose")


# case: `out-keeps-mode`
@pytest.mark.parametrize("mode", [0o640, 0o444, 0o600])
def test_replaced_output_keeps_its_mode(capsys, tmp_path, part, mode):
    """A replaced output keeps the mode of the file it replaces (a 0444 file became 0644). Root may
    replace a read-only file (as ``cp`` does); a user without write permission is refused, next test."""
    out = tmp_path / "out.ngc"
    out.write_bytes(KEEP)
    out.chmod(mode)
    code, _, err = cli(capsys, "optimize", part, "--nc", out)
    assert code == 0, err
    assert out.read_bytes() != KEEP
    assert stat.S_IMODE(out.stat().st_mode) == mode


# case: `out-read-only`
def test_read_only_output_is_refused_without_write_permission(tmp_path, part):
    prefix = as_unprivileged()
    out = tmp_path / "out.ngc"
    out.write_bytes(KEEP)
    out.chmod(0o444)
    os.chmod(tmp_path, 0o777)
    r = subprocess.run([*prefix, sys.executable, "-m", "laserpose", "optimize", str(part), "--nc", str(out)],
                       capture_output=True, text=True, env=_env(), timeout=120)
    assert_refused(r.returncode, r.stderr, where(out), "read-only")
    assert out.read_bytes() == KEEP and stat.S_IMODE(out.stat().st_mode) == 0o444


# case: `out-trailing-slash`
def test_output_path_ending_in_slash_is_refused_before_anything_moves(capsys, tmp_path, part):
    """``--nc good.ngc --axes-csv bad.csv/ --summary-json s.json`` exited 2 but moved good.ngc into
    place. A path ending in '/' names a folder: refused before any work; nothing moves."""
    o = Outputs(tmp_path)
    bad = str(tmp_path / "bad.csv") + "/"
    code, _, err = cli(capsys, "optimize", part, "--nc", o.nc, "--axes-csv", bad, "--summary-json", o.json)
    assert_refused(code, err, where(bad), "ends with '/'")
    o.assert_untouched()
    assert not (tmp_path / "bad.csv").exists()


# case: `out-rename-fails`
@pytest.mark.parametrize("failing", [1, 2, 3])
def test_outputs_appear_all_together_or_not_at_all(capsys, tmp_path, part, monkeypatch, failing):
    """The k-th rename of a commit fails (a path that cannot be renamed onto): every output is as
    it was before the run -- replaced files have their old content back, new ones are gone -- and
    neither temporary files nor backups are left."""
    import laserpose.io.files as files
    o = Outputs(tmp_path)
    o.csv.write_bytes(KEEP)
    real = os.replace
    calls = []

    def replace(src, dst):
        if os.path.basename(str(src)).endswith(".tmp"):
            calls.append(dst)
            if len(calls) == failing:
                raise OSError(18, "Invalid cross-device link")
        return real(src, dst)

    monkeypatch.setattr(files.os, "replace", replace)
    code, _, err = cli(capsys, "optimize", part, *o.args())
    assert_refused(code, err, None, "cannot move the output into place")
    assert o.nc.read_bytes() == KEEP and o.csv.read_bytes() == KEEP and not o.json.exists()
    assert left_behind(tmp_path) == []


# case: `out-empty-path`
@pytest.mark.parametrize("option", ["--nc", "--axes-csv", "--summary-json", "--report", "--plots"])
def test_empty_output_path_is_refused(capsys, part, option):
    """``--nc ''`` was silently ignored (no program written, exit 0)."""
    code, _, err = cli(capsys, "optimize", part, option, "")
    assert_refused(code, err, None, option, "empty path")


# case: `plots-overwrites-input`
def test_plots_never_overwrite_an_input(capsys, tmp_path):
    """``--plots DIR`` overwrote an input named like a figure (``DIR/energy.png``)."""
    d = tmp_path / "figs"
    d.mkdir()
    cl = d / "energy.png"
    cl.write_text(GOOD_CSV)
    code, _, err = cli(capsys, "optimize", cl, "--format", "csv", "--plots", d)
    assert_refused(code, err, where(cl), "overwrite the input")
    assert cl.read_text() == GOOD_CSV and sorted(os.listdir(d)) == ["energy.png"]


# case: `plots-in-batch`
def test_figures_belong_to_the_run_s_batch(capsys, tmp_path, part, monkeypatch):
    """``--plots`` committed its PNGs in a batch of their own: a run that failed afterwards left the
    figures behind (and a new plots folder). Now they appear with the other outputs or not at all."""
    import laserpose.io.files as files
    real = os.replace

    def replace(src, dst):
        if str(dst).endswith(".ngc"):
            raise OSError(18, "Invalid cross-device link")
        return real(src, dst)

    monkeypatch.setattr(files.os, "replace", replace)
    figs = tmp_path / "figs"
    code, _, err = cli(capsys, "optimize", part, "--nc", tmp_path / "o.ngc", "--plots", figs)
    assert_refused(code, err, None, "cannot move the output into place")
    assert not figs.exists(), os.listdir(figs)
    assert left_behind(tmp_path) == []


# ----------------------------------------------------------------------------------------------
# Signals

def _caught(pid: int) -> int:
    """The SigCgt mask of a process (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("SigCgt:"):
                    return int(line.split()[1], 16)
    except OSError:
        return 0
    return 0


def wait_for_handlers(proc, timeout: float = 10.0) -> float:
    """Wait until laserpose has taken over the signals (SIGHUP caught: Python leaves it alone, laserpose
    notes it); returns the monotonic time then. Where it never does (an old laserpose), after
    ``timeout`` s."""
    bit = 1 << (signal.SIGHUP - 1)
    end = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < end:
        if _caught(proc.pid) & bit:
            break
        time.sleep(0.0005)
    return time.monotonic()


def _check_interrupted(proc, sig, folder, out, err):
    assert proc.returncode == 128 + sig, f"exit {proc.returncode}: {err!r}"
    assert "Traceback" not in err and "Error" not in err, err
    assert err.splitlines() == [f"laserpose: interrupted ({signal.Signals(sig).name}); no output written"], err
    assert os.listdir(folder) == [], f"left behind: {os.listdir(folder)}"


@pytest.fixture(scope="module")
def mid_input(tmp_path_factory):
    from laserpose.core.demo import demo_csv_text
    p = tmp_path_factory.mktemp("mid") / "MID.csv"
    p.write_text(demo_csv_text(30_000))
    return p


# case: `interrupt-other-signals`
@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGUSR1, signal.SIGALRM, signal.SIGTERM],
                         ids=["SIGHUP", "SIGUSR1", "SIGALRM", "SIGTERM"])
def test_other_signals_while_writing_leave_nothing(tmp_path, mid_input, sig):
    """SIGHUP, SIGUSR1 or SIGALRM while the outputs are written left a ``.laserpose-*.tmp``: every
    signal that would end the process ends the run cleanly, exit 128 + N."""
    work = tmp_path / "w"
    work.mkdir()
    proc = _popen(["optimize", mid_input, "--nc", "o.ngc", "--axes-csv", "a.csv"], work)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if any(n.startswith(".laserpose-") for n in os.listdir(work)):
            proc.send_signal(sig)
            break
    out, err = proc.communicate(timeout=120)
    _check_interrupted(proc, sig, work, out, err)


# case: `interrupt-demo`
def test_interrupted_demo_leaves_no_folder(tmp_path):
    """``demo --out NEW`` interrupted left an empty NEW: the folder is made with the outputs and goes
    again with them."""
    new = tmp_path / "NEW"
    proc = _popen(["demo", "--out", new], tmp_path)
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if new.exists():
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.0005)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (out, err)
    assert not new.exists(), os.listdir(new)
    assert sorted(os.listdir(tmp_path)) == []


# case: `interrupt-import`
def test_ctrl_c_during_the_imports(tmp_path, part):
    """Ctrl-C while numpy, numba and the kernels are imported printed a traceback. Moments from the
    one laserpose takes over the signals on, through the imports (the first 0.3 s)."""
    rng = random.Random(13)
    for k in range(5):
        work = tmp_path / f"w{k}"
        work.mkdir()
        proc = _popen(["optimize", part, "--nc", "o.ngc"], work)
        wait_for_handlers(proc)
        time.sleep(rng.uniform(0.0, 0.3))
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
        _check_interrupted(proc, signal.SIGINT, work, out, err)


MILLION = 1_000_000


@pytest.fixture(scope="module")
def million_csv(tmp_path_factory):
    """The demo loop with a million points, written in about a second (fixed decimals, bulk)."""
    from laserpose.core.demo import demo_loop
    from laserpose.io.textfmt import fixed_lines
    pts = demo_loop(MILLION)
    p = tmp_path_factory.mktemp("million") / "M.csv"
    text, _ = fixed_lines([b"", b",", b",", b",", b",", b","], pts, [6, 6, 6, 9, 9, 9])
    p.write_bytes(b"x,y,z,i,j,k\n" + text.tobytes())
    return p


# case: `interrupt-anywhere`
def test_ctrl_c_at_20_random_moments_of_a_million_point_run(tmp_path, million_csv):
    """SIGINT with the default handler while a numba kernel ran crashed (SystemError, exit 1) or
    segfaulted (exit 139), and could hang the run. Here a 1e6-point ``optimize`` writing all three
    outputs is interrupted at 20 random moments spread over the whole run, from the moment laserpose
    takes over the signals to the moment its outputs appear (measured by one uninterrupted run):
    reading, the kinematics and solver kernels, writing and verifying, the commit. Every time: exit
    130, one line, nothing left. A run whose outputs all appeared before the signal (a run faster
    than the measured one) is no interruption; it must be complete, and another moment is drawn in
    the first half of the run (at most 5 times). Each interrupted run ends within a second of the
    signal."""
    def start(work):
        work.mkdir()
        return _popen(["optimize", million_csv, "--nc", "o.ngc", "--axes-csv", "a.csv", "--summary-json",
                       "s.json"], work)

    spans = []
    for r in range(2):   # the first run also warms the page cache
        ref = tmp_path / f"ref{r}"
        proc = start(ref)
        t0 = wait_for_handlers(proc)
        while proc.poll() is None and not (ref / "s.json").exists():
            time.sleep(0.002)
        spans.append(time.monotonic() - t0)
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    span = min(spans)
    rng = np.random.default_rng(13)
    moments = list((np.arange(20) + rng.random(20)) / 20 * span)   # one in each twentieth of the run
    late = 0
    k = 0
    while moments:
        at = moments.pop(0)
        work = tmp_path / f"run{k}"
        k += 1
        proc = start(work)
        t = wait_for_handlers(proc)
        time.sleep(max(0.0, t + at - time.monotonic()))
        proc.send_signal(signal.SIGINT)
        sent = time.monotonic()
        # all outputs there right after the signal: their commit came first (an ignored signal
        # in mid-run would leave them to appear much later)
        committed = sorted(os.listdir(work)) == ["a.csv", "o.ngc", "s.json"]
        try:
            out, err = proc.communicate(timeout=300)
            took = time.monotonic() - sent
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            pytest.fail(f"the run hung after SIGINT at {at:.2f} s")
        if proc.returncode == 0 and committed:
            late += 1
            assert late <= 5, f"runs keep finishing before the signal (runs of {spans} s)"
            moments.append(rng.random() * span / 2)
            continue
        assert proc.returncode == 130, f"SIGINT at {at:.2f} s of {spans} s: exit {proc.returncode}: {err!r}"
        _check_interrupted(proc, signal.SIGINT, work, out, err)
        # within a second wherever the run was (issue 23; laserpose.cli.supervise)
        assert took < 1.0, f"SIGINT at {at:.2f} s: the run took {took:.2f} s to end"


# ----------------------------------------------------------------------------------------------
# Machine files: bounds of the existing keys, one M code per laser switch

from test_errors import PRESET_TOML, toml_with  # noqa: E402


def _machine_run(capsys, tmp_path, toml, cl_text=GOOD_CSV, *extra):
    cl = tmp_path / "part.csv"
    cl.write_text(cl_text)
    m = tmp_path / "machine.toml"
    m.write_text(toml)
    o = Outputs(tmp_path)
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, *o.args(), *extra)
    return code, err, m, o


def _assert_key_refused(code, err, m, key, *phrases):
    import re
    assert_refused(code, err, where(m) + re.escape(f"key '{key}': "), *phrases)


NUMERIC_KEYS = ["l1_mm", "l2_mm", "singular_tol_deg", "feed_mm_min", "k_dl_mm_per_rad", "mass_b_kg", "mass_c_kg",
                "inertia_b_kgm2", "inertia_c_kgm2", "torque_b_max_nm", "torque_c_max_nm", "k_e_b_nms", "k_e_c_nms"]
_TABLE = {"l1_mm": "kinematics", "l2_mm": "kinematics", "singular_tol_deg": "kinematics"}


# case: `machine-overflow`
@pytest.mark.parametrize("value", ["1e160", "1e300", "1" + "0" * 320], ids=["1e160", "1e300", "int-1e320"])
@pytest.mark.parametrize("key", NUMERIC_KEYS)
def test_absurd_machine_numbers_are_refused_naming_the_key(capsys, tmp_path, key, value):
    """``k_dl_mm_per_rad >= 1e160``, a TOML integer over 1.8e308: exit 1 (OverflowError); masses,
    inertias, torques of 1e300 were accepted. Every number is bounded (docs/choices.md)."""
    code, err, m, o = _machine_run(capsys, tmp_path, toml_with(**{key: value}))
    _assert_key_refused(code, err, m, f"{_TABLE.get(key, 'dynamics')}.{key}", "out of range" if len(value) < 10
                        else "too large")
    o.assert_untouched()


# case: `machine-singular-tol-large`
@pytest.mark.parametrize("tol", ["90", "1.5"])
def test_singular_tolerance_is_bounded(capsys, tmp_path, tol):
    """``singular_tol_deg = 90`` made every pose B = 0 with energy 0 (and verify passed it)."""
    code, err, m, o = _machine_run(capsys, tmp_path, toml_with(singular_tol_deg=tol))
    _assert_key_refused(code, err, m, "kinematics.singular_tol_deg", "<= 1")
    code, err, m, o = _machine_run(capsys, tmp_path, toml_with(singular_tol_deg="1.0"))
    assert code == 0, err


# case: `machine-nc-laser-not-m-code` `machine-nc-laser-same`
@pytest.mark.parametrize("line, key, phrase", [
    ('laser_on = "M3 G94"', "nc.laser_on", "one M code"),
    ('laser_on = "G94 M3"', "nc.laser_on", "one M code"),
    ('laser_off = "M5 S0"', "nc.laser_off", "one M code"),
    ('laser_on = "M62 P1"', "nc.laser_on", "one M code"),
    ('laser_off = "M03"', "nc.laser_off", "same M code"),
])
def test_laser_codes_are_one_m_code_each(capsys, tmp_path, line, key, phrase):
    """``[nc] laser_on = "M3 G94"`` was accepted and made contours 2 onward run at 1000 mm/min
    (G94 on the laser line, unseen by the G93 blocks after it)."""
    code, err, m, o = _machine_run(capsys, tmp_path, PRESET_TOML + f"\n[nc]\n{line}\n")
    _assert_key_refused(code, err, m, key, phrase)
    o.assert_untouched()


# case: `machine-nc-dwell-huge` `machine-nc-retract-huge`
@pytest.mark.parametrize("line, key, phrase", [
    ("pierce_dwell_s = 1e300", "nc.pierce_dwell_s", "out of range"),
    ("pierce_dwell_s = 61", "nc.pierce_dwell_s", "<= 60"),
    ("retract_mm = 1e300", "nc.retract_mm", "out of range"),
    ("retract_mm = 1001", "nc.retract_mm", "longer than the Z travel (1000 mm)"),
])
def test_absurd_dwell_and_retract_are_refused(capsys, tmp_path, line, key, phrase):
    """``pierce_dwell_s = 1e300`` wrote a 300-character dwell line that LinuxCNC refuses; a retract
    of 1e300 mm (or beyond the travel) was accepted."""
    code, err, m, o = _machine_run(capsys, tmp_path, PRESET_TOML + f"\n[nc]\n{line}\n")
    _assert_key_refused(code, err, m, key, phrase)
    o.assert_untouched()


TWO_CONTOURS = ("x,y,z,i,j,k,contour\n"
                + "".join(f"{x},{y},100,0.1,0,0.99498743710662,{c}\n"
                          for c, y0 in (("a", 1200), ("b", 1300)) for x, y in ((2000, y0), (2010, y0), (2020, y0 + 5))))


# case: `machine-nc-retract-leaves-travel`
def test_retract_out_of_travel_names_the_machine_key(capsys, tmp_path):
    """``retract_mm = 150`` took Z to 1045 mm at a contour end; the message blamed line 12 of the NC
    program (``o.ngc:12: Z ... outside``), a file that is never written. Now: the machine key and
    the CL line."""
    code, err, m, o = _machine_run(capsys, tmp_path, PRESET_TOML + "\n[nc]\nretract_mm = 150\n", TWO_CONTOURS)
    _assert_key_refused(code, err, m, "nc.retract_mm", "part.csv:4", "Z travel [0, 1000]")
    assert "ngc" not in err
    o.assert_untouched()
    code, err, m, o = _machine_run(capsys, tmp_path, PRESET_TOML + "\n[nc]\nretract_mm = 50\n", TWO_CONTOURS)
    assert code == 0, err


# case: `machine-feed-tiny` `segment-too-short-for-f`
def test_f_words_out_of_range_name_the_feed_and_the_line(capsys, tmp_path):
    """A tiny feed made every G93 F round to 0: ``o.ngc:9:55: F0 in inverse-time mode`` (exit 3,
    blaming the program); a segment of 1e-13 mm gave an F beyond the formatter (exit 1)."""
    code, err, m, o = _machine_run(capsys, tmp_path, toml_with(feed_mm_min="1e-7"))
    _assert_key_refused(code, err, m, "dynamics.feed_mm_min", "part.csv:2", "rounds to 0")
    o.assert_untouched()
    near = "2000,1200,100,0.1,0,0.99498743710662\n2000.0000000000002,1200,100,0.1,0,0.99498743710662\n"
    code, err, m, o = _machine_run(capsys, tmp_path, PRESET_TOML, near)
    _assert_key_refused(code, err, m, "dynamics.feed_mm_min", "part.csv:2", "too short")
    o.assert_untouched()


# case: `nc-line-length`
def test_every_line_fits_linuxcnc(capsys, tmp_path):
    """A long CL path, machine name or contour label in a comment made lines of more than 255
    characters: LinuxCNC refuses the whole program ("Command too long"), verify said OK."""
    from rs274 import RS274, run_rs274
    deep = tmp_path
    for k in range(3):
        deep = deep / (f"folder{k}-" + "d" * 90)
    deep.mkdir(parents=True)
    label = "L" * 300
    cl = deep / ("part-" + "p" * 120 + ".csv")
    cl.write_text("x,y,z,i,j,k,contour\n" + "".join(
        f"{x},1200,100,0.1,0,0.99498743710662,{label}{c}\n" for c in "ab" for x in (2000, 2010, 2020)))
    m = tmp_path / "m.toml"
    m.write_text(toml_with(name='"' + "N" * 300 + '"') + "\n[nc]\npierce_dwell_s = 60\nretract_mm = 5\n")
    for dialect in ("linuxcnc", "iso", "sinumerik"):
        nc = tmp_path / f"o-{dialect}.ngc"
        code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", nc, "--dialect", dialect,
                           "--block-numbers")
        assert code == 0, err
        lines = nc.read_text().splitlines()
        assert max(map(len, lines)) <= 250, max(lines, key=len)
        assert any(line.endswith("...)") or line.endswith("...") for line in lines)
        if dialect == "linuxcnc" and RS274:
            assert len(run_rs274(nc)) > 0


# ----------------------------------------------------------------------------------------------
# verify: what the machine will do

LOOPS = ("x,y,z,i,j,k,contour\n"
         + "".join(f"{2000 + 10 * k},{y},100,0.1,{0.01 * k},{(1 - 0.01 - 1e-4 * k * k) ** 0.5!r},{c}\n"
                   for c, y in (("a", 1200), ("b", 1300)) for k in range(8)))
VERIFY_TOML = PRESET_TOML + "\n[nc]\nretract_mm = 5\npierce_dwell_s = 0.5\n"


@pytest.fixture
def two_loops(capsys, tmp_path):
    """A program ``optimize`` writes: two contours, retract and approach of 5 mm, pierce dwells."""
    cl = tmp_path / "loops.csv"
    cl.write_text(LOOPS)
    m = tmp_path / "m.toml"
    m.write_text(VERIFY_TOML)
    nc = tmp_path / "loops.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", nc)
    assert code == 0, err
    return cl, m, nc


def _index(lines, pred, nth=0):
    return [k for k, s in enumerate(lines) if pred(s)][nth]


def _cut(lines, nth):
    """Index of the nth cutting G1 (a G1 after an M3, before the M5)."""
    on, found = False, []
    for k, s in enumerate(lines):
        if s == "M3":
            on = True
        elif s == "M5":
            on = False
        elif on and s.startswith("G1 "):
            found.append(k)
    return found[nth]


def _scale_f(s, factor):
    import re
    return re.sub(r"F(\d+\.\d+)", lambda mm: f"F{float(mm.group(1)) * factor:.4f}", s)


def _edit_g0_mid_cut(lines):
    k = _cut(lines, 3)
    lines[k] = "G0" + lines[k][2:].rsplit(" F", 1)[0]
    return k


def _edit_g94(lines):
    k = _index(lines, lambda s: s == "G93")
    lines[k] = "G94"
    return _index(lines, lambda s: s.startswith("G1 ") and " F" in s)


def _edit_f_div_10(lines):
    for k, s in enumerate(lines):
        lines[k] = _scale_f(s, 0.1)
    return _index(lines, lambda s: s.startswith("G1 ") and " F" in s)


def _edit_dwell_in_cut(lines):
    k = _cut(lines, 3) + 1
    lines.insert(k, "G4 P1000")
    return k


def _edit_detour(lines):
    k = _index(lines, lambda s: s == "M5") + 1
    lines.insert(k, "G1 X100.0000 Y100.0000 Z1000.0000 B0.00000 C0.00000 F100.0000 (retract)")
    return k


def _edit_laser_on_g94(lines):
    k = _index(lines, lambda s: s == "M3", 1)
    lines[k] = "M3 G94"
    # the first cut of the second contour: a segment may be written as several blocks, its time
    # (all its blocks) is named at its last block
    return k + 1, _index(lines[k:], lambda s: s == "M5") + k


def _edit_retract_too_long(lines):
    import re
    k = _index(lines, lambda s: "(retract)" in s)
    lines[k] = re.sub(r"Z(\d+\.\d+)", lambda mm: f"Z{float(mm.group(1)) + 10:.4f}", lines[k])
    return k


def _edit_approach_sideways(lines):
    import re
    k = _index(lines, lambda s: "(approach start)" in s)
    lines[k] = re.sub(r"X(\d+\.\d+)", lambda mm: f"X{float(mm.group(1)) + 5:.4f}", lines[k])
    return k


def _edit_rapid_f(lines):
    k = _index(lines, lambda s: "(approach start)" in s)
    lines[k] = _scale_f(lines[k], 0.1)
    return k


def _edit_retract_f(lines):
    k = _index(lines, lambda s: "(retract)" in s)
    lines[k] = _scale_f(lines[k], 2.0)
    return k


VERIFY_EDITS = [
    ("g0-mid-cut", _edit_g0_mid_cut, "rapid move (G0) with the laser on"),
    ("g94-for-g93", _edit_g94, "F word or feed mode wrong"),
    ("every-f-divided-by-10", _edit_f_div_10, "F word or feed mode wrong"),
    ("dwell-in-cut", _edit_dwell_in_cut, "dwell with the laser on inside a cut"),
    ("detour-hidden-by-retract-comment", _edit_detour, "none of the moves the program has here"),
    ("laser-on-with-g94", _edit_laser_on_g94, "F word or feed mode wrong"),
    ("retract-too-long", _edit_retract_too_long, "none of the moves"),
    ("approach-start-sideways", _edit_approach_sideways, "none of the moves"),
    ("rapid-f-divided-by-10", _edit_rapid_f, "F word or feed mode wrong"),
    ("retract-twice-as-fast", _edit_retract_f, "F word or feed mode wrong"),
]


# case: `verify-edits`
@pytest.mark.parametrize("case, edit, phrase", VERIFY_EDITS, ids=[c[0] for c in VERIFY_EDITS])
def test_verify_refuses_edits_that_change_what_the_machine_does(capsys, tmp_path, two_loops, case, edit, phrase):
    """Edits of a written program that all passed ``verify`` (exit 0): a G0 in mid-cut with the laser
    on, G94 for G93 (the program ran 187 s, not 6.2 s), every F divided by 10, a dwell inside a cut,
    a laser-off detour hidden by a ``(retract)`` comment, ``M3 G94``, a retract or approach off its
    path, rapid F words wrong. Each: exit 3, the first problem naming the edited line."""
    cl, m, nc = two_loops
    code, _, err = cli(capsys, "verify", nc, cl, "--machine", m)
    assert code == 0, err
    lines = nc.read_text().split("\n")
    k = edit(lines)
    lo, hi = k if isinstance(k, tuple) else (k, k)       # 0-based: the edited line, or a range
    bad = tmp_path / "bad.ngc"
    bad.write_text("\n".join(lines))
    code, _, err = cli(capsys, "verify", bad, cl, "--machine", m)
    assert code == 3, err
    first = err.split("first: ", 1)[1]
    named = int(first.split(":", 1)[0].split()[1])
    assert lo + 1 <= named <= hi + 1, (lines[lo], err)
    assert phrase in first, err


# case: `verify-near-repeat`
def test_point_just_off_a_repeat_verifies(capsys, tmp_path):
    """CL points p, p, p + (0.0005, 0, 0) mm, q: ``optimize`` exited 3 ("the written program fails
    verification": verify gave the block to the exact repeat) and verify refused the right program."""
    p = "2000,1200,100,0.1,0,0.99498743710662"
    near = "2000.0005,1200,100,0.1,0,0.99498743710662"
    q = "2010,1200,100,0.1,0,0.99498743710662"
    cl = tmp_path / "near.csv"
    cl.write_text(f"{p}\n{p}\n{near}\n{q}\n")
    nc = tmp_path / "near.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--nc", nc)
    assert code == 0, err
    code, out, err = cli(capsys, "verify", nc, cl)
    assert code == 0, out + err
    text = nc.read_text()
    assert text[text.index("\nM3\n"):text.index("\nM5\n")].count("\nG1 ") == 2   # no block for the repeat


# case: `verify-dialect-detected` `verify-dialect-ambiguous`
@pytest.mark.parametrize("dialect", ["iso", "sinumerik", "linuxcnc"])
def test_verify_reads_dwells_in_the_program_s_dialect(capsys, tmp_path, dialect):
    """``verify`` without ``--dialect`` read an ISO program's ``G04 P500`` (ms) as 500 s: the
    dialect is now taken from the program (ISO: % and O lines; Sinumerik: ; comments), and a
    ``G04 P<integer>`` in a program that shows neither is refused rather than guessed."""
    cl = tmp_path / "loops.csv"
    cl.write_text(LOOPS)
    m = tmp_path / "m.toml"
    m.write_text(VERIFY_TOML)
    nc = tmp_path / "loops.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", nc, "--dialect", dialect)
    assert code == 0, err
    code, out, err = cli(capsys, "verify", nc, cl, "--machine", m)
    assert code == 0, err
    assert "1.000000 s dwell" in out, out      # two pierce dwells of 0.5 s
    if dialect == "iso":
        lines = nc.read_text().split("\n")
        bare = [s for s in lines if s not in ("%", "O1000")]
        k = next(i for i, s in enumerate(bare) if s.startswith("G04 P"))
        amb = tmp_path / "bare.ngc"
        amb.write_text("\n".join(bare))
        code, _, err = cli(capsys, "verify", amb, cl, "--machine", m)
        assert_refused(code, err, where(amb, k + 1), "give --dialect", "milliseconds")
        code, out, err = cli(capsys, "verify", amb, cl, "--machine", m, "--dialect", "iso")
        assert code == 0, err


# ----------------------------------------------------------------------------------------------
# A read-only install, a user without a writable HOME: numba's cache

_KERNELS = """
import importlib, pkgutil, sys
import numpy as np
import laserpose
for mod in pkgutil.walk_packages(laserpose.__path__, "laserpose."):
    if not mod.name.endswith("__main__"):
        importlib.import_module(mod.name)          # every @njit(cache=True) kernel is decorated
from laserpose.nc.verify import _dev
d, ang = _dev(3.0, 4.0, 0.0, 0.0, 0.0, 1.0, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), 0)
assert d == 5.0 and ang == 0.0                     # one compiled (and, where it can, cached) kernel
print("OK")
"""


# case: `numba-cache-read-only`
@pytest.mark.parametrize("tmp_writable", [True, False], ids=["temp-cache", "uncached"])
def test_read_only_install_without_writable_home(tmp_path, tmp_writable):
    """A read-only install run by a user with no writable HOME: every start printed numba's "cannot
    cache function" traceback and exited 1. Now the cache goes to a folder of the user in the
    temporary directory, or, where none can be written either, the kernels run uncached."""
    import shutil
    prefix = as_unprivileged()
    site = tmp_path / "site"
    shutil.copytree(ROOT / "src" / "laserpose", site / "laserpose",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    home, tmp = tmp_path / "home", tmp_path / "tmp"
    home.mkdir()
    tmp.mkdir()
    for root, dirs, files in os.walk(site):
        for f in files:
            os.chmod(os.path.join(root, f), 0o444)
        os.chmod(root, 0o555)
    home.chmod(0o555)
    tmp.chmod(0o777 if tmp_writable else 0o555)
    env = {k: v for k, v in _env().items() if not k.startswith(("NUMBA_", "XDG_"))}
    env.update(PYTHONPATH=str(site), HOME=str(home), TMPDIR=str(tmp), PYTHONDONTWRITEBYTECODE="1")
    try:
        r = subprocess.run([*prefix, sys.executable, "-c", _KERNELS], capture_output=True, text=True, env=env,
                           timeout=600, cwd=tmp_path)
    finally:
        for root, dirs, files in os.walk(site):
            os.chmod(root, 0o755)
        home.chmod(0o755)
        tmp.chmod(0o755)
    assert r.returncode == 0 and r.stdout.strip() == "OK", r.stderr[-2000:]
    assert "Traceback" not in r.stderr and "cannot cache" not in r.stderr, r.stderr[-2000:]
    cached = [f for root, _, files in os.walk(tmp) for f in files if f.endswith(".nbi")]
    assert bool(cached) == tmp_writable, cached
    assert not any(f.endswith(".nbi") for root, _, files in os.walk(site) for f in files)


# ----------------------------------------------------------------------------------------------
# Near-vertical noise

def _noisy_line_csv(tmp_path):
    """A straight 199 mm line, tool axes vertical plus noise of about 2e-5 to 7e-5 in i and j (tilts
    of 0.001-0.004 degrees, just above singular_tol_deg)."""
    rng = np.random.default_rng(1)
    n = 200
    ang, mag = rng.uniform(0, 2 * np.pi, n), rng.uniform(1.8e-5, 7e-5, n)
    i, j = mag * np.cos(ang), mag * np.sin(ang)
    k = np.sqrt(1 - i * i - j * j)
    p = tmp_path / "noise.csv"
    p.write_text("x,y,z,i,j,k\n" + "".join(f"{2000.0 + q!r},1200.0,100.0,{float(i[q])!r},{float(j[q])!r},"
                                           f"{float(k[q])!r}\n" for q in range(n)))
    return p


def _circle_csv(tmp_path, tilt_deg, r=10.0):
    """A circle of radius r mm, the tool axis tilted by ``tilt_deg`` towards the outside."""
    th = np.linspace(0, 2 * np.pi, 121)
    t = math.radians(tilt_deg)
    rows = [f"{2000 + r * math.cos(a)!r},{1200 + r * math.sin(a)!r},100.0,{math.sin(t) * math.cos(a)!r},"
            f"{math.sin(t) * math.sin(a)!r},{math.cos(t)!r}\n" for a in th]
    p = tmp_path / f"circle-{tilt_deg}.csv"
    p.write_text("x,y,z,i,j,k\n" + "".join(rows))
    return p


# case: `warn-c-travel-near-vertical`
def test_extreme_c_travel_near_the_vertical_is_warned_about(capsys, tmp_path):
    """Noise in a vertical tool axis gave exit 0 with C turning thousands of degrees and a cycle time
    of over a minute instead of 0.66 s, silently; likewise a circle at 0.0011 degrees of tilt took 15
    times the time of the same circle at 0.0009 degrees. The CLI and the summary say what, where, and
    which singular_tol_deg would calm it; with that tolerance the warning goes."""
    import json
    cl = _noisy_line_csv(tmp_path)
    js = tmp_path / "s.json"
    code, out, err = cli(capsys, "optimize", cl, "--summary-json", js)
    assert code == 0, err
    warns = [ln for ln in err.splitlines() if ln.startswith("laserpose: warning: ")]
    assert len(warns) == 1, err
    w = warns[0]
    assert f"{cl}:2-201" in w and "C turns" in w and "199.0 mm" in w and "singular_tol_deg = 0.004" in w, w
    summary = json.loads(js.read_text())
    assert summary["warnings"] == [w[len("laserpose: warning: "):]]
    assert summary["cycle_time_s"] > 10
    m = tmp_path / "m.toml"
    m.write_text(toml_with(singular_tol_deg="0.004"))
    code, out, err = cli(capsys, "optimize", cl, "--machine", m, "--summary-json", js)
    assert code == 0 and "warning" not in err, err
    assert json.loads(js.read_text())["warnings"] == []
    assert json.loads(js.read_text())["cycle_time_s"] < 1.0
    for tilt, warned in ((0.0011, True), (0.0009, False), (30.0, False)):
        code, out, err = cli(capsys, "optimize", _circle_csv(tmp_path, tilt))
        assert code == 0, err
        assert ("C turns 360 deg" in err) == warned, (tilt, err)
    code, out, err = cli(capsys, "demo", "--out", tmp_path / "demo")
    assert code == 0 and "warning" not in err, err


def test_of_two_failed_writes_the_first_output_is_named(tmp_path, monkeypatch):
    """Outputs are written at once on threads; where two fail, the error names the one started
    first whichever failed first in time (here the first fails 0.2 s after the second)."""
    import errno
    import laserpose.io.files as files
    from laserpose.errors import InputError
    real_fdopen = os.fdopen

    class Failing:
        def __init__(self, fd):
            self.fh = real_fdopen(fd, "wb")

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            if data == b"first":
                time.sleep(0.2)
            raise OSError(errno.EFBIG, "File too large")

    monkeypatch.setattr(files.os, "fdopen", lambda fd, mode: Failing(fd))
    ao = files.AtomicOutputs()
    ao.write(str(tmp_path / "a.ngc"), b"first")
    ao.write(str(tmp_path / "b.csv"), b"second")
    with pytest.raises(InputError) as ei:
        ao.commit()
    ao.discard()
    assert "a.ngc" in str(ei.value) and "cannot write the output" in str(ei.value)
    assert os.listdir(tmp_path) == []
