"""Library use: importing laserpose and running its pipeline leaves the process as it found it.

The ``laserpose`` program (``cli.script``) may tune its own process (signals, malloc, the
plain-Python switch, numpy's huge pages, a numba set-up without scipy); a Python caller of the
library must find its environment, signal handlers, ``sys.meta_path``, numba's settings, numba's
classes and numba's event listeners as they were.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_STATE = r'''
import os, signal, sys
def state():
    from numba.core import caching, config, dispatcher, event
    sigs = {}
    for s in signal.valid_signals():
        try:
            sigs[int(s)] = signal.getsignal(s)
        except (ValueError, OSError):
            pass
    classes = {}
    for mod in (dispatcher, caching):
        for name, c in vars(mod).items():
            if isinstance(c, type) and c.__module__ == mod.__name__:
                classes[f"{mod.__name__}.{name}"] = dict(vars(c))
    return {
        "env": dict(os.environ),
        "signals": sigs,
        "meta_path": list(sys.meta_path),
        "numba_config": {k: repr(getattr(config, k)) for k in dir(config) if k.isupper()},
        "numba_classes": classes,
        "numba_listeners": {k: list(v) for k, v in event._registered.items() if v},
    }
def same(a, b):
    bad = [k for k in a if a[k] != b[k]]
    for k in bad:
        if isinstance(a[k], dict):
            diff = sorted(set(a[k].items()) ^ set(b[k].items()), key=repr) if k != "numba_classes" else \
                [c for c in a[k] if a[k][c] != b[k].get(c)]
            print(k, diff[:10], file=sys.stderr)
        else:
            print(k, a[k], b[k], file=sys.stderr)
    return not bad
'''


def _python(code: str, tmp_path, **env_extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "LASERPOSE_"))
           and k not in ("NUMPY_MADVISE_HUGEPAGE", "_RJEM_MALLOC_CONF")}
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.update(env_extra)
    return subprocess.run([sys.executable, "-c", _STATE + code], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=900)


def test_importing_laserpose_changes_nothing(tmp_path):
    p = _python("before = dict(os.environ), list(sys.meta_path)\n"
                "import pkgutil, importlib, laserpose\n"
                "for m in pkgutil.walk_packages(laserpose.__path__, 'laserpose.'):\n"
                "    if not m.name.endswith('__main__'):\n"
                "        importlib.import_module(m.name)\n"
                "assert (dict(os.environ), list(sys.meta_path)) == before\n"
                "print('ok')\n", tmp_path)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-3000:]


def test_library_use_leaves_the_process_as_it_was(tmp_path):
    """Read, optimise, linearise, post, verify (compiled kernels), and the CLI's main() on the demo:
    the process's environment, signals, meta path and numba's settings, classes and event
    listeners are as before."""
    code = r'''
import numpy, numba, polars   # the libraries' own imports are theirs: the baseline is after them
before = state()
from laserpose.core.demo import demo_csv_text
from laserpose.core.linearise import linearise_result
from laserpose.core.program import optimize
from laserpose.core.summary import cutting_mask, summarize
from laserpose.io.clcsv import parse_cl_csv
from laserpose.machine import load_machine
from laserpose.nc.post import DIALECTS, NCOptions, program_blocks
from laserpose.nc.verify import verify_program
m = load_machine("esamo-2545")
cl = parse_cl_csv(demo_csv_text(), "demo.csv")
res = optimize(cl, m, "global", "absolute")
lin = linearise_result(res, "joint", 0.01, 0.05, cutting=cutting_mask(res))
text = program_blocks(res, DIALECTS["linuxcnc"], NCOptions.of(m, output="joint", tip_tol_mm=0.01), lin).text()
assert summarize(res)["points"] == cl.n
import laserpose.cli
code = laserpose.cli.main(["demo", "--out", "d"])
assert code == 0, code
after = state()
assert same(before, after)
print("ok")
'''
    p = _python(code, tmp_path)
    assert p.returncode == 0 and p.stdout.strip().splitlines()[-1] == "ok", p.stderr[-3000:]
