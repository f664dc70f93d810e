"""laserpose: minimum-energy B/C poses for 5-axis 3D laser cutting.

The core (``laserpose.core``: kinematics, energy, solver) is pure functions over numpy
arrays; files (``io``), the machine file (``machine``), G-code (``nc``), pictures (``report``)
and the command line (``cli``) sit at the edges and call it. The contract for every number is
``SPEC.md`` (Wu, Deng, Hu, Chinese J. Lasers 40(1) 0103005, 2013).
"""

import os as _os

__version__ = "0.1.0"


def _writable(folder: str) -> bool:
    """Whether a file can be made in ``folder`` (made if missing), as numba tests its cache folders."""
    import tempfile
    try:
        _os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def _numba_cache() -> None:
    """Give numba a cache folder it can write, or none: never fail for want of one.

    numba caches the compiled kernels (``cache=True``) in ``NUMBA_CACHE_DIR``, else beside the
    sources (``__pycache__``), else in the user's cache folder, and refuses to load a module
    where none can be written (a read-only install run by a user without a writable HOME). Then
    a folder of this user in the temporary directory is used (``laserpose-numba-UID``, mode 0700,
    used only if it is this user's own and nobody else may write it); where even that fails the
    kernels run uncached, compiled at every run.
    """
    if _os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    here = _os.path.dirname(_os.path.abspath(__file__))
    user = _os.environ.get("NUMBA_CACHE_DIR")
    if user and _writable(user):
        return
    packages = [here] + [_os.path.join(here, d) for d in sorted(_os.listdir(here))
                         if _os.path.isfile(_os.path.join(here, d, "__init__.py"))]
    if all(_writable(_os.path.join(p, "__pycache__")) for p in packages):
        return
    xdg = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    if _writable(_os.path.join(xdg, "numba")):
        return
    try:
        import tempfile
        folder = _os.path.join(tempfile.gettempdir(), f"laserpose-numba-{_os.getuid()}")
        _os.makedirs(folder, mode=0o700, exist_ok=True)
        st = _os.lstat(folder)
        import stat
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != _os.getuid() or st.st_mode & 0o022:
            folder = tempfile.mkdtemp(prefix="laserpose-numba-")   # not ours to trust: a fresh one
        if _writable(folder):
            _os.environ["NUMBA_CACHE_DIR"] = folder
            import sys
            if "numba.core.config" in sys.modules:   # numba read its settings already
                sys.modules["numba.core.config"].CACHE_DIR = folder
            return
    except OSError:
        pass
    # Nowhere to write: compile at every run (numba's caching turned into a no-op).
    from numba.core import dispatcher

    def enable_caching(self):
        pass

    dispatcher.Dispatcher.enable_caching = enable_caching


_numba_cache()
