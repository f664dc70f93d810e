"""The shared post-processor: program structure, blocks and number formats (SPEC 6, 8).

A dialect only says how comments, dwell, start and end look. Motion blocks
are formatted in bulk (:mod:`laserpose.io.textfmt`): a million blocks must not
take a Python loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.version import __version__
from laserpose.core.energy import CUT
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.program import Result
from laserpose.core.reconfigure import repose_blocks
from laserpose.io.textfmt import _DIG2, _put_bytes, _put_field, _row_len


#: Longest line written, characters without the newline: LinuxCNC's interpreter refuses a line
#: of 253 or more ("Command too long", rs274 of LinuxCNC 2.9), the shortest limit of the dialects.
#: Comments are cut to it; every other line is far shorter (bounded numbers, one M code each).
MAX_LINE = 250
#: F words are written with 4 decimals: one must not round to 0, nor outgrow the formatter.
MIN_F, MAX_F = 0.5e-4, 1e14


@dataclass(frozen=True)
class Dialect:
    """How one controller family writes the parts that differ."""

    name: str
    comment_open: str
    comment_close: str
    dwell: Callable[[float], str]
    start: tuple[str, ...] = ()
    preamble: tuple[str, ...] = ()
    postamble: tuple[str, ...] = ()
    end: tuple[str, ...] = ()
    work_offset: str = "G54"
    #: the header's path tolerance (SPEC 11: ``[controller] blend_tol_mm``, default the tip
    #: tolerance), or None where the dialect has no program word for it
    path_tolerance: Callable[[float], str] | None = None
    #: an exact stop for the blocks that follow (SPEC 11: where a blend would leave the cut), or
    #: None where the dialect has none
    exact_stop: str | None = None
    #: tool-centre-point control on / off (SPEC 9); ``{tool}`` is replaced by ``[nc] tool``
    tcp_on: tuple[str, ...] = ()
    tcp_off: tuple[str, ...] = ()
    #: comment naming what a tcp program needs where the dialect writes no wrapper
    tcp_note: str = ""

    def comment(self, text: str) -> str:
        """A comment line of at most :data:`MAX_LINE` characters (a longer text is cut, ending in
        ``...``); parentheses in the text are replaced (no nesting in LinuxCNC)."""
        text = text.replace("(", "[").replace(")", "]").replace("\n", " ").replace("\r", " ")
        room = MAX_LINE - len(self.comment_open) - len(self.comment_close)
        if len(text) > room:
            text = text[:room - 3] + "..."
        return f"{self.comment_open}{text}{self.comment_close}"


@dataclass(frozen=True)
class NCOptions:
    """Choices of one program: rapid style, block numbers, laser codes, dwell, retract."""

    rapid: str = "g1"            # "g1" (G1 at the rapid feed in G93) or "g0"
    block_numbers: bool = False
    laser_on: str = "M3"
    laser_off: str = "M5"
    pierce_dwell_s: float = 0.0
    retract_mm: float = 0.0
    header: tuple[str, ...] = field(default_factory=tuple)
    output: str = "joint"        # joint (X Y Z = pivot) or tcp (X Y Z = tip), SPEC 9
    tool: int = 1
    tcp_on: str | None = None    # None: the dialect's wrapper
    tcp_off: str | None = None
    clearance_mm: float = 0.0    # approach from / retract to this far along the tool axis
    park: tuple[float, ...] | None = None
    tip_tol_mm: float = 0.01     # the tolerance the blocks are linearised to
    blend_tol_mm: float | None = None   # the header's path tolerance (G64 P, SPEC 11); None: tip_tol_mm
    b_direction: int = 1         # NC value = direction x model angle (SPEC 9)
    c_direction: int = 1

    @classmethod
    def of(cls, machine, **changes) -> NCOptions:
        """The options of a machine's ``[nc]``, ``[cut]`` and ``[kinematics]`` tables, with changes."""
        nc = machine.nc
        base = {"laser_on": nc.laser_on, "laser_off": nc.laser_off, "pierce_dwell_s": nc.pierce_dwell_s,
                "retract_mm": nc.retract_mm, "output": nc.output, "tool": nc.tool, "tcp_on": nc.tcp_on,
                "tcp_off": nc.tcp_off, "clearance_mm": nc.clearance_mm, "park": nc.park,
                "tip_tol_mm": machine.cut.tip_tol_mm, "b_direction": machine.b_direction,
                "c_direction": machine.c_direction, "blend_tol_mm": machine.controller.blend_tol_mm}
        base.update(changes)
        return cls(**base)


POSE_DECIMALS = (4, 4, 4, 5, 5)
FEED_DECIMALS = 4
_PREFIXES = [b"G", b" X", b" Y", b" Z", b" B", b" C", b" F"]
_DECIMALS = [0, *POSE_DECIMALS, FEED_DECIMALS]
_PBUF = np.frombuffer(b"".join(_PREFIXES), dtype=np.uint8)
_POFF = np.concatenate([[0], np.cumsum([len(p) for p in _PREFIXES])]).astype(np.int64)
_DEC = np.asarray(_DECIMALS, dtype=np.int64)
_SCALE = 10.0 ** _DEC
_R2D = 180.0 / math.pi   # as np.degrees multiplies
#: Where a part's rows come from (:class:`_Blocks`).
_FROM_POINTS, _FROM_STORE, _FROM_EXTRA = 0, 1, 2


class _Blocks:
    """Motion blocks collected as parts and formatted, with the program's other lines, straight
    into the program's one buffer at the end (a million rows: no intermediate copies).

    ``items`` holds the program in order: text lines, ``(start, stop)`` ranges of motion rows,
    and ``(row, note)`` for a single row with a trailing comment. A part's rows are CL points
    (their words gathered from the result's per-point columns ``pose`` (n_points, 5) and
    ``time``), rows of the one :meth:`store` (the linearised cutting rows), or explicit poses.
    """

    def __init__(self, pose: tuple, time: np.ndarray):
        self.items: list = []
        # contiguous columns: the kernel reads them by point index
        self._pose = tuple(np.ascontiguousarray(col, dtype=float) for col in pose)
        self._time = np.ascontiguousarray(time, dtype=float)
        self._parts: list[tuple] = []   # (source, g, rows, feed): see _add
        self._starts: list[int] = []    # first row of each part
        self._store = (np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
                       np.zeros((0, 7)), 1.0, 1.0)
        self._n = 0

    def line(self, text: str) -> None:
        self.items.append(text)

    def points(self, g: int, sel: np.ndarray, feed=None) -> None:
        """Rows ``G<g> X Y Z B C [F]`` of the CL points ``sel``; ``feed`` None: ``F = 60 / time``
        (G93), NaN: no F word."""
        self._add(_FROM_POINTS, g, np.asarray(sel, dtype=np.int64), feed, len(sel))

    def store(self, lin, offs: np.ndarray, k_of: np.ndarray, bd: int, cd: int) -> None:
        """The cutting rows that :meth:`stored` takes ranges of (one store), read where they are:
        row j of CL point p's blocks ``offs[p]:offs[p + 1]`` is a row of the linearisation ``lin``
        (its split segment ``k_of[p]``; model B, C in rad, times to NC words) or p's one block
        (its words, F = 60 / time) (:func:`_cutting_layout`)."""
        c = np.ascontiguousarray
        self._store = (c(offs, dtype=np.int64), c(k_of, dtype=np.int64), c(lin.nblk, dtype=np.int64),
                       c(lin.first, dtype=np.int64), c(lin.rows, dtype=float).reshape(-1, 7), float(bd), float(cd))

    def stored(self, g: int, start: int, stop: int) -> None:
        """Rows ``start:stop`` of the store."""
        self._add(_FROM_STORE, g, (start, stop), None, stop - start)

    def rows(self, g: int, poses: np.ndarray, feeds: np.ndarray) -> None:
        """Rows of explicit poses (k, 5) with their F words (k,)."""
        poses = np.ascontiguousarray(poses, dtype=float).reshape(-1, 5)
        feeds = np.asarray(feeds, dtype=float).reshape(-1)
        if len(feeds) != len(poses):
            raise ValueError(f"{len(poses)} poses and {len(feeds)} feeds")
        self._add(_FROM_EXTRA, g, poses, feeds, len(poses))

    @property
    def n(self) -> int:
        """Motion blocks so far."""
        return self._n

    def row(self, g: int, pose, feed: float, note: str | None) -> None:
        """One row of an explicit pose (5 values), with an optional trailing comment."""
        self.rows(g, np.asarray(pose, dtype=float).reshape(1, 5), np.full(1, feed, dtype=float))
        if note:
            start, _ = self.items.pop()
            self.items.append((start, note))

    def _add(self, source, g, rows, feed, k) -> None:
        if k == 0:
            return
        self._parts.append((source, g, rows, feed))
        self._starts.append(self._n)
        self.items.append((self._n, self._n + k))
        self._n += k

    def _sources(self):
        """The kernel's view of the parts: per part its first row, source, first row in that
        source, G and feed rule; the CL points of the point parts and the explicit rows, each
        concatenated."""
        parts = self._parts
        n_parts = len(parts)
        row0 = np.array([*self._starts, self._n], dtype=np.int64)
        source = np.array([q[0] for q in parts], dtype=np.int8)
        g = np.array([float(q[1]) for q in parts])
        # feed None: 60 / time (flag), else the value (NaN: no F word); of point parts only
        by_time = np.array([q[0] == _FROM_POINTS and q[3] is None for q in parts], dtype=np.bool_)
        fixed = np.array([float(q[3]) if q[0] == _FROM_POINTS and q[3] is not None else np.nan for q in parts])
        src0 = np.zeros(n_parts, dtype=np.int64)
        pts, extra, extra_f = [], [], []
        n_pts = n_extra = 0
        for k, (kind, _, rows, feed) in enumerate(parts):
            if kind == _FROM_POINTS:
                src0[k] = n_pts
                pts.append(rows)
                n_pts += len(rows)
            elif kind == _FROM_STORE:
                src0[k] = rows[0]
            else:
                src0[k] = n_extra
                extra.append(rows)
                extra_f.append(feed)
                n_extra += len(rows)
        pidx = np.concatenate(pts) if pts else np.zeros(0, dtype=np.int64)
        ex = np.concatenate(extra) if extra else np.zeros((0, 5))
        exf = np.concatenate(extra_f) if extra_f else np.zeros(0)
        return row0, source, src0, g, by_time, fixed, pidx, ex, exf

    def _lines(self):
        """The program's other lines (UTF-8, each with its newline), in one buffer: the bytes left
        before each row (``gaps``, n + 1: the last after the last row), and each line's start in
        the buffer, the row boundary it stands at and its offset there (-1: a row's trailing
        comment, which takes that row's newline)."""
        gaps = np.zeros(self._n + 1, dtype=np.int64)
        pieces, at, off = [], [], []
        r = 0
        for item in self.items:
            if isinstance(item, str):
                piece = item.encode("utf-8") + b"\n"
                at.append(r)
                off.append(gaps[r])
                gaps[r] += len(piece)
            elif isinstance(item[1], str):
                r = item[0] + 1
                piece = b" " + item[1].encode("utf-8") + b"\n"
                at.append(r)
                off.append(-1)
                gaps[r] += len(piece) - 1
            else:
                r = item[1]
                continue
            pieces.append(piece)
        blob = np.frombuffer(b"".join(pieces) + b"\0", dtype=np.uint8)
        starts = np.zeros(len(pieces) + 1, dtype=np.int64)
        np.cumsum([len(q) for q in pieces], out=starts[1:])
        return gaps, blob, starts, np.array(at, dtype=np.int64), np.array(off, dtype=np.int64)

    def text(self) -> np.ndarray:
        """The whole program as UTF-8 bytes (a uint8 array: written, parsed and written to the file
        as it is, never copied): one compiled pass writes every row and line at its place. Once:
        the parts are let go as they are formatted (the peak memory of a large program)."""
        if self._parts is None:
            raise RuntimeError("text() formats the blocks once: its rows are released as it does")
        sources = self._sources()
        lines = self._lines()
        store = self._store
        self._parts = self._store = None   # (a million split segments: 120 MB) before the buffer
        buf, r, c = _blocks_kernel(*sources, *self._pose, self._time, *store, *lines, _PBUF, _POFF, _SCALE, _DEC,
                                   _DIG2)
        if r >= 0:
            raise ValueError(f"fixed_lines: value at row {r}, column {c} is not finite or too large")
        return buf


@njit(cache=True, inline="always")
def _row_values(r, q, p, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc, time, offs,
                k_of, nblk, first, lrows, bd, cd):
    """The part of row r, found from part q on (q: that of a row before, or the part of the chunk's
    start, ``np.searchsorted(row0, r, "right") - 1``), the CL point of a store row (p: that of a
    store row before, or -1), and the row's ``G X Y Z B C F`` (F NaN: no F word)."""
    while row0[q + 1] <= r:
        q += 1
    j = r - row0[q] + src0[q]
    kind = source[q]
    if kind == 0:
        i = pidx[j]
        f = 60.0 / time[i] if by_time[q] else fixed[q]
        return q, p, (g[q], px[i], py[i], pz[i], pb[i], pc[i], f)
    if kind == 1:
        if p < 0:
            p = np.searchsorted(offs, j, side="right") - 1
        while offs[p + 1] <= j:
            p += 1
        k = k_of[p]
        if k >= 0 and nblk[k] > 1:
            i = first[k] + j - offs[p]
            return q, p, (g[q], lrows[i, 1], lrows[i, 2], lrows[i, 3], lrows[i, 4] * _R2D * bd,
                          lrows[i, 5] * _R2D * cd, 60.0 / lrows[i, 6])
        return q, p, (g[q], px[p], py[p], pz[p], pb[p], pc[p], 60.0 / time[p])
    return q, p, (g[q], ex[j, 0], ex[j, 1], ex[j, 2], ex[j, 3], ex[j, 4], exf[j])


@njit(cache=True)
def _lengths_range(lo, hi, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc, time, offs, k_of,
                   nblk, first, lrows, bd, cd, begin, scale, dec, poff):
    """The first pass of :func:`_blocks_kernel` over rows ``lo:hi`` (its arguments): each row's
    length into ``begin[r + 1]``; returns the row and field that do not fit (-1, -1: none). (One
    chunk's work: a function of its own, so the parallel kernel around it stays small, which is
    what numba's parallel compile grows with.)"""
    q = np.searchsorted(row0, lo, side="right") - 1
    p = -1
    for r in range(lo, hi):
        q, p, v = _row_values(r, q, p, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc,
                              time, offs, k_of, nblk, first, lrows, bd, cd)
        ln, c = _row_len(v, (True, True, True, True, True, True, not math.isnan(v[6])), 1, scale, dec, poff)
        if c >= 0:
            return r, c
        begin[r + 1] = ln
    return -1, -1


@njit(cache=True)
def _rows_range(lo, hi, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc, time, offs, k_of,
                nblk, first, lrows, bd, cd, begin, buf, pbuf, poff, scale, dec, dig2):
    """The second pass of :func:`_blocks_kernel` over rows ``lo:hi``: each row at its place in ``buf``."""
    q = np.searchsorted(row0, lo, side="right") - 1
    p = -1
    for r in range(lo, hi):
        q, p, v = _row_values(r, q, p, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc,
                              time, offs, k_of, nblk, first, lrows, bd, cd)
        pos = begin[r]
        for c in range(7):
            if not (c == 6 and math.isnan(v[6])):
                pos = _put_field(buf, pos, v[c], c, pbuf, poff, scale, dec, dig2)
        buf[pos] = 10


@njit(cache=True, parallel=True)
def _blocks_kernel(row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc, time, offs, k_of,
                   nblk, first, lrows, bd, cd, gaps, blob, starts, at, off, pbuf, poff, scale, dec, dig2):
    """The program's text (see :meth:`_Blocks.text`) on all cores, in two passes over chunks of
    rows as :func:`laserpose.io.textfmt.fixed_lines`: each row's length, then every row and line
    at its place. Returns ``(buf, bad_row, bad_col)`` (-1, -1 when all is well)."""
    n = row0[-1]
    begin = np.zeros(n + 1, np.int64)
    bad = np.full((CHUNKS, 2), -1, np.int64)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        bad[ch, 0], bad[ch, 1] = _lengths_range(lo, hi, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py,
                                                pz, pb, pc, time, offs, k_of, nblk, first, lrows, bd, cd, begin, scale,
                                                dec, poff)
    for ch in range(CHUNKS):
        if bad[ch, 0] >= 0:
            return np.empty(0, np.uint8), bad[ch, 0], bad[ch, 1]
    acc = gaps[0]
    for r in range(n):
        ln = begin[r + 1]
        begin[r] = acc
        acc += ln + gaps[r + 1]
    begin[n] = acc
    buf = np.empty(acc, np.uint8)
    for ch in prange(CHUNKS):
        lo, hi = chunk(ch, 0, n)
        _rows_range(lo, hi, row0, source, src0, g, by_time, fixed, pidx, ex, exf, px, py, pz, pb, pc, time, offs, k_of,
                    nblk, first, lrows, bd, cd, begin, buf, pbuf, poff, scale, dec, dig2)
    # the other lines, in their gaps: at boundary r the gap ends where row r begins
    for k in range(at.shape[0]):
        r = at[k]
        pos = begin[r] - gaps[r] + off[k]
        _put_bytes(buf, pos, blob, starts[k], starts[k + 1])
    return buf, -1, -1


def check_machine_values(res: Result, opts: NCOptions) -> None:
    """Refuse, naming the machine key and the CL line, a program that a machine value makes
    unwritable: a G93 F word out of range (a feed so low that F rounds to 0, a segment so short that
    F overflows), a retract or approach (SPEC 8), or the approach from and retract to the clearance,
    that leaves the X/Y/Z travel; the park pose out of the travel at the run's work offset.

    Raises
    ------
    InputError
        ``machine-file: key 'KEY': ... at CL-file:LINE ...``.
    """
    from laserpose.errors import InputError
    cl, m = res.cl, res.machine
    nop = res.plan.node_of_point
    rapid_in = (res.plan.kind[nop] != CUT) & ~res.repeat
    rapid_in[0] = False
    r = opts.retract_mm
    t = res.time - (res.plan.extra_time[nop] if r > 0 else 0.0)
    blocks = ~res.repeat & (t > 0)
    blocks[0] = False
    with np.errstate(divide="ignore"):
        f = np.where(blocks, 60.0 / np.where(blocks, t, 1.0), 1.0)
    bad = np.flatnonzero((f < MIN_F) | (f >= MAX_F))
    if bad.size:
        p = int(bad[0])
        key = "dynamics.rapid_mm_min" if rapid_in[p] else "dynamics.feed_mm_min"
        why = "rounds to 0 at 4 decimals: raise the feed" if f[p] < MIN_F else \
            f"is beyond what a G93 F word holds (< {MAX_F:g}): the segment is too short for its feed"
        raise InputError(f"the move to {cl.path}:{int(cl.lines[p])} takes {t[p]:.6g} s, so its G93 F word "
                         f"60/t = {f[p]:.6g} {why}", path=m.source or m.name, key=key)
    if opts.park is not None:   # (at load with the file's offset and output; here with the run's)
        from laserpose.machine.schema import check_park
        check_park(opts.park, m.l1_mm, m.l2_mm, opts.output, m.work_offset_mm, [m.x_mm, m.y_mm, m.z_mm], m.b_deg,
                   m.c_deg, m.b_direction, m.c_direction, m.source or m.name)
    h = opts.clearance_mm
    if h > 0:   # the approach from the clearance above point 0, the retract to it above the last
        _lift_in_travel(res, np.array([0, cl.n - 1]), h, "nc.clearance_mm",
                        ("approach from the clearance above", "retract to the clearance above"))
    if r <= 0 or cl.n < 2:
        return
    if m.rapid_mm_min / r >= MAX_F:
        raise InputError(f"a retract of {r:g} mm at {m.rapid_mm_min:g} mm/min is too short for a G93 F word",
                         path=m.source or m.name, key="nc.retract_mm")
    leave = np.r_[rapid_in[1:], False] & (cl.contour >= 0)   # a contour's last point: retract
    arrive = rapid_in & (cl.contour >= 0)                      # a contour's first point: approach
    lifted = np.flatnonzero(leave | arrive)
    _lift_in_travel(res, lifted, r, "nc.retract_mm", ("approach to", "retract from"), leave[lifted])


def _lift_in_travel(res: Result, points, lift: float, key: str, what: tuple[str, str], leaving=None) -> None:
    """Refuse, naming ``key``, a move ``lift`` mm along the tool axis of CL points ``points`` (the
    pivot moves with the tip) that leaves the X/Y/Z travel; ``what[leaving]`` names the move."""
    from laserpose.core.kinematics import TRAVEL_TOL
    from laserpose.errors import InputError
    cl, m = res.cl, res.machine
    points = np.asarray(points, np.int64)
    leaving = np.arange(len(points)) > 0 if leaving is None else np.asarray(leaving, bool)
    xyz = np.column_stack([res.X[points], res.Y[points], res.Z[points]]) + lift * cl.axis[points]
    for a, ((lo, hi), travel, off) in enumerate(zip(m.part_limits, (m.x_mm, m.y_mm, m.z_mm), m.work_offset_mm)):
        out = np.flatnonzero((xyz[:, a] < lo - TRAVEL_TOL) | (xyz[:, a] > hi + TRAVEL_TOL))
        if out.size:
            k = int(out[0])
            p = int(points[k])
            raise InputError(f"the {what[int(leaving[k])]} {cl.path}:{int(cl.lines[p])} along the tool axis takes "
                             f"{'XYZ'[a]} to {xyz[k, a] + off:.4f} mm, outside the {'XYZ'[a]} travel "
                             f"[{travel[0]:g}, {travel[1]:g}] mm", path=m.source or m.name, key=key)


def _cutting_layout(lin, cut: np.ndarray):
    """Where every cutting point's blocks are among all cutting rows, in program order: ``(offs,
    k_of)``, the blocks of point p at ``offs[p]:offs[p + 1]`` (none where ``cut`` is False), of its
    split segment ``k_of[p]`` of ``lin`` (-1: not split, one block)."""
    n = len(cut)
    k_of = np.full(n, -1, dtype=np.int64)
    k_of[lin.seg] = np.arange(len(lin.seg))
    cnt = cut.astype(np.int64)
    has = cut & (k_of >= 0)
    cnt[has] = lin.nblk[k_of[has]]
    offs = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(cnt, out=offs[1:])
    return offs, k_of


def _feed_words(cl, m) -> str:
    """The header's feed: the machine's, or the CL data's (SPEC 10a: each cut at its own feed)."""
    if cl.feed is None:
        return f"feed {m.feed_mm_min:g} mm/min"
    k = np.asarray(cl.contour)
    f = np.asarray(cl.feed, float)[1:][k[1:] == k[:-1]]    # the cuts' feeds
    given = f[np.isfinite(f)]
    if given.size == 0:
        return f"feed {m.feed_mm_min:g} mm/min"
    lo, hi = float(given.min()), float(given.max())
    words = f"feed of the CL data {lo:g} mm/min" if lo == hi else f"feeds of the CL data {lo:g}-{hi:g} mm/min"
    if given.size < f.size:
        words += f" (the machine's {m.feed_mm_min:g} mm/min where it gives none)"
    return words


def write_program(res: Result, dialect: Dialect, opts: NCOptions, lin=None) -> bytes:
    """The NC program of a result, as bytes (see :func:`program_blocks`)."""
    out = program_blocks(res, dialect, opts, lin)
    text = out.text().tobytes()
    if opts.block_numbers:
        text = b"\n".join(_number(text[:-1].split(b"\n"), dialect)) + b"\n"
    return text


def program_blocks(res: Result, dialect: Dialect, opts: NCOptions, lin=None) -> _Blocks:
    """The program of a result, collected (formatted by ``.text()``; ``.n`` motion blocks).

    Preamble (``G17 G40 G49 G80 G90 G94 G21`` or the dialect's, the work offset, the path
    tolerance), tool-centre-point control in ``tcp`` mode (SPEC 9), then: orient above point 0 at
    ``clearance_mm`` along its tool axis (``G0``), ``G93``, descend at the rapid feed, laser on
    (and pierce dwell), one ``G1 X Y Z B C F`` block per later point with ``F = 60 / t_s`` (block
    time t_s in s, SPEC 6) -- or, for a segment that ``lin`` (:class:`laserpose.core.linearise.
    Linearisation`) split, its blocks with F = 60 / block time -- repeated points without a block;
    between contours: laser off, retract, rapid blocks through the via points, approach, laser on
    (SPEC 8); at the end laser off, retract to the clearance and the optional park pose. X Y Z
    are the pivot (``joint``) or the tip (``tcp``); B and C are NC values (direction x model
    angle). X, Y, Z with 4 decimals, B and C with 5, F with 4. All motion blocks are formatted in
    one bulk call.
    """
    cl = res.cl
    m = res.machine
    c = dialect.comment
    check_machine_values(res, opts)
    tcp = opts.output == "tcp"
    if tcp:
        from laserpose.machine.schema import check_tcp_dialect
        check_tcp_dialect(opts, dialect.name, m.source or m.name)
    bd, cd = opts.b_direction, opts.c_direction
    from laserpose.core.linearise import end_words
    wx, wy, wz = end_words(res, opts.output)
    wb = res.B if bd == 1 else res.B * bd
    wc = res.C if cd == 1 else res.C * cd
    out = _Blocks((wx, wy, wz, wb, wc), res.time)
    for text in dialect.start:
        out.line(text)
    out.line(c(f"laserpose {__version__}: machine {m.name}, method {res.method}, kinetic {res.mode}"))
    out.line(c(f"CL data {cl.path}: {cl.n} points, {len(cl.labels)} contours"))
    out.line(c(f"total energy {res.energy.sum():.6f} J, cycle time {res.time.sum():.6f} s, "
               f"{_feed_words(cl, m)}, G93 inverse time"))
    for h in opts.header:
        out.line(c(h))
    off = getattr(m, "work_offset_mm", (0.0, 0.0, 0.0))
    out.line(c(f"X Y Z are in the part frame: work offset {dialect.work_offset} must hold "
               f"X{off[0]:.4f} Y{off[1]:.4f} Z{off[2]:.4f} mm (SPEC 10)"))
    if tcp:
        out.line(c("output tcp: X Y Z are the tool tip; the controller must keep the tip on each block's "
                   "line and interpolate B and C linearly" + (f" ({dialect.tcp_note})" if dialect.tcp_note else "")))
    else:
        out.line(c("output joint: X Y Z are the pivot point, B C the head angles, all five interpolated "
                   "linearly (no tool-tip kinematics)"))
    out.line(c("C must be a non-wrapping axis (no modulo, no shortest-path rollover): the program's "
               "C winding is the optimisation"))
    if bd != 1 or cd != 1:
        out.line(c(f"B and C words are NC values: B = {bd:d} x model B, C = {cd:d} x model C"))
    for text in dialect.preamble:
        out.line(text)
    out.line(dialect.work_offset)
    if dialect.path_tolerance is not None:
        out.line(dialect.path_tolerance(opts.tip_tol_mm if opts.blend_tol_mm is None else opts.blend_tol_mm))
    if tcp:
        on = (opts.tcp_on,) if opts.tcp_on is not None else dialect.tcp_on
        for text in on:
            out.line(text.replace("{tool}", str(opts.tool)))

    nop = res.plan.node_of_point
    # A repeat of a contour's first point shares that node's arriving kind but is no rapid move.
    kind = np.where(res.repeat, CUT, res.plan.kind[nop])
    keep = ~res.repeat
    keep[0] = False
    r = opts.retract_mm
    rapid_s = m.rapid_mm_min / 60.0   # mm/s
    axis = cl.axis
    g_rapid = 0 if opts.rapid == "g0" else 1

    def pose(p, lift=0.0):
        """The pose words of point p, X/Y/Z moved ``lift`` mm along its tool axis (retract, approach)."""
        v = np.array([wx[p], wy[p], wz[p], wb[p], wc[p]])
        if lift:
            v[:3] += lift * axis[p]
        return v

    def rapid_block(p_pose, t, note):
        out.row(g_rapid, p_pose, np.nan if g_rapid == 0 else 60.0 / t, c(note) if note else None)

    def laser_on():
        out.line(opts.laser_on)
        if opts.pierce_dwell_s > 0:
            out.line(dialect.dwell(opts.pierce_dwell_s))

    # Segments that linearisation split: their blocks replace the one block of their end point. The
    # cutting rows of the whole program are gathered once (a million split segments: no Python loop).
    split_rows = None
    if lin is not None and np.any(lin.nblk > 1):
        split_rows = _cutting_layout(lin, keep & (kind == CUT))
        out.store(lin, *split_rows, bd, cd)

    scale = np.array([1.0, 1.0, 1.0, _R2D * bd, _R2D * cd])

    def split_of(pt):
        """The linearisation's index of the segment into point pt if it was split, else -1."""
        if lin is None:
            return -1
        k = int(np.searchsorted(lin.seg, pt))
        return k if k < len(lin.seg) and lin.seg[k] == pt and lin.nblk[k] > 1 else -1

    def cutting(p, q):
        """Blocks of the cutting points p .. q-1 (keep mask), split segments spliced in."""
        if split_rows is None:
            out.points(1, np.flatnonzero(keep[p:q]) + p)
            return
        offs = split_rows[0]
        out.stored(1, int(offs[p]), int(offs[q]))

    out.line(c(f"start: point 0, contour {cl.labels[cl.contour[0]]!r}" if cl.contour[0] >= 0
               else "start: via point"))
    h = opts.clearance_mm
    if h > 0:
        out.row(0, pose(0, h), np.nan, c("approach from clearance"))
        out.line("G93")
        rapid_block(pose(0), h / rapid_s, "")
    else:
        out.points(0, np.zeros(1, dtype=np.int64), np.nan)
        out.line("G93")
    laser = cl.contour[0] >= 0
    if laser:
        laser_on()
    n = cl.n
    # Runs of cutting segments, and the rapid moves between them.
    starts = np.flatnonzero(kind[1:] != CUT) + 1
    p = 1
    rc = res.reconf
    rc_at = {int(pt): k for k, pt in enumerate(rc.point)}

    def reconfigure(pt):
        """The segment into point pt, ending in the pose before (as linearised, if it was split);
        laser off, retract, re-pose about the retracted tip, approach, laser on (SPEC 9)."""
        k = rc_at[pt]
        ks = split_of(pt)
        if ks >= 0:
            rows = lin.blocks_of(ks)
            out.rows(1, rows[:, 1:6] * scale, 60.0 / rows[:, 6])
        else:
            xyz0 = cl.xyz[pt] if tcp else (rc.X[k], rc.Y[k], rc.Z[k])
            out.row(1, [*xyz0, bd * rc.B[k], cd * rc.C[k]], 60.0 / (res.time[pt] - rc.time[k]), None)
        out.line(opts.laser_off)
        out.line(c(f"reconfigure at point {pt}: laser off, retract {m.reconfigure_mm:g} mm, B to 0, C "
                   f"{cd * rc.C[k]:.5f} to {wc[pt]:.5f}, B to {wb[pt]:.5f} about the retracted tip, approach"))
        # joint mode: each turn split so that the retracted tip stays within the tip tolerance;
        # tcp mode: the controller holds the tip, one block a turn
        poses, times, what = repose_blocks(*cl.xyz[pt], *axis[pt], rc.b[k], rc.c[k], np.radians(res.B[pt]),
                                           np.radians(res.C[pt]), m.reconfigure_mm, m.l1_mm, m.l2_mm,
                                           m.rapid_si, m.k_dl_si, math.inf if tcp else opts.tip_tol_mm)
        if tcp:
            poses[:, :3] = cl.xyz[pt] + m.reconfigure_mm * axis[pt]
            poses[-1, :3] = cl.xyz[pt]
        poses[:, 3] *= bd
        poses[:, 4] *= cd
        # every block says so: verify matches blocks whose comment holds "retract" or "approach"
        # to no CL point
        for pose_k, t, label in zip(poses, times, what):
            note = label if label in ("retract", "approach") else f"retracted, {label}"
            out.row(1, pose_k, 60.0 / t, c(f"reconfigure: {note}"))
        out.line(c(f"reconfigure at point {pt}: done, laser on"))
        laser_on()

    for q in list(starts) + [n]:
        if q > p:   # cutting blocks p .. q-1, a reconfiguration at some of them
            for pt in [pt for pt in rc_at if p <= pt < q] if rc_at else ():
                cutting(p, pt)
                reconfigure(pt)
                p = pt + 1
            cutting(p, q)
        if q == n:
            break
        # A rapid move into point q (laser off; retract / approach around contours).
        if laser:
            out.line(opts.laser_off)
            laser = False
        prev = q - 1
        if r > 0 and cl.contour[prev] >= 0:
            rapid_block(pose(prev, r), r / rapid_s, "retract")
        t = res.time[q] - (res.plan.extra_time[nop[q]] if r > 0 else 0.0)
        approach = r > 0 and cl.contour[q] >= 0
        if t > 0:
            if approach:
                rapid_block(pose(q, r), t, "approach start")
            else:
                rapid_block(pose(q), t, "")
        if approach:
            rapid_block(pose(q), r / rapid_s, "")
        if cl.contour[q] >= 0:
            out.line(c(f"contour {cl.labels[cl.contour[q]]!r}"))
            laser_on()
            laser = True
        p = q + 1
    if laser:
        out.line(opts.laser_off)
    if h > 0:
        rapid_block(pose(n - 1, h), h / rapid_s, "retract to clearance")
    if opts.park is not None:
        park = np.asarray(opts.park, dtype=float)
        out.row(0, park, np.nan, c("retract: park"))
    if tcp:
        offs = (opts.tcp_off,) if opts.tcp_off is not None else dialect.tcp_off
        for text in offs:
            out.line(text)
    for text in (*dialect.postamble, *dialect.end):
        out.line(text)
    return out


def _number(lines: list[bytes], dialect: Dialect) -> list[bytes]:
    """``N10``, ``N20``, ... before every line but comments and the start/end lines."""
    skip = {t.encode() for t in (*dialect.start, *dialect.end)}
    opener = dialect.comment_open.encode()
    numbered = []
    k = 10
    for line in lines:
        if line in skip or line.startswith(opener):
            numbered.append(line)
        else:
            numbered.append(b"N%d %s" % (k, line))
            k += 10
    return numbered

