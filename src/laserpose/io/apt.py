"""Reader of APT CLDATA, the text CAM systems write (``.apt``, ``.cl``, ``.cls``).

Statements used: ``GOTO/x,y,z[,i,j,k]`` (three values keep the last tool
axis), ``TLAXIS/i,j,k``, ``RAPID`` (the next GOTO is a rapid target: the first
point of a new contour, or a via point where another RAPID follows, SPEC 8),
``UNITS/MM|INCHES``, ``FEDRAT/`` (reported, not used). ``$`` at the end of a
line continues the statement; ``$$`` starts a comment. Statements that carry
nothing for the poses are skipped silently; any other is skipped with one
warning per kind.
"""

from __future__ import annotations

import re

import numpy as np

from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.io.clcsv import check_axes, check_points, parse_number, split_lines

SILENT = {"PARTNO", "MACHIN", "PPRINT", "SPINDL", "COOLNT", "LOADTL", "CUTTER", "INSERT", "END", "FINI"}
INCH = 25.4
_WORD = re.compile(r"[A-Z][A-Z0-9_]*\Z")


def _statements(text: str, path: str):
    """(first line, statement text) pairs, continuations joined, comments dropped."""
    buf: list[str] = []
    start = 0
    for no, raw in enumerate(split_lines(text), start=1):
        s = raw
        cut = s.find("$$")
        if cut >= 0:
            s = s[:cut]
        s = s.strip()
        if not buf:
            start = no
        if s.endswith("$"):
            buf.append(s[:-1])
            continue
        buf.append(s)
        stmt = " ".join(buf).strip()
        buf = []
        if stmt:
            yield start, stmt
    if buf and " ".join(buf).strip():
        raise InputError("the last statement is continued with '$' but the file ends", path=path, line=start)


def _args(rest: str) -> list[str]:
    return [a.strip() for a in rest.split(",")]


def parse_apt(text: str, path: str) -> CLData:
    """Parse APT CLDATA text into :class:`CLData` (mm, unit tool axes).

    Raises
    ------
    InputError
        Naming file and line: malformed numbers, a GOTO with the wrong number
        of values, a three-value GOTO before any tool axis is known, no points.
    """
    scale = 1.0
    axis = None
    xyz: list[tuple[float, float, float]] = []
    axes: list[tuple[float, float, float]] = []
    lines: list[int] = []
    rapid_target: list[bool] = []   # GOTO right after RAPID
    rapid_follows: list[bool] = []  # another RAPID comes before the next GOTO
    pending_rapid = False
    feeds: list[float] = []
    warned: dict[str, int] = {}
    warnings: list[str] = []
    for line, stmt in _statements(text, path):
        head, slash, rest = stmt.partition("/")
        word = head.strip().upper()
        if "," in word and not slash:
            word = word.split(",")[0].strip()
        if word == "GOTO" and slash:
            vals = _args(rest)
            if len(vals) not in (3, 6):
                raise InputError(f"GOTO needs 3 or 6 values, got {len(vals)}", path=path, line=line)
            names = "xyzijk"
            nums = [parse_number(v, path, line, q + 1, names[q]) for q, v in enumerate(vals)]
            if len(nums) == 6:
                axis = tuple(nums[3:])
            elif axis is None:
                raise InputError("GOTO with three values before any tool axis is known "
                                 "(give TLAXIS/i,j,k or a six-value GOTO first)", path=path, line=line)
            xyz.append((nums[0] * scale, nums[1] * scale, nums[2] * scale))
            axes.append(axis)
            lines.append(line)
            rapid_target.append(pending_rapid)
            rapid_follows.append(False)
            pending_rapid = False
        elif word == "TLAXIS" and slash:
            vals = _args(rest)
            if len(vals) != 3:
                raise InputError(f"TLAXIS needs 3 values, got {len(vals)}", path=path, line=line)
            axis = tuple(parse_number(v, path, line, q + 1, "ijk"[q]) for q, v in enumerate(vals))
            check_axes(np.array([axis]), [line], path)   # a bad axis is named at its own line
        elif word == "RAPID":
            if rapid_target and not pending_rapid and rapid_target[-1]:
                rapid_follows[-1] = True
            pending_rapid = True
        elif word == "UNITS" and slash:
            unit = rest.strip().upper()
            if unit in ("MM", "MILLIMETERS", "MILLIMETRES"):
                scale = 1.0
            elif unit in ("INCHES", "INCH", "IN"):
                scale = INCH
            else:
                raise InputError(f"unknown UNITS/{rest.strip()} (MM or INCHES)", path=path, line=line)
        elif word == "FEDRAT" and slash:
            vals = _args(rest)
            num = [v for v in vals if not _WORD.match(v.upper())]
            if not num:
                raise InputError("FEDRAT without a value", path=path, line=line)
            f = parse_number(num[0], path, line, vals.index(num[0]) + 1, "feed")
            mods = {v.upper() for v in vals if _WORD.match(v.upper())}
            if "IPM" in mods or (scale == INCH and "MMPM" not in mods):
                f *= INCH
            if f not in feeds:
                feeds.append(f)
        elif word in SILENT or word == "":
            continue
        else:
            if not _WORD.match(word):
                raise InputError(f"cannot read statement {stmt[:40]!r}", path=path, line=line)
            if word not in warned:
                warned[word] = line
                warnings.append(f"{path}:{line}: {word} statements are skipped (not used for the poses)")
    if not xyz:
        raise InputError("no GOTO points in the file", path=path)
    n = len(xyz)
    lines_a = np.array(lines, dtype=np.int64)
    xyz_a = np.array(xyz, dtype=float)
    check_points(xyz_a, lines_a, path)
    axis_a, normalized = check_axes(np.array(axes, dtype=float), lines_a, path)
    # Contours: a rapid target starts a new contour unless another RAPID follows (a via point).
    contour = np.empty(n, dtype=np.int64)
    k = -1
    in_contour = False
    for p in range(n):
        if rapid_target[p]:
            if rapid_follows[p]:
                contour[p] = -1
                in_contour = False
                continue
            k += 1
            in_contour = True
        elif not in_contour:
            k += 1
            in_contour = True
        contour[p] = k
    labels = [str(q) for q in range(k + 1)]
    info = {"cl_feed_mm_min": feeds} if feeds else {}
    return CLData(xyz_a, axis_a, contour, labels, lines_a, path, normalized,
                  info=info, warnings=warnings)
