#!/usr/bin/env python
"""SPEC 12 (issue 25 item 6): where ``optimize --cone DEG`` spends its time on a file near the pole
everywhere, stage by stage, and a fingerprint of the result to compare two versions by.

Usage (from the repository root)::

    python benchmarks/cone_pole.py                    # N = 1e3, 3e3 near-pole points, --cone 0.5
    python benchmarks/cone_pole.py --sizes 1e3,1e4 --cli   # also the whole CLI (a subprocess)

The CL data is ``run.py``'s ``pole`` kind (a flat line whose vertical tool axis carries CAM noise
of 0.01-0.3 deg at random azimuths, seeded). In this process, after a warm-up on a short file that
loads the compiled kernels, it times (best of ``--repeat``): ``cone_plan`` (SPEC 12's candidates),
``admissible`` (SPEC 9/12's admissible pairs over every segment's candidate pairs), ``solve`` (the
pair-state DP over them, ``solve_global``), ``optimize`` (all of ``program.optimize``, which runs
those three and evaluates the result). ``--cli`` adds ``laserpose optimize CL --nc OUT --axes-csv
OUT --cone DEG`` from start-up, and the md5 of the program it writes (its temporary folder's
name left out). The fingerprint is the md5
of the chosen B and C (float64 bytes) and the total energy: equal fingerprints mean the same
poses, bit for bit. ``ms/pt`` is ``optimize`` per point; SPEC 12's target is 10 s at 1e5 points
(0.1 ms a point) for the whole CLI.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from run import pole_points  # noqa: E402


def best(f, repeat):
    """``(wall, cpu, result)``: the best wall clock of ``repeat`` runs and the CPU time (all
    threads of this process) of that run."""
    out, t, c = None, float("inf"), float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        w = time.perf_counter() - t0
        if w < t:
            t, c = w, time.process_time() - c0
    return t, c, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1e3,3e3", help="near-pole points, comma-separated (default 1e3,3e3)")
    ap.add_argument("--cone", type=float, default=0.5, metavar="DEG")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--cli", action="store_true", help="also the whole CLI from start-up, and its program's md5")
    args = ap.parse_args()
    from laserpose.core import program as P
    from laserpose.core.energy import Dynamics
    from laserpose.core.model import CLData
    from laserpose.core.solver import solve_global
    from laserpose.machine import load_machine
    m = load_machine("esamo-2545")
    m = m.with_changes(cut=replace(m.cut, cone_deg=args.cone))
    dyn = Dynamics.of(m)

    def cl_of(n):
        pts = pole_points(n)
        return CLData.from_arrays(pts[:, :3], pts[:, 3:])

    P.optimize(cl_of(20), m)            # warm-up: the kernels from the cache (or compiled)
    rows = []
    work = tempfile.mkdtemp(prefix="laserpose-cone-")
    for n in (int(float(s)) for s in args.sizes.split(",")):
        cl = cl_of(n)
        plan = P.build_plan(cl, m)
        t_cone, c_cone, cplan = best(lambda: P.cone_plan(plan, cl, m), args.repeat)
        t_adm, c_adm, (adm, aoff) = best(lambda: P.admissible_pairs(cplan, m), args.repeat)
        t_solve, c_solve, _ = best(lambda: solve_global(cplan.cands, cplan.kind, cplan.d2, cplan.feed, dyn, "absolute",
                                                        adm, aoff), args.repeat)
        t_opt, c_opt, res = best(lambda: P.optimize(cl, m), args.repeat)
        k = np.diff(cplan.cands.offsets)
        fp = hashlib.md5(np.r_[res.B, res.C].tobytes()).hexdigest()[:12]
        row = {"n": n, "cands": float(k.mean()), "pairs": int(len(adm) - 1), "admissible": int(adm.sum()),
               "cone_plan": t_cone, "admissible_s": t_adm, "solve": t_solve, "optimize": t_opt,
               "cpu": (c_cone, c_adm, c_solve, c_opt),
               "energy": float(res.energy.sum()), "fp": fp}
        if args.cli:
            path = os.path.join(work, f"pole-{n}.csv")
            np.savetxt(path, np.c_[cl.xyz, cl.axis], delimiter=",", header="x,y,z,i,j,k", comments="", fmt="%.17g")
            nc, axes = os.path.join(work, "out.ngc"), os.path.join(work, "out-axes.csv")
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "laserpose", "optimize", path, "--nc", nc, "--axes-csv", axes,
                            "--cone", str(args.cone)], check=True, capture_output=True)
            row["cli"] = time.perf_counter() - t0
            with open(nc, "rb") as fh:
                # (the program's header names the CL file: its folder left out, to compare runs)
                row["nc_md5"] = hashlib.md5(fh.read().replace(work.encode(), b"WORK")).hexdigest()[:12]
        rows.append(row)
        print(f"  N={n}: optimize {t_opt:.2f} s", file=sys.stderr, flush=True)

    print(f"optimize --cone {args.cone:g} on a file near the pole everywhere (run.py's `pole` kind), seconds, "
          f"best of {args.repeat}, {os.cpu_count()} CPUs, "
          f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', '-')}\n")
    print("wall clock (CPU time of all threads in brackets)\n")
    head = ["N", "cands/pt", "pairs", "admissible", "cone_plan", "admissible", "solve", "optimize", "ms/pt",
            "energy [J]", "B,C md5"] + (["CLI", "NC md5"] if args.cli else [])
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        c = r["cpu"]
        cells = [f"{r['n']:,}", f"{r['cands']:.1f}", f"{r['pairs']:,}", f"{r['admissible']:,}",
                 f"{r['cone_plan']:.3f} ({c[0]:.3f})", f"{r['admissible_s']:.3f} ({c[1]:.3f})",
                 f"{r['solve']:.3f} ({c[2]:.3f})", f"{r['optimize']:.3f} ({c[3]:.3f})",
                 f"{1e3 * r['optimize'] / r['n']:.2f}", f"{r['energy']:.6f}", r["fp"]]
        if args.cli:
            cells += [f"{r['cli']:.2f}", r["nc_md5"]]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
