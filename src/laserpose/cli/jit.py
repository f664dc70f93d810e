"""Compiled or interpreted: a small run skips numba's compile.

The hot loops are numba kernels, cached after their first compile. That compile takes minutes of
CPU on a 2-core machine (benchmarks/README.md), once per install, and even loading the cache
costs about a second; the same kernels run as plain Python (as numba's ``NUMBA_DISABLE_JIT``
would run them, the same source, the same results to the last bit) in 1-5 s on inputs of up to
about a thousand CL points. Not the planner model's (:func:`laserpose.core.jit.njit_always`): their
work is the program's time on the machine, which a small file can make an hour. So the ``laserpose`` program runs the kernels interpreted where its inputs are small
(``laserpose demo``, and files of less than :data:`SMALL_BYTES` together) and compiled otherwise.

``LASERPOSE_JIT=on`` or ``off`` overrides the choice; a ``NUMBA_DISABLE_JIT`` the user has set is
kept. Only the program chooses (:func:`laserpose.cli.script`): library callers and
:func:`laserpose.cli.main` keep numba as they find it.
"""

from __future__ import annotations

import os
import sys

#: Input files of a run smaller than this together (bytes; about 900 CL CSV rows, 1,500 APT GOTOs)
#: run the kernels interpreted: at this size interpreted and compiled-from-cache take about as long.
SMALL_BYTES = 100_000
#: The environment variable that overrides the choice: ``on`` (compiled), ``off`` (interpreted), ``auto``.
ENV = "LASERPOSE_JIT"


def input_bytes(args) -> int:
    """Bytes of the input files named by parsed arguments ``args`` (0 for a file that is not there)."""
    total = 0
    for name in ("cl_file", "program"):
        path = getattr(args, name, None)
        if path is None:
            continue
        try:
            total += os.stat(path).st_size
        except (OSError, ValueError):
            pass   # the reader says what is wrong with it
    return total


def interpreted(args, environ=os.environ) -> bool:
    """Whether a run with parsed arguments ``args`` should run its kernels as plain Python.

    ``demo`` (101 CL points) always does; ``optimize``, ``compare`` and ``verify`` do where
    :func:`input_bytes` is below :data:`SMALL_BYTES`, and ``--cone`` (SPEC 12) is not above 0 (the
    machine file's ``[cut] cone_deg`` is not read here). ``environ[ENV]`` = ``on`` / ``off`` decides
    instead; any other value than those and ``auto`` is ignored.
    """
    choice = environ.get(ENV, "auto").strip().lower()
    if choice in ("on", "1", "yes"):
        return False
    if choice in ("off", "0", "no"):
        return True
    if args.command in ("demo", "compile"):   # (compile's own children compile)
        return True
    cone = getattr(args, "cone", None)
    if cone is not None and cone > 0:
        # SPEC 12: about 130 candidates a near-pole point where a plain run has 4 (a 121-point
        # near-pole pass, compare --cone 0.5: 120 s interpreted, 3.1 s compiled from the cache)
        return False
    return input_bytes(args) < SMALL_BYTES


def choose(argv: list[str] | None) -> bool:
    """Before any kernel module is imported: for a small run (:func:`interpreted`) laserpose's
    kernels become their plain Python functions (:data:`laserpose.core.jit.INTERPRETED`; numba's
    ``NUMBA_DISABLE_JIT`` is not set: the planner model's kernels, whose work is the program's
    machine time, are compiled all the same, and numba's own functions must be for them).

    Returns whether the kernels will run interpreted, or None where the arguments do not parse or
    name no command (``--help``, ``--version``, a usage error: the CLI reports them, and no kernel
    runs). Does nothing where numba is imported already or the user has set ``NUMBA_DISABLE_JIT``.
    """
    if "numba" in sys.modules or "NUMBA_DISABLE_JIT" in os.environ:
        return os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
    import contextlib
    import io

    from laserpose.cli.commands import _parser
    try:   # quietly: a usage error, --help or --version is the CLI's to print, once
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            args = _parser().parse_args(argv)
    except SystemExit:
        return None
    if not getattr(args, "command", None):
        return None
    if not interpreted(args):
        return False
    from laserpose.core import jit
    jit.INTERPRETED = True     # (laserpose's kernels only; numba's own functions stay compiled)
    return True


#: Packages numba imports, when it is set up for a compile or a cache load, only to offer what no
#: laserpose kernel uses: scipy's BLAS/LAPACK wrappers (``np.dot``, ``np.linalg``) and cffi.
UNUSED_BY_KERNELS = ("scipy", "cffi")
#: The numba modules that import them.
_NUMBA_OPTIONAL = ("numba.np.arraymath", "numba.core.typing.cffi_utils")


class _Hide:
    """A meta-path finder under which the packages of :data:`UNUSED_BY_KERNELS` are not found."""

    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in UNUSED_BY_KERNELS:
            raise ModuleNotFoundError(f"hidden from numba's set-up: {name}", name=name)
        return None


def set_up_numba_lean() -> None:
    """Before the first kernel runs compiled: import the numba modules of :data:`_NUMBA_OPTIONAL`
    while scipy and cffi cannot be found, so that numba does without them (their imports cost
    about 0.3 s of a run's start where they are installed, e.g. with the test extras). Nothing
    else is hidden, and only while these imports run; where they are imported already, nothing
    changes. The kernels use neither package (tests/test_jit.py runs the program both ways)."""
    if all(m in sys.modules for m in _NUMBA_OPTIONAL) or any(m in sys.modules for m in UNUSED_BY_KERNELS):
        return
    hide = _Hide()
    sys.meta_path.insert(0, hide)
    try:
        import importlib
        for m in _NUMBA_OPTIONAL:
            importlib.import_module(m)
    finally:
        sys.meta_path.remove(hide)

