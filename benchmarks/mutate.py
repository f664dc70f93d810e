"""A mutation run over the package's key lines: does a wrong formula make a test fail?

    python benchmarks/mutate.py --write docs/mutation.md   # every mutant, the score into the docs
    python benchmarks/mutate.py                 # every mutant (about an hour on 2 cores)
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
    # (the DP's step is written once, core/solver.py's _take, _relax, _close ...: the global kernel's
    # paths and the lexicographic one run it; a path ends at rest in _close, before a rapid move,
    # a re-pose and at the end)
    ("global ends in motion", "core/solver.py", "v = D[r] + kappa(-Ep[r], mode)", "v = D[r]",
     "tests/test_solver.py tests/test_fastpaths.py"),
    ("local: C only", "core/solver.py", "v = abs(bdeg[o + c] - bdeg[prev]) + abs(cdeg[o + c] - cdeg[prev])",
     "v = abs(cdeg[o + c] - cdeg[prev])", "tests/test_solver.py tests/test_fastpaths.py"),
    ("step length in mm", "core/program.py", "dx = (xyz[p, 0] - xyz[p - 1, 0]) / 1000.0",
     "dx = (xyz[p, 0] - xyz[p - 1, 0])", "tests/test_programs.py tests/test_energy.py tests/test_demo.py"),
    ("summary steps count rapid moves", "core/summary.py",
     "return (res.plan.kind[nop] == CUT) & ~res.repeat & (nop > 0)",
     "return ~res.repeat & (nop > 0)", "tests/test_programs.py tests/test_demo.py"),
    ("summary swings at 45 deg", "core/summary.py", "SWING_DEG = 90.0", "SWING_DEG = 45.0",
     "tests/test_programs.py tests/test_demo.py"),
    ("no pierce dwell per contour", "core/summary.py", "dwell = res.machine.nc.pierce_dwell_s * (len(cl.labels) + len(res.reconf))",
     "dwell = res.machine.nc.pierce_dwell_s * len(res.reconf)", "tests/test_programs.py tests/test_demo.py"),
    ("re-pose without the B move's travel", "core/reconfigure.py",
     "scratch[2, b] = 1.0 if ok and _b_move_ok(tx, ty, tz, 0.0, B, C, l1, l2, lim) else 0.0",
     "scratch[2, b] = 1.0 if ok else 0.0", "tests/test_reconfigure.py"),
    ("re-pose C turns always inside", "core/reconfigure.py", "    free = (_inside(tx - a1,",
     "    free = True or (_inside(tx - a1,", "tests/test_reconfigure.py"),
    # kinematics (eq 5-11)
    # (eq 5-7 are written once, core/kinematics.py's tip_of, axis_of, pivot_of: every kernel inlines them)
    ("eq5 tip X with +L1", "core/kinematics.py", "return X - l2 * sb * cc - l1 * sc, Y",
     "return X - l2 * sb * cc + l1 * sc, Y", "tests/test_kinematics.py tests/test_verify.py"),
    ("eq7 pivot Y with +L1", "core/kinematics.py", "y + l2 * sb * sc - l1 * cc, z + l2 * cb",
     "y + l2 * sb * sc + l1 * cc, z + l2 * cb", "tests/test_kinematics.py"),
    ("eq7 candidate Z from sin B", "core/kinematics.py", "l1 * cc, z + l2 * cb\n",
     "l1 * cc, z + l2 * sb\n", "tests/test_kinematics.py"),
    ("eq6 axis y from cos C", "core/kinematics.py", "    return sb * cc, sb * sc, cb\n",
     "    return sb * cc, sb * cc, cb\n", "tests/test_verify.py tests/test_linearise.py"),
    ("B limits: no upper bound", "core/kinematics.py",
     "if not (bb >= b_lo - ANGLE_TOL and bb <= b_hi + ANGLE_TOL):", "if not (bb >= b_lo - ANGLE_TOL):",
     "tests/test_kinematics.py"),
    # linearisation (SPEC 9 between the points)
    ("chord distance to the line", "core/linearise.py",
     "t = min(1.0, max(0.0, (ex * dx + ey * dy + ez * dz) / dd))", "t = (ex * dx + ey * dy + ez * dz) / dd",
     "tests/test_linearise.py tests/test_between.py"),
    ("axis angle folded", "core/linearise.py",
     "return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), x0 * x1 + y0 * y1 + z0 * z1)",
     "return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), abs(x0 * x1 + y0 * y1 + z0 * z1))",
     "tests/test_linearise.py::test_axis_angle_is_the_angle_between_unit_vectors_up_to_a_half_turn tests/test_between.py"),
    ("block tip in tcp mode from eq 5", "core/linearise.py", "    if tcp:\n        return x, y, z\n    return tip_of(",
     "    if False:\n        return x, y, z\n    return tip_of(", "tests/test_linearise.py tests/test_between.py"),
    # readers (SPEC 10, 10a)
    ("inch is 25 mm", "io/apt.py", "INCH = 25.4", "INCH = 25.0", "tests/test_apt.py tests/test_feeds.py"),
    ("inch feeds need IPM", "io/apt.py", 'if "IPM" in mods or (self.scale == INCH and "MMPM" not in mods):',
     'if "IPM" in mods:', "tests/test_feeds.py::test_inch_file_feeds_are_inches_per_minute_unless_mmpm tests/test_apt.py"),
    ("CSV axis not normalised in z", "io/clcsv.py", "                out[r, 2] = a2 / norm",
     "                out[r, 2] = a2", "tests/test_errors.py::test_accept_axis_off_unit_length_within_tolerance"),
    ("parser: G20 read as mm", "nc/parser.py", "                elif c == _G_IN:\n                    inc = True",
     "                elif c == _G_IN:\n                    inc = False", "tests/test_ncparse_kernels.py tests/test_verify.py"),
    # the post-processor
    ("post: X words to 1 decimal", "nc/post/core.py", "POSE_DECIMALS = (4, 4, 4, 5, 5)",
     "POSE_DECIMALS = (1, 4, 4, 5, 5)", "tests/test_nc.py tests/test_programs.py"),
    # NC replay and verify (SPEC 6, 9, 11)
    ("eq5 tip Z with +L2", "core/kinematics.py", "Z - l2 * cb\n", "Z + l2 * cb\n",
     "tests/test_verify.py tests/test_linearise.py"),
    ("replay G93 time in s", "nc/replay.py", "        t = 60.0 / feed[b]", "        t = 1.0 / feed[b]",
     "tests/test_verify.py tests/test_feeds.py"),
    ("replay inch feed as mm", "nc/replay.py", "(feed[b] * (25.4 if inch[b] else 1.0))", "(feed[b] * 1.0)",
     "tests/test_verify.py tests/test_verify_modal.py"),
    ("near-pole matching off", "nc/matching.py", "AZIMUTH_MARGIN_DEG = 1e-3", "AZIMUTH_MARGIN_DEG = 1e3",
     "tests/test_nearpole.py"),
    ("inner-block order strict", "nc/replay.py", "        return 2.0 * r / math.sqrt(dd)",
     "        return 0.0 * r / math.sqrt(dd)", "tests/test_nearpole.py"),
    # summaries and reports
    ("C travel counts rapid moves", "core/summary.py", '"c_travel_deg": float(np.abs(res.dc[cut]).sum()),',
     '"c_travel_deg": float(np.abs(res.dc).sum()),', "tests/test_programs.py::test_c_travel_of_the_summary_counts_cutting_segments_only tests/test_cone.py"),
    ("report reduction over global", "report/html.py", 'return f"{100.0 * (lv - gv) / lv:.1f} %" if lv else "n/a"',
     'return f"{100.0 * (lv - gv) / gv:.1f} %" if lv else "n/a"', "tests/test_report.py tests/test_demo.py"),
    ("compare reduction over global", "core/compare.py", 'return f"{100.0 * (before - after) / before:.1f} %"',
     'return f"{100.0 * (before - after) / after:.1f} %"', "tests/test_report.py tests/test_demo.py"),
    ("why: the C limit's text is B's", "core/why.py", "            out.append((name, text, f\"{name} would reach",
     "            out.append((name, lims.b_text(), f\"{name} would reach",
     "tests/test_errors.py::test_no_sequence_even_with_reconfigurations"),
    ("compare without the reason", "cli/commands.py", 'print(getattr(res, "message", f"{method}: {res}"))',
     'print(f"{method}: {res}")', "tests/test_errors.py::test_local_stuck_where_global_is_not"),
]


def run_mutant(tree: Path, mutant, shared: str | None = None) -> tuple[bool, float]:
    """Apply one mutant to ``tree`` (a copy of src/), run its tests, restore. Returns (killed, seconds).

    ``shared``: a numba cache folder kept from mutant to mutant (else a fresh one each). The
    mutated file's kernels are compiled again (its stamp changed), but a kernel of another file that
    inlined a mutated helper may come from the cache unchanged: a kill is real, a survivor must be
    run again with a fresh cache (``main`` does)."""
    name, rel, old, new, tests = mutant
    path = tree / "laserpose" / rel
    text = path.read_text()
    if text.count(old) != 1:
        raise SystemExit(f"mutant {name!r}: the line is not in {rel} once (the source changed?)")
    path.write_text(text.replace(old, new))
    t0 = time.perf_counter()
    cache = shared or tempfile.mkdtemp(prefix="numba-", dir=tree.parent)
    try:
        env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:randomly", "-p", "no:cacheprovider",
                            *tests.split()], cwd=ROOT, env=env, capture_output=True, text=True)
    finally:
        path.write_text(text)
        if shared is None:
            shutil.rmtree(cache, ignore_errors=True)
    return r.returncode != 0, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="", help="run the mutants whose name contains this text")
    ap.add_argument("--list", action="store_true", help="list the mutants and stop")
    ap.add_argument("--shared-cache", action="store_true", help="one numba cache for every mutant (faster; "
                    "a survivor is run again with a fresh cache)")
    ap.add_argument("--write", metavar="FILE", help="also write the table and the score to FILE (markdown), "
                    "e.g. docs/mutation.md; only for a run of every mutant")
    args = ap.parse_args()
    chosen = [m for m in MUTANTS if args.only in m[0]]
    if args.list:
        for m in chosen:
            print(f"{m[0]:34s} {m[1]:18s} {m[4]}")
        return 0
    if args.write and args.only and not Path(args.write).exists():
        raise SystemExit(f"--write with --only updates the rows of {args.write}, which a run of every mutant writes")
    killed = 0
    lines = ["| mutant | file | tests | killed | seconds |", "|---|---|---|---|---:|"]
    with tempfile.TemporaryDirectory(prefix="laserpose-mutate-") as tmp:
        tree = Path(tmp) / "src"
        shutil.copytree(ROOT / "src", tree, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        print("\n".join(lines), flush=True)
        shared = tempfile.mkdtemp(prefix="numba-shared-", dir=tmp) if args.shared_cache else None
        for m in chosen:
            dead, secs = run_mutant(tree, m, shared)
            if not dead and shared is not None:
                dead, more = run_mutant(tree, m)
                secs += more
            killed += dead
            lines.append(f"| {m[0]} | {m[1]} | {m[4]} | {'yes' if dead else '**survived**'} | {secs:.0f} |")
            print(lines[-1], flush=True)
    score = f"score: {killed}/{len(chosen)} killed"
    print(f"\n{score}")
    if args.write and args.only:
        # this run's rows replace theirs, in the order of MUTANTS (a mutant no longer listed goes, a
        # new one is added); the score is counted again over every row
        new_rows = {r.split(" | ")[0]: r for r in lines[2:]}
        old_rows = [r for r in Path(args.write).read_text().splitlines()
                    if r.startswith("| ") and " | " in r and r != lines[0]]   # (not the header)
        have = {**{r.split(" | ")[0]: r for r in old_rows}, **new_rows}
        rows = [have[f"| {m[0]}"] for m in MUTANTS if f"| {m[0]}" in have]
        lines = lines[:2] + rows
        killed, total = sum(" | yes | " in r for r in rows), len(rows)
        score = f"score: {killed}/{total} killed"
        print(score + f" (every row of {args.write})")
    if args.write:
        head = [f"# Mutation run", "", f"Written by `python benchmarks/mutate.py --write {args.write}` "
                f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). Each mutant is one textual change of one "
                "line of `src/laserpose`; the tests named beside it run against it. A mutant that survives is a gap "
                "in those tests.", "", f"**{score}**", ""]
        Path(args.write).write_text("\n".join(head + lines) + "\n")
    return 0 if " | **survived** | " not in "\n".join(lines) else 1


if __name__ == "__main__":
    sys.exit(main())
