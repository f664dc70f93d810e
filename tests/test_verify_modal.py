"""``verify`` knows what the controller will do with the program's modal state (issue 23; rows in
docs/errors.md, ids in the ``# case:`` lines here): tool-centre point switches against the output
mode and the dialect, G64, which M codes may stand where, S0 in a cut, the laser at the end, the
retract and approach around contours, dwells.

Each edit below passed ``verify`` (exit 0) before; each now gives exit 3 with the edited line first.
"""

from __future__ import annotations

import pytest
from clirun import run_main as cli
from test_errors import PRESET_TOML
from test_robustness import LOOPS, VERIFY_TOML, _cut, _index
from test_robustness import two_loops  # noqa: F401  (a fixture)


def _insert_after(lines, k, text):
    lines.insert(k + 1, text)
    return k + 1


# Edits of a LinuxCNC joint program: two contours, retract_mm = 5, pierce dwells. Each returns the
# 0-based line the first problem must name.
def _g64_large(lines):
    k = _index(lines, lambda s: s.startswith("G64 P"))
    lines[k] = "G64 P5.0"
    return k


def _g64_bare(lines):
    k = _index(lines, lambda s: s.startswith("G64 P"))
    lines[k] = "G64"
    return k


def _m_in_cut(code):
    return lambda lines: _insert_after(lines, _cut(lines, 3), code)


def _m_in_rapid(code):
    return lambda lines: _insert_after(lines, _index(lines, lambda s: s == "M5"), code)


def _end_with(code):
    def edit(lines):
        k = _index(lines, lambda s: s == "M2")
        lines[k] = code
        return k
    return edit


def _s0_in_cut(lines):
    return _insert_after(lines, _cut(lines, 2), "S0")


def _ends_laser_on(lines):
    # the final M5 and the retract to the clearance deleted: the laser stays on to the end
    k = len(lines) - 1 - lines[::-1].index("M5")
    del lines[k:k + 2]
    return _index(lines, lambda s: s == "M3", 1)


def _no_retract_no_approach(lines):
    r = _index(lines, lambda s: "(retract)" in s)
    a = _index(lines, lambda s: "(approach start)" in s)
    del lines[a]     # (the block down to the next contour's first point stays)
    del lines[r]
    return r         # the move that leaves the contour's last point instead of the retract


def _no_retract(lines):
    r = _index(lines, lambda s: "(retract)" in s)
    del lines[r]
    return r


def _dwell_3_years(lines):
    return _insert_after(lines, _index(lines, lambda s: s == "M5"), "G4 P94608000")


MODAL_EDITS = [
    ("g64-p-above-tolerance", _g64_large, "G64 P5 lets LinuxCNC blend corners by up to 5 mm"),
    ("g64-bare", _g64_bare, "bare G64"),
    ("m0-in-cut", _m_in_cut("M0"), "M0 stops the program"),
    ("m1-in-cut", _m_in_cut("M1"), "M1 an optional stop"),
    ("m60-in-cut", _m_in_cut("M60"), "M60 a pallet-change stop"),
    ("m4-in-rapid", _m_in_rapid("M4"), "M4 is none of the program's M codes"),
    ("m7-in-rapid", _m_in_rapid("M7"), "M7 is none of the program's M codes"),
    ("m99-as-end", _end_with("M99"), "M99 returns from a subprogram (Fanuc: loops the program)"),
    ("m47-as-end", _end_with("M47"), "M47 repeats the program"),
    ("s0-in-cut", _s0_in_cut, "S0 with the laser on"),
    ("ends-with-laser-on", _ends_laser_on, "the program ends with the laser on"),
    ("retract-and-approach-deleted", _no_retract_no_approach, "no retract from CL point 7"),
    ("retract-deleted", _no_retract, "no retract from CL point 7"),
    ("dwell-3-years-in-rapid", _dwell_3_years, "a dwell of 9.4608e+07 s, more than 60 s"),
]


# case: `verify-modal-edits`
@pytest.mark.parametrize("case, edit, phrase", MODAL_EDITS, ids=[c[0] for c in MODAL_EDITS])
def test_verify_refuses_modal_edits(capsys, tmp_path, two_loops, case, edit, phrase):
    cl, m, nc = two_loops
    lines = nc.read_text().split("\n")
    k = edit(lines)
    bad = tmp_path / "bad.ngc"
    bad.write_text("\n".join(lines))
    code, out, err = cli(capsys, "verify", bad, cl, "--machine", m)
    assert code == 3, (case, out[-800:])
    first = err.split("first: ", 1)[1]
    assert first.startswith(f"line {k + 1}: "), (case, lines[k], err)
    said = [ln for ln in out.splitlines() if f"line {k + 1}: " in ln]    # the report lists every problem
    assert any(phrase in ln for ln in said), (case, said)


# case: `verify-g64-small-p`
def test_g64_at_or_below_the_tolerance_anywhere_is_accepted(capsys, tmp_path, two_loops):
    """A join may ask for a smaller blend (issue 21): G64 P at or below the tip tolerance passes
    anywhere in the program."""
    cl, m, nc = two_loops
    lines = nc.read_text().split("\n")
    lines.insert(_cut(lines, 2) + 1, "G64 P0.0020")
    lines.insert(_cut(lines, 5) + 1, "G64 P0.0100")
    ok = tmp_path / "ok.ngc"
    ok.write_text("\n".join(lines))
    code, out, err = cli(capsys, "verify", ok, cl, "--machine", m)
    assert code == 0, out[-800:]


def _tcp_program(capsys, tmp_path, dialect, output):
    cl = tmp_path / "loops.csv"
    cl.write_text(LOOPS)
    m = tmp_path / "m.toml"
    m.write_text(VERIFY_TOML)
    nc = tmp_path / f"{dialect}-{output}.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", nc, "--dialect", dialect, "--output", output)
    assert code == 0, err
    return cl, m, nc


def _switch_on(dialect):
    return "G43.4 H1" if dialect == "iso" else "TRAORI"


def _switch_off(dialect):
    return "G49" if dialect == "iso" else "TRAFOOF"


# case: `verify-tcp-switch`
@pytest.mark.parametrize("dialect", ["iso", "sinumerik"])
@pytest.mark.parametrize("edit", ["on-in-joint", "off-mid-cut", "on-deleted"])
def test_verify_tracks_tool_centre_point_control(capsys, tmp_path, dialect, edit):
    """An ISO joint program with ``G43.4 H1`` added, a tcp program with ``G49`` added mid-cut or its
    ``G43.4`` deleted, the same with Sinumerik's TRAORI / TRAFOOF: all passed ``verify``; the
    controller reads pivot coordinates as tip, or the reverse, about 854 mm off."""
    output = "joint" if edit == "on-in-joint" else "tcp"
    cl, m, nc = _tcp_program(capsys, tmp_path, dialect, output)
    code, out, err = cli(capsys, "verify", nc, cl, "--machine", m, "--output", output)
    assert code == 0, out[-800:]
    lines = nc.read_text().split("\n")
    # (the problem is named at the first motion block the state is wrong for, the switch in its text)
    if edit == "on-in-joint":
        k = _index(lines, lambda s: s.startswith("G54")) + 1
        lines.insert(k, _switch_on(dialect))
        named = _index(lines, lambda s: s.startswith("G0 "))
        phrase = f"tool-centre point control is on ({lines[k].split()[0]} at line {k + 1})"
    elif edit == "off-mid-cut":
        k = _cut(lines, 3) + 1
        lines.insert(k, _switch_off(dialect))
        named, phrase = k + 1, f"tool-centre point control is off ({lines[k]} at line {k + 1})"
    else:
        k = _index(lines, lambda s: s.startswith(_switch_on(dialect)))
        del lines[k]
        named, phrase = _index(lines, lambda s: s.startswith("G0 ")), "tool-centre point control is off"
    bad = tmp_path / "bad.ngc"
    bad.write_text("\n".join(lines))
    code, out, err = cli(capsys, "verify", bad, cl, "--machine", m, "--output", output)
    assert code == 3, out[-800:]
    first = err.split("first: ", 1)[1]
    assert first.startswith(f"line {named + 1}: ") and phrase in first, err
    assert "854.4 mm off" in first


# case: `verify-tcp-machine-m-codes`
def test_a_machines_m_code_switches_are_tracked(capsys, tmp_path):
    """Heidenhain's M128 / M129 as the machine's switches: the program verifies; with M129 mid-cut
    it does not."""
    cl = tmp_path / "loops.csv"
    cl.write_text(LOOPS)
    m = tmp_path / "m.toml"
    m.write_text(PRESET_TOML + '\n[nc]\nretract_mm = 5\ndialect = "iso"\ntcp_on = "M128"\ntcp_off = "M129"\n')
    nc = tmp_path / "h.ngc"
    code, _, err = cli(capsys, "optimize", cl, "--machine", m, "--nc", nc, "--output", "tcp")
    assert code == 0, err
    code, out, err = cli(capsys, "verify", nc, cl, "--machine", m, "--output", "tcp")
    assert code == 0, out[-800:]
    lines = nc.read_text().split("\n")
    k = _cut(lines, 3) + 1
    lines.insert(k, "M129")
    bad = tmp_path / "bad.ngc"
    bad.write_text("\n".join(lines))
    code, out, err = cli(capsys, "verify", bad, cl, "--machine", m, "--output", "tcp")
    assert code == 3 and err.split("first: ", 1)[1].startswith(f"line {k + 2}: tool-centre point control is off "
                                                                 f"(M129 at line {k + 1})"), err
