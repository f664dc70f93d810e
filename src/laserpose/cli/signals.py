"""Signal handling of the CLI: SIGINT and SIGTERM end a run cleanly, with no output moved into place."""

from __future__ import annotations

import signal
import sys

from laserpose.io.files import clear_interrupted, mark_interrupted


def _on_signal(signum, frame):
    # The flag survives where the exception does not: a signal delivered inside a ctypes
    # callback (numba loading a cached kernel) is printed and swallowed there.
    mark_interrupted(signum)
    raise KeyboardInterrupt


def install_signal_handlers():
    """SIGINT and SIGTERM end the run cleanly: no output is moved into place after either.

    Returns a function that restores the previous handlers.
    """
    clear_interrupted()
    try:
        old = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        return lambda: None
    old_hook = sys.unraisablehook

    def hook(unraisable):
        # A signal inside a ctypes callback (numba loading a cached kernel) surfaces here;
        # the flag already records it, so no traceback is printed for it.
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return
        old_hook(unraisable)
    sys.unraisablehook = hook

    def restore():
        for sig, handler in old.items():
            signal.signal(sig, handler)
        sys.unraisablehook = old_hook
    return restore
