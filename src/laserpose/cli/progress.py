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
#: Each kernel's share of the compile of a reference run (``benchmarks/first_run.py --case nx``:
#: ``laserpose optimize`` of the 20,057-point NX file, compiled from a cold cache in one process),
#: for the kernels a run may compile first; and that run's number of kernels compiled from Python.
#: Measured here (2 cores shared with other work, load average 2.4-3.3: 210 s of CPU compiling,
#: 26 kernels; benchmarks/README.md).
REFERENCE_SHARES: dict[str, float] = {
    "nc.replay._replay_kernel": 0.2214,
    "core.linearise.linearise": 0.2068,
    "nc.lexer._lex_kernel": 0.0881,
    "core.admissible.admissible_kernel": 0.0718,
    "core.solver._global_absolute": 0.0699,
    "nc.planner.linuxcnc29.prepare": 0.0658,
    "nc.planner.linuxcnc29.run_groups": 0.0595,
    "nc.post.core._blocks_kernel": 0.0514,
    "nc.parser._fill_pose": 0.0390,
    "core.admissible.block_admissible": 0.0298,
    "core.kinematics._regular_kernel": 0.0265,
    "core.energy._evaluate_kernel": 0.0115,
    "io.clcsv._axes_kernel": 0.0110,
    "nc.planner.linuxcnc29._pack_kernel": 0.0097,
    "nc.matching._pair_blocks": 0.0081,
    "core.kinematics._merge_singular": 0.0074,
    "nc.parser._block_state": 0.0055,
    "nc.parser._g_classes": 0.0038,
}
REFERENCE_KERNELS = 26
#: The larger of the reference compile's two parts (the verifier's and the planner's kernels, 53 %;
#: the rest 47 %): the share of it in a run's wall time where a helper process compiles one part
#: beside it (:class:`laserpose.cli.warm.NCHelper`) on two cores.
SPLIT_SHARE = 0.53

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


_compile_note = {"installed": False, "said": False, "split": False}


def compile_split(on: bool = True) -> None:
    """Note that a helper process compiles part of this run's kernels beside it (the estimate of
    :func:`note_first_compile` is then that of the larger part)."""
    _compile_note["split"] = on


def compile_estimate(first_s: float, first_name: str) -> float:
    """Seconds the whole compile of a run will take, from the first kernel's (``first_name``, its
    ``module.qualname``) measured ``first_s``: scaled by that kernel's share of a reference compile
    (:data:`REFERENCE_SHARES`, measured by ``benchmarks/first_run.py --case nx``), else by the
    reference's count of kernels; times :data:`SPLIT_SHARE` where a helper compiles the other part
    (:func:`compile_split`)."""
    share = REFERENCE_SHARES.get(first_name.removeprefix("laserpose."))
    total = first_s / share if share else first_s * REFERENCE_KERNELS
    return total * SPLIT_SHARE if _compile_note["split"] else total


def note_first_compile(stream: TextIO | None = None, enabled: bool | None = None):
    """Say, when numba compiles a kernel of this run (its cache is cold: the first run after an
    install or a change), that this happens once, how long it will take, and how to do it ahead.

    Registers a listener for numba's ``numba:compile`` event, which fires only on a cache miss: a
    warm run prints nothing. When the first kernel compiled from Python is done, one line on
    ``stream`` (default ``sys.stderr`` at the time), terminal or not (``enabled=False`` silences
    it): ``laserpose: compiling laserpose's kernels for this run (...): about N s in all``, N
    measured (:func:`compile_estimate`). At most once a process; returns the listener registered
    (None if one was already).
    """
    from numba.core import event

    if _compile_note["installed"]:
        return None
    _compile_note["installed"] = True
    state = {"depth": 0, "t0": 0.0}

    class _FirstCompile(event.Listener):
        def on_start(self, ev):
            if state["depth"] == 0:
                state["t0"] = time.perf_counter()
            state["depth"] += 1

        def on_end(self, ev):
            state["depth"] -= 1
            if state["depth"] or _compile_note["said"] or enabled is False:
                return
            _compile_note["said"] = True
            first = time.perf_counter() - state["t0"]
            try:
                f = ev.data["dispatcher"].py_func
                name = f"{f.__module__}.{f.__qualname__}"
            except (KeyError, AttributeError):
                name = ""
            total = compile_estimate(first, name)
            out = sys.stderr if stream is None else stream
            try:
                out.write(f"laserpose: compiling laserpose's kernels for this run (numba's cache is cold: once after "
                          f"an install or an upgrade; `laserpose compile` does it ahead of time): about "
                          f"{max(total, first):.0f} s in all, by the first one ({first:.1f} s)\n")
                out.flush()
            except (OSError, ValueError):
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
