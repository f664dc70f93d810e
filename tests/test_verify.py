"""Tests of laserpose.nc.parser (G-code reader) and laserpose.nc.verify (the verifier).

Programs are built by hand: poses chosen, CL points computed from them by
forward kinematics, G-code written with 4/5 decimals. The numba tokenizer is
held to a plain-Python reference tokenizer (below) on random programs, and
the parser to LinuxCNC's own interpreter (rs274) where it is installed.
"""

from __future__ import annotations

import math
import re
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laserpose.core.kinematics import forward
from laserpose.core.model import CLData
from laserpose.errors import InputError, VerifyError
from laserpose.machine import CutSettings, NCSettings, load_machine
from laserpose.nc import parser as ncparse
from laserpose.nc.parser import LexError, parse_nc, read_nc, scan_line
from laserpose.nc.verify import MAX_LISTED, verify_file, verify_program

# L1 300, L2 800, X [0,4500] Y [0,2500] Z [0,1000], B +-135, C +-360; the paper's model (swings
# allowed: blocks are checked at their ends, as these tests are about; SPEC 9's admissibility check
# of laser-on blocks is tested in test_no_swing_replay.py)
MACHINE = load_machine("esamo-2545").with_changes(cut=CutSettings(allow_swings=True))
L1, L2 = MACHINE.l1_mm, MACHINE.l2_mm


# ---------------------------------------------------------------------------
# helpers: programs from poses
# ---------------------------------------------------------------------------


def fmt_pose(p):
    x, y, z, b, c = p
    return f"X{x:.4f} Y{y:.4f} Z{z:.4f} B{b:.5f} C{c:.5f}"


def rounded(poses):
    """The poses as the program states them (4/5 decimals), as floats."""
    return np.array([[float(f"{v:.4f}") for v in p[:3]] + [float(f"{v:.5f}") for v in p[3:]]
                     for p in poses])


def cl_of(poses, contour=None, path="cl.csv"):
    """CL data reached exactly by the (rounded) poses."""
    p = rounded(poses)
    tip, axis = forward(p[:, 0], p[:, 1], p[:, 2], np.radians(p[:, 3]), np.radians(p[:, 4]), L1, L2)
    return CLData.from_arrays(tip, axis, contour, path=path)


def model_feeds(poses, machine=MACHINE):
    """G93 F words of cutting blocks between the (rounded) poses: 60 / t with t the eq-12 time at the
    machine's feed (the tips are the CL points of :func:`cl_of`), as laserpose writes them."""
    p = rounded(poses)
    tip, _ = forward(p[:, 0], p[:, 1], p[:, 2], np.radians(p[:, 3]), np.radians(p[:, 4]), L1, L2)
    d2 = np.sum((np.diff(tip.reshape(-1, 3), axis=0) / 1000.0) ** 2, axis=1)
    rot = np.radians(np.diff(p[:, 3:], axis=0))
    t = np.sqrt(d2 + machine.k_dl_si ** 2 * np.sum(rot ** 2, axis=1)) / machine.feed_si
    return 60.0 / np.maximum(t, 6e-8)   # a block that moves nothing: as short as F words allow


def program(poses, feeds=None, laser_after_first=True, header="G21 G90 G94", extra=None):
    """A laserpose-like program: G0 to pose 0, M3, G93 and G1 blocks with F (default: the model's,
    :func:`model_feeds`)."""
    out = ["%", "O1000 (test)", header, "G0 " + fmt_pose(poses[0])]
    if laser_after_first:
        out.append("M3")
    out.append("G93")
    if feeds is None:
        feeds = model_feeds(poses)
    for k, p in enumerate(poses[1:], 1):
        f = feeds[k - 1]
        line = f"G1 {fmt_pose(p)} F{f:.4f}"
        if extra and k in extra:
            line += " " + extra[k]
        out.append(line)
    out += ["M5", "G94", "M30", "%"]
    return "\n".join(out) + "\n"


POSES = [
    (1500.0, 1200.0, 700.0, 10.0, 20.0),
    (1510.0, 1201.0, 700.5, 12.0, 25.0),
    (1520.0, 1203.0, 701.0, 14.0, 30.0),
    (1530.0, 1206.0, 701.5, 16.0, 35.0),
    (1540.0, 1210.0, 702.0, 18.0, 40.0),
]


# ---------------------------------------------------------------------------
# the plain-Python reference tokenizer
# ---------------------------------------------------------------------------

_REF_WORD = re.compile(r"([A-Za-z])([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+))")


def ref_tokenize(text: str):
    """Reference: (tokens [(line, letter, value)], markers per line read, lines_read, ended, err_line).

    Whole-line approach, unlike the kernel's byte state machine: cut the
    comments out (replaced by a separator), delete all white space (as
    LinuxCNC does), then match ``letter number`` words with a regex.
    """
    tokens, markers = [], []
    seen_tok = False
    n_pct = 0
    lines = text.split("\n")
    for ln, s in enumerate(lines):
        code, comments, i = [], [], 0
        while i < len(s):
            ch = s[i]
            if ch == ";":
                comments.append(s[i + 1:])
                break
            if ch == "(":
                j = s.find(")", i + 1)
                inner = s[i + 1:j] if j >= 0 else s[i + 1:]
                if j < 0 or "(" in inner:
                    return tokens, markers, ln + 1, False, ln
                comments.append(inner)
                code.append("|")
                i = j + 1
                continue
            code.append(ch)
            i += 1
        markers.append(any(w in c.lower() for c in comments for w in ("retract", "approach")))
        code = re.sub(r"[ \t\r]", "", "".join(code))
        ended = False
        if "%" in code:
            before, _, after = code.partition("%")
            if before.strip("|") or after:
                return tokens, markers, ln + 1, False, ln
            n_pct += 1
            if seen_tok or n_pct >= 2:
                ended = True
            code = ""
        pos = 0
        line_toks = []
        while pos < len(code):
            if code[pos] == "|":
                pos += 1
                continue
            m = _REF_WORD.match(code, pos)
            if not m or not m.group(1).isascii():
                return tokens + line_toks, markers, ln + 1, False, ln
            letter, num = m.group(1).upper(), m.group(2)
            v = float(num)
            line_toks.append((ln, letter, v))
            if letter == "M" and v in (2.0, 30.0):
                ended = True
            pos = m.end()
        tokens += line_toks
        seen_tok |= bool(line_toks)
        if ended:
            return tokens, markers, ln + 1, True, -1
    return tokens, markers, len(lines), False, -1


def kernel_tokens(text: str):
    """The kernel's output in the reference's shape (tokens in text order)."""
    buf = np.frombuffer(text.encode("utf-8"), np.uint8)
    tl, tval, tpos, starts, counts, ntok, marker, lines_read, ended, err_line, err_code = \
        ncparse.lex_bytes(buf)
    toks = []
    raw = buf.tobytes()
    for c in np.flatnonzero(counts):
        for k in range(starts[c], starts[c] + counts[c]):
            v = tval[k]
            if tpos[k] & ncparse.SLOW:
                v = ncparse._slow_number(raw, int(v))
            toks.append((int(tl[k]), int(tpos[k] & 127), chr(c), v))
    toks.sort()
    if err_code:
        lines_read = err_line + 1
    return ([(ln, ch, v) for ln, _, ch, v in toks], marker[:lines_read].astype(bool).tolist(),
            int(lines_read), bool(ended), int(err_line))


def same_float(a, b):
    return struct.pack("<d", a) == struct.pack("<d", b)


def assert_same_tokens(text):
    ref = ref_tokenize(text)
    ker = kernel_tokens(text)
    rt, rm, rl, re_, rerr = ref
    kt, km, kl, ke, kerr = ker
    assert kerr == rerr, (text, ker, ref)
    assert kl == rl
    assert ke == re_ or rerr >= 0
    if rerr < 0:
        assert km == rm
        assert len(kt) == len(rt)
        for a, b in zip(kt, rt):
            assert a[:2] == b[:2] and same_float(a[2], b[2]), (a, b)
    else:  # the line scanner gives the message for the same line; tokens before it agree
        with pytest.raises(LexError):
            scan_line(text.split("\n")[rerr])
        kt = [t for t in kt if t[0] < rerr]
        rt = [t for t in rt if t[0] < rerr]
        assert [(a[0], a[1]) for a in kt] == [(b[0], b[1]) for b in rt]


# --- random programs ---------------------------------------------------------

_digits = st.text("0123456789", min_size=0, max_size=24)


@st.composite
def numbers(draw):
    sign = draw(st.sampled_from(["", "", "-", "+"]))
    a = draw(_digits)
    b = draw(_digits)
    dot = draw(st.booleans())
    if not a and not (dot and b):
        a = draw(st.text("0123456789", min_size=1, max_size=3))
    s = sign + a + ("." + b if dot else "")
    if draw(st.integers(0, 9)) == 0 and len(s) > 1:  # white space inside the number
        k = draw(st.integers(1, len(s) - 1))
        s = s[:k] + draw(st.sampled_from([" ", "\t", "  "])) + s[k:]
    return s


_comment_text = st.text(st.sampled_from(list("abc XYZ019.;-_RETRACTapproach()é°\t")), max_size=20)


@st.composite
def lines_(draw, valid=True):
    parts = []
    for _ in range(draw(st.integers(0, 7))):
        kind = draw(st.integers(0, 9))
        if kind <= 6:
            letter = draw(st.sampled_from(list("GMXYZBCFNPSOxyzbcfgmEAI")))
            parts.append(letter + draw(st.sampled_from(["", " ", "\t"])) + draw(numbers()))
        elif kind == 7:
            t = draw(_comment_text).replace(")", "").replace("(", "")
            parts.append("(" + t + ")")
        elif kind == 8:
            parts.append(draw(st.sampled_from(["(retract)", "(Approach start)", "(x RETRACT y)"])))
        else:
            parts.append(";" + draw(_comment_text).replace("\n", ""))
            break
    sep = draw(st.sampled_from([" ", "", "  ", "\t"]))
    s = sep.join(parts)
    if not valid:
        s += draw(st.sampled_from(["(", "((x))", "X", "X-", "X1.2.3", "#", "@", "%", "é", ".", "X.", "(a(b)"]))
    if draw(st.integers(0, 15)) == 0:
        s = draw(st.sampled_from(["%", " % ", "(c) %"]))
    if draw(st.integers(0, 12)) == 0:
        s = draw(st.sampled_from(["M2", "m30", "M 30", "G1 X1 M2"]))
    return s + draw(st.sampled_from(["", "", "\r"]))


@st.composite
def programs(draw):
    lines = draw(st.lists(lines_(), max_size=25))
    if draw(st.integers(0, 3)) == 0 and lines:
        k = draw(st.integers(0, len(lines) - 1))
        lines[k] = draw(lines_(valid=False))
    return "\n".join(lines) + draw(st.sampled_from(["", "\n"]))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
def test_kernel_matches_reference_tokenizer(text):
    assert_same_tokens(text)


@settings(max_examples=300, deadline=None)
@given(lines_(valid=True))
def test_scan_line_matches_reference(s):
    """The module's slow-path line scanner (used for messages) agrees with the reference."""
    if "%" in s or re.search(r"[mM]\s*(2|30)\b", s):
        return  # program-level meaning: covered by the kernel test
    rt, _, _, _, rerr = ref_tokenize(s)
    try:
        toks, marker, _ = scan_line(s.rstrip("\r"))
    except LexError:
        assert rerr == 0
        return
    assert rerr == -1
    assert [(t[0], t[1]) for t in toks] == [(t[1], t[2]) for t in rt]


@pytest.mark.parametrize("text", [
    "G1 X1.5 Y-2 Z+.25 B0. C-0\n",
    "x 1.5 y - 2\tz 3 . 5\n",
    "N10 G1 X1(retract)Y2;approach\n",
    "X0.1 X0.2 X0.3 X1.7976931348623157 X123456789012345678901234567890\n",
    "X0.00000000000000000000001 X-0.0000000000000000000000000000000000001\n",
    "X9007199254740993 X900719925474099.3 X4.35 X0.1000000000000000055511151231257827\n",
    "%\nO1000\nG0 X1\nM30\nG0 X2\n",
    "G0 X1\n%\nG0 X2\n",
    "(unclosed\nG0 X1\n", "G0 X1 (a(b))\n", "G0 X1.2.3\n", "G0 X\n", "G0 X1 %\n", "G0 #1\n",
    "(é) G0 Xé\n", "", "M 10000000000000000 G0\nX1\n", "M2.00000000000000000000000001\nX1\n",
    "M1.99999999999999999999999\nX1\n", "M30.000000000000000000000000000\n(\n",
])
def test_kernel_matches_reference_examples(text):
    assert_same_tokens(text)


def test_fast_path_numbers_are_correctly_rounded():
    rng = np.random.default_rng(1)
    texts = []
    for _ in range(3000):
        ip = str(rng.integers(0, 10 ** rng.integers(1, 10)))
        fp = "".join(map(str, rng.integers(0, 10, rng.integers(0, 12))))
        texts.append(f"{ip}.{fp}" if fp else ip)
    prog = "".join(f"X{t}\n" for t in texts)
    toks, *_ = kernel_tokens(prog)
    assert [v for _, _, v in toks] == [float(t) for t in texts]


# ---------------------------------------------------------------------------
# parse_nc
# ---------------------------------------------------------------------------


def test_laserpose_style_program():
    text = program(POSES, feeds=[120, 60, 7.5, 1])
    nc = parse_nc(text, "p.ngc")
    assert nc.n_blocks == 5
    assert nc.line.tolist() == [4, 7, 8, 9, 10]
    assert nc.motion.tolist() == [0, 1, 1, 1, 1]
    assert nc.feed_mode.tolist() == [94, 93, 93, 93, 93]
    assert nc.feed[1:].tolist() == [120, 60, 7.5, 1]
    assert np.array_equal(nc.pose, rounded(POSES))
    assert nc.laser.tolist() == [False, True, True, True, True]
    assert not nc.marker.any() and not nc.inch.any()
    assert nc.end_line == 13 and nc.n_lines == 13          # M30 ends; the closing % is not read
    assert nc.m_line.tolist() == [5, 11, 13] and nc.m_code.tolist() == [3, 5, 30]


def test_comments_block_numbers_percent_and_program_number():
    text = ("%\n"
            "O1000 (LASERPOSE demo)\n"
            "; a Sinumerik-style comment G1 X99\n"
            "N10 G21 G90 G17 G40 G49 G80 G64 P0.01 Q0.01 G90.1 G98 G54 (modes: all accepted)\n"
            "n20 g0 x1 y 2 Z-3.5 b+4 c .5 (a (retract) looking word? no: nested is an error)\n")
    with pytest.raises(InputError, match=r"p.ngc:5:\d+: nested comment"):
        parse_nc(text, "p.ngc")
    text = text.replace("(a (retract) looking word? no: nested is an error)", "(first move)")
    text += ("N30 G1 X2 F100 (RETRACT marker)\n"
             "N40 Y3 ; approach start\n"
             "N50 Z4 (Retracted? the word counts)\n"
             "N60 M30\n"
             "%\n"
             "this is not read: G7000 X1.2.3\n")
    nc = parse_nc(text, "p.ngc")
    assert nc.line.tolist() == [5, 6, 7, 8]
    assert nc.pose.tolist() == [[1, 2, -3.5, 4, 0.5], [2, 2, -3.5, 4, 0.5], [2, 3, -3.5, 4, 0.5],
                                [2, 3, 4, 4, 0.5]]
    assert nc.marker.tolist() == [False, True, True, True]
    assert nc.motion.tolist() == [0, 1, 1, 1]
    assert np.isnan(nc.feed[0]) and nc.feed[1:].tolist() == [100.0, 100.0, 100.0]   # modal F in G94
    assert nc.end_line == 9


def test_modal_axes_unknown_until_given():
    nc = parse_nc("G0 X1\nG1 Y2 F10\nZ3 B4\nC5\nX6\n", "p.ngc")
    p = nc.pose
    assert np.isnan(p[0, 1:]).all() and p[0, 0] == 1
    assert np.isnan(p[1, 2:]).all()
    assert p[4].tolist() == [6, 2, 3, 4, 5]
    assert nc.end_line == 0


def test_inches_are_converted():
    nc = parse_nc("G20 G0 X1 Y2 Z0.5 B10 C20\nG1 X2 F10\nG21 G1 Y100 F500\n", "p.ngc")
    assert nc.pose.tolist() == [[25.4, 50.8, 12.7, 10, 20], [50.8, 50.8, 12.7, 10, 20],
                                [50.8, 100, 12.7, 10, 20]]
    assert nc.inch.tolist() == [True, True, False]
    assert nc.feed.tolist()[1:] == [10.0, 500.0]             # as written (inch/min, mm/min)


@pytest.mark.parametrize(("dialect", "line", "letter", "value", "seconds"), [
    ("linuxcnc", "G4 P0.5", "P", 0.5, 0.5),
    ("auto", "G4 P0.5", "P", 0.5, 0.5),
    ("iso", "G04 P500", "P", 500.0, 0.5),
    ("iso", "G04 X1.5", "X", 1.5, 1.5),
    ("sinumerik", "G4 F2.5", "F", 2.5, 2.5),
    ("auto", "G4 F2.5", "F", 2.5, 2.5),
])
def test_dwell_by_dialect(dialect, line, letter, value, seconds):
    text = f"G21 G90 G94\nG1 X1 Y1 Z1 B0 C0 F100\n{line}\nG1 X2\nM30\n"
    nc = parse_nc(text, "p.ngc", dialect=dialect)
    assert nc.n_blocks == 2                     # the dwell is not a motion block
    assert nc.dwell_line.tolist() == [3] and nc.dwell_letter == [letter]
    assert nc.dwell_value.tolist() == [value] and nc.dwell_s.tolist() == [seconds]
    assert nc.dwell_time_s == seconds
    assert nc.feed.tolist() == [100.0, 100.0]   # a Sinumerik dwell F is no feed


def test_laser_state_and_custom_codes():
    text = "G0 X0 Y0 Z0 B0 C0\nM10\nG1 X1 F10\nM3\nG1 X2\nM11 G1 X3\nM5\nG1 X4\nM30\n"
    nc = parse_nc(text, "p.ngc")
    assert nc.laser.tolist() == [False, False, True, True, False]
    nc2 = parse_nc(text, "p.ngc", laser_on="M10", laser_off="M11")
    assert nc2.laser.tolist() == [False, True, True, False, False]
    assert nc.laser_for("M10", "M11").tolist() == nc2.laser.tolist()
    with pytest.raises(InputError, match="not an M code"):
        parse_nc(text, "p.ngc", laser_on="X3")


def test_slow_numbers_and_negative_zero():
    text = "G0 X1.23456789012345678901234 Y-0 Z0.0000000000000000000000001 B-0.000 C123456789012345678\n"
    p = parse_nc(text, "p.ngc").pose[0]
    assert p[0] == float("1.23456789012345678901234")
    assert p[1] == 0 and math.copysign(1, p[1]) == -1
    assert p[2] == 1e-25 and p[4] == 123456789012345678.0


@pytest.mark.parametrize(("text", "where", "message"), [
    ("G21\nX1\nM2\n", "p.ngc:2:1", "no motion mode"),
    ("G0 X1.2.3\n", "p.ngc:1:8", "second decimal point"),
    ("G0 X-\n", "p.ngc:1:6", "malformed number after X"),
    ("G0 X\n", "p.ngc:1:5", "malformed number after X"),
    ("G0 X1 (abc\n", "p.ngc:1:7", "not closed"),
    ("G0 X1 (a(b)c)\n", "p.ngc:1:9", "nested comment"),
    ("G0 X1\nG7000\n", "p.ngc:2:1", "unknown G code G7000"),
    ("G0 X1\nG1.5 X2\n", "p.ngc:2:1", "unknown G code G1.5"),
    ("G0 X1\nG91 X2\n", "p.ngc:2:1", "G91: incremental distance mode is not supported"),
    ("G2 X1 Y1 I1 J0\n", "p.ngc:1:1", "arcs are not supported"),
    ("G95 G1 X1 F1\n", "p.ngc:1:1", "feed per revolution"),
    ("G0 X1 X2\n", "p.ngc:1:7", "more than one X word"),
    ("G0 G1 X1\n", "p.ngc:1:4", "two G codes of one modal group"),
    ("G1 X1\n", "p.ngc:1:1", "G1 with zero feed rate"),
    ("G94 G1 X1 F100\nG93\nG94\nG1 X2\n", "p.ngc:4:1", "G1 with zero feed rate"),
    ("G93 G1 X1 F1\nG1 X2\n", "p.ngc:2:1", "G93 needs F on every G1 block"),
    ("G93 G1 X1 F0\n", "p.ngc:1:11", "F0 in inverse-time mode"),
    ("G1 X1 F-5\n", "p.ngc:1:7", "negative feed"),
    ("G0 X1 N5\n", "p.ngc:1:7", "block number N must be the first word"),
    ("O1000 G21\n", "p.ngc:1:1", "program number O must stand alone"),
    ("G0 X1e5\n", "p.ngc:1:6", "E word"),
    ("G0 X1 A3\n", "p.ngc:1:7", "no A axis"),
    ("G0 X1 U3\n", "p.ngc:1:7", "no U axis"),
    ("G0 X1 T3\n", "p.ngc:1:7", "word T3 cannot be interpreted"),
    ("G0 X1 #1\n", "p.ngc:1:7", "unexpected character '#'"),
    ("G0 X1 %\n", "p.ngc:1:7", "'%' must stand alone"),
    ("G0 X1é\n", "p.ngc:1:6", "unexpected character 'é'"),
    ("G4\n", "p.ngc:1:1", "G4 without a dwell time"),
    ("G4 P-1\n", "p.ngc:1:4", "negative dwell time"),
    ("G1 X0 F1\nG4 P1 F2 X3\nM2\n", None, None),
    ("P1\n", "p.ngc:1:1", "P word without G4"),
    ("Q1\n", "p.ngc:1:1", "Q word without G64"),
    ("M3 M5\n", "p.ngc:1:1", "laser on and off codes in one block"),
    ("M3.5\n", "p.ngc:1:1", "not an M code"),
    ("G80 X1\n", "p.ngc:1:5", "after G80"),
    ("G0 X" + "9" * 400 + "\n", "p.ngc:1:4", "number out of range"),
    ("(fine)\nG0 X1\nG1 X2 F1\nG1 X3 Y1 Y2 G7000\n", "p.ngc:4:10", "more than one Y word"),
    ("G0 X1\nG1 X3 F1 G7000 Y1 Y2\n", "p.ngc:2:10", "unknown G code G7000"),
])
def test_errors_name_file_line_column(text, where, message):
    if where is None:
        parse_nc(text, "p.ngc")
        return
    with pytest.raises(InputError) as info:
        parse_nc(text, "p.ngc")
    s = str(info.value)
    assert s.startswith(where + ": "), s
    assert message in s


def test_dialect_specific_codes():
    assert parse_nc("G71 G90 G94\nG0 X1\nM30\n", "s.mpf", dialect="sinumerik").n_blocks == 1
    with pytest.raises(InputError, match=r"s.ngc:1:1: unknown G code G71 \(dialect linuxcnc\)"):
        parse_nc("G71 G90 G94\nG0 X1\nM30\n", "s.ngc", dialect="linuxcnc")
    with pytest.raises(InputError, match="Sinumerik gives the dwell as G4 F"):
        parse_nc("G4 P1\n", "s.mpf", dialect="sinumerik")
    with pytest.raises(InputError, match="G4 without a dwell time: write G4 P<seconds>"):
        parse_nc("G4 F2\n", "s.ngc", dialect="linuxcnc")


def test_read_nc_missing_file(tmp_path):
    with pytest.raises(InputError, match="NC program not found"):
        read_nc(str(tmp_path / "none.ngc"))
    f = tmp_path / "p.ngc"
    f.write_bytes(b"G0 X1\n\xff\n")
    with pytest.raises(InputError, match=r"p.ngc:2:1: not UTF-8"):
        read_nc(str(f))


def test_parse_one_million_blocks():
    """1e6 laserpose-style blocks parse to the values written (the bulk path; its speed is the
    benchmark's ``verify`` stage, benchmarks/run.py)."""
    from laserpose.io.textfmt import fixed_lines
    n = 1_000_000
    rng = np.random.default_rng(0)
    v = np.column_stack([rng.uniform(0, 4500, n), rng.uniform(0, 2500, n), rng.uniform(0, 1000, n),
                         rng.uniform(-135, 135, n), rng.uniform(-360, 360, n), rng.uniform(1, 1e5, n)])
    body = fixed_lines([b"G1 X", b" Y", b" Z", b" B", b" C", b" F"], v, [4, 4, 4, 5, 5, 4])[0].tobytes().decode()
    text = "G21 G90 G94\nG0 X1 Y2 Z3 B4 C5\nM3\nG93\n" + body + "M5\nG94\nM2\n"
    nc = parse_nc(text, "big.ngc")
    assert nc.n_blocks == n + 1
    k = rng.integers(0, n, 50)
    assert np.array_equal(nc.pose[k + 1], rounded(v[k, :5]))
    assert np.array_equal(nc.feed[k + 1], [float(f"{f:.4f}") for f in v[k, 5]])


_WORDS = ["G0", "G1", "G4", "G93", "G94", "G20", "G21", "G91", "G80", "G64", "G71", "G04", "M3", "M5",
          "M2", "M30", "M62", "X1", "Y-2", "Z.5", "B10", "C-20", "F100", "F0", "F-1", "P0.5", "P1000",
          "Q1", "S1000", "N10", "O1", "A1", "X2", "(retract)", "; approach"]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(st.sampled_from(_WORDS), max_size=6), max_size=12),
       st.sampled_from(ncparse.DIALECTS))
def test_parse_nc_gives_blocks_or_an_input_error(lines, dialect):
    text = "\n".join(" ".join(w) for w in lines)
    try:
        nc = parse_nc(text, "f.ngc", dialect=dialect)
    except InputError as exc:
        assert str(exc).startswith("f.ngc:")
        return
    m = nc.n_blocks
    assert nc.pose.shape == (m, 5)
    assert len(nc.feed) == len(nc.laser) == len(nc.marker) == len(nc.motion) == m
    assert np.all(np.diff(nc.line) > 0)


# --- against LinuxCNC's interpreter --------------------------------------------


@st.composite
def linuxcnc_programs(draw):
    """Valid LinuxCNC programs of straight moves: (text, number of moves)."""
    def num(dec):
        return f"{draw(st.integers(-99999, 99999)) / 10 ** dec:.{dec}f}"
    lines = ["G21 G90 G94", "G0 " + " ".join(f"{a}{num(3)}" for a in "XYZBC")]
    moves = 1
    inv = False
    for k in range(draw(st.integers(0, 12))):
        kind = draw(st.integers(0, 5))
        if kind == 0:
            lines.append(draw(st.sampled_from(["M3", "M5", "G4 P0.25", "(note)", "G64 P0.01"])))
            continue
        if kind == 1:
            inv = not inv
            lines.append("G93" if inv else "G94")
        axes = draw(st.lists(st.sampled_from("XYZBC"), min_size=1, max_size=5, unique=True))
        words = " ".join(f"{a}{num(draw(st.integers(0, 4)))}" for a in axes)
        g = draw(st.sampled_from(["G0", "G1", "g01", "G1"]))
        f = f" F{draw(st.integers(1, 99999)) / 10:.1f}" if g != "G0" else ""
        lines.append(f"N{k + 1} {g} {words}{f}")
        moves += 1
    lines.append("M2")
    return "\n".join(lines) + "\n", moves


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(linuxcnc_programs())
def test_parser_agrees_with_rs274(tmp_path_factory, prog):
    import rs274  # tests/rs274.py, the helper that runs LinuxCNC's interpreter
    rs274.require_rs274()   # skips without rs274 (fails when CI=true)
    text, moves = prog
    path = tmp_path_factory.mktemp("rs") / "p.ngc"
    path.write_text(text)
    ref = rs274.run_rs274(path)
    nc = parse_nc(text, str(path), dialect="linuxcnc")
    assert nc.n_blocks == len(ref) == moves
    assert [("STRAIGHT_TRAVERSE", "STRAIGHT_FEED")[k] for k in nc.motion] == [r[0] for r in ref]
    assert np.allclose(nc.pose, [r[1] for r in ref], rtol=0, atol=5.1e-5)


# ---------------------------------------------------------------------------
# verify_program
# ---------------------------------------------------------------------------


def test_exact_program_verifies():
    cl = cl_of(POSES)
    rep = verify_program(parse_nc(program(POSES), "p.ngc"), cl, MACHINE)
    assert rep.ok, rep.problems
    assert rep.problems == []
    assert rep.n_blocks == 5 and rep.n_points == 5 and rep.n_needed == 5
    assert rep.match.tolist() == [0, 1, 2, 3, 4]
    assert rep.max_tip_mm < 1e-9 and rep.max_axis_deg < 1e-9
    assert "OK" in rep.format()
    assert rep.check() is rep


def test_altered_x_by_0_01_mm():
    cl = cl_of(POSES)
    bad = [list(p) for p in POSES]
    bad[2][0] += 0.01
    rep = verify_program(parse_nc(program(bad, model_feeds(POSES)), "p.ngc"), cl, MACHINE)
    assert rep.max_tip_mm == pytest.approx(0.01, abs=1e-9)
    assert rep.max_axis_deg < 1e-9
    assert not rep.ok
    assert len(rep.problems) == 1
    assert rep.problems[0].startswith("line 8: tip 0.010000 mm")
    assert "CL point 2 (cl.csv:3)" in rep.problems[0]
    # within a looser tolerance it passes
    assert verify_program(parse_nc(program(bad, model_feeds(POSES)), "p.ngc"), cl, MACHINE, tol_mm=0.0101).ok


def test_altered_b_and_c_by_0_01_deg():
    cl = cl_of(POSES)
    d = 0.01
    bad = [list(p) for p in POSES]
    bad[3][3] += d                      # B: the axis turns by exactly d
    rep = verify_program(parse_nc(program(bad), "p.ngc"), cl, MACHINE)
    assert rep.max_axis_deg == pytest.approx(d, abs=1e-9)
    assert rep.max_tip_mm == pytest.approx(2 * L2 * math.sin(math.radians(d) / 2), abs=1e-9)
    assert rep.problems[0].startswith("line 9: ")
    bad = [list(p) for p in POSES]
    bad[1][4] += d                      # C: the axis turns by 2 asin(sin B sin(d/2))
    rep = verify_program(parse_nc(program(bad), "p.ngc"), cl, MACHINE)
    b = math.radians(POSES[1][3])
    h = math.radians(d) / 2
    assert rep.max_axis_deg == pytest.approx(math.degrees(2 * math.asin(math.sin(b) * math.sin(h))), abs=1e-9)
    # tip: the L2 sin B circle and the L1 offset both turn by d about Z
    r = math.hypot(L2 * math.sin(b), L1)
    assert rep.max_tip_mm == pytest.approx(2 * r * math.sin(h), abs=1e-9)
    assert not rep.ok and rep.problems[0].startswith("line 7: ")


def test_g93_block_times_are_60_over_f():
    ts = [0.5, 1.0, 8.0, 60.0]
    text = program(POSES, feeds=[60.0 / t for t in ts])
    rep = verify_program(parse_nc(text, "p.ngc"), cl_of(POSES), MACHINE)
    assert rep.block_times.tolist() == [0.0] + ts         # the first G0 is not timed
    assert rep.total_time_s == sum(ts)


def test_g94_block_times_by_linuxcnc_rule():
    text = ("G21 G90 G94\n"
            "G0 X0 Y0 Z0 B0 C0\n"
            "G1 X3 Y4 F600\n"            # 5 mm at 600 mm/min: 0.5 s
            "G1 B30 C40 F100\n"          # rotary only: 50 deg at 100 deg/min: 30 s
            "G1 X6 Y8 B0 C0 F300\n"      # XYZ moves: 5 mm at 300 mm/min (B, C ignored): 1 s
            "G1 X6\n"                    # nothing moves: 0 s
            "G20 G1 X1 Y0 F10\n"         # G20: from (6, 8) mm to (25.4, 0) mm at 10 in/min
            "M2\n")
    nc = parse_nc(text, "p.ngc")
    rep = verify_program(nc, CLData.from_arrays(np.zeros((1, 3)), [[0, 0, 1]]), MACHINE.with_changes(
        x_mm=(-math.inf, math.inf), y_mm=(-math.inf, math.inf), z_mm=(-math.inf, math.inf)))
    t_inch = math.hypot(25.4 - 6, 8) / 25.4 / 10 * 60
    assert rep.block_times.tolist()[:5] == [0.0, 0.5, 30.0, 1.0, 0.0]
    assert rep.block_times[5] == pytest.approx(t_inch, rel=1e-12)


def test_g0_block_times_by_eq_12():
    m = MACHINE.with_changes(rapid_mm_min=18000.0)  # 0.3 m/s; k_dl 0.15 m/rad
    text = ("G21 G90\n"
            "G0 X1000 Y1000 Z500 B0 C0\n"
            "G0 X1300\n"                 # tip moves 0.3 m: 1 s
            "G0 C90\n"                   # B = 0: tip swings by L1 sqrt(2); C turns pi/2
            "M2\n")
    rep = verify_program(parse_nc(text, "p.ngc"), CLData.from_arrays(np.zeros((1, 3)), [[0, 0, 1]]), m)
    L = math.sqrt((0.3 * math.sqrt(2)) ** 2 + (0.15 * math.pi / 2) ** 2)
    assert rep.block_times[0] == 0.0
    assert rep.block_times[1] == pytest.approx(1.0, rel=1e-12)
    assert rep.block_times[2] == pytest.approx(L / 0.3, rel=1e-12)


def test_limits_inclusive_with_tolerance():
    base = [(4500.0, 2500.0, 1000.0, 135.0, 360.0), (0.0, 0.0, 0.0, -135.0, -360.0),
            (4500.0, 1.0, 1.0, 0.0, 0.0)]
    rep = verify_program(parse_nc(program(base), "p.ngc"), cl_of(base), MACHINE)
    assert rep.ok, rep.problems                        # exactly on every limit
    out = [(4500.0001, 2500.0, 1000.0, 135.0, 360.0), (0.0, -0.0001, 0.0, -135.00001, -360.0),
           (1.0, 1.0, 1000.0001, 0.0, 360.00001)]
    rep = verify_program(parse_nc(program(out), "p.ngc"), cl_of(out), MACHINE)
    assert not rep.ok
    assert rep.out_of_limits.tolist() == [0, 1, 2]
    assert rep.max_tip_mm < 1e-9
    assert rep.problems == [
        "line 4: X 4500.0001 mm outside [0, 4500]",
        "line 7: Y -0.0001 mm outside [0, 2500], B -135.00001 deg outside [-135, 135]",
        "line 8: Z 1000.0001 mm outside [0, 1000], C 360.00001 deg outside [-360, 360]",
    ]


def test_block_count_mismatch():
    cl = cl_of(POSES)
    rep = verify_program(parse_nc(program(POSES[:4]), "p.ngc"), cl, MACHINE)
    assert not rep.ok
    assert rep.problems == ["after line 9: 1 CL point has no motion block (the first: CL point 4 (cl.csv:5))"]
    rep = verify_program(parse_nc(program(POSES + [POSES[0]]), "p.ngc"), cl, MACHINE)
    assert not rep.ok
    assert rep.match.tolist() == [0, 1, 2, 3, 4, -2]
    assert rep.problems == ["line 11: 1 motion block from here on matches no CL point (the CL data has 5 points)"]
    assert rep.max_tip_mm < 1e-9


def test_repeated_points_may_have_no_block():
    cl = cl_of([POSES[0], POSES[1], POSES[1], POSES[1], POSES[2], POSES[3], POSES[3]])
    rep = verify_program(parse_nc(program(POSES[:4]), "p.ngc"), cl, MACHINE)
    assert rep.ok, rep.problems
    assert rep.match.tolist() == [0, 1, 4, 5]
    assert rep.n_needed == 4
    # a zero-length block for a repeat is fine too
    rep = verify_program(parse_nc(program([POSES[0], POSES[1], POSES[1], POSES[2], POSES[3]]), "p.ngc"),
                         cl, MACHINE)
    assert rep.ok and rep.match.tolist() == [0, 1, 2, 4, 5]
    # but a missing block for a point that is no repeat is not
    rep = verify_program(parse_nc(program([POSES[0], POSES[2], POSES[3]]), "p.ngc"), cl, MACHINE)
    assert not rep.ok


def test_retract_and_approach_blocks_match_no_point():
    """Laser-off blocks along the tool axis of a contour's last point (retract) and first point
    (approach start), ``retract_mm`` long, match no CL point (SPEC 8); a comment makes nothing a
    retract: an off-axis or too long "retract" is refused."""
    contour = [0, 0, 0, 1, 1]
    cl = cl_of(POSES, contour)
    m = MACHINE.with_changes(nc=NCSettings(retract_mm=5.0))

    def lifted(k, r):
        p = list(rounded(POSES)[k])
        p[:3] = np.asarray(p[:3]) + r * cl.axis[k]
        return "G0 " + fmt_pose(p)

    f = model_feeds(POSES)

    def text(retract, approach):
        return ("G21 G90 G94\nG0 " + fmt_pose(POSES[0]) + "\nM3\nG93\n"
                + "".join(f"G1 {fmt_pose(POSES[k])} F{f[k - 1]:.4f}\n" for k in (1, 2))
                + f"M5\n{retract} (retract)\n{approach} (approach start)\nG0 {fmt_pose(POSES[3])}\nM3\n"
                + f"G1 {fmt_pose(POSES[4])} F{f[3]:.4f}\nM5\nM2\n")

    rep = verify_program(parse_nc(text(lifted(2, 5), lifted(3, 5)), "p.ngc"), cl, m)
    assert rep.ok, rep.problems
    assert rep.match.tolist() == [0, 1, 2, -1, -1, 3, 4]
    assert rep.n_needed == 7
    up = list(rounded(POSES)[2])
    up[2] += 5.0      # straight up, not along the tool axis: no retract, whatever its comment says
    for retract, approach in ((f"G0 {fmt_pose(up)}", lifted(3, 5)), (lifted(2, 10), lifted(3, 5)),
                              (lifted(2, 5), lifted(3, 7))):
        rep = verify_program(parse_nc(text(retract, approach), "p.ngc"), cl, m)
        assert not rep.ok
    rep = verify_program(parse_nc(text(lifted(2, 5), lifted(3, 5)), "p.ngc"), cl, MACHINE)   # no retract
    assert not rep.ok


def test_laser_per_contour():
    contour = [0, 0, 0, 1, 1]
    cl = cl_of(POSES, contour)
    # right: off for the first move and the move between contours
    f = [f"F{v:.4f}" for v in model_feeds(POSES)]   # the rapid feed is the feed (ESAMO-2545)
    text = ("G21 G90 G94\nG0 " + fmt_pose(POSES[0]) + "\nM3\nG93\n"
            + "".join(f"G1 {fmt_pose(p)} {f[k]}\n" for k, p in enumerate(POSES[1:3]))
            + "M5\nG1 " + fmt_pose(POSES[3]) + f" {f[2]}\nM3\nG1 " + fmt_pose(POSES[4]) + f" {f[3]}\nM5\nM2\n")
    rep = verify_program(parse_nc(text, "p.ngc"), cl, MACHINE)
    assert rep.ok, rep.problems
    # laser left on between the contours, and off while cutting contour 1
    wrong = ("G21 G90 G94\nG0 " + fmt_pose(POSES[0]) + "\nM3\nG93\n"
             + "".join(f"G1 {fmt_pose(p)} {f[k]}\n" for k, p in enumerate(POSES[1:4])) + "M5\nG1 "
             + fmt_pose(POSES[4]) + f" {f[3]}\nM2\n")
    rep = verify_program(parse_nc(wrong, "p.ngc"), cl, MACHINE)
    assert not rep.ok
    assert rep.laser_wrong.tolist() == [3, 4]
    assert rep.problems[0] == ("line 7: laser on during a move between contours (to CL point 3 "
                               "(cl.csv:4)); laser off is M5")
    assert rep.problems[1].startswith("line 9: laser off on 1 cutting block of contour '1'")
    # custom laser codes come from the machine
    m = MACHINE.with_changes(nc=NCSettings(laser_on="M10", laser_off="M11"))
    rep = verify_program(parse_nc(text.replace("M3", "M10").replace("M5", "M11"), "p.ngc"), cl, m)
    assert rep.ok, rep.problems


def test_via_points_and_first_move_laser():
    cl = cl_of(POSES, [0, 0, -1, 1, 1])
    text = program(POSES)   # M3 after the G0 and never off: blocks 2 and 3 are rapid moves
    rep = verify_program(parse_nc(text, "p.ngc"), cl, MACHINE)
    assert rep.laser_wrong.tolist() == [2, 3]
    assert "via point" in rep.problems[0] and "via point" in rep.problems[1]
    text = text.replace("M3\n", "").replace("%\nO1000 (test)\n", "M3\n")
    rep = verify_program(parse_nc(text, "p.ngc"), cl_of(POSES), MACHINE)
    assert rep.laser_wrong.tolist() == [0]
    assert "the first move" in rep.problems[0]


def test_unknown_axis_is_reported():
    text = "G21 G90\nG0 X1500 Y1200 Z700\nM3\nG93\nG1 " + fmt_pose(POSES[1]) + " F60\nM5\nM2\n"
    rep = verify_program(parse_nc(text, "p.ngc"), cl_of(POSES[:2]), MACHINE)
    assert not rep.ok
    assert rep.problems[0] == "line 2: B, C not known yet (no word for it before this block)"


def test_many_problems_are_capped():
    n = MAX_LISTED + 15
    poses = [(1000.0 + k, 1000.0, 500.0, 0.0, 10.0) for k in range(n)]
    cl = cl_of(poses)
    bad = [(x + 0.5, y, z, b, c) for (x, y, z, b, c) in poses]
    rep = verify_program(parse_nc(program(bad), "p.ngc"), cl, MACHINE)
    assert len(rep.problems) == MAX_LISTED + 1
    assert rep.problems[-1] == f"line {4 + MAX_LISTED + 2} and after: 15 more blocks out of tolerance"
    assert rep.max_tip_mm == pytest.approx(0.5, abs=1e-9)
    text = rep.format()
    assert "FAILED: 21 problems" in text and "... and 11 more" in text


def test_tolerances_checked():
    nc = parse_nc(program(POSES), "p.ngc")
    cl = cl_of(POSES)
    assert verify_program(nc, cl, MACHINE, tol_deg=0.0005).ok     # regular poses: to rounding
    with pytest.raises(InputError, match="--tol-mm must be a finite number >= 0"):
        verify_program(nc, cl, MACHINE, tol_mm=-1)
    with pytest.raises(InputError, match="--tol-mm must be a finite number >= 0"):
        verify_program(nc, cl, MACHINE, tol_mm=math.nan)
    assert verify_program(nc, cl, MACHINE.with_changes(singular_tol_deg=0.0), tol_deg=1e-6).ok


def test_check_raises_verify_error():
    bad = [list(p) for p in POSES]
    bad[1][1] -= 0.02
    rep = verify_program(parse_nc(program(bad, model_feeds(POSES)), "p.ngc"), cl_of(POSES), MACHINE)
    with pytest.raises(VerifyError, match=r"^p.ngc: 1 problem; first: line 7: tip 0.020000 mm") as info:
        rep.check()
    assert "\n" not in str(info.value)
    ok = verify_program(parse_nc(program(POSES), "p.ngc"), cl_of(POSES), MACHINE)
    assert ok.summary_line().startswith("p.ngc: OK: 5 motion blocks reach the 5 CL points of cl.csv")
    assert VerifyError.exit_code == 3


def test_verify_file(tmp_path):
    f = tmp_path / "p.ngc"
    f.write_text(program(POSES))
    assert verify_file(str(f), cl_of(POSES), MACHINE).ok
    with pytest.raises(InputError, match="NC program not found"):
        verify_file(str(tmp_path / "none.ngc"), cl_of(POSES), MACHINE)


# --- what laserpose itself writes ------------------------------------------------


def _two_contours():
    th = np.linspace(0, 2 * np.pi, 13)

    def loop(cx):
        xyz = np.column_stack([cx + 100 * np.cos(th), 1200 + 100 * np.sin(th), np.full(13, 200.0)])
        ax = np.column_stack([0.3 * np.cos(th), 0.3 * np.sin(th), np.ones(13)])
        return xyz, ax

    a, b = loop(1500.0), loop(2500.0)
    xyz = np.vstack([a[0], a[0][-1:], [[2000.0, 1200.0, 150.0]], b[0]])
    ax = np.vstack([a[1], a[1][-1:], [[0.0, 0.2, 1.0]], b[1]])
    contour = np.r_[np.zeros(14, int), -1, np.ones(13, int)]
    return CLData.from_arrays(xyz, ax, contour, ["a", "b"], path="two.csv")


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso", "sinumerik"])
@pytest.mark.parametrize("retract", [0.0, 5.0])
def test_programs_written_by_laserpose_verify(dialect, retract):
    from laserpose.nc import post
    from laserpose.core.program import optimize
    m = MACHINE.with_changes(nc=NCSettings(dialect=dialect, retract_mm=retract, pierce_dwell_s=0.25))
    cl = _two_contours()
    res = optimize(cl, m)
    opts = post.NCOptions(retract_mm=retract, pierce_dwell_s=0.25, block_numbers=retract > 0)
    text = post.write_program(res, post.DIALECTS[dialect], opts).decode()
    nc = parse_nc(text, f"p.{dialect}", dialect=dialect)
    rep = verify_program(nc, cl, m)
    assert rep.ok, rep.problems
    assert rep.n_blocks == cl.n - 1 + (2 if retract else 0)     # one repeat; retract + approach start
    assert rep.max_tip_mm < 2e-4 and rep.max_axis_deg < 2e-5
    assert rep.total_time_s == pytest.approx(res.time.sum(), rel=1e-5)
    assert rep.dwell_time_s == pytest.approx(0.5)


def test_singular_pose_within_singular_tolerance():
    """A vertical-axis pose (B = 0) may miss its CL axis by up to singular_tol_deg (SPEC 2)."""
    poses = [(1500.0, 1200.0, 700.0, 0.0, 30.0), (1510.0, 1200.0, 700.0, 0.0, 30.0)]
    cl = cl_of(poses)
    for tilt, ok in ((MACHINE.singular_tol_deg, True), (0.0011, False)):
        d = math.radians(tilt)
        cl.axis[1] = [math.sin(d), 0.0, math.cos(d)]
        rep = verify_program(parse_nc(program(poses), "p.ngc"), cl, MACHINE)
        assert rep.max_axis_deg == pytest.approx(tilt, rel=1e-9)
        assert rep.ok is ok


def _tilted(cl, k, deg):
    """``cl`` with CL point k's tool axis tilted ``deg`` further from the vertical, its azimuth kept."""
    axis = np.array(cl.axis, float).reshape(-1, 3)
    beta = math.atan2(math.hypot(axis[k, 0], axis[k, 1]), axis[k, 2]) + math.radians(deg)
    az = math.atan2(axis[k, 1], axis[k, 0])
    axis[k] = (math.sin(beta) * math.cos(az), math.sin(beta) * math.sin(az), math.cos(beta))
    return CLData.from_arrays(np.array(cl.xyz, float), axis, None, path=cl.path)


def test_singular_slack_only_at_singular_points():
    """SPEC 2: a singular pose (B = 0) may be off its CL axis by singular_tol_deg; every other pose
    reproduces its CL axis to rounding. The slack of the singular points once applied to all: on a
    machine with singular_tol_deg 0.5, a block 0.3 deg off a regular CL axis passed, and inner
    blocks of a segment that turns the axis about a standing tip were taken for its end."""
    m = MACHINE.with_changes(singular_tol_deg=0.5)
    poses = [(1500.0, 1200.0, 700.0, 0.0, 0.0), (1510.0, 1200.0, 700.0, 0.0, 0.0),
             (1520.0, 1200.0, 700.0, 10.0, 20.0), (1530.0, 1200.0, 700.0, 10.0, 20.0)]
    nc = parse_nc(program(poses), "p.ngc")
    cl = cl_of(poses)
    assert verify_program(nc, cl, m).ok
    # CL point 1 at 0.3 deg from the vertical (singular at 0.5): its B = 0 pose is 0.3 deg off it
    rep = verify_program(nc, _tilted(cl, 1, 0.3), m)
    assert rep.ok, rep.problems
    assert rep.axis_deg[1] == pytest.approx(0.3, abs=1e-6) and rep.match[1] == 1
    # ... not at singular_tol_deg 0.2, nor is a regular CL point 0.3 deg off its pose
    rep = verify_program(nc, _tilted(cl, 1, 0.3), MACHINE.with_changes(singular_tol_deg=0.2))
    assert not rep.ok
    rep = verify_program(nc, _tilted(cl, 2, 0.3), m)
    assert not rep.ok and any("line 8:" in p and "tool axis 0.300000 deg" in p for p in rep.problems), rep.problems
    assert verify_program(nc, _tilted(cl, 2, 0.3), m, tol_deg=0.31).ok


def test_axis_turning_about_a_standing_tip_on_a_machine_with_a_large_singular_tol(tmp_path):
    """The fuzzer's machine (singular_tol_deg 1) and CL data: a segment that turns the tool axis by
    90 deg of azimuth at 5.7 deg tilt about a standing tip. Its linearised blocks near the end are
    within 1 deg of the end's axis; they were taken for the end point, and the program failed its
    own verification (exit 3)."""
    from laserpose import api
    path = tmp_path / "part.csv"
    path.write_text("x,y,z,i,j,k,contour\n2000,1200,100,0.1,0,0.99498743710662,a\n"
                    "2010,1200,100,0.1,0,0.99498743710662,a\n2010,1200,100,0,0.1,0.99498743710662,a\n"
                    "2100,1300,100,0,0,1,b\n2110,1300,100,0,0,1,b\n")
    cl = api.read_cl(path)
    for sing in (0.1, 1.0):
        m = load_machine("esamo-2545").with_changes(singular_tol_deg=sing)
        for output in ("joint", "tcp"):
            opt = api.optimize(cl, m, output=output)
            text = bytes(opt.nc_unchecked()).decode()
            rep = verify_program(parse_nc(text, "p.ngc"), cl, m, output=output, tip_tol=m.cut.tip_tol_mm,
                                 axis_tol=m.cut.axis_tol_deg)
            assert rep.ok, (sing, output, rep.problems[:3])
            # every block matched to CL point 2 is the segment's end: one block, within rounding
            assert int(np.sum(rep.match == 2)) == 1
            k = int(np.flatnonzero(rep.match == 2)[0])
            assert rep.axis_deg[k] < 1e-4
