"""The build of laserpose: setuptools', plus its numba kernels compiled into the wheel.

``pip install .`` builds a wheel and installs it. Here the wheel's ``build_py`` step also runs
``laserpose compile`` (:mod:`laserpose.cli.warm`) on the copied sources, so that numba's cache of
every kernel a run uses (``__pycache__/*.nbi``, ``*.nbc`` beside each module, numba's in-tree
cache) goes into the wheel and the first large run after the install loads them instead of
compiling them (minutes of CPU). numba keys that cache on the module's content, the Python and
numba versions and this CPU (:mod:`laserpose.core.jit` adds numpy's and llvmlite's versions, from
``laserpose/_kernels.json``), so where any of them differ the kernels compile at the first run, as
without it. Not for an editable install (its sources are the tree's, cached at their first run)
or where ``LASERPOSE_NO_PRECOMPILE=1``.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time

from setuptools import setup
from setuptools.command.build_py import build_py


class build_py_with_kernels(build_py):
    """``build_py``, then the kernels compiled into the build's copy of the package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("LASERPOSE_NO_PRECOMPILE", "") not in ("", "0"):
            return
        lib = os.path.abspath(self.build_lib)
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
        env["PYTHONPATH"] = lib + os.pathsep + env.get("PYTHONPATH", "") if env.get("PYTHONPATH") else lib
        t0 = time.perf_counter()
        sys.stderr.write("laserpose: compiling the numba kernels into the wheel (a few minutes, once) ...\n")
        p = subprocess.run([sys.executable, "-m", "laserpose.cli.warm", "--into-build"], env=env, cwd=lib,
                           stdin=subprocess.DEVNULL, capture_output=True, text=True)
        if p.returncode != 0:   # the package works without it: its first large run compiles
            sys.stderr.write(f"laserpose: the kernels were not compiled into the wheel (exit {p.returncode}); "
                             f"they compile at the first large run:\n{p.stderr[-2000:]}\n")
            return
        sys.stderr.write(f"laserpose: kernels compiled in {time.perf_counter() - t0:.0f} s\n")


setup(cmdclass={"build_py": build_py_with_kernels})
