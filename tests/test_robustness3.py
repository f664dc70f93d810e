"""Robustness, round 3 (issue 23; rows in docs/errors.md, ids in the ``# case:`` lines here).

The machine file cannot put motion into the program, its values are checked against each other
before any work, tolerances are bounded by what the written words can meet, and a user gets a
message that names the cause (never a traceback or an internal error).
"""

from __future__ import annotations

import re

import pytest
from clirun import run_main as cli
from test_errors import GOOD_CSV, PRESET_TOML, Outputs, assert_refused, toml_with, where
from test_robustness import _machine_run as _run
from test_robustness import two_loops  # noqa: F401  (a fixture)

from laserpose.core.demo import demo_csv_text


def _refused(capsys, tmp_path, toml, key, *phrases, cl_text=GOOD_CSV, extra=()):
    code, err, m, o = _run(capsys, tmp_path, toml, cl_text, *extra)
    assert_refused(code, err, where(m) + re.escape(f"key '{key}': "), *phrases)
    assert "ngc" not in err      # about the machine file, not a program that is never written
    o.assert_untouched()


def _nc(**values) -> str:
    return PRESET_TOML + "\n[nc]\n" + "".join(f"{k} = {v}\n" for k, v in values.items())


# ----------------------------------------------------------------------------------------------
# Machine-file lines that go into the program as they are

# case: `machine-nc-tcp-line-not-a-switch`
@pytest.mark.parametrize("key, line, phrase", [
    ("tcp_on", '"G91"', "no switch of tool-centre point control on"),
    ("tcp_on", '"G92 X0 Y0 Z0"', "no switch"),
    ("tcp_on", '"G52 X500"', "no switch"),
    ("tcp_on", '"G55"', "no switch"),
    ("tcp_on", '"G43.4 H1 (unclosed"', "no switch"),
    ("tcp_on", '"G43.4 H1 G91"', "no switch"),
    ("tcp_on", '"TRAFOOF"', "no switch of tool-centre point control on"),
    ("tcp_off", '"G43.4 H1"', "no switch of tool-centre point control off"),
    ("tcp_on", '"M128 (' + "x" * 1000 + ')"', "at most 80"),
    ("tcp_off", '"M3"', "the M code of nc.laser_on too"),
    ("tcp_off", '"M05"', "the M code of nc.laser_off too"),
    ("tcp_off", '"M30"', "M30 ends the program"),
    ("tcp_on", '"M0"', "M0 stops the program"),
])
def test_tcp_lines_must_be_switches(capsys, tmp_path, key, line, phrase):
    """``tcp_on = "G91"`` (or G92, G52, G55) was written before every absolute move, and both the
    built-in check and ``verify`` said OK (the reader blanked the line); ``tcp_off = "M3"`` turned the
    laser on after the final retract; 1000 characters or an unclosed ``(`` were written as they were."""
    dialect = '"iso"'
    _refused(capsys, tmp_path, _nc(output='"tcp"', dialect=dialect, **{key: line}), f"nc.{key}", phrase)


# case: `machine-nc-tcp-line-dialect`
def test_tcp_lines_of_another_dialect_are_refused(capsys, tmp_path):
    """A Sinumerik TRAORI in an ISO program (or ISO's G43.4 in a Sinumerik one) is refused by the
    controller: refused naming the key, in the file's dialect and in the command line's."""
    _refused(capsys, tmp_path, _nc(output='"tcp"', dialect='"iso"', tcp_on='"TRAORI(2)"'), "nc.tcp_on",
             "which the iso dialect does not have")
    _refused(capsys, tmp_path, _nc(output='"tcp"', tcp_on='"G43.4 H2"'), "nc.tcp_on",
             "which the sinumerik dialect does not have", extra=("--dialect", "sinumerik"))
    _refused(capsys, tmp_path, _nc(output='"tcp"', tcp_off='"TRAFOOF"'), "nc.tcp_off",
             "which the iso dialect does not have", extra=("--dialect", "iso"))


# case: `machine-nc-tcp-line-accepted`
@pytest.mark.parametrize("dialect, on, off, written", [
    ("iso", "M128", "M129", ("M128", "M129")),
    ("iso", "G43.4 H{tool}", "G49 (tcp off)", ("G43.4 H1", "G49 (tcp off)")),
    ("sinumerik", "TRAORI(2)", "TRAFOOF ; off", ("TRAORI(2)", "TRAFOOF ; off")),
])
def test_tcp_switches_are_written_as_they_are(capsys, tmp_path, dialect, on, off, written):
    """The forms a controller has (Heidenhain's M128/M129, ISO's G43.4 H, Sinumerik's TRAORI(n)) are
    written alone on their lines, and the program passes its check."""
    code, err, m, o = _run(capsys, tmp_path, _nc(output='"tcp"', dialect=f'"{dialect}"', tcp_on=f'"{on}"',
                                                 tcp_off=f'"{off}"'))
    assert code == 0, err
    lines = o.nc.read_text().splitlines()
    for w in written:
        assert w in lines


# case: `machine-nc-laser-reserved`
@pytest.mark.parametrize("key, code, phrase", [
    ("laser_on", "M2", "ends the program"), ("laser_off", "M30", "ends the program"),
    ("laser_off", "M99", "loops the program"), ("laser_on", "M0", "stops the program"),
    ("laser_on", "M01", "optional stop"), ("laser_off", "M60", "pallet-change stop"),
    ("laser_off", "M47", "repeats the program"), ("laser_on", "M98", "calls a subprogram"),
    ("laser_on", "M6", "tool change"),
])
def test_laser_codes_that_end_stop_or_loop_are_refused(capsys, tmp_path, key, code, phrase):
    """``laser_on = "M2"`` ended the program at the first cut (exit 3 about a program never
    written); ``laser_off = "M30"`` or ``"M99"`` (Fanuc: loop) were accepted."""
    _refused(capsys, tmp_path, _nc(**{key: f'"{code}"'}), f"nc.{key}", phrase, "cannot switch the laser")


# ----------------------------------------------------------------------------------------------
# Machine-file values checked against each other

# case: `machine-b-range-empty`
@pytest.mark.parametrize("b", ["[10.0, 10.0]", "[0.0, 0.0]"])
def test_empty_b_range_is_refused(capsys, tmp_path, b):
    _refused(capsys, tmp_path, toml_with(b_deg=b), "limits.b_deg", "is empty")


# case: `machine-nc-clearance-leaves-travel`
def test_clearance_out_of_travel_names_the_key(capsys, tmp_path):
    """``clearance_mm = 900``: exit 3, "o.ngc: the written program fails verification: line 11: Z
    1791.4786 mm outside", about a file that is never written."""
    _refused(capsys, tmp_path, _nc(clearance_mm="900"), "nc.clearance_mm", "part.csv:1",
             "takes Z to 1791.4786 mm", "Z travel [0, 1000]")
    code, err, _, _ = _run(capsys, tmp_path, _nc(clearance_mm="50"))
    assert code == 0, err


# case: `machine-nc-park-out-of-travel`
def test_park_out_of_the_limits_names_the_key(capsys, tmp_path):
    """A park pose out of the travel or the B limits: exit 3 about the never-written program."""
    _refused(capsys, tmp_path, _nc(park="[2000, 1000, 5000, 0, 0]"), "nc.park", "takes Z to 5000.0000 mm")
    _refused(capsys, tmp_path, _nc(park="[2000, 1000, 900, 140, 0]"), "nc.park", "B 140 deg",
             "[-135, 135]")
    # with the command line's work offset: 990 + 50 is out of the Z travel
    _refused(capsys, tmp_path, _nc(park="[2000, 1000, 990, 0, 0]"), "nc.park", "takes Z to 1040.0000 mm",
             extra=("--work-offset", "0,0,50"))
    # tcp output: the park words are the tip; the pivot is 800 mm above it (B = 0)
    _refused(capsys, tmp_path, _nc(park="[2000, 1000, 300, 0, 0]", output='"tcp"'), "nc.park",
             "takes Z to 1100.0000 mm", "pivot")
    code, err, _, _ = _run(capsys, tmp_path, _nc(park="[2000, 1000, 900, 0, 0]"))
    assert code == 0, err


# ----------------------------------------------------------------------------------------------
# Tolerances bounded by the rounding of the written words

# case: `machine-cut-tol-unmeetable`
@pytest.mark.parametrize("key, value, phrase", [
    ("tip_tol_mm", "1e-12", "below 0.00051 mm"), ("tip_tol_mm", "0.0005", "below 0.00051 mm"),
    ("axis_tol_deg", "1e-12", "below 2e-05 deg"),
])
def test_machine_tolerances_below_the_words_rounding(capsys, tmp_path, key, value, phrase):
    """``tip_tol_mm = 1e-12``: exit 3, "the written program fails verification"."""
    _refused(capsys, tmp_path, PRESET_TOML + f"\n[cut]\n{key} = {value}\n", f"cut.{key}", phrase,
             "the smallest the written program can meet")


# case: `cli-tip-tol-below-rounding`
@pytest.mark.parametrize("argv, phrase", [
    (["--tip-tol", "1e-9"], "--tip-tol 1e-09 mm is below 0.00051 mm"),
    (["--tip-tol", "1e-300"], "--tip-tol 1e-300 mm is below 0.00051 mm"),
    (["--tip-tol", "0.0001"], "--tip-tol 0.0001 mm is below 0.00051 mm"),
    (["--tip-tol", "0.0001", "--output", "tcp"], "--tip-tol 0.0001 mm is below 0.00018 mm"),
    (["--axis-tol", "1e-7"], "--axis-tol 1e-07 deg is below 2e-05 deg"),
])
def test_tolerance_options_below_the_words_rounding(capsys, tmp_path, argv, phrase):
    """``--tip-tol 1e-9`` on 10 points ran 119 s, then exit 3 ("tip 17 mm"); ``1e-300`` ran for more
    than 11 minutes; even ``0.0001`` exited 3: 4 decimals cannot meet it. Refused at once."""
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    o = Outputs(tmp_path)
    code, _, err = cli(capsys, "optimize", cl, *o.args(), *argv)
    assert_refused(code, err, None, phrase, "the smallest the written program can meet")
    o.assert_untouched()


def test_the_smallest_tolerances_give_programs_that_verify(capsys, tmp_path):
    """At the smallest tolerances the message names, both modes write a program that passes its
    check and ``verify``, on the demo loop and on a wavy trim line (the linearisation keeps room
    for the words' rounding: before, 0.0006 mm failed with "tip 0.000635 mm off the chord")."""
    import numpy as np
    s = np.linspace(0.0, 1.0, 60)
    beta = np.radians(22.5 + 12.5 * np.sin(2 * np.pi * 2 * s))
    phi = 2 * np.pi * 1.5 * s
    rows = np.column_stack([900 + 300 * s, 1250 + 40 * np.sin(6 * s), 150 + 10 * np.sin(9 * s),
                            np.sin(beta) * np.cos(phi), np.sin(beta) * np.sin(phi), np.cos(beta)])
    trim = "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
    for name, text in (("demo", demo_csv_text()), ("trim", trim)):
        cl = tmp_path / f"{name}.csv"
        cl.write_text(text)
        for output, tip in (("joint", "0.00051"), ("tcp", "0.00018")):
            nc = tmp_path / f"{name}-{output}.ngc"
            code, _, err = cli(capsys, "optimize", cl, "--nc", nc, "--output", output, "--axis-tol", "1e-9")
            assert code == 2
            axis = re.search(r"is below (\S+) deg, the smallest", err).group(1)   # this CL data's smallest
            assert float(axis) >= 2e-5
            # (the axis floor holds where the tool axis turns slowly along the path, as on the demo;
            # on the trim line an inner block's place on its chord, from its rounded tip, moves a(u)
            # by more: the tip floor with the default axis tolerance there)
            both = ["--tip-tol", tip, "--axis-tol", axis] if name == "demo" else ["--tip-tol", tip]
            for tol in (both, ["--axis-tol", f"{float(axis) * 0.9:.3g}"]):
                code, _, err = cli(capsys, "optimize", cl, "--nc", nc, "--output", output, *tol)
                if tol[0] == "--axis-tol":   # just below it: refused
                    assert code == 2 and "the smallest the written program can meet" in err, err
                    continue
                assert code == 0, (name, output, err)
                code, out, err = cli(capsys, "verify", nc, cl, "--output", output, *tol)
                assert code == 0, (name, output, out[-500:])


# ----------------------------------------------------------------------------------------------
# What a user would expect: dialect sniffing, O-words, pipes

@pytest.fixture
def loops(two_loops):
    """A LinuxCNC program ``optimize`` writes (two contours, retract, pierce dwells ``G4 P0.500``)."""
    return two_loops


# case: `verify-semicolon-comment-linuxcnc`
def test_one_semicolon_comment_keeps_a_linuxcnc_program_linuxcnc(capsys, tmp_path, loops):
    """LinuxCNC reads ``;`` comments too: one of them made ``verify`` read the program as Sinumerik
    and refuse it at an unrelated ``G4 P0.500`` ("P word with G4: Sinumerik gives the dwell as G4 F")."""
    cl, m, nc = loops
    text = nc.read_text()
    assert "\nM3\nG4 P0.500\n" in text
    edited = tmp_path / "semi.ngc"
    edited.write_text(text.replace("\nM3\n", "\nM3 ; laser on\n", 1))
    code, out, err = cli(capsys, "verify", edited, cl, "--machine", m)
    assert code == 0, err
    assert "1.000000 s dwell" in out, out
    # a Sinumerik program (no ( ) comment line, no G64) is still read as one
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", tmp_path / "s.mpf", "--dialect", "sinumerik")
    assert code == 0, err
    code, out, err = cli(capsys, "verify", tmp_path / "s.mpf", cl, "--machine", m)
    assert code == 0 and "1.000000 s dwell" in out, err


# case: `verify-o-word`
@pytest.mark.parametrize("line", ["o100 sub", "O100 call", "o<cut> call", "N20 o7 while [#1 LT 3]"])
def test_o_word_control_flow_is_named(capsys, tmp_path, loops, line):
    """``O100 sub`` was refused as "malformed number after S"."""
    cl, m, nc = loops
    lines = nc.read_text().split("\n")
    k = next(i for i, s in enumerate(lines) if s.startswith("G54"))
    lines.insert(k + 1, line)
    edited = tmp_path / "o.ngc"
    edited.write_text("\n".join(lines))
    code, _, err = cli(capsys, "verify", edited, cl, "--machine", m)
    assert_refused(code, err, where(edited, k + 2, 1 if not line.startswith("N") else 5), "O-word",
                   "subroutines and control flow", "are not supported")


# case: `out-broken-pipe` `out-dev-stdout-pipe`
def test_pipes(tmp_path):
    """``optimize ... | true`` ended in "internal error: BrokenPipeError"; ``--nc /dev/stdout`` into
    a pipe said "No such file or directory"."""
    import subprocess
    import sys
    cl = tmp_path / "part.csv"
    cl.write_text(GOOD_CSV)
    nc = tmp_path / "o.ngc"
    # stdout closed before laserpose prints: the summary line cannot be written
    proc = subprocess.Popen([sys.executable, "-m", "laserpose", "optimize", cl, "--nc", nc], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode == 141, err      # 128 + SIGPIPE, as a shell reports a process a pipe ended
    assert err.splitlines() == ["laserpose: standard output was closed before everything was printed (broken "
                                "pipe): the rest is not shown"], err
    assert nc.exists()                      # the program was written before the summary was printed
    r = subprocess.run(f"{sys.executable} -m laserpose optimize {cl} --nc /dev/stdout | cat", shell=True,
                       capture_output=True, text=True)
    assert_refused(2, r.stderr, where("/dev/stdout"), "output is a FIFO, not a regular file")
