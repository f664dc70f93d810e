"""Tests of tests/rs274.py, the helper that runs LinuxCNC's rs274 interpreter."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import rs274 as helper

# LinuxCNC ships a Python package also called "rs274" (on Debian's system
# Python path); this only works with pytest's default "prepend" import mode.
if Path(helper.__file__).resolve() != Path(__file__).with_name("rs274.py").resolve():
    raise ImportError(f"imported the wrong rs274 module: {helper.__file__}")

from rs274 import (  # noqa: E402
    CanonCall,
    events_from_canon,
    moves_from_canon,
    parse_canon_output,
    require_rs274,
    run_rs274,
    run_rs274_canon,
    run_rs274_events,
)


def write(tmp_path: Path, text: str, name: str = "prog.ngc") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture
def rs274() -> str:
    return require_rs274()


# --- parser and require_rs274(): no rs274 needed ------------------------------

SAMPLE = """\
    1 N..... USE_LENGTH_UNITS(CANON_UNITS_MM)
    7 N..... COMMENT("interpreter: feed mode set to inverse time")
    8 N..... SET_FEED_MODE(0, 0)
    9 N20    SET_FEED_RATE(103.9230)
   10 N20    STRAIGHT_FEED(11.0000, 21.0000, 31.0000, 0.0000, 46.0000, -91.5000)
   11 N..... COMMENT("a, b (c)")
   12 N..... SET_SPINDLE_MODE(0 0.0000)
200009 N100000STRAIGHT_TRAVERSE(57.0620, -0.0000, 5.0000, 0.0000, -15.2168, 279.9000)
   13 N..... PROGRAM_END()
"""


def test_parse_canon_output():
    calls = parse_canon_output(SAMPLE)
    assert calls == [
        CanonCall(1, None, "USE_LENGTH_UNITS", ("CANON_UNITS_MM",)),
        CanonCall(7, None, "COMMENT", ("interpreter: feed mode set to inverse time",)),
        CanonCall(8, None, "SET_FEED_MODE", (0.0, 0.0)),
        CanonCall(9, 20, "SET_FEED_RATE", (103.923,)),
        CanonCall(10, 20, "STRAIGHT_FEED", (11.0, 21.0, 31.0, 0.0, 46.0, -91.5)),
        CanonCall(11, None, "COMMENT", ("a, b (c)",)),
        CanonCall(12, None, "SET_SPINDLE_MODE", (0.0, 0.0)),
        CanonCall(200009, 100000, "STRAIGHT_TRAVERSE", (57.062, 0.0, 5.0, 0.0, -15.2168, 279.9)),
        CanonCall(13, None, "PROGRAM_END", ()),
    ]
    assert moves_from_canon(calls) == [
        ("STRAIGHT_FEED", (11.0, 21.0, 31.0, 46.0, -91.5)),
        ("STRAIGHT_TRAVERSE", (57.062, 0.0, 5.0, -15.2168, 279.9)),
    ]
    assert events_from_canon(calls) == [
        ("USE_LENGTH_UNITS", ("CANON_UNITS_MM",)),
        ("FEED_MODE", ("INVERSE_TIME",)),
        ("SET_FEED_MODE", (0.0, 0.0)),
        ("SET_FEED_RATE", (103.923,)),
        ("STRAIGHT_FEED", (11.0, 21.0, 31.0, 46.0, -91.5)),
        ("STRAIGHT_TRAVERSE", (57.062, 0.0, 5.0, -15.2168, 279.9)),
        ("PROGRAM_END", ()),
    ]


def test_parse_rejects_non_canonical_line():
    with pytest.raises(ValueError, match="not a canonical call"):
        parse_canon_output("    1 N..... PROGRAM_END()\n hello from (PRINT,...)\n")


def test_moves_reject_a_axis_and_arcs():
    a_move = CanonCall(5, None, "STRAIGHT_FEED", (1.0, 2.0, 3.0, 7.0, 4.0, 5.0))
    with pytest.raises(AssertionError, match="other than X Y Z B C"):
        moves_from_canon([a_move])
    arc = CanonCall(5, None, "ARC_FEED", (10.0, 0.0, 5.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(AssertionError, match="other than a straight move"):
        moves_from_canon([arc])


def test_require_rs274_skips_when_missing(monkeypatch):
    monkeypatch.setattr(helper, "RS274", None)
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception):
        require_rs274()
    monkeypatch.setenv("CI", "false")
    with pytest.raises(pytest.skip.Exception):
        require_rs274()


def test_require_rs274_fails_on_ci_when_missing(monkeypatch):
    monkeypatch.setattr(helper, "RS274", None)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="rs274"):
        require_rs274()


# --- real rs274 runs -----------------------------------------------------------


def test_moves_xyzbc(rs274, tmp_path):
    path = write(
        tmp_path,
        "(simple test)\n"
        "G21 G90 G17\n"
        "G0 X10 Y20 Z30 B45 C90\n"
        "G1 X11 Y21 Z31 B46 C91 F600\n"
        "G1 X12 Y22.5 Z-3.25 B-10 C180.5\n"
        "Z.5 (modal G1)\n"
        "G0 X0 Y0 Z100 B0 C-360\n"
        "M2\n",
    )
    assert run_rs274(path) == [
        ("STRAIGHT_TRAVERSE", (10.0, 20.0, 30.0, 45.0, 90.0)),
        ("STRAIGHT_FEED", (11.0, 21.0, 31.0, 46.0, 91.0)),
        ("STRAIGHT_FEED", (12.0, 22.5, -3.25, -10.0, 180.5)),
        ("STRAIGHT_FEED", (12.0, 22.5, 0.5, -10.0, 180.5)),
        ("STRAIGHT_TRAVERSE", (0.0, 0.0, 100.0, 0.0, -360.0)),
    ]


def test_values_are_rounded_to_4_decimals_and_angles_not_wrapped(rs274, tmp_path):
    path = write(tmp_path, "G21 G90\nG0 X1.23456 Y-0.00004 Z2 B370 C-720.123456\nM2\n")
    assert run_rs274(path) == [("STRAIGHT_TRAVERSE", (1.2346, 0.0, 2.0, 370.0, -720.1235))]


def test_g93_inverse_time_events(rs274, tmp_path):
    path = write(
        tmp_path,
        "G21 G90 G94\n"
        "G0 X0 Y0 Z0 B0 C0\n"
        "M3 S1000 (laser on)\n"
        "G93\n"
        "G1 X1 Y1 Z1 B1 C1 F60 (1/60 min; feed from the XYZ distance only)\n"
        "G1 B91 F2 (rotary only: feed from the B C distance in deg)\n"
        "G1 B121 C40 F4\n"
        "G94\n"
        "G1 X5 F1000\n"
        "G4 P0.5\n"
        "M5\n"
        "M30\n",
    )
    events = run_rs274_events(path)
    # Drop the start-up preamble and the end-of-program reset.
    start = events.index(("STRAIGHT_TRAVERSE", (0.0, 0.0, 0.0, 0.0, 0.0)))
    end = events.index(("PROGRAM_END", ()))
    assert events[start:end] == [
        ("STRAIGHT_TRAVERSE", (0.0, 0.0, 0.0, 0.0, 0.0)),
        ("SET_SPINDLE_SPEED", (0.0, 1000.0)),
        ("START_SPINDLE_CLOCKWISE", (0.0,)),
        ("FEED_MODE", ("INVERSE_TIME",)),
        ("SET_FEED_MODE", (0.0, 0.0)),  # 0 for G93 too: converted by the interpreter
        ("SET_FEED_RATE", (103.923,)),  # 60 * sqrt(3)
        ("STRAIGHT_FEED", (1.0, 1.0, 1.0, 1.0, 1.0)),
        ("SET_FEED_RATE", (180.0,)),  # 2 * 90 deg
        ("STRAIGHT_FEED", (1.0, 1.0, 1.0, 91.0, 1.0)),
        ("SET_FEED_RATE", (196.8146,)),  # 4 * hypot(30, 39) deg
        ("STRAIGHT_FEED", (1.0, 1.0, 1.0, 121.0, 40.0)),
        ("FEED_MODE", ("UNITS_PER_MINUTE",)),
        ("SET_FEED_MODE", (0.0, 0.0)),
        ("SET_FEED_RATE", (0.0,)),
        ("SET_FEED_RATE", (1000.0,)),
        ("STRAIGHT_FEED", (5.0, 1.0, 1.0, 121.0, 40.0)),
        ("DWELL", (0.5,)),
        ("STOP_SPINDLE_TURNING", (0.0,)),
        # M30 itself resets feed mode/rate and the spindle before PROGRAM_END.
        ("SET_FEED_MODE", (0.0, 0.0)),
        ("SET_FEED_RATE", (0.0,)),
        ("STOP_SPINDLE_TURNING", (0.0,)),
    ]


def test_fanuc_style_percent_o_number_and_n_blocks(rs274, tmp_path):
    path = write(
        tmp_path,
        "%\n"
        "O1234 (LASERPOSE)\n"
        "N10 G21 G90 G93\n"
        "N20 G0 X1 Y2 Z3 B4 C5\n"
        "N30 G1 X2 F10\n"
        "N100000 G1 X3 F10\n"
        "N40 M30\n"
        "%\n",
    )
    calls = run_rs274_canon(path)
    assert [(c.block, c.name, c.args) for c in calls if c.name in helper.MOVE_CALLS] == [
        (20, "STRAIGHT_TRAVERSE", (1.0, 2.0, 3.0, 0.0, 4.0, 5.0)),
        (30, "STRAIGHT_FEED", (2.0, 2.0, 3.0, 0.0, 4.0, 5.0)),
        (100000, "STRAIGHT_FEED", (3.0, 2.0, 3.0, 0.0, 4.0, 5.0)),
    ]
    assert moves_from_canon(calls) == [
        ("STRAIGHT_TRAVERSE", (1.0, 2.0, 3.0, 4.0, 5.0)),
        ("STRAIGHT_FEED", (2.0, 2.0, 3.0, 4.0, 5.0)),
        ("STRAIGHT_FEED", (3.0, 2.0, 3.0, 4.0, 5.0)),
    ]
    assert calls[-1].name == "ON_RESET"
    assert any(c.name == "PROGRAM_END" and c.block == 40 for c in calls)


def test_percent_delimited_program_needs_no_m30(rs274, tmp_path):
    path = write(tmp_path, "%\nG21 G90\nG0 X1 Y2 Z3 B4 C5\n%\n")
    assert run_rs274(path) == [("STRAIGHT_TRAVERSE", (1.0, 2.0, 3.0, 4.0, 5.0))]


def test_inch_program_prints_inches(rs274, tmp_path):
    path = write(tmp_path, "G20 G90\nG0 X1 Y2 Z3 B4 C5\nG21\nG1 X50.8 F100\nM2\n")
    assert run_rs274(path) == [
        ("STRAIGHT_TRAVERSE", (1.0, 2.0, 3.0, 4.0, 5.0)),
        ("STRAIGHT_FEED", (50.8, 50.8, 76.2, 4.0, 5.0)),
    ]


def test_path_with_spaces_and_crlf(rs274, tmp_path):
    path = tmp_path / "dir with space" / "a b.nc"
    path.parent.mkdir()
    path.write_bytes(b"G21 G90\r\nG0 X1 B2 C3\r\nM2\r\n")
    assert run_rs274(path) == [("STRAIGHT_TRAVERSE", (1.0, 0.0, 0.0, 2.0, 3.0))]


@pytest.mark.parametrize(
    ("program", "message"),
    [
        ("G21 G90\nG1 X10 Y20\nM2\n", "Cannot do g1 with zero feed rate"),
        ("G21 G93\nG1 X1 F2\nG1 X2\nM2\n", "F word missing with inverse time g1 move"),
        ("G21 G90\nG7000\nM2\n", "G-code out of range"),
        ("G21 G90\nG0 X1 Y2 Z3 B4 C5\n", "File ended with no percent sign or program end"),
        ("O1234 G21 G90\nG0 X1\nM30\n", "Unknown control command in o word"),
        ("G21 G90\nG0 X1.5e2\nM2\n", "E word with no G70"),
        ("G21 G90\nG0 X1 U1\nM2\n", "Bad character 'u' used"),
        ("G21 (a (b) c)\nM2\n", "Nested comment found"),
        ("G21 G90\nG4\nM2\n", "Dwell time missing with g4"),
    ],
)
def test_errors_raise(rs274, tmp_path, program, message):
    path = write(tmp_path, program)
    with pytest.raises(AssertionError, match="rs274 failed") as info:
        run_rs274(path)
    assert message in str(info.value)
    assert "exit status: 1" in str(info.value)


def test_print_output_counts_as_error(rs274, tmp_path):
    path = write(tmp_path, "G21\n(PRINT, hello)\nM2\n")
    with pytest.raises(AssertionError, match="not a canonical call"):
        run_rs274(path)


def test_arc_raises(rs274, tmp_path):
    path = write(tmp_path, "G21 G90 G17\nG0 X0 Y0\nG2 X10 Y0 I5 J0 F100\nM2\n")
    with pytest.raises(AssertionError, match="ARC_FEED"):
        run_rs274(path)


def test_timeout_raises(rs274, tmp_path):
    path = write(tmp_path, "G21\no100 while [1]\no100 endwhile\nM2\n")
    with pytest.raises(AssertionError, match="timed out"):
        run_rs274(path, timeout=2)


def test_missing_file(rs274, tmp_path):
    with pytest.raises(FileNotFoundError):
        run_rs274(tmp_path / "nope.ngc")


def test_large_program(rs274, tmp_path):
    lines = ["%", "O1000", "G21 G90 G93"]
    expected = []
    for i in range(20000):
        x, y, b, c = 100 * math.cos(i / 100), 100 * math.sin(i / 100), 30 * math.sin(i / 1000), (i / 10) % 360
        lines.append(f"N{i + 1} G1 X{x:.4f} Y{y:.4f} Z5.0000 B{b:.4f} C{c:.4f} F100.0")
        expected.append(("STRAIGHT_FEED", tuple(float(f"{v:.4f}") for v in (x, y, 5.0, b, c))))
    lines += ["M30", "%"]
    path = write(tmp_path, "\n".join(lines) + "\n")
    assert run_rs274(path) == expected
