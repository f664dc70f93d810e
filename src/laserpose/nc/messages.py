"""The messages of the NC reader: the plain-Python line scanner and the errors it words.

:func:`scan_line` tokenises one line in plain Python (the reference for one line, and the column
of every word); where the kernels of :mod:`laserpose.nc.lexer` or a check of
:mod:`laserpose.nc.parser` flag a line, :func:`_raise_first` re-reads it and raises the
:class:`~laserpose.errors.InputError` naming ``file:line:column`` and the word.
"""

from __future__ import annotations

import re

import numpy as np

from laserpose.errors import InputError
from laserpose.nc.lexer import _SINUMERIK_LINE


MARKERS = ("retract", "approach")


# ---------------------------------------------------------------------------
# the plain-Python line scanner (messages, and the reference for one line)
# ---------------------------------------------------------------------------


class LexError(Exception):
    """A lexical error on one line: ``column`` (1-based) and ``message``."""

    def __init__(self, column: int, message: str):
        super().__init__(message)
        self.column = column
        self.message = message


def scan_line(s: str):
    """Tokenise one line of G-code in plain Python.

    Parameters
    ----------
    s : str
        The line, without its ``\\n``.

    Returns
    -------
    tokens : list of (str, float, int, str)
        ``(letter, value, column, text)`` per word, letter upper-cased,
        column 1-based, text the number as written.
    marker : bool
        Whether a comment holds ``retract`` or ``approach``.
    percent : bool
        Whether the line is a ``%`` line.

    Raises
    ------
    LexError
        On an unclosed or nested comment, a malformed number, a character
        that starts no word, or a ``%`` that is not alone on its line.
    """
    tokens = []
    marker = False
    percent = False
    i, n = 0, len(s)
    while i < n:
        ch = s[i]
        if ch in " \t\r":
            i += 1
            continue
        if percent:
            raise LexError(i + 1, "'%' must stand alone on its line")
        if ch == "(":
            j = i + 1
            while j < n and s[j] not in "()":
                j += 1
            if j >= n:
                raise LexError(i + 1, "comment '(' is not closed on its line")
            if s[j] == "(":
                raise LexError(j + 1, "nested comment: '(' inside a comment")
            marker |= any(m in s[i + 1:j].lower() for m in MARKERS)
            i = j + 1
            continue
        if ch == ";":
            marker |= any(m in s[i + 1:].lower() for m in MARKERS)
            break
        if ch == "%":
            if tokens:
                raise LexError(i + 1, "'%' must stand alone on its line")
            percent = True
            i += 1
            continue
        if not ("A" <= ch <= "Z" or "a" <= ch <= "z"):
            raise LexError(i + 1, f"unexpected character {ch!r}: not the start of a word")
        letter = ch.upper()
        j = i + 1
        text = []
        while j < n and s[j] in " \t":
            j += 1
        if j < n and s[j] in "+-":
            text.append(s[j])
            j += 1
        nd = 0
        dot = False
        while j < n:
            c = s[j]
            if "0" <= c <= "9":
                nd += 1
                text.append(c)
            elif c == ".":
                if dot:
                    raise LexError(j + 1, f"malformed number after {letter}: a second decimal point "
                                          f"after {''.join(text)!r}")
                dot = True
                text.append(c)
            elif c not in " \t":
                break
            j += 1
        if nd == 0:
            got = "".join(text) or (s[j] if j < n else "end of line")
            raise LexError(j + 1 if j < n else n + 1,
                           f"malformed number after {letter}: expected digits, got {got!r}")
        num = "".join(text)
        tokens.append((letter, float(num), i + 1, num))
        i = j
    return tokens, marker, percent


# G-code categories: the interpreter's table (laserpose.nc.parser) maps code*10 to one, and a modal group.
(_G_UNKNOWN, _G0, _G1, _G80, _G4, _G_IN, _G_MM, _G90, _G91, _G93, _G94, _G_IGNORE, _G64,
 _G_ARC, _G95, _G43) = range(16)
_AXES = "XYZBC"
_ANY_AXIS = "axis"   # column lookup: the first axis word of the line


def _num(v: float) -> str:
    return f"{v:.10g}"


class _Errors:
    """Collects candidate errors; the one on the earliest line is raised."""

    def __init__(self):
        self.items = []

    def add(self, line0: int, message: str, letter: str | None = None, value: float | None = None,
            order: float | None = None):
        """Add an error; of those on one line and column the one of the lowest ``order`` (default:
        added first) is raised."""
        self.items.append((int(line0), len(self.items) if order is None else order, message, letter, value))

    def first_of(self, mask, lines, message_of, letters=None, values=None):
        """Add the first True of ``mask`` (over tokens/blocks in line order)."""
        if mask.size and mask.any():
            self.at(int(np.argmax(mask)), lines, message_of, letters, values)

    def at(self, k, lines, message_of, letters=None, values=None, order=None):
        """Add token/block ``k`` (a kernel's first offender), unless it is -1 (none)."""
        if k >= 0:
            self.add(lines[k], message_of(k), None if letters is None else letters(k),
                     None if values is None else values(k), order)


def _line_text(text: str | bytes | np.ndarray, line0: int) -> str:
    """Line ``line0`` (0-based) of the program; ``text`` may be its ASCII bytes (only this line is
    decoded)."""
    line = _line_of(text, line0)
    return line.decode("ascii") if isinstance(line, bytes) else line


def _line_bytes(text: str | bytes | np.ndarray, line0: int) -> bytes:
    """Line ``line0`` (0-based) of the program, as UTF-8 bytes."""
    line = _line_of(text, line0)
    return line if isinstance(line, bytes) else line.encode("utf-8")


def _line_of(text: str | bytes | np.ndarray, line0: int) -> str | bytes:
    """Line ``line0`` (0-based) of the program, as it is in ``text`` (bytes for bytes)."""
    if isinstance(text, np.ndarray):
        text = text.tobytes()
    nl = b"\n" if isinstance(text, bytes) else "\n"
    start = 0
    for _ in range(line0):
        start = text.find(nl, start) + 1
        if start == 0:
            return nl[:0]
    end = text.find(nl, start)
    return text[start:] if end < 0 else text[start:end]


def _column(tokens, letter, value):
    if letter is None:
        return None
    for tl, tv, tc, _ in tokens:
        if letter == _ANY_AXIS:
            if tl in _AXES:
                return tc
            continue
        if tl == letter and (value is None or tv == value or (tv != tv and value != value)):
            return tc
    return None


def _raise_first(text: str | bytes, path: str, items) -> None:
    """Raise the InputError of the earliest line; on that line the leftmost word's."""
    line0 = min(it[0] for it in items)
    try:
        tokens, _, _ = scan_line(_line_text(text, line0))
    except LexError as exc:
        raise InputError(exc.message, path=path, line=line0 + 1, column=exc.column) from None
    here = [it for it in items if it[0] == line0]
    cols = [_column(tokens, it[3], it[4]) for it in here]
    best = min(range(len(here)), key=lambda q: (cols[q] is None, cols[q] or 0, here[q][1]))
    raise InputError(here[best][2], path=path, line=line0 + 1, column=cols[best])


def _raise_at(text: str | bytes, path: str, line0: int, message: str, letter=None, value=None):
    """Raise the InputError for line ``line0``, with the column of the word."""
    _raise_first(text, path, [(line0, 0, message, letter, value)])


#: A LinuxCNC O-word of a subroutine or of control flow (``o100 sub``, ``O<name> call``, ``o1 if``).
_O_WORD = re.compile(rb"[ \t]*(?:[Nn][ \t]*[0-9]+[ \t]*)?([Oo][ \t]*(?:[0-9]+|<[^>\n]*>))[ \t]*"
                     rb"(sub|endsub|call|return|if|elseif|else|endif|while|endwhile|do|repeat|endrepeat|break|"
                     rb"continue)\b", re.I)


def _raise_unread(text: str | bytes | np.ndarray, path: str, line0: int, dialect: str):
    """Raise the InputError for the line the tokenizer kernel could not read.

    Parameters
    ----------
    text : str, bytes or ndarray of uint8
        The program as given.
    path : str
        File name for the message.
    line0 : int
        0-based line the kernel flagged.
    dialect : str
        The dialect the program is read in.

    Raises
    ------
    InputError
        Naming a Sinumerik tool-centre point command read in another dialect, a LinuxCNC O-word
        (subroutines, control flow), else what :func:`scan_line` finds wrong on the line.
    """
    m = _SINUMERIK_LINE.fullmatch(_line_bytes(text, line0))
    if m is not None and dialect not in ("sinumerik", "auto"):
        raise InputError(f"{m.group(1).decode()} is a Sinumerik command (tool-centre point control): read the "
                         f"program as dialect sinumerik (dialect {dialect})", path=path, line=line0 + 1,
                         column=m.start(1) + 1)
    m = _O_WORD.match(_line_bytes(text, line0))
    if m is not None:
        raise InputError(f"O-word {m.group(1).decode()} {m.group(2).decode().lower()}: subroutines and "
                         "control flow (sub, call, if, while, repeat, ...) are not supported: the program must "
                         "be straight G0/G1 blocks, as laserpose writes it", path=path, line=line0 + 1,
                         column=m.start(1) + 1)
    _raise_at(text, path, line0, "cannot read this line")


_DWELL_WANT = {"linuxcnc": "G4 P<seconds>", "iso": "G04 P<milliseconds> or G04 X<seconds>",
               "sinumerik": "G4 F<seconds>", "auto": "G4 P<seconds> (or Sinumerik G4 F<seconds>)"}


def _bad_letter_message(ch: str, v: float) -> str:
    if ch == "A":
        return f"A word A{_num(v)}: the machine has no A axis (X Y Z B C only)"
    if ch in "UVW":
        return f"{ch} word: the machine has no {ch} axis (X Y Z B C only)"
    if ch in "IJKR":
        return f"{ch} word: arcs are not supported (straight G0/G1 moves only)"
    if ch == "E":
        return "E word: numbers with exponents are not G-code (write plain decimals)"
    return f"word {ch}{_num(v)} cannot be interpreted here"


def _g_message(c: int, v: float, dialect: str) -> str:
    w = f"G{_num(v)}"
    if c == _G91:
        return f"{w}: incremental distance mode is not supported (only G90 absolute)"
    if c == _G_ARC:
        return f"{w}: arcs are not supported (straight G0/G1 moves only)"
    if c == _G95:
        return f"{w}: feed per revolution is not supported (G93 or G94)"
    return f"unknown G code {w}" + ("" if dialect == "auto" else f" (dialect {dialect})")
