"""The decorator of every laserpose kernel: numba's ``njit``, cached where a folder can be written.

``njit(cache=True, ...)`` is numba's. numba caches a compiled kernel in ``NUMBA_CACHE_DIR``, else
beside its source (``__pycache__``), else in the user's cache folder (``~/.cache/numba``), and
refuses to decorate it where none of them can be written (a read-only install run by a user
without a writable HOME: ``RuntimeError: cannot cache function``). Only then does this decorator
step in, for this kernel alone: its cache goes to a folder of this user in the temporary directory
(``laserpose-numba-UID``, mode 0700, used only if it is this user's own and nobody else may write
it), and where even that cannot be written the kernel runs uncached (compiled at every run).

A wheel built by ``pip install .`` carries the kernels compiled (``setup.py``): numba's cache
beside the installed modules, which numba keys on each module's content, the Python, numba's
version and the CPU. Where the numpy or llvmlite that compiled them (``_kernels.json`` beside the
package) is not this process's, each kernel gets a cache in numba's other folders (``NUMBA_CACHE_DIR``,
else the user's), never the package's (:func:`shipped_kernels_apply`).

Nothing of numba's is changed for anyone else: no environment variable, no setting of
``numba.config``, no class; the kernel's dispatcher gets its own cache object
(``tests/test_api.py`` checks that library use leaves the process as it found it).
"""

from __future__ import annotations

import os


#: Set by the ``laserpose`` program before any kernel module is imported, for a small input
#: (:mod:`laserpose.cli.jit`): the kernels of :func:`njit` are then the plain Python functions
#: (what numba's ``NUMBA_DISABLE_JIT`` makes of them, without setting it for numba's own
#: functions, other numba users or child processes); those of :func:`njit_always` are compiled.
INTERPRETED = False


def njit(**options):
    """numba's ``njit(**options)`` (a decorator factory; every kernel passes ``cache=True``),
    with the fallback of this module's docstring where numba finds no cache folder; the function
    itself where :data:`INTERPRETED`."""
    return _njit(options, INTERPRETED)


def njit_always(**options):
    """:func:`njit` for kernels whose work grows with what the input asks for rather than with
    its size: the planner model's servo loop and the path search over its periods (a 20 kB CL file
    can ask for an hour of machine time, 3.6 million periods, tens of us each as plain Python).
    They are compiled also where the program runs a small input's kernels as plain Python
    (:data:`INTERPRETED`); a ``NUMBA_DISABLE_JIT`` a user sets holds for them too. Such a kernel
    may call only kernels of its kind."""
    return _njit(options, False)


#: What ``parallel=True`` means for a laserpose kernel: its ``prange`` loops run on all cores, and
#: nothing else is made parallel (numba's other rewrites turn each array statement, ``np.zeros``,
#: ``np.full``, ``.copy()``, ``.any()``, into a parallel loop of its own: compile time, about a
#: third of a parallel kernel's, for arrays that the kernels fill in a few milliseconds at most;
#: the kernels' results do not depend on it: no float reduction is made parallel by them).
PRANGE_ONLY = {"comprehension": False, "reduction": False, "inplace_binop": False, "setitem": False,
               "numpy": False, "stencil": False, "fusion": False, "prange": True}


def column(v, n: int):
    """``v``, a number or an array of ``n`` (or one that broadcasts to it), as a writable C-contiguous
    float array of ``n``: what a kernel takes, whatever the caller had. numba compiles a kernel
    apart for a read-only array (``np.broadcast_to`` makes one), so one signature for every input
    (a CL file with feeds or without, CSV or APT) is one compile, and one entry of the cache that
    ``laserpose compile`` fills."""
    import numpy as np
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        a = np.broadcast_to(a, (n,))
    a = np.ascontiguousarray(a)
    return a if a.flags.writeable else a.copy()


def kernel_versions() -> dict:
    """What a compiled kernel depends on besides its source, the Python, numba's version and the
    CPU (numba's cache keys on those): numpy's and llvmlite's versions."""
    import llvmlite
    import numpy
    return {"numpy": numpy.__version__, "llvmlite": llvmlite.__version__}


#: Beside the package's ``__init__.py`` in a wheel built with its kernels (``setup.py``): the
#: versions they were compiled with (:func:`kernel_versions`).
SHIPPED = "_kernels.json"


def shipped_path() -> str:
    """Where :data:`SHIPPED` goes in this copy of the package."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), SHIPPED)


_SHIPPED: list = []   # [whether the kernels of a wheel built with them apply here], found once


def shipped_kernels_apply() -> bool:
    """False where this install's wheel was built with its kernels in numba's in-tree cache
    (``setup.py``, ``_kernels.json`` beside the package) by a numpy or llvmlite other than this
    process's: those kernels are then not loaded (numba's cache would not see the difference); True
    otherwise."""
    if not _SHIPPED:
        import json
        try:
            with open(shipped_path()) as f:
                built = json.load(f)
        except (OSError, ValueError):
            built = None
        _SHIPPED.append(built is None or built == kernel_versions())
    return _SHIPPED[0]


def _njit(options, plain):
    import numba

    if options.get("parallel") is True:   # (an instance: numba empties a dict as it reads it, at each compile)
        from numba.core.cpu import ParallelOptions
        options = dict(options, parallel=ParallelOptions(dict(PRANGE_ONLY)))

    def decorate(func):
        if plain:
            return func
        if not options.get("cache"):
            return numba.njit(**options)(func)
        in_tree = shipped_kernels_apply()   # else numba's own cache folders but the package's
        if in_tree:
            try:
                return numba.njit(**options)(func)
            except RuntimeError as exc:   # no locator: no cache folder numba can write
                if "cannot cache" not in str(exc):
                    raise
            in_tree = None
        rest = {k: v for k, v in options.items() if k != "cache"}
        disp = numba.njit(**rest)(func)
        cache = _own_cache(func, in_tree)
        if cache is not None and hasattr(disp, "_cache"):
            disp._cache = cache
        return disp
    return decorate


_FOLDER: list = []   # [the temporary cache folder or None], found once


def _temp_folder() -> str | None:
    """This user's cache folder in the temporary directory, or None where none can be written."""
    if _FOLDER:
        return _FOLDER[0]
    import stat
    import tempfile
    folder = None
    try:
        folder = os.path.join(tempfile.gettempdir(), f"laserpose-numba-{os.getuid()}")
        os.makedirs(folder, mode=0o700, exist_ok=True)
        st = os.lstat(folder)
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o022:
            folder = tempfile.mkdtemp(prefix="laserpose-numba-")   # not ours to trust: a fresh one
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        folder = None
    _FOLDER.append(folder)
    return folder


def _own_cache(func, in_tree):
    """A numba function cache of ``func``: in numba's folders other than the package's own
    (``NUMBA_CACHE_DIR``, the user's cache folder) where ``in_tree`` is False, else (or where none
    of those can be written) in :func:`_temp_folder`; None where none can be written."""
    from numba.core import caching

    base = getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator
    folder = None

    class _TempLocator(base):
        def __init__(self, py_func, py_file):
            super().__init__(py_func, py_file)
            self._cache_path = os.path.join(folder, self.get_suitable_cache_subpath(py_file))

        @classmethod
        def from_function(cls, py_func, py_file):
            nonlocal folder
            folder = _temp_folder()
            if folder is None:
                return None
            return super(base, cls).from_function(py_func, py_file)   # (base's own asks for NUMBA_CACHE_DIR)

    wide = getattr(caching, "UserWideCacheLocator", None) or caching._UserWideCacheLocator

    class _Impl(caching.CompileResultCacheImpl):
        _locator_classes = ([base, wide] if in_tree is False else []) + [_TempLocator]

    class _Cache(caching.FunctionCache):
        _impl_class = _Impl

    try:
        return _Cache(func)
    except RuntimeError:
        return None
