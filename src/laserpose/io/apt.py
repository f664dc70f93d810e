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

import numpy as np

from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.io.clcsv import check_axes, check_points, parse_number

INCH = 25.4
UNITS = ("mm", "inch")
CL_FRAMES = ("mcs", "absolute")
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
    """

    units: str | None = None
    cl_frame: str = "mcs"
    arc_tol_mm: float = 0.005

    def check(self) -> None:
        if self.units not in (None,) + UNITS:
            raise InputError(f"--units must be mm or inch, got {self.units!r}")
        if self.cl_frame not in CL_FRAMES:
            raise InputError(f"--cl-frame must be mcs or absolute, got {self.cl_frame!r}")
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


def _numbers(rest: str, path: str, line: int, names: str | None = None) -> list[float]:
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
    """Plain ``GOTO/`` lines, parsed in bulk: (indices of those lines, their values (m, 6), NaN-padded).

    A line is plain when it is ``GOTO/`` with 3 or 6 finite numbers and no
    ``$`` on it or at the end of the line before it. All other lines go
    through the statement path (which names errors by line).
    """
    import polars as pl
    if not lines:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 6))
    s = pl.Series("l", lines, dtype=pl.String)
    cont = s.str.strip_chars_end().str.ends_with("$").shift(1, fill_value=False)
    plain = s.str.starts_with("GOTO/") & ~s.str.contains("$", literal=True) & ~cont
    idx = np.flatnonzero(plain.to_numpy())
    if idx.size == 0:
        return idx, np.zeros((0, 6))
    fields = [f"field_{q}" for q in range(6)]
    df = (pl.DataFrame({"b": s.gather(idx).str.slice(5)}).lazy()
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
    return idx[ok], vals[ok]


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

def arc_frame(start, centre, normal):
    """(u0, v0): unit radial direction of ``start`` in the circle's plane and ``normal`` x u0."""
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    u0 = np.asarray(start, float) - c
    u0 = u0 - (u0 @ n) * n
    u0 = u0 / np.linalg.norm(u0)
    return u0, np.cross(n, u0)


def arc_sweep(start, end, centre, normal, sense: int, turns: int = 1) -> tuple[float, bool]:
    """(signed sweep in rad, whole turns) of an arc or helix (SPEC 10, 10a).

    The sweep of ``sense`` (1 counter-clockwise about ``normal``, -1 clockwise) from the start's
    angle to the end's, plus 2 pi (turns - 1); an end straight above or below the start (its
    projection within 1e-4 mm of the start's, as a start = end full circle) gives ``turns`` whole
    turns.
    """
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    u0, v0 = arc_frame(start, c, n)
    d = np.asarray(end, float) - np.asarray(start, float)
    full = float(np.linalg.norm(d - (d @ n) * n)) <= FULL_CIRCLE_MM
    e = np.asarray(end, float) - c
    phi = math.atan2(float(e @ v0), float(e @ u0))          # CCW angle of the end, (-pi, pi]
    if full:
        base = 2 * math.pi
    elif sense > 0:
        base = phi if phi > 0 else phi + 2 * math.pi
    else:
        base = -phi if phi < 0 else 2 * math.pi - phi
    return sense * (base + 2 * math.pi * (turns - 1)), full


def arc_count(radius: float, sweep: float, tol: float, full: bool) -> int:
    """Chords of an arc of ``sweep`` rad within ``tol`` mm (sagitta r (1 - cos(d/2)) <= tol)."""
    step = 2.0 * math.acos(max(-1.0, 1.0 - tol / radius)) if radius > tol else math.pi
    m = max(1, math.ceil(abs(sweep) / step - 1e-12))
    return max(m, 3) if full else m


def arc_at(start, end, centre, normal, radius, sweep, ang):
    """Points of the arc (helix: the axial offset linear in the angle) at angles ``ang`` (rad)."""
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    u0, v0 = arc_frame(start, c, n)
    h0 = float((np.asarray(start, float) - c) @ n)
    h1 = float((np.asarray(end, float) - c) @ n)
    ang = np.asarray(ang, float)
    return (c + radius * (np.cos(ang)[:, None] * u0 + np.sin(ang)[:, None] * v0)
            + (h0 + (h1 - h0) * (ang / sweep))[:, None] * n)


def arc_tangents(start, end, centre, normal, radius, sweep):
    """Unit directions of travel at the start and the end of the arc or helix."""
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    dh = float((np.asarray(end, float) - np.asarray(start, float)) @ n)
    out = []
    for p in (start, end):
        q = np.asarray(p, float) - c
        q = q - (q @ n) * n
        q = q / np.linalg.norm(q)
        t = math.copysign(radius, sweep) * np.cross(n, q) + (dh / abs(sweep)) * n
        out.append(t / np.linalg.norm(t))
    return out[0], out[1]


def arc_extremes(start, end, centre, normal, radius, sweep):
    """Points of the arc at its ends and where a coordinate of its circle is extreme within the sweep
    (its bounding box for a planar arc; points of the helix, inside its bounding box, for a helix)."""
    u0, v0 = arc_frame(start, centre, normal)
    lo, hi = min(0.0, sweep), max(0.0, sweep)
    ang = [0.0, sweep]
    for d in range(3):
        if abs(u0[d]) + abs(v0[d]) < 1e-15:
            continue
        t0 = math.atan2(v0[d], u0[d])
        k0 = math.ceil((lo - t0) / math.pi)
        for k in range(k0, k0 + 64):
            t = t0 + k * math.pi
            if t > hi:
                break
            ang.append(t)
    return arc_at(start, end, centre, normal, radius, sweep, np.array(ang))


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
    sweep, full = arc_sweep(start, end, centre, normal, sense, turns)
    m = arc_count(radius, sweep, tol, full)
    u = np.arange(1, m + 1) / m
    inner = arc_at(start, end, centre, normal, radius, sweep, sweep * u[:-1])
    return np.vstack([inner, np.asarray(end, float)[None, :]]), u, sweep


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


def _second_derivative_ctrl(P, t, p):
    """Control points of the second derivative of a B-spline (degree p - 2; zero spans give 0)."""
    def diff(Q, deg, tt):
        den = tt[deg + 1:deg + len(Q)] - tt[1:len(Q)]
        den = den[:len(Q) - 1]
        safe = np.where(den > 0, den, 1.0)
        return np.where((den > 0)[:, None], deg * (Q[1:] - Q[:-1]) / safe[:, None], 0.0)
    d1 = diff(P, p, t)
    return diff(d1, p - 1, t[1:-1])


def bspline_counts(ctrl, knots, degree: int, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(spans, chords per span) of a non-rational B-spline of degree >= 2 within ``tol`` mm.

    A chord of parameter length h deviates from the curve by at most h^2/8 max|C''| over its
    span, and |C''| there is at most the largest norm of the second derivative's control points
    that act on the span (convex hull), so ceil(h sqrt(max / (8 tol))) chords a span suffice.
    """
    P = np.asarray(ctrl, float)
    t = np.asarray(knots, float)
    p = int(degree)
    m = len(P)
    d2 = np.linalg.norm(_second_derivative_ctrl(P, t, p), axis=1)
    spans = np.flatnonzero(t[p:m + 1][1:] > t[p:m + 1][:-1]) + p
    h = t[spans + 1] - t[spans]
    # span j: the second derivative's control points j - p .. j - 2
    win = np.array([d2[j - p:j - 1].max() if j - 1 > j - p else 0.0 for j in spans]) if len(spans) else np.zeros(0)
    k = np.maximum(1, np.ceil(h * np.sqrt(win / (8.0 * tol)) - 1e-12)).astype(np.int64)
    return spans, k


def bspline_points(ctrl, knots, degree: int, tol: float, counts=None):
    """Points of a non-rational B-spline after its start (its end exactly the last control point),
    chords within ``tol`` mm of the curve, and their parameter share (the last is 1)."""
    P = np.asarray(ctrl, float)
    t = np.asarray(knots, float)
    p = int(degree)
    spans, k = counts if counts is not None else bspline_counts(P, t, p, tol)
    lo = t[spans]
    h = t[spans + 1] - lo
    rep = np.repeat(np.arange(len(spans)), k)
    first = np.repeat(np.cumsum(k) - k, k)
    q = (np.arange(int(k.sum())) - first + 1) / k[rep]
    u = lo[rep] + h[rep] * q
    u[-1] = t[len(P)]
    pts = bspline_eval(P, t, p, u)
    pts[-1] = P[-1]
    a, b = t[p], t[len(P)]
    return pts, (u - a) / (b - a)


def _slerp(a0, a1, u):
    a0 = np.asarray(a0, float)
    a1 = np.asarray(a1, float)
    d = float(np.clip(a0 @ a1, -1.0, 1.0))
    om = math.acos(d)
    if om < 1e-12:
        return np.repeat(a1[None, :], len(u), axis=0)
    s = math.sin(om)
    return (np.sin((1 - u) * om)[:, None] * a0 + np.sin(u * om)[:, None] * a1) / s


# ----------------------------------------------------------------------------------------------
# The reader

class _Reader:
    """State of one pass over the statements (SPEC 10); points are collected in chunks."""

    def __init__(self, path: str, opts: AptOptions, stmts: list[tuple[int, str]], travel=None):
        self.path = path
        self.opts = opts
        self.nx = any(_split(s)[0] in _NX_MARKERS for _, s in stmts)
        self.sense = -1 if self.nx else 1
        self.warned: dict[str, str] = {}
        self.order: list[str] = []
        self.scale = 1.0
        self.origin = np.zeros(3)
        self.R = np.eye(3)                 # maps values to the output frame (mcs: identity for MSYS)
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
        self.arcs = 0
        self.full_circles: list[dict] = []
        self.chunks: list[tuple] = []      # (xyz, axis, kind, lines, frame_line)
        self.last_xyz: np.ndarray | None = None
        self.last_axis: np.ndarray | None = None
        self.last_dir: np.ndarray | None = None   # unit direction of the move that arrived at last_xyz
        self.pending_arc: dict | None = None      # an arc whose sense waits for the move after it
        self.flipped: list[int] = []              # CIRCLE lines whose sense tangency decided against the rule
        self.reversals: list[int] = []            # CIRCLE lines joining a neighbour reversing by > 90 deg
        self.helices = 0
        self.curves = 0
        self.nurbs: dict | None = None            # the NURBS/ curve being read (KNOT/, CNTRL/)
        self.expanded = 0                         # points made of arcs, helices and curves so far
        self.home: tuple | None = None            # FROM point and axis (output frame), for GOHOME
        self.travel = travel                      # (lo, hi, reach): travel in the part frame, mm
        self._units_setup(stmts)

    # -- messages
    def warn(self, kind: str, text: str) -> None:
        if kind not in self.warned:
            self.warned[kind] = text
            self.order.append(kind)

    def err(self, msg: str, line: int, column: int | None = None) -> InputError:
        return InputError(msg, path=self.path, line=line, column=column)

    # -- units (SPEC 10: statements hold until changed; none + IPM/IPR feeds only: inches)
    def _units_setup(self, stmts) -> None:
        self.unit_stmts = []
        inch_feed = mm_feed = None
        for line, s in stmts:
            w, rest, slash = _split(s)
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
            self.warn(word, f"{self.path}:{line}: CSYS with TRNTYP/WORLD: values are world values, kept as "
                            f"they are; 3-value GOTOs take its Z axis {_vec(z)}")
        elif self.opts.cl_frame == "absolute":
            self.R, self.origin, self.zaxis = R, o, np.array([0.0, 0.0, 1.0])
            self.warn(word, f"{self.path}:{line}: {word}: GOTO, CIRCLE and FROM values mapped to the absolute "
                            f"frame by origin {_vec(o)} mm + R p, Z axis {_vec(z)} (--cl-frame absolute)")
        else:
            self.R, self.origin, self.zaxis = np.eye(3), np.zeros(3), np.array([0.0, 0.0, 1.0])
            self.warn(word, f"{self.path}:{line}: {word}: values kept in its frame, whose Z axis is {_vec(z)} "
                            f"in the absolute frame (--cl-frame absolute maps them there)")

    def trntyp(self, rest: str) -> None:
        self.world = _args(rest)[0].upper() == "WORLD"

    def reset_axis(self) -> None:
        self.axis = None

    # -- motion
    def _out(self, xyz_v: np.ndarray, axis_v: np.ndarray):
        """Values (scaled) to the output frame."""
        return self.origin + (xyz_v * self.scale) @ self.R.T, axis_v @ self.R.T

    def _emit(self, xyz, axis, kind, lines, end_dir=None) -> None:
        """Append a chunk of points; an arc waiting for the move after it is expanded first."""
        if self.pending_arc is not None:
            d = xyz[0] - self.last_xyz
            nd = float(np.linalg.norm(d))
            self._flush_arc(d / nd if nd > 1e-9 else None)
        self._append(xyz, axis, kind, lines, end_dir)

    def _append(self, xyz, axis, kind, lines, end_dir=None) -> None:
        n = len(xyz)
        if isinstance(kind, int):
            kind = np.full(n, kind, dtype=np.int8)
        self.chunks.append((xyz, axis, kind, np.asarray(lines, dtype=np.int64),
                            np.full(n, self.frame_line, dtype=np.int64)))
        if end_dir is None:                   # the last move of non-zero length (repeated points kept)
            end_dir = self.last_dir
            q = n - 2
            while True:
                prev = xyz[q] if q >= 0 else self.last_xyz
                if prev is None:
                    break
                d = xyz[-1] - prev
                nd = float(np.linalg.norm(d))
                if nd > 1e-9:
                    end_dir = d / nd
                    break
                if q < 0:
                    break
                q -= 1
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
        if self.circle is not None or self.cycle_lift is not None or self.pending_rapid:
            self.goto(int(lines_a[0]), [x for x in vals[0] if not math.isnan(x)])
            lines_a, vals = lines_a[1:], vals[1:]
            if len(lines_a) == 0:
                return
            if self.cycle_lift is not None:
                for ln, v in zip(lines_a, vals):
                    self.goto(int(ln), [x for x in v if not math.isnan(x)])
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
        for q, a in enumerate(args):
            if _WORD.match(a.upper()):
                raise self.err(f"CIRCLE: unknown word {a!r} (values, then TIMES,n for a helix)", line, q + 1)
        v = _numbers(",".join(args), self.path, line)
        if len(v) < 6:
            raise self.err(f"CIRCLE needs at least 6 values (centre, axis[, radius]), got {len(v)}", line)
        n = np.array(v[3:6])
        nn = np.linalg.norm(n)
        if not nn > 1e-9:
            raise self.err("CIRCLE axis (i, j, k) is zero", line)
        c, n = self._out(np.array(v[:3])[None, :], (n / nn)[None, :])
        r = v[6] * self.scale if len(v) >= 7 else None
        if r is not None and not r > 0:
            raise self.err(f"CIRCLE radius must be positive, got {v[6]:g}", line, 7)
        self.circle = (line, c[0], n[0], r, turns)

    def _axes_between(self, a0, a1, u, what: str, line: int):
        a0 = a0 / np.linalg.norm(a0)
        a1 = a1 / np.linalg.norm(a1)
        if float(a0 @ a1) <= ANTIPODAL_DOT:
            raise self.err(f"{what}: the tool axes at its ends, {_vec(a0)} and {_vec(a1)}, are opposite "
                           "(antipodal): no rotation between them is defined; give the end a tool axis that "
                           "is not opposite to the start's", line)
        return _slerp(a0, a1, u)

    def _arc(self, line: int, end: np.ndarray, end_axis: np.ndarray) -> None:
        cline, c, n, r, turns = self.circle
        self.circle = None
        self.pending_rapid = False
        if self.last_xyz is None:
            raise self.err("CIRCLE before any point: the arc has no start", cline)
        if self.pending_arc is not None:          # the arc before ends where this one starts
            self._flush_arc(None)
        start = self.last_xyz

        def radial(p):
            d = p - c
            h = d @ n
            return float(np.linalg.norm(d - h * n)), float(h)
        rs, hs = radial(start)
        re_, he = radial(end)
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
        a0 = self.last_axis
        self._axes_between(a0, end_axis, np.zeros(0), f"CIRCLE at line {cline}", cline)
        self.pending_arc = {"cline": cline, "line": line, "start": start, "end": end, "c": c, "n": n, "r": r,
                            "turns": turns, "helix": helix, "a0": a0, "a1": end_axis, "before": self.last_dir}
        self.last_xyz = end
        self.last_axis = end_axis

    def _flush_arc(self, after) -> None:
        """Expand the pending arc: its sense by tangency to the moves before and ``after`` it (SPEC 10a)."""
        A = self.pending_arc
        self.pending_arc = None
        start, end, c, n, r, turns = A["start"], A["end"], A["c"], A["n"], A["r"], A["turns"]
        before = A["before"]

        def joins(sense):
            sweep, full = arc_sweep(start, end, c, n, sense, turns)
            t0, t1 = arc_tangents(start, end, c, n, r, sweep)
            cos = [float(before @ t0) if before is not None else None, float(after @ t1) if after is not None else None]
            return sweep, full, t1, cos
        rule = joins(self.sense)
        other = joins(-self.sense)
        tangent = [any(x is not None and x >= _COS_TANGENT for x in o[3]) for o in (rule, other)]
        sweep, full, t1, cos = rule
        if tangent[1] and not tangent[0]:
            sweep, full, t1, cos = other
            self.flipped.append(A["cline"])
        if any(x is not None and x < 0.0 for x in cos):
            self.reversals.append(A["cline"])
        cline, line = A["cline"], A["line"]
        self.warn("CIRCLE", "")                   # the text is written at the end (result)
        self._check_bounds(f"CIRCLE at line {cline}", cline, arc_extremes(start, end, c, n, r, sweep))
        m = arc_count(r, sweep, self.opts.arc_tol_mm, full)
        self._count(m, "CIRCLE", cline)
        u = np.arange(1, m + 1) / m
        pts = np.vstack([arc_at(start, end, c, n, r, sweep, sweep * u[:-1]), end[None, :]])
        axes = self._axes_between(A["a0"], A["a1"], u, f"CIRCLE at line {cline}", cline)
        lines = np.full(len(pts), cline, dtype=np.int64)
        lines[-1] = line
        self.arcs += 1
        self.helices += A["helix"]
        if full:
            self.full_circles.append({"line": cline, "centre": c.copy(), "radius": r})
        self._append(pts, axes, _KIND_FEED, lines, end_dir=t1)

    def _count(self, m: int, word: str, line: int) -> None:
        """SPEC 10a: arcs, helices and curves together make at most MAX_EXPANDED_POINTS CL points."""
        self.expanded += m
        if self.expanded > MAX_EXPANDED_POINTS:
            raise self.err(f"{word}: arcs, helices and curves need more than {MAX_EXPANDED_POINTS} CL points "
                           f"at --arc-tol {self.opts.arc_tol_mm:g} mm ({self.expanded - m} before this "
                           f"statement, {m} for it); a larger --arc-tol makes fewer", line)

    def _check_bounds(self, what: str, line: int, pts: np.ndarray) -> None:
        """Refuse, before it is expanded, a curve that reaches beyond the travel by more than the head's reach."""
        if self.travel is None or len(pts) == 0:
            return
        lo, hi, reach, offset = self.travel
        pmin, pmax = pts.min(axis=0), pts.max(axis=0)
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
        self.nurbs = {"line": line, "knots": [], "knot_lines": [], "ctrl": [], "axes": [], "lines": []}

    def knot_stmt(self, line: int, rest: str) -> None:
        if self.nurbs is None:
            raise self.err("KNOT without a NURBS/ before it", line)
        v = _numbers(rest, self.path, line)
        self.nurbs["knots"] += v
        self.nurbs["knot_lines"].append(line)

    def cntrl_stmt(self, line: int, rest: str) -> None:
        if self.nurbs is None:
            raise self.err("CNTRL without a NURBS/ before it", line)
        v = _numbers(rest, self.path, line, "xyzijk")
        if len(v) not in (3, 6):
            raise self.err(f"CNTRL needs 3 or 6 values, got {len(v)}", line)
        if len(v) == 6:
            self.axis = np.array(v[3:])
        xyz, ax = self._out(np.array(v[:3])[None, :], self._default_axis()[None, :])
        self.nurbs["ctrl"].append(xyz[0])
        self.nurbs["axes"].append(ax[0])
        self.nurbs["lines"].append(line)

    def _close_nurbs(self) -> None:
        """The curve read so far: a clamped cubic B-spline from the current point (SPEC 10a)."""
        N = self.nurbs
        self.nurbs = None
        line = N["line"]
        ctrl = N["ctrl"]
        if len(ctrl) < 3:
            raise self.err(f"NURBS: {len(ctrl)} CNTRL point(s); a clamped cubic B-spline from the current point "
                           "needs at least 3", line)
        P = np.vstack([self.last_xyz[None, :], np.array(ctrl)])
        m = len(P)
        k = np.array(N["knots"], dtype=float)
        kl = N["knot_lines"][0] if N["knot_lines"] else line
        if len(k) == m - 3:                       # interior knots and the end knot (start 0)
            t = np.concatenate([np.zeros(4), k[:-1], np.full(4, k[-1] if len(k) else 0.0)])
        elif len(k) == m + 4:                     # a whole clamped knot vector
            t = k
            if not (np.all(t[:4] == t[0]) and np.all(t[-4:] == t[-1])):
                raise self.err("KNOT: a whole knot vector must repeat its first and last values 4 times "
                               "(a clamped cubic B-spline)", kl)
        else:
            raise self.err(f"KNOT gives {len(k)} values for {len(ctrl)} CNTRL points: a clamped cubic B-spline "
                           f"from the current point takes {len(ctrl) - 2} (the interior knots and the end knot)", kl)
        if np.any(np.diff(t) < 0) or not t[-1] > t[0]:
            raise self.err("KNOT values must not decrease, and the end knot must lie above the start", kl)
        if len(t) > 8 and np.unique(t[4:-4], return_counts=True)[1].max() > 3:
            raise self.err("KNOT: an interior knot repeated more than 3 times breaks the curve", kl)
        a0 = self.last_axis
        a1 = N["axes"][-1]
        self._axes_between(a0, a1, np.zeros(0), f"NURBS at line {line}", line)
        knots_at = bspline_eval(P, t, 3, np.unique(t[3:m + 1]))
        self._check_bounds(f"NURBS at line {line}", line, np.vstack([knots_at, P[-1:]]))
        counts = bspline_counts(P, t, 3, self.opts.arc_tol_mm)
        self._count(int(counts[1].sum()), "NURBS", line)
        pts, u = bspline_points(P, t, 3, self.opts.arc_tol_mm, counts)
        axes = self._axes_between(a0, a1, u, f"NURBS at line {line}", line)
        lines = np.full(len(pts), line, dtype=np.int64)
        lines[-1] = N["lines"][-1]
        self.pending_rapid = False
        d0 = P[1] - P[0]
        if self.pending_arc is not None:
            nd = float(np.linalg.norm(d0))
            self._flush_arc(d0 / nd if nd > 1e-9 else None)
        d1 = next((P[-1] - P[q] for q in range(m - 2, -1, -1) if np.linalg.norm(P[-1] - P[q]) > 1e-9), None)
        self.curves += 1
        self._append(pts, axes, _KIND_FEED, lines, end_dir=None if d1 is None else d1 / np.linalg.norm(d1))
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
            return                           # per revolution: no mm/min without the spindle speed
        if "IPM" in mods or (self.scale == INCH and "MMPM" not in mods):
            f *= INCH
        if f not in self.feeds:
            self.feeds.append(f)

    def tlaxis(self, line: int, rest: str) -> None:
        v = _numbers(rest, self.path, line, "ijk")
        if len(v) != 3:
            raise self.err(f"TLAXIS needs 3 values, got {len(v)}", line)
        check_axes(np.array([v]), [line], self.path)
        self.axis = np.array(v)

    def statement(self, line: int, stmt: str) -> None:
        w, rest, slash = _split(stmt)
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
    def result(self) -> CLData:
        if self.nurbs is not None:
            self._close_nurbs()
        if self.circle is not None:
            raise self.err("CIRCLE with no GOTO after it (the arc has no end)", self.circle[0])
        if self.pending_arc is not None:
            self._flush_arc(None)
        if not self.chunks:
            raise InputError("no GOTO points in the file", path=self.path)
        xyz = np.concatenate([c[0] for c in self.chunks])
        axis = np.concatenate([c[1] for c in self.chunks])
        kind = np.concatenate([c[2] for c in self.chunks])
        lines = np.concatenate([c[3] for c in self.chunks])
        frame = np.concatenate([c[4] for c in self.chunks])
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
                      warnings=[self.warned[k] for k in self.order], reader=reader)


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
    plain_idx, vals = _bulk_gotos(lines)
    other = np.ones(len(lines), dtype=bool)
    other[plain_idx] = False
    stmts = list(_statements(((int(q) + 1, lines[q]) for q in np.flatnonzero(other)), path))
    rd = _Reader(path, opts, stmts, travel)
    plain_lines = plain_idx + 1
    # Walk the statements in order; the plain GOTOs between two of them go in bulk.
    pos = 0
    for line, stmt in stmts:
        stop = int(np.searchsorted(plain_lines, line))
        if stop > pos:
            rd.goto_run(plain_lines[pos:stop], vals[pos:stop])
            pos = stop
        rd.statement(line, stmt)
    if pos < len(plain_lines):
        rd.goto_run(plain_lines[pos:], vals[pos:])
    cl = rd.result()
    cl.warnings[:0] = warnings
    return cl
