"""Reader of APT CL data as real CAM systems write it (SPEC 10).

Siemens NX CLSF (``TOOL PATH/``, ``MSYS``, ``PAINT``, ``END-OF-PATH``),
SolidWorks CAM (``UNIT/MM``, ``TRNTYP/WORLD``, ``CSYS/``), Creo and Pro/E
Pro/CLfiles (``PARTNO`` without a slash, ``$`` continuations, ``FROM/``) and
classic APT. Points come out in mm, in the part frame, with unit tool axes;
arcs (``CIRCLE/`` + ``GOTO``) become CL points within ``arc_tol_mm`` of the
arc, drilling cycles via points, and every statement that changes what is
read gives one warning per kind that says what was done.

Speed: GOTO lines with nothing else on them (all but a few lines of a long
file) are split and converted in bulk by polars; every other statement goes
through the per-statement path, which also names the line of any error.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from itertools import chain

import numpy as np

from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.io.clcsv import check_axes, check_points, parse_number

INCH = 25.4
UNITS = ("mm", "inch")
CL_FRAMES = ("mcs", "absolute")
FEEDS = ("cl", "machine")
ARC_TOL_MIN_MM = 1e-4          # finer chords than 0.1 um only multiply points
ARC_END_TOL_MM = 0.01          # SPEC 10: arc ends off the circle by more are an error
FULL_CIRCLE_MM = 1e-4          # start = end within this: a full circle
# SPEC 10a: a move is executed or refused, never skipped. The statements that move nothing are
# listed here; every other statement that the reader does not read as a move is an error at its line.
# Read without a word (they carry nothing for the poses):
SILENT = {"PARTNO", "MACHIN", "PPRINT", "INSERT", "SPINDL", "COOLNT", "CUTTER", "END", "FINI", "SELECT",
          "TLDATA", "PAINT", "TOOL PATH", "END-OF-PATH", "MULTAX", "TRNTYP", "DISPLY",
          "CSI_SET_FLUTE_LENGTH", "CSI_SET_EXTENSION_LENGTH", "OPSKIP", "STOP", "OPSTOP", "DELAY",
          "LOAD", "PLABEL", "SEQNO", "OPNAME", "LINTOL", "INTOL", "OUTTOL", "TOLER", "CLRSRF"}
# Skipped with one warning a kind (they move nothing, but change what a controller would do):
SKIPPED = {"CUTCOM", "AIR", "AUXFUN", "PREFUN", "THICK", "PITCH", "LEADER", "PIVOTZ", "TURRET", "HEAD"}
# The statements read as moves or as state (units, frames, feeds, tool axis, cycles):
READ = ("GOTO", "FROM", "GOHOME", "RAPID", "CIRCLE", "NURBS", "KNOT", "CNTRL", "UNITS", "UNIT", "FEDRAT",
        "TLAXIS", "MSYS", "CSYS", "TRNTYP", "CYCLE", "LOADTL", "LOAD", "MULTAX")
# Statements that take the rest of the line, slash or not (PARTNO CORE_WORK).
_TEXT = ("PARTNO", "PPRINT", "INSERT")
_NX_MARKERS = ("TOOL PATH", "TLDATA", "MSYS", "END-OF-PATH", "PAINT")
_WORD = re.compile(r"[A-Z][A-Z0-9_]*\Z")
_LISTING = re.compile(r"Tool Path Listing has \d+ lines\.\s*\Z")
_LISTING_HEAD = re.compile(r"\s*Information listing created by\b", re.IGNORECASE)
_SEPARATOR = re.compile(r"\s*[=\-*_#]{3,}\s*\Z")
_STATEMENT_START = re.compile(r"\s*(?:[A-Za-z][A-Za-z0-9_]*\s*/|PARTNO\b|PPRINT\b|TOOL PATH\s*/|RAPID\b|GOHOME\b)",
                              re.IGNORECASE)
_KIND_FEED, _KIND_RAPID, _KIND_VIA = 0, 1, 2
MAX_EXPANDED_POINTS = 5_000_000   # SPEC 10a: arcs, helices and curves together
TANGENT_DEG = 5.0                 # SPEC 10a: a join within 5 deg of one sense's tangent decides it
_COS_TANGENT = math.cos(math.radians(TANGENT_DEG))
ANTIPODAL_DOT = -1.0 + 1e-12      # ends' axes this close to opposite: no rotation between them is defined


@dataclass(frozen=True)
class AptOptions:
    """How to read an APT file (CLI ``--units``, ``--cl-frame``, ``--arc-tol``).

    Attributes
    ----------
    units : {"mm", "inch"} or None
        Overrides the file's units (None: the file's, SPEC 10).
    cl_frame : {"mcs", "absolute"}
        ``mcs`` keeps GOTO/CIRCLE/FROM values in NX's MCS; ``absolute`` maps
        them by origin + R p (axes by R a).
    arc_tol_mm : float
        Largest distance of an arc's chords from the arc, mm.
    feed : {"cl", "machine"}
        ``cl``: each move at the CL data's feed (``FEDRAT``, a CSV's ``feed_mm_min``; SPEC 10a);
        ``machine``: every cut at the machine's ``feed_mm_min`` (the paper's constant F).
    """

    units: str | None = None
    cl_frame: str = "mcs"
    arc_tol_mm: float = 0.005
    feed: str = "cl"

    def check(self) -> None:
        if self.units not in (None,) + UNITS:
            raise InputError(f"--units must be mm or inch, got {self.units!r}")
        if self.cl_frame not in CL_FRAMES:
            raise InputError(f"--cl-frame must be mcs or absolute, got {self.cl_frame!r}")
        if self.feed not in FEEDS:
            raise InputError(f"--feed must be cl or machine, got {self.feed!r}")
        if not (math.isfinite(self.arc_tol_mm) and self.arc_tol_mm >= ARC_TOL_MIN_MM):
            raise InputError(f"--arc-tol must be a finite number of at least {ARC_TOL_MIN_MM:g} mm, "
                             f"got {self.arc_tol_mm!r}")


# ----------------------------------------------------------------------------------------------
# Statements

def _statements(numbered, path: str):
    """(first line, statement) pairs of ``(line number, text)`` pairs: continuations joined, comments dropped.

    ``$$`` starts a comment; a line ending in ``$`` continues the statement,
    or the comment it is in (Creo's ``$$-> CSYS / ... $``).
    """
    buf: list[str] = []
    start = 0
    in_comment = False
    for no, raw in numbered:
        if in_comment:
            in_comment = raw.rstrip().endswith("$")
            continue
        s = raw
        cut = s.find("$$")
        if cut >= 0:
            in_comment = s[cut + 2:].rstrip().endswith("$")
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


def _split(stmt: str) -> tuple[str, str, bool]:
    """(major word, rest, has slash): ``GOTO / 1, 2`` -> ("GOTO", "1, 2", True).

    ``PARTNO``, ``PPRINT`` and ``INSERT`` take the rest of the line, with or
    without a slash (Pro/E's ``PARTNO CORE_WORK``).
    """
    head, slash, rest = stmt.partition("/")
    word = " ".join(head.split()).upper()
    first = word.split(" ")[0] if word else ""
    if first in _TEXT:
        return first, stmt.strip()[len(first):], True
    if not slash and "," in word:            # RAPID, ... (classic minor words)
        word = word.split(",")[0].strip()
    return word, rest, bool(slash)


def _args(rest: str) -> list[str]:
    return [a.strip() for a in rest.split(",")]


_NUM = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_NUM_LIST = re.compile(rf"\s*{_NUM}\s*(?:,\s*{_NUM}\s*)*\Z")   # plain numbers only (as parse_number's)
# A character no plain number list holds. A text without one whose comma-separated fields float()
# reads is a list _NUM_LIST matches (float() refuses every other text of these characters), found
# without the regex's backtracking (11 us for a CIRCLE with TIMES, 0.8 us this way).
_NOT_PLAIN = re.compile(r"[^0-9.,eE+\-\s]")


def _plain_numbers(rest: str) -> list[float] | None:
    """The values of a list of plain, finite numbers (as _NUM_LIST and parse_number read them), or None."""
    if _NOT_PLAIN.search(rest):
        return None
    try:
        v = [float(x) for x in rest.split(",")]
    except ValueError:
        return None
    for x in v:
        if x - x != 0.0:                      # inf or nan (1e999)
            return None
    return v


def _numbers(rest: str, path: str, line: int, names: str | None = None) -> list[float]:
    v = _plain_numbers(rest)                  # the common case; errors take the path below
    if v is not None:
        return v
    vals = _args(rest)
    return [parse_number(v, path, line, q + 1, names[q] if names and q < len(names) else f"value {q + 1}")
            for q, v in enumerate(vals)]


def _lines(text: str) -> list[str]:
    """Lines as every editor counts them (LF only, a trailing CR dropped), like clcsv.split_lines, in C."""
    if "\r" in text:                          # a CR alone inside a line stays, as there
        text = text.replace("\r\n", "\n")
        text = text.removesuffix("\r")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _bulk_gotos(lines: list[str]):
    """Plain ``GOTO/`` and ``CNTRL/`` lines, parsed in bulk: (indices of those lines, their values
    (m, 6), NaN-padded, and whether each is a CNTRL/).

    A line is plain when it is ``GOTO/`` or ``CNTRL/`` with 3 or 6 finite numbers and no ``$`` on
    it or at the end of the line before it. All other lines go through the statement path (which
    names errors by line).
    """
    import polars as pl
    if not lines:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6)), np.zeros(0, dtype=bool)
    s = pl.Series("l", lines, dtype=pl.String)
    cont = s.str.strip_chars_end().str.ends_with("$").shift(1, fill_value=False)
    goto = s.str.starts_with("GOTO/")
    cntrl = s.str.starts_with("CNTRL/")
    plain = (goto | cntrl) & ~s.str.contains("$", literal=True) & ~cont
    idx = np.flatnonzero(plain.to_numpy())
    if idx.size == 0:
        return idx, np.zeros((0, 6)), np.zeros(0, dtype=bool)
    is_cntrl = cntrl.gather(idx).to_numpy()
    fields = [f"field_{q}" for q in range(6)]
    body = s.gather(idx)
    body = (body.str.slice(5) if not is_cntrl.any() else
            pl.select(pl.when(pl.lit(pl.Series(is_cntrl))).then(body.str.slice(6)).otherwise(body.str.slice(5)))
            .to_series())
    df = (pl.DataFrame({"b": body}).lazy()
          .select(pl.col("b").str.count_matches(",").alias("commas"),
                  pl.col("b").str.split_exact(",", 5).alias("f"))
          .unnest("f")
          .with_columns([pl.col(f).str.strip_chars().cast(pl.Float64, strict=False) for f in fields])
          .collect())
    vals = df.select(fields).to_numpy().astype(float)
    commas = df["commas"].to_numpy()
    ok = ((commas == 2) & np.all(np.isfinite(vals[:, :3]), axis=1)) | \
         ((commas == 5) & np.all(np.isfinite(vals), axis=1))
    vals[commas == 2, 3:] = np.nan
    return idx[ok], vals[ok], is_cntrl[ok]


# ----------------------------------------------------------------------------------------------
# Frames

def _frame_axes(x, y, what: str, path: str, line: int) -> np.ndarray:
    """Orthonormal R (columns X, Y, Z = X x Y) from two axis vectors; zero or parallel ones refused."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    nx_, ny_ = np.linalg.norm(x), np.linalg.norm(y)
    if not (nx_ > 1e-9 and ny_ > 1e-9):
        raise InputError(f"{what}: {'X' if not nx_ > 1e-9 else 'Y'} axis is zero", path=path, line=line)
    ex = x / nx_
    yo = y / ny_ - (y / ny_ @ ex) * ex
    if not np.linalg.norm(yo) > 1e-6:
        raise InputError(f"{what}: X and Y axes are parallel", path=path, line=line)
    ey = yo / np.linalg.norm(yo)
    return np.column_stack([ex, ey, np.cross(ex, ey)])


def _vec(v) -> str:
    return "(" + ", ".join(f"{c:.6g}" if abs(c) > 5e-13 else "0" for c in v) + ")"


# ----------------------------------------------------------------------------------------------
# Arcs

def _f3(v) -> tuple[float, float, float]:
    """A 3-vector (tuple, list or array) as a tuple of Python floats."""
    return (float(v[0]), float(v[1]), float(v[2]))


def _direction(a, b):
    """Unit direction from point a to b (floats), or None for a move shorter than 1e-9 mm."""
    dx, dy, dz = float(b[0]) - float(a[0]), float(b[1]) - float(a[1]), float(b[2]) - float(a[2])
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    return (dx / d, dy / d, dz / d) if d > 1e-9 else None


def _arc_frame(start, c, n):
    """Pure-Python geometry of an arc (floats: a reader handles tens of thousands of them).

    Returns (u0, v0, h0): the unit radial direction of ``start`` in the circle's plane, n x u0,
    and the start's height along n.
    """
    sx, sy, sz = start[0] - c[0], start[1] - c[1], start[2] - c[2]
    h0 = sx * n[0] + sy * n[1] + sz * n[2]
    ux, uy, uz = sx - h0 * n[0], sy - h0 * n[1], sz - h0 * n[2]
    nu = math.sqrt(ux * ux + uy * uy + uz * uz)
    u0 = (ux / nu, uy / nu, uz / nu)
    v0 = (n[1] * u0[2] - n[2] * u0[1], n[2] * u0[0] - n[0] * u0[2], n[0] * u0[1] - n[1] * u0[0])
    return u0, v0, h0


def _arc_end_angle(start, end, c, n, u0, v0):
    """(CCW angle of the end in (-pi, pi], whole turn: the end's projection on the start's)."""
    ex, ey, ez = end[0] - c[0], end[1] - c[1], end[2] - c[2]
    phi = math.atan2(ex * v0[0] + ey * v0[1] + ez * v0[2], ex * u0[0] + ey * u0[1] + ez * u0[2])
    dx, dy, dz = end[0] - start[0], end[1] - start[1], end[2] - start[2]
    dn = dx * n[0] + dy * n[1] + dz * n[2]
    px, py, pz = dx - dn * n[0], dy - dn * n[1], dz - dn * n[2]
    return phi, math.sqrt(px * px + py * py + pz * pz) <= FULL_CIRCLE_MM


def _sweep_of(phi: float, full: bool, sense: int, turns: int) -> float:
    if full:
        base = 2 * math.pi
    elif sense > 0:
        base = phi if phi > 0 else phi + 2 * math.pi
    else:
        base = -phi if phi < 0 else 2 * math.pi - phi
    return sense * (base + 2 * math.pi * (turns - 1))


def arc_sweep(start, end, centre, normal, sense: int, turns: int = 1) -> tuple[float, bool]:
    """(signed sweep in rad, whole turns) of an arc or helix (SPEC 10, 10a).

    The sweep of ``sense`` (1 counter-clockwise about ``normal``, -1 clockwise) from the start's
    angle to the end's, plus 2 pi (turns - 1); an end straight above or below the start (its
    projection within 1e-4 mm of the start's, as a start = end full circle) gives ``turns`` whole
    turns.
    """
    start, end, c, n = (tuple(float(v) for v in x) for x in (start, end, centre, normal))
    u0, v0, _ = _arc_frame(start, c, n)
    phi, full = _arc_end_angle(start, end, c, n, u0, v0)
    return _sweep_of(phi, full, sense, turns), full


def arc_count(radius: float, sweep: float, tol: float, full: bool) -> int:
    """Chords of an arc of ``sweep`` rad within ``tol`` mm (sagitta r (1 - cos(d/2)) <= tol)."""
    step = 2.0 * math.acos(max(-1.0, 1.0 - tol / radius)) if radius > tol else math.pi
    m = max(1, math.ceil(abs(sweep) / step - 1e-12))
    return max(m, 3) if full else m


def _arc_tangent(u0, v0, n, r, dh, sweep, th):
    """Unit direction of travel of the arc/helix at angle ``th`` (0: start, sweep: end)."""
    sg = r if sweep > 0 else -r
    ct, st = math.cos(th), math.sin(th)
    ax = dh / abs(sweep)
    x = sg * (ct * v0[0] - st * u0[0]) + ax * n[0]
    y = sg * (ct * v0[1] - st * u0[1]) + ax * n[1]
    z = sg * (ct * v0[2] - st * u0[2]) + ax * n[2]
    q = math.sqrt(x * x + y * y + z * z)
    return (x / q, y / q, z / q)


def _arc_box(c, u0, v0, n, r, h0, dh, sweep, start, end):
    """(lowest, highest) coordinates of points of the arc: its ends and, per coordinate, a point where
    the circle's coordinate is extreme within the sweep (the bounding box of a planar arc; points of
    the helix, inside its bounding box, for a helix)."""
    lo_s, hi_s = min(0.0, sweep), max(0.0, sweep)
    los, his = [], []
    for d in range(3):
        vals = [start[d], end[d]]
        if abs(u0[d]) + abs(v0[d]) > 1e-15:
            t0 = math.atan2(v0[d], u0[d])
            for base in (t0, t0 + math.pi):          # max, min of the circle's coordinate
                k = math.ceil((lo_s - base) / (2 * math.pi))
                th = base + 2 * math.pi * k
                if th <= hi_s:
                    vals.append(c[d] + r * (math.cos(th) * u0[d] + math.sin(th) * v0[d])
                                + (h0 + dh * th / sweep) * n[d])
        los.append(min(vals))
        his.append(max(vals))
    return los, his


def _arcs_points(recs):
    """CL points and tool axes of many arcs at once: ``recs`` rows (c, u0, v0, n, r, h0, dh, sweep, m,
    end, a0, a1); per arc its m points, the last its end exactly.

    Per point c + r (cos(a) u0 + sin(a) v0) + (h0 + dh u) n, a = sweep u, u = k / m: the arcs' values
    are repeated to the points (np.repeat, not gathers) and combined in place, the same operations in
    the same order as written (the points are the same to the bit)."""
    A = len(recs)
    cols = list(zip(*recs))
    c, u0, v0, n, end, a0, a1 = (np.fromiter(chain.from_iterable(cols[q]), float, 3 * A).reshape(A, 3)
                                 for q in (0, 1, 2, 3, 9, 10, 11))
    r, h0, dh, sweep = (np.fromiter(cols[q], float, A) for q in (4, 5, 6, 7))
    m = np.fromiter(cols[8], np.int64, A)
    first = np.cumsum(m) - m
    u = (np.arange(int(m.sum())) - np.repeat(first - 1, m)) / np.repeat(m, m)
    ang = np.repeat(sweep, m) * u
    pts = np.repeat(u0, m, axis=0)
    pts *= np.cos(ang)[:, None]
    w = np.repeat(v0, m, axis=0)
    w *= np.sin(ang)[:, None]
    pts += w
    pts *= np.repeat(r, m)[:, None]
    pts += np.repeat(c, m, axis=0)
    h = np.repeat(dh, m)
    h *= u
    h += np.repeat(h0, m)
    w = np.repeat(n, m, axis=0)
    w *= h[:, None]
    pts += w
    pts[first + m - 1] = end
    return pts, _slerp_rows(a0, a1, m, u), m


def _slerp_rows(a0, a1, counts, u):
    """Slerp per row from a0 to a1, row q repeated ``counts[q]`` times, at shares u (unit axes; a1
    where they are equal)."""
    a0 = a0 / np.linalg.norm(a0, axis=1)[:, None]
    a1 = a1 / np.linalg.norm(a1, axis=1)[:, None]
    om = np.arccos(np.clip(np.sum(a0 * a1, axis=1), -1.0, 1.0))
    out = np.repeat(a1, counts, axis=0)
    turn = om >= 1e-12
    if turn.any():
        rep = np.repeat(np.arange(len(counts)), counts)
        rows = np.flatnonzero(turn[rep])
        rr = rep[rows]
        s = np.sin(om[rr])
        w0 = np.sin((1 - u[rows]) * om[rr]) / s
        w1 = np.sin(u[rows] * om[rr]) / s
        out[rows] = w0[:, None] * a0[rr] + w1[:, None] * a1[rr]
    return out


def arc_points(start, end, centre, normal, radius, sense: int, tol: float, turns: int = 1):
    """Points of an arc from ``start`` to ``end`` (excluded, included), chords within ``tol`` mm.

    Parameters
    ----------
    start, end, centre : array_like, shape (3,)
        mm. ``start`` = ``end`` within 1e-4 mm (in the circle's plane): a full circle.
    normal : array_like, shape (3,)
        Unit axis of the circle.
    radius : float
        mm.
    sense : {1, -1}
        Counter-clockwise (1) or clockwise (-1) about ``normal``.
    tol : float
        Chord tolerance, mm (sagitta r (1 - cos(d/2)) <= tol).
    turns : int
        A helix's turns (SPEC 10a): the sweep of ``sense`` plus 2 pi (turns - 1).

    Returns
    -------
    pts : ndarray, shape (m, 3)
        The inner points and then ``end`` itself; the height along the axis is linear in the
        angle (a helix where the ends differ in height).
    u : ndarray, shape (m,)
        Their share of the sweep (the last is 1).
    sweep : float
        Signed sweep, rad (positive counter-clockwise about ``normal``; +-2 pi for a full circle).
    """
    start, end, c, n = (tuple(float(v) for v in x) for x in (start, end, centre, normal))
    u0, v0, h0 = _arc_frame(start, c, n)
    phi, full = _arc_end_angle(start, end, c, n, u0, v0)
    sweep = _sweep_of(phi, full, sense, turns)
    m = arc_count(radius, sweep, tol, full)
    he = sum((end[q] - c[q]) * n[q] for q in range(3))
    z = (0.0, 0.0, 1.0)
    pts, _, _ = _arcs_points([(c, u0, v0, n, radius, h0, he - h0, sweep, m, end, z, z)])
    return pts, np.arange(1, m + 1) / m, sweep


# ----------------------------------------------------------------------------------------------
# Curves (NX NURBS/, SPEC 10a)

def bspline_eval(ctrl, knots, degree: int, u, weights=None) -> np.ndarray:
    """Points of a (rational) B-spline at parameters ``u`` by de Boor's algorithm.

    Parameters
    ----------
    ctrl : array_like, shape (m, d)
        Control points.
    knots : array_like, shape (m + degree + 1,)
        Non-decreasing knot vector.
    degree : int
    u : array_like, shape (q,)
        Parameters within [knots[degree], knots[m]].
    weights : array_like, shape (m,), optional
        Positive weights (a rational B-spline); None: all 1.
    """
    P = np.asarray(ctrl, float)
    t = np.asarray(knots, float)
    u = np.asarray(u, float)
    m, p = len(P), int(degree)
    if weights is not None:
        w = np.asarray(weights, float)
        P = np.column_stack([P * w[:, None], w])
    span = np.clip(np.searchsorted(t, u, side="right") - 1, p, m - 1)
    idx = span[:, None] - p + np.arange(p + 1)[None, :]
    d = P[idx]                                            # (q, p + 1, dim)
    for r in range(1, p + 1):
        for j in range(p, r - 1, -1):
            i = span - p + j
            den = t[i + p - r + 1] - t[i]
            alpha = np.where(den > 0, (u - t[i]) / np.where(den > 0, den, 1.0), 0.0)
            d[:, j] = (1.0 - alpha)[:, None] * d[:, j - 1] + alpha[:, None] * d[:, j]
    out = d[:, p]
    if weights is not None:
        out = out[:, :-1] / out[:, -1:]
    return out


def cubic_counts(P, t, tol: float):
    """(spans, chords per span) of a clamped cubic B-spline (control points ``P``, knots ``t``, plain
    Python lists) within ``tol`` mm of it.

    A chord of parameter length h deviates from the curve by at most h^2/8 max|C''| over its span,
    and |C''| there is at most the largest norm of the second derivative's control points that act
    on the span (convex hull: j - 3 and j - 2 for span j), so ceil(h sqrt(max / (8 tol))) chords a
    span suffice.
    """
    m = len(P)
    d1 = []
    for i in range(m - 1):
        den = t[i + 4] - t[i + 1]
        f = 3.0 / den if den > 0 else 0.0
        a, b = P[i], P[i + 1]
        d1.append((f * (b[0] - a[0]), f * (b[1] - a[1]), f * (b[2] - a[2])))
    d2 = []
    for i in range(m - 2):
        den = t[i + 4] - t[i + 2]
        f = 2.0 / den if den > 0 else 0.0
        a, b = d1[i], d1[i + 1]
        w0, w1, w2 = f * (b[0] - a[0]), f * (b[1] - a[1]), f * (b[2] - a[2])
        d2.append(math.sqrt(w0 * w0 + w1 * w1 + w2 * w2))
    spans, ks = [], []
    for j in range(3, m):
        h = t[j + 1] - t[j]
        if h > 0:
            spans.append(j)
            ks.append(max(1, math.ceil(h * math.sqrt(max(d2[j - 3], d2[j - 2]) / (8.0 * tol)) - 1e-12)))
    return spans, ks


def _curves_points(recs):
    """CL points and tool axes of many clamped cubic B-splines at once (de Boor): ``recs`` rows
    (P, t, spans, ks, a0, a1); per curve its points after the start, the last exactly its last
    control point.

    A span's knots and control points are the same for all its samples: they are taken per span and
    repeated to the samples (four contiguous (N, 3) arrays, not an (N, 4, 3) gather), with the
    operations of de Boor's recursion in the order written (the points are the same to the bit)."""
    C = len(recs)
    mP = np.fromiter((len(r[0]) for r in recs), np.int64, C)
    Pall = np.fromiter(chain.from_iterable(chain.from_iterable(r[0] for r in recs)), float,
                       3 * int(mP.sum())).reshape(-1, 3)
    tall = np.fromiter(chain.from_iterable(r[1] for r in recs), float, int((mP + 4).sum()))
    p_off = np.cumsum(mP) - mP
    t_off = np.cumsum(mP + 4) - (mP + 4)
    ns = np.fromiter((len(r[2]) for r in recs), np.int64, C)
    S = int(ns.sum())
    cid = np.repeat(np.arange(C), ns)                          # per span: its curve
    j = np.fromiter(chain.from_iterable(r[2] for r in recs), np.int64, S)
    k = np.fromiter(chain.from_iterable(r[3] for r in recs), np.int64, S)
    first = np.cumsum(k) - k
    q = np.arange(int(k.sum())) - np.repeat(first - 1, k)
    tb = t_off[cid] + j                                        # the span's start knot
    lo = tall[tb]
    u = np.repeat(lo, k) + np.repeat(tall[tb + 1] - lo, k) * (q / np.repeat(k, k))
    base = p_off[cid] + j - 3
    d = [np.repeat(Pall[base + s], k, axis=0) for s in range(4)]
    for r in range(1, 4):
        for jj in range(3, r - 1, -1):
            ti = tall[tb - 3 + jj]
            den = tall[tb - 3 + jj + 4 - r] - ti
            good = den > 0
            alpha = u - np.repeat(ti, k)
            alpha /= np.repeat(np.where(good, den, 1.0), k)
            if not good.all():
                alpha[np.repeat(~good, k)] = 0.0
            new = d[jj - 1] * (1.0 - alpha)[:, None]
            new += d[jj] * alpha[:, None]
            d[jj] = new
    pts = d[3]
    per = np.bincount(cid, weights=k, minlength=C).astype(np.int64)
    last = np.cumsum(per) - 1
    pts[last] = Pall[p_off + mP - 1]
    t0 = np.repeat(tall[t_off + 3], per)
    t1 = np.repeat(tall[t_off + mP], per)
    share = (u - t0) / (t1 - t0)
    share[last] = 1.0
    a0 = np.array([r[4] for r in recs], dtype=float).reshape(-1, 3)
    a1 = np.array([r[5] for r in recs], dtype=float).reshape(-1, 3)
    return pts, _slerp_rows(a0, a1, per, share), per


# ----------------------------------------------------------------------------------------------
# The reader

class _Reader:
    """State of one pass over the statements (SPEC 10); points are collected in chunks."""

    def __init__(self, path: str, opts: AptOptions, stmts: list[tuple[int, str]], travel=None, splits=None):
        self.path = path
        self.opts = opts
        if splits is None:                 # _split of each statement
            splits = [_split(s) for _, s in stmts]
        self.nx = any(sp[0] in _NX_MARKERS for sp in splits)
        self.sense = -1 if self.nx else 1
        self.warned: dict[str, str] = {}
        self.order: list[str] = []
        self.scale = 1.0
        self.origin = np.zeros(3)
        self.R = np.eye(3)                 # maps values to the output frame (mcs: identity for MSYS)
        self.R_identity = True             # R is the identity and the origin 0
        self.zaxis = np.array([0.0, 0.0, 1.0])   # +Z of the current frame, in values
        self.frame_line = 0                # line of the frame statement in effect (0: none)
        self.frame_words: dict[int, str] = {}
        self.axis: np.ndarray | None = None  # last 6-value GOTO / TLAXIS axis (values)
        self.pending_rapid = False
        self.circle = None
        self.cycle_lift: float | None = None
        self.cycle_lines: list[int] = []
        self.world = False                 # SolidWorks TRNTYP/WORLD in effect
        self.feeds: list[float] = []
        self.feed_now = math.nan                  # FEDRAT in force, mm/min (NaN: none yet)
        self.chunk_feeds: list[float] = []        # the feed of each chunk's moves
        self.arcs = 0
        self.full_circles: list[dict] = []
        self.chunks: list[tuple] = []      # (xyz, axis, kind, lines, frame_line); arcs, curves: (tag, ...)
        self.last_xyz: np.ndarray | None = None
        self.last_axis: np.ndarray | None = None
        self.last_dir: np.ndarray | None = None   # unit direction of the move that arrived at last_xyz
        self.pending_arc: tuple | None = None     # an arc whose sense waits for the move after it
        self.arc_recs: list[tuple] = []           # settled arcs, expanded all at once at the end
        self.curve_recs: list[tuple] = []         # settled curves, likewise
        self.flipped: list[int] = []              # CIRCLE lines whose sense tangency decided against the rule
        self.reversals: list[int] = []            # CIRCLE lines joining a neighbour reversing by > 90 deg
        self.helices = 0
        self.curves = 0
        self.nurbs: dict | None = None            # the NURBS/ curve being read (KNOT/, CNTRL/)
        self.expanded = 0                         # points made of arcs, helices and curves so far
        self.home: tuple | None = None            # FROM point and axis (output frame), for GOHOME
        self.travel = travel                      # (lo, hi, reach): travel in the part frame, mm
        self._units_setup(stmts, splits)

    # -- messages
    def warn(self, kind: str, text: str) -> None:
        if kind not in self.warned:
            self.warned[kind] = text
            self.order.append(kind)

    def err(self, msg: str, line: int, column: int | None = None) -> InputError:
        return InputError(msg, path=self.path, line=line, column=column)

    # -- units (SPEC 10: statements hold until changed; none + IPM/IPR feeds only: inches)
    def _units_setup(self, stmts, splits) -> None:
        self.unit_stmts = []
        inch_feed = mm_feed = None
        for (line, _), (w, rest, slash) in zip(stmts, splits):
            if w in ("UNITS", "UNIT") and slash:
                self.unit_stmts.append((line, rest.strip().upper()))
            elif w == "FEDRAT" and slash:
                mods = {a.upper() for a in _args(rest)}
                if mods & {"IPM", "IPR"} and inch_feed is None:
                    inch_feed = (line, min(mods & {"IPM", "IPR"}))
                if mods & {"MMPM", "MMPR"}:
                    mm_feed = line
        self.inferred_inch = False
        if self.opts.units is not None:
            self.scale = INCH if self.opts.units == "inch" else 1.0
        elif not self.unit_stmts and inch_feed is not None and mm_feed is None:
            self.scale = INCH
            self.inferred_inch = True
            self.warn("units", f"{self.path}: no UNITS statement and FEDRAT/{inch_feed[1]} at line {inch_feed[0]}: "
                               "coordinates read as inches (x 25.4 to mm; --units mm to read them as mm)")

    def units(self, line: int, rest: str) -> None:
        unit = rest.strip().upper()
        if unit in ("MM", "MILLIMETERS", "MILLIMETRES"):
            file_scale = 1.0
        elif unit in ("INCHES", "INCH", "IN"):
            file_scale = INCH
        else:
            raise self.err(f"unknown units {rest.strip()!r} (MM or INCHES)", line)
        if self.opts.units is None:
            self.scale = file_scale
        elif file_scale != self.scale:
            self.warn("units-override", f"{self.path}:{line}: UNITS/{unit} overridden by --units {self.opts.units}: "
                                        f"values read as {'inches' if self.scale == INCH else 'mm'}")

    # -- frames
    def msys(self, line: int, rest: str) -> None:
        v = _numbers(rest, self.path, line)
        if len(v) != 9:
            raise self.err(f"MSYS needs 9 values (origin, X axis, Y axis), got {len(v)}", line)
        self._frame("MSYS", line, np.array(v[:3]), _frame_axes(v[3:6], v[6:9], "MSYS", self.path, line))

    def csys(self, line: int, rest: str) -> None:
        v = _numbers(rest, self.path, line)
        if len(v) != 12:
            raise self.err(f"CSYS needs 12 values (a 3 x 4 matrix by rows), got {len(v)}", line)
        m = np.array(v).reshape(3, 4)
        self._frame("CSYS", line, m[:, 3], _frame_axes(m[:, 0], m[:, 1], "CSYS", self.path, line))

    def _frame(self, word: str, line: int, origin: np.ndarray, R: np.ndarray) -> None:
        """A frame statement: R's columns are its X, Y, Z in the absolute (world) frame."""
        self.frame_line = line
        self.frame_words[line] = word
        self.axis = None
        o = origin * self.scale
        z = R[:, 2]
        if word == "CSYS" and self.world:
            # SolidWorks CAM (TRNTYP/WORLD): values are world values; the CSYS gives the axis of 3-value GOTOs.
            self.R, self.origin, self.zaxis = np.eye(3), np.zeros(3), z
            self.R_identity = True
            self.warn(word, f"{self.path}:{line}: CSYS with TRNTYP/WORLD: values are world values, kept as "
                            f"they are; 3-value GOTOs take its Z axis {_vec(z)}")
        elif self.opts.cl_frame == "absolute":
            self.R, self.origin, self.zaxis = R, o, np.array([0.0, 0.0, 1.0])
            self.R_identity = False
            self.warn(word, f"{self.path}:{line}: {word}: GOTO, CIRCLE and FROM values mapped to the absolute "
                            f"frame by origin {_vec(o)} mm + R p, Z axis {_vec(z)} (--cl-frame absolute)")
        else:
            self.R, self.origin, self.zaxis = np.eye(3), np.zeros(3), np.array([0.0, 0.0, 1.0])
            self.R_identity = True
            self.warn(word, f"{self.path}:{line}: {word}: values kept in its frame, whose Z axis is {_vec(z)} "
                            f"in the absolute frame (--cl-frame absolute maps them there)")

    def trntyp(self, rest: str) -> None:
        self.world = _args(rest)[0].upper() == "WORLD"

    def reset_axis(self) -> None:
        self.axis = None

    # -- motion
    def _out(self, xyz_v: np.ndarray, axis_v: np.ndarray):
        """Values (scaled) to the output frame (+ 0.0: no -0.0, as the product with R gives none)."""
        if self.R_identity:
            return (xyz_v * self.scale if self.scale != 1.0 else xyz_v) + 0.0, axis_v + 0.0
        return self.origin + (xyz_v * self.scale) @ self.R.T, axis_v @ self.R.T

    def _emit(self, xyz, axis, kind, lines, end_dir=None) -> None:
        """Append a chunk of points; an arc waiting for the move after it is settled first."""
        if self.pending_arc is not None:
            self._flush_arc(_direction(self.last_xyz, xyz[0]))
        self._append(xyz, axis, kind, lines, end_dir)

    def _append(self, xyz, axis, kind, lines, end_dir=None) -> None:
        n = len(xyz)
        self.chunks.append((xyz, axis, kind, lines, self.frame_line))   # (kind, frame line: of every point)
        self.chunk_feeds.append(self.feed_now)
        if end_dir is None:                   # the last move of non-zero length (repeated points kept)
            end_dir = self.last_dir
            last = xyz[-1]
            for q in range(n - 2, -2, -1):
                prev = xyz[q] if q >= 0 else self.last_xyz
                if prev is None:
                    break
                d = _direction(prev, last)
                if d is not None:
                    end_dir = d
                    break
        self.last_dir = end_dir
        self.last_xyz = xyz[-1]
        self.last_axis = axis[-1]

    def _default_axis(self) -> np.ndarray:
        return self.axis if self.axis is not None else self.zaxis

    def _no_circle(self, word: str, line: int) -> None:
        if self.circle is not None:
            raise self.err(f"CIRCLE with no GOTO after it (the arc has no end; {word} at line {line} "
                           "comes next)", self.circle[0])

    def goto(self, line: int, v: list[float], word: str = "GOTO") -> None:
        if len(v) not in (3, 6):
            raise self.err(f"{word} needs 3 or 6 values, got {len(v)}", line)
        if len(v) == 6:
            a = np.array(v[3:])
            if word == "GOTO":
                self.axis = a
        else:
            a = self._default_axis()
        xyz, ax = self._out(np.array(v[:3])[None, :], a[None, :])
        if word == "FROM":
            self._no_circle(word, line)
            self.pending_rapid = False
            self.home = (xyz[0].copy(), ax[0].copy(), line)
            self._emit(xyz, ax, _KIND_VIA, [line])
            self.warn("FROM", f"{self.path}:{line}: FROM: the start position is a via point (laser off)")
            return
        if self.circle is not None:
            self._arc(line, xyz[0], ax[0])
            return
        if self.cycle_lift is not None:
            axu = ax / np.linalg.norm(ax)
            self.cycle_lines.append(line)
            self.pending_rapid = False
            self._emit(xyz + self.cycle_lift * axu, ax, _KIND_VIA, [line])
            return
        kind = _KIND_RAPID if self.pending_rapid else _KIND_FEED
        self.pending_rapid = False
        self._emit(xyz, ax, kind, [line])

    def gohome(self, line: int) -> None:
        """GOHOME: a via point at the FROM point (laser off), SPEC 10a."""
        self._no_circle("GOHOME", line)
        if self.home is None:
            raise self.err("GOHOME with no FROM before it: the home position is unknown", line)
        xyz, ax, from_line = self.home
        self.pending_rapid = False
        self._emit(xyz[None, :].copy(), ax[None, :].copy(), _KIND_VIA, [line])
        self.warn("GOHOME", f"{self.path}:{line}: GOHOME: a via point (laser off) at the FROM point of line "
                            f"{from_line}")

    def goto_run(self, lines_a: np.ndarray, vals: np.ndarray) -> None:
        """Plain GOTOs in a row (no statement between them): the bulk path."""
        if self.nurbs is not None:
            self._close_nurbs()
        if self.circle is not None and self.R_identity:   # the GOTO that ends an arc
            v = vals[0].tolist()
            if math.isnan(v[3]):
                a = self._default_axis()
            else:
                a = np.array(v[3:])
                self.axis = a
            sc = self.scale
            self._arc(int(lines_a[0]), (v[0] * sc + 0.0, v[1] * sc + 0.0, v[2] * sc + 0.0), a + 0.0)
            lines_a, vals = lines_a[1:], vals[1:]
            if len(lines_a) == 0:
                return
        if self.circle is not None or self.cycle_lift is not None or self.pending_rapid:
            self.goto(int(lines_a[0]), [x for x in vals[0] if not math.isnan(x)])
            lines_a, vals = lines_a[1:], vals[1:]
            if len(lines_a) == 0:
                return
            if self.cycle_lift is not None:
                for ln, v in zip(lines_a, vals):
                    self.goto(int(ln), [x for x in v if not math.isnan(x)])
                return
        if len(vals) == 1:                    # one GOTO between two statements (arcs, curves)
            v = vals[0]
            if math.isnan(v[3]):
                a = self._default_axis()
            else:
                a = v[3:]
                self.axis = a.copy()
            xyz, ax = self._out(v[None, :3], a[None, :])
            self._emit(xyz, ax, _KIND_FEED, lines_a)
            return
        has6 = ~np.isnan(vals[:, 3])
        k = np.where(has6, np.arange(len(vals)), -1)
        np.maximum.accumulate(k, out=k)
        seed = self._default_axis()
        axes = np.where((k >= 0)[:, None], vals[np.maximum(k, 0), 3:], seed[None, :])
        if has6.any():
            self.axis = vals[np.flatnonzero(has6)[-1], 3:].copy()
        xyz, ax = self._out(vals[:, :3], axes)
        self._emit(xyz, ax, _KIND_FEED, lines_a)

    def circle_stmt(self, line: int, rest: str) -> None:
        v = _plain_numbers(rest)                  # values only: the common case
        turns = 1
        if v is None:
            v, turns = self._circle_words(line, rest)
        if len(v) < 6:
            raise self.err(f"CIRCLE needs at least 6 values (centre, axis[, radius]), got {len(v)}", line)
        nn = math.sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5])
        if not nn > 1e-9:
            raise self.err("CIRCLE axis (i, j, k) is zero", line)
        n = (v[3] / nn, v[4] / nn, v[5] / nn)
        if self.R_identity:
            c = (v[0] * self.scale + 0.0, v[1] * self.scale + 0.0, v[2] * self.scale + 0.0)
        else:
            cc, nv = self._out(np.array(v[:3])[None, :], np.array(n)[None, :])
            c, n = tuple(cc[0].tolist()), tuple(nv[0].tolist())
        r = v[6] * self.scale if len(v) >= 7 else None
        if r is not None and not r > 0:
            raise self.err(f"CIRCLE radius must be positive, got {v[6]:g}", line, 7)
        self.circle = (line, c, n, r, turns)

    def _circle_words(self, line: int, rest: str):
        """(values, turns) of a CIRCLE with words: NX helices' TIMES,n; any other word is refused."""
        args = _args(rest)
        up = [a.upper() for a in args]
        turns = 1
        if "TIMES" in up:                        # NX helices: CIRCLE/...,TIMES,n
            q = up.index("TIMES")
            if q + 1 >= len(args):
                raise self.err("CIRCLE: TIMES without a value", line, q + 1)
            tv = parse_number(args[q + 1], self.path, line, q + 2, "TIMES")
            if not (tv >= 1 and tv == int(tv) and tv <= 1e6):
                raise self.err(f"CIRCLE: TIMES must be a whole number of turns of at least 1, got {args[q + 1]}",
                               line, q + 2)
            turns = int(tv)
            args = args[:q] + args[q + 2:]
            v = _plain_numbers(",".join(args))    # NX's helix: values, then TIMES,n
            if v is not None:
                return v, turns
        v = []
        for q, a in enumerate(args):
            try:
                v.append(parse_number(a, self.path, line, q + 1, f"value {q + 1}"))
            except InputError:
                if _WORD.match(a.upper()):
                    raise self.err(f"CIRCLE: unknown word {a!r} (values, then TIMES,n for a helix)", line,
                                   q + 1) from None
                raise
        return v, turns

    def _check_axes_ends(self, a0, a1, what: str, line: int):
        """Unit end axes (tuples) of an arc or curve; opposite ones are refused (no rotation between them)."""
        a0 = _f3(a0)
        a1 = _f3(a1)
        n0 = math.sqrt(a0[0] ** 2 + a0[1] ** 2 + a0[2] ** 2)
        n1 = math.sqrt(a1[0] ** 2 + a1[1] ** 2 + a1[2] ** 2)
        if (a0[0] * a1[0] + a0[1] * a1[1] + a0[2] * a1[2]) / (n0 * n1) <= ANTIPODAL_DOT:
            raise self.err(f"{what}: the tool axes at its ends, {_vec(np.array(a0) / n0)} and {_vec(np.array(a1) / n1)}, "
                           "are opposite (antipodal): no rotation between them is defined; give the end a tool "
                           "axis that is not opposite to the start's", line)
        return a0, a1

    def _arc(self, line: int, end: np.ndarray, end_axis: np.ndarray) -> None:
        cline, c, n, r, turns = self.circle
        self.circle = None
        self.pending_rapid = False
        if self.last_xyz is None:
            raise self.err("CIRCLE before any point: the arc has no start", cline)
        if self.pending_arc is not None:          # the arc before ends where this one starts
            self._flush_arc(None)
        start = _f3(self.last_xyz)
        e = _f3(end)
        c = _f3(c)
        n = _f3(n)

        def radial(p):
            d = (p[0] - c[0], p[1] - c[1], p[2] - c[2])
            h = d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
            return math.sqrt(max(0.0, d[0] ** 2 + d[1] ** 2 + d[2] ** 2 - h * h)), h
        rs, hs = radial(start)
        re_, he = radial(e)
        if r is None:
            r = rs
        helix = turns > 1 or abs(he - hs) > ARC_END_TOL_MM
        for what, rr, hh, ln in (("start", rs, hs, cline), ("end", re_, he, line)):
            # a helix's ends lie off the centre's plane along the axis (NX: the centre at the end's height)
            off = abs(rr - r) if helix else math.hypot(rr - r, hh)
            if off > ARC_END_TOL_MM:
                raise self.err(f"arc {what} is {off:.4g} mm off the circle of CIRCLE at line {cline} "
                               f"(radius {r:.6g} mm; more than {ARC_END_TOL_MM:g} mm)", ln)
        if not r > 0:
            raise self.err("CIRCLE: the arc's start is at its centre (radius 0)", cline)
        a0, a1 = self._check_axes_ends(self.last_axis, end_axis, f"CIRCLE at line {cline}", cline)
        self.pending_arc = (cline, line, start, e, c, n, r, turns, helix, a0, a1, self.last_dir, self.feed_now)
        self.last_xyz = end
        self.last_axis = end_axis

    def _flush_arc(self, after) -> None:
        """Settle the pending arc: its sense by tangency to the moves before and ``after`` it (SPEC 10a),
        its bounds and its point count; its points are made with all the others at the end."""
        cline, line, start, end, c, n, r, turns, helix, a0, a1, before, feed = self.pending_arc
        self.pending_arc = None
        u0, v0, h0 = _arc_frame(start, c, n)
        phi, full = _arc_end_angle(start, end, c, n, u0, v0)
        dh = sum((end[q] - c[q]) * n[q] for q in range(3)) - h0
        b = None if before is None else _f3(before)
        f = None if after is None else _f3(after)

        def option(sense):
            sweep = _sweep_of(phi, full, sense, turns)
            t1 = _arc_tangent(u0, v0, n, r, dh, sweep, sweep)
            cos = []
            if b is not None:
                t0 = _arc_tangent(u0, v0, n, r, dh, sweep, 0.0)
                cos.append(b[0] * t0[0] + b[1] * t0[1] + b[2] * t0[2])
            if f is not None:
                cos.append(f[0] * t1[0] + f[1] * t1[1] + f[2] * t1[2])
            return sweep, t1, cos, any(x >= _COS_TANGENT for x in cos)
        sweep, t1, cos, tangent = option(self.sense)
        if not tangent:
            o = option(-self.sense)
            if o[3]:
                sweep, t1, cos, _ = o
                self.flipped.append(cline)
        if any(x < 0.0 for x in cos):
            self.reversals.append(cline)
        self.warn("CIRCLE", "")                   # the text is written at the end (result)
        if self.travel is not None:
            # every point of the arc lies within r + |h| of the centre in each coordinate (its ends within
            # ARC_END_TOL_MM more): the box of the points is needed only where that cube is beyond
            w = r + max(abs(h0), abs(h0 + dh)) + 2 * ARC_END_TOL_MM
            if self._beyond((c[0] - w, c[1] - w, c[2] - w), (c[0] + w, c[1] + w, c[2] + w)):
                lo, hi = _arc_box(c, u0, v0, n, r, h0, dh, sweep, start, end)
                self._check_bounds(f"CIRCLE at line {cline}", cline, lo, hi)
        m = arc_count(r, sweep, self.opts.arc_tol_mm, full)
        self._count(m, "CIRCLE", cline)
        self.arcs += 1
        self.helices += helix
        if full:
            self.full_circles.append({"line": cline, "centre": np.array(c), "radius": r})
        self.arc_recs.append((c, u0, v0, n, r, h0, dh, sweep, m, end, a0, a1))
        self.chunks.append(("arc", cline, line, m, self.frame_line))
        self.chunk_feeds.append(feed)
        self.last_dir = t1

    def _count(self, m: int, word: str, line: int) -> None:
        """SPEC 10a: arcs, helices and curves together make at most MAX_EXPANDED_POINTS CL points."""
        self.expanded += m
        if self.expanded > MAX_EXPANDED_POINTS:
            raise self.err(f"{word}: arcs, helices and curves need more than {MAX_EXPANDED_POINTS} CL points "
                           f"at --arc-tol {self.opts.arc_tol_mm:g} mm ({self.expanded - m} before this "
                           f"statement, {m} for it); a larger --arc-tol makes fewer", line)

    def _beyond(self, lo, hi) -> bool:
        tlo, thi, reach, _ = self.travel
        return any(lo[q] < tlo[q] - reach - 1e-9 or hi[q] > thi[q] + reach + 1e-9 for q in range(3))

    def _check_bounds(self, what: str, line: int, pmin, pmax) -> None:
        """Refuse, before it is expanded, a curve that reaches beyond the travel by more than the head's reach
        (``pmin``, ``pmax``: lowest and highest coordinates of points of it)."""
        lo, hi, reach, offset = self.travel
        for q, name in enumerate("XYZ"):
            for val, beyond in ((pmin[q], lo[q] - reach - pmin[q]), (pmax[q], pmax[q] - hi[q] - reach)):
                if beyond > 1e-9:
                    where = ("the machine's travel minus the work offset" if any(offset) else
                             "no work offset: the CL data is in the part frame; --work-offset X,Y,Z places it")
                    raise self.err(f"{what} reaches {name} = {val:.6g} mm, beyond the {name} travel "
                                   f"[{lo[q]:g}, {hi[q]:g}] mm ({where}) by more than the head's reach L1 + L2 = "
                                   f"{reach:g} mm: no pose reaches it (not expanded)", line)

    # -- curves (NX NURBS/ KNOT/ CNTRL/, SPEC 10a)
    def nurbs_stmt(self, line: int, rest: str) -> None:
        self._no_circle("NURBS", line)
        if self.nurbs is not None:
            self._close_nurbs()
        if rest.strip():
            raise self.err(f"NURBS/{rest.strip()[:30]}: values after NURBS/ are a form laserpose cannot evaluate "
                           "(NX writes NURBS/ alone, then KNOT/ and CNTRL/)", line)
        if self.last_xyz is None:
            raise self.err("NURBS before any point: the curve has no start", line)
        self.nurbs = {"line": line, "knots": [], "knot_lines": [], "ctrl": [], "end_axis": None, "last": line}

    def knot_stmt(self, line: int, rest: str) -> None:
        if self.nurbs is None:
            raise self.err("KNOT without a NURBS/ before it", line)
        v = _numbers(rest, self.path, line)
        self.nurbs["knots"] += v
        self.nurbs["knot_lines"].append(line)

    def cntrl_stmt(self, line: int, rest: str) -> None:
        v = _numbers(rest, self.path, line, "xyzijk")
        if len(v) not in (3, 6):
            raise self.err(f"CNTRL needs 3 or 6 values, got {len(v)}", line)
        self.cntrl_run(np.array([line]), np.array([v + [math.nan] * (6 - len(v))], dtype=float))

    def cntrl_run(self, lines_a: np.ndarray, vals: np.ndarray) -> None:
        """CNTRL/ points in a row (3 or 6 values; NaN-padded): control points of the open NURBS/."""
        if self.nurbs is None:
            raise self.err("CNTRL without a NURBS/ before it", int(lines_a[0]))
        has6 = ~np.isnan(vals[:, 3])
        if has6.any():
            self.axis = vals[np.flatnonzero(has6)[-1], 3:].copy()
        xyz, ax = self._out(vals[:, :3], self._default_axis()[None, :])
        self.nurbs["ctrl"] += [tuple(p) for p in xyz.tolist()]
        self.nurbs["end_axis"] = ax[0]
        self.nurbs["last"] = int(lines_a[-1])

    def _close_nurbs(self) -> None:
        """The curve read so far: a clamped cubic B-spline from the current point (SPEC 10a)."""
        N = self.nurbs
        self.nurbs = None
        line = N["line"]
        ctrl = N["ctrl"]
        if len(ctrl) < 3:
            raise self.err(f"NURBS: {len(ctrl)} CNTRL point(s); a clamped cubic B-spline from the current point "
                           "needs at least 3", line)
        P = [_f3(self.last_xyz)] + ctrl
        m = len(P)
        k = N["knots"]
        kl = N["knot_lines"][0] if N["knot_lines"] else line
        if len(k) == m - 3:                       # interior knots and the end knot (start 0)
            t = [0.0] * 4 + list(k[:-1]) + [k[-1] if k else 0.0] * 4
        elif len(k) == m + 4:                     # a whole clamped knot vector
            t = list(k)
            if len(set(t[:4])) != 1 or len(set(t[-4:])) != 1:
                raise self.err("KNOT: a whole knot vector must repeat its first and last values 4 times "
                               "(a clamped cubic B-spline)", kl)
        else:
            raise self.err(f"KNOT gives {len(k)} values for {len(ctrl)} CNTRL points: a clamped cubic B-spline "
                           f"from the current point takes {len(ctrl) - 2} (the interior knots and the end knot)", kl)
        if any(t[q + 1] < t[q] for q in range(len(t) - 1)) or not t[-1] > t[0]:
            raise self.err("KNOT values must not decrease, and the end knot must lie above the start", kl)
        inner = t[4:-4]
        if any(inner[q] == inner[q + 3] for q in range(len(inner) - 3)):
            raise self.err("KNOT: an interior knot repeated more than 3 times breaks the curve", kl)
        a0, a1 = self._check_axes_ends(self.last_axis, N["end_axis"], f"NURBS at line {line}", line)
        if self.travel is not None:
            cols = tuple(zip(*P))
            lo = [min(v) for v in cols]
            hi = [max(v) for v in cols]
            if self._beyond(lo, hi):              # the control points' box holds the curve; points of it:
                at = bspline_eval(np.array(P), np.array(t), 3, np.unique(t[3:m + 1]))
                self._check_bounds(f"NURBS at line {line}", line, at.min(axis=0), at.max(axis=0))
        spans, ks = cubic_counts(P, t, self.opts.arc_tol_mm)
        total = sum(ks)
        self._count(total, "NURBS", line)
        self.pending_rapid = False
        if self.pending_arc is not None:
            self._flush_arc(_direction(P[0], P[1]))
        far = next((p for p in reversed(P[:-1]) if math.dist(p, P[-1]) > 1e-9), None)
        self.curves += 1
        self.curve_recs.append((P, t, spans, ks, a0, a1))
        self.chunks.append(("curve", line, N["last"], total, self.frame_line))
        self.chunk_feeds.append(self.feed_now)
        if far is not None:
            self.last_dir = _direction(far, P[-1])
        self.last_xyz = np.array(P[-1])
        self.last_axis = np.array(a1)
        if "NURBS" not in self.warned:
            self.warn("NURBS", f"{self.path}:{line}: NURBS: curves read as clamped cubic B-splines from the current "
                               f"point (KNOT/: interior knots and the end knot), made into CL points within "
                               f"{self.opts.arc_tol_mm:g} mm of the curve")

    def cycle(self, line: int, rest: str) -> None:
        a = _args(rest)
        kind = a[0].upper() if a else ""
        if kind == "OFF":
            self.cycle_lift = None
            return
        if kind == "INIT" or not kind:
            return
        up = [x.upper() for x in a]
        lift = 0.0
        for key in ("RTRCTO", "RAPTO"):
            if key in up:
                q = up.index(key)
                if q + 1 >= len(a):
                    raise self.err(f"CYCLE: {key} without a value", line)
                lift = parse_number(a[q + 1], self.path, line, q + 2, key)
                if lift < 0:
                    raise self.err(f"CYCLE: {key} {a[q + 1]} is below 0: the laser-off moves between the "
                                   "positions would run inside the part", line, q + 2)
                break
        self.cycle_lift = lift * self.scale

    def fedrat(self, line: int, rest: str) -> None:
        vals = _args(rest)
        num = [v for v in vals if not _WORD.match(v.upper())]
        if not num:
            raise self.err("FEDRAT without a value", line)
        f = parse_number(num[0], self.path, line, vals.index(num[0]) + 1, "feed")
        if not f > 0:
            raise self.err(f"FEDRAT/{num[0]}: a feed must be above 0", line, vals.index(num[0]) + 1)
        mods = {v.upper() for v in vals if _WORD.match(v.upper())}
        if mods & {"IPR", "MMPR"}:
            if self.opts.feed == "cl":
                raise self.err(f"FEDRAT/{rest.strip()}: a feed per revolution ({min(mods & {'IPR', 'MMPR'})}) gives no "
                               "mm/min without the spindle speed; --feed machine runs the file at the machine's "
                               "feed", line)
            return
        if "IPM" in mods or (self.scale == INCH and "MMPM" not in mods):
            f *= INCH
        self.feed_now = f
        if f not in self.feeds:
            self.feeds.append(f)

    def tlaxis(self, line: int, rest: str) -> None:
        v = _numbers(rest, self.path, line, "ijk")
        if len(v) != 3:
            raise self.err(f"TLAXIS needs 3 values, got {len(v)}", line)
        check_axes(np.array([v]), [line], self.path)
        self.axis = np.array(v)

    def statement(self, line: int, stmt: str, split: tuple[str, str, bool] | None = None) -> None:
        w, rest, slash = _split(stmt) if split is None else split
        if self.nurbs is not None and w not in ("KNOT", "CNTRL") and w not in SILENT:
            self._close_nurbs()
        if w == "GOTO" and slash:
            self.goto(line, _numbers(rest, self.path, line, "xyzijk"))
        elif w == "FROM" and slash:
            self.goto(line, _numbers(rest, self.path, line, "xyzijk"), "FROM")
        elif w == "GOHOME" and not rest.strip():
            self.gohome(line)
        elif w == "RAPID" and not rest.strip():
            self.pending_rapid = True
        elif w.startswith("RAPID") and slash and w.replace(" ", "") == "RAPID,GOTO":   # RAPID, GOTO/x,y,z
            self.pending_rapid = True
            self.goto(line, _numbers(rest, self.path, line, "xyzijk"))
        elif w == "CIRCLE" and slash:
            self.circle_stmt(line, rest)
        elif w == "NURBS" and slash:
            self.nurbs_stmt(line, rest)
        elif w == "KNOT" and slash:
            self.knot_stmt(line, rest)
        elif w == "CNTRL" and slash:
            self.cntrl_stmt(line, rest)
        elif w in ("UNITS", "UNIT") and slash:
            self.units(line, rest)
        elif w == "FEDRAT" and slash:
            self.fedrat(line, rest)
        elif w == "TLAXIS" and slash:
            self.tlaxis(line, rest)
        elif w == "MSYS" and slash:
            self.msys(line, rest)
        elif w == "CSYS" and slash:
            self.csys(line, rest)
        elif w == "TRNTYP" and slash:
            self.trntyp(rest)
        elif w == "CYCLE" and slash:
            self.cycle(line, rest)
        elif (w == "LOADTL" or (w == "LOAD" and _args(rest)[0].upper() == "TOOL")
              or (w == "MULTAX" and slash and _args(rest)[0].upper() == "OFF")):
            self.reset_axis()                  # 3-value GOTOs fall back to the frame's +Z (SPEC 10)
        elif w in SILENT or w == "":
            return
        elif w in SKIPPED:
            self.warn(w, f"{self.path}:{line}: {w} statements are skipped (nothing in them moves the head)")
        elif not _WORD.match(w):
            raise self.err(f"cannot read statement {stmt[:40]!r}", line)
        else:
            raise self.err(f"{w}: unknown statement: laserpose reads the moves of GOTO, FROM, GOHOME, RAPID, "
                           "CIRCLE, NURBS/KNOT/CNTRL and CYCLE, and skips only statements known to move "
                           "nothing (docs/choices.md)", line)

    # -- result
    def _assemble(self):
        """The points of every chunk in order, arcs and curves made all at once (vectorised) and
        put in their places with the read points."""
        chunks = self.chunks
        deferred = [isinstance(ch[0], str) for ch in chunks]
        sizes = np.fromiter((ch[3] if d else len(ch[0]) for ch, d in zip(chunks, deferred)), np.int64, len(chunks))
        start = np.cumsum(sizes) - sizes
        total = int(sizes.sum())
        deferred = np.array(deferred, dtype=bool)

        def places(sel):
            sz = sizes[sel]
            return np.repeat(start[sel] - (np.cumsum(sz) - sz), sz) + np.arange(int(sz.sum()))
        out = [np.empty((total, 3)), np.empty((total, 3)), np.empty(total, np.int8), np.empty(total, np.int64),
               np.empty(total, np.int64)]
        reg = ~deferred
        if reg.any():
            at = places(reg)
            regular = [ch for ch in chunks if not isinstance(ch[0], str)]
            for q in (0, 1):
                out[q][at] = np.concatenate([ch[q] for ch in regular])
            out[3][at] = np.concatenate([np.asarray(ch[3], dtype=np.int64) for ch in regular])
            rs = sizes[reg]
            out[2][at] = np.repeat(np.fromiter((ch[2] for ch in regular), np.int8, len(regular)), rs)
            out[4][at] = np.repeat(np.fromiter((ch[4] for ch in regular), np.int64, len(regular)), rs)
        for tag, recs, fn in (("arc", self.arc_recs, _arcs_points), ("curve", self.curve_recs, _curves_points)):
            if not recs:
                continue
            sel = [isinstance(ch[0], str) and ch[0] == tag for ch in chunks]
            chs = [ch for ch, t in zip(chunks, sel) if t]
            sel = np.array(sel, dtype=bool)
            pts, ax, m = fn(recs)
            ln = np.repeat(np.fromiter((ch[1] for ch in chs), np.int64, len(chs)), m)
            ln[np.cumsum(m) - 1] = [ch[2] for ch in chs]
            at = places(sel)
            out[0][at] = pts
            out[1][at] = ax
            out[2][at] = _KIND_FEED
            out[3][at] = ln
            out[4][at] = np.repeat(np.fromiter((ch[4] for ch in chs), np.int64, len(chs)), m)
        feed = np.repeat(np.array(self.chunk_feeds, dtype=float), sizes) if self.feeds else None
        return (*out, feed)

    def result(self) -> CLData:
        if self.nurbs is not None:
            self._close_nurbs()
        if self.circle is not None:
            raise self.err("CIRCLE with no GOTO after it (the arc has no end)", self.circle[0])
        if self.pending_arc is not None:
            self._flush_arc(None)
        if not self.chunks:
            raise InputError("no GOTO points in the file", path=self.path)
        xyz, axis, kind, lines, frame, feed = self._assemble()
        check_points(xyz, lines, self.path)
        axis, normalized = check_axes(axis, lines, self.path)
        contour, labels = contours_of(kind)
        if self.cycle_lines:
            self.warn("CYCLE", f"{self.path}: CYCLE: the {len(self.cycle_lines)} drilling position(s) at line(s) "
                               f"{_line_list(self.cycle_lines)} are via points (laser off), lifted along the tool "
                               "axis by RTRCTO (else RAPTO); never joined by cuts")
        if self.arcs:
            how = ("clockwise about (i, j, k), the NX CLSF convention" if self.sense < 0
                   else "counter-clockwise about (i, j, k)")
            text = (f"{self.path}: CIRCLE: {self.arcs} arc(s) made into CL points within {self.opts.arc_tol_mm:g} "
                    f"mm, {how}, where tangency to the moves before and after does not decide")
            if self.flipped:
                text += (f"; the other sense at line(s) {_line_list(self.flipped)}, where only it joins within "
                         f"{TANGENT_DEG:g} deg of tangent")
            if self.helices:
                text += f"; {self.helices} of them helices (ends at different heights along the axis, or TIMES)"
            self.warned["CIRCLE"] = text     # (its place: the first arc's, see _flush_arc)
        if self.reversals:
            self.warn("reversal", f"{self.path}: CIRCLE: the arc(s) at line(s) {_line_list(self.reversals)} "
                                  "meet the move before or after them reversing it by more than 90 deg at a join: "
                                  "check them in the CAM system")
        info = {"apt_arcs": self.arcs, "apt_full_circles": len(self.full_circles)} if self.arcs else {}
        if self.helices:
            info["apt_helices"] = self.helices
        if self.curves:
            info["apt_curves"] = self.curves
        if self.feeds:
            info["cl_feed_mm_min"] = self.feeds
        reader = {"frame_line": frame, "frame_words": self.frame_words, "full_circles": self.full_circles}
        return CLData(xyz, axis, contour, labels, lines, self.path, normalized, info=info,
                      warnings=[self.warned[k] for k in self.order], reader=reader,
                      feed=feed if self.opts.feed == "cl" else None)


def _line_list(lines: list[int], most: int = 12) -> str:
    s = ", ".join(str(x) for x in lines[:most])
    return s + (f", ... ({len(lines) - most} more)" if len(lines) > most else "")


def contours_of(kind: np.ndarray):
    """Contour index per point from the motion kinds (SPEC 8, 10), -1 for via points.

    A rapid target starts a contour when a feed move follows it, else it is a
    via point; a feed move joins the contour before it, or starts one after a
    via point.
    """
    n = len(kind)
    feed = kind == _KIND_FEED
    nxt_feed = np.zeros(n, dtype=bool)
    nxt_feed[:-1] = feed[1:]
    start_rapid = (kind == _KIND_RAPID) & nxt_feed
    inside = feed | start_rapid
    prev_inside = np.zeros(n, dtype=bool)
    prev_inside[1:] = inside[:-1]
    new = start_rapid | (feed & ~prev_inside)
    cid = np.cumsum(new) - 1
    contour = np.where(inside, cid, -1).astype(np.int64)
    return contour, [str(k) for k in range(int(new.sum()))]


def listing_header(lines: list[str]) -> int:
    """Lines of an NX information listing's header (0: none): the lines before the first statement
    of a file whose first lines (after separators) say ``Information listing created by`` (SPEC 10a)."""
    q = 0
    while q < len(lines) and (not lines[q].strip() or _SEPARATOR.match(lines[q])):
        q += 1
    if q >= len(lines) or not _LISTING_HEAD.match(lines[q]):
        return 0
    while q < len(lines) and not _STATEMENT_START.match(lines[q]):
        q += 1
    return q


def parse_apt(text: str, path: str, options: AptOptions | None = None, travel=None) -> CLData:
    """Parse APT CL data text into :class:`CLData` (mm, part frame, unit tool axes; SPEC 10, 10a).

    ``travel`` = (lo, hi, reach, work offset): the X/Y/Z travel in the part frame (mm, arrays of 3),
    the head's reach L1 + L2 and the work offset; an arc or curve that reaches beyond the travel by
    more than the reach is refused before it is expanded (None: not checked).

    Raises
    ------
    InputError
        Naming file and line: malformed numbers, a GOTO with the wrong number
        of values, a frame statement with a zero or parallel axis, an arc whose
        end is off its circle, an unknown statement, no points.
    """
    opts = options or AptOptions()
    opts.check()
    lines = _lines(text)
    warnings = []
    head = listing_header(lines)
    if head:
        warnings.append(f"{path}:1: lines 1-{head} are the header of an NX information listing "
                        f"('{lines[next(q for q in range(head) if _LISTING_HEAD.match(lines[q]))].strip()[:40]}...'): "
                        "ignored")
        lines[:head] = [""] * head
    if lines and _LISTING.match(lines[-1].strip()):
        warnings.append(f"{path}:{len(lines)}: '{lines[-1].strip()}' is the footer of an NX information "
                        "listing: ignored")
        lines = lines[:-1]
    plain_idx, vals, is_cntrl = _bulk_gotos(lines)
    other = np.ones(len(lines), dtype=bool)
    other[plain_idx] = False
    stmts = list(_statements(((int(q) + 1, lines[q]) for q in np.flatnonzero(other)), path))
    splits = [_split(s) for _, s in stmts]
    rd = _Reader(path, opts, stmts, travel, splits)
    plain_lines = plain_idx + 1
    # Runs of plain lines of one kind: split where GOTO runs and CNTRL runs meet and at every statement.
    stmt_lines = np.fromiter((ln for ln, _ in stmts), np.int64, len(stmts))
    stops = np.searchsorted(plain_lines, stmt_lines)
    cuts = np.union1d(np.flatnonzero(is_cntrl[1:] != is_cntrl[:-1]) + 1, stops)
    cuts = cuts[(cuts > 0) & (cuts < len(plain_lines))]
    bounds = np.concatenate([[0], cuts, [len(plain_lines)]]).tolist() if len(plain_lines) else [0]
    cntrl_at = is_cntrl.tolist()
    runs = iter(zip(bounds[:-1], bounds[1:]))
    goto_run, cntrl_run, statement = rd.goto_run, rd.cntrl_run, rd.statement
    # Walk the statements in order; the plain GOTOs and CNTRLs between two of them go in bulk.
    pos = 0
    for (line, stmt), split, stop in zip(stmts, splits, stops.tolist()):
        while pos < stop:
            a, pos = next(runs)
            (cntrl_run if cntrl_at[a] else goto_run)(plain_lines[a:pos], vals[a:pos])
        statement(line, stmt, split)
    for a, b in runs:
        (cntrl_run if cntrl_at[a] else goto_run)(plain_lines[a:b], vals[a:b])
    cl = rd.result()
    cl.warnings[:0] = warnings
    return cl
