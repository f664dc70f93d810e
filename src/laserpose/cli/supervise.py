"""The ``laserpose`` program runs its work in a child process and watches it (issue 23).

Why: a signal is only noted by the run (:mod:`.signals`) and takes effect at the next checkpoint
between stages. A stage that is one compiled kernel (the planner model on a long program, a path
check of millions of servo periods) or one numba compile holds the main thread for seconds to
minutes, and nothing in the process can stop it safely. Nor can a process report its own death:
under an address-space limit (``ulimit -v``) polars' allocator aborts the process (SIGABRT) and the
kernel's out-of-memory killer sends SIGKILL.

So :func:`supervise` forks before the heavy imports. The parent imports nothing more, waits, and:

* forwards each signal of :data:`laserpose.cli.signals.SIGNALS` to the run, which stops at its
  next checkpoint as before (its own message and exit code); if the run has not ended
  :data:`GRACE_S` after the first signal, the parent ends it (SIGKILL, and the process groups it
  started), removes what it had begun to write, says ``laserpose: interrupted (SIGINT); no output
  written`` and exits 128 + the signal's number: within a second, wherever the run was;
* never ends the run while it moves its outputs into place, nor after (the outputs are then in
  place: what is left is printing the summary);
* reports a run that died of a signal (no traceback, no "internal error" for a memory limit), and
  removes what it had begun to write;
* reports a run that exited without finishing: the C library's loader ends a process that cannot
  allocate a thread's memory with exit code 127 and one line of its own, under a memory limit;
* passes the run's exit code on otherwise (the run says it is finishing, :func:`finished`).

The run tells the parent what it creates on a pipe (:func:`laserpose.io.files.set_journal`): each
temporary file and folder before it is made, each process group it starts, the start and end of
the commit. The run dies with the parent (``PR_SET_PDEATHSIG``). ``LASERPOSE_SUPERVISE=0`` runs the
work in the program's own process (no fork); so does a platform without ``fork``.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time

try:   # imported with the program, not when memory has run out
    import resource
except ImportError:   # (not on Windows)
    resource = None

#: Seconds the run has to stop by itself after a signal before the parent ends it.
GRACE_S = 0.3
#: The environment variable that turns the child process off (``0``).
ENV = "LASERPOSE_SUPERVISE"

_CRASH = {signal.SIGABRT, signal.SIGSEGV, signal.SIGBUS, signal.SIGILL, signal.SIGFPE}


def memory_limit() -> int | None:
    """The process's address-space (``ulimit -v``) or data (``ulimit -d``) limit in bytes, the
    smaller; None where neither is set."""
    if resource is None:
        return None
    limits = []
    for name in ("RLIMIT_AS", "RLIMIT_DATA"):
        which = getattr(resource, name, None)
        if which is None:
            continue
        soft = resource.getrlimit(which)[0]
        if soft != resource.RLIM_INFINITY:
            limits.append(soft)
    return min(limits) if limits else None


def memory_message(what: str) -> str:
    """``what`` (how the run failed), and the memory limit that is its likely cause, if one is set."""
    limit = memory_limit()
    if limit is None:
        return what if what.startswith("out of memory") else f"out of memory: {what}"
    # VmPeak of `optimize --nc --axes-csv` without a limit: 1.37 GiB on a 3-point file, 1.67 GiB
    # on 2e4 points, 1.80 GiB on 1e5 (numba's compiler, polars' allocator and the threads reserve
    # most of it); under a limit, polars aborts or numpy raises MemoryError anywhere in the run.
    return (f"{what}, under this process's memory limit of {limit / 2 ** 20:,.0f} MiB (`ulimit -v` or "
            f"`ulimit -d`), the likely cause: laserpose reserves about 1.4 GiB of address space for a small "
            f"file and 1.8 GiB for 1e5 CL points; raise the limit")


def failure(exc: BaseException) -> str:
    """How a run failed, in one phrase (a ``MemoryError`` says little by itself)."""
    text = " ".join(str(exc).split())
    if len(text) > 160:   # (llvmlite's failed load explains itself over 300 characters)
        text = text[:157] + "..."
    if isinstance(exc, MemoryError):
        return f"out of memory ({text})" if text else "out of memory"
    return f"the run failed ({type(exc).__name__}: {text})"


def _enabled() -> bool:
    return hasattr(os, "fork") and os.environ.get(ENV, "1").strip().lower() not in ("0", "off", "no")


def _die_with_parent(parent: int) -> None:
    try:
        import ctypes
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:   # the parent died before the prctl
        os._exit(128 + signal.SIGKILL)


def supervise():
    """Fork the run off (in the ``laserpose`` program only, before the heavy imports).

    Returns, in the run (the child, or the program's own process where :func:`_enabled` is false),
    a function to call once the run's signal handlers are installed: it unblocks the signals
    (blocked from before the fork, so that a signal forwarded at once is noted, not fatal). The
    parent never returns: it exits with the run's code.
    """
    from laserpose.cli.signals import SIGNALS
    if not _enabled():
        return lambda: None
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    r, w = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        _die_with_parent(parent)
        from laserpose.io.files import set_journal
        set_journal(w)
        return lambda: signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    os.close(w)
    code = _Parent(pid, r).wait(old_mask)
    try:
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(code)


def finished(code: int) -> None:
    """In the run: tell the parent that the run is ending by itself with exit code ``code`` (an exit
    without this is a death outside laserpose's code); nothing where there is no parent."""
    from laserpose.io.files import journal
    journal(b"Z", code)


class _Parent:
    """The watching side of :func:`supervise`: the run's journal, the signals, the end."""

    def __init__(self, pid: int, journal: int):
        self.pid, self.journal = pid, journal
        self.temps: list[str] = []      # temporary files, in the order noted
        self.folders: list[str] = []    # folders made for the outputs, parents first
        self.trees: list[str] = []      # work folders removed with what is in them
        self.groups: list[int] = []     # process groups the run started
        self.state = "run"              # "commit" once it moves outputs into place, "done" after
        self.signals: list[int] = []
        self.said = False               # the run printed its "interrupted" line
        self.finished = False           # the run said it is ending by itself
        self._buf = b""

    def _on_signal(self, signum, frame):
        self.signals.append(signum)

    def wait(self, old_mask) -> int:
        """Watch the run to its end; returns the program's exit code."""
        from laserpose.cli.signals import SIGNALS
        wake_r, wake_w = os.pipe()
        os.set_blocking(wake_w, False)
        signal.set_wakeup_fd(wake_w, warn_on_full_buffer=False)
        for sig in SIGNALS:
            try:
                signal.signal(sig, self._on_signal)
            except (ValueError, OSError):
                pass
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        first, deadline, forwarded = 0, None, 0
        while True:
            timeout = None if deadline is None or self.state != "run" else max(0.0, deadline - time.monotonic())
            try:
                ready, _, _ = select.select([self.journal, wake_r], [], [], timeout)
            except InterruptedError:
                ready = []
            if wake_r in ready:
                os.read(wake_r, 512)
            while forwarded < len(self.signals):   # each one on to the run, which notes it
                sig = self.signals[forwarded]
                forwarded += 1
                if not first:
                    first, deadline = sig, time.monotonic() + GRACE_S
                try:
                    os.kill(self.pid, sig)
                except ProcessLookupError:
                    pass
            if self.journal in ready and not self._read():
                break   # the run closed its end: it is exiting
            if deadline is not None and self.state == "run" and time.monotonic() >= deadline:
                self._end_run()
                self._drain()   # what the run noted up to its end (a last temporary file, its "Q")
                self._clean()
                if not self.said:
                    _say(f"interrupted ({signal.Signals(first).name}); no output written")
                return 128 + first
        status = _waitpid(self.pid)
        if os.WIFEXITED(status) and self.finished:
            return os.WEXITSTATUS(status)
        self._drain()
        self._end_groups()
        if self.state == "run":
            self._clean()
        if os.WIFEXITED(status):
            return _unfinished(os.WEXITSTATUS(status), self.state)
        return _death(os.WTERMSIG(status), self.state)

    def _read(self) -> bool:
        data = os.read(self.journal, 65536)
        if not data:
            return False
        self._buf += data
        *records, self._buf = self._buf.split(b"\0")
        for rec in records:
            kind, arg = rec[:1], os.fsdecode(rec[1:])
            if kind == b"T":
                self.temps.append(arg)
            elif kind == b"D":
                self.folders.append(arg)
            elif kind == b"d" and arg in self.folders:
                self.folders.remove(arg)
            elif kind == b"X":
                self.trees.append(arg)
            elif kind == b"x" and arg in self.trees:
                self.trees.remove(arg)
            elif kind == b"G":
                self.groups.append(int(arg))
            elif kind == b"g" and int(arg) in self.groups:
                self.groups.remove(int(arg))
            elif kind == b"C":
                self.state = "commit"
            elif kind == b"E":
                self.state = "done"
            elif kind == b"R":   # the commit failed and was undone: the run goes on cleaning up
                self.state = "run"
            elif kind == b"Q":   # the run has said it was interrupted
                self.said = True
            elif kind == b"Z":
                self.finished = True
        return True

    def _drain(self) -> None:
        os.set_blocking(self.journal, False)
        try:
            while self._read():
                pass
        except BlockingIOError:
            pass

    def _end_run(self) -> None:
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        _waitpid(self.pid)
        self._end_groups()

    def _end_groups(self) -> None:
        for g in self.groups:
            try:
                os.killpg(g, signal.SIGKILL)
            except OSError:
                pass

    def _clean(self) -> None:
        """Remove what the run had begun to write (its outputs were not moved into place)."""
        import shutil
        for t in self.temps:
            try:
                os.unlink(t)
            except OSError:
                pass
        for d in self.trees:
            shutil.rmtree(d, ignore_errors=True)
        for d in reversed(self.folders):
            try:
                os.rmdir(d)
            except OSError:
                pass


def _waitpid(pid: int) -> int:
    while True:
        try:
            return os.waitpid(pid, 0)[1]
        except InterruptedError:
            continue
        except ChildProcessError:
            return 0


def _say(text: str) -> None:
    try:
        print(f"laserpose: {text}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _death(sig: int, state: str) -> int:
    """Say how the run died of signal ``sig``; returns the exit code."""
    name = signal.Signals(sig).name
    written = "no output written" if state == "run" else "its outputs were already in place"
    if sig in _CRASH and memory_limit() is not None:
        _say(f"error: {memory_message(f'the run stopped ({name})')}; {written}")
        return 2
    if sig == signal.SIGKILL:
        _say(f"the run was killed (SIGKILL: the system's out-of-memory killer, or kill -9); {written}")
        return 128 + sig
    _say(f"internal error: the run died of {name}; {written}")
    return 1


def _unfinished(code: int, state: str) -> int:
    """Say that the run exited with ``code`` before it finished; returns the exit code."""
    written = "no output written" if state == "run" else "its outputs were already in place"
    if memory_limit() is not None:
        _say(f"error: {memory_message(f'the run stopped (exit code {code})')}; {written}")
        return 2
    _say(f"internal error: the run ended with exit code {code} before it finished; {written}")
    return 1
