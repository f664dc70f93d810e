"""Reader of CL CSV files (SPEC section 6).

One point a line; commas or white space; blank lines and ``#`` lines
skipped; an optional header (a first line holding no number) names the
columns ``x, y, z, i, j, k`` and optionally ``contour``.

Two parsers read the same language. The precise one (a Python loop over
lines) gives every message with file, line and column. The fast one
(``polars.read_csv``, for large files) reads only comma-separated ASCII text
that it can read without doubt; on anything else (white-space separated
fields, an indented line, an empty field, a number polars does not read or
that is not finite) it gives up and the precise parser reads the whole file,
so messages and accepted inputs are those of the precise parser. Its floats
are those of Python's ``float`` (both correctly rounded).
"""

from __future__ import annotations

import math
import re

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.core.model import CLData
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.errors import InputError

_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")  # ASCII digits only
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)\Z", re.IGNORECASE)
MAX_COORD_MM = 1e9
AXIS_TOL = 1e-3      # refuse tool axes whose length differs from 1 by more
NORMALIZED_TOL = 1e-9
REQUIRED = ("x", "y", "z", "i", "j", "k")
FAST_MIN_CHARS = 1 << 16   # the fast parser is tried on texts at least this long (polars' import costs more)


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


@njit(cache=True, parallel=True)
def _axes_kernel(axis, tol, normalized_tol):
    """Unit axes, the first row whose length is off 1 by more than ``tol`` (-1: none) with its
    length, and how many rows are off by more than ``normalized_tol``. Each length is
    ``big * sqrt(sum((a / big)^2))``, ``big`` the largest |component| (1 where it is 0), so that
    huge components cannot overflow."""
    n = axis.shape[0]
    out = np.empty((n, 3))
    first = np.full(CHUNKS, n, np.int64)
    count = np.zeros(CHUNKS, np.int64)
    lengths = np.empty(CHUNKS)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        for r in range(lo, hi):
            a0 = axis[r, 0]
            a1 = axis[r, 1]
            a2 = axis[r, 2]
            big = max(abs(a0), abs(a1), abs(a2))
            if math.isnan(a0) or math.isnan(a1) or math.isnan(a2):
                big = math.nan
            safe = big if big > 0.0 else 1.0
            q0 = a0 / safe
            q1 = a1 / safe
            q2 = a2 / safe
            norm = big * math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            if not abs(norm - 1.0) <= tol and first[ch] == n:
                first[ch] = r
                lengths[ch] = norm
            if abs(norm - 1.0) > normalized_tol:
                count[ch] += 1
            if norm != 0.0:          # (a zero axis is refused: no division by it)
                out[r, 0] = a0 / norm
                out[r, 1] = a1 / norm
                out[r, 2] = a2 / norm
    for ch in range(CHUNKS):
        if first[ch] < n:
            return out, first[ch], lengths[ch], 0
    return out, -1, 1.0, count.sum()


def check_axes(axis: np.ndarray, lines, path: str) -> tuple[np.ndarray, int]:
    """Normalise tool axes; refuse zero ones and those off unit length by more than 1e-3.

    Returns the unit axes and how many were normalised (off by more than 1e-9).
    """
    out, p, norm, count = _axes_kernel(np.ascontiguousarray(axis, dtype=float), AXIS_TOL, NORMALIZED_TOL)
    if p >= 0:
        if norm == 0.0:
            raise InputError("zero tool axis (i, j, k) = (0, 0, 0)", path=path, line=int(lines[p]))
        raise InputError(f"tool axis length {norm:.6g} differs from 1 by more than {AXIS_TOL:g}",
                         path=path, line=int(lines[p]))
    return out, int(count)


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


def _row_of(s: str, no: int, header, cols, ccol, path: str, fcol: int = -1):
    """The six numbers and the contour label of the data line ``s`` (stripped), line ``no``."""
    f = _fields(s)
    width = len(header) if header is not None else 6
    if len(f) != width:
        what = "header has" if header is not None else "line without a header needs"
        raise InputError(f"{len(f)} values, but the {what} {width} "
                         f"({'too many' if len(f) > width else 'too few'} columns)",
                         path=path, line=no)
    row = [parse_number(f[c], path, no, c + 1, REQUIRED[q]) for q, c in enumerate(cols)]
    if fcol >= 0:
        row.append(_feed_value(f[fcol], path, no, fcol + 1))
    return row, (f[ccol].strip() if ccol >= 0 else "0")


FEED_COLUMN = "feed_mm_min"   # SPEC 10a: the feed of the move arriving at the point, mm/min


def _feed_value(text: str, path: str, no: int, col: int) -> float:
    v = parse_number(text, path, no, col, FEED_COLUMN)
    if not v > 0:
        raise InputError(f"{FEED_COLUMN} is {text!r}: a feed must be above 0", path=path, line=no, column=col)
    return v


def _feed_col(header) -> int:
    return header.index(FEED_COLUMN) if header is not None and FEED_COLUMN in header else -1


def _finish(arr: np.ndarray, lines_a: np.ndarray, contour: np.ndarray, names: list[str], path: str,
            feed=None) -> CLData:
    check_points(arr[:, :3], lines_a, path)
    axis, normalized = check_axes(arr[:, 3:6], lines_a, path)
    return CLData(np.ascontiguousarray(arr[:, :3]), axis, contour, names, lines_a, path, normalized, feed=feed)


def parse_cl_csv(text: str | bytes, path: str, *, ascii_text: bool = False) -> CLData:
    """Parse CL CSV text.

    Large texts go through the fast parser first; whatever it does not
    accept without doubt is read by the precise one (same result, same
    messages).

    Parameters
    ----------
    text : str or bytes
        The file's text (BOM already removed), or the file's bytes where they are ASCII (the
        fast parser reads them as they are, without a decoded copy).
    path : str
        For messages.
    ascii_text : bool, optional
        The caller has seen that ``text`` is ASCII (not seen again: 25 ms of a 112 MB file).

    Returns
    -------
    CLData

    Raises
    ------
    InputError
        With file, line and column of the first problem.
    """
    if len(text) >= FAST_MIN_CHARS:
        cl = parse_cl_csv_fast(text, path, ascii_text=ascii_text)
        if cl is not None:
            return cl
    return parse_cl_csv_precise(text.decode("ascii") if isinstance(text, bytes) else text, path)


def parse_cl_csv_precise(text: str, path: str) -> CLData:
    """The precise parser: a Python loop over lines (arguments as :func:`parse_cl_csv`)."""
    header: list[str] | None = None
    cols = None
    ccol = -1
    fcol = -1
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
                fcol = _feed_col(header)
                continue
            cols = list(range(6))
            ccol = -1
        row, label = _row_of(s, no, header, cols, ccol, path, fcol)
        rows.append(row)
        labels.append(label)
        lines.append(no)
    if not rows:
        raise InputError("no CL points (the file is empty or holds only comments and a header)", path=path)
    lines_a = np.array(lines, dtype=np.int64)
    contour, names = contours_from_labels(labels, lines_a, path)
    arr = np.array(rows, dtype=float)
    return _finish(arr, lines_a, contour, names, path, arr[:, 6].copy() if fcol >= 0 else None)


# ---------------------------------------------------------------------------------------------
# The fast parser.

_ASCII_SPACE = " \t\x0b\x0c\r\x1c\x1d\x1e\x1f"   # what str.strip() removes from ASCII text (but LF)


def _data_lines(data: bytes, start: int, first_no: int):
    """Line numbers of the lines of ``data[start:]`` (``first_no`` the first's) that polars reads
    as rows, and which of those rows are data (not empty); None if a line starts with white space
    (only the precise parser knows it)."""
    buf = np.frombuffer(data, dtype=np.uint8)
    nl = np.flatnonzero(buf[start:] == 10) + start
    starts = np.concatenate([[start], nl + 1])
    ends = np.concatenate([nl, [len(buf)]])
    if starts[-1] == len(buf):          # nothing after the last newline
        starts, ends = starts[:-1], ends[:-1]
    length = ends - starts
    first = buf[np.minimum(starts, len(buf) - 1)]
    empty = (length == 0) | ((length == 1) & (first == 13))
    if np.any(((first == 32) | (first == 9)) & ~empty):
        return None
    row = empty | (first != 35)          # polars skips comment lines, gives empty ones a null row
    numbers = first_no + np.flatnonzero(row)
    return numbers, ~empty[row]


def parse_cl_csv_fast(text: str | bytes, path: str, *, ascii_text: bool = False) -> CLData | None:
    """The fast parser: CLData, or None where it is in doubt (then use the precise one).

    Reads comma-separated ASCII text (``str``, or its ``bytes``) with ``polars.read_csv``. It
    raises only where the precise parser raises the same error: a coordinate or tool axis
    refused by :func:`check_points` or :func:`check_axes`, a contour that is not contiguous.
    ``ascii_text``: as :func:`parse_cl_csv`.
    """
    import polars as pl

    if not (ascii_text or text.isascii()):
        return None
    data = text if isinstance(text, bytes) else text.encode("ascii")
    # The first content line (header or data), read as the precise parser does.
    pos = 0
    no = 1
    while True:
        nl = data.find(b"\n", pos)
        end = len(data) if nl < 0 else nl
        s = data[pos:end].decode("ascii").strip()
        if s and not s.startswith("#"):
            break
        if nl < 0:
            return None
        pos, no = end + 1, no + 1
    if "," not in s:                      # white-space separated: the precise parser
        return None
    try:
        info = _header_of(_fields(s), no, path)
    except InputError:
        return None
    if info is None:
        width, cols, ccol, start, skip = 6, list(range(6)), -1, pos, no - 1
        fcol = -1
    else:
        header, cols, ccol = info
        width, start, skip = len(header), end + 1, no
        fcol = _feed_col(header)
    names = [f"c{q}" for q in range(width)]
    schema = {name: (pl.Float64 if q in cols else pl.String) for q, name in enumerate(names)}
    # (a one-byte search first: memchr, several times faster on a file without any '#'); polars reads
    # a text without any '#' faster when it is not told to look for comments (0.3 s against 0.4 s
    # for 1e6 rows), and the rows are the same
    hashes = data.find(b"#", start) >= 0
    try:
        df = pl.read_csv(data, has_header=False, skip_lines=skip, schema=schema, quote_char=None,
                         comment_prefix="#" if hashes else None)
    except pl.exceptions.PolarsError:     # a field it cannot read, a row too long: in doubt
        return None
    nulls = df.null_count().sum_horizontal().item()
    comments = hashes and (data.startswith(b"#", start) or data.find(b"\n#", start) >= 0)
    if not comments and not nulls:        # no comment or empty line (polars gives it a null row)
        lines_a = np.arange(skip + 1, skip + 1 + df.height, dtype=np.int64)
    else:
        found = _data_lines(data, start, skip + 1)
        if found is None or len(found[0]) != df.height:
            return None
        lines_a, keep = found
        if not keep.all():
            df = df.filter(pl.Series(keep))
            lines_a = lines_a[keep]
        if nulls and df.null_count().sum_horizontal().item():   # an empty field, a short row
            return None
    if df.height == 0:
        return None
    arr = df.select([names[c] for c in cols]).to_numpy(order="c")
    if not np.isfinite(arr).all():
        return None
    feed = None
    if fcol >= 0:                         # anything but plain positive numbers: the precise parser names it
        ftext = df[names[fcol]].str.strip_chars(_ASCII_SPACE)
        if not ftext.str.contains(r"^[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?$").all():
            return None
        feed = ftext.cast(pl.Float64, strict=False).to_numpy()
        if not (np.isfinite(feed).all() and (feed > 0).all()):
            return None
    if ccol >= 0:
        lab = df[names[ccol]].str.strip_chars(_ASCII_SPACE)
        run = (lab != lab.shift(1)).fill_null(True).to_numpy()
        first = np.flatnonzero(run)
        labels = lab.gather(first).to_list()
        idx, labels = contours_from_labels(labels, lines_a[first], path)
        contour = np.repeat(idx, np.diff(np.append(first, df.height)))
    else:
        contour, labels = np.zeros(df.height, dtype=np.int64), ["0"]
    return _finish(arr, lines_a, contour, labels, path, feed)
