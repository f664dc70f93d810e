"""Run LinuxCNC's standalone G-code interpreter ``rs274`` from tests.

``rs274`` comes from Debian's ``linuxcnc-uspace`` package.  It reads a G-code
file and prints the *canonical machining calls* the interpreter makes, one per
line, e.g.::

       10 N20    STRAIGHT_TRAVERSE(10.0000, 20.0000, 30.0000, 0.0000, 45.0000, 90.0000)
       15 N..... SET_FEED_RATE(103.9230)

Move arguments are ``X, Y, Z, A, B, C`` (no U V W), 4 decimals, linear axes in
the program's current length units (G21 -> mm, G20 -> inch), B and C in
degrees exactly as programmed.  See docs/rs274.md for what was found out about
the program and why it is invoked the way it is.

API
---
``RS274``
    Path of the ``rs274`` program (``shutil.which``), or ``None``.
``require_rs274() -> str``
    Return ``RS274``; if it is missing call ``pytest.skip`` -- or
    ``pytest.fail`` when the environment variable ``CI`` is ``"true"``.
``run_rs274(path, *, timeout=60.0) -> list[tuple[str, tuple[float, ...]]]``
    The moves, in order: ``("STRAIGHT_TRAVERSE" | "STRAIGHT_FEED",
    (x, y, z, b, c))``.  Raises ``AssertionError`` (with rs274's output) if
    rs274 reports an error, if a move has a non-zero A value (the head has no
    A axis), or if the program makes a motion that is not a straight move
    (``ARC_FEED``, ``NURBS_FEED``, ``STRAIGHT_PROBE``, ...).
``run_rs274_events(path, *, timeout=60.0) -> list[tuple[str, tuple]]``
    The moves as above interleaved, in program order, with the calls named in
    ``EVENT_CALLS`` (feed rate, feed mode, dwell, units, spindle = laser, stops,
    program end); numeric arguments are floats, others strings, e.g.
    ``("SET_FEED_RATE", (103.923,))``, ``("DWELL", (0.5,))``,
    ``("USE_LENGTH_UNITS", ("CANON_UNITS_MM",))``.  Plus the pseudo event
    ``("FEED_MODE", ("INVERSE_TIME",))`` / ``("UNITS_PER_MINUTE",)`` /
    ``("UNITS_PER_REVOLUTION",)``, derived from the interpreter's own
    ``COMMENT("interpreter: feed mode set to ...")``: in G93 the interpreter
    itself converts each inverse-time F into a units-per-minute
    ``SET_FEED_RATE`` before the move, and ``SET_FEED_MODE`` prints ``(0, 0)``
    for both G93 and G94, so only that comment tells the modes apart.
``run_rs274_canon(path, *, timeout=60.0) -> list[CanonCall]``
    Every canonical call (including the start-up preamble, comments, ...) as
    ``CanonCall(seq, block, name, args)``; this is the one that runs rs274 and
    checks for errors.  ``moves_from_canon(calls)`` and
    ``events_from_canon(calls)`` turn its result into the two lists above, so a
    test needing both runs rs274 only once.
``parse_canon_output(stdout) -> list[CanonCall]``
    The parser alone (raises ``ValueError`` on a line that is not a canonical
    call).

Error detection: an error makes rs274 exit 1 and print the message and the
offending line on stderr.  A run counts as failed if the exit status is not 0,
if stderr holds anything besides rs274's ``executing`` banner, or if stdout
holds a line that is not a canonical call (e.g. output of ``(PRINT,...)``).
Note that rs274 rejects a program without ``M2``/``M30`` (or a closing ``%``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import NamedTuple

import pytest

RS274: str | None = shutil.which("rs274")

MOVE_CALLS = ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED")

#: Canonical calls kept by run_rs274_events(), besides the moves.
EVENT_CALLS = MOVE_CALLS + (
    "SET_FEED_RATE",
    "SET_FEED_MODE",
    "DWELL",
    "USE_LENGTH_UNITS",
    "SET_SPINDLE_SPEED",
    "START_SPINDLE_CLOCKWISE",
    "START_SPINDLE_COUNTERCLOCKWISE",
    "STOP_SPINDLE_TURNING",
    "PROGRAM_STOP",
    "OPTIONAL_PROGRAM_STOP",
    "PROGRAM_END",
)

#: Motion calls run_rs274() refuses to drop silently.
OTHER_MOTION_CALLS = frozenset(
    {"ARC_FEED", "NURBS_FEED", "SPLINE_FEED", "STRAIGHT_PROBE", "RIGID_TAP"}
)

_FEED_MODE_COMMENTS = {
    "interpreter: feed mode set to inverse time": "INVERSE_TIME",
    "interpreter: feed mode set to units per minute": "UNITS_PER_MINUTE",
    "interpreter: feed mode set to units per revolution": "UNITS_PER_REVOLUTION",
}

# "   12 N20    STRAIGHT_FEED(1.0000, ...)"; the N field is "N....." when the
# block has no N word and has no trailing blank when the number is >= 6 digits.
_CANON_RE = re.compile(
    r"^\s*(?P<seq>\d+) N(?P<block>\.{5}|\d*)\s*(?P<name>[A-Z][A-Z0-9_]*)\((?P<args>.*)\)\s*$"
)
_NUMBER_RE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^[-+]?(nan|inf)$", re.I)


class CanonCall(NamedTuple):
    seq: int  # rs274's output line counter (1, 2, ...)
    block: int | None  # N number of the source block, None without one
    name: str  # e.g. "STRAIGHT_FEED"
    args: tuple[float | str, ...]  # numbers as float, anything else as str


def require_rs274() -> str:
    """Return the rs274 path; skip the test if it is missing (fail on CI)."""
    if RS274 is None:
        msg = (
            "rs274 (LinuxCNC G-code interpreter, Debian package "
            "linuxcnc-uspace) is not installed"
        )
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " -- required when CI=true", pytrace=False)
        pytest.skip(msg)
    return RS274


def _parse_args(text: str) -> tuple[float | str, ...]:
    text = text.strip()
    if not text:
        return ()
    if len(text) >= 2 and text[0] == '"' and text[-1] == '"':
        # COMMENT("..."), MESSAGE("..."): one string, may contain commas.
        return (text[1:-1],)
    # Mostly "a, b, c"; a few calls (SET_SPINDLE_MODE, USE_TOOL_LENGTH_OFFSET)
    # also separate with blanks.
    out: list[float | str] = []
    for tok in re.split(r"[,\s]+", text):
        if tok:
            out.append(float(tok) if _NUMBER_RE.match(tok) else tok)
    return tuple(out)


def parse_canon_output(stdout: str) -> list[CanonCall]:
    """Parse rs274's stdout; ValueError on any line that is not a canonical call."""
    calls = []
    for line in stdout.splitlines():
        if not line.strip():
            continue
        m = _CANON_RE.match(line)
        if m is None:
            raise ValueError(f"not a canonical call: {line!r}")
        block = m["block"]
        calls.append(
            CanonCall(
                seq=int(m["seq"]),
                block=int(block) if block.isdigit() else None,
                name=m["name"],
                args=_parse_args(m["args"]),
            )
        )
    return calls


def _rs274_env(exe: str, home: str) -> dict[str, str]:
    env = dict(os.environ)
    # rs274 embeds the system libpython; a foreign PYTHONHOME makes it abort,
    # and its prefix is found via the first "python3" on PATH (a pyenv or
    # /usr/local python3.11 would lend it its own stdlib), so put rs274's
    # directory (/usr/bin) first.
    env.pop("PYTHONHOME", None)
    env.pop("PYTHONPATH", None)
    env["PATH"] = os.pathsep.join([os.path.dirname(exe), env.get("PATH", "/usr/bin:/bin")])
    # rs274 creates $HOME/.tool.mmap: keep it private per run (parallel tests).
    env["HOME"] = home
    env["LC_ALL"] = "C"
    return env


def _describe(cmd: list[str], rc: object, stdout: str, stderr: str) -> str:
    tail = stdout.splitlines()[-40:]
    return (
        f"rs274 failed: {' '.join(cmd)}\nexit status: {rc}\n"
        f"--- stderr ---\n{stderr.rstrip()}\n"
        f"--- stdout (last {len(tail)} lines) ---\n" + "\n".join(tail)
    )


def run_rs274_canon(path: str | os.PathLike[str], *, timeout: float = 60.0) -> list[CanonCall]:
    """Interpret the G-code file ``path``; return all canonical calls.

    Raises AssertionError (including rs274's output) on any reported error or
    on a timeout.
    """
    exe = require_rs274()
    src = Path(path).resolve()
    if not src.is_file():
        raise FileNotFoundError(src)
    with tempfile.TemporaryDirectory(prefix="rs274-") as tmp:
        tool_table = Path(tmp, "tool.tbl")
        tool_table.write_text("")  # no tools; do not depend on /usr/share/doc
        # Parameters are read from and saved to this file at exit; it must
        # exist, or rs274 complains on stderr when making its .bak link.
        var_file = Path(tmp, "rs274.var")
        var_file.write_text("")
        cmd = [
            exe,
            "-g",  # batch mode: no interactive menu
            "-n", "2",  # stop at the first error (1 would start an MDI prompt)
            "-t", str(tool_table),
            "-v", str(var_file),
            str(src),
        ]
        try:
            proc = subprocess.run(
                cmd,
                stdin=subprocess.DEVNULL,
                capture_output=True,
                cwd=tmp,
                env=_rs274_env(exe, tmp),
                timeout=timeout,
            )
        except subprocess.TimeoutExpired as exc:
            out = (exc.stdout or b"").decode("utf-8", "replace")
            err = (exc.stderr or b"").decode("utf-8", "replace")
            raise AssertionError(
                _describe(cmd, f"timed out after {timeout} s", out, err)
            ) from None
    stdout = proc.stdout.decode("utf-8", "replace")
    stderr = proc.stderr.decode("utf-8", "replace")
    extra_err = [l for l in stderr.splitlines() if l.strip() and l.strip() != "executing"]
    if proc.returncode != 0 or extra_err:
        raise AssertionError(_describe(cmd, proc.returncode, stdout, stderr))
    try:
        return parse_canon_output(stdout)
    except ValueError as exc:
        raise AssertionError(f"{exc}\n" + _describe(cmd, proc.returncode, stdout, stderr)) from None


def _move(call: CanonCall) -> tuple[str, tuple[float, ...]]:
    args = call.args
    if len(args) not in (6, 9) or not all(isinstance(v, float) for v in args):
        raise AssertionError(f"unexpected arguments for {call.name}: {call}")
    x, y, z, a, b, c = args[:6]
    extra = args[6:]  # U V W, should a build print them
    if a != 0.0 or any(v != 0.0 for v in extra):
        raise AssertionError(f"move uses an axis other than X Y Z B C: {call}")
    return (call.name, (x, y, z, b, c))


def moves_from_canon(calls: list[CanonCall]) -> list[tuple[str, tuple[float, ...]]]:
    """The straight moves of ``calls`` as (name, (x, y, z, b, c))."""
    moves = []
    for call in calls:
        if call.name in MOVE_CALLS:
            moves.append(_move(call))
        elif call.name in OTHER_MOTION_CALLS:
            raise AssertionError(f"motion other than a straight move: {call}")
    return moves


def events_from_canon(calls: list[CanonCall]) -> list[tuple[str, tuple]]:
    """Moves plus the EVENT_CALLS and FEED_MODE pseudo events, in order."""
    events: list[tuple[str, tuple]] = []
    for call in calls:
        if call.name in MOVE_CALLS:
            events.append(_move(call))
        elif call.name in OTHER_MOTION_CALLS:
            raise AssertionError(f"motion other than a straight move: {call}")
        elif call.name in EVENT_CALLS:
            events.append((call.name, call.args))
        elif call.name == "COMMENT" and call.args and call.args[0] in _FEED_MODE_COMMENTS:
            events.append(("FEED_MODE", (_FEED_MODE_COMMENTS[call.args[0]],)))
    return events


def run_rs274(path: str | os.PathLike[str], *, timeout: float = 60.0) -> list[tuple[str, tuple[float, ...]]]:
    """Moves of the G-code file ``path``: [(name, (x, y, z, b, c)), ...]."""
    return moves_from_canon(run_rs274_canon(path, timeout=timeout))


def run_rs274_events(path: str | os.PathLike[str], *, timeout: float = 60.0) -> list[tuple[str, tuple]]:
    """Moves interleaved with feed/dwell/units/spindle/end events (see module doc)."""
    return events_from_canon(run_rs274_canon(path, timeout=timeout))
