"""A progress indicator on stderr for CLI work that takes more than about a second.

One context manager, :func:`stage`, at the granularity a CLI over 1e6 points
has (reading, building candidates, solving, writing)::

    from laserpose.cli.progress import stage

    with stage("reading CL file"):
        cl = read_cl(path)
    with stage("solving (global)"):
        res = optimize(cl, machine, "global")
    with stage("writing NC blocks", total=n) as p:
        for chunk in chunks:
            ...
            p.update(len(chunk))

Nothing is shown when the stream is not a terminal (pipes, files, CI logs),
nor for a stage that ends within ``delay`` seconds; a longer one shows a
spinner with the elapsed time (and a bar when ``total`` is given), redrawn by
a background thread so that a single long call (a numba kernel) still shows
life, and leaves one line ``laserpose: <stage>: done in 3.2 s``. The display
library (rich) is imported only when something is shown, so importing this
module costs nothing at CLI start-up; without rich installed the stages run
silently. Only the outermost of nested stages is displayed. Every stage is a signal checkpoint
(:func:`laserpose.io.files.checkpoint`) where it starts and where it ends.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager
from typing import Iterator, TextIO

from laserpose.io.files import checkpoint

#: Seconds a stage runs before it is shown.
DEFAULT_DELAY = 1.0
#: What compiling the kernels of a run (as the demo's, compiled) costs once on a 2-core machine (benchmarks/README.md).
COMPILE_SECONDS = 80

_display_lock = threading.Lock()
_displaying: "Stage | None" = None
_nesting = threading.local()


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Stage:
    """Handle of a running :func:`stage`; count work done with :meth:`update`.

    Attributes
    ----------
    description : str
    total : int or None
    done : int
        Units of work counted so far.
    shown : bool
        True once the stage has been displayed.
    """

    def __init__(self, description: str, total: int | None, delay: float, stream: TextIO,
                 enabled: bool, leave: bool):
        self.description = description
        self.total = total
        self.done = 0
        self.shown = False
        self._delay = delay
        self._stream = stream
        self._enabled = enabled
        self._leave = leave
        self._lock = threading.Lock()
        self._closed = False
        self._progress = None
        self._task = None
        self._timer: threading.Timer | None = None
        self._t0 = time.monotonic()

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units of work done (like ``tqdm.update``)."""
        self.done += n
        prog = self._progress
        if prog is not None:
            prog.update(self._task, completed=self.done)

    def _start(self) -> None:
        if not self._enabled:
            return
        if self._delay <= 0:
            self._show()
            return
        self._timer = threading.Timer(self._delay, self._show)
        self._timer.daemon = True
        self._timer.start()

    def _show(self) -> None:
        global _displaying
        with self._lock:
            if self._closed:
                return
            with _display_lock:
                if _displaying is not None:
                    return
                try:
                    from rich.console import Console
                    from rich.progress import (
                        BarColumn,
                        MofNCompleteColumn,
                        Progress,
                        ProgressColumn,
                        SpinnerColumn,
                        TextColumn,
                    )
                    from rich.text import Text
                except ImportError:
                    return
                t0 = self._t0

                class Elapsed(ProgressColumn):
                    """Seconds since the stage began (not since it was first shown)."""

                    def render(self, task):
                        return Text(f"{time.monotonic() - t0:.1f} s", style="progress.elapsed")

                console = Console(file=self._stream, force_terminal=True, highlight=False)
                cols = [SpinnerColumn(), TextColumn("laserpose: {task.description}", markup=False)]
                if self.total is not None:
                    cols += [BarColumn(), MofNCompleteColumn()]
                cols.append(Elapsed())
                prog = Progress(*cols, console=console, transient=True, refresh_per_second=8)
                self._task = prog.add_task(self.description, total=self.total, completed=self.done)
                prog.start()
                self._progress = prog
                self.shown = True
                _displaying = self

    def _close(self, ok: bool) -> None:
        global _displaying
        if self._timer is not None:
            self._timer.cancel()
        with self._lock:
            self._closed = True
            prog, self._progress = self._progress, None
            if prog is None:
                return
            try:
                prog.stop()
            finally:
                with _display_lock:
                    if _displaying is self:
                        _displaying = None
            if ok and self._leave:
                elapsed = time.monotonic() - self._t0
                try:
                    self._stream.write(f"laserpose: {self.description}: done in {elapsed:.1f} s\n")
                    self._stream.flush()
                except (OSError, ValueError):
                    pass


@contextmanager
def stage(description: str, total: int | None = None, *, delay: float = DEFAULT_DELAY,
          stream: TextIO | None = None, enabled: bool | None = None, leave: bool = True) -> Iterator[Stage]:
    """Show progress of one stage of work on stderr, if it takes a while.

    Parameters
    ----------
    description : str
        What is being done, e.g. ``"solving (global)"`` (shown as
        ``laserpose: solving (global)``; no markup is interpreted).
    total : int, optional
        Units of work, for a bar and an ``M/N`` count; count them with
        :meth:`Stage.update`. Without it a spinner and the elapsed time show.
    delay : float, optional
        Seconds before anything is shown (default 1); a shorter stage prints
        nothing. ``0`` shows at once.
    stream : file, optional
        Where to draw; default ``sys.stderr`` at the time of the call.
    enabled : bool, optional
        Force the display on or off; default: on when ``stream`` is a
        terminal. A CLI ``--quiet`` flag passes ``False``.
    leave : bool, optional
        After a stage that was shown ends normally, print one line
        ``laserpose: <description>: done in <s> s``. Nothing is printed when
        the stage raises (the CLI reports the error).

    Yields
    ------
    Stage
        Call ``update(n)`` on it to count work done.
    """
    stream = sys.stderr if stream is None else stream
    if enabled is None:
        enabled = _is_terminal(stream)
    depth = getattr(_nesting, "depth", 0)
    checkpoint()
    st = Stage(description, total, delay, stream, enabled and depth == 0, leave)
    _nesting.depth = depth + 1
    try:
        st._start()
        try:
            yield st
        except BaseException:
            st._close(ok=False)
            raise
        st._close(ok=True)
    finally:
        _nesting.depth = depth
    checkpoint()


_compile_note = {"installed": False, "said": False}


def note_first_compile(stream: TextIO | None = None, enabled: bool | None = None):
    """Say once, when numba compiles a kernel (its cache is cold: the first run after an install or
    a change), that this happens once and takes a while.

    Registers a listener for numba's ``numba:compile`` event, which fires only on a cache miss: a
    warm run prints nothing. One line on ``stream`` (default ``sys.stderr`` at the time),
    ``laserpose: compiling laserpose's kernels once, about N s``, only where it is a terminal
    (``enabled`` forces it on or off); at most once a process, however often this is called.
    Returns the listener registered (None if one was already).
    """
    from numba.core import event

    if _compile_note["installed"]:
        return None
    _compile_note["installed"] = True

    class _FirstCompile(event.Listener):
        def on_start(self, ev):
            out = sys.stderr if stream is None else stream
            on = _is_terminal(out) if enabled is None else enabled
            if _compile_note["said"] or not on:
                return
            _compile_note["said"] = True
            try:
                out.write(f"laserpose: compiling laserpose's kernels once, about {COMPILE_SECONDS} s\n")
                out.flush()
            except (OSError, ValueError):
                pass

        def on_end(self, ev):
            pass

    listener = _FirstCompile()
    event.register("numba:compile", listener)
    return listener


def forget_compile_note(listener) -> None:
    """Unregister a listener of :func:`note_first_compile` (the CLI's run leaves numba's events
    as it found them); a later run registers one again."""
    from numba.core import event
    event.unregister("numba:compile", listener)
    _compile_note["installed"] = False
