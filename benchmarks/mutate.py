"""A small mutation run over the core's key lines: does a wrong formula make a test fail?

    python benchmarks/mutate.py                 # every mutant (20-40 minutes on 2 cores)
    python benchmarks/mutate.py --only kappa    # the mutants whose name holds "kappa"
    python benchmarks/mutate.py --list

Each mutant is one textual change of one line of ``src/laserpose`` (a sign, a factor, a
comparison, a mask), applied to a copy of the source tree in a temporary folder; the tests that
cover that line then run against the copy (``PYTHONPATH``). A mutant is *killed* when they fail,
and *survives* when they pass. The score is killed / all. Run on demand, not in CI: each mutant
compiles the kernels afresh (a numba cache of its own: a cached kernel does not notice that a
helper it inlined from another file changed).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# (name, file under src/laserpose, the text of the line as it is, the mutated text, tests)
MUTANTS = [
    ("eq12 without k_dl", "core/energy.py", "return math.sqrt(d2 + kdl * kdl * (db * db + dc * dc))",
     "return math.sqrt(d2 + (db * db + dc * dc))", "tests/test_energy.py"),
    ("eq13 omega_B from dC", "core/energy.py", "wb = feed * db / q", "wb = feed * dc / q", "tests/test_energy.py"),
    ("eq15 without 1/2", "core/energy.py", "e = 0.5 * jb * wb * wb + 0.5 * jc * wc * wc",
     "e = jb * wb * wb + 0.5 * jc * wc * wc", "tests/test_energy.py"),
    ("eq18 signed friction", "core/energy.py", "wf = tb * abs(db) + tc * abs(dc)", "wf = tb * db + tc * dc",
     "tests/test_energy.py"),
    ("torque limit strict", "core/energy.py", "still | ((tb >= 0.0) & (tc >= 0.0))",
     "still | ((tb > 0.0) & (tc > 0.0))", "tests/test_energy.py"),
    ("kappa positive is abs", "core/energy.py", "return 0.0 if de < 0.0 else de", "return abs(de)",
     "tests/test_energy.py tests/test_solver.py"),
    ("kappa absolute is signed", "core/energy.py", "        return abs(de)\n    if mode == 1:",
     "        return de\n    if mode == 1:", "tests/test_energy.py tests/test_solver.py"),
    ("rapid kinetic once", "core/energy.py", "rk = kappa(e, mode) + kappa(-e, mode)", "rk = kappa(e, mode)",
     "tests/test_energy.py"),
    ("tie rule: later wins", "core/solver.py", "    if v < thr:\n", "    if v <= thr:\n",
     "tests/test_solver.py tests/test_fastpaths.py"),
    ("tie tolerance 1e-6", "core/solver.py", "_REL_TIE = 1e-12", "_REL_TIE = 1e-6",
     "tests/test_solver.py tests/test_fastpaths.py"),
    ("global ends in motion", "core/solver.py", "v = D[q] + kappa(-Ep[q], mode)", "v = D[q]",
     "tests/test_solver.py tests/test_fastpaths.py"),
    ("local: C only", "core/solver.py", "v = abs(bdeg[c] - bdeg[prev]) + abs(cdeg[c] - cdeg[prev])",
     "v = abs(cdeg[c] - cdeg[prev])", "tests/test_solver.py tests/test_fastpaths.py"),
    ("step length in mm", "core/program.py", "dx = (xyz[p, 0] - xyz[p - 1, 0]) / 1000.0",
     "dx = (xyz[p, 0] - xyz[p - 1, 0])", "tests/test_programs.py tests/test_energy.py tests/test_demo.py"),
    ("summary steps count rapid moves", "core/summary.py",
     "return (res.plan.kind[nop] == CUT) & ~res.repeat & (nop > 0)",
     "return ~res.repeat & (nop > 0)", "tests/test_programs.py tests/test_demo.py"),
    ("summary swings at 45 deg", "core/summary.py", "SWING_DEG = 90.0", "SWING_DEG = 45.0",
     "tests/test_programs.py tests/test_demo.py"),
    ("dwell once a program", "core/summary.py", "dwell = res.machine.nc.pierce_dwell_s * len(cl.labels)",
     "dwell = res.machine.nc.pierce_dwell_s", "tests/test_programs.py tests/test_demo.py"),
    ("re-pose without the B move's travel", "core/reconfigure.py",
     "scratch[2, b] = 1.0 if ok and _b_move_ok(tx, ty, tz, 0.0, B, C, l1, l2, lim) else 0.0",
     "scratch[2, b] = 1.0 if ok else 0.0", "tests/test_reconfigure.py"),
    ("re-pose C turns always inside", "core/reconfigure.py", "    free = (_inside(tx - a1,",
     "    free = True or (_inside(tx - a1,", "tests/test_reconfigure.py"),
]


def run_mutant(tree: Path, mutant) -> tuple[bool, float]:
    """Apply one mutant to ``tree`` (a copy of src/), run its tests, restore. Returns (killed, seconds)."""
    name, rel, old, new, tests = mutant
    path = tree / "laserpose" / rel
    text = path.read_text()
    if text.count(old) != 1:
        raise SystemExit(f"mutant {name!r}: the line is not in {rel} once (the source changed?)")
    path.write_text(text.replace(old, new))
    t0 = time.perf_counter()
    cache = tempfile.mkdtemp(prefix="numba-", dir=tree.parent)
    try:
        env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:randomly", "-p", "no:cacheprovider",
                            *tests.split()], cwd=ROOT, env=env, capture_output=True, text=True)
    finally:
        path.write_text(text)
        shutil.rmtree(cache, ignore_errors=True)
    return r.returncode != 0, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="", help="run the mutants whose name contains this text")
    ap.add_argument("--list", action="store_true", help="list the mutants and stop")
    args = ap.parse_args()
    chosen = [m for m in MUTANTS if args.only in m[0]]
    if args.list:
        for m in chosen:
            print(f"{m[0]:34s} {m[1]:18s} {m[4]}")
        return 0
    killed = 0
    with tempfile.TemporaryDirectory(prefix="laserpose-mutate-") as tmp:
        tree = Path(tmp) / "src"
        shutil.copytree(ROOT / "src", tree, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        print("| mutant | file | killed | seconds |\n|---|---|---|---:|")
        for m in chosen:
            dead, secs = run_mutant(tree, m)
            killed += dead
            print(f"| {m[0]} | {m[1]} | {'yes' if dead else '**survived**'} | {secs:.0f} |", flush=True)
    print(f"\nscore: {killed}/{len(chosen)} killed")
    return 0 if killed == len(chosen) else 1


if __name__ == "__main__":
    sys.exit(main())
