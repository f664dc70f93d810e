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
# Statements that carry nothing for the poses (skipped without a word).
SILENT = {"PARTNO", "MACHIN", "PPRINT", "INSERT", "SPINDL", "COOLNT", "CUTTER", "END", "FINI", "SELECT",
          "TLDATA", "PAINT", "TOOL PATH", "END-OF-PATH", "MULTAX", "TRNTYP", "DISPLY",
          "CSI_SET_FLUTE_LENGTH", "CSI_SET_EXTENSION_LENGTH", "OPSKIP", "STOP", "OPSTOP", "DELAY"}
# Statements that take the rest of the line, slash or not (PARTNO CORE_WORK).
_TEXT = ("PARTNO", "PPRINT", "INSERT")
_NX_MARKERS = ("TOOL PATH", "TLDATA", "MSYS", "END-OF-PATH", "PAINT")
_WORD = re.compile(r"[A-Z][A-Z0-9_]*\Z")
_LISTING = re.compile(r"Tool Path Listing has \d+ lines\.\s*\Z")
_KIND_FEED, _KIND_RAPID, _KIND_VIA = 0, 1, 2
_MAX_ARC_POINTS = 1_000_000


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

def arc_points(start, end, centre, normal, radius, sense: int, tol: float):
    """Points of an arc from ``start`` to ``end`` (excluded, included), chords within ``tol`` mm.

    Parameters
    ----------
    start, end, centre : array_like, shape (3,)
        mm. ``start`` = ``end`` within 1e-4 mm: a full circle.
    normal : array_like, shape (3,)
        Unit axis of the circle.
    radius : float
        mm.
    sense : {1, -1}
        Counter-clockwise (1) or clockwise (-1) about ``normal``.
    tol : float
        Chord tolerance, mm (sagitta r (1 - cos(d/2)) <= tol).

    Returns
    -------
    pts : ndarray, shape (m, 3)
        The inner points and then ``end`` itself.
    u : ndarray, shape (m,)
        Their share of the sweep (the last is 1).
    sweep : float
        Signed sweep, rad (positive counter-clockwise about ``normal``; +-2 pi for a full circle).
    """
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    u0 = np.asarray(start, float) - c
    u0 = u0 - (u0 @ n) * n
    u0 /= np.linalg.norm(u0)
    v0 = np.cross(n, u0)
    e = np.asarray(end, float) - c
    phi = math.atan2(float(e @ v0), float(e @ u0))          # CCW angle of the end, (-pi, pi]
    full = np.linalg.norm(np.asarray(end, float) - np.asarray(start, float)) <= FULL_CIRCLE_MM
    if sense > 0:
        sweep = 2 * math.pi if full else (phi if phi > 0 else phi + 2 * math.pi)
    else:
        sweep = -2 * math.pi if full else (phi - 2 * math.pi if phi >= 0 else phi)
    step = 2.0 * math.acos(max(-1.0, 1.0 - tol / radius)) if radius > tol else math.pi
    m = max(1, math.ceil(abs(sweep) / step - 1e-12))
    if full:
        m = max(m, 3)
    if m > _MAX_ARC_POINTS:
        raise ValueError(m)
    u = np.arange(1, m + 1) / m
    ang = sweep * u[:-1]
    # Height along the axis is interpolated (a helix where the ends differ in height).
    h0 = float((np.asarray(start, float) - c) @ n)
    h1 = float(e @ n)
    inner = (c + radius * (np.cos(ang)[:, None] * u0 + np.sin(ang)[:, None] * v0)
             + (h0 + (h1 - h0) * u[:-1])[:, None] * n)
    return np.vstack([inner, np.asarray(end, float)[None, :]]), u, sweep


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

    def __init__(self, path: str, opts: AptOptions, stmts: list[tuple[int, str]]):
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

    def _emit(self, xyz, axis, kind, lines) -> None:
        n = len(xyz)
        if isinstance(kind, int):
            kind = np.full(n, kind, dtype=np.int8)
        self.chunks.append((xyz, axis, kind, np.asarray(lines, dtype=np.int64),
                            np.full(n, self.frame_line, dtype=np.int64)))
        self.last_xyz = xyz[-1]
        self.last_axis = axis[-1]

    def _default_axis(self) -> np.ndarray:
        return self.axis if self.axis is not None else self.zaxis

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
            self.circle = None
            self.pending_rapid = False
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

    def goto_run(self, lines_a: np.ndarray, vals: np.ndarray) -> None:
        """Plain GOTOs in a row (no statement between them): the bulk path."""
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
        v = _numbers(rest, self.path, line)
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
        self.circle = (line, c[0], n[0], r)

    def _arc(self, line: int, end: np.ndarray, end_axis: np.ndarray) -> None:
        cline, c, n, r = self.circle
        self.circle = None
        self.pending_rapid = False
        if self.last_xyz is None:
            raise self.err("CIRCLE before any point: the arc has no start", cline)
        start = self.last_xyz

        def radial(p):
            d = p - c
            h = d @ n
            return float(np.linalg.norm(d - h * n)), float(h)
        rs, hs = radial(start)
        re_, he = radial(end)
        if r is None:
            r = rs
        for what, rr, hh, ln in (("start", rs, hs, cline), ("end", re_, he, line)):
            off = math.hypot(rr - r, hh)
            if off > ARC_END_TOL_MM:
                raise self.err(f"arc {what} is {off:.4g} mm off the circle of CIRCLE at line {cline} "
                               f"(radius {r:.6g} mm; more than {ARC_END_TOL_MM:g} mm)", ln)
        if not r > 0:
            raise self.err("CIRCLE: the arc's start is at its centre (radius 0)", cline)
        try:
            pts, u, sweep = arc_points(start, end, c, n, r, self.sense, self.opts.arc_tol_mm)
        except ValueError:
            raise self.err(f"CIRCLE: the arc needs more than {_MAX_ARC_POINTS} points at --arc-tol "
                           f"{self.opts.arc_tol_mm:g} mm", cline) from None
        a0 = self.last_axis / np.linalg.norm(self.last_axis)
        a1 = end_axis / np.linalg.norm(end_axis)
        axes = _slerp(a0, a1, u)
        lines = np.full(len(pts), cline, dtype=np.int64)
        lines[-1] = line
        self.arcs += 1
        if abs(abs(sweep) - 2 * math.pi) < 1e-12:
            self.full_circles.append({"line": cline, "centre": c.copy(), "radius": r})
        self._emit(pts, axes, _KIND_FEED, lines)
        how = ("clockwise about (i, j, k), the NX CLSF convention" if self.sense < 0
               else "counter-clockwise about (i, j, k)")
        self.warn("CIRCLE", f"{self.path}:{cline}: CIRCLE: arcs made into CL points within "
                            f"{self.opts.arc_tol_mm:g} mm, {how}")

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
                break
        self.cycle_lift = lift * self.scale

    def fedrat(self, line: int, rest: str) -> None:
        vals = _args(rest)
        num = [v for v in vals if not _WORD.match(v.upper())]
        if not num:
            raise self.err("FEDRAT without a value", line)
        f = parse_number(num[0], self.path, line, vals.index(num[0]) + 1, "feed")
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
        if w == "GOTO" and slash:
            self.goto(line, _numbers(rest, self.path, line, "xyzijk"))
        elif w == "FROM" and slash:
            self.goto(line, _numbers(rest, self.path, line, "xyzijk"), "FROM")
        elif w == "RAPID":
            self.pending_rapid = True
        elif w == "CIRCLE" and slash:
            self.circle_stmt(line, rest)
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
        elif not _WORD.match(w):
            raise self.err(f"cannot read statement {stmt[:40]!r}", line)
        else:
            self.warn(w, f"{self.path}:{line}: {w} statements are skipped (nothing in them moves the head)")

    # -- result
    def result(self) -> CLData:
        if not self.chunks:
            raise InputError("no GOTO points in the file", path=self.path)
        if self.circle is not None:
            raise self.err("CIRCLE with no GOTO after it (the arc has no end)", self.circle[0])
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
        info = {"apt_arcs": self.arcs, "apt_full_circles": len(self.full_circles)} if self.arcs else {}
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


def parse_apt(text: str, path: str, options: AptOptions | None = None) -> CLData:
    """Parse APT CL data text into :class:`CLData` (mm, part frame, unit tool axes; SPEC 10).

    Raises
    ------
    InputError
        Naming file and line: malformed numbers, a GOTO with the wrong number
        of values, a frame statement with a zero or parallel axis, an arc whose
        end is off its circle, no points.
    """
    opts = options or AptOptions()
    opts.check()
    lines = _lines(text)
    warnings = []
    if lines and _LISTING.match(lines[-1].strip()):
        warnings.append(f"{path}:{len(lines)}: '{lines[-1].strip()}' is the footer of an NX information "
                        "listing: ignored")
        lines = lines[:-1]
    plain_idx, vals = _bulk_gotos(lines)
    other = np.ones(len(lines), dtype=bool)
    other[plain_idx] = False
    stmts = list(_statements(((int(q) + 1, lines[q]) for q in np.flatnonzero(other)), path))
    rd = _Reader(path, opts, stmts)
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
