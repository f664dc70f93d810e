"""One registry of CL readers, chosen by ``--format``, the file's extension or its content (SPEC 10)."""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable

import numpy as np

from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.io.apt import _LISTING_HEAD, _SEPARATOR, AptOptions, parse_apt
from laserpose.io.clcsv import parse_cl_csv
from laserpose.io.files import decode_utf8, read_bytes_file

# format name -> (parser of text, extensions)
READERS: dict[str, tuple[Callable[..., CLData], tuple[str, ...]]] = {
    "csv": (parse_cl_csv, (".csv", ".txt")),
    "apt": (parse_apt, (".apt", ".aptsource", ".cl", ".cls", ".clsf", ".ncl")),
}
# SPEC 10: a file whose first statement (after comments) is one of these is APT, whatever its name.
_APT_FIRST = re.compile(r"\s*(?:[A-Za-z][A-Za-z0-9_]*\s*/|PARTNO\b|PPRINT\b|TOOL PATH\s*/)", re.IGNORECASE)


_SNIFF_LINES = 200   # the lines looks_like_apt reads at most


def _head(data: bytes) -> bytes:
    """The first :data:`_SNIFF_LINES` lines of ``data`` (all that :func:`looks_like_apt` reads)."""
    pos = 0
    for _ in range(_SNIFF_LINES):
        nl = data.find(b"\n", pos)
        if nl < 0:
            return data
        pos = nl + 1
    return data[:pos]


def looks_like_apt(text: str) -> bool:
    """Whether the first statement after blank lines and ``$$`` / ``#`` comments is APT's."""
    in_comment = False
    pos = 0
    for _ in range(_SNIFF_LINES):   # line by line: a split would copy the rest of a large file
        if pos > len(text):
            break
        nl = text.find("\n", pos)
        end = len(text) if nl < 0 else nl
        s = text[pos:end].strip()
        pos = end + 1
        if in_comment:
            in_comment = s.endswith("$")
            continue
        if not s or s.startswith("#"):
            continue
        if s.startswith("$$"):
            in_comment = s[2:].rstrip().endswith("$")
            continue
        if _SEPARATOR.match(s):            # an NX information listing's header starts so
            continue
        if _LISTING_HEAD.match(s):         # NX information listing: APT (its header is skipped, SPEC 10a)
            return True
        return bool(_APT_FIRST.match(s))
    return False


def format_of(path: str, fmt: str | None, text: str | None = None) -> str:
    """The reader: ``fmt`` if given, else by extension, else APT by content (SPEC 10), else CSV."""
    if fmt:
        if fmt not in READERS:
            raise InputError(f"unknown format {fmt!r} (one of: {', '.join(READERS)})", path=path)
        return fmt
    ext = os.path.splitext(path)[1].lower()
    for name, (_, exts) in READERS.items():
        if ext in exts and name != "csv":
            return name
    if text is not None and looks_like_apt(text):
        return "apt"
    return "csv"


def read_cl(path: str, fmt: str | None = None, machine=None, apt: AptOptions | None = None) -> CLData:
    """Read CL data of any registered format.

    With ``machine`` given, a CL feed (APT ``FEDRAT``) that differs from the
    machine's feed adds a warning: the machine's feed defines the model; and a
    tool axis given in a frame (MSYS, CSYS) that no B/C pose can reach is an
    error naming the frame statement and ``--cl-frame`` (SPEC 10).
    """
    data = read_bytes_file(path, what="CL file")
    ascii_ = data.isascii()    # (a BOM is not ASCII)
    text = None if ascii_ else decode_utf8(data, path)
    name = format_of(path, fmt, _head(data).decode("ascii") if ascii_ else text)
    if name == "csv" and ascii_:
        cl = parse_cl_csv(data, path, ascii_text=True)   # from the bytes: no decoded copy of a large file
    else:
        text = data.decode("ascii") if text is None else text
        cl = (parse_apt(text, path, apt, part_travel(machine)) if name == "apt"
              else READERS[name][0](text, path))
    opts = apt or AptOptions()
    feeds = cl.info.get("cl_feed_mm_min", [])
    if cl.feed is not None and not feeds:         # a CSV's feed_mm_min column
        given = cl.feed[np.isfinite(cl.feed)]
        feeds = sorted({float(given.min()), float(given.max())}) if given.size else []
    if opts.feed == "machine":
        cl.feed = None
    if machine is not None and any(f != machine.feed_mm_min for f in feeds):
        shown = ("-".join(f"{f:g}" for f in feeds) if cl.info.get("cl_feed_mm_min") is None
                 else ", ".join(f"{f:g}" for f in feeds))
        if opts.feed == "machine":
            cl.warnings.append(f"{path}: CL feed(s) {shown} mm/min differ from the machine's "
                               f"{machine.feed_mm_min:g} mm/min; the machine's feed is used (--feed machine)")
        else:
            cl.warnings.append(f"{path}: CL feed(s) {shown} mm/min used, each for its moves (moves without one at the "
                               f"machine's {machine.feed_mm_min:g} mm/min; --feed machine runs every cut at it)")
    if machine is not None and "frame_line" in cl.reader:
        check_frame_axes(cl, machine, apt or AptOptions())
    return cl


def part_travel(machine):
    """(lo, hi, reach, work offset) for the APT reader's bounds (SPEC 10a), or None without a machine."""
    if machine is None:
        return None
    lim = np.array(machine.part_limits, dtype=float)
    return lim[:, 0], lim[:, 1], float(machine.l1_mm + machine.l2_mm), tuple(machine.work_offset_mm)


def check_frame_axes(cl: CLData, machine, opts: AptOptions) -> None:
    """Refuse the first tool axis under a frame statement that the B/C limits cannot reach."""
    frame = cl.reader["frame_line"]
    under = np.flatnonzero(frame > 0)
    if under.size == 0:
        return
    a = cl.axis[under]
    beta = np.degrees(np.arctan2(np.hypot(a[:, 0], a[:, 1]), a[:, 2]))
    lo, hi = machine.model_b_deg
    tol = math.degrees(1e-9)
    ok = ((beta <= hi + tol) & (beta >= lo - tol)) | ((-beta <= hi + tol) & (-beta >= lo - tol))
    ok |= (beta <= machine.singular_tol_deg) & (lo - tol <= 0.0) & (0.0 <= hi + tol)
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return
    p = int(under[bad[0]])
    fl = int(frame[p])
    word = cl.reader["frame_words"].get(fl, "frame")
    other = "absolute" if opts.cl_frame == "mcs" else "mcs"
    raise InputError(f"tool axis ({', '.join(f'{v:.6g}' for v in cl.axis[p])}) is {beta[bad[0]]:.6g} deg from +Z "
                     f"in the frame of {word} at line {fl}: no pose reaches it within the B limits "
                     f"[{machine.b_deg[0]:g}, {machine.b_deg[1]:g}] deg (--cl-frame {opts.cl_frame}; "
                     f"try --cl-frame {other})", path=cl.path, line=int(cl.lines[p]))
