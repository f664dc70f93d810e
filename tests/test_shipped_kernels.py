"""Kernels compiled into the wheel (``setup.py``, issue 24 item 1): ``pip install .`` builds a wheel
whose package holds numba's in-tree cache of every kernel a run uses, so the first large run after
the install loads them. A wheel install writes the files anew (new mtimes, another folder): numba's
cache must load them there all the same (it keys on the source's content), and not where the numpy
or llvmlite they were built with differs from the running one (``core/jit.shipped_kernels_apply``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from realcases import real_cases_dir

ROOT = Path(__file__).resolve().parents[1]


def _copy_package(src: Path, dest: Path, caches: bool = True) -> Path:
    """``src`` (a folder holding ``laserpose``) copied to ``dest`` as a wheel install writes it: the
    bytes only (fresh mtimes), the compiled Python left out, and numba's cache files too unless
    ``caches`` (a build starts from the sources alone)."""
    skip = ("*.pyc",) if caches else ("*.pyc", "*.nbi", "*.nbc", "_kernels.json")
    shutil.copytree(src / "laserpose", dest / "laserpose", copy_function=shutil.copyfile,
                    ignore=shutil.ignore_patterns(*skip))
    return dest


def _env(path: Path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["PYTHONPATH"] = str(path)
    env.update(extra)
    return env


# one small kernel (the C candidates a singular point may take from its neighbours), then its cache's locator
_CALL = r"""
import json, sys
import numpy as np
from laserpose.core import kinematics as k
roff = np.array([0, 2, 4]); rc = np.array([10.0, 190.0, 20.0, 200.0]); s = np.array([0, 1])
k._neighbour_pool(roff, rc, s, np.array([True, True]), s, np.array([True, True]))
d = k._neighbour_pool
loc = d._cache._impl.locator
print(json.dumps({"hits": sum(d.stats.cache_hits.values()), "misses": sum(d.stats.cache_misses.values()),
                  "locator": type(loc).__name__, "path": loc.get_cache_path()}))
"""


def _call(path: Path, **extra) -> dict:
    p = subprocess.run([sys.executable, "-c", _CALL], env=_env(path, **extra), cwd=path, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.splitlines()[-1])


def test_a_kernel_compiled_into_a_package_loads_from_a_copy_of_it_unless_numpy_differs(tmp_path):
    """A kernel compiled into the in-tree cache of one copy of the package (the wheel's build) is
    loaded, not compiled, from a byte copy of it elsewhere (the install); with a ``_kernels.json``
    naming another numpy it is compiled into numba's other cache folder (here ``NUMBA_CACHE_DIR``)
    and the package's own cache files are left as they were."""
    build = _copy_package(ROOT / "src", tmp_path / "build", caches=False)
    first = _call(build)
    assert first["misses"] == 1 and first["hits"] == 0 and first["locator"] == "InTreeCacheLocator", first
    from laserpose.core.jit import kernel_versions
    (build / "laserpose" / "_kernels.json").write_text(json.dumps(kernel_versions()))
    site = _copy_package(build, tmp_path / "site")
    shipped = {p: p.read_bytes() for p in (site / "laserpose").rglob("*.nb[ic]")}
    assert any("_neighbour_pool" in p.name for p in shipped), sorted(p.name for p in shipped)
    again = _call(site)
    assert again["hits"] == 1 and again["misses"] == 0, again
    assert again["path"] == str(site / "laserpose" / "core" / "__pycache__"), again
    (site / "laserpose" / "_kernels.json").write_text(json.dumps(dict(kernel_versions(), numpy="0.0")))
    other = tmp_path / "numba-cache"
    other.mkdir()
    stale = _call(site, NUMBA_CACHE_DIR=str(other))
    assert stale["misses"] == 1 and stale["hits"] == 0, stale
    assert stale["path"].startswith(str(other)), stale
    assert {p: p.read_bytes() for p in (site / "laserpose").rglob("*.nb[ic]")} == shipped
    # (and without NUMBA_CACHE_DIR the user's cache folder, never the package's)
    assert _call(site, NUMBA_CACHE_DIR="")["locator"] != "InTreeCacheLocator"


@pytest.mark.compile
def test_the_wheels_build_step_compiles_what_a_first_run_uses(tmp_path):
    """``python -m laserpose.cli.warm --into-build`` (setup.py's step) on a copy of the package,
    then a byte copy of it (as pip installs the wheel): compiled runs of optimize on the demo loop,
    on a path through the pole and (where the real cases are) on the 800 kB NX file of issue 24,
    then verify and estimate, compile nothing: no run says it compiles (a cold one does, in a pipe)
    and no cache file changes. (A cold compile of every kernel: 3-5 minutes on two cores.)"""
    from laserpose.cli.warm import _POLE_CSV
    from laserpose.core.demo import demo_csv_text
    build = _copy_package(ROOT / "src", tmp_path / "build", caches=False)
    p = subprocess.run([sys.executable, "-m", "laserpose.cli.warm", "--into-build"], env=_env(build), cwd=build,
                       capture_output=True, text=True, timeout=3600)
    assert p.returncode == 0, p.stderr
    site = _copy_package(build, tmp_path / "site")
    assert (site / "laserpose" / "_kernels.json").exists()
    files = {p: p.read_bytes() for p in (site / "laserpose").rglob("*.nb[ic]")}
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "loop.csv").write_text(demo_csv_text())
    (runs / "pole.csv").write_text(_POLE_CSV)
    cases = [["loop.csv"], ["pole.csv"], ["loop.csv", "--output", "tcp", "--dialect", "sinumerik"]]
    real = real_cases_dir()
    if real is not None:
        cases.append([str(real / "cl" / "nx_variable_contour_ust_a2.cls"), "--cl-frame", "absolute", "--machine",
                      str(ROOT / "benchmarks" / "big-travel.toml")])
    env = _env(site, LASERPOSE_JIT="on", LASERPOSE_COMPILE_NOTE="on")
    for k, case in enumerate(cases):
        # (optimize verifies and plans what it writes; the NX file's run is optimize alone)
        for args in (["optimize", *case, "--nc", f"p{k}.nc", "--axes-csv", f"a{k}.csv", "--summary-json", f"s{k}.json"],
                     ["verify", f"p{k}.nc", *case], ["estimate", f"p{k}.nc", *case])[:1 if k == 3 else 3]:
            r = subprocess.run([sys.executable, "-m", "laserpose", *args], env=env, cwd=runs, capture_output=True,
                               text=True, timeout=1800)
            assert r.returncode == 0, (args, r.stderr)
            assert "compiling" not in r.stderr, (args, r.stderr)
    assert {p: p.read_bytes() for p in (site / "laserpose").rglob("*.nb[ic]")} == files
