"""The command line: ``laserpose optimize | compare | demo | verify`` (:mod:`.commands`).

Importing this package changes nothing, nor does :func:`main` (a function: it returns the exit
code; the signals it takes over for the run (:mod:`.signals`) are given back, and the numba
event listener of the compile notice is unregistered). Everything the ``laserpose`` program does
to its own process lives in :func:`script` (the ``laserpose`` program and ``python -m
laserpose``), before the heavy imports: it runs the work in a child process that it watches
(:mod:`.supervise`: a signal ends the run within a second, a run that dies is reported), takes over
the signals for good (from then on a Ctrl-C,
even during the imports, ends the run cleanly at its next checkpoint), turns numpy's transparent
huge pages off and polars' allocator's retention of freed memory, has glibc's malloc keep freed
memory for the next arrays (:func:`_keep_freed_memory`), and chooses whether the run's kernels are
compiled or interpreted (:mod:`.jit`: a small run skips numba's compile; ``NUMBA_DISABLE_JIT``).
Library use (:mod:`laserpose.api`) does none of this.
"""

from __future__ import annotations

import os
import sys


def _program_environment() -> None:
    """The ``laserpose`` program only (:func:`script`), before numpy and polars are imported."""
    # No transparent huge pages for numpy's big arrays. With the usual kernel setting (THP
    # "madvise", defrag "madvise") every 2 MiB fault may compact memory first, which costs a large
    # run more than 4 KiB pages do (benchmarks/README.md). A value the user has set is kept.
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
    # polars' allocator (jemalloc) gives freed pages back at once instead of keeping them for
    # 10 s; else reading a 1e6-point CSV leaves 150 MB held to the end of the run.
    os.environ.setdefault("_RJEM_MALLOC_CONF", "dirty_decay_ms:0,muzzy_decay_ms:0")


def _run(argv, choose_jit: bool = False):
    if choose_jit:   # before numba is imported: a small run skips its compile (cli/jit.py)
        from laserpose.cli.jit import choose, set_up_numba_lean
        if choose(argv) is not None:   # None: --help, --version or a usage error, which need no numba
            set_up_numba_lean()        # (a small run compiles the planner model's kernels too)
    from laserpose.cli.commands import run
    return run(argv)


def _keep_freed_memory() -> bool:
    """glibc's malloc: serve large arrays from the heap and keep what is freed there for the next
    ones, instead of a fresh mmap for each and a page fault for each of its pages. A 1e6-point run
    allocates and frees arrays of 8-170 MB in every stage: the program kind (joint) took 5.2e5
    page faults and 1.1-2.6 s of system time, now 3.6e5 and 0.75-1.1 s, its peak memory 12 MB more
    (benchmarks/README.md). The program ends with ``os._exit``, so nothing is given back at the end
    either. Only for the ``laserpose`` program (:func:`script`), and only where the C library is
    glibc; returns whether it took effect."""
    import ctypes
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_max = -1, -4
    return bool(mallopt(m_mmap_max, 0)) and bool(mallopt(m_trim_threshold, 2 ** 31 - 1))


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default: ``sys.argv[1:]``); returns the exit code (SPEC 7)."""
    from laserpose.cli.signals import install_signal_handlers
    restore = install_signal_handlers()   # before the heavy imports (numpy, numba, polars)
    try:
        return _run(argv)
    finally:
        restore()


def script() -> None:
    """The ``laserpose`` program: :func:`main`, then exit at once with its code.

    The signals stay noted (and ignored) to the very end: a signal after the run's last checkpoint
    (its outputs are in place) changes nothing, where Python's shutdown, which puts the default
    handlers back, would die of it with nothing said. Skipping that shutdown (all threads are done,
    output streams are flushed) also saves freeing a large run's memory piece by piece.
    """
    from laserpose.cli.signals import install_signal_handlers
    from laserpose.cli.supervise import finished, supervise
    unblock = supervise()   # the parent watches from here and exits with the run's code
    install_signal_handlers()
    unblock()
    _program_environment()
    _keep_freed_memory()
    try:
        code = _run(None, choose_jit=True)
    except SystemExit as exc:   # argparse: --help, --version, a usage error
        code = exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 1
        if not isinstance(exc.code, (int, type(None))):
            print(exc.code, file=sys.stderr)
    except BaseException as exc:   # the imports, outside the run's own handling: under a memory limit
        from laserpose.cli.supervise import failure, memory_limit, memory_message
        if isinstance(exc, KeyboardInterrupt) or memory_limit() is None or os.environ.get("LASERPOSE_DEBUG"):
            raise
        print(f"laserpose: error: {memory_message(failure(exc))}; no output written", file=sys.stderr)
        code = 2
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    finished(code)
    os._exit(code)
