"""Reader of CL CSV files (SPEC section 6).

One point a line; commas or white space; blank lines and ``#`` lines
skipped; an optional header (a first line holding no number) names the
columns ``x, y, z, i, j, k`` and optionally ``contour``.

Two parsers read the same language. The precise one (a Python loop over
lines) gives every message with file, line and column. The fast one (a
compiled byte tokenizer, for large files) accepts only plain ASCII text
that it can read without doubt; on anything else, and on any error, it
gives up and the precise parser reads the whole file again, so messages and
accepted inputs are those of the precise parser. Its numbers are those of
Python's ``float`` (correctly rounded: the Eisel-Lemire algorithm, and
``float`` itself on the rare numbers it cannot settle).
"""

from __future__ import annotations

import math
import os
import re
import threading

import numpy as np
from numba import carray, njit

from laserpose.core.model import CLData
from laserpose.errors import InputError

_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")  # ASCII digits only
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)\Z", re.IGNORECASE)
MAX_COORD_MM = 1e9
AXIS_TOL = 1e-3      # refuse tool axes whose length differs from 1 by more
NORMALIZED_TOL = 1e-9
REQUIRED = ("x", "y", "z", "i", "j", "k")
FAST_MIN_CHARS = 1 << 16   # the fast parser is tried on texts at least this long


def _fields(line: str) -> list[str]:
    if "," in line:
        return [f.strip() for f in line.split(",")]
    return line.split()


def split_lines(text: str) -> list[str]:
    """Lines as every editor counts them: split at LF only, a trailing CR dropped."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return [ln[:-1] if ln.endswith("\r") else ln for ln in lines]


def _is_number(text: str) -> bool:
    return bool(_NUMBER.match(text)) or bool(_NONFINITE.match(text))


def parse_number(text: str, path: str, line: int, col: int, name: str) -> float:
    """A finite float, or an InputError naming file, line and column."""
    if _NUMBER.match(text):
        v = float(text)
        if math.isfinite(v):
            return v
        raise InputError(f"{name} is {text!r}: not a finite number (too large)", path=path, line=line, column=col)
    if _NONFINITE.match(text):
        raise InputError(f"{name} is {text!r}: not a finite number", path=path, line=line, column=col)
    if text == "":
        raise InputError(f"{name} is empty", path=path, line=line, column=col)
    raise InputError(f"{name} is {text!r}: not a number", path=path, line=line, column=col)


def check_axes(axis: np.ndarray, lines, path: str) -> tuple[np.ndarray, int]:
    """Normalise tool axes; refuse zero ones and those off unit length by more than 1e-3.

    Returns the unit axes and how many were normalised (off by more than 1e-9).
    """
    # Scaled so that huge components cannot overflow (a clear message, not a numpy warning).
    big = np.max(np.abs(axis), axis=1)
    safe = np.where(big > 0, big, 1.0)
    norm = big * np.sqrt(np.sum((axis / safe[:, None]) ** 2, axis=1))
    bad = np.flatnonzero(~(np.abs(norm - 1.0) <= AXIS_TOL))
    if bad.size:
        p = int(bad[0])
        if norm[p] == 0.0:
            raise InputError("zero tool axis (i, j, k) = (0, 0, 0)", path=path, line=int(lines[p]))
        raise InputError(f"tool axis length {norm[p]:.6g} differs from 1 by more than {AXIS_TOL:g}",
                         path=path, line=int(lines[p]))
    return axis / norm[:, None], int(np.sum(np.abs(norm - 1.0) > NORMALIZED_TOL))


def check_points(xyz: np.ndarray, lines, path: str) -> None:
    """Refuse coordinates beyond +/-1e9 mm (1000 km): no machine, and squares would overflow."""
    bad = np.flatnonzero(~np.all(np.abs(xyz) <= MAX_COORD_MM, axis=1))
    if bad.size:
        p = int(bad[0])
        q = int(np.flatnonzero(~(np.abs(xyz[p]) <= MAX_COORD_MM))[0])
        raise InputError(f"{'xyz'[q]} = {xyz[p, q]:.6g} mm is out of range (|value| > {MAX_COORD_MM:g} mm)",
                         path=path, line=int(lines[p]))


def contours_from_labels(labels_per_point: list[str], lines, path: str):
    """Contour indices in order of first appearance; each contour must be contiguous."""
    index: dict[str, int] = {}
    out = np.empty(len(labels_per_point), dtype=np.int64)
    prev = None
    for p, lab in enumerate(labels_per_point):
        if lab != prev:
            if lab in index:
                raise InputError(f"contour {lab!r} is not contiguous: its points must follow one another",
                                 path=path, line=int(lines[p]))
            index[lab] = len(index)
            prev = lab
        out[p] = index[lab]
    return out, list(index)


def _header_of(f: list[str], no: int, path: str):
    """``(header, cols, ccol)`` if the fields ``f`` of line ``no`` are a header, else None."""
    if any(_is_number(x) for x in f):
        return None
    header = [x.strip().lower() for x in f]
    seen = set()
    for c, name in enumerate(header, start=1):
        if name and name in seen:
            raise InputError(f"duplicate column {name!r} in the header", path=path, line=no, column=c)
        seen.add(name)
    missing = [r for r in REQUIRED if r not in header]
    if missing:
        raise InputError(f"header lacks column(s) {', '.join(missing)} "
                         f"(needs x, y, z, i, j, k; optional contour)", path=path, line=no)
    cols = [header.index(r) for r in REQUIRED]
    ccol = header.index("contour") if "contour" in header else -1
    return header, cols, ccol


def _row_of(s: str, no: int, header, cols, ccol, path: str):
    """The six numbers and the contour label of the data line ``s`` (stripped), line ``no``."""
    f = _fields(s)
    width = len(header) if header is not None else 6
    if len(f) != width:
        what = "header has" if header is not None else "line without a header needs"
        raise InputError(f"{len(f)} values, but the {what} {width} "
                         f"({'too many' if len(f) > width else 'too few'} columns)",
                         path=path, line=no)
    row = [parse_number(f[c], path, no, c + 1, REQUIRED[q]) for q, c in enumerate(cols)]
    return row, (f[ccol].strip() if ccol >= 0 else "0")


def _finish(arr: np.ndarray, lines_a: np.ndarray, labels, path: str) -> CLData:
    check_points(arr[:, :3], lines_a, path)
    axis, normalized = check_axes(arr[:, 3:6], lines_a, path)
    contour, names = contours_from_labels(labels, lines_a, path)
    return CLData(arr[:, :3].copy(), axis, contour, names, lines_a, path, normalized)


def parse_cl_csv(text: str, path: str) -> CLData:
    """Parse CL CSV text.

    Large texts go through the fast parser first; whatever it does not
    accept without doubt is read by the precise one (same result, same
    messages).

    Parameters
    ----------
    text : str
        The file's text (BOM already removed).
    path : str
        For messages.

    Returns
    -------
    CLData

    Raises
    ------
    InputError
        With file, line and column of the first problem.
    """
    if len(text) >= FAST_MIN_CHARS:
        cl = parse_cl_csv_fast(text, path)
        if cl is not None:
            return cl
    return parse_cl_csv_precise(text, path)


def parse_cl_csv_bytes(data: bytes, path: str) -> CLData:
    """Parse a CL CSV file from its bytes: as :func:`parse_cl_csv` of the decoded text.

    For a reader that has the file's bytes: plain ASCII files go through the
    fast parser without being decoded (no copy of the file as text); anything
    else, and anything the fast parser is in doubt about, is decoded
    (:func:`~laserpose.io.files.decode_utf8`: BOM, encoding errors) and parsed
    as text.
    """
    from laserpose.io.files import decode_utf8
    if len(data) >= FAST_MIN_CHARS and data.isascii():
        cl = parse_cl_csv_fast(data, path)
        if cl is not None:
            return cl
        return parse_cl_csv_precise(decode_utf8(data, path), path)
    return parse_cl_csv(decode_utf8(data, path), path)


def parse_cl_csv_precise(text: str, path: str) -> CLData:
    """The precise parser: a Python loop over lines (arguments as :func:`parse_cl_csv`)."""
    header: list[str] | None = None
    cols = None
    ccol = -1
    rows: list[list[float]] = []
    labels: list[str] = []
    lines: list[int] = []
    for no, raw in enumerate(split_lines(text), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if cols is None:
            info = _header_of(_fields(s), no, path)
            if info is not None:
                header, cols, ccol = info
                continue
            cols = list(range(6))
            ccol = -1
        row, label = _row_of(s, no, header, cols, ccol, path)
        rows.append(row)
        labels.append(label)
        lines.append(no)
    if not rows:
        raise InputError("no CL points (the file is empty or holds only comments and a header)", path=path)
    return _finish(np.array(rows, dtype=float), np.array(lines, dtype=np.int64), labels, path)


# ---------------------------------------------------------------------------------------------
# The fast parser.

_BAD_CHARS = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")   # after one trailing CR is dropped


def _pow5_tables():
    """128-bit truncated powers of five, 5**q for q in [-342, 308] (as in Lemire's fast_float)."""
    hi = np.empty(651, dtype=np.uint64)
    lo = np.empty(651, dtype=np.uint64)
    mask = (1 << 64) - 1
    for q in range(-342, 309):
        if q < 0:
            p5 = 5 ** -q
            z = p5.bit_length()          # the least z with 2**z >= p5 (p5 is no power of two)
            b = z + 127 if q >= -27 else 2 * z + 128
            c = (1 << b) // p5 + 1
            while c >= 1 << 128:
                c >>= 1
        else:
            c = 5 ** q
            while c < 1 << 127:
                c <<= 1
            while c >= 1 << 128:
                c >>= 1
        hi[q + 342] = c >> 64
        lo[q + 342] = c & mask
    return hi, lo


_TABLES: list = []


def _tables():
    if not _TABLES:
        hi, lo = _pow5_tables()
        p2 = np.array([0.0] + [math.ldexp(1.0, e - 1075) for e in range(1, 2047)])
        _TABLES.extend([hi, lo, np.array([10.0 ** k for k in range(23)]), p2])
    return _TABLES


_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_ONES = np.uint64(0xFFFFFFFFFFFFFFFF)
_MASK9 = np.uint64(0x1FF)
_U1 = np.uint64(1)
_U3 = np.uint64(3)
_U52 = np.uint64(52)
_U63 = np.uint64(63)
_HIDDEN = np.uint64(1 << 52)
_TWO53U = np.uint64(1 << 53)
_U0 = np.uint64(0)
_U9 = np.uint64(9)
_U10 = np.uint64(10)
_U48 = np.uint64(48)


@njit(cache=True, inline="always")
def _mul128(a, b):
    a_lo = a & _M32
    a_hi = a >> _S32
    b_lo = b & _M32
    b_hi = b >> _S32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> _S32) + (p1 & _M32) + (p2 & _M32)
    lo = (mid << _S32) | (p0 & _M32)
    hi = p3 + (p1 >> _S32) + (p2 >> _S32) + (mid >> _S32)
    return hi, lo


@njit(cache=True, inline="always")
def _decimal_to_float(w, q, p5hi, p5lo, p2):
    """w * 10**q correctly rounded (w a uint64 > 0), or -1.0 where the algorithm is not sure."""
    if q < -342 or q > 308:
        return -1.0
    wu = w
    lz = 0
    for sh in (32, 16, 8, 4, 2, 1):
        if (wu >> np.uint64(64 - sh)) == np.uint64(0):
            wu = wu << np.uint64(sh)
            lz += sh
    idx = q + 342
    hi, lo = _mul128(wu, p5hi[idx])
    if (hi & _MASK9) == _MASK9:
        hi2, lo2 = _mul128(wu, p5lo[idx])
        lo = lo + hi2
        if hi2 > lo:
            hi = hi + _U1
    if lo == _ONES and not (-27 <= q <= 55):
        return -1.0
    upper = np.int64(hi >> _U63)
    shift = np.uint64(upper + 9)
    mant = hi >> shift
    power2 = ((217706 * q) >> 16) + 63 + upper - lz + 1023
    if power2 <= 0:
        return -1.0                  # subnormal: leave it to float()
    if lo <= _U1 and -4 <= q <= 23 and (mant & _U3) == _U1:
        if (mant << shift) == hi:
            mant = mant & ~_U1
    mant = mant + (mant & _U1)
    mant = mant >> _U1
    if mant >= (_HIDDEN << _U1):
        mant = _HIDDEN
        power2 += 1
    if power2 >= 2047:
        return -1.0
    return float(mant) * p2[power2]      # exact: a 53-bit integer times a power of two


@njit(cache=True, inline="always")
def _digits(buf, pos, b, w):
    """Read decimal digits from ``buf[pos:b]`` into ``w`` (uint64, wrapping past 19 digits);
    returns ``(position after them, w)``."""
    while pos < b:
        d = np.uint64(buf[pos]) - _U48
        if d > _U9:
            break
        w = w * _U10 + d
        pos += 1
    return pos, w


@njit(cache=True, inline="always")
def _number(buf, a, b, p5hi, p5lo, p10, p2):
    """Parse ``buf[a:b]`` by the grammar of ``_NUMBER``.

    Returns ``(status, value)``: 0 parsed, 1 valid but left to ``float()``,
    2 not a number of that grammar.
    """
    pos = a
    neg = False
    if pos < b and (buf[pos] == 43 or buf[pos] == 45):
        neg = buf[pos] == 45
        pos += 1
    i0 = pos
    pos, w = _digits(buf, pos, b, np.uint64(0))     # all digits; exact while there are at most 19
    i1 = pos
    nf = 0
    if pos < b and buf[pos] == 46:
        f0 = pos + 1
        pos, w = _digits(buf, f0, b, w)
        nf = pos - f0
    if i1 == i0 and nf == 0:
        return 2, 0.0
    ev = 0
    if pos < b and (buf[pos] == 101 or buf[pos] == 69):
        pos += 1
        eneg = False
        if pos < b and (buf[pos] == 43 or buf[pos] == 45):
            eneg = buf[pos] == 45
            pos += 1
        e0 = pos
        while pos < b and buf[pos] >= 48 and buf[pos] <= 57:
            if ev < 100000:
                ev = ev * 10 + (np.int64(buf[pos]) - 48)
            pos += 1
        if pos == e0:
            return 2, 0.0
        if ev >= 100000:
            return 1, 0.0
        if eneg:
            ev = -ev
    if pos != b:
        return 2, 0.0
    if (i1 - i0) + nf > 19:
        # Leading zeros do not count; more than 19 significant digits go to float().
        s = i0
        while s < i1 and buf[s] == 48:
            s += 1
        f0 = i1 + 1 if nf > 0 else i1
        t = f0
        if s == i1:
            while t < f0 + nf and buf[t] == 48:
                t += 1
        if (i1 - s) + (f0 + nf - t) > 19:
            return 1, 0.0
    if w == _U0:
        return 0, (-0.0 if neg else 0.0)
    e10 = ev - nf
    if w <= _TWO53U and -22 <= e10 <= 22:
        v = float(w) * p10[e10] if e10 >= 0 else float(w) / p10[-e10]
        return 0, (-v if neg else v)
    v = _decimal_to_float(w, e10, p5hi, p5lo, p2)
    if v < 0.0:
        return 1, 0.0
    return 0, (-v if neg else v)


@njit(cache=True, nogil=True)
def _scan(buf, pos, end, line_no, colmap, ccol, xyz, ax, lines, row_a, row_b, lab_a, lab_b, slow, p5hi, p5lo,
          p10, p2):
    """Data rows from ``buf[pos:end]`` (``pos`` at the start of line ``line_no``, ``end`` at the
    end of a line).

    ``colmap[f]`` is the output column (0-5: x y z in ``xyz``, i j k in ``ax``)
    of field f, or -1 for an ignored field; ``ccol`` the contour field or -1.
    Fills, per row, the numbers, the line, the span of the stripped line, the
    span of the contour label and
    whether a number is left to ``float()``. Returns ``(ok, rows, line_no)``
    (the line number after the last line); not ok means: in doubt, let the
    precise parser read the file.
    """
    n = end
    cap = xyz.shape[0]
    width = colmap.shape[0]
    r = 0
    while pos < n:
        e = pos
        while e < n:
            c = buf[e]
            if c == 10:
                break
            if c < 32 or c >= 127:
                if c == 13 and e + 1 < n and buf[e + 1] == 10:
                    e += 1
                    continue
                if c != 9:
                    return False, r, line_no
            e += 1
        le = e
        if le > pos and buf[le - 1] == 13:
            le -= 1
        a = pos
        while a < le and (buf[a] == 32 or buf[a] == 9):
            a += 1
        b = le
        while b > a and (buf[b - 1] == 32 or buf[b - 1] == 9):
            b -= 1
        no = line_no
        pos = e + 1
        line_no += 1
        if a == b or buf[a] == 35:
            continue
        if r >= cap:
            return False, r, line_no
        comma = False
        for t in range(a, b):
            if buf[t] == 44:
                comma = True
                break
        f = 0
        t = a
        while True:
            if comma:
                fa = t
                while t < b and buf[t] != 44:
                    t += 1
                fb = t
                while fa < fb and (buf[fa] == 32 or buf[fa] == 9):
                    fa += 1
                while fb > fa and (buf[fb - 1] == 32 or buf[fb - 1] == 9):
                    fb -= 1
            else:
                fa = t
                while t < b and buf[t] != 32 and buf[t] != 9:
                    t += 1
                fb = t
            if f >= width:
                return False, r, line_no
            q = colmap[f]
            if q >= 0:
                st, v = _number(buf, fa, fb, p5hi, p5lo, p10, p2)
                if st == 2:
                    return False, r, line_no
                if st == 1:
                    slow[r] = True
                if q < 3:
                    xyz[r, q] = v
                else:
                    ax[r, q - 3] = v
            if f == ccol:
                lab_a[r] = fa
                lab_b[r] = fb
            f += 1
            if t >= b:
                break
            if comma:
                t += 1              # past the comma
            else:
                while t < b and (buf[t] == 32 or buf[t] == 9):
                    t += 1
        if f != width:
            return False, r, line_no
        lines[r] = no
        row_a[r] = a
        row_b[r] = b
        r += 1
    return True, r, line_no


@njit(cache=True, inline="always")
def _ascii_bytes(text):
    """The characters of a 1-byte-kind str as a uint8 array over its own memory (no copy;
    valid while ``text`` lives). The caller has checked that the text is ASCII."""
    return carray(text._data, (len(text),), np.uint8)


_NL8 = np.uint64(0x0A0A0A0A0A0A0A0A)
_LOW7 = np.uint64(0x7F7F7F7F7F7F7F7F)
_ONES8 = np.uint64(0x0101010101010101)
_U7 = np.uint64(7)
_U56 = np.uint64(56)


@njit(cache=True, nogil=True)
def _count_nl(buf, a, b):
    """Newlines in ``buf[a:b]``, eight bytes a step where the memory is aligned."""
    k = 0
    t = a
    addr = buf.ctypes.data
    while t < b and (addr + t) % 8 != 0:
        k += buf[t] == 10
        t += 1
    nw = (b - t) // 8
    if nw > 0:
        words = buf[t:t + 8 * nw].view(np.uint64)
        for q in range(nw):
            y = words[q] ^ _NL8
            z = ~(((y & _LOW7) + _LOW7) | y | _LOW7)      # the top bit of every zero byte
            k += np.int64(((z >> _U7) * _ONES8) >> _U56)
        t += 8 * nw
    while t < b:
        k += buf[t] == 10
        t += 1
    return k


@njit(cache=True, nogil=True)
def _count_newlines(text, a, b):
    """:func:`_count_nl` over the characters of an ASCII str."""
    return _count_nl(_ascii_bytes(text), a, b)


@njit(cache=True, nogil=True)
def _scan_text(text, pos, end, line_no, colmap, ccol, xyz, ax, lines, row_a, row_b, lab_a, lab_b, slow, p5hi,
               p5lo, p10, p2):
    """:func:`_scan` over the characters of an ASCII str."""
    return _scan(_ascii_bytes(text), pos, end, line_no, colmap, ccol, xyz, ax, lines, row_a, row_b, lab_a, lab_b,
                 slow, p5hi, p5lo, p10, p2)


@njit(cache=True, nogil=True)
def _unit_axes(xyz, ax, max_coord, axis_tol, norm_tol):
    """:func:`check_points` and :func:`check_axes` of points and raw axes in one pass (the
    same operations in the same order). Returns ``(axes, normalized, ok)``; not ok where a
    check fails or a value is not finite: then the numpy functions decide (and word the error).
    """
    n = xyz.shape[0]
    axis = np.empty((n, 3))
    normalized = 0
    for p in range(n):
        if not (abs(xyz[p, 0]) <= max_coord and abs(xyz[p, 1]) <= max_coord and abs(xyz[p, 2]) <= max_coord):
            return axis, 0, False
        a0 = ax[p, 0]
        a1 = ax[p, 1]
        a2 = ax[p, 2]
        big = max(abs(a0), abs(a1), abs(a2))
        if not math.isfinite(big):
            return axis, 0, False
        safe = big if big > 0 else 1.0
        q0 = a0 / safe
        q1 = a1 / safe
        q2 = a2 / safe
        norm = big * math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        d = abs(norm - 1.0)
        if not (d <= axis_tol):
            return axis, 0, False
        if d > norm_tol:
            normalized += 1
        axis[p, 0] = a0 / norm
        axis[p, 1] = a1 / norm
        axis[p, 2] = a2 / norm
    return axis, normalized, True


@njit(cache=True)
def _label_runs_text(text, lab_a, lab_b, n):
    """:func:`_label_runs` over the characters of an ASCII str."""
    return _label_runs(_ascii_bytes(text), lab_a, lab_b, n)


@njit(cache=True)
def _label_runs(buf, lab_a, lab_b, n):
    """Rows where the contour label differs from the previous row's."""
    starts = np.empty(n, np.int64)
    k = 0
    for r in range(n):
        new = r == 0
        if not new:
            la = lab_b[r] - lab_a[r]
            if la != lab_b[r - 1] - lab_a[r - 1]:
                new = True
            else:
                p = lab_a[r]
                o = lab_a[r - 1]
                for t in range(la):
                    if buf[p + t] != buf[o + t]:
                        new = True
                        break
        if new:
            starts[k] = r
            k += 1
    return starts[:k]


THREAD_MIN_BYTES = 1 << 22   # texts at least this long are tokenized on several threads


def _threads(nbytes: int) -> int:
    if nbytes < THREAD_MIN_BYTES:
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, 8, nbytes // THREAD_MIN_BYTES))


def _on_threads(m: int, fn) -> None:
    """``fn(k)`` for k in range(m): k >= 1 on threads, k = 0 on this one."""
    threads = [threading.Thread(target=fn, args=(k,)) for k in range(1, m)]
    for t in threads:
        t.start()
    try:
        fn(0)
    finally:
        for t in threads:
            t.join()


def _chunks(text, nl_char, start: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` ranges of ``text[start:]`` (str or bytes) that begin and end at line boundaries."""
    bounds = [start]
    size = len(text) - start
    for k in range(1, parts):
        nl = text.find(nl_char, max(start + size * k // parts, bounds[-1]))
        if nl < 0:
            break
        bounds.append(nl + 1)
    bounds.append(len(text))
    return [(a, b) for a, b in zip(bounds, bounds[1:]) if b > a] or [(start, start)]


def parse_cl_csv_fast(text: str | bytes, path: str) -> CLData | None:
    """The fast parser: CLData, or None where it is in doubt (then use the precise one).

    ``text`` is the file's text, or its bytes (then only plain ASCII is read
    here). It raises only where the precise parser raises the same error: a
    coordinate or tool axis refused by :func:`check_points` or
    :func:`check_axes`, a contour that is not contiguous.
    """
    if not text.isascii():          # also: a str of one byte a character, read in place
        return None
    if isinstance(text, str):
        try:
            _count_newlines(text, 0, 0)     # the str kernels compile (numba internals as expected)
        except Exception:                   # pragma: no cover - another numba: read an encoded copy
            return parse_cl_csv_fast(text.encode("ascii"), path)
        nl_char = "\n"
        count, scan, runs, src = _count_newlines, _scan_text, _label_runs_text, text

        def chars(a, b):
            return text[a:b]
    else:
        nl_char = b"\n"
        count, scan, runs, src = _count_nl, _scan, _label_runs, np.frombuffer(text, dtype=np.uint8)

        def chars(a, b):
            return text[a:b].decode("ascii")
    # The first content line (header or data), read as the precise parser does.
    pos = 0
    no = 1
    while True:
        nl = text.find(nl_char, pos)
        end = len(text) if nl < 0 else nl
        raw = chars(pos, end)
        if raw.endswith("\r"):
            raw = raw[:-1]
        if _BAD_CHARS.search(raw):
            return None
        s = raw.strip()
        if s and not s.startswith("#"):
            break
        if nl < 0:
            return None
        pos, no = end + 1, no + 1
    try:
        info = _header_of(_fields(s), no, path)
    except InputError:
        return None
    if info is None:
        header, cols, ccol = None, list(range(6)), -1
        start, start_no = pos, no
    else:
        header, cols, ccol = info
        start, start_no = end + 1, no + 1
    width = len(header) if header is not None else 6
    colmap = np.full(width, -1, dtype=np.int64)
    for q, c in enumerate(cols):
        colmap[c] = q
    parts = _chunks(text, nl_char, start, _threads(len(text) - start))
    m = len(parts)
    counts = [0] * m
    _on_threads(m, lambda k: counts.__setitem__(k, count(src, *parts[k])))
    # Rows of chunk k go to [base[k], base[k] + caps[k]): at most one a line (the last chunk
    # may end without a newline); line numbers follow from the newline counts.
    caps = [c + (k == m - 1) for k, c in enumerate(counts)]
    base = np.concatenate([[0], np.cumsum(caps)]).astype(np.int64)
    first = start_no + np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    total = int(base[-1])
    xyz = np.empty((total, 3))
    ax = np.empty((total, 3))
    lines = np.empty(total, dtype=np.int64)
    row_a = np.empty(total, dtype=np.int64)
    row_b = np.empty(total, dtype=np.int64)
    slow = np.zeros(total, dtype=np.bool_)
    lab_a = np.zeros(total if ccol >= 0 else m, dtype=np.int64)
    lab_b = np.zeros(total if ccol >= 0 else m, dtype=np.int64)
    tables = _tables()
    res: list = [None] * m

    def work(k):
        sl = slice(base[k], base[k + 1]) if ccol >= 0 else slice(k, k + 1)
        rs = slice(base[k], base[k + 1])
        res[k] = scan(src, parts[k][0], parts[k][1], first[k], colmap, ccol, xyz[rs], ax[rs], lines[rs],
                      row_a[rs], row_b[rs], lab_a[sl], lab_b[sl], slow[rs], *tables)

    _on_threads(m, work)
    if not all(r[0] for r in res):
        return None
    # Close the gaps that skipped lines (comments, blank lines) left between the chunks.
    n = res[0][1]
    for k in range(1, m):
        rows = res[k][1]
        if base[k] != n and rows:
            frm, dst = slice(base[k], base[k] + rows), slice(n, n + rows)
            for arr in (xyz, ax, lines, row_a, row_b, slow) + ((lab_a, lab_b) if ccol >= 0 else ()):
                arr[dst] = arr[frm]
        n += rows
    if n == 0:
        return None
    xyz, ax, lines_a, slow = xyz[:n], ax[:n], lines[:n], slow[:n]
    # Numbers the compiled parser leaves to float(): their whole line, by the precise code.
    for r in np.flatnonzero(slow):
        try:
            row, _ = _row_of(chars(row_a[r], row_b[r]), int(lines_a[r]), header, cols, ccol, path)
        except InputError:
            return None
        xyz[r] = row[:3]
        ax[r] = row[3:]
    axis, normalized, ok = _unit_axes(xyz, ax, MAX_COORD_MM, AXIS_TOL, NORMALIZED_TOL)
    if not ok:                      # the numpy checks raise the error (or, in doubt, decide)
        check_points(xyz, lines_a, path)
        axis, normalized = check_axes(ax, lines_a, path)
    if ccol >= 0:
        starts = runs(src, lab_a, lab_b, n)
        names: dict[str, int] = {}
        for r in starts:
            lab = chars(lab_a[r], lab_b[r])
            if lab in names:
                raise InputError(f"contour {lab!r} is not contiguous: its points must follow one another",
                                 path=path, line=int(lines_a[r]))
            names[lab] = len(names)
        contour = np.repeat(np.arange(len(starts), dtype=np.int64), np.diff(np.append(starts, n)))
        labels = list(names)
    else:
        contour = np.zeros(n, dtype=np.int64)
        labels = ["0"]
    return CLData(xyz, axis, contour, labels, lines_a, path, normalized)
