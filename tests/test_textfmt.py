"""laserpose.io.textfmt (fixed-decimal rows) against exact decimal arithmetic and Python's format."""

from __future__ import annotations

from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest

from laserpose.io.textfmt import fixed_lines


def rows(prefixes, values, decimals, present=None, suffix=b"\n"):
    text, ends = fixed_lines(prefixes, values, decimals, present, suffix)
    data = text.tobytes()
    return [data[ends[r]:ends[r + 1]].decode("ascii") for r in range(len(ends) - 1)]


def one_col(vals, d):
    return [r[:-1] for r in rows([b""], np.asarray(vals, dtype=float).reshape(-1, 1), [d])]


def within_half_unit(text: str, v: float, d: int) -> bool:
    """The written number is within half a unit of its last decimal of the double's exact value,
    plus the one rounding of |v| * 10**d to a double (2**-53 of |v|)."""
    err = abs(Fraction(Decimal(text)) - Fraction(v))
    return err <= Fraction(1, 2 * 10 ** d) + abs(Fraction(v)) / 2 ** 53


EXACT_CASES = [
    (0.0, 4, "0.0000"), (-0.0, 4, "0.0000"), (-0.00004, 4, "0.0000"), (-0.4, 0, "0"), (2.5, 0, "2"),
    (3.5, 0, "4"), (-2.5, 0, "-2"), (0.125, 2, "0.12"), (0.375, 2, "0.38"), (9.99996, 4, "10.0000"),
    (-9.99996, 4, "-10.0000"), (359.99999, 4, "360.0000"), (0.99999999995, 9, "1.000000000"),
    (1e12, 4, "1000000000000.0000"), (123456789.123456789, 4, "123456789.1235"), (-123.456, 0, "-123"),
    (42.0, 0, "42"), (1e-6, 5, "0.00000"), (1e-6, 6, "0.000001"), (5e-324, 9, "0.000000000"),
    (0.1, 9, "0.100000000"), (12.5, 1, "12.5"), (0.25, 1, "0.2"), (7.0, 3, "7.000"), (100.0, 2, "100.00"),
    (2.0 ** 62, 0, "4611686018427387904"),
]


@pytest.mark.parametrize("value,d,expected", EXACT_CASES)
def test_exact_strings(value, d, expected):
    assert one_col([value], d) == [expected]


def test_nc_blocks_with_a_mask_and_offsets():
    pre = [b"G1 X", b" Y", b" F"]
    v = np.array([[1.0, 2.0, 3.0], [1.0, -2.5, np.nan], [np.inf, np.nan, np.nan]])
    present = np.array([[True, True, True], [False, True, False], [False, False, False]])
    assert rows(pre, v, [1, 2, 0], present) == ["G1 X1.0 Y2.00 F3\n", " Y-2.50\n", "\n"]
    assert rows(pre, v[:1], [1, 2, 0], suffix=b";\r\n") == ["G1 X1.0 Y2.00 F3;\r\n"]
    text, ends = fixed_lines(pre, np.empty((0, 3)), [1, 2, 0])
    assert text.size == 0 and ends.tolist() == [0]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 2.0 ** 63, -1e19])
def test_refuses_nonfinite_and_huge(bad):
    with pytest.raises(ValueError, match="row 1, column 0"):
        fixed_lines([b"X"], np.array([[1.0], [bad]]), [0])
    with pytest.raises(ValueError):
        fixed_lines([b"X", b"Y"], np.zeros((2, 2)), [1, 10])
    with pytest.raises(ValueError):
        fixed_lines([b"X", b"Y"], np.zeros((2, 2)), [1, 1], np.ones((3, 2), bool))


def random_values(seed, n):
    rng = np.random.default_rng(seed)
    v = rng.choice([-1.0, 1.0], n) * rng.uniform(0.1, 1.0, n) * 10.0 ** rng.uniform(-6, 9, n)
    bits = rng.integers(0, 2 ** 63, n, dtype=np.int64).view(np.float64)
    return np.concatenate([v, bits[np.abs(bits) < 1e9]])


def near_ties(seed, n, d):
    """Doubles within a few ulps of decimal midpoints k.5 * 10**-d."""
    rng = np.random.default_rng(seed)
    mid = (rng.integers(0, 10 ** 6, n) + 0.5) / 10.0 ** d
    return (mid + rng.integers(-3, 4, n) * np.spacing(mid)) * rng.choice([-1.0, 1.0], n)


@pytest.mark.parametrize("d", range(10))
def test_within_half_a_unit_and_format_away_from_ties(d):
    """Every number is its value to d decimals (half a unit at most), and it is Python's
    format() of it wherever the value is not near a midpoint (1e-9 units, or the rounding error
    of |v| * 10**d)."""
    v = np.concatenate([random_values(d, 3000), near_ties(100 + d, 1000, d)])
    got = one_col(v, d)
    for x, g in zip(v.tolist(), got):
        assert within_half_unit(g, x, d), (x, d, g)
        frac = abs(Fraction(x) * 10 ** d) % 1
        if abs(frac - Fraction(1, 2)) > max(Fraction(1, 10 ** 9), abs(Fraction(x)) * 10 ** d / 2 ** 51):
            want = format(x, f".{d}f")
            assert g == (want[1:] if want.startswith("-") and not want.strip("-0.") else want), (x, d)


def test_rows_are_the_naive_f_string_join():
    rng = np.random.default_rng(3)
    v = rng.uniform(1.0, 1000.0, (500, 6)) * rng.choice([-1.0, 1.0], (500, 6))
    pre = [b"G1 X", b" Y", b" Z", b" B", b" C", b" F"]
    want = [f"G1 X{r[0]:.4f} Y{r[1]:.4f} Z{r[2]:.4f} B{r[3]:.5f} C{r[4]:.5f} F{r[5]:.4f}\n" for r in v.tolist()]
    assert rows(pre, v, [4, 4, 4, 5, 5, 4]) == want
    present = rng.random(v.shape) < 0.6
    got = rows(pre, v, [4, 4, 4, 5, 5, 4], present)
    assert got == ["".join(f"{pre[c].decode()}{v[r, c]:.{[4, 4, 4, 5, 5, 4][c]}f}" for c in range(6)
                           if present[r, c]) + "\n" for r in range(len(v))]


def test_program_blocks_text_against_a_python_join():
    """The NC post's one-pass text (rows of CL points, of the linearised store -- split segments'
    rows and unsplit points' words -- and explicit ones; F = 60 / time, a fixed F or none; lines
    between the rows and trailing comments) against the same program joined line by line in
    Python, each number by :func:`fixed_lines` alone."""
    from types import SimpleNamespace

    from laserpose.nc.post.core import _DECIMALS, _PREFIXES, _Blocks, _cutting_layout
    rng = np.random.default_rng(11)
    n = 40
    pose = tuple(rng.uniform(-900.0, 900.0, n) for _ in range(5))
    time = rng.uniform(0.01, 3.0, n)
    # points 10-14 cut; 11 split into 3 blocks, 13 into 2, 12 "split" into 1 (its words)
    lrows = np.column_stack([np.zeros(6), rng.uniform(-500.0, 500.0, (6, 3)), rng.uniform(-1.5, 1.5, (6, 2)),
                             rng.uniform(0.001, 0.2, 6)])
    lin = SimpleNamespace(seg=np.array([11, 12, 13]), nblk=np.array([3, 1, 2]), first=np.array([0, 3, 4]),
                          rows=lrows)
    cut = np.zeros(n, bool)
    cut[10:15] = True
    bd, cd = -1, 1
    out = _Blocks(pose, time)
    out.store(lin, *_cutting_layout(lin, cut), bd, cd)
    want = []   # (kind, payload): a line, or the (7,) values of a row and its note

    def row(v, note=None):
        want.append(("row", (np.asarray(v, dtype=float), note)))

    def words(p, f):
        row([1, *(c[p] for c in pose), f])

    out.line("%")
    want.append(("line", "%"))
    sel = np.array([3, 0, 7, 7, 39])
    out.points(1, sel)
    for p in sel:
        words(p, 60.0 / time[p])
    out.line("(between)")
    want.append(("line", "(between)"))
    out.points(0, np.array([5]), np.nan)
    row([0, *(c[5] for c in pose), np.nan])
    out.stored(1, 0, 7)   # 10, 11 (3), 12, 13 (2)
    words(10, 60.0 / time[10])
    for i in (0, 1, 2, None, 4, 5):
        if i is None:
            words(12, 60.0 / time[12])
            continue
        r = lrows[i]
        row([1, r[1], r[2], r[3], r[4] * (180.0 / np.pi) * bd, r[5] * (180.0 / np.pi) * cd, 60.0 / r[6]])
    out.row(1, lrows[0, 1:6] * 0.5, 123.4567, "(retract)")
    row([1, *(lrows[0, 1:6] * 0.5), 123.4567], "(retract)")
    out.row(0, lrows[1, 1:6], np.nan, "(approach start)")
    row([0, *lrows[1, 1:6], np.nan], "(approach start)")
    out.points(1, np.array([], dtype=np.int64))   # no rows: nothing
    out.stored(1, 7, 8)   # 14
    words(14, 60.0 / time[14])
    out.rows(1, lrows[2:5, 1:6], lrows[:3, 6])
    for j in range(3):
        row([1, *lrows[2 + j, 1:6], lrows[j, 6]])
    out.points(1, np.array([1, 2]), 77.0)
    for p in (1, 2):
        words(p, 77.0)
    out.line("M2")
    want.append(("line", "M2"))
    assert out.n == 5 + 1 + 7 + 2 + 1 + 3 + 2
    lines = []
    for kind, payload in want:
        if kind == "line":
            lines.append(payload)
            continue
        v, note = payload
        present = ~np.isnan(v)
        text = rows(_PREFIXES, v.reshape(1, 7), _DECIMALS, present.reshape(1, 7))[0][:-1]
        lines.append(text + (" " + note if note else ""))
    got = out.text()
    assert got.dtype == np.uint8
    assert got.tobytes().decode("ascii") == "\n".join(lines) + "\n"
    with pytest.raises(RuntimeError):
        out.text()
