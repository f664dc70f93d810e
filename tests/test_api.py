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
    """read_cl, load_machine, optimize, write_nc, verify (compiled kernels), and the CLI's main() on the demo:
    the process's environment, signals, meta path and numba's settings, classes and event
    listeners are as before."""
    code = r'''
import numpy, numba, polars   # the libraries' own imports are theirs: the baseline is after them
before = state()
import laserpose
from laserpose.core.demo import demo_csv_text
with open("loop.csv", "w") as f:
    f.write(demo_csv_text())
m = laserpose.load_machine("esamo-2545")
cl = laserpose.read_cl("loop.csv", m)
run = laserpose.optimize(cl, m, "global", "absolute")
run.write_nc("loop.ngc")
run.write_axes_csv("loop.csv.axes")
assert run.totals["points"] == cl.n
assert laserpose.verify("loop.ngc", cl, m).ok
import laserpose.cli
code = laserpose.cli.main(["demo", "--out", "d"])
assert code == 0, code
after = state()
assert same(before, after)
print("ok")
'''
    p = _python(code, tmp_path)
    assert p.returncode == 0 and p.stdout.strip().splitlines()[-1] == "ok", p.stderr[-3000:]


# --- the API gives what the CLI gives ----------------------------------------------------------

import pytest  # noqa: E402

import laserpose  # noqa: E402
from clirun import run_main  # noqa: E402
from realcases import real_cases_dir  # noqa: E402


def test_the_api_names():
    assert set(laserpose.__all__) >= {"read_cl", "load_machine", "optimize", "verify"}
    for name in ("read_cl", "load_machine", "optimize", "verify"):
        f = getattr(laserpose, name)
        assert f.__doc__ and "Parameters" in f.__doc__ and "Returns" in f.__doc__, name
    with pytest.raises(AttributeError):
        laserpose.no_such_name


def _demo_csv(tmp_path):
    from laserpose.core.demo import demo_csv_text
    p = tmp_path / "loop.csv"
    p.write_text(demo_csv_text())
    return p


CASES = [("demo", [], {}),
         ("demo", ["--method", "local", "--output", "tcp", "--dialect", "iso", "--block-numbers", "--rapid", "g0",
                   "--kinetic", "signed", "--tip-tol", "0.02"],
          dict(method="local", output="tcp", dialect="iso", block_numbers=True, rapid="g0", kinetic="signed",
               tip_tol_mm=0.02)),
         ("nx_inch_variable_axis.cls", ["--cl-frame", "absolute", "--work-offset", "2000,1200,-200"],
          dict(cl_frame="absolute", work_offset_mm=(2000, 1200, -200))),
         ("swcam_tilted_3plus2.apt", ["--work-offset", "2000,1200,-200", "--allow-swings", "--dialect", "sinumerik"],
          dict(work_offset_mm=(2000, 1200, -200), allow_swings=True, dialect="sinumerik"))]


@pytest.mark.parametrize("name, argv, kw", CASES, ids=["demo", "demo-options", "nx-absolute", "swcam-swings"])
def test_api_and_cli_write_the_same_bytes(tmp_path, capsys, name, argv, kw):
    """``laserpose optimize`` and ``laserpose.optimize`` on the same inputs: the same NC program,
    axes CSV and summary JSON, byte for byte, the same totals; ``laserpose.verify`` of the
    program passes as ``laserpose verify`` does."""
    if name == "demo":
        cl_path = _demo_csv(tmp_path)
    else:
        real = real_cases_dir()
        if real is None:
            pytest.skip("no ../shared/real-cases")
        cl_path = real / "cl" / name
    nc, axes, summ = tmp_path / "cli.nc", tmp_path / "cli-axes.csv", tmp_path / "cli.json"
    code, out, err = run_main(capsys, "optimize", cl_path, "--nc", nc, "--axes-csv", axes, "--summary-json", summ,
                              *argv)
    assert code == 0, err
    m_kw = {k: kw[k] for k in ("allow_swings", "work_offset_mm") if k in kw}
    r_kw = {k: kw[k] for k in ("cl_frame",) if k in kw}
    o_kw = {k: v for k, v in kw.items() if k not in m_kw and k not in r_kw}
    machine = laserpose.load_machine("esamo-2545", **m_kw)
    cl = laserpose.read_cl(str(cl_path), machine, **r_kw)
    run = laserpose.optimize(cl, machine, **o_kw)
    assert run.nc_program() == nc.read_bytes()
    assert run.axes_csv() == axes.read_bytes()
    assert run.summary_json() == summ.read_bytes()
    import json
    s = json.loads(summ.read_text())
    assert run.totals["total_energy_j"] == s["total_energy_j"] and run.totals["points"] == cl.n
    assert run.totals["cycle_time_s"] == s["cycle_time_s"]
    assert run.poses["b_deg"].shape == (cl.n,)
    # the files the API writes are the same bytes
    run.write_nc(str(tmp_path / "api.nc"))
    run.write_axes_csv(str(tmp_path / "api-axes.csv"))
    assert (tmp_path / "api.nc").read_bytes() == nc.read_bytes()
    assert (tmp_path / "api-axes.csv").read_bytes() == axes.read_bytes()
    v_kw = {k: kw[k] for k in ("output", "tip_tol_mm", "dialect") if k in kw}
    rep = laserpose.verify(str(nc), cl, machine, **v_kw)
    assert rep.ok, rep.problems[:3]
    v_argv = [a for a in argv if a in ("--allow-swings", "--cl-frame", "absolute")]
    for opt in ("--work-offset", "--output", "--tip-tol", "--dialect"):
        if opt in argv:
            v_argv += [opt, argv[argv.index(opt) + 1]]
    code, out, err = run_main(capsys, "verify", nc, cl_path, *v_argv)
    assert code == 0, err
    assert out.strip() == rep.format().strip()


def test_api_errors_are_input_errors(tmp_path):
    from laserpose.errors import InputError
    machine = laserpose.load_machine()
    cl = laserpose.read_cl(str(_demo_csv(tmp_path)), machine)
    for kw in (dict(method="best"), dict(kinetic="none"), dict(tip_tol_mm=-1.0), dict(axis_tol_deg=float("nan")),
               dict(tip_tol_mm=1e9), dict(dialect="heidenhain"), dict(rapid="g2"), dict(output="pivot")):
        with pytest.raises(InputError):
            laserpose.optimize(cl, machine, **kw)
    with pytest.raises(InputError, match="work_offset_mm"):
        laserpose.load_machine(work_offset_mm=(1, 2))
    with pytest.raises(InputError):
        laserpose.load_machine("no-such-machine")
    with pytest.raises(InputError, match="format"):
        laserpose.read_cl(str(tmp_path / "loop.csv"), format="xls")
    with pytest.raises(InputError):
        laserpose.read_cl(str(tmp_path / "missing.csv"))


def test_the_docs_example_runs(tmp_path, monkeypatch):
    """docs/api.md's first example, as written."""
    text = (ROOT / "docs" / "api.md").read_text("utf-8")
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/api.md", "exec"), {})
    assert (tmp_path / "loop.ngc").read_bytes().count(b"\n") > 100
    assert (tmp_path / "loop-axes.csv").exists()
