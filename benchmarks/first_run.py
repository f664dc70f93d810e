"""What compiling the kernels of a run costs once, kernel by kernel: the first run compiled.

The ``laserpose`` program runs the demo and other small runs interpreted (``cli/jit.py``: nothing to
compile); a larger run compiles the same kernels. This runs the demo through ``laserpose.cli.main``
(which keeps numba compiling) in a child process with an empty ``NUMBA_CACHE_DIR`` (a cold cache, as
after ``pip install .``) and a listener on numba's ``numba:compile`` event, then prints the run's
wall and CPU seconds, the load average and a Markdown table of the compilations: each one's CPU and
wall seconds (a kernel's figure includes the helpers compiled inside it) and its nesting depth
(0 = called from Python; the depth-0 rows add up to the whole compile time).

    python benchmarks/first_run.py [--case demo|nx] [--top 25] [--keep DIR]

``--case nx`` (issue 24): ``laserpose optimize`` of the 800 kB NX file of ``../shared/real-cases/cl``
(20,057 points, ``--cl-frame absolute``) on a big-travel machine (``benchmarks/big-travel.toml``:
the paper's machine with X, Y, Z travel of +-10 m), writing the NC program, axes CSV and summary.
``--program`` runs it as the ``laserpose`` program instead (a child ``python -m laserpose``, wall
time of the whole process, imports included), as a new user's first run does.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import json, sys, time
from numba.core import event

stack, rec = [], []


class Timing(event.Listener):
    def on_start(self, ev):
        stack.append((time.process_time(), time.perf_counter()))

    def on_end(self, ev):
        c0, w0 = stack.pop()
        f = ev.data["dispatcher"].py_func
        rec.append([time.process_time() - c0, time.perf_counter() - w0, len(stack),
                    f"{f.__module__}.{f.__qualname__}", str(ev.data.get("args"))])


event.register("numba:compile", Timing())
import laserpose.cli.warm as warm
warm.NCHelper.start = lambda self, machine, args: None   # one process: every kernel's compile in the table
from laserpose.cli import main
c0, w0 = time.process_time(), time.perf_counter()
try:
    code = main(json.loads(sys.argv[3]))
except SystemExit as e:
    code = e.code
if code:
    raise SystemExit(f"the run exited {code}")
with open(sys.argv[2], "w") as f:
    json.dump({"cpu": time.process_time() - c0, "wall": time.perf_counter() - w0, "compiles": rec}, f)
"""


HERE = os.path.dirname(os.path.abspath(__file__))


def case_args(case: str, out: str) -> list[str]:
    """The command line of a case, writing into the folder ``out``."""
    if case == "demo":
        return ["demo", "--out", os.path.join(out, "demo")]
    sys.path.insert(0, os.path.join(HERE, "..", "tests"))
    from realcases import real_cases_dir
    real = real_cases_dir()
    if real is None:
        sys.exit("first_run: no ../shared/real-cases")
    return ["optimize", str(real / "cl" / "nx_variable_contour_ust_a2.cls"), "--cl-frame", "absolute",
            "--machine", os.path.join(HERE, "big-travel.toml"), "--nc", os.path.join(out, "p.ngc"),
            "--axes-csv", os.path.join(out, "p.csv"), "--summary-json", os.path.join(out, "p.json")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=25, help="rows of the table (default 25)")
    ap.add_argument("--keep", help="use this (empty) folder as the numba cache and keep it")
    ap.add_argument("--case", choices=("demo", "nx"), default="demo")
    ap.add_argument("--program", action="store_true", help="time `python -m laserpose` itself (no table)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cache = args.keep or os.path.join(tmp, "cache")
        os.makedirs(cache, exist_ok=True)
        if os.listdir(cache):
            sys.exit(f"first_run: {cache} is not empty (the cache must be cold)")
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        load0 = os.getloadavg()[0]
        report = os.path.join(tmp, "compiles.json")
        out = os.path.join(tmp, "out")
        run = case_args(args.case, out)
        if args.program:
            import time
            os.makedirs(out, exist_ok=True)
            w0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "laserpose", *run], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
            wall = time.perf_counter() - w0
            ru = __import__("resource").getrusage(__import__("resource").RUSAGE_CHILDREN)
            print(f"cold `laserpose {' '.join(run[:1])}` ({args.case}), the program: exit {p.returncode}, "
                  f"{wall:.1f} s wall, {ru.ru_utime + ru.ru_stime:.1f} s CPU; load average {load0:.1f} -> "
                  f"{os.getloadavg()[0]:.1f}")
            print(p.stderr.strip())
            return p.returncode
        os.makedirs(out, exist_ok=True)
        subprocess.run([sys.executable, "-c", CHILD, out, report, json.dumps(run)], env=env,
                       stdout=subprocess.DEVNULL, check=True)
        load1 = os.getloadavg()[0]
        with open(report) as f:
            r = json.load(f)
    rec = r["compiles"]
    top = sum(c[0] for c in rec if c[2] == 0)
    print(f"cold `laserpose {args.case}` (in-process, after imports): {r['wall']:.1f} s wall, "
          f"{r['cpu']:.1f} s CPU; compiling {top:.1f} s CPU in {len(rec)} compilations "
          f"({sum(c[2] == 0 for c in rec)} called from Python); load average {load0:.1f} -> {load1:.1f}")
    print()
    print("| CPU s | wall s | depth | function | signature |")
    print("|---:|---:|---:|---|---|")
    for cpu, wall, depth, name, sig in sorted(rec, key=lambda c: -c[0])[:args.top]:
        sig = sig if len(sig) <= 60 else sig[:57] + "..."
        print(f"| {cpu:.2f} | {wall:.2f} | {depth} | `{name}` | `{sig}` |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
