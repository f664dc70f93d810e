"""Reading NC programs (G-code) back for ``laserpose verify`` (SPEC 6, 8).

:func:`parse_nc` reads the programs laserpose writes (all three dialects) and
any program of straight ``G0``/``G1`` moves in ``X Y Z B C``, and returns one
row per motion block: source line, motion, feed mode, feed, end pose, laser
state and the retract/approach marker (:class:`NCProgram`).

What is understood
------------------
* Words: ``G M X Y Z B C F N P S O Q H``, upper or lower case; white space may
  stand anywhere inside a word (``X 1.5``, ``X- 1 .5``, as LinuxCNC, which
  strips white space). Numbers are ``[+-]digits[.digits]``; an exponent is
  not G-code (``X1e5`` is refused: ``E`` is no word here).
* Comments ``( ... )`` (not nested, closed on the same line) and ``;`` to the
  end of the line. A comment containing ``retract`` or ``approach`` (any case)
  marks the motion block of its line: laserpose writes these markers on its
  retract and approach-start blocks, which match no CL point.
* ``N`` block numbers (first word of the line), ``%`` lines (a ``%`` after
  the program has begun, or a second one, ends it), ``O1000`` program-number
  lines (alone on their line), ``M2``/``M30`` end the program: nothing after
  the line of the end is read.
* ``G0``, ``G1``: straight moves, modal; a line with an axis word is one
  motion block. ``G80`` cancels the motion mode (axis words are then an
  error). Each axis is modal: a word not given keeps its value; before the
  first word of an axis its value is unknown (NaN), which
  :func:`laserpose.nc.verify.verify_program` reports if a block is used.
* ``G93`` (inverse time: every ``G1`` needs its own ``F``, the block takes
  ``60/F`` s) and ``G94`` (units per minute, the default). As in LinuxCNC,
  programming ``G93`` or ``G94`` resets the modal feed to 0, so a ``G94``
  ``G1`` needs an ``F`` after it. ``F`` words are modal in ``G94``.
* ``G20`` inches are **converted**: X, Y, Z are returned in mm; ``F`` is kept
  as written and :attr:`NCProgram.inch` marks the blocks whose G94 feed is in
  inch/min (the verifier scales it). ``G21`` mm is the default. Sinumerik's
  ``G70``/``G71``/``G700``/``G710`` are the same (dialects ``sinumerik`` and
  ``auto``).
* ``G90`` absolute only: ``G91`` (incremental) is refused, naming the line.
* ``G4``/``G04`` dwell, not a motion block: LinuxCNC ``G4 P<seconds>``,
  ISO/Fanuc ``G04 P<milliseconds>`` or ``G04 X<seconds>``, Sinumerik
  ``G4 F<seconds>`` (that F is no feed). The ``dialect`` argument chooses;
  with ``"auto"`` (default) ``P`` counts as seconds and, without ``P``, ``F``
  as Sinumerik seconds. The raw letter and value are kept as well.
* Tool-centre point control (SPEC 9 ``tcp``), accepted and ignored (``verify`` is told the
  program's mode): ISO's ``G43.4 H<n>`` (``H`` only with it; ``G49`` ends it) in dialects ``iso``
  and ``auto``; Sinumerik's ``TRAORI``, ``ORIAXES`` and ``TRAFOOF``, each alone on its line (an
  ``N`` word before it, a ``;`` comment after it), in ``sinumerik`` and ``auto``; in another
  dialect such a line is refused, naming it.
* Accepted and ignored: ``G17 G18 G19 G40 G49 G54 G61 G61.1 G64 (P Q)
  G90.1 G91.1 G98 G99``; ISO adds ``G15 G50 G50.1 G67 G69``; Sinumerik
  ``G9 G60 G500 G601 G602 G603 G641 G642 G643 G644 G645``. ``S`` (laser
  power) is ignored.
* ``M`` codes: any non-negative integer code is accepted; the laser-on and
  laser-off codes (parameters, default ``M3``/``M5``) switch the laser state;
  they act before the motion of their line (RS274 order of execution). All
  M codes are kept (:attr:`NCProgram.m_line`, :attr:`NCProgram.m_code`) so the
  laser state can be recomputed for other codes (:meth:`NCProgram.laser_for`).

Anything else -- an unknown G code, arcs, a letter with no meaning here, two
words of one letter or two G codes of one modal group in a block, ``P``
without ``G4``/``G64``, a ``G1`` without a feed -- is an :class:`InputError`
naming ``file:line:column`` and the word; a malformed number likewise.

Implementation
--------------
Three modules: the tokenizer (:mod:`laserpose.nc.lexer`), this interpreter, and the messages
(:mod:`laserpose.nc.messages`: the plain-Python line scanner and the wording of every error).
The interpreter (:func:`_interpret`) runs named steps in order, each adding what it finds wrong to
one error list: the words by letter (:func:`_words`), where the unmodal words stand
(:func:`_check_word_places`), the G words' modal groups (:func:`_g_words`), the M codes
(:func:`_m_words`, :func:`_check_p_q_h`), the dwells (:func:`_dwells`), the feed words
(:func:`_feed_words`), the motion blocks (:func:`_motion_blocks`), their motion and feed modes
(:func:`_block_modes`) and poses (:func:`_fill_pose`); then the laser state, the path control and
the tool-centre point switches (:func:`_tcp_switches`).
A numba kernel tokenises the UTF-8 bytes into flat arrays (line, value and
position in the line of every word, grouped by letter, each group in text
order; comment markers and word counts per line), in chunks of lines on all cores; numpy checks the words,
vectorized (kernels for the checks over the words of every block: G codes, repeated letters), and
kernels derive the per-block state in one merge pass over the ascending block lines and the G and F
words (last setting at or before each block), and the poses by forward fill of the axes, writing
straight into the result arrays. When
the kernel or a check flags a
line, the plain-Python line scanner :func:`scan_line` re-reads that line to
build the precise message. Numbers with more than 15-16 significant digits or
more than 22 decimals leave the kernel's exact fast path and are converted by
``float()``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import prange

from laserpose.core.jit import njit
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.errors import InputError
from laserpose.machine.schema import READ_DIALECTS
from laserpose.nc.lexer import (  # noqa: F401  (SINUMERIK_COMMANDS, lex_bytes, ...: the reader's names too)
    ERR_NONE, SINUMERIK_COMMANDS, SLOW, _SINUMERIK_LINE, _lex, _lex_kernel, _slow_number, _without_lines, lex_bytes,
    read_slow_numbers,
)
from laserpose.nc.messages import (  # noqa: F401  (MARKERS, LexError, scan_line: the reader's names too)
    LexError, MARKERS, _ANY_AXIS, _AXES, _DWELL_WANT, _Errors, _G0, _G1, _G4, _G43, _G64, _G80, _G90, _G91,
    _G93, _G94, _G95, _G_ARC, _G_IGNORE, _G_IN, _G_MM, _G_UNKNOWN, _bad_letter_message, _g_message,
    _line_bytes, _num, _raise_first, _raise_unread, scan_line,
)

#: How a program may be read: as one of the dialects written, or ``auto`` (any of them).
DIALECTS = READ_DIALECTS
INCH_MM = 25.4


# ---------------------------------------------------------------------------
# the program
# ---------------------------------------------------------------------------


@dataclass
class NCProgram:
    """The motion blocks of an NC program, in order (one row per block).

    Attributes
    ----------
    path : str
        Source file, for messages.
    line : ndarray of int64, shape (m,)
        1-based source line of each motion block.
    motion : ndarray of int8, shape (m,)
        0 for ``G0``, 1 for ``G1``.
    feed_mode : ndarray of int16, shape (m,)
        93 (inverse time) or 94 (units per minute).
    feed : ndarray of float64, shape (m,)
        The F in effect, as written: 1/min in G93 (the block's own F),
        units/min in G94 (mm/min, inch/min where ``inch``; deg/min for a
        rotary-only move). For G0 blocks the modal F, unused (NaN or 0 if
        none).
    pose : ndarray of float64, shape (m, 5)
        End pose X, Y, Z (mm, inches converted), B, C (degrees); NaN where the
        axis has had no value yet.
    laser : ndarray of bool, shape (m,)
        Laser on during the move (with the codes ``laser_on``/``laser_off``).
    marker : ndarray of bool, shape (m,)
        The block's line has a comment with ``retract`` or ``approach``.
    inch : ndarray of bool, shape (m,)
        G20 in effect (the G94 feed is in inch/min).
    dwell_line : ndarray of int64
        1-based line of each dwell (``G4``).
    dwell_letter : list of str
        The word that gave the dwell time (``P``, ``X`` or ``F``).
    dwell_value : ndarray of float64
        The dwell word's value as written.
    dwell_s : ndarray of float64
        The dwell in seconds, by the dialect.
    m_line, m_code : ndarray of int64
        Every M code (1-based line, code), in order.
    path_line : ndarray of int64
        1-based line of each path-control word (``G61``, ``G61.1``, ``G64``; Sinumerik ``G60``,
        ``G64``, ``G641``-``G645``), in order.
    path_tol : ndarray of float64
        Its blend tolerance: the ``G64 P`` value (mm), 0 for a ``G64`` without P (blend with no
        bound), -1 for exact path (``G61``), -2 for exact stop (``G61.1``, Sinumerik ``G60``).
        Read by the planner models (SPEC 11).
    n_lines : int
        Lines read (up to the program end).
    end_line : int
        1-based line of ``M2``/``M30`` or the closing ``%``; 0 if none.
    dialect : str
    laser_on, laser_off : str
        The codes the ``laser`` column was computed with.
    tcp_line, tcp_on, tcp_word
        Switches of tool-centre point control, in line order: 1-based line, on (``G43.4``,
        ``TRAORI``, ``TRAORI(n)``) or off (``G49``, ``TRAFOOF``), the word as written. (A machine's
        own M-code switches are among ``m_code``.)
    g64_line, g64_p
        Every ``G64``: 1-based line and its P word (NaN for a bare ``G64``).
    s_line, s_value
        Every S word: 1-based line and value.
    """

    path: str
    line: np.ndarray
    motion: np.ndarray
    feed_mode: np.ndarray
    feed: np.ndarray
    pose: np.ndarray
    laser: np.ndarray
    marker: np.ndarray
    inch: np.ndarray
    dwell_line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    dwell_letter: list = field(default_factory=list)
    dwell_value: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dwell_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    m_line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    m_code: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    path_line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    path_tol: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_lines: int = 0
    end_line: int = 0
    dialect: str = "auto"
    laser_on: str = "M3"
    laser_off: str = "M5"
    tcp_line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    tcp_on: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    tcp_word: list = field(default_factory=list)
    g64_line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    g64_p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    s_line: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    s_value: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_blocks(self) -> int:
        """Number of motion blocks."""
        return len(self.line)

    @property
    def dwell_time_s(self) -> float:
        """Sum of all dwells, s."""
        return float(np.sum(self.dwell_s))

    def laser_for(self, laser_on: str, laser_off: str) -> np.ndarray:
        """Laser state of every block for other laser codes.

        Parameters
        ----------
        laser_on, laser_off : str
            M codes such as ``"M3"`` and ``"M5"``.

        Returns
        -------
        ndarray of bool, shape (m,)
        """
        on, off = m_code_number(laser_on, "laser-on"), m_code_number(laser_off, "laser-off")
        if (laser_on, laser_off) == (self.laser_on, self.laser_off):
            return self.laser
        return _laser_state(self.m_line - 1, self.m_code, on, off, self.line - 1)


def m_code_number(code: str, what: str = "laser") -> int:
    """The number of an M code written as ``"M3"`` (the first M word of the text).

    Raises
    ------
    InputError
        If the text holds no M word with a non-negative integer number.
    """
    try:
        tokens, _, _ = scan_line(str(code))
    except LexError:
        tokens = []
    for letter, value, _, _ in tokens:
        if letter == "M" and value >= 0 and value == int(value):
            return int(value)
    raise InputError(f"{what} code {code!r} is not an M code such as 'M3'", key=f"nc.{what.replace('-', '_')}")


def _laser_state(m_line0, m_code, on, off, query0):
    """Laser state at 0-based lines ``query0`` from M events (on/off act on their own line)."""
    ev = (m_code == on) | (m_code == off)
    return _modal_at(m_line0[ev], m_code[ev] == on, query0, False, np.bool_)


@njit(cache=True)
def _modal_fill(set_lines, set_vals, query, out):
    """``out[i]`` = the last ``set_vals[k]`` with ``set_lines[k] <= query[i]``, else left as it is.

    One merge pass; ``query`` must be ascending: returns False (``out``
    unfinished) at the first query below the one before.
    """
    k = 0
    ns = set_lines.shape[0]
    for i in range(query.shape[0]):
        q = query[i]
        if i and q < query[i - 1]:
            return False
        while k < ns and set_lines[k] <= q:
            k += 1
        if k:
            out[i] = set_vals[k - 1]
    return True


def _modal_at(set_lines, set_vals, query, initial, dtype=None):
    """Value of a modal state at each query line: the last setting at or before it.

    Parameters
    ----------
    set_lines : ndarray of int
        Lines of the settings, ascending (ties: the later one wins).
    set_vals : array_like
        The value set on each.
    query : ndarray of int
        Lines asked for; a merge pass when ascending (the blocks), else a binary search.
    initial : scalar
        The value before the first setting.
    dtype : numpy dtype, optional
        Of the result (default: of ``set_vals`` and ``initial`` together).

    Returns
    -------
    ndarray, shape (len(query),)
    """
    vals = np.asarray(set_vals)
    if dtype is None:
        dtype = np.result_type(vals.dtype, np.asarray(initial).dtype)
    query = np.asarray(query)
    out = np.full(len(query), initial, dtype=dtype)
    if len(vals) == 0 or len(query) == 0:
        return out
    lines = np.ascontiguousarray(set_lines, np.int64 if np.asarray(set_lines).dtype != np.int32 else np.int32)
    if _modal_fill(lines, np.ascontiguousarray(vals.astype(dtype, copy=False)), query, out):
        return out
    k = np.searchsorted(set_lines, query, side="right") - 1
    return np.where(k >= 0, vals[np.maximum(k, 0)], initial).astype(dtype, copy=False)


@njit(cache=True)
def _block_lines(n_lines, ax_lines):
    """Ascending 0-based lines holding an axis word (the motion blocks), from the five axes' lines."""
    has = np.zeros(n_lines, np.bool_)
    for lines in ax_lines:
        for k in range(lines.shape[0]):
            has[lines[k]] = True
    m = 0
    for i in range(n_lines):
        m += has[i]
    out = np.empty(m, np.int64)
    m = 0
    for i in range(n_lines):
        if has[i]:
            out[m] = i
            m += 1
    return out


@njit(cache=True, inline="always")
def _axis_start(bl, lines, vals, inch, conv, lo):
    """Where one axis' words stand at block ``lo``: its next word and its value (NaN before the first;
    in mm where ``conv`` and its block is in G20)."""
    k = np.searchsorted(lines, bl[lo])
    if k == 0:
        return k, np.nan
    v = vals[k - 1]
    return k, v * INCH_MM if (conv and inch[np.searchsorted(bl, lines[k - 1])]) else v


@njit(cache=True, inline="always")
def _axis_fill(bl, lines, vals, inch, conv, pose, c, k, cur, lo, hi):
    """Column ``c`` of ``pose`` over blocks ``lo:hi``, from the axis' next word ``k`` and its value
    ``cur``; returns both as they are after ``hi``."""
    n = lines.shape[0]
    for b in range(lo, hi):
        if k < n and lines[k] == bl[b]:
            v = vals[k]
            cur = v * INCH_MM if (conv and inch[b]) else v
            k += 1
        pose[b, c] = cur
    return k, cur


_POSE_RUN = 2048    # blocks per run of one axis (the run's rows stay in cache for the next axis)


@njit(cache=True)
def _fill_pose_range(lo, hi, bl, xl, yl, zl, bl_, cl, xv, yv, zv, bv, cv, inch, pose):
    """Blocks ``lo:hi`` of :func:`_fill_pose` (its arguments, the axes apart); returns its
    ``repeat`` row of that chunk. (One chunk's work: a function of its own, so the parallel kernel
    around it stays small, which is what numba's parallel compile grows with.)"""
    kx, x = _axis_start(bl, xl, xv, inch, True, lo)
    ky, y = _axis_start(bl, yl, yv, inch, True, lo)
    kz, z = _axis_start(bl, zl, zv, inch, True, lo)
    kb, b_ = _axis_start(bl, bl_, bv, inch, False, lo)
    kc, c_ = _axis_start(bl, cl, cv, inch, False, lo)
    for s in range(lo, hi, _POSE_RUN):
        e = min(hi, s + _POSE_RUN)
        kx, x = _axis_fill(bl, xl, xv, inch, True, pose, 0, kx, x, s, e)
        ky, y = _axis_fill(bl, yl, yv, inch, True, pose, 1, ky, y, s, e)
        kz, z = _axis_fill(bl, zl, zv, inch, True, pose, 2, kz, z, s, e)
        kb, b_ = _axis_fill(bl, bl_, bv, inch, False, pose, 3, kb, b_, s, e)
        kc, c_ = _axis_fill(bl, cl, cv, inch, False, pose, 4, kc, c_, s, e)
    last = bl[hi - 1]   # every word up to the chunk's last line read: one a block
    r0 = kx != np.searchsorted(xl, last, side="right")
    r1 = ky != np.searchsorted(yl, last, side="right")
    r2 = kz != np.searchsorted(zl, last, side="right")
    r3 = kb != np.searchsorted(bl_, last, side="right")
    r4 = kc != np.searchsorted(cl, last, side="right")
    return r0, r1, r2, r3, r4


@njit(cache=True, parallel=True)
def _fill_pose(bl, ax_lines, ax_vals, inch, pose, repeat):
    """The end pose of every block: each axis' last word at or before it (NaN before the first).

    ``ax_lines``/``ax_vals``: per axis X Y Z B C, the 0-based lines (ascending,
    each a line of ``bl``) and values of its words; X, Y, Z words under G20
    (``inch`` of their block) are converted to mm. In chunks of blocks on all cores, each
    chunk starting from the words before it (a binary search per axis), and in each chunk one
    axis at a time over runs of blocks. ``repeat[q, c]``: chunk ``q`` holds two words of axis
    ``c`` on one line (a word it did not read; the pose is then not known).
    """
    m = bl.shape[0]
    xl, yl, zl, bl_, cl = ax_lines
    xv, yv, zv, bv, cv = ax_vals
    for q in prange(CHUNKS):
        lo, hi = chunk(q, 0, m)
        if lo >= hi:
            continue
        repeat[q, 0], repeat[q, 1], repeat[q, 2], repeat[q, 3], repeat[q, 4] = _fill_pose_range(
            lo, hi, bl, xl, yl, zl, bl_, cl, xv, yv, zv, bv, cv, inch, pose)


# G-code table: code*10 -> category (laserpose.nc.messages), modal group.
_NG = 10000


def _gtable(dialect: str):
    cat = np.zeros(_NG, np.int8)
    grp = np.zeros(_NG, np.int8)

    def put(codes, c, g):
        for code in codes:
            k = int(round(code * 10))
            cat[k] = c
            grp[k] = g

    put([0], _G0, 1)
    put([1], _G1, 1)
    put([80], _G80, 1)
    put([2, 3], _G_ARC, 1)
    put([4], _G4, 0)
    put([17, 18, 19, 17.1, 18.1, 19.1], _G_IGNORE, 2)
    put([90], _G90, 3)
    put([91], _G91, 3)
    put([90.1, 91.1], _G_IGNORE, 4)
    put([93], _G93, 5)
    put([94], _G94, 5)
    put([95], _G95, 5)
    put([20], _G_IN, 6)
    put([21], _G_MM, 6)
    put([40], _G_IGNORE, 7)
    put([49], _G_IGNORE, 8)
    put([98, 99], _G_IGNORE, 10)
    put([54], _G_IGNORE, 12)
    put([61, 61.1], _G_IGNORE, 13)
    put([64], _G64, 13)
    if dialect in ("iso", "auto"):
        put([43.4], _G43, 8)     # tool-centre point control on (Fanuc), with H; G49 off (SPEC 9 tcp)
        put([15], _G_IGNORE, 17)
        put([50], _G_IGNORE, 11)
        put([50.1], _G_IGNORE, 22)
        put([67], _G_IGNORE, 14)
        put([69], _G_IGNORE, 16)
    if dialect in ("sinumerik", "auto"):
        put([70, 700], _G_IN, 6)
        put([71, 710], _G_MM, 6)
        put([9], _G_IGNORE, 20)
        put([60], _G_IGNORE, 13)
        put([500], _G_IGNORE, 12)
        put([601, 602, 603], _G_IGNORE, 21)
        put([641, 642, 643, 644, 645], _G_IGNORE, 13)
    return cat, grp


_GTABLES = {d: _gtable(d) for d in DIALECTS}


@njit(cache=True)
def _g_classes(gl, gv, cat_t, grp_t):
    """Category and modal group of every G word (tables by code*10; a code off the tables is
    ``_G_UNKNOWN``, group ``grp_t[0]``).

    Returns ``gcat``, ``ggrp`` (int8), the first word of a refused category (unknown, G91, an arc,
    G95; -1 if none) and whether a line holds two G codes of one modal group (the words of a line
    stand together, ``gl`` ascending).
    """
    n = gv.shape[0]
    gcat = np.empty(n, np.int8)
    ggrp = np.empty(n, np.int8)
    bad = -1
    dup = False
    seen = 0    # bit g: group g on this line
    for k in range(n):
        x = gv[k] * 10.0
        g10 = np.rint(x)
        if abs(x - g10) < 1e-6 and g10 >= 0 and g10 < _NG:
            code = int(g10)
            c = int(cat_t[code])
        else:
            code = 0
            c = _G_UNKNOWN
        g = int(grp_t[code])
        gcat[k] = c
        ggrp[k] = g
        if bad < 0 and (c == _G_UNKNOWN or c == _G91 or c == _G_ARC or c == _G95):
            bad = k
        if k == 0 or gl[k] != gl[k - 1]:
            seen = 0
        elif (seen >> g) & 1:
            dup = True
        seen |= 1 << g
    return gcat, ggrp, bad, dup


@njit(cache=True)
def _block_state(bl, gl, gcat, f_lines, f_vals, motion, feed_mode, inch, feed):
    """The modal state of every block, in one merge pass over the ascending block lines ``bl``, the
    G words (lines ``gl``, categories ``gcat``) and the F words: motion (0 for G0, 1 for G1, -1 after
    G80, -2 before any), feed mode (93 or 94, default 94), G20 (default off) and F (NaN before any;
    each G93/G94 resets it to 0 as LinuxCNC does, an F on the same line wins).

    Returns the first block (-1 if none) with: no motion mode; G80 in effect; G1 in G93 without an F
    on its line; G1 in G93 with F0; G1 in G94 with a zero or no feed; then whether two F words
    read stand on one line, and how many were read (those up to the last block).
    """
    ng = gl.shape[0]
    nf = f_lines.shape[0]
    i = 0
    j = 0
    mo = -2
    fm = 94
    inc = False
    cur = np.nan
    no_mode = -1
    g80 = -1
    no_f = -1
    f0 = -1
    no_feed = -1
    f_repeat = False
    for b in range(bl.shape[0]):
        q = bl[b]
        while True:
            r = gl[i] if i < ng else q + 1
            f = f_lines[j] if j < nf else q + 1
            if r > q and f > q:
                break
            if r <= f:        # the G words of a line first, so that its F wins over a reset
                c = gcat[i]
                if c == _G0:
                    mo = 0
                elif c == _G1:
                    mo = 1
                elif c == _G80:
                    mo = -1
                elif c == _G93 or c == _G94:
                    fm = 93 if c == _G93 else 94
                    cur = 0.0
                elif c == _G_IN:
                    inc = True
                elif c == _G_MM:
                    inc = False
                i += 1
            else:
                cur = f_vals[j]
                f_repeat |= j > 0 and f_lines[j - 1] == f
                j += 1
        motion[b] = mo
        feed_mode[b] = fm
        inch[b] = inc
        feed[b] = cur
        if mo == 1:
            if fm == 93:
                if not (j > 0 and f_lines[j - 1] == q):
                    if no_f < 0:
                        no_f = b
                elif cur == 0 and f0 < 0:
                    f0 = b
            elif (cur == 0 or np.isnan(cur)) and no_feed < 0:
                no_feed = b
        elif mo == -2:
            if no_mode < 0:
                no_mode = b
        elif mo == -1 and g80 < 0:
            g80 = b
    return no_mode, g80, no_f, f0, no_feed, f_repeat, j


@njit(cache=True)
def _first_repeat(lines):
    """First ``k`` with ``lines[k] == lines[k - 1]`` (two words of a letter on one line), else -1."""
    for k in range(1, lines.shape[0]):
        if lines[k] == lines[k - 1]:
            return k
    return -1


_LETTERS = "GMXYZBCFNPSOQH"
_ALLOWED = np.zeros(128, bool)
for _ch in _LETTERS:
    _ALLOWED[ord(_ch)] = True


def parse_nc(text: str | bytes | np.ndarray, path: str, *, dialect: str = "auto", laser_on: str = "M3",
             laser_off: str = "M5", tcp_lines: tuple[str, ...] = ()) -> NCProgram:
    """Parse an NC program into its motion blocks.

    Parameters
    ----------
    text : str, bytes or ndarray of uint8
        The program; bytes are UTF-8 (what laserpose writes: read as they
        are, without a decoded copy; non-ASCII bytes are decoded once to check
        them, raising ``UnicodeDecodeError`` if they are no UTF-8).
    path : str
        File name for messages.
    dialect : {"auto", "linuxcnc", "iso", "sinumerik"}, optional
        How ``G4`` dwell words are read and which controller-specific G codes
        are accepted (see the module notes). Default ``"auto"``.
    laser_on, laser_off : str, optional
        The M codes that switch the laser (default ``"M3"``, ``"M5"``).
    tcp_lines : tuple of str, optional
        Unused (a machine's own tool-centre point lines are forms the reader knows: ISO's
        ``G43.4 H<n>`` and ``G49``, Sinumerik's ``TRAORI(<n>)``, an M code; kept for callers).

    Returns
    -------
    NCProgram

    Raises
    ------
    InputError
        ``path:line:column: message`` for the first line the program cannot
        be read at (malformed number, unknown word or G code, G91, a G1 with
        no feed, ...).

    Examples
    --------
    >>> p = parse_nc("G21 G90\\nG0 X1 Y2 Z3 B4 C5\\nG93 G1 X2 F60 (cut)\\nM2\\n", "a.ngc")
    >>> p.line.tolist(), p.motion.tolist(), p.pose[1].tolist()
    ([2, 3], [0, 1], [2.0, 2.0, 3.0, 4.0, 5.0])
    """
    if dialect not in DIALECTS:
        raise ValueError(f"dialect must be one of {DIALECTS}, got {dialect!r}")
    on_code = m_code_number(laser_on, "laser-on")
    off_code = m_code_number(laser_off, "laser-off")
    if on_code == off_code:
        raise InputError(f"laser-on and laser-off codes are the same ({laser_on!r})", key="nc.laser_off")
    # The kernel reads bytes as they are (laserpose's own uint8 program buffer in place); decoding
    # is only needed to check UTF-8 (non-ASCII text, which the kernel sees) and, on an error, for
    # the message (its line is taken from the bytes where they are ASCII).
    if isinstance(text, np.ndarray):
        buf = np.ascontiguousarray(text, dtype=np.uint8).reshape(-1)
    elif isinstance(text, (bytes, bytearray)):
        text = bytes(text)
        buf = np.frombuffer(text, dtype=np.uint8)
    else:
        buf = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    try:
        return _read(text, path, buf, dialect, on_code, off_code, laser_on, laser_off)
    except InputError as exc:
        # A Sinumerik tool-centre point line (TRAORI, TRAORI(2), ORIAXES, TRAFOOF), which the reader
        # refuses: all of them are read as switches that move nothing (their lines recorded), and the
        # text again. Only then: a program without one pays nothing. No other line is ever blanked
        # (issue 23: a machine's tcp_on = "G91" was, and verify passed the program).
        if (dialect not in ("sinumerik", "auto") or exc.line is None
                or _SINUMERIK_LINE.fullmatch(_line_bytes(text, exc.line - 1)) is None):
            raise
    raw = text if isinstance(text, bytes) else buf.tobytes()
    without, events = _without_lines(raw, buf)
    return _read(text, path, without, dialect, on_code, off_code, laser_on, laser_off, events)


def _read(text, path, buf, dialect, on_code, off_code, laser_on, laser_off, events=None) -> NCProgram:
    """:func:`parse_nc` of the bytes ``buf`` (``text``: the program as given, for messages)."""
    lex, axes, slow, non_ascii = _lex(buf)
    if non_ascii and not isinstance(text, str):
        text = (text if isinstance(text, bytes) else buf.tobytes()).decode("utf-8")
    err_line, err_code = int(lex[-2]), int(lex[-1])
    if err_code != ERR_NONE:
        _raise_unread(text, path, err_line, dialect)
    return _interpret(text, path, buf, dialect, on_code, off_code, laser_on, laser_off, *lex[:-2], axes, slow,
                      events)


def tcp_lines(nc) -> tuple[str, ...]:
    """A machine's own tool-centre point lines (its ``[nc]`` table: ``tcp_on`` with ``{tool}``
    replaced by ``tool``, ``tcp_off``) as the NC post writes them."""
    return tuple(t for t in (nc.tcp_on.replace("{tool}", str(nc.tool)) if nc.tcp_on else None, nc.tcp_off) if t)


# ---------------------------------------------------------------------------
# the interpreter: the kernel's words -> the checks, the modal state, the blocks
# ---------------------------------------------------------------------------


def _interpret(text, path, buf, dialect, on_code, off_code, laser_on, laser_off, tl, tval, tpos,
               starts, counts, line_ntok, marker, lines_read, ended, axes, slow, events=None) -> NCProgram:
    """The modal state and motion blocks from the tokenizer kernel's arrays (vectorized numpy).

    Parameters
    ----------
    text, path, buf, dialect, on_code, off_code, laser_on, laser_off
        As :func:`_read` has them (``on_code``, ``off_code``: the laser codes' numbers).
    tl, tval, tpos, starts, counts, line_ntok, marker, lines_read, ended
        The kernel's arrays (:func:`laserpose.nc.lexer.lex_bytes`): the words by letter, the word
        count and the retract/approach marker of every line, the lines read and whether the
        program's end (``M2``/``M30``, ``%``) was among them.
    axes : ndarray of uint8
        Per line: it holds an axis word.
    slow : bool
        Some number left the kernel's fast path.
    events : tuple, optional
        Sinumerik's tool-centre point commands blanked before the kernel (0-based lines, words).

    Returns
    -------
    NCProgram

    Raises
    ------
    InputError
        Every check adds its first offending word to an error list; the earliest line (and on it
        the leftmost word) is raised once all have run.
    """
    errs = _Errors()
    nl = int(lines_read)
    w = _words(buf, tl, tval, tpos, starts, counts, slow, errs)
    # Two words of one letter in a block: X Y Z B C and F are seen by the block and pose passes
    # below, which read their lines anyway; their errors keep this place among the checks.
    repeat_order = len(errs.items) - 1
    _check_word_places(w, line_ntok, errs)
    gcat, ggrp = _g_words(w, dialect, errs)
    gl, gv = w.lin["G"], w.val["G"]
    dw_l, g64_l = gl[gcat == _G4], gl[gcat == _G64]
    is_dw, is_g64 = _line_mask(nl, dw_l), _line_mask(nl, g64_l)
    mcode = _m_words(w, on_code, off_code, errs)
    _check_p_q_h(w, nl, gcat, mcode, is_dw, is_g64, errs)
    f_dwell, x_dwell, (dwell_line, dwell_letter, dwell_value, dwell_s) = _dwells(w, nl, dialect, dw_l, is_dw, errs)
    f_l, f_v = _feed_words(w, f_dwell, errs)
    bl, ax_lines, ax_vals = _motion_blocks(w, nl, x_dwell, axes)
    motion, feed_mode, inch, feed, f_lines, f_repeat, f_read = _block_modes(bl, gl, gcat, f_l, f_v, errs)
    pose = np.empty((len(bl), 5))
    ax_repeat = np.zeros((CHUNKS, 5), np.bool_)
    _fill_pose(bl, ax_lines, ax_vals, inch, pose, ax_repeat)
    # (the dwell words are not in these passes; the F words after the last block neither)
    again = [*ax_repeat.any(axis=0), f_repeat or _first_repeat(f_lines[max(f_read - 1, 0):]) >= 0]
    again[0] |= bool(x_dwell.any())
    again[5] |= bool(f_dwell.any())
    for i, ch in enumerate("XYZBCF"):
        if again[i]:
            w.repeats(errs, ch, repeat_order + (i + 1) / 10)
    if errs.items:
        _raise_first(text, path, errs.items)

    laser = _laser_state(w.lin["M"], mcode, on_code, off_code, bl)
    path_line, path_tol = _path_control(gl, gv, ggrp, w.lin["P"], w.val["P"], inch, bl)
    t_l, t_on, t_w = _tcp_switches(gl, gv, gcat, events)
    return NCProgram(
        path=path, line=bl + 1, motion=motion, feed_mode=feed_mode, feed=feed,
        pose=pose, laser=np.asarray(laser, bool), marker=marker[bl].view(np.bool_), inch=inch,
        dwell_line=dwell_line, dwell_letter=dwell_letter, dwell_value=np.asarray(dwell_value, float),
        dwell_s=np.asarray(dwell_s, float), m_line=w.lin["M"].astype(np.int64) + 1, m_code=mcode,
        n_lines=nl, end_line=nl if ended else 0, dialect=dialect, laser_on=laser_on,
        laser_off=laser_off, path_line=path_line, path_tol=path_tol, tcp_line=t_l + 1, tcp_on=t_on, tcp_word=t_w,
        g64_line=np.asarray(g64_l, np.int64) + 1, g64_p=_g64_p(g64_l, w.lin["P"], w.val["P"]),
        s_line=np.asarray(w.lin["S"], np.int64) + 1, s_value=np.asarray(w.val["S"], float))


class _Words:
    """The words of a program by letter, as the tokenizer kernel grouped them (each letter's in text
    order): ``lin[ch]`` their 0-based lines, ``val[ch]`` their values, ``pos[ch]`` their places in the
    line (``N`` and ``O`` only), for the letters the reader knows (views of the kernel's arrays)."""

    def __init__(self, tl, tval, tpos, starts, counts):
        self._starts, self._counts = starts, counts
        self.lin = {ch: tl[self.group(ch)] for ch in _LETTERS}
        self.val = {ch: tval[self.group(ch)] for ch in _LETTERS}
        self.pos = {ch: tpos[self.group(ch)] for ch in "NO"}

    def group(self, ch: str) -> slice:
        """Where the words of letter ``ch`` stand in the kernel's arrays."""
        c = ord(ch)
        return slice(int(self._starts[c]), int(self._starts[c] + self._counts[c]))

    def repeats(self, errs: _Errors, ch: str, order: float | None = None) -> None:
        """Add the first block with two ``ch`` words to ``errs`` (at ``order`` among the checks)."""
        li = self.lin[ch]
        errs.at(_first_repeat(li), li, lambda k: f"more than one {ch} word in one block", lambda k: ch,
                lambda k: self.val[ch][k], order)


def _words(buf, tl, tval, tpos, starts, counts, slow, errs: _Errors) -> _Words:
    """The words by letter, their numbers read.

    Parameters
    ----------
    buf : ndarray of uint8
        The program's bytes.
    tl, tval, tpos, starts, counts : ndarray
        The kernel's words: line, value and place of each, grouped by letter (letter ``c``'s group
        starts at ``starts[c]``, ``counts[c]`` long). Numbers off the kernel's fast path are read
        into ``tval`` in place (:func:`laserpose.nc.lexer.read_slow_numbers`).
    slow : bool
        Some number left the kernel's fast path.
    errs : _Errors
        Gets a number out of range and the first word of each letter the reader does not know.

    Returns
    -------
    _Words
    """
    slow = np.flatnonzero(tpos & SLOW) if slow else ()
    if len(slow):
        k = read_slow_numbers(buf, tval, tpos, slow)
        if k >= 0:
            ch = chr(int(np.searchsorted(starts, k, side="right")) - 1)
            errs.add(tl[k], f"number out of range in {ch} word", ch)
    w = _Words(tl, tval, tpos, starts, counts)
    for c in np.flatnonzero(counts):
        ch = chr(c)
        if not _ALLOWED[c]:
            g = w.group(ch)
            errs.add(tl[g][0], _bad_letter_message(ch, tval[g][0]), ch, tval[g][0])
    return w


def _check_word_places(w: _Words, line_ntok, errs: _Errors) -> None:
    """Check where the words without a modal state stand.

    Parameters
    ----------
    w : _Words
    line_ntok : ndarray of int
        Words on each line.
    errs : _Errors
        Gets the first block with two ``N``, ``P``, ``S``, ``O``, ``Q`` or ``H`` words, an ``N`` that
        is not its line's first word, an ``O`` not alone on its line, a negative ``S``.
    """
    for ch in "NPSOQH":
        w.repeats(errs, ch)
    errs.first_of(w.pos["N"] != 0, w.lin["N"], lambda k: "block number N must be the first word of its line",
                  lambda k: "N")
    errs.first_of((w.pos["O"] != 0) | (line_ntok[w.lin["O"]] != 1), w.lin["O"],
                  lambda k: "program number O must stand alone on its line", lambda k: "O")
    errs.first_of(w.val["S"] < 0, w.lin["S"], lambda k: "negative S word", lambda k: "S")


def _g_words(w: _Words, dialect: str, errs: _Errors) -> tuple[np.ndarray, np.ndarray]:
    """The category and modal group of every G word, from the dialect's G table (by code*10).

    Parameters
    ----------
    w : _Words
    dialect : str
        Which table: the controller-specific codes it accepts.
    errs : _Errors
        Gets the first refused code (unknown, G91, an arc, G95) and the first block with two G codes
        of one modal group.

    Returns
    -------
    gcat, ggrp : ndarray of int8
        Per G word: its category (``laserpose.nc.messages``' ``_G*``) and its modal group.
    """
    gcat_t, ggrp_t = _GTABLES[dialect]
    gl, gv = w.lin["G"], w.val["G"]
    gcat, ggrp, g_bad, g_dup = _g_classes(gl, gv, gcat_t, ggrp_t)
    errs.at(g_bad, gl, lambda k: _g_message(gcat[k], gv[k], dialect), lambda k: "G", lambda k: gv[k])
    if g_dup:   # the word to name (rare: numpy)
        same = np.zeros(len(gl), bool)
        same[1:] = gl[1:] == gl[:-1]
        same[:-1] |= same[1:]
        sub = np.flatnonzero(same)
        if sub.size:
            key = gl[sub].astype(np.int64) * 64 + ggrp[sub]
            o = np.argsort(key, kind="stable")
            d = np.zeros(len(sub), bool)
            d[1:] = key[o][1:] == key[o][:-1]
            if d.any():
                bad = sub[o[d]]
                k = int(bad[np.argmin(gl[bad])])
                errs.add(gl[k], f"two G codes of one modal group in one block (G{_num(gv[k])})", "G", gv[k])
    return gcat, ggrp


def _m_words(w: _Words, on_code: int, off_code: int, errs: _Errors) -> np.ndarray:
    """The M codes.

    Parameters
    ----------
    w : _Words
    on_code, off_code : int
        The laser codes' numbers.
    errs : _Errors
        Gets the first M word that is no non-negative integer, and the first block with both laser
        codes.

    Returns
    -------
    ndarray of int64
        Per M word its code (-1 where refused).
    """
    ml_, mv = w.lin["M"], w.val["M"]
    mbad = ~((mv >= 0) & (mv == np.floor(mv)) & (mv < 2 ** 31))
    errs.first_of(mbad, ml_, lambda k: f"M word M{_num(mv[k])}: not an M code (a non-negative integer)",
                  lambda k: "M", lambda k: mv[k])
    mcode = np.where(mbad, -1, mv).astype(np.int64)
    is_laser = (mcode == on_code) | (mcode == off_code)
    ll = ml_[is_laser]
    if len(ll) > 1:
        d = np.zeros(len(ll), bool)
        d[1:] = ll[1:] == ll[:-1]
        errs.first_of(d, ll, lambda k: "laser on and off codes in one block", lambda k: "M")
    return mcode


def _check_p_q_h(w: _Words, nl: int, gcat, mcode, is_dw, is_g64, errs: _Errors) -> None:
    """Check that every ``P``, ``Q`` and ``H`` word has a code on its line to use it.

    Parameters
    ----------
    w : _Words
    nl : int
        Lines read.
    gcat : ndarray of int8
        Category of every G word (:func:`_g_words`).
    mcode : ndarray of int64
        Code of every M word (:func:`_m_words`).
    is_dw, is_g64 : ndarray of bool, shape (nl,)
        Lines with a ``G4``, with a ``G64``.
    errs : _Errors
        Gets the first ``P`` without G4, G64 or LinuxCNC's M62-M66, ``Q`` without G64, ``H`` without
        G43.4.
    """
    m_pins = np.isin(mcode, (62, 63, 64, 65, 66))
    p_ok = is_dw | is_g64 | _line_mask(nl, w.lin["M"][m_pins])
    errs.first_of(~p_ok[w.lin["P"]], w.lin["P"], lambda k: "P word without G4 (dwell) or G64 to use it",
                  lambda k: "P")
    errs.first_of(~is_g64[w.lin["Q"]], w.lin["Q"], lambda k: "Q word without G64 to use it", lambda k: "Q")
    errs.first_of(~_line_mask(nl, w.lin["G"][gcat == _G43])[w.lin["H"]], w.lin["H"],
                  lambda k: "H word without G43.4 (tool-centre point control) to use it", lambda k: "H")


def _dwells(w: _Words, nl: int, dialect: str, dw_l, is_dw, errs: _Errors):
    """The dwells (``G4``): which word gives the time depends on the dialect.

    Parameters
    ----------
    w : _Words
    nl : int
        Lines read.
    dialect : str
        ``P`` seconds (``linuxcnc``; ``auto``, where without P an ``F`` is Sinumerik's seconds), ``P``
        milliseconds or ``X`` seconds (``iso``), ``F`` seconds (``sinumerik``).
    dw_l : ndarray of int
        0-based lines of the G4 words.
    is_dw : ndarray of bool, shape (nl,)
        Lines with a G4.
    errs : _Errors
        Gets a Sinumerik G4 with P, a G4 without or with two dwell words, a negative dwell.

    Returns
    -------
    f_dwell : ndarray of bool
        Per F word: it is a dwell time, no feed.
    x_dwell : ndarray of bool
        Per X word: it is a dwell time, no axis word.
    dwell : tuple
        1-based lines, letters (list of str), values as written and seconds of the dwells.
    """
    fl, xl, pl = w.lin["F"], w.lin["X"], w.lin["P"]
    f_dwell = np.zeros(len(fl), bool)
    x_dwell = np.zeros(len(xl), bool)
    if not len(dw_l):
        return f_dwell, x_dwell, (np.zeros(0, np.int64), [], np.zeros(0), np.zeros(0))
    p_dw = is_dw[pl]
    if dialect == "sinumerik":
        f_dwell = is_dw[fl]
        if p_dw.any():
            errs.add(pl[np.argmax(p_dw)], "P word with G4: Sinumerik gives the dwell as G4 F<seconds>", "P")
    elif dialect == "auto":
        f_dwell = is_dw[fl] & ~_line_mask(nl, pl)[fl]
    elif dialect == "iso":
        x_dwell = is_dw[xl]
    parts = [(pl[p_dw], w.val["P"][p_dw], "P"), (fl[f_dwell], w.val["F"][f_dwell], "F"),
             (xl[x_dwell], w.val["X"][x_dwell], "X")]
    dline = np.concatenate([q[0] for q in parts])
    dval = np.concatenate([q[1] for q in parts])
    dlet = np.concatenate([np.full(len(q[0]), q[2], dtype="U1") for q in parts])
    o = np.argsort(dline, kind="stable")
    dline, dval, dlet = dline[o], dval[o], dlet[o]
    cnt = np.bincount(np.searchsorted(dw_l, dline), minlength=len(dw_l))
    errs.first_of(cnt == 0, dw_l, lambda k: f"G4 without a dwell time: write {_DWELL_WANT[dialect]}",
                  lambda k: "G", lambda k: 4.0)
    errs.first_of(cnt > 1, dw_l, lambda k: "G4 with two dwell words", lambda k: "G", lambda k: 4.0)
    errs.first_of(dval < 0, dline, lambda k: f"negative dwell time {dlet[k]}{_num(dval[k])}",
                  lambda k: str(dlet[k]), lambda k: dval[k])
    seconds = dval * np.where((dlet == "P") & (dialect == "iso"), 1e-3, 1.0)
    return f_dwell, x_dwell, (dline.astype(np.int64) + 1, [str(x) for x in dlet], dval, seconds)


def _feed_words(w: _Words, f_dwell, errs: _Errors) -> tuple[np.ndarray, np.ndarray]:
    """The feed words (the modal F): lines and values of the F words but Sinumerik-style dwell F
    (``f_dwell``); a negative feed to ``errs``."""
    fl = w.lin["F"]
    f_l, f_v = (fl[~f_dwell], w.val["F"][~f_dwell]) if f_dwell.any() else (fl, w.val["F"])
    errs.first_of(f_v < 0, f_l, lambda k: f"negative feed F{_num(f_v[k])}", lambda k: "F",
                  lambda k: f_v[k])
    return f_l, f_v


def _motion_blocks(w: _Words, nl: int, x_dwell, axes):
    """The motion blocks: the lines with an axis word (an ISO dwell's X is none).

    Parameters
    ----------
    w : _Words
    nl : int
        Lines read.
    x_dwell : ndarray of bool
        Per X word: a dwell time (:func:`_dwells`).
    axes : ndarray of uint8
        Per line: the kernel saw an axis word on it.

    Returns
    -------
    bl : ndarray of int64
        0-based lines of the blocks, ascending.
    ax_lines, ax_vals : tuple of ndarray
        Per axis X Y Z B C: 0-based lines (int32) and values (float64) of its words.
    """
    ax_l = {ch: w.lin[ch] for ch in _AXES}
    ax_v = {ch: w.val[ch] for ch in _AXES}
    if x_dwell.any():
        ax_l["X"], ax_v["X"] = w.lin["X"][~x_dwell], w.val["X"][~x_dwell]
    ax_lines = tuple(np.ascontiguousarray(ax_l[ch], np.int32) for ch in _AXES)
    bl = _block_lines(nl, ax_lines) if x_dwell.any() else np.flatnonzero(axes[:nl])
    return bl, ax_lines, tuple(np.ascontiguousarray(ax_v[ch], np.float64) for ch in _AXES)


def _block_modes(bl, gl, gcat, f_l, f_v, errs: _Errors):
    """Motion mode, feed mode, G20 and modal F of every block (:func:`_block_state`: each G93/G94
    resets F to 0, as LinuxCNC; an F on the same line wins).

    Parameters
    ----------
    bl : ndarray of int64
        0-based lines of the blocks, ascending.
    gl, gcat : ndarray
        Lines and categories of the G words.
    f_l, f_v : ndarray
        Lines and values of the feed words (:func:`_feed_words`).
    errs : _Errors
        Gets the first block with axis words and no motion mode or after G80, a G93 G1 without F or
        with F0, a G94 G1 with no feed.

    Returns
    -------
    motion, feed_mode, inch, feed : ndarray
        Per block, as :class:`NCProgram` has them.
    f_lines : ndarray of int32
        The feed words' lines.
    f_repeat : bool
        Two feed words read stand on one line.
    f_read : int
        Feed words read (those up to the last block).
    """
    m = len(bl)
    motion = np.empty(m, np.int8)
    feed_mode = np.empty(m, np.int16)
    inch = np.empty(m, np.bool_)
    feed = np.empty(m)
    f_lines = np.ascontiguousarray(f_l, np.int32)
    no_mode, g80, no_f, f0, no_feed, f_repeat, f_read = _block_state(
        bl, gl, gcat, f_lines, np.ascontiguousarray(f_v, np.float64), motion, feed_mode, inch, feed)
    errs.at(no_mode, bl, lambda k: "axis words with no motion mode: write G0 or G1 first", lambda k: _ANY_AXIS)
    errs.at(g80, bl, lambda k: "axis words after G80 (motion cancelled): write G0 or G1", lambda k: _ANY_AXIS)
    errs.at(no_f, bl,
            lambda k: "G1 in inverse-time mode (G93) without an F word: G93 needs F on every G1 block",
            lambda k: "G", lambda k: 1.0)
    errs.at(f0, bl, lambda k: "F0 in inverse-time mode (G93): the move would take forever", lambda k: "F")
    errs.at(no_feed, bl,
            lambda k: "G1 with zero feed rate: no F word since the program start or the last G93/G94",
            lambda k: "G", lambda k: 1.0)
    return motion, feed_mode, inch, feed, f_lines, f_repeat, f_read


def _tcp_switches(gl, gv, gcat, events) -> tuple[np.ndarray, np.ndarray, list]:
    """The switches of tool-centre point control, in line order: ``G43.4`` (on), ``G49`` (off) and
    Sinumerik's commands blanked before the kernel (``events``: 0-based lines, words; ``ORIAXES``
    switches nothing). Returns their 0-based lines (int64), on (bool) and words as written."""
    g_on, g_off = gcat == _G43, np.abs(gv - 49.0) < 1e-9
    t_l = [gl[g_on], gl[g_off]]
    t_on = [np.ones(int(g_on.sum()), bool), np.zeros(int(g_off.sum()), bool)]
    t_w = [f"G{_num(v)}" for v in gv[g_on]] + [f"G{_num(v)}" for v in gv[g_off]]
    if events is not None:
        keep = np.array([w != "ORIAXES" for w in events[1]], bool)
        t_l.append(events[0][keep])
        t_on.append(np.array([w.startswith("TRAORI") for w in events[1]], bool)[keep])
        t_w += [w for w in events[1] if w != "ORIAXES"]
    t_l = np.concatenate(t_l).astype(np.int64)
    o = np.argsort(t_l, kind="stable")
    return t_l[o], np.concatenate(t_on)[o], [t_w[k] for k in o]


def _g64_p(g64_l, pl, pv) -> np.ndarray:
    """The P word of every ``G64`` (0-based lines ``g64_l``; the P words' lines ``pl``, values
    ``pv``), NaN for a bare ``G64``."""
    g64_p = np.full(len(g64_l), np.nan)
    if len(g64_l) and len(pl):
        k = np.searchsorted(pl, g64_l)
        hit = (k < len(pl)) & (pl[np.minimum(k, len(pl) - 1)] == g64_l)
        g64_p[hit] = pv[k[hit]]
    return g64_p


def _path_control(gl, gv, ggrp, p_lines, p_vals, inch, bl) -> tuple[np.ndarray, np.ndarray]:
    """Lines and tolerances of the path-control words (modal group 13): see ``NCProgram``.

    A ``G64 P`` in G20 is converted to mm by the G20 state of the next motion block (the
    parser keeps the units per block only).
    """
    sel = np.flatnonzero(ggrp == 13)
    lines = np.asarray(gl[sel], np.int64)
    code = np.asarray(gv[sel], np.float64)
    tol = np.where(code == 61.0, -1.0, np.where(np.isin(code, (61.1, 60.0)), -2.0, 0.0))
    g64 = np.flatnonzero(code == 64.0)
    if len(g64) and len(p_lines):
        pl = np.asarray(p_lines, np.int64)
        k = np.searchsorted(pl, lines[g64])
        ok = (k < len(pl)) & (pl[np.minimum(k, len(pl) - 1)] == lines[g64])
        p = np.asarray(p_vals, np.float64)[np.minimum(k, len(pl) - 1)]
        if len(bl):
            nb = np.minimum(np.searchsorted(bl, lines[g64]), len(bl) - 1)
            p = np.where(inch[nb], p * 25.4, p)
        tol[g64] = np.where(ok, p, 0.0)
    return lines + 1, tol


def _line_mask(n_lines: int, lines) -> np.ndarray:
    out = np.zeros(n_lines, bool)
    out[lines] = True
    return out


def read_nc(path: str, *, dialect: str = "auto", laser_on: str = "M3", laser_off: str = "M5",
            tcp_lines: tuple[str, ...] = ()) -> NCProgram:
    """Read and parse an NC file (see :func:`parse_nc`).

    Raises
    ------
    InputError
        If the file is missing, unreadable or not UTF-8, or cannot be parsed.
    """
    from laserpose.io.files import read_text_file
    text = read_text_file(path, what="NC program")
    return parse_nc(text, path, dialect=dialect, laser_on=laser_on, laser_off=laser_off, tcp_lines=tcp_lines)
