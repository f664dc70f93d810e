"""Small runs of the ``laserpose`` program run the kernels interpreted (cli/jit.py), large runs compiled.

The interpreted path is the same source run by Python (numba's ``NUMBA_DISABLE_JIT``), so it must
write byte for byte what the compiled kernels write: checked here on the demo, on generated paths
of every kind in both output modes and kinetic modes, on real CAM files, and on ``verify``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from laserpose.cli import jit
from laserpose.core.demo import demo_loop
from realcases import real_cases_dir

ROOT = Path(__file__).resolve().parents[1]


def _ns(**kw):
    return argparse.Namespace(**kw)


# --- the choice --------------------------------------------------------------------------------

def test_demo_is_interpreted_and_the_size_decides_otherwise(tmp_path):
    small = tmp_path / "small.csv"
    small.write_bytes(b"x" * (jit.SMALL_BYTES - 1))
    big = tmp_path / "big.csv"
    big.write_bytes(b"x" * jit.SMALL_BYTES)
    env = {}
    assert jit.interpreted(_ns(command="demo"), env)
    assert jit.interpreted(_ns(command="optimize", cl_file=str(small)), env)
    assert not jit.interpreted(_ns(command="optimize", cl_file=str(big)), env)
    assert not jit.interpreted(_ns(command="compare", cl_file=str(big)), env)
    # verify: the program and the CL file together
    half = tmp_path / "half.ngc"
    half.write_bytes(b"x" * (jit.SMALL_BYTES // 2 + 1))
    assert jit.interpreted(_ns(command="verify", program=str(half), cl_file=str(small.parent / "none")), env)
    assert not jit.interpreted(_ns(command="verify", program=str(half), cl_file=str(half)), env)
    # --cone (SPEC 12): about 130 candidates a near-pole point, compiled whatever the size
    assert not jit.interpreted(_ns(command="compare", cl_file=str(small), cone=0.5), env)
    assert not jit.interpreted(_ns(command="verify", program=str(half), cl_file=str(small.parent / "none"), cone=0.1), env)
    assert jit.interpreted(_ns(command="optimize", cl_file=str(small), cone=0.0), env)
    assert jit.interpreted(_ns(command="optimize", cl_file=str(small), cone=None), env)
    # a missing file counts 0: the reader reports it
    assert jit.input_bytes(_ns(command="optimize", cl_file=str(tmp_path / "missing.csv"))) == 0


@pytest.mark.parametrize("value, expected", [("on", False), ("ON", False), ("1", False), ("off", True),
                                             ("0", True), ("auto", None), ("bogus", None)])
def test_the_environment_overrides(tmp_path, value, expected):
    big = tmp_path / "big.csv"
    big.write_bytes(b"x" * (2 * jit.SMALL_BYTES))
    for args, auto in ((_ns(command="demo"), True), (_ns(command="optimize", cl_file=str(big)), False)):
        got = jit.interpreted(args, {jit.ENV: value})
        assert got == (auto if expected is None else expected)


def test_a_small_run_compiles_the_planner_only():
    """A small run's kernels are plain Python, but not the planner model's (their work is the
    program's machine time: a 20 kB NX file asked for 2.5 million servo periods a plan and ran
    past the CI's 15 minutes); numba's JIT itself stays on, and no NUMBA_DISABLE_JIT is set for
    the run's children."""
    code = ("import os, sys\n"
            "from laserpose.cli.jit import choose\n"
            "assert choose(['demo']) is True\n"
            "from laserpose.core import linearise, solver\n"
            "from laserpose.nc import replay\n"
            "from laserpose.nc.planner import deviation, linuxcnc29\n"
            "import numba\n"
            "assert not numba.config.DISABLE_JIT and 'NUMBA_DISABLE_JIT' not in os.environ\n"
            "plain = [linearise.linearise, replay._replay_kernel]\n"
            "assert all(type(f).__name__ == 'function' for f in plain), plain\n"
            "kept = [linuxcnc29.run, linuxcnc29.run_groups, linuxcnc29.prepare, deviation._deviations]\n"
            "assert all(hasattr(f, 'signatures') for f in kept), kept\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_choose_leaves_an_imported_numba_alone(monkeypatch):
    import numba  # noqa: F401  (imported by the test process anyway)
    monkeypatch.delenv("NUMBA_DISABLE_JIT", raising=False)
    assert jit.choose(["demo"]) is False
    assert "NUMBA_DISABLE_JIT" not in os.environ


def _imported_by(code_or_args):
    """Modules a fresh interpreter has imported after ``python -c CODE`` or ``python -m laserpose ARGS``
    (``-X importtime`` lists each; its exit code and stdout are not looked at)."""
    cmd = ([sys.executable, "-X", "importtime", "-c", code_or_args] if isinstance(code_or_args, str)
           else [sys.executable, "-X", "importtime", "-m", "laserpose", *code_or_args])
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("NUMBA_DISABLE_JIT", None)
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    return {line.rsplit("|", 1)[1].strip() for line in p.stderr.splitlines() if line.startswith("import time:")
            and "|" in line}, p


def test_importing_the_cli_imports_no_numba():
    mods, p = _imported_by("import laserpose, laserpose.cli, laserpose.cli.commands, laserpose.cli.progress")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "laserpose.cli.commands" in mods   # the list is read right
    assert not {m for m in mods if m.split(".")[0] in ("numba", "llvmlite", "numpy")}


@pytest.mark.parametrize("args, code", [(["--help"], 0), (["--version"], 0), (["optimize", "--help"], 0),
                                        (["optimize"], 2), (["optimize", "x.csv", "--method", "nope"], 2),
                                        (["nope"], 2)])
def test_help_version_and_usage_errors_import_no_numba(args, code):
    """``laserpose --help``, ``--version`` and usage errors run no kernel: neither numba nor numpy is
    imported (numba's import alone took 0.9 s of a 0.44-1.5 s ``--help``)."""
    mods, p = _imported_by(args)
    assert p.returncode == code, p.stderr[-2000:]
    assert "laserpose.cli.commands" in mods
    assert not {m for m in mods if m.split(".")[0] in ("numba", "llvmlite", "numpy")}


# --- the two paths write the same bytes ---------------------------------------------------------

def _env(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("NUMBA_DISABLE_JIT", None)
    env.update(extra)
    return env


def _laserpose(args, cwd, timeout=900, **extra):
    p = subprocess.run([sys.executable, "-m", "laserpose", *map(str, args)], cwd=cwd, env=_env(**extra),
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def _both(tmp_path, args, outs):
    """Run ``laserpose ARGS`` compiled and interpreted, each in its own folder; returns both results
    and the bytes of each output named in ``outs`` (relative to the folder)."""
    res = {}
    for mode in ("on", "off"):
        d = tmp_path / mode
        d.mkdir()
        code, out, err = _laserpose(args, d, LASERPOSE_JIT=mode)
        res[mode] = (code, out, err, {o: (d / o).read_bytes() for o in outs if (d / o).exists()})
    return res


def _same(res):
    (c1, o1, e1, f1), (c2, o2, e2, f2) = res["on"], res["off"]
    assert (c1, o1, e1) == (c2, o2, e2)
    assert sorted(f1) == sorted(f2)
    for name in f1:
        assert f1[name] == f2[name], name
    return c1, f1


def test_demo_interpreted_equals_compiled(tmp_path):
    res = _both(tmp_path, ["demo", "--out", "d"],
                [f"d/{m}{s}" for m in ("global", "local") for s in (".ngc", "-axes.csv", "-summary.json")])
    code, files = _same(res)
    assert code == 0 and len(files) == 6


def _cl_csv(path: Path, kind: str, n: int) -> None:
    """A CL CSV of ``n`` points: the demo loop, or a wavy trim line whose tool axis turns round."""
    if kind == "demo":
        pts = demo_loop(n - 1)
        xyz, ax = pts[:, :3], pts[:, 3:]
    else:
        t = np.linspace(0.0, 1.0, n)
        xyz = np.column_stack([900 + 2700 * t, 1200 + 80 * np.sin(9 * t), 150 + 40 * np.cos(5 * t)])
        tilt = np.radians(10 + 25 * t)
        az = 2 * np.pi * 2 * t
        ax = np.column_stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
    rows = ["x,y,z,i,j,k"] + [",".join(repr(float(v)) for v in (*p, *a)) for p, a in zip(xyz, ax)]
    path.write_text("\n".join(rows) + "\n")


OUTS = ["p.ngc", "p.csv", "p.json"]
WRITE = ["--nc", "p.ngc", "--axes-csv", "p.csv", "--summary-json", "p.json"]


@pytest.mark.parametrize("kind, n, extra", [
    ("demo", 400, ["--output", "tcp", "--method", "local"]),
    ("trim", 300, ["--kinetic", "signed"]),
    ("trim", 300, ["--output", "tcp", "--kinetic", "positive", "--allow-swings"]),
])
def test_generated_paths_interpreted_equal_compiled(tmp_path, kind, n, extra):
    cl = tmp_path / "cl.csv"
    _cl_csv(cl, kind, n)
    assert cl.stat().st_size < jit.SMALL_BYTES
    code, files = _same(_both(tmp_path, ["optimize", cl, *WRITE, *extra], OUTS))
    assert code == 0 and len(files) == 3
    # and verify, the program's own replay, agrees in both paths on the written program
    prog = tmp_path / "on" / "p.ngc"
    (tmp_path / "v").mkdir()
    same = [a for a in extra if a in ("--output", "tcp", "--allow-swings")]
    vcode, _ = _same(_both(tmp_path / "v", ["verify", prog, cl, *same], []))
    assert vcode == 0


REAL_RUNS = [("nx_inch_variable_axis.cls", []), ("swcam_tilted_3plus2.apt", ["--output", "tcp"]),
             ("proe_4axis_inch_multax_HEAD.ncl", ["--output", "tcp"]),
             ("creo_profile_circles.ncl", ["--method", "local"])]


@pytest.mark.parametrize("name, extra", REAL_RUNS)
def test_real_files_interpreted_equal_compiled(tmp_path, name, extra):
    real = real_cases_dir()
    if real is None:
        if os.environ.get("CI") == "true":
            pytest.fail("../shared/real-cases is missing (CI=true: the real CAM files must be there)")
        pytest.skip("no ../shared/real-cases")
    cl = real / "cl" / name
    assert cl.stat().st_size < jit.SMALL_BYTES
    code, files = _same(_both(tmp_path, ["optimize", cl, "--work-offset", "2000,1200,-200", *WRITE, *extra],
                              OUTS))
    assert code == 0 and len(files) == 3


def test_a_small_run_compiles_the_planner_alone(tmp_path):
    """The first ``laserpose demo`` after an install: with an empty numba cache only the planner
    model's kernels are compiled (cached under nc/planner's sources), and the next run compiles
    nothing (writes nothing to the cache); nothing is said about compiling off a terminal."""
    cache = tmp_path / "cache"
    cache.mkdir()
    code, out, err = _laserpose(["demo", "--out", "d"], tmp_path, NUMBA_CACHE_DIR=str(cache), LASERPOSE_COMPILE_NOTE="on")
    assert code == 0, err
    assert "reconfigurations" in out
    files = sorted(p for p in cache.rglob("*") if p.is_file())
    assert files and all(p.name.startswith(("linuxcnc29.", "deviation.", "motion.")) for p in files), files
    assert {p.parent.name.split("_")[0] for p in files} == {"planner"}
    assert "compiling" not in err
    code, out, err = _laserpose(["demo", "--out", "d2"], tmp_path, NUMBA_CACHE_DIR=str(cache))
    assert code == 0, err
    assert sorted(p for p in cache.rglob("*") if p.is_file()) == files


def test_numba_is_set_up_without_scipy_and_cffi_and_they_stay_importable():
    """cli/jit.set_up_numba_lean: numba's optional BLAS and cffi support are left out (the
    compiled runs of this file show the kernels need neither), and only numba's set-up is
    affected: both packages import normally afterwards."""
    code = (
        "import importlib.util, sys\n"
        "there = [m for m in ('scipy', 'cffi') if importlib.util.find_spec(m)]\n"
        "from laserpose.cli.jit import set_up_numba_lean\n"
        "set_up_numba_lean()\n"
        "assert 'scipy' not in sys.modules and 'cffi' not in sys.modules, sorted(sys.modules)\n"
        "from numba.np import arraymath\n"
        "from numba.core.typing import cffi_utils\n"
        "assert arraymath._HAVE_BLAS is False and cffi_utils.SUPPORTED is False\n"
        "assert not any(type(f).__name__ == '_Hide' for f in sys.meta_path)\n"
        "assert 'scipy' in there  # a test extra\n"
        "for m in there: importlib.import_module(m)\n"
        "import scipy.linalg\n"
        "print('ok')\n")
    env = dict(os.environ)
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux") or __import__("platform").libc_ver()[0] != "glibc",
                    reason="glibc's malloc only")
def test_the_program_keeps_freed_memory_for_the_next_arrays():
    """cli._keep_freed_memory (the ``laserpose`` program only): a 200 MB array freed and made again
    takes its pages from the heap, not fresh ones (each a page fault); without it, glibc gives the
    memory back and the second array faults every page again."""
    code = (
        "import resource, sys\n"
        "import numpy as np\n"
        "from laserpose.cli import _keep_freed_memory\n"
        "if sys.argv[1] == 'keep':\n"
        "    assert _keep_freed_memory()\n"
        "a = np.ones(25_000_000)\n"
        "del a\n"
        "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "b = np.ones(25_000_000)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)\n")
    env = dict(os.environ, NUMPY_MADVISE_HUGEPAGE="0")   # 4 KiB pages: one fault each
    faults = {}
    for mode in ("keep", "plain"):
        out = subprocess.run([sys.executable, "-c", code, mode], capture_output=True, text=True, env=env, timeout=120)
        assert out.returncode == 0, out.stderr
        faults[mode] = int(out.stdout)
    pages = 25_000_000 * 8 // 4096
    assert faults["plain"] > 0.9 * pages and faults["keep"] < 0.05 * pages, faults


def _cache_files(cache):
    return {p: p.stat().st_mtime_ns for p in cache.rglob("*") if p.is_file()}


@pytest.mark.compile
def test_laserpose_compile_warms_the_cache_for_a_compiled_run(tmp_path):
    """``laserpose compile`` on a cold cache (an empty NUMBA_CACHE_DIR) exits 0; afterwards compiled
    runs of optimize (both output modes, two dialects, both methods), verify and estimate compile
    nothing: numba's cache files are the same files, unchanged, and no run says it compiles (a
    cold compiled run does, terminal or not); they write what the plain-Python runs write.
    (The one cold compile of the suite: 3-5 minutes on two cores.)"""
    from laserpose.core.demo import demo_csv_text
    cache = tmp_path / "cache"
    cache.mkdir()
    code, out, err = _laserpose(["compile"], tmp_path, timeout=3600, NUMBA_CACHE_DIR=str(cache))   # (a loaded host)
    assert code == 0, err
    assert "compiled the kernels" in err
    files = _cache_files(cache)
    folders = {p.parent.name.split("_")[0] for p in files}
    assert {"core", "io", "nc", "post", "planner"} <= folders, folders
    (tmp_path / "loop.csv").write_text(demo_csv_text())
    for extra in ([], ["--output", "tcp", "--dialect", "sinumerik", "--method", "local"]):
        res = {}
        for mode in ("on", "off"):
            d = tmp_path / f"{mode}{len(extra)}"
            d.mkdir()
            code, out, err = _laserpose(["optimize", tmp_path / "loop.csv", "--nc", "p.nc", "--axes-csv", "a.csv",
                                         "--summary-json", "s.json", *extra], d, NUMBA_CACHE_DIR=str(cache),
                                        LASERPOSE_JIT=mode, LASERPOSE_COMPILE_NOTE="on")
            assert code == 0, err
            assert "compiling" not in err, err
            res[mode] = ((d / "p.nc").read_bytes(), (d / "a.csv").read_bytes(), (d / "s.json").read_bytes(), out)
            code, vout, err = _laserpose(["verify", d / "p.nc", tmp_path / "loop.csv", *extra[:2]], d,
                                         NUMBA_CACHE_DIR=str(cache), LASERPOSE_JIT=mode, LASERPOSE_COMPILE_NOTE="on")
            assert code == 0 and "compiling" not in err, err
            code, eout, err = _laserpose(["estimate", d / "p.nc", *extra[:2]], d, NUMBA_CACHE_DIR=str(cache),
                                         LASERPOSE_JIT=mode, LASERPOSE_COMPILE_NOTE="on")
            assert code == 0 and "compiling" not in err, err
        assert res["on"] == res["off"]
    assert _cache_files(cache) == files   # nothing compiled, nothing written


def test_a_cold_compiled_run_says_so_in_a_pipe(tmp_path):
    """A compiled run on a cold cache (an empty NUMBA_CACHE_DIR), stderr a pipe: once its first
    kernel is compiled it says so, with an estimate; the run is stopped there (the rest of the
    compile is the test above's)."""
    import re
    import signal
    from laserpose.core.demo import demo_csv_text
    cache = tmp_path / "cache"
    cache.mkdir()
    (tmp_path / "loop.csv").write_text(demo_csv_text())
    env = _env(NUMBA_CACHE_DIR=str(cache), LASERPOSE_JIT="on", LASERPOSE_COMPILE_NOTE="on")
    p = subprocess.Popen([sys.executable, "-m", "laserpose", "optimize", "loop.csv", "--nc", "p.nc"], cwd=tmp_path,
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
    finally:
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=600)
    assert re.fullmatch(r"laserpose: compiling laserpose's kernels for this run \(numba's cache is cold: once after an "
                        r"install or an upgrade; `laserpose compile` does it ahead of time\): about \d+ s in all, by "
                        r"the first one \(\d+\.\d s\)\n", line), line
    assert not (tmp_path / "p.nc").exists()
    assert p.returncode == 128 + signal.SIGTERM


def test_a_compiled_run_of_a_warm_cache_and_a_plain_python_run_say_nothing_of_compiling(tmp_path):
    """The same command twice on one empty cache, plain Python (a small file: only the planner
    model's kernels compile, and nothing is said) and then compiled with the cache the suite's
    other runs filled (numba's default: beside the sources; nothing to compile, nothing said)."""
    from laserpose.core.demo import demo_csv_text
    (tmp_path / "loop.csv").write_text(demo_csv_text())
    cache = tmp_path / "cache"
    cache.mkdir()
    code, out, err = _laserpose(["optimize", "loop.csv", "--nc", "p.nc"], tmp_path, NUMBA_CACHE_DIR=str(cache),
                                LASERPOSE_COMPILE_NOTE="on")
    assert code == 0 and "compiling" not in err, err
    assert _cache_files(cache)   # (the planner's kernels did compile)
    env = {"LASERPOSE_JIT": "on", "LASERPOSE_COMPILE_NOTE": "on"}
    code, out, err = _laserpose(["optimize", "loop.csv", "--nc", "q.nc"], tmp_path, **env)   # warms the default cache
    assert code == 0, err
    code, out, err = _laserpose(["optimize", "loop.csv", "--nc", "r.nc"], tmp_path, **env)
    assert code == 0 and "compiling" not in err, err
    assert (tmp_path / "r.nc").read_bytes() == (tmp_path / "p.nc").read_bytes()
