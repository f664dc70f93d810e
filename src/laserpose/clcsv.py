"""Reader of CL CSV files (SPEC section 6).

One point a line; commas or white space; blank lines and ``#`` lines
skipped; an optional header (a first line holding no number) names the
columns ``x, y, z, i, j, k`` and optionally ``contour``.
"""

from __future__ import annotations

import math
import re

import numpy as np

from laserpose.errors import InputError
from laserpose.model import CLData

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)\Z", re.IGNORECASE)
AXIS_TOL = 1e-3      # refuse tool axes whose length differs from 1 by more
NORMALIZED_TOL = 1e-9
REQUIRED = ("x", "y", "z", "i", "j", "k")


def _fields(line: str) -> list[str]:
    if "," in line:
        return [f.strip() for f in line.split(",")]
    return line.split()


def _is_number(text: str) -> bool:
    return bool(_NUMBER.match(text)) or bool(_NONFINITE.match(text))


def parse_number(text: str, path: str, line: int, col: int, name: str) -> float:
    """A finite float, or an InputError naming file, line and column."""
    if _NUMBER.match(text):
        return float(text)
    if _NONFINITE.match(text):
        raise InputError(f"{name} is {text!r}: not a finite number", path=path, line=line, column=col)
    if text == "":
        raise InputError(f"{name} is empty", path=path, line=line, column=col)
    raise InputError(f"{name} is {text!r}: not a number", path=path, line=line, column=col)


def check_axes(axis: np.ndarray, lines, path: str) -> tuple[np.ndarray, int]:
    """Normalise tool axes; refuse zero ones and those off unit length by more than 1e-3.

    Returns the unit axes and how many were normalised (off by more than 1e-9).
    """
    norm = np.sqrt(np.sum(axis * axis, axis=1))
    bad = np.flatnonzero(~(np.abs(norm - 1.0) <= AXIS_TOL))
    if bad.size:
        p = int(bad[0])
        if norm[p] == 0.0:
            raise InputError("zero tool axis (i, j, k) = (0, 0, 0)", path=path, line=int(lines[p]))
        raise InputError(f"tool axis length {norm[p]:.6g} differs from 1 by more than {AXIS_TOL:g}",
                         path=path, line=int(lines[p]))
    return axis / norm[:, None], int(np.sum(np.abs(norm - 1.0) > NORMALIZED_TOL))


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


def parse_cl_csv(text: str, path: str) -> CLData:
    """Parse CL CSV text.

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
    header: list[str] | None = None
    cols = None
    rows: list[list[float]] = []
    labels: list[str] = []
    lines: list[int] = []
    has_contour = False
    for no, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        f = _fields(s)
        if cols is None:
            if not any(_is_number(x) for x in f):
                header = [x.strip().lower() for x in f]
                seen = set()
                for c, name in enumerate(header, start=1):
                    if name and name in seen:
                        raise InputError(f"duplicate column {name!r} in the header", path=path, line=no,
                                         column=c)
                    seen.add(name)
                missing = [r for r in REQUIRED if r not in header]
                if missing:
                    raise InputError(f"header lacks column(s) {', '.join(missing)} "
                                     f"(needs x, y, z, i, j, k; optional contour)", path=path, line=no)
                cols = [header.index(r) for r in REQUIRED]
                has_contour = "contour" in header
                ccol = header.index("contour") if has_contour else -1
                continue
            cols = list(range(6))
            ccol = -1
        width = len(header) if header is not None else 6
        if len(f) != width:
            what = "header has" if header is not None else "a line without header needs"
            raise InputError(f"{len(f)} values, but the {what} {width} "
                             f"({'too many' if len(f) > width else 'too few'} columns)",
                             path=path, line=no)
        rows.append([parse_number(f[c], path, no, c + 1, REQUIRED[q]) for q, c in enumerate(cols)])
        labels.append(f[ccol].strip() if ccol >= 0 else "0")
        lines.append(no)
    if not rows:
        raise InputError("no CL points (the file is empty or holds only comments and a header)", path=path)
    arr = np.array(rows, dtype=float)
    lines_a = np.array(lines, dtype=np.int64)
    axis, normalized = check_axes(arr[:, 3:6], lines_a, path)
    contour, names = contours_from_labels(labels, lines_a, path)
    return CLData(arr[:, :3].copy(), axis, contour, names, lines_a, path, normalized)


def read_cl_csv(path: str) -> CLData:
    """Read a CL CSV file (see :func:`parse_cl_csv`)."""
    from laserpose.io_util import read_text_file
    return parse_cl_csv(read_text_file(path, what="CL file"), path)
