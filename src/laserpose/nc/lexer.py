"""The numba tokenizer of NC programs (:mod:`laserpose.nc.parser` reads its arrays).

One kernel (:func:`_lex_kernel`, through :func:`lex_bytes`) tokenises the UTF-8 bytes of a
program into flat arrays: line, value and position in the line of every word, grouped by letter,
each group in text order; comment markers and word counts per line; in chunks of lines on all
cores. It flags the first malformed line with an error code; the plain-Python scanner of
:mod:`laserpose.nc.messages` re-reads that line for the message. Numbers with more than 15-16
significant digits or more than 22 decimals leave the kernel's exact fast path and are converted
by ``float()`` (:func:`_slow_number`, :func:`read_slow_numbers`).

Sinumerik's tool-centre point commands (``TRAORI``, ``ORIAXES``, ``TRAFOOF``), which the kernel
does not read, are found and blanked beforehand by :func:`_without_lines` when a program holds one.
"""

from __future__ import annotations

import re

import numpy as np
from numba import prange

from laserpose.core.jit import njit
from laserpose.core.parallel import CHUNKS, chunk


# ---------------------------------------------------------------------------
# the numba tokenizer
# ---------------------------------------------------------------------------

#: Kernel error codes (the Python scanner gives the message).
ERR_NONE, ERR_UNCLOSED, ERR_NESTED, ERR_NUMBER, ERR_CHAR, ERR_PERCENT = 0, 1, 2, 3, 4, 5
#: Flag in ``tok_pos`` of a number that left the kernel's exact fast path.
SLOW = 128

_POW10 = np.array([10.0 ** k for k in range(23)])   # exact doubles
_MANT_MAX = (2 ** 53 - 10) // 10                     # mant*10 + 9 stays below 2**53


@njit(cache=True)
def _has_marker(buf, a, b):
    """Whether buf[a:b] contains 'retract' or 'approach', in any case."""
    for i in range(a, b):
        c = buf[i] | 32
        if c == 114 and i + 7 <= b:  # r e t r a c t
            if ((buf[i + 1] | 32) == 101 and (buf[i + 2] | 32) == 116 and (buf[i + 3] | 32) == 114
                    and (buf[i + 4] | 32) == 97 and (buf[i + 5] | 32) == 99
                    and (buf[i + 6] | 32) == 116):
                return True
        elif c == 97 and i + 8 <= b:  # a p p r o a c h
            if ((buf[i + 1] | 32) == 112 and (buf[i + 2] | 32) == 112 and (buf[i + 3] | 32) == 114
                    and (buf[i + 4] | 32) == 111 and (buf[i + 5] | 32) == 97
                    and (buf[i + 6] | 32) == 99 and (buf[i + 7] | 32) == 104):
                return True
    return False


_COMMENT_START = np.zeros(256, np.uint8)   # ( and ;
_COMMENT_START[[40, 59]] = 1


@njit(cache=True)
def _lex_count(buf, a, b, cnt):
    """Words of ``buf[a:b]`` per letter (its letters outside comments, upper-case ASCII code) added
    to ``cnt``; returns its newlines and whether a byte is not ASCII (any byte, also in comments).
    Exact where the text reads without an error: every word starts with a letter, and a number holds
    none.

    A histogram of the bytes outside comments, four bytes a step into four histograms (no branch on
    the byte, no chain through one counter) while none of them starts a comment."""
    h = np.zeros((4, 256), np.int64)
    high = 0    # the bytes or'ed: bit 7 set by a byte that is not ASCII
    i = a
    while i < b:
        if i + 4 <= b:
            c0, c1, c2, c3 = buf[i], buf[i + 1], buf[i + 2], buf[i + 3]
            high |= c0 | c1 | c2 | c3
            if not (_COMMENT_START[c0] | _COMMENT_START[c1] | _COMMENT_START[c2] | _COMMENT_START[c3]):
                h[0, c0] += 1
                h[1, c1] += 1
                h[2, c2] += 1
                h[3, c3] += 1
                i += 4
                continue
        c = buf[i]
        high |= c
        i += 1
        if c == 40:     # ( to its ) or the end of the line
            while i < b and buf[i] != 41 and buf[i] != 10:
                high |= buf[i]
                i += 1
            if i < b and buf[i] == 41:
                i += 1
        elif c == 59:   # ; to the end of the line
            while i < b and buf[i] != 10:
                high |= buf[i]
                i += 1
        else:
            h[0, c] += 1
    for u in range(65, 91):
        for r in range(4):
            cnt[u] += h[r, u] + h[r, u + 32]
    return h[0, 10] + h[1, 10] + h[2, 10] + h[3, 10], (high & 128) != 0


@njit(cache=True)
def _lex_range(buf, a, b, line, seen0, pct0, wp, tl, tval, tpos, line_ntok, marker, axes, pow10, mant_max,
               last):
    """Tokenise the lines ``buf[a:b]`` (``a`` at a line start, ``b`` after a newline or the end of
    the text, ``last``), the first of them line ``line``, into the slots ``wp`` (per letter, moved
    on), after ``seen0`` (words before) and ``pct0`` (``%`` lines before); ``axes`` marks the lines
    with an X, Y, Z, B or C word.

    Returns the line reading stopped at (or the last), whether an end was found, the error code
    (``ERR_*``), whether the lines hold a word, their ``%`` lines, whether one of those came
    before any word of the lines (where ``seen0`` and ``pct0`` decide), and the words flagged
    ``SLOW``."""
    n_slow = 0
    i = a
    pos = 0
    line_pct = False
    seen_tok = seen0
    n_pct = pct0
    has_tok = False
    my_pct = 0
    pct_first = False
    ended = False
    err_code = 0
    while i < b:
        c = buf[i]
        if c == 10:
            line_ntok[line] = min(pos, 255)
            if ended:
                break
            line += 1
            pos = 0
            line_pct = False
            i += 1
            continue
        if c == 32 or c == 9 or c == 13:
            i += 1
            continue
        if line_pct:
            err_code = 5
            break
        if c == 40:  # (
            j = i + 1
            while j < b and buf[j] != 41 and buf[j] != 10 and buf[j] != 40:
                j += 1
            if j >= b or buf[j] == 10:
                err_code = 1
                break
            if buf[j] == 40:
                err_code = 2
                break
            if _has_marker(buf, i + 1, j):
                marker[line] = 1
            i = j + 1
            continue
        if c == 59:  # ;
            j = i + 1
            while j < b and buf[j] != 10:
                j += 1
            if _has_marker(buf, i + 1, j):
                marker[line] = 1
            i = j
            continue
        if c == 37:  # %
            if pos > 0:
                err_code = 5
                break
            line_pct = True
            n_pct += 1
            my_pct += 1
            if my_pct == 1 and not has_tok:
                pct_first = True
            if seen_tok or n_pct >= 2:
                ended = True
            i += 1
            continue
        u = c & 223  # upper case
        if u < 65 or u > 90:
            err_code = 4
            break
        # the number: [sign] digits [. digits]; white space may stand anywhere
        j = i + 1
        while j < b and (buf[j] == 32 or buf[j] == 9):
            j += 1
        s = j
        neg = False
        if j < b and (buf[j] == 43 or buf[j] == 45):
            neg = buf[j] == 45
            j += 1
        # Up to 15 digits the mantissa is exact without the checks of the loop below (one test a
        # byte); a longer number is read again by it.
        j0 = j
        mant = 0
        nd = 0
        dot_at = -1
        bad = False
        while j < b:
            d = int(buf[j]) - 48    # an int in both numba and Python (NUMBA_DISABLE_JIT)
            if 0 <= d <= 9:
                mant = mant * 10 + d
                nd += 1
            elif d == -2:    # .
                if dot_at >= 0:
                    bad = True
                    break
                dot_at = nd
            elif d != -16 and d != -39:    # neither a space nor a tab
                break
            j += 1
        nfrac = nd - dot_at if dot_at >= 0 else 0
        big = False
        drop = 0
        if nd > 15:
            j = j0
            mant = 0
            nd = 0
            nfrac = 0
            dot = False
            while j < b:
                d = int(buf[j])
                if 48 <= d <= 57:
                    if mant <= mant_max:
                        mant = mant * 10 + (d - 48)
                        if dot:
                            nfrac += 1
                    else:
                        big = True
                        if not dot:
                            drop += 1
                    nd += 1
                elif d == 46:
                    dot = True
                elif d != 32 and d != 9:
                    break
                j += 1
        if nd == 0 or bad:
            err_code = 3
            break
        k = wp[u]
        wp[u] = k + 1
        p = min(pos, 127)
        if big or nfrac > 22:
            v = float(s)
            p |= 128
            n_slow += 1
            # only to see an M2/M30 here (parse_nc checks the exact value)
            approx = float(mant)
            for _ in range(drop):
                approx *= 10.0
            for _ in range(nfrac):
                approx /= 10.0
        else:
            v = mant / pow10[nfrac]
            if neg:
                v = -v
            approx = v
        tl[k] = line
        tval[k] = v
        tpos[k] = p
        if u >= 88 or u == 66 or u == 67:    # X Y Z, B, C
            axes[line] = 1
        pos += 1
        if u == 77 and not neg and (approx == 2.0 or approx == 30.0):
            ended = True
        seen_tok = True
        has_tok = True
        i = j
    if i >= b and last:
        line_ntok[line] = min(pos, 255)
    return line, ended, err_code, has_tok, my_pct, pct_first, n_slow


@njit(cache=True)
def _lex_bounds(buf):
    """The chunks of :func:`_lex_kernel`: ``CHUNKS`` ranges of whole lines of ``buf`` (bounds), and
    room for their word counts per letter, newlines and whether they are ASCII. (The kernel's arrays are made outside it:
    numba would start threads for each array statement of a parallel function.)"""
    n = buf.shape[0]
    bounds = np.empty(CHUNKS + 1, np.int64)
    bounds[0] = 0
    for q in range(1, CHUNKS):
        s = min(n, max(bounds[q - 1], chunk(q, 0, n)[0]))
        while 0 < s < n and buf[s - 1] != 10:
            s += 1
        bounds[q] = s
    bounds[CHUNKS] = n
    return bounds, np.zeros((CHUNKS, 128), np.int64), np.zeros(CHUNKS, np.int64), np.zeros(CHUNKS, np.bool_)


@njit(cache=True)
def _lex_slots(cnt, nls):
    """From the chunks' word counts per letter and newlines: each chunk's first line, the start of
    each letter's words, each chunk's first slot per letter (twice: kept, and moved on as it
    writes), the token and line arrays, and room for the chunks' results (line, ended, error,
    has a word, % lines, % first, slow words)."""
    line0 = np.zeros(CHUNKS, np.int64)
    for q in range(1, CHUNKS):
        line0[q] = line0[q - 1] + nls[q - 1]
    n_lines = 1 + line0[CHUNKS - 1] + nls[CHUNKS - 1]
    starts = np.zeros(128, np.int64)
    wp0 = np.zeros((CHUNKS, 128), np.int64)
    total = 0
    for c in range(128):       # by letter, in each letter by chunk
        starts[c] = total
        for q in range(CHUNKS):
            wp0[q, c] = total
            total += cnt[q, c]
    res = np.zeros((CHUNKS, 7), np.int64)
    res[:, 0] = line0
    return (line0, starts, wp0, wp0.copy(), np.empty(total, np.int32), np.empty(total, np.float64),
            np.zeros(total, np.uint8), np.zeros(n_lines, np.uint8), np.zeros(n_lines, np.uint8),
            np.zeros(n_lines, np.uint8), res)


@njit(cache=True, parallel=True)
def _lex_kernel(buf, pow10, mant_max):
    """Tokenise G-code bytes into flat arrays, grouped by letter.

    The text is read in chunks of lines on all cores: the words per letter of each chunk first
    (:func:`_lex_count`), so that each chunk knows its slots, then the words themselves
    (:func:`_lex_range`); a chunk whose first ``%`` line depends on the lines before it is read
    again once those are known. Reading stops at the first chunk that ends the program or holds
    an error.

    Parameters
    ----------
    buf : ndarray of uint8
        The UTF-8 text.
    pow10 : ndarray of float64
        ``10.0**k`` for k = 0..22 (exact).
    mant_max : int
        Largest mantissa that may take one more digit below 2**53.

    Returns
    -------
    tok_line : ndarray of int32
        0-based line of each token.
    tok_value : ndarray of float64
        The number, correctly rounded (a mantissa below 2**53 divided by an
        exact power of ten: one rounding); for a token flagged ``SLOW`` the
        byte offset where its number starts, for ``float()``.
    tok_pos : ndarray of uint8
        Position of the token in its line (0 = first word, saturating at 127);
        bit 7 (``SLOW``) flags a number with more than 15-16 significant digits
        or 22 decimals.
    starts, counts : ndarray of int64, shape (128,)
        The tokens of letter ``c`` (upper-case ASCII code) are
        ``starts[c]:starts[c] + counts[c]`` of the arrays above, in text order.
    line_ntok : ndarray of uint8
        Words per line (saturating at 255).
    marker : ndarray of uint8
        Per line: a comment holds ``retract`` or ``approach``.
    lines_read : int
        Lines looked at: reading stops after the line of ``M2``/``M30`` or of
        an ending ``%``.
    ended : bool
        Whether such an end was found.
    err_line, err_code : int
        0-based line and code (``ERR_*``) of a lexical error, else -1 and 0;
        reading stops there.
    axes : ndarray of uint8
        Per line: it holds an X, Y, Z, B or C word.
    slow : bool
        Whether a token may be flagged ``SLOW`` (False: none is).
    non_ascii : bool
        Whether a byte of ``buf`` (anywhere) is not ASCII.
    """
    n = buf.shape[0]
    bounds, cnt, nls, high = _lex_bounds(buf)
    for q in prange(CHUNKS):
        nls[q], high[q] = _lex_count(buf, bounds[q], bounds[q + 1], cnt[q])
    line0, starts, wp0, wp, tl, tval, tpos, marker, line_ntok, axes, res = _lex_slots(cnt, nls)
    for q in prange(CHUNKS):
        if bounds[q] < bounds[q + 1]:
            r = _lex_range(buf, bounds[q], bounds[q + 1], line0[q], False, 0, wp[q], tl, tval, tpos, line_ntok,
                           marker, axes, pow10, mant_max, bounds[q + 1] == n)
            res[q, 0], res[q, 1], res[q, 2], res[q, 3], res[q, 4], res[q, 5], res[q, 6] = r
    return _lex_finish(buf, bounds, cnt, line0, wp0, wp, res, starts, tl, tval, tpos, line_ntok, marker, axes,
                       pow10, mant_max) + (high.any(),)


@njit(cache=True)
def _lex_finish(buf, bounds, cnt, line0, wp0, wp, res, starts, tl, tval, tpos, line_ntok, marker, axes, pow10,
                mant_max):
    """The chunks of :func:`_lex_kernel` in text order: the state at each one's start (read again
    where its first ``%`` line depends on it), where reading stops, and the kernel's results.
    (Not in the parallel kernel: numba would start threads for each array statement.)"""
    n = buf.shape[0]
    n_lines = marker.shape[0]
    seen = False
    n_pct = 0
    stop = CHUNKS
    for q in range(CHUNKS):
        if bounds[q] == bounds[q + 1]:
            continue
        if res[q, 5] and (seen or n_pct > 0):
            for c in range(128):
                wp[q, c] = wp0[q, c]
            r = _lex_range(buf, bounds[q], bounds[q + 1], line0[q], seen, n_pct, wp[q], tl, tval, tpos, line_ntok,
                           marker, axes, pow10, mant_max, bounds[q + 1] == n)
            res[q, 0], res[q, 1], res[q, 2], res[q, 3], res[q, 4], res[q, 5], res[q, 6] = r
        if res[q, 1] or res[q, 2]:
            stop = q
            break
        seen = seen or res[q, 3] != 0
        n_pct += res[q, 4]
    slow = False    # a word may be flagged SLOW (one read after the stop counts too)
    for q in range(min(stop + 1, CHUNKS)):
        slow = slow or res[q, 6] > 0
    counts = np.zeros(128, np.int64)
    for q in range(CHUNKS):
        for c in range(128):
            if q <= stop:
                counts[c] += wp[q, c] - wp0[q, c]
            if q >= stop:   # what was read after the stop is no token
                for k in range(wp[q, c] if q == stop else wp0[q, c], wp0[q, c] + cnt[q, c]):
                    tpos[k] = 0
    if stop < CHUNKS:
        lines_read = res[stop, 0] + 1
        for k in range(lines_read, n_lines):
            marker[k] = 0
            line_ntok[k] = 0
            axes[k] = 0
        return (tl, tval, tpos, starts, counts, line_ntok, marker, lines_read, res[stop, 1] != 0,
                res[stop, 0] if res[stop, 2] else -1, res[stop, 2], axes, slow)
    return tl, tval, tpos, starts, counts, line_ntok, marker, n_lines, False, -1, 0, axes, slow


def _slow_number(raw: bytes, a: int) -> float:
    """The value of the number starting at byte ``a`` (the kernel's slow path)."""
    j = a
    n = len(raw)
    if j < n and raw[j] in b"+-":
        j += 1
    while j < n and raw[j] in b"0123456789. \t":
        j += 1
    return float(raw[a:j].replace(b" ", b"").replace(b"\t", b""))


def read_slow_numbers(buf: np.ndarray, tval: np.ndarray, tpos: np.ndarray, slow: np.ndarray) -> int:
    """Convert the numbers the kernel left to ``float()`` (their words flagged ``SLOW``), in place.

    Parameters
    ----------
    buf : ndarray of uint8
        The program's bytes (the kernel's input).
    tval : ndarray of float64
        The kernel's word values; a slow word's holds the byte offset of its number, replaced by
        the number's value.
    tpos : ndarray
        The kernel's word positions; the ``SLOW`` flags are cleared.
    slow : ndarray of int
        The slow words (indices into ``tval``), ascending.

    Returns
    -------
    int
        The first slow word whose number is out of range (not finite), else -1.
    """
    raw = buf.tobytes()
    tpos &= SLOW - 1
    for k in slow.tolist():
        tval[k] = _slow_number(raw, int(tval[k]))
    fin = np.isfinite(tval[slow])
    return -1 if fin.all() else int(slow[np.argmin(fin)])


def lex_bytes(buf: np.ndarray) -> tuple:
    """Run the tokenizer kernel (see :func:`_lex_kernel` for the returned arrays, all but the last).

    An ``M2``/``M30`` written with more than 15 significant digits or 22
    decimals is only known once ``float()`` has read it: then the text is read
    again up to the end of its line.
    """
    return _lex(buf)[0]


def _lex(buf: np.ndarray):
    """:func:`lex_bytes`, and the kernel's ``axes``, ``slow`` and ``non_ascii`` (of all of ``buf``)."""
    if buf.flags.writeable:
        # read only, as a buffer of bytes is: one compiled signature of the kernel (a writable
        # array is another type to numba, compiled and cached once more)
        buf = buf.view()
        buf.flags.writeable = False
    lex = _lex_kernel(buf, _POW10, _MANT_MAX)
    non_ascii = bool(lex[-1])
    lex, axes, slow = lex[:11], lex[11], lex[12]
    if lex[-1] == ERR_NONE:
        end = _slow_end(buf, lex)
        if end is not None:
            lex = _lex_kernel(buf[:end], _POW10, _MANT_MAX)
            lex, axes, slow = lex[:8] + (True,) + lex[9:11], lex[11], lex[12]
    return lex, axes, slow, non_ascii


def _slow_end(buf, lex):
    """Byte offset of the end of the line of an M2/M30 the kernel could not see (slow number), or None."""
    tl, tval, tpos, starts, counts = lex[:5]
    lines_read, ended = lex[7], lex[8]
    g = slice(int(starts[77]), int(starts[77] + counts[77]))
    slow = np.flatnonzero(tpos[g] & SLOW)
    if not len(slow):
        return None
    raw = buf.tobytes()
    for k in slow.tolist():
        v = _slow_number(raw, int(tval[g][k]))
        line = int(tl[g][k])
        if v in (2.0, 30.0) and (line < lines_read - 1 or not ended):
            end = raw.find(b"\n", int(tval[g][k]))
            return len(raw) if end < 0 else end
    return None


# ---------------------------------------------------------------------------
# Sinumerik's tool-centre point commands (read before the kernel)
# ---------------------------------------------------------------------------

#: Sinumerik's tool-centre point commands (SPEC 9 ``tcp``: TRAORI on, ORIAXES, TRAFOOF off), each
#: alone on its line (after an N word, before a ``;`` comment): read as switches that move nothing
#: in the dialects ``sinumerik`` and ``auto``; ``TRAORI(<n>)`` (a machine's ``[nc] tcp_on``) too.
SINUMERIK_COMMANDS = ("TRAORI", "ORIAXES", "TRAFOOF")
_SINUMERIK_WORD = rb"TRAORI(?:\([ \t]*[0-9]{1,2}[ \t]*\))?|ORIAXES|TRAFOOF"
_SINUMERIK_LINE = re.compile(rb"[ \t]*(?:[Nn][ \t]*[0-9]+[ \t]+)?(" + _SINUMERIK_WORD + rb")[ \t]*(?:;[^\n]*)?\r?")


def _without_lines(data: bytes, buf: np.ndarray):
    """``buf`` (the bytes ``data``) with each Sinumerik tool-centre point command that stands alone on
    its line overwritten by spaces (a copy), and those commands: ``(0-based lines, words)``."""
    spans = []
    for word in SINUMERIK_COMMANDS:   # (a search for each word: a million lines pay no regex each)
        w = word.encode()
        k = data.find(w)
        while k >= 0:
            a = data.rfind(b"\n", 0, k) + 1
            b = data.find(b"\n", k)
            m = _SINUMERIK_LINE.fullmatch(data, a, len(data) if b < 0 else b)
            if m is not None and m.start(1) == k:
                spans.append((k, m.end(1)))
            k = data.find(w, k + len(w))
    spans.sort()
    out = np.array(buf, dtype=np.uint8)
    nl = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
    lines, words = [], []
    for a, b in spans:
        out[a:b] = 32
        lines.append(int(np.searchsorted(nl, a)))
        words.append(data[a:b].decode())
    return out, (np.asarray(lines, np.int64), words)
