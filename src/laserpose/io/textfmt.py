"""Fixed-decimal text of many rows of numbers, for NC blocks (SPEC 6).

:func:`fixed_lines` writes rows such as ``G1 X12.3456 Y-0.5000 B45.00000`` in one compiled pass:
a million blocks take a fraction of a second, where Python's ``format`` takes seconds.

Rounding: ``|v| * 10**d`` (one rounding to a double), rounded to the nearest integer (ties to
even), is written with ``d`` decimals: the text is within half a unit of the last decimal of
``v`` (plus 2**-53 of ``|v|``), what SPEC 6's fixed decimals ask; it is Python's ``format`` but
within a hair of a decimal midpoint. A value that rounds to zero has no minus sign. NaN,
infinity and ``|v| * 10**d >= 2**63`` raise :class:`ValueError`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.core.parallel import CHUNKS, chunk

_LIMIT = 2.0 ** 63
_DIG2 = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8).copy()
_P10 = np.array([10 ** k for k in range(20)], dtype=np.uint64)


@njit(cache=True, inline="always")
def _digits(v, scale, d):
    """``(q, n)`` of one value: ``q = rint(|v| * scale)`` as uint64 and the characters it takes
    (sign, digits, point); ``n = -1`` for NaN, infinity or too large."""
    x = np.rint(abs(v) * scale)
    if not x < _LIMIT:
        return np.uint64(0), -1
    q = np.uint64(x)
    nd = d + 1                        # at least one digit before the point
    while nd < 20 and q >= _P10[nd]:
        nd += 1
    return q, nd + (1 if d > 0 else 0) + (1 if v < 0.0 and q != 0 else 0)


@njit(cache=True, inline="always")
def _put_value(buf, pos, v, scale, d, dig2):
    """Write ``v`` with ``d`` decimals (``scale = 10**d``) at ``buf[pos]``; returns the position
    after it. ``v`` is one :func:`_digits` accepted. The digits go in from the right, two at a
    time where they can, at the places :func:`_digits` counted."""
    q, n = _digits(v, scale, d)
    if v < 0.0 and q != 0:
        buf[pos] = 45           # '-'
    k = pos + n
    i = 0
    while i < d:                # the decimals
        if i + 2 <= d:
            t = q // np.uint64(100)
            j = np.int64(q - t * np.uint64(100)) * 2
            buf[k - 1] = dig2[j + 1]
            buf[k - 2] = dig2[j]
            k -= 2
            i += 2
        else:
            t = q // np.uint64(10)
            buf[k - 1] = 48 + np.int64(q - t * np.uint64(10))
            k -= 1
            i += 1
        q = t
    if d > 0:
        k -= 1
        buf[k] = 46             # '.'
    while q >= 100:             # the integer part, at least one digit
        t = q // np.uint64(100)
        j = np.int64(q - t * np.uint64(100)) * 2
        buf[k - 1] = dig2[j + 1]
        buf[k - 2] = dig2[j]
        k -= 2
        q = t
    if q >= 10:
        j = np.int64(q) * 2
        buf[k - 1] = dig2[j + 1]
        buf[k - 2] = dig2[j]
    else:
        buf[k - 1] = 48 + np.int64(q)
    return pos + n


@njit(cache=True, inline="always")
def _put_bytes(buf, pos, src, a, b):
    """Copy ``src[a:b]`` to ``buf[pos]``; returns the position after it."""
    for k in range(a, b):
        buf[pos] = src[k]
        pos += 1
    return pos


@njit(cache=True, inline="always")
def _field_len(v, c, scale, dec, poff):
    """Characters of column ``c``'s prefix and value ``v``; -1 where ``v`` cannot be written."""
    _, k = _digits(v, scale[c], dec[c])
    return -1 if k < 0 else poff[c + 1] - poff[c] + k


@njit(cache=True, inline="always")
def _row_len(v, keep, base, scale, dec, poff):
    """Characters of one row: ``base`` (its suffix) plus the prefix and value of every column c of
    ``v`` where ``keep[c]``; ``(length, -1)``, or ``(-1, c)`` for the first value that cannot be
    written."""
    ln = base
    for c in range(len(v)):
        if keep[c]:
            k = _field_len(v[c], c, scale, dec, poff)
            if k < 0:
                return -1, c
            ln += k
    return ln, -1


@njit(cache=True, inline="always")
def _put_field(buf, pos, v, c, pbuf, poff, scale, dec, dig2):
    """Column ``c``'s prefix and value ``v`` at ``buf[pos]``; returns the position after them."""
    pos = _put_bytes(buf, pos, pbuf, poff[c], poff[c + 1])
    return _put_value(buf, pos, v, scale[c], dec[c], dig2)


@njit(cache=True, parallel=True)
def _fixed_kernel(values, present, use_mask, scale, dec, pbuf, poff, suffix, dig2):
    """The rows into one buffer, on all cores; returns ``(buf, ends, bad_row, bad_col)`` (-1, -1
    when all is well). Two passes over chunks of rows: the length of every row (so that each
    chunk knows where its text starts), then the text."""
    n, m = values.shape
    ends = np.zeros(n + 1, np.int64)
    bad = np.full((CHUNKS, 2), -1, np.int64)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        every = np.ones(m, np.bool_)
        for r in range(lo, hi):
            ln, c = _row_len(values[r], present[r] if use_mask else every, suffix.shape[0], scale, dec, poff)
            if c >= 0:
                bad[ch, 0] = r
                bad[ch, 1] = c
                break
            ends[r + 1] = ln
    for ch in range(CHUNKS):
        if bad[ch, 0] >= 0:
            return np.empty(0, np.uint8), ends, bad[ch, 0], bad[ch, 1]
    for r in range(n):
        ends[r + 1] += ends[r]
    buf = np.empty(ends[n], np.uint8)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        for r in range(lo, hi):
            pos = ends[r]
            for c in range(m):
                if use_mask and not present[r, c]:
                    continue
                pos = _put_field(buf, pos, values[r, c], c, pbuf, poff, scale, dec, dig2)
            _put_bytes(buf, pos, suffix, 0, suffix.shape[0])
    return buf, ends, -1, -1


def fixed_lines(prefixes: Sequence[bytes], values: np.ndarray, decimals: Sequence[int],
                present: np.ndarray | None = None, suffix: bytes = b"\n") -> tuple[np.ndarray, np.ndarray]:
    """Rows of fixed-decimal numbers, each number after its column's prefix.

    Parameters
    ----------
    prefixes : sequence of bytes, length m
        Text before each column, e.g. ``[b"G1 X", b" Y"]``.
    values : array_like of float, shape (n, m)
    decimals : sequence of int, length m
        Decimals of each column, 0-9 (0: no decimal point).
    present : array_like of bool, shape (n, m), optional
        Which columns each row writes (a column left out loses its prefix too); default all.
    suffix : bytes
        The end of every row (default a newline).

    Returns
    -------
    text : ndarray of uint8
        The rows, one after the other.
    ends : ndarray of int64, shape (n + 1,)
        Row ``r`` is ``text[ends[r]:ends[r + 1]]``.

    Raises
    ------
    ValueError
        A written value that is not finite or too large, or shapes that do not match.
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    n, m = values.shape
    if len(prefixes) != m or len(decimals) != m or not all(0 <= int(d) <= 9 for d in decimals):
        raise ValueError(f"need {m} prefixes and {m} decimals in 0..9")
    if present is None:
        mask, use_mask = np.ones((1, 1), dtype=np.bool_), False
    else:
        mask, use_mask = np.ascontiguousarray(present, dtype=np.bool_), True
        if mask.shape != values.shape:
            raise ValueError(f"present has shape {mask.shape}, values {values.shape}")
    pbuf = np.frombuffer(b"".join(prefixes) + b"\0", dtype=np.uint8)
    poff = np.concatenate([[0], np.cumsum([len(p) for p in prefixes])]).astype(np.int64)
    sbuf = np.frombuffer(suffix + b"\0", dtype=np.uint8)[:len(suffix)]
    dec = np.asarray(decimals, dtype=np.int64).reshape(m)
    text, ends, r, c = _fixed_kernel(values, mask, use_mask, 10.0 ** dec, dec, pbuf, poff, sbuf, _DIG2)
    if r >= 0:
        what = "not finite" if not np.isfinite(values[r, c]) else "too large"
        raise ValueError(f"fixed_lines: value at row {r}, column {c} is {what}")
    return text, ends
