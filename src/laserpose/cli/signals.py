"""Signal handling of the CLI: a signal ends a run at its next checkpoint, with no output moved into place.

A Python signal handler runs between two bytecodes of the main thread, wherever that is: inside
importlib, inside a ctypes callback (numba loading a cached kernel), inside the wait of a thread
pool. Raising ``KeyboardInterrupt`` there crashed runs (``SystemError`` from a numba dispatcher,
segfaults), printed tracebacks and hung ``optimize`` (a writer thread stuck on an import lock).
So the handler raises nothing: it only notes the signal
(:func:`laserpose.io.files.mark_interrupted`), and the CLI calls
:func:`laserpose.io.files.checkpoint` between its stages (after reading, after the pose choice,
around each output, before the commit), which raises ``Interrupted`` there; the CLI then removes
what it wrote and exits 128 + the signal number (130 for Ctrl-C). A stage that is one compiled
kernel finishes first (well under a second for a million points); a second signal changes
nothing (SIGQUIT, Ctrl-\\, still stops the process at once, as it always does).
"""

from __future__ import annotations

import signal
import threading

from laserpose.io.files import clear_interrupted, mark_interrupted

#: Signals whose default action ends the process: each ends a run at its next checkpoint.
#: (Python already ignores SIGPIPE and SIGXFSZ; SIGQUIT keeps its default, a hard stop.)
SIGNALS = tuple(getattr(signal, name) for name in
                ("SIGINT", "SIGTERM", "SIGHUP", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGVTALRM", "SIGPROF")
                if hasattr(signal, name))


def _on_signal(signum, frame):
    # Only note it (module notes): no exception, no I/O.
    mark_interrupted(signum)


def install_signal_handlers():
    """Note every signal of :data:`SIGNALS` from now on (main thread only); forget earlier ones.

    Returns a function that restores the previous handlers; elsewhere than in the main thread
    nothing is installed.
    """
    clear_interrupted()
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    old = {}
    for sig in SIGNALS:
        try:
            old[sig] = signal.signal(sig, _on_signal)
        except (ValueError, OSError):
            pass

    def restore():
        for sig, handler in old.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
    return restore
