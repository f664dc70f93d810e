"""Fast text output for large point sets (NC blocks and round-trip CSV).

Two jobs are covered:

* :func:`fixed_lines` / :func:`fixed_lines_masked` write rows of
  fixed-point numbers with per-column prefixes, e.g. NC blocks such as
  ``G1 X12.3456 Y-0.5000 Z3.0000 B45.00000 C-90.00000``.  Large inputs go
  through a numba kernel; small ones through Python's own ``format``.  Both
  give identical bytes (see *Rounding* below).
* :func:`roundtrip_csv_bytes` / :func:`write_roundtrip_csv` write a CSV whose
  float fields parse back with ``float()`` to exactly the same double.  Large
  inputs use polars' CSV writer (shortest round-trip float text); small ones
  use Python's ``repr``.

Rounding
--------
``fix(v, d)`` is the decimal value of the double ``v`` (its *exact* binary
value, not a shortened decimal form) rounded to ``d`` decimals with
round-half-to-even.  This is exactly what CPython's ``format(v, ".{d}f")``
does, so the kernel agrees with ``format`` for every finite input in the
supported range, including exact binary ties such as ``0.125`` to 2 decimals
(``"0.12"``) or ``2.5`` to 0 decimals (``"2"``).  Note that a literal such as
``0.00005`` or ``359.999995`` is *not* a tie: its double lies slightly above
or below the decimal midpoint and is rounded accordingly, as Python does
(``format(0.00005, ".4f") == "0.0001"`` because the double is
5.00000000000000023960868e-05).  The only deviation from ``format`` is the
sign of zero: a value that rounds to zero is written without a minus sign
(``"0.0000"``, never ``"-0.0000"``).

The kernel decomposes the IEEE-754 bits into integer part and fraction and
rounds ``fraction * 10**d`` in exact integer arithmetic, so no floating-point
error is involved.  Supported magnitudes are ``|v| < 2**63`` (about 9.2e18);
larger or non-finite values raise :class:`ValueError`.

The kernel is compiled with ``parallel=True``: both passes (row lengths, then
writing each row at its offset in one preallocated buffer) run over rows with
``prange``, on as many threads as numba uses (``NUMBA_NUM_THREADS`` or
``numba.set_num_threads`` limit it).

Import cost
-----------
Importing this module only imports numpy.  numba is imported (and the cached
kernels loaded) on the first call that needs the kernel, and polars on the
first large CSV call.  Small inputs never import either.
"""

from __future__ import annotations

import os
import sys
from typing import Sequence

import numpy as np

__all__ = [
    "fixed_lines",
    "fixed_lines_masked",
    "roundtrip_csv_bytes",
    "write_roundtrip_csv",
]

# Engine choice for ``engine="auto"``.  Both engines give identical results;
# the thresholds only trade start-up cost against throughput.  Measured on a
# 2-core machine: Python's ``format`` costs about 0.45 us per value, the
# kernel about 0.03 us, but its first call in a process costs ~0.55 s when
# numba is not imported yet (import + loading numba's registries) and ~0.02 s
# when numba is already in use.  Python's ``repr`` CSV path costs about
# 0.5 us per cell; polars ~0.03 us, plus ~0.14 s to import it.

#: ``fixed_lines`` uses the kernel for at least this many values when numba
#: has not been imported yet in this process.
FIXED_KERNEL_MIN_VALUES = 1_000_000
#: ... when numba is already imported (e.g. by the solver).
FIXED_KERNEL_MIN_VALUES_NUMBA_LOADED = 40_000
#: ... when the kernel has already been loaded in this process.
FIXED_KERNEL_MIN_VALUES_KERNEL_LOADED = 2_000

#: The CSV writers use polars for at least this many cells (rows x columns)
#: when polars has not been imported yet in this process ...
CSV_POLARS_MIN_CELLS = 250_000
#: ... and for at least this many once polars is imported.
CSV_POLARS_MIN_CELLS_LOADED = 10_000

#: Largest supported magnitude for ``fixed_lines`` (exclusive).
_FIX_MAX = 2.0**63


# ---------------------------------------------------------------------------
# numba kernels (built lazily so that importing this module stays cheap)
# ---------------------------------------------------------------------------

_KERNEL = None


def _get_kernel():
    """Build (or load from numba's on-disk cache) the fixed-point kernel."""
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL

    from numba import njit, prange

    # The helpers are bound as module globals (not closure cells): numba's
    # cache key includes pickled closure cells, and a pickled dispatcher
    # differs between processes, which would defeat the on-disk cache.
    global _nb_round_fixed, _nb_ndigits

    @njit(cache=True, inline="always")
    def _nb_round_fixed(b, d, p):
        """Split the double with bits ``b`` into sign, integer part and the
        first ``d`` decimals (``p == 10**d``), rounded half-to-even exactly.

        Returns ``(code, neg, ip, q)``; code 0 = ok, 1 = not finite,
        2 = too large.  The value written is ``ip + q / p``.
        """
        neg = b < 0
        e = (b >> 52) & 0x7FF
        mant = b & 0xFFFFFFFFFFFFF
        if e == 0x7FF:
            return 1, neg, 0, 0
        if e == 0:
            s = 1074
        else:
            mant |= 1 << 52
            s = 1075 - e
        # |v| = mant / 2**s
        if s <= 0:
            if s < -10:
                return 2, neg, 0, 0
            # an integer below 2**63
            return 0, neg, mant << (-s), 0
        if s > 53:
            ip = 0
            f = mant
        else:
            ip = mant >> s
            f = mant & ((1 << s) - 1)
        # now fraction = f / 2**s with 0 <= f < 2**s, f < 2**53
        q = 0
        if f != 0 and s < 84:
            # f * p < 2**83: split f so that every partial product fits
            # in int64; product = a2 * 2**26 + bl
            hi = f >> 26
            lo = f & 0x3FFFFFF
            a = hi * p
            bb = lo * p
            a2 = a + (bb >> 26)
            bl = bb & 0x3FFFFFF
            if s <= 26:
                q = (a2 << (26 - s)) + (bl >> s)
                rem = bl & ((1 << s) - 1)
                half = 1 << (s - 1)
                if rem > half:
                    cmp = 1
                elif rem < half:
                    cmp = -1
                else:
                    cmp = 0
            else:
                t = s - 26
                q = a2 >> t
                rema = a2 & ((1 << t) - 1)
                halfa = 1 << (t - 1)
                if rema > halfa:
                    cmp = 1
                elif rema < halfa:
                    cmp = -1
                elif bl > 0:
                    cmp = 1
                else:
                    cmp = 0
            if cmp == 0:
                # exact tie: round half to even on the last kept digit
                if d > 0:
                    odd = (q & 1) == 1
                else:
                    odd = (ip & 1) == 1
                if odd:
                    cmp = 1
            if cmp > 0:
                q += 1
                if q >= p:
                    q -= p
                    ip += 1
        # (f != 0 and s >= 84: fraction * p < 2**83 / 2**84 = 0.5, so q = 0)
        return 0, neg, ip, q

    @njit(cache=True, inline="always")
    def _nb_ndigits(x):
        n = 1
        while n < 19 and x >= _POW10_19[n]:
            n += 1
        return n

    @njit(cache=True, parallel=True)
    def _fixed_kernel(bits, dec, pow10, pbuf, poff, suffix, present, use_mask, dig2):
        n, m = bits.shape
        ns = suffix.shape[0]
        lens = np.empty(n, np.int64)
        for r in prange(n):
            ln = ns
            for c in range(m):
                if use_mask and not present[r, c]:
                    continue
                d = dec[c]
                code, neg, ip, q = _nb_round_fixed(bits[r, c], d, pow10[d])
                if code != 0:
                    ln = -code
                    break
                ln += poff[c + 1] - poff[c] + _nb_ndigits(ip)
                if d > 0:
                    ln += d + 1
                if neg and (ip != 0 or q != 0):
                    ln += 1
            lens[r] = ln
        offs = np.empty(n + 1, np.int64)
        offs[0] = 0
        tot = 0
        for r in range(n):
            ln = lens[r]
            if ln < 0:
                for c in range(m):
                    if use_mask and not present[r, c]:
                        continue
                    d = dec[c]
                    code, neg, ip, q = _nb_round_fixed(bits[r, c], d, pow10[d])
                    if code != 0:
                        return np.empty(0, np.uint8), offs, r, c, code
            tot += ln
            offs[r + 1] = tot
        buf = np.empty(tot, np.uint8)
        for r in prange(n):
            pos = offs[r]
            for c in range(m):
                if use_mask and not present[r, c]:
                    continue
                for k in range(poff[c], poff[c + 1]):
                    buf[pos] = pbuf[k]
                    pos += 1
                d = dec[c]
                code, neg, ip, q = _nb_round_fixed(bits[r, c], d, pow10[d])
                if neg and (ip != 0 or q != 0):
                    buf[pos] = 45  # '-'
                    pos += 1
                nd = _nb_ndigits(ip)
                k = pos + nd
                x = ip
                while x >= 100:
                    t = x // 100
                    j = (x - t * 100) * 2
                    k -= 2
                    buf[k] = dig2[j]
                    buf[k + 1] = dig2[j + 1]
                    x = t
                if x >= 10:
                    j = x * 2
                    buf[pos] = dig2[j]
                    buf[pos + 1] = dig2[j + 1]
                else:
                    buf[pos] = 48 + x
                pos += nd
                if d > 0:
                    buf[pos] = 46  # '.'
                    pos += 1
                    k = pos + d
                    x = q
                    while k - pos >= 2:
                        t = x // 100
                        j = (x - t * 100) * 2
                        k -= 2
                        buf[k] = dig2[j]
                        buf[k + 1] = dig2[j + 1]
                        x = t
                    if k > pos:
                        buf[pos] = 48 + x
                    pos += d
            for k in range(ns):
                buf[pos] = suffix[k]
                pos += 1
        return buf, offs, -1, -1, 0

    _KERNEL = _fixed_kernel
    return _KERNEL


# ---------------------------------------------------------------------------
# fixed-point lines
# ---------------------------------------------------------------------------


def _check_fixed_args(prefixes, values, decimals, suffix):
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim != 2:
        raise ValueError(f"values must be 2-D (n, m), got shape {values.shape}")
    m = values.shape[1]
    prefixes = [bytes(p) for p in prefixes]
    decimals = [int(d) for d in decimals]
    if len(prefixes) != m or len(decimals) != m:
        raise ValueError(
            f"need {m} prefixes and decimals for {m} columns, "
            f"got {len(prefixes)} and {len(decimals)}"
        )
    for d in decimals:
        if not 0 <= d <= 9:
            raise ValueError(f"decimals must be in 0..9, got {d}")
    return prefixes, values, decimals, bytes(suffix)


def _fix_py(v: float, d: int) -> str:
    """Pure-Python ``fix(v, d)``: ``format`` without a minus on zero."""
    s = format(v, f".{d}f")
    if s[0] == "-" and not s.strip("-0."):
        s = s[1:]
    return s


def _clear_minus_zeros(values, decimals, present):
    """Copy of ``values`` where every value that ``format`` would write as
    ``-0.00..`` is replaced by +0.0 (only negative values above
    ``-2 * 10**-d`` are candidates; each is checked with ``format`` itself).
    """
    out = values
    for c, d in enumerate(decimals):
        col = values[:, c]
        cand = np.signbit(col) & (col > -2.0 * 10.0**-d)
        if present is not None:
            cand &= present[:, c]
        for r in np.flatnonzero(cand).tolist():
            if _fix_py(float(col[r]), d) != format(float(col[r]), f".{d}f"):
                if out is values:
                    out = values.copy()
                out[r, c] = 0.0
    return out


def _fixed_rows_py(prefixes, values, decimals, present, suffix):
    """Python engine: the rows as a list of str (latin-1), one ``str.format``
    template per row (per mask pattern in the masked case), with columns
    passed by position."""
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(values) < _FIX_MAX)  # NaN, inf or too large
    if present is not None:
        bad &= present
    if bad.any():
        r, c = (int(i) for i in np.argwhere(bad)[0])
        if np.isfinite(values[r, c]):
            raise ValueError(
                f"fixed_lines: |value| at row {r}, column {c} is too large (>= 2**63)"
            )
        raise ValueError(f"fixed_lines: value at row {r}, column {c} is not finite")
    n, m = values.shape
    if n == 0:
        return []
    values = _clear_minus_zeros(values, decimals, present)

    def esc(b):
        return b.decode("latin-1").replace("{", "{{").replace("}", "}}")

    pre = [esc(p) for p in prefixes]
    suf = esc(suffix)

    def template(cols):
        return "".join(f"{pre[c]}{{{c}:.{decimals[c]}f}}" for c in cols) + suf

    if m == 0:
        return [suffix.decode("latin-1")] * n
    if present is None:
        return list(map(template(range(m)).format, *values.T.tolist()))
    # one template per distinct pattern of present columns
    patterns, which = np.unique(present, axis=0, return_inverse=True)
    fmts = [template(np.flatnonzero(p).tolist()).format for p in patterns]
    return [fmts[k](*row) for k, row in zip(which.ravel().tolist(), values.tolist())]


_POW10 = np.array([10**k for k in range(10)], dtype=np.int64)
_POW10_19 = np.array([10**k for k in range(19)], dtype=np.int64)
_DIG2 = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8).copy()


def _fixed_lines_impl(prefixes, values, decimals, present, suffix, engine, buffer=False):
    """The text of :func:`fixed_lines`; with ``buffer``, ``(uint8 array, row offsets)`` instead."""
    n, m = values.shape
    if engine == "auto":
        if _KERNEL is not None:
            limit = FIXED_KERNEL_MIN_VALUES_KERNEL_LOADED
        elif "numba" in sys.modules:
            limit = FIXED_KERNEL_MIN_VALUES_NUMBA_LOADED
        else:
            limit = FIXED_KERNEL_MIN_VALUES
        engine = "numba" if n * m >= limit else "python"
    if engine == "python":
        rows = _fixed_rows_py(prefixes, values, decimals, present, suffix)
        text = "".join(rows).encode("latin-1")
        if not buffer:
            return text
        offs = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.fromiter(map(len, rows), dtype=np.int64, count=n), out=offs[1:])
        return np.frombuffer(text, dtype=np.uint8), offs
    if engine != "numba":
        raise ValueError(f"engine must be 'auto', 'numba' or 'python', got {engine!r}")
    kernel = _get_kernel()
    pbuf = np.frombuffer(b"".join(prefixes) or b"\0", dtype=np.uint8)
    poff = np.zeros(m + 1, dtype=np.int64)
    poff[1:] = np.cumsum([len(p) for p in prefixes])
    sbuf = np.frombuffer(suffix or b"\0", dtype=np.uint8)[: len(suffix)]
    dec = np.asarray(decimals, dtype=np.int64).reshape(m)
    if present is None:
        mask = np.ones((1, 1), dtype=np.bool_)
        use_mask = False
    else:
        mask = present
        use_mask = True
    buf, offs, r, c, code = kernel(
        values.view(np.int64), dec, _POW10, pbuf, poff, sbuf, mask, use_mask, _DIG2
    )
    if code == 1:
        raise ValueError(f"fixed_lines: value at row {r}, column {c} is not finite")
    if code == 2:
        raise ValueError(
            f"fixed_lines: |value| at row {r}, column {c} is too large (>= 2**63)"
        )
    return (buf, offs) if buffer else buf.tobytes()


def fixed_lines(
    prefixes: Sequence[bytes],
    values: np.ndarray,
    decimals: Sequence[int],
    suffix: bytes = b"\n",
    *,
    engine: str = "auto",
) -> bytes:
    """Format rows of fixed-point numbers with a prefix before each column.

    Row ``r`` becomes ``prefixes[0] + fix(values[r, 0], decimals[0]) +
    prefixes[1] + ... + fix(values[r, m-1], decimals[m-1]) + suffix``.

    Parameters
    ----------
    prefixes : sequence of bytes, length m
        Text written before each column, e.g. ``[b"G1 X", b" Y", b" Z"]``.
    values : array_like of float, shape (n, m)
        Values to write; converted to C-contiguous float64.
    decimals : sequence of int, length m
        Number of decimals per column, each in 0..9.  With 0 no decimal
        point is written.
    suffix : bytes, optional
        Written at the end of every row (default ``b"\\n"``).
    engine : {"auto", "numba", "python"}, optional
        ``"auto"`` (default) uses the numba kernel for large inputs (see
        ``FIXED_KERNEL_MIN_VALUES*``) and Python's ``format`` for small ones,
        so that a small job does not pay numba's start-up.  Both produce
        identical output.

    Returns
    -------
    bytes
        The concatenated rows (``b""`` for ``n == 0``).

    Raises
    ------
    ValueError
        If a value is NaN, infinite or ``|v| >= 2**63``, or the argument
        lengths/shapes do not match.

    Notes
    -----
    ``fix(v, d)`` equals ``format(v, f".{d}f")`` (exact binary value,
    round-half-to-even), except that a result that rounds to zero is written
    without a minus sign.  No exponent is ever written.

    Examples
    --------
    >>> fixed_lines([b"X", b" Y"], np.array([[1.5, -0.00004]]), [3, 4])
    b'X1.500 Y0.0000\\n'
    """
    prefixes, values, decimals, suffix = _check_fixed_args(
        prefixes, values, decimals, suffix
    )
    return _fixed_lines_impl(prefixes, values, decimals, None, suffix, engine)


def fixed_lines_masked(
    prefixes: Sequence[bytes],
    values: np.ndarray,
    decimals: Sequence[int],
    present: np.ndarray,
    suffix: bytes = b"\n",
    *,
    engine: str = "auto",
    buffer: bool = False,
):
    """Like :func:`fixed_lines`, but leave out the columns not present.

    A column ``c`` with ``present[r, c] == False`` is omitted from row ``r``
    entirely, its prefix included.  This lets an NC writer drop words whose
    value did not change.

    Parameters
    ----------
    prefixes : sequence of bytes, length m
        Text written before each present column.
    values : array_like of float, shape (n, m)
        Values to write.  Values that are not present are not looked at
        (they may be NaN).
    decimals : sequence of int, length m
        Number of decimals per column, each in 0..9.
    present : array_like of bool, shape (n, m)
        Which columns to write in each row.
    suffix : bytes, optional
        Written at the end of every row, also when no column is present
        (default ``b"\\n"``).
    engine : {"auto", "numba", "python"}, optional
        As in :func:`fixed_lines`.
    buffer : bool, optional
        Return ``(text, offsets)`` instead of bytes: ``text`` a uint8 array
        of the same bytes (no copy into a bytes object), ``offsets`` int64 of
        shape (n + 1,), row ``r`` being ``text[offsets[r]:offsets[r + 1]]``.
        For callers that cut the text into pieces (default False).

    Returns
    -------
    bytes, or (ndarray of uint8, ndarray of int64) with ``buffer``
        The concatenated rows.

    Raises
    ------
    ValueError
        If a present value is not finite or too large, or shapes mismatch.

    Examples
    --------
    Omit words whose value is unchanged from the previous row:

    >>> v = np.array([[1.0, 2.0], [1.0, 3.0]])
    >>> changed = np.ones(v.shape, dtype=bool)
    >>> changed[1:] = v[1:] != v[:-1]
    >>> fixed_lines_masked([b"X", b" Y"], v, [1, 1], changed)
    b'X1.0 Y2.0\\n Y3.0\\n'
    """
    prefixes, values, decimals, suffix = _check_fixed_args(
        prefixes, values, decimals, suffix
    )
    present = np.ascontiguousarray(present, dtype=np.bool_)
    if present.shape != values.shape:
        raise ValueError(
            f"present has shape {present.shape}, values has {values.shape}"
        )
    return _fixed_lines_impl(prefixes, values, decimals, present, suffix, engine, buffer)


# ---------------------------------------------------------------------------
# round-trip CSV
# ---------------------------------------------------------------------------


def _check_csv_args(header, columns):
    header = [str(h) for h in header]
    if len(header) != len(columns):
        raise ValueError(
            f"header has {len(header)} names but {len(columns)} columns given"
        )
    for h in header:
        if any(ch in h for ch in ',"\r\n'):
            raise ValueError(f"header name {h!r} contains a comma, quote or newline")
    cols = []
    n = None
    for h, col in zip(header, columns):
        a = np.asarray(col)
        if a.ndim != 1:
            raise ValueError(f"column {h!r} must be 1-D, got shape {a.shape}")
        if np.issubdtype(a.dtype, np.bool_):
            raise TypeError(f"column {h!r}: bool columns are not supported")
        if np.issubdtype(a.dtype, np.integer):
            if a.dtype != np.int64:
                if a.dtype == np.uint64 and a.size and a.max() > np.iinfo(np.int64).max:
                    raise ValueError(f"column {h!r}: value does not fit in int64")
                a = a.astype(np.int64)
        elif np.issubdtype(a.dtype, np.floating):
            a = a.astype(np.float64, copy=False)
        else:
            raise TypeError(f"column {h!r}: dtype {a.dtype} is neither int nor float")
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise ValueError(
                f"column {h!r} has {a.shape[0]} rows, the first column has {n}"
            )
        cols.append(np.ascontiguousarray(a))
    return header, cols, (n or 0)


def _csv_body_py(cols) -> bytes:
    """Body lines via ``str`` (ints) and ``repr`` (floats)."""
    if not cols:
        return b""
    # tolist() gives Python ints and floats; repr(int) is str(int) and
    # repr(float) is the shortest text that round-trips
    strcols = [list(map(repr, a.tolist())) for a in cols]
    if len(strcols) == 1:
        lines = strcols[0]
    else:
        lines = list(map(",".join, zip(*strcols)))
    if not lines:
        return b""
    return ("\n".join(lines) + "\n").encode("ascii")


def _polars_frame(cols):
    import polars as pl

    return pl.DataFrame({f"c{i}": a for i, a in enumerate(cols)})


def _choose_csv_engine(engine, n, ncols):
    if engine == "auto":
        if n == 0:
            return "python"
        if "polars" in sys.modules:
            limit = CSV_POLARS_MIN_CELLS_LOADED
        else:
            limit = CSV_POLARS_MIN_CELLS
        if n * ncols < limit:
            return "python"
        try:
            import polars  # noqa: F401
        except ImportError:  # still correct, only slower
            return "python"
        return "polars"
    if engine not in ("polars", "python"):
        raise ValueError(f"engine must be 'auto', 'polars' or 'python', got {engine!r}")
    return engine


_POLARS_CSV_OPTS = dict(
    include_header=False,
    separator=",",
    line_terminator="\n",
    quote_style="never",
    float_scientific=None,
    float_precision=None,
)


def roundtrip_csv_bytes(
    header: Sequence[str],
    columns: Sequence[np.ndarray],
    *,
    engine: str = "auto",
) -> bytes:
    """Build a CSV whose values parse back exactly.

    The first line is ``",".join(header)``; then one line per row index.
    Integer columns are written as integers, float columns as text that
    ``float()`` parses back to the identical double (shortest round-trip
    form).  No quotes, no spaces, every line ends in ``"\\n"``.

    Parameters
    ----------
    header : sequence of str
        Column names; must not contain ``,``, ``"``, CR or LF.
    columns : sequence of 1-D arrays, all of the same length n
        Integer columns (converted to int64) or float columns (converted to
        float64).
    engine : {"auto", "polars", "python"}, optional
        ``"auto"`` (default) uses polars for large inputs (see
        ``CSV_POLARS_MIN_CELLS``; falls back to Python if polars is not
        installed) and a pure-Python ``repr`` path otherwise.

    Returns
    -------
    bytes
        The CSV text (ASCII).

    Notes
    -----
    The two engines may spell a float differently (polars writes ``1e+16``
    and ``NaN`` where ``repr`` writes ``1e+16`` and ``nan``; polars writes
    ``0.00001`` where ``repr`` writes ``1e-05``), but ``float()`` of either
    spelling gives the same double, negative zero and non-finite values
    included.
    """
    header, cols, n = _check_csv_args(header, columns)
    head = (",".join(header) + "\n").encode("ascii")
    if _choose_csv_engine(engine, n, len(cols)) == "python" or n == 0:
        return head + _csv_body_py(cols)
    import io

    bio = io.BytesIO()
    bio.write(head)
    _polars_frame(cols).write_csv(bio, **_POLARS_CSV_OPTS)
    return bio.getvalue()


def write_roundtrip_csv(
    path: str | os.PathLike,
    header: Sequence[str],
    columns: Sequence[np.ndarray],
    *,
    engine: str = "auto",
) -> None:
    """Write the CSV of :func:`roundtrip_csv_bytes` to ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        File to create or overwrite.
    header, columns, engine
        As in :func:`roundtrip_csv_bytes`.

    Returns
    -------
    None
    """
    header, cols, n = _check_csv_args(header, columns)
    head = (",".join(header) + "\n").encode("ascii")
    with open(path, "wb") as fh:
        fh.write(head)
        if _choose_csv_engine(engine, n, len(cols)) == "python" or n == 0:
            fh.write(_csv_body_py(cols))
        else:
            _polars_frame(cols).write_csv(fh, **_POLARS_CSV_OPTS)
