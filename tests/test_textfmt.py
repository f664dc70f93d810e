"""Tests for laserpose.io.textfmt: fixed-point lines and round-trip CSV."""

from __future__ import annotations

import csv
import importlib.util
import io
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from laserpose.io import textfmt as tf
from laserpose.io.textfmt import (
    fixed_lines,
    fixed_lines_masked,
    roundtrip_csv_bytes,
    write_roundtrip_csv,
)

ENGINES = ["numba", "python"]


def ref_fix(v: float, d: int) -> str:
    """The specification: Python's format, minus sign dropped on zero."""
    s = format(v, f".{d}f")
    if s.startswith("-") and set(s[1:]) <= set("0."):
        s = s[1:]
    return s


def one_col(vals, d, engine):
    """fix() of each value through fixed_lines with a single column."""
    v = np.asarray(vals, dtype=np.float64).reshape(-1, 1)
    out = fixed_lines([b""], v, [d], engine=engine)
    assert out.endswith(b"\n") or len(v) == 0
    return out.decode("ascii").split("\n")[:-1]


# ---------------------------------------------------------------------------
# fixed_lines: exact strings
# ---------------------------------------------------------------------------

EXACT_CASES = [
    # (value, decimals, expected)
    (0.0, 4, "0.0000"),
    (-0.0, 4, "0.0000"),
    (-0.00004, 4, "0.0000"),  # rounds to zero: no minus sign
    (-0.4, 0, "0"),
    (-0.5, 0, "0"),  # exact tie, half-even -> 0, written without sign
    (0.5, 0, "0"),
    (1.5, 0, "2"),
    (2.5, 0, "2"),
    (3.5, 0, "4"),
    (-2.5, 0, "-2"),
    (0.125, 2, "0.12"),  # exact binary tie -> even
    (0.375, 2, "0.38"),
    (-0.125, 2, "-0.12"),
    (0.00005, 4, "0.0001"),  # double is slightly above the midpoint
    (-0.00005, 4, "-0.0001"),
    (359.999995, 5, "360.00000"),  # double 359.99999500000001262...
    (359.999995, 4, "360.0000"),
    (359.99999, 4, "360.0000"),
    (9.99996, 4, "10.0000"),  # carry into the integer part
    (-9.99996, 4, "-10.0000"),
    (0.99999999995, 9, "1.000000000"),
    (1e12, 4, "1000000000000.0000"),
    (123456789.123456789, 4, "123456789.1235"),
    (-123.456, 0, "-123"),
    (42.0, 0, "42"),
    (1e-6, 5, "0.00000"),
    (1e-6, 6, "0.000001"),
    (5e-324, 9, "0.000000000"),
    (-5e-324, 9, "0.000000000"),
    (0.1, 9, "0.100000000"),
    (999999999999999.9, 1, "999999999999999.9"),
    (1e15, 3, "1000000000000000.000"),
    (2.0**62, 2, "4611686018427387904.00"),
    (-(2.0**63 - 1024), 0, "-9223372036854774784"),
]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("value,d,expected", EXACT_CASES)
def test_fix_exact_strings(engine, value, d, expected):
    assert one_col([value], d, engine) == [expected]
    # the specification agrees (the minus-zero rule aside)
    assert ref_fix(value, d) == expected


@pytest.mark.parametrize("engine", ENGINES)
def test_nc_block(engine):
    prefixes = [b"G1 X", b" Y", b" Z", b" B", b" C", b" F"]
    v = np.array(
        [
            [12.34567, -0.00001, 100.0, 45.0, -90.000004, 1500.0],
            [-1.5, 2.25, -3.125, 0.0, 359.999995, 0.5],
        ]
    )
    out = fixed_lines(prefixes, v, [4, 4, 4, 5, 5, 4], engine=engine)
    assert out == (
        b"G1 X12.3457 Y0.0000 Z100.0000 B45.00000 C-90.00000 F1500.0000\n"
        b"G1 X-1.5000 Y2.2500 Z-3.1250 B0.00000 C360.00000 F0.5000\n"
    )


@pytest.mark.parametrize("engine", ENGINES)
def test_suffix_and_decimals_zero(engine):
    v = np.array([[1.0, 2.0], [3.0, -4.0]])
    assert fixed_lines([b"N", b" A"], v, [0, 1], b"\r\n", engine=engine) == (
        b"N1 A2.0\r\nN3 A-4.0\r\n"
    )
    assert fixed_lines([b"", b","], v, [0, 0], b"", engine=engine) == b"1,23,-4"


@pytest.mark.parametrize("engine", ENGINES)
def test_prefixes_with_format_characters(engine):
    v = np.array([[1.0, -0.0], [-2.0, 0.25]])
    pre = [b"{X}%s", b" }{0} "]
    assert fixed_lines(pre, v, [1, 2], b"%%\n", engine=engine) == (
        b"{X}%s1.0 }{0} 0.00%%\n{X}%s-2.0 }{0} 0.25%%\n"
    )
    present = np.array([[False, True], [True, False]])
    assert fixed_lines_masked(pre, v, [1, 2], present, b"}", engine=engine) == (
        b" }{0} 0.00}{X}%s-2.0}"
    )


@pytest.mark.parametrize("engine", ENGINES)
def test_empty_and_noncontiguous(engine):
    assert fixed_lines([b"X"], np.empty((0, 1)), [3], engine=engine) == b""
    assert fixed_lines([], np.empty((2, 0)), [], engine=engine) == b"\n\n"
    base = np.arange(12, dtype=np.float64).reshape(3, 4) / 8
    v = base[:, ::2].T  # (2, 3), not C-contiguous
    assert fixed_lines([b"a", b"b", b"c"], v, [3, 2, 1], engine=engine) == (
        b"a0.000b0.50c1.0\na0.250b0.75c1.2\n"
    )


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 2.0**63, -1e19])
def test_fixed_rejects_nonfinite_and_huge(engine, bad):
    v = np.array([[1.0, 2.0], [3.0, bad]])
    with pytest.raises(ValueError, match="row 1, column 1"):
        fixed_lines([b"X", b"Y"], v, [2, 2], engine=engine)


def test_fixed_argument_checks():
    v = np.zeros((2, 2))
    with pytest.raises(ValueError):
        fixed_lines([b"X"], v, [1, 1])
    with pytest.raises(ValueError):
        fixed_lines([b"X", b"Y"], v, [1])
    with pytest.raises(ValueError):
        fixed_lines([b"X", b"Y"], v, [1, 10])
    with pytest.raises(ValueError):
        fixed_lines([b"X", b"Y"], v, [-1, 1])
    with pytest.raises(ValueError):
        fixed_lines([b"X"], np.zeros(3), [1])
    with pytest.raises(ValueError):
        fixed_lines([b"X", b"Y"], v, [1, 1], engine="fortran")


# ---------------------------------------------------------------------------
# fixed_lines: agreement with Python's format over many values
# ---------------------------------------------------------------------------


def random_values(seed, n):
    rng = np.random.default_rng(seed)
    mags = 10.0 ** rng.uniform(-6, 9, n)
    v = rng.choice([-1.0, 1.0], n) * rng.uniform(0.1, 1.0, n) * mags
    return v


def near_ties(seed, n, d):
    """Doubles within a few ulps of decimal midpoints k.5 * 10**-d."""
    rng = np.random.default_rng(seed)
    k = rng.integers(0, 10**6, n)
    mid = (k + 0.5) / 10.0**d
    steps = rng.integers(-3, 4, n).astype(np.float64)
    v = mid + steps * np.spacing(mid)
    return v * rng.choice([-1.0, 1.0], n)


def binary_ties(seed, n, d):
    """Doubles that are exact decimal ties at d decimals.

    x = (2j + 1) / 2**(d + 1) gives x * 10**d = (2j + 1) * 5**d / 2, an odd
    number over 2, so x lies exactly halfway between two d-decimal numbers.
    """
    rng = np.random.default_rng(seed)
    j = rng.integers(0, 2**30, n)
    v = (2 * j + 1) / 2.0 ** (d + 1)
    return v * rng.choice([-1.0, 1.0], n)


@pytest.mark.parametrize("d", range(10))
def test_kernel_agrees_with_format_random(d):
    v = np.concatenate(
        [
            random_values(d, 4000),
            near_ties(100 + d, 2000, d),
            binary_ties(200 + d, 500, d),
            [0.00005, -0.00005, 359.999995, -359.999995, 1e12, -1e12, 1e15 - 0.5],
            [0.5, 1.5, 2.5, -2.5, 0.125, 0.375, 0.625, 0.875, 1e-6, 1e9],
        ]
    )
    got = one_col(v, d, "numba")
    want = [ref_fix(x, d) for x in v.tolist()]
    mismatches = [(x, g, w) for x, g, w in zip(v.tolist(), got, want) if g != w]
    assert mismatches == []


def test_binary_ties_really_are_ties():
    # guard the generator above: every value is exactly representable and
    # sits exactly on a decimal midpoint
    from fractions import Fraction

    for d in (0, 1, 4, 5):
        for x in binary_ties(7, 50, d).tolist():
            f = Fraction(x) * 10**d
            assert f.denominator == 2, (x, d)


def test_kernel_agrees_with_format_random_bits():
    # arbitrary doubles with |v| < 1e15, including subnormals
    rng = np.random.default_rng(42)
    bits = rng.integers(0, 2**63, 20000, dtype=np.int64)
    v = bits.view(np.float64)
    v = v[np.abs(v) < 1e15]
    v = np.concatenate([v, -v[:1000]])
    for d in (0, 3, 4, 5, 9):
        assert one_col(v, d, "numba") == [ref_fix(x, d) for x in v.tolist()]


def test_engines_identical_multicolumn():
    rng = np.random.default_rng(3)
    v = random_values(9, 3000).reshape(-1, 6)
    pre = [b"G1 X", b" Y", b" Z", b" B", b" C", b" F"]
    dec = [4, 4, 4, 5, 5, 4]
    a = fixed_lines(pre, v, dec, engine="numba")
    assert a == fixed_lines(pre, v, dec, engine="python")
    assert a == fixed_lines(pre, v, dec)  # auto
    naive = "".join(
        f"G1 X{r[0]:.4f} Y{r[1]:.4f} Z{r[2]:.4f} B{r[3]:.5f} C{r[4]:.5f} F{r[5]:.4f}\n"
        for r in v.tolist()
    ).encode()
    # the naive f-string differs only where it writes "-0.0000"
    assert a == re.sub(rb"-(0\.0+)(?=[ \n])", rb"\1", naive)
    assert a != naive  # (there are such values here)
    big = rng.uniform(1.0, 1000.0, (500, 6)) * rng.choice([-1.0, 1.0], (500, 6))
    assert fixed_lines(pre, big, dec, engine="numba") == "".join(
        f"G1 X{r[0]:.4f} Y{r[1]:.4f} Z{r[2]:.4f} B{r[3]:.5f} C{r[4]:.5f} F{r[5]:.4f}\n"
        for r in big.tolist()
    ).encode()


# ---------------------------------------------------------------------------
# fixed_lines_masked
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("engine", ENGINES)
def test_masked_exact(engine):
    v = np.array([[1.0, 2.0, 3.0], [1.0, 2.5, np.nan], [np.inf, np.nan, np.nan]])
    present = np.array([[True, True, True], [False, True, False], [False, False, False]])
    out = fixed_lines_masked([b"G1 X", b" Y", b" Z"], v, [1, 2, 0], present, engine=engine)
    assert out == b"G1 X1.0 Y2.00 Z3\n Y2.50\n\n"


@pytest.mark.parametrize("engine", ENGINES)
def test_masked_rejects_present_nan(engine):
    v = np.array([[1.0, np.nan]])
    with pytest.raises(ValueError, match="row 0, column 1"):
        fixed_lines_masked([b"X", b"Y"], v, [1, 1], np.array([[True, True]]), engine=engine)
    with pytest.raises(ValueError):
        fixed_lines_masked([b"X", b"Y"], v, [1, 1], np.ones((2, 2), bool), engine=engine)


def test_masked_engines_agree_and_all_true_equals_unmasked():
    rng = np.random.default_rng(11)
    v = random_values(12, 6000).reshape(-1, 6)
    present = rng.random(v.shape) < 0.6
    pre = [b"G1 X", b" Y", b" Z", b" B", b" C", b" F"]
    dec = [4, 4, 4, 5, 5, 4]
    a = fixed_lines_masked(pre, v, dec, present, engine="numba")
    assert a == fixed_lines_masked(pre, v, dec, present, engine="python")
    lines = a.decode().split("\n")[:-1]
    for r in (0, 1, 17, 999):
        want = "".join(
            pre[c].decode() + ref_fix(v[r, c], dec[c]) for c in range(6) if present[r, c]
        )
        assert lines[r] == want
    ones = np.ones(v.shape, bool)
    assert fixed_lines_masked(pre, v, dec, ones, engine="numba") == fixed_lines(
        pre, v, dec, engine="numba"
    )


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("suffix", [b"\n", b"", b";\r\n"])
def test_masked_buffer_rows_are_the_text_cut_at_the_offsets(engine, suffix):
    rng = np.random.default_rng(5)
    v = random_values(13, 900).reshape(-1, 3)
    present = rng.random(v.shape) < 0.7
    pre = [b"G1 X", b" Y", b" F"]
    text = fixed_lines_masked(pre, v, [4, 5, 0], present, suffix, engine=engine)
    buf, offs = fixed_lines_masked(pre, v, [4, 5, 0], present, suffix, engine=engine, buffer=True)
    assert buf.dtype == np.uint8 and buf.tobytes() == text
    assert offs.shape == (len(v) + 1,) and offs[0] == 0 and offs[-1] == len(text)
    for r in (0, 1, 150, len(v) - 1):
        want = "".join(pre[c].decode() + ref_fix(v[r, c], [4, 5, 0][c]) for c in range(3) if present[r, c])
        assert buf[offs[r]:offs[r + 1]].tobytes() == want.encode() + suffix


def test_masked_buffer_of_no_rows():
    buf, offs = fixed_lines_masked([b"X"], np.empty((0, 1)), [3], np.empty((0, 1), bool), buffer=True)
    assert buf.size == 0 and offs.tolist() == [0]


# ---------------------------------------------------------------------------
# round-trip CSV
# ---------------------------------------------------------------------------

CSV_ENGINES = [
    "python",
    pytest.param("polars", marks=pytest.mark.skipif(
        importlib.util.find_spec("polars") is None, reason="polars not installed"
    )),
]

SPECIAL_FLOATS = [
    0.1,
    0.2,
    0.3,
    1e-300,
    -1e-300,
    123456789.123456789,
    -0.0,
    0.0,
    1.0,
    -2.5,
    100.0,
    1e15,
    1e16,
    1e21,
    1e22,
    1e23,
    9007199254740993.0,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    5e-324,  # subnormals too
    1e-310,
    1e-5,
    1.5e-5,
    1e-4,
    1 / 3,
    2 / 3,
    math.pi,
    float(np.nextafter(1.0, 2.0)),
    float(np.nextafter(1.0, 0.0)),
]


def random_doubles(seed, n):
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64, n, dtype=np.uint64)
    v = bits.view(np.float64)
    return v[np.isfinite(v)]


def parse_csv(data: bytes):
    text = data.decode("ascii")
    assert text.endswith("\n")
    assert "\r" not in text and '"' not in text and " " not in text
    rows = list(csv.reader(io.StringIO(text, newline="")))
    return rows[0], rows[1:]


def same_double(a: float, b: float) -> bool:
    return struct.pack("<d", a) == struct.pack("<d", b)


@pytest.mark.parametrize("engine", CSV_ENGINES)
def test_csv_small_exact(engine):
    out = roundtrip_csv_bytes(
        ["i", "x", "y"],
        [np.array([0, -7, 2**62]), np.array([0.1, -0.0, 2.5]), np.array([1.0, 1e-300, 123.456])],
        engine=engine,
    )
    assert out == (
        b"i,x,y\n"
        b"0,0.1,1.0\n"
        b"-7,-0.0,1e-300\n"
        b"4611686018427387904,2.5,123.456\n"
    )


@pytest.mark.parametrize("engine", CSV_ENGINES)
def test_csv_roundtrip_random_doubles(engine):
    v = np.concatenate([np.array(SPECIAL_FLOATS), random_doubles(1, 30000)])
    rng = np.random.default_rng(2)
    ints = rng.integers(-(2**63), 2**63 - 1, v.size, dtype=np.int64, endpoint=True)
    ints[:3] = [np.iinfo(np.int64).min, np.iinfo(np.int64).max, 0]
    w = -v[::-1].copy()
    out = roundtrip_csv_bytes(["id", "v", "w"], [ints, v, w], engine=engine)
    header, rows = parse_csv(out)
    assert header == ["id", "v", "w"]
    assert len(rows) == v.size
    for row, i, x, y in zip(rows, ints.tolist(), v.tolist(), w.tolist()):
        assert int(row[0]) == i
        assert same_double(float(row[1]), x), (row[1], x)
        assert same_double(float(row[2]), y), (row[2], y)


def test_csv_engines_parse_identically_including_nonfinite():
    pytest.importorskip("polars")
    v = np.concatenate([np.array(SPECIAL_FLOATS + [np.nan, np.inf, -np.inf]), random_doubles(5, 5000)])
    i = np.arange(v.size, dtype=np.int64) - 100
    a = roundtrip_csv_bytes(["i", "v"], [i, v], engine="python")
    b = roundtrip_csv_bytes(["i", "v"], [i, v], engine="polars")
    ha, ra = parse_csv(a)
    hb, rb = parse_csv(b)
    assert ha == hb
    for x, y, want in zip(ra, rb, v.tolist()):
        assert x[0] == y[0]
        fx, fy = float(x[1]), float(y[1])
        if math.isnan(want):
            assert math.isnan(fx) and math.isnan(fy)
        else:
            assert same_double(fx, want) and same_double(fy, want)


def test_csv_auto_large_path_roundtrips(tmp_path):
    # large enough for the polars path (when installed) under "auto"
    n = 40000
    rng = np.random.default_rng(8)
    cols = [np.arange(n, dtype=np.int64), rng.integers(0, 5, n)] + [
        rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8, n) for _ in range(7)
    ]
    header = [f"c{k}" for k in range(9)]
    out = roundtrip_csv_bytes(header, cols)
    path = tmp_path / "big.csv"
    write_roundtrip_csv(path, header, cols)
    assert path.read_bytes() == out
    h, rows = parse_csv(out)
    assert h == header and len(rows) == n
    for k in range(9):
        got = [row[k] for row in rows]
        if k < 2:
            assert [int(s) for s in got] == cols[k].tolist()
        else:
            assert np.array_equal(np.array([float(s) for s in got]), cols[k])
    py = roundtrip_csv_bytes(header, cols, engine="python")
    assert parse_csv(py)[1][123] == [repr(c[123].item()) for c in cols]


@pytest.mark.parametrize("engine", CSV_ENGINES)
def test_write_roundtrip_csv_file(tmp_path, engine):
    path = tmp_path / "out.csv"
    cols = [np.array([1, 2], dtype=np.int32), np.array([0.5, 1e-7], dtype=np.float32)]
    write_roundtrip_csv(str(path), ["a", "b"], cols, engine=engine)
    data = path.read_bytes()
    assert data == roundtrip_csv_bytes(["a", "b"], cols, engine=engine)
    _, rows = parse_csv(data)
    assert [int(r[0]) for r in rows] == [1, 2]
    assert [float(r[1]) for r in rows] == [0.5, float(np.float32(1e-7))]


@pytest.mark.parametrize("engine", CSV_ENGINES)
def test_csv_empty(engine):
    assert roundtrip_csv_bytes(["a", "b"], [np.array([], np.int64), np.array([])], engine=engine) == b"a,b\n"


def test_csv_argument_checks():
    with pytest.raises(ValueError):
        roundtrip_csv_bytes(["a"], [np.arange(2), np.arange(2)])
    with pytest.raises(ValueError):
        roundtrip_csv_bytes(["a", "b"], [np.arange(2), np.arange(3)])
    with pytest.raises(ValueError):
        roundtrip_csv_bytes(["a,b"], [np.arange(2)])
    with pytest.raises(ValueError):
        roundtrip_csv_bytes(["a"], [np.zeros((2, 2))])
    with pytest.raises(TypeError):
        roundtrip_csv_bytes(["a"], [np.array(["x", "y"])])
    with pytest.raises(TypeError):
        roundtrip_csv_bytes(["a"], [np.array([True, False])])
    with pytest.raises(ValueError):
        roundtrip_csv_bytes(["a"], [np.arange(2)], engine="excel")


# ---------------------------------------------------------------------------
# import cost
# ---------------------------------------------------------------------------


def test_import_does_not_load_numba_or_polars():
    src = Path(tf.__file__)
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('textfmt_alone', {str(src)!r})\n"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
        "import numpy as np\n"
        "out = m.fixed_lines([b'X', b' Y'], np.array([[1.0, -2.0]] * 100), [3, 4])\n"
        "assert out.startswith(b'X1.000 Y-2.0000\\n')\n"
        "csv = m.roundtrip_csv_bytes(['a'], [np.arange(100) * 0.1])\n"
        "assert csv.startswith(b'a\\n0.0\\n0.1\\n')\n"
        "print(sorted(k for k in ('numba', 'polars', 'pyarrow') if k in sys.modules))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"
