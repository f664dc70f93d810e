"""Fuzzing every reader and the CLI (hypothesis, bounded; deterministic with derandomize).

Readers (CL CSV, APT, machine TOML, NC programs) may only succeed or raise
``laserpose.errors.InputError``; what they return on success must be sane (finite
numbers, unit tool axes, increasing line numbers). The CLI may only exit 0, or 2 with one
line on stderr (3 for ``verify``), never with a traceback. Inputs: random text, random
bytes, and mutations of valid files (fields dropped, duplicated or corrupted, lines
dropped or duplicated, characters and bytes inserted).

For large CSV texts, the fast CL CSV parser must give exactly what the precise one gives
(same points, or the same message).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
from clirun import run_main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laserpose.core.demo import demo_csv_text
from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.io import clcsv
from laserpose.io.apt import parse_apt
from laserpose.machine import load_machine, parse_machine_text
from laserpose.nc.parser import parse_nc

FUZZ = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
FUZZ_CLI = settings(FUZZ, max_examples=150)

ROOT = Path(__file__).resolve().parents[1]
PRESET_TOML = (ROOT / "src" / "laserpose" / "machine" / "presets" / "esamo-2545.toml").read_text("utf-8")

VALID_CSV = ("# CL data\nx,y,z,i,j,k,contour\n"
             "2000,1200,100,0.1,0,0.99498743710662,a\n"
             "2010,1200,100,0.1,0,0.99498743710662,a\n"
             "2010,1200,100,0,0.1,0.99498743710662,a\n"
             "2100,1300,100,0,0,1,b\n"
             "2110,1300,100,0,0,1,b\n")
VALID_CSV_PLAIN = ("2000 1200 100 0.1 0 0.99498743710662\n"
                   "2010 1200 100 0.1 0 0.99498743710662\n"
                   "2020 1205 100 0.1 0 0.99498743710662\n")
VALID_APT = ("$$ test\nPARTNO/FUZZ\nUNITS/MM\nFEDRAT/18000,MMPM\nTLAXIS/0.1,0,0.99498743710662\n"
             "GOTO/2000,1200,100\nGOTO/2010,$\n1200,100\nRAPID\nGOTO/2050,1250,150,0,0,1\n"
             "RAPID\nGOTO/2100,1300,100,0.1,0,0.99498743710662\nGOTO/2110,1300,100\nCUTCOM/OFF\nFINI\n")

# Tokens that replace a field.
TOKENS = ["", " ", "nan", "NaN", "-nan", "inf", "-Infinity", "1e5", "-0", "0", "+1", "1.", ".5", "1E-3",
          "1e-300", "4.9e-324", "x", "X", "1.2.3", "0x10", "1_0", "+", "-", ".", "1e", "e5", "--1", "1e+",
          "\u0661\u0662", "\uff11", "\t", "#", ",", ";", "\"1\"", "'", "0.1000000000000000055511151231257827",
          "123456789012345678901234567890", "0.99498743710662", "contour", "a", "GOTO/", "$", "$$", "(", ")",
          "\x00", "\x0b", "\ufeff", "é"]
HUGE = ["1e200", "-1e250", "1e300", "1e308", "1.7976931348623157e308", "1e400", "-1e999"]


def edits(tokens):
    """A strategy of edit lists applied by :func:`mutate`."""
    op = st.one_of(
        st.tuples(st.just("drop_line"), st.integers(0, 10 ** 6)),
        st.tuples(st.just("dup_line"), st.integers(0, 10 ** 6)),
        st.tuples(st.just("swap_lines"), st.integers(0, 10 ** 6), st.integers(0, 10 ** 6)),
        st.tuples(st.just("drop_field"), st.integers(0, 10 ** 6), st.integers(0, 10 ** 6)),
        st.tuples(st.just("dup_field"), st.integers(0, 10 ** 6), st.integers(0, 10 ** 6)),
        st.tuples(st.just("corrupt_field"), st.integers(0, 10 ** 6), st.integers(0, 10 ** 6),
                  st.sampled_from(tokens)),
        st.tuples(st.just("float_field"), st.integers(0, 10 ** 6), st.integers(0, 10 ** 6),
                  st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6)),
        st.tuples(st.just("insert_text"), st.integers(0, 10 ** 6), st.text(max_size=6)),
        st.tuples(st.just("delete_span"), st.integers(0, 10 ** 6), st.integers(1, 8)),
    )
    return st.lists(op, min_size=1, max_size=4)


def _split_fields(line):
    sep = "," if "," in line else " "
    return line.split(sep), sep


def mutate(text: str, ops) -> str:
    lines = text.split("\n")
    for o in ops:
        kind = o[0]
        if kind == "drop_line" and lines:
            del lines[o[1] % len(lines)]
        elif kind == "dup_line" and lines:
            k = o[1] % len(lines)
            lines.insert(k, lines[k])
        elif kind == "swap_lines" and lines:
            a, b = o[1] % len(lines), o[2] % len(lines)
            lines[a], lines[b] = lines[b], lines[a]
        elif kind in ("drop_field", "dup_field", "corrupt_field", "float_field") and lines:
            k = o[1] % len(lines)
            f, sep = _split_fields(lines[k])
            q = o[2] % len(f)
            if kind == "drop_field":
                del f[q]
            elif kind == "dup_field":
                f.insert(q, f[q])
            elif kind == "corrupt_field":
                f[q] = o[3]
            else:
                f[q] = repr(o[3])
            lines[k] = sep.join(f)
        elif kind == "insert_text":
            t = "\n".join(lines)
            p = o[1] % (len(t) + 1)
            lines = (t[:p] + o[2] + t[p:]).split("\n")
        elif kind == "delete_span":
            t = "\n".join(lines)
            p = o[1] % (len(t) + 1)
            lines = (t[:p] + t[p + o[2]:]).split("\n")
    return "\n".join(lines)


def check_cl(cl: CLData):
    """What a reader returns on success."""
    assert isinstance(cl, CLData)
    assert cl.n >= 1
    assert cl.xyz.shape == (cl.n, 3) and cl.axis.shape == (cl.n, 3)
    assert np.all(np.isfinite(cl.xyz)), "a non-finite coordinate was accepted"
    assert np.all(np.isfinite(cl.axis))
    np.testing.assert_allclose(np.linalg.norm(cl.axis, axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(np.diff(cl.lines) >= 0) and cl.lines.min() >= 1
    assert len(cl.contour) == cl.n
    labelled = cl.contour[cl.contour >= 0]
    if labelled.size:
        assert labelled.min() == 0 and labelled.max() == len(cl.labels) - 1
    assert 0 <= cl.normalized_axes <= cl.n


def check_message(exc: InputError, path: str):
    msg = str(exc)
    assert "\n" not in msg, f"message of more than one line: {msg!r}"
    assert msg.startswith(path), f"message does not name the file: {msg!r}"


def read_or_refuse(parser, text, path):
    try:
        out = parser(text, path)
    except InputError as exc:
        check_message(exc, path)
        return None
    return out


# ----------------------------------------------------------------------------------------------
# CL CSV

CSV_ALPHABET = st.sampled_from(list("0123456789.,;+-eE \t\n\r#xyzijkcontourXYZIJK_") + ["nan", "inf", "\u2028",
                                                                                      "\x0c", "\ufeff", "é"])


@FUZZ
@given(text=st.one_of(st.text(max_size=200), st.lists(CSV_ALPHABET, max_size=120).map("".join)))
def test_csv_random_text(text):
    cl = read_or_refuse(clcsv.parse_cl_csv, text, "fuzz.csv")
    if cl is not None:
        check_cl(cl)


@FUZZ
@given(base=st.sampled_from([VALID_CSV, VALID_CSV_PLAIN]), ops=edits(TOKENS))
def test_csv_mutations(base, ops):
    cl = read_or_refuse(clcsv.parse_cl_csv, mutate(base, ops), "fuzz.csv")
    if cl is not None:
        check_cl(cl)


@FUZZ
@given(base=st.sampled_from([VALID_CSV, VALID_CSV_PLAIN]), ops=edits(HUGE))
def test_csv_mutations_huge_numbers(base, ops):
    cl = read_or_refuse(clcsv.parse_cl_csv, mutate(base, ops), "fuzz.csv")
    if cl is not None:
        check_cl(cl)


# The fast CSV parser (large texts) against the precise one.

def _big_base():
    text = demo_csv_text(1000).replace("x,y,z,i,j,k", "x,y,z,i,j,k,contour")
    lines = text.split("\n")
    out = []
    for k, ln in enumerate(lines):
        if ln and ln[0].isdigit() or (ln[:1] == "-"):
            ln = f"{ln},{'loop' if k < 600 else 'second'}"
        out.append(ln)
    return "\n".join(out)


BIG = _big_base()
BIG_PLAIN = demo_csv_text(1000).split("\n", 2)[2]          # no comment, no header: six columns
VALID_NUMBERS = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.floats(min_value=-5000, max_value=5000).map(lambda v: f"{v:.17g}"),
    st.floats(min_value=-5000, max_value=5000).map(lambda v: f"{v:.25f}"),
    st.from_regex(r"\A[+-]?(\d{1,25}(\.\d{0,30})?|\.\d{1,30})([eE][+-]?\d{1,3})?\Z"),
    st.sampled_from(["4.9e-324", "2.2250738585072014e-308", "2.2250738585072011e-308", "1.7976931348623157e308",
                     "9007199254740993", "0.1", "1e23", "8.98846567431158e307", "0.000000000000000000001",
                     "2.5e-324", "1e-400", "-0.0", "00012", "1.", ".5"]),
)


@st.composite
def big_texts(draw):
    base = draw(st.sampled_from([BIG, BIG_PLAIN]))
    ops = draw(st.lists(st.one_of(
        st.tuples(st.just("float_text"), st.integers(0, 10 ** 6), st.integers(0, 10 ** 6), VALID_NUMBERS),
        edits(TOKENS + HUGE).map(lambda e: ("edits", e)),
        st.tuples(st.just("crlf")),
        st.tuples(st.just("tabs")),
    ), min_size=1, max_size=5))
    text = base
    for o in ops:
        if o[0] == "float_text":
            lines = text.split("\n")
            k = o[1] % len(lines)
            f, sep = _split_fields(lines[k])
            f[o[2] % len(f)] = o[3]
            lines[k] = sep.join(f)
            text = "\n".join(lines)
        elif o[0] == "edits":
            text = mutate(text, o[1])
        elif o[0] == "crlf":
            text = text.replace("\n", "\r\n")
        else:
            text = text.replace(",", "\t")
    return text


def _outcome(parser, text):
    try:
        cl = parser(text, "big.csv")
    except InputError as exc:
        return ("error", str(exc))
    return ("ok", cl)


@settings(FUZZ, max_examples=100)
@given(text=big_texts())
def test_csv_fast_parser_matches_precise(text):
    fast = _outcome(clcsv.parse_cl_csv, text)
    precise = _outcome(clcsv.parse_cl_csv_precise, text)
    assert fast[0] == precise[0], (fast, precise)
    if fast[0] == "error":
        assert fast[1] == precise[1]
        return
    a, b = fast[1], precise[1]
    np.testing.assert_array_equal(a.xyz, b.xyz)      # bit for bit: both must be correctly rounded
    np.testing.assert_array_equal(a.axis, b.axis)
    np.testing.assert_array_equal(a.contour, b.contour)
    np.testing.assert_array_equal(a.lines, b.lines)
    assert a.labels == b.labels and a.normalized_axes == b.normalized_axes


MIDDLE_INSERTS = ["\n", "\n\n", "\n# comment\n", "#", "\r\n", "\r", " ", ",", "x", "nan", "\n1,2,3\n",
                  "\n2000,1200,100,0,0,1\n", "\n2000,1200,100,0,0,1,extra\n", "1e400", "0,0,0", "\t"]


@st.composite
def texts_edited_inside(draw):
    """A large text with a few edits (lines, comments, glitches) at places all through it."""
    base = draw(st.sampled_from([BIG, BIG_PLAIN]))
    text = base
    for _ in range(draw(st.integers(1, 3))):
        frac = draw(st.sampled_from([k / 8 for k in range(1, 8)] + [1 / 3, 2 / 3]))
        pos = int(len(text) * frac) + draw(st.integers(-300, 300))
        pos = min(max(pos, 0), len(text))
        if draw(st.booleans()):
            text = text[:pos] + draw(st.sampled_from(MIDDLE_INSERTS)) + text[pos:]
        else:
            text = text[:pos] + text[pos + draw(st.integers(1, 40)):]
    return text


@settings(FUZZ, max_examples=100)
@given(text=texts_edited_inside())
def test_csv_fast_parser_matches_precise_after_edits(text):
    """Edits all through a large text (polars reads it, or leaves it to the precise parser)."""
    fast = _outcome(clcsv.parse_cl_csv, text)
    precise = _outcome(clcsv.parse_cl_csv_precise, text)
    assert fast[0] == precise[0], (fast, precise)
    if fast[0] == "error":
        assert fast[1] == precise[1]
        return
    a, b = fast[1], precise[1]
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.axis, b.axis)
    np.testing.assert_array_equal(a.contour, b.contour)
    np.testing.assert_array_equal(a.lines, b.lines)
    assert a.labels == b.labels and a.normalized_axes == b.normalized_axes


@settings(FUZZ, max_examples=100)
@given(number=VALID_NUMBERS)
def test_csv_fast_parser_numbers_are_pythons_float(number):
    """Every number the fast parser accepts is Python's float() of the text, bit for bit."""
    text = BIG_PLAIN
    lines = text.split("\n")
    f = lines[500].split(",")
    f[0] = number
    lines[500] = ",".join(f)
    text = "\n".join(lines)
    fast = _outcome(clcsv.parse_cl_csv, text)
    precise = _outcome(clcsv.parse_cl_csv_precise, text)
    assert fast[0] == precise[0]
    if fast[0] == "ok":
        assert fast[1].xyz[500, 0] == precise[1].xyz[500, 0] == float(number)
    else:
        assert fast[1] == precise[1]


# ----------------------------------------------------------------------------------------------
# APT

APT_ALPHABET = st.sampled_from(["GOTO/", "TLAXIS/", "RAPID", "UNITS/", "MM", "INCHES", "FEDRAT/", "$", "$$",
                                ",", "/", "\n", " ", "0", "1", "2000", "1200", "100", ".", "-", "e", "nan",
                                "0.1", "0.995", "FINI", "CUTCOM", "\r\n", "\t", "é", "\x0c"])


@FUZZ
@given(text=st.one_of(st.text(max_size=200), st.lists(APT_ALPHABET, max_size=80).map("".join)))
def test_apt_random_text(text):
    cl = read_or_refuse(parse_apt, text, "fuzz.apt")
    if cl is not None:
        check_cl(cl)


@FUZZ
@given(ops=edits(TOKENS + ["GOTO/1,2,3", "TLAXIS/0,0,1", "RAPID", "UNITS/INCHES", "FEDRAT/IPM"]))
def test_apt_mutations(ops):
    cl = read_or_refuse(parse_apt, mutate(VALID_APT, ops), "fuzz.apt")
    if cl is not None:
        check_cl(cl)


# ----------------------------------------------------------------------------------------------
# Machine TOML

MACHINE_TOKENS = ["nan", "inf", "-inf", "-1", "0", "0.0", "1", "true", "\"x\"", "[1.0]", "[2.0, 1.0]", "[]",
                  "[0, 1, 2]", "{}", "1979-05-27", "\"head-bc\"", "\"linuxcnc\"", "[-180.0, 180.0]",
                  "[-1e6, 1e6]", "[\"a\", 1]", "1e400", "", "=", "[[", "]", "'''", "[nc]", "[limits]", "x = 1"]


def check_machine(m):
    for v in (m.l1_mm, m.l2_mm, m.feed_mm_min, m.rapid_mm_min, m.k_dl_mm_per_rad, m.inertia_b_kgm2,
              m.inertia_c_kgm2, m.torque_b_max_nm, m.torque_c_max_nm, m.k_e_b_nms, m.k_e_c_nms,
              m.singular_tol_deg):
        assert isinstance(v, float) and math.isfinite(v)
    assert m.feed_mm_min > 0 and m.rapid_mm_min > 0 and m.k_dl_mm_per_rad > 0
    assert min(m.inertia_b_kgm2, m.inertia_c_kgm2, m.torque_b_max_nm, m.torque_c_max_nm,
               m.k_e_b_nms, m.k_e_c_nms) > 0
    assert m.singular_tol_deg >= 0
    for lo, hi in (m.x_mm, m.y_mm, m.z_mm, m.b_deg, m.c_deg):
        assert lo <= hi
    assert -180 < m.b_deg[0] and m.b_deg[1] < 180
    for mass in (m.mass_b_kg, m.mass_c_kg):
        assert mass is None or mass >= 0


@FUZZ
@given(text=st.text(max_size=200))
def test_machine_random_text(text):
    m = read_or_refuse(parse_machine_text, text, "fuzz.toml")
    if m is not None:
        check_machine(m)


@st.composite
def toml_mutations(draw):
    lines = PRESET_TOML.split("\n")
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["drop", "dup", "value", "insert", "key"]))
        if op == "drop":
            del lines[k]
        elif op == "dup":
            lines.insert(k, lines[k])
        elif op == "value" and " = " in lines[k]:
            key = lines[k].split(" = ")[0]
            lines[k] = f"{key} = {draw(st.sampled_from(MACHINE_TOKENS))}"
        elif op == "key" and " = " in lines[k]:
            lines[k] = draw(st.sampled_from(["l3_mm", "feed", "B_DEG", "x_mm", "name"])) + " = " + \
                lines[k].split(" = ", 1)[1]
        else:
            lines.insert(k, draw(st.text(max_size=10)))
        if not lines:
            break
    return "\n".join(lines)


@FUZZ
@given(text=toml_mutations())
def test_machine_mutations(text):
    m = read_or_refuse(parse_machine_text, text, "fuzz.toml")
    if m is not None:
        check_machine(m)


# ----------------------------------------------------------------------------------------------
# NC programs


def _written_program(dialect="linuxcnc", block_numbers=False, retract=0.0):
    from laserpose.core.program import optimize
    from laserpose.nc.post import DIALECTS, NCOptions, write_program
    cl = clcsv.parse_cl_csv(VALID_CSV, "fuzz.csv")
    m = load_machine("esamo-2545")
    res = optimize(cl, m, "global")
    return write_program(res, DIALECTS[dialect], NCOptions(block_numbers=block_numbers, retract_mm=retract,
                                                           pierce_dwell_s=0.25)).decode("utf-8")


NC_BASES = [_written_program(), _written_program("iso", True), _written_program("sinumerik", False, 3.0)]
NC_TOKENS = TOKENS + ["G0", "G1", "G2", "G91", "G93", "G94", "G20", "G4", "P1", "F", "F0", "F-1", "X", "X1e5",
                      "M3", "M5", "M2", "M30", "N10", "%", "O1000", "(", "(x)", ";", "G1X1", "B", "C999999"]


def check_program(prog):
    for name in ("line",):
        arr = getattr(prog, name, None)
        if arr is not None:
            arr = np.asarray(arr)
            assert np.all(np.diff(arr) >= 0)


@FUZZ
@given(text=st.one_of(st.text(max_size=200),
                      st.lists(st.sampled_from(NC_TOKENS + [" ", "\n", "1", "2.5", "-"]), max_size=60)
                      .map("".join)))
def test_nc_random_text(text):
    prog = read_or_refuse(parse_nc, text, "fuzz.ngc")
    if prog is not None:
        check_program(prog)


@FUZZ
@given(base=st.sampled_from(NC_BASES), ops=edits(NC_TOKENS))
def test_nc_mutations(base, ops):
    prog = read_or_refuse(parse_nc, mutate(base, ops), "fuzz.ngc")
    if prog is not None:
        check_program(prog)


# ----------------------------------------------------------------------------------------------
# The CLI: exit 0, or 2 with one line; never a traceback or an internal error

def check_cli(code, err, allowed=(0, 2)):
    assert code in allowed, f"exit {code}: {err!r}"
    assert "Traceback" not in err
    if code == 0:
        assert all(ln.startswith("laserpose: warning: ") for ln in err.splitlines()), err
    else:
        lines = [ln for ln in err.splitlines() if not ln.startswith("laserpose: warning: ")]
        assert len(lines) == 1, f"expected one message line: {err!r}"
        assert lines[0].startswith("laserpose: "), err


def _tmp_files(folder):
    return [f for f in os.listdir(folder) if f.startswith(".laserpose-")]


@FUZZ_CLI
@given(data=st.one_of(st.binary(max_size=300),
                      st.sampled_from([VALID_CSV, VALID_CSV_PLAIN, VALID_APT]).flatmap(
                          lambda b: edits(TOKENS).map(lambda e: mutate(b, e).encode("utf-8"))),
                      st.sampled_from([VALID_CSV.encode()]).flatmap(
                          lambda b: st.tuples(st.integers(0, len(b)), st.binary(min_size=1, max_size=3)).map(
                              lambda t: b[:t[0]] + t[1] + b[t[0]:]))),
       ext=st.sampled_from([".csv", ".apt"]))
def test_cli_fuzz_optimize(capsys, tmp_path, data, ext):
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    cl = d / f"part{ext}"
    cl.write_bytes(data)
    code, out, err = run_main(capsys, *["optimize", cl, "--nc", d / "o.ngc", "--axes-csv", d / "a.csv"])
    check_cli(code, err)
    produced = {p for p in ("o.ngc", "a.csv") if (d / p).exists()}
    assert produced == ({"o.ngc", "a.csv"} if code == 0 else set())
    assert _tmp_files(d) == []


@FUZZ_CLI
@given(text=toml_mutations())
def test_cli_fuzz_machine(capsys, tmp_path, text):
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    (d / "part.csv").write_text(VALID_CSV)
    (d / "m.toml").write_text(text)
    code, out, err = run_main(capsys, *["compare", d / "part.csv", "--machine", d / "m.toml"])
    check_cli(code, err)


@FUZZ_CLI
@given(ops=edits(NC_TOKENS))
def test_cli_fuzz_verify(capsys, tmp_path, ops):
    d = Path(tempfile.mkdtemp(dir=tmp_path))
    (d / "part.csv").write_text(VALID_CSV)
    prog = d / "part.ngc"
    prog.write_text(mutate(NC_BASES[0], ops))
    code, out, err = run_main(capsys, *["verify", prog, d / "part.csv"])
    check_cli(code, err, allowed=(0, 2, 3))
