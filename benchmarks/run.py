#!/usr/bin/env python
"""Speed of laserpose on this machine: a table per path kind and size, and the targets.

Usage (from the repository root, after ``pip install -e '.[test]'``)::

    python benchmarks/run.py                      # N = 1e3, 1e4, 1e5, 1e6; about 3-5 minutes
    python benchmarks/run.py --sizes 1e3,1e4      # a quick look
    python benchmarks/run.py --json out.json      # also the numbers as JSON

For every synthetic path kind and size N it writes a CL CSV (not timed), then times, in this
process and after a warm-up that loads the compiled kernels, each stage of ``laserpose
optimize`` (best of ``--repeat`` runs): reading the CSV, building the plan (inverse kinematics
and the nodes), the global solve, the local solve, evaluating the chosen poses, writing the NC
program, verifying it (re-parse and replay), writing the axes CSV; and, of SPEC 9, tracking every
candidate pair of every cutting segment (one track per segment and B sign), linearising the chosen
poses (``--output joint|tcp``) and, in ``verify``, the check between the blocks; ``blocks`` is the
number of motion blocks written. Then it runs the whole
command ``laserpose optimize CL --nc OUT --axes-csv OUT`` as a subprocess (wall clock from
start-up, best of ``--repeat``; peak resident memory of that process from ``os.wait4``).

Path kinds:
  demo     the demo loop sampled finer (``laserpose.core.demo.demo_loop``), one closed contour
  trim     a long wavy trim line across the table, the tool axis tilting and turning 4 times
  program  many closed contours (holes, 200 points each) with a text ``contour`` column
  pole     (with --cone only) a flat line near the pole everywhere: CAM noise of 0.01-0.3 deg
  apt      the trim line as an NX-like APT file (``TOOL PATH/``, ``MSYS``, 6-value GOTOs every 4th,
           3-value ones between, a RAPID every 2000 GOTOs); ``--apt-read`` also times reading the
           real 20,057-GOTO NX file, a 1e6-GOTO APT file and a file of arcs, helices and NURBS curves
           that makes 1.15e6 CL points alone (SPEC 10, issue 12; SPEC 10a, issue 22: <= 2 s)

Last, on the pair-state problem of the demo loop at N = 2e4 (built from the SPEC 3-4 formulas
here, independently of the solver), it times networkx's and scipy's Dijkstra and the solver,
and checks that all three optima agree (1e-9 relative).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

SIZES = (1_000, 10_000, 100_000, 1_000_000)
KINDS = ("demo", "trim", "program", "apt")
STAGES = ("read", "plan_ik", "global", "local", "evaluate", "track", "linearise", "write_nc", "verify", "planner",
          "axes_csv")
OUTPUT = "joint"         # --output: the NC programs' mode (SPEC 9)

# ---------------------------------------------------------------------------------------------
# Synthetic CL data


def demo_points(n: int) -> np.ndarray:
    from laserpose.core.demo import demo_loop
    return demo_loop(n - 1)          # n - 1 distinct points and the first repeated: n rows


def trim_points(n: int) -> np.ndarray:
    """A wavy trim line from x = 900 to 3600 mm; tilt 10-35 deg, azimuth turning 4 times."""
    s = np.linspace(0.0, 1.0, n)
    x = 900.0 + 2700.0 * s
    y = 1250.0 + 350.0 * np.sin(2 * np.pi * 3.0 * s)
    z = 150.0 + 40.0 * np.sin(2 * np.pi * 7.0 * s)
    beta = np.radians(22.5 + 12.5 * np.sin(2 * np.pi * 5.0 * s))
    phi = 2 * np.pi * 4.0 * s + 0.3 * np.sin(2 * np.pi * 11.0 * s)
    return np.column_stack([x, y, z, np.sin(beta) * np.cos(phi), np.sin(beta) * np.sin(phi), np.cos(beta)])


def pole_points(n: int) -> np.ndarray:
    """SPEC 12's hard case, near the pole everywhere: a flat line from x = 900 to 3600 mm whose
    vertical tool axis carries CAM noise, tilts of 0.01-0.3 deg at random azimuths (seeded)."""
    rng = np.random.default_rng(25)
    s = np.linspace(0.0, 1.0, n)
    tilt = np.radians(rng.uniform(0.01, 0.3, n))
    psi = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack([900.0 + 2700.0 * s, np.full(n, 1250.0), np.full(n, 100.0), np.sin(tilt) * np.cos(psi),
                            np.sin(tilt) * np.sin(psi), np.cos(tilt)])


PER_CONTOUR = 200


def program_points(n: int):
    """Closed holes of 200 points (the last repeats the first), on a grid; axis tilted outwards.

    Returns the points and one label per point (``hole-<k>``)."""
    m = max(1, n // PER_CONTOUR)
    rng = np.random.default_rng(12345)
    cols = int(math.ceil(math.sqrt(m * 2.7)))
    rows_ = int(math.ceil(m / cols))
    pts, labels = [], []
    left = n
    for k in range(m):
        cnt = PER_CONTOUR if k < m - 1 else left
        left -= cnt
        cx = 900.0 + 2700.0 * ((k % cols) + 0.5) / cols
        cy = 900.0 + 700.0 * ((k // cols) + 0.5) / max(rows_, 1)
        r = rng.uniform(5.0, 12.0)
        t = rng.uniform(-np.pi, np.pi) + np.linspace(0.0, 2 * np.pi, cnt)
        beta = np.radians(rng.uniform(8.0, 30.0))
        p = np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t), np.full(cnt, 120.0),
                             np.sin(beta) * np.cos(t), np.sin(beta) * np.sin(t), np.full(cnt, np.cos(beta))])
        p[-1] = p[0]
        pts.append(p)
        labels.append(np.full(cnt, f"hole-{k}", dtype=object))
    return np.vstack(pts), np.concatenate(labels)


def write_cl_apt(path: str, n: int) -> None:
    """An NX-like CLSF of the trim line: 6-value GOTOs every 4th, 3-value ones between, RAPID every 2000."""
    pts = trim_points(n)
    out = ["TOOL PATH/BENCH,TOOL,LASER", "TLDATA/MILL,1.0000,0.0000,10.0000,0.0000,0.0000",
           "MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,1.0000000,0.0000000",
           "FEDRAT/MMPM,18000.0000"]
    for q, (x, y, z, i, j, k) in enumerate(pts.tolist()):
        if q % 2000 == 0 and q:
            out.append("RAPID")
        out.append(f"GOTO/{x:.4f},{y:.4f},{z:.4f},{i:.7f},{j:.7f},{k:.7f}" if q % 4 == 0 or q % 2000 == 0
                   else f"GOTO/{x:.4f},{y:.4f},{z:.4f}")
    out.append("END-OF-PATH")
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")


def write_cl_apt_curves(path: str, n: int) -> None:
    """NX-like CLSF of arcs (quarter circles), helices (TIMES,2 ramps) and NURBS curves: >= n points."""
    out = ["TOOL PATH/BENCH,TOOL,LASER", "TLDATA/MILL,1.0000,0.0000,10.0000,0.0000,0.0000",
           "MSYS/0.0000,0.0000,0.0000,1.0000000,0.0000000,0.0000000,0.0000000,1.0000000,0.0000000",
           "FEDRAT/MMPM,18000.0000", "GOTO/100.0000,100.0000,100.0000,0.0000000,0.0000000,1.0000000"]
    x, y, z = 100.0, 100.0, 100.0
    r = 20.0
    total = 0
    k = 0
    while total < n:
        kind = k % 3
        if kind == 0:        # a quarter circle clockwise (NX) about +Z, centre r to the right of the heading +x
            cx, cy = x, y - r
            ex, ey = x + r, y - r
            out.append(f"CIRCLE/{cx:.4f},{cy:.4f},{z:.4f},0.0000000,0.0000000,1.0000000,{r:.4f},0.0100,0.5000,10.0000,0.0000")
            out.append(f"GOTO/{ex:.4f},{ey:.4f},{z:.4f}")
            x, y = ex, ey
            out.append(f"GOTO/{x + 5:.4f},{y:.4f},{z:.4f}")
            x += 5
            total += 36 + 1
        elif kind == 1:      # a helix: two turns of r = 5 and 1 mm down, centre at the end's height
            out.append(f"CIRCLE/{x - 5:.4f},{y:.4f},{z - 1:.4f},0.0000000,0.0000000,1.0000000,5.0000,0.0100,0.5000,10.0000,0.0000,TIMES,2")
            z -= 1
            out.append(f"GOTO/{x:.4f},{y:.4f},{z:.4f}")
            total += 160
        else:                # a NURBS of 6 control points ahead, 3 spans
            out.append("NURBS/")
            out.append("KNOT/10.0000000,20.0000000,30.0000000")
            pts = [(x + 8 * q, y + (6 if q % 2 else -6) * (q < 5), z) for q in range(1, 6)]
            out += [f"CNTRL/{a:.4f},{b:.4f},{c:.4f}" for a, b, c in pts]
            x, y = pts[-1][0], pts[-1][1]
            total += 60
        if x > 3000:
            out.append("RAPID")
            x, y, z = 100.0, y + 80.0, 100.0
            if y > 2400:
                y = 100.0
            out.append(f"GOTO/{x:.4f},{y:.4f},{z:.4f}")
        k += 1
    out.append("END-OF-PATH")
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")


def apt_read_table(work: str, repeat: int) -> list[str]:
    """Seconds to read APT files (``read_cl``, best of ``repeat``, after one warm-up read)."""
    from laserpose.io.readers import read_cl
    files = []
    real = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "real-cases", "cl",
                        "nx_variable_contour_ust_a2.cls")
    if os.path.exists(real):
        files.append(("NX ust_a2.cls (real, 20,057 GOTO)", real))
    big = os.path.join(work, "apt-read-1000000.cls")
    if not os.path.exists(big):
        write_cl_apt(big, 1_000_000)
    files.append(("NX-like APT, 1,000,000 GOTO", big))
    curves = os.path.join(work, "apt-read-curves-1000000.cls")
    if not os.path.exists(curves):
        write_cl_apt_curves(curves, 1_000_000)
    files.append(("NX-like APT of arcs, helices (TIMES,2) and NURBS, >= 1,000,000 points (SPEC 10a)", curves))
    lines = ["| APT file | bytes | points | read s |", "|---|---:|---:|---:|"]
    for label, path in files:
        read_cl(path)
        t, cl = best_of(lambda: read_cl(path), repeat)
        lines.append(f"| {label} | {os.path.getsize(path):,} | {cl.n:,} | {t:.3f} |")
    return lines


def write_cl_csv(path: str, kind: str, n: int) -> None:
    """The CL CSV of ``n`` points of a path kind, floats written to round-trip (repr)."""
    if kind == "apt":
        write_cl_apt(path, n)
        return
    labels = None
    if kind == "program":
        pts, labels = program_points(n)
    elif kind == "demo":
        pts = demo_points(n)
    elif kind == "trim":
        pts = trim_points(n)
    elif kind == "pole":
        pts = pole_points(n)
    else:
        raise ValueError(kind)
    with open(path, "w", newline="\n") as fh:
        fh.write("x,y,z,i,j,k\n" if labels is None else "contour,x,y,z,i,j,k\n")
        rows = pts.tolist()
        for a in range(0, len(rows), 50_000):
            chunk = rows[a:a + 50_000]
            if labels is None:
                fh.write("".join(f"{x!r},{y!r},{z!r},{i!r},{j!r},{k!r}\n" for x, y, z, i, j, k in chunk))
            else:
                fh.write("".join(f"{lab},{x!r},{y!r},{z!r},{i!r},{j!r},{k!r}\n"
                                 for lab, (x, y, z, i, j, k) in zip(labels[a:a + 50_000], chunk)))


# ---------------------------------------------------------------------------------------------
# Timing


def best_of(fn, repeat: int):
    best, out = math.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


#: Wall-clock target of the whole 1e6-point ``optimize`` by output mode (issue 10, item 7).
CLI_LIMIT_S = {"joint": 6.0, "tcp": 5.0}
#: The same with admissible pairs only (the default), any mode (issue 11, item 6).
ISSUE11_CLI_LIMIT_S = 5.0


def track_all_pairs(cl, plan, machine):
    """SPEC 9 tracking for every candidate pair of every cutting segment: the admissibility mask the
    solvers use (one track per segment and B sign, winding by shift, limits along the track)."""
    from laserpose.core.program import admissible_pairs
    return admissible_pairs(plan, machine)


def stages(path: str, machine, repeat: int) -> dict:
    """Seconds of each stage of ``optimize`` (best of ``repeat``), in this process."""
    from laserpose.api import prepare
    from laserpose.core.program import build_plan, choose, result_of
    from laserpose.io.readers import read_cl
    from laserpose.io.writers import axes_csv_bytes

    t = {}
    t["read"], cl = best_of(lambda: read_cl(path, None, machine), repeat)
    t["plan_ik"], plan = best_of(lambda: build_plan(cl, machine), repeat)
    t["global"], (choice, pre) = best_of(lambda: choose(plan, machine, "global", "absolute"), repeat)
    t["local"], _ = best_of(lambda: choose(plan, machine, "local", "absolute"), repeat)
    t["evaluate"], res = best_of(lambda: result_of(cl, plan, machine, choice, "global", "absolute", pre),
                                 repeat)
    t["track"], _ = best_of(lambda: track_all_pairs(cl, plan, machine), repeat)
    # What cmd_optimize does for --nc (laserpose.api's Optimization, with the default options):
    # each stage timed on a fresh Optimization given the stages before it.
    written = prepare(machine, OUTPUT)
    t["linearise"], lin = best_of(lambda: written(res).linearisation, repeat)

    def given_lin():
        run = written(res)
        run._lin = lin
        return run

    def text():
        run = given_lin()
        return run.nc_unchecked(), run._program().n

    t["write_nc"], (data, n_blocks) = best_of(text, repeat)
    t["verify"], prog = best_of(lambda: given_lin().check_nc(data, path + ".ngc"), repeat)
    from laserpose.nc.planner import plan as plan_motion

    def planned():      # SPEC 11's controller block: planned afresh each time (plan() keeps a program's plan)
        prog.__dict__.pop("_plans", None)
        return plan_motion(prog, machine)

    t["planner"], _ = best_of(planned, repeat)
    t["blocks"] = n_blocks
    t["inserted_blocks"] = lin.inserted_blocks
    t["axes_csv"], _ = best_of(lambda: axes_csv_bytes(res), repeat)
    t["points"] = cl.n
    t["nodes"] = plan.n_nodes
    t["candidates"] = int(plan.cands.offsets[-1])
    t["contours"] = len(cl.labels)
    t["energy_j"] = float(res.energy.sum())
    return t


# Runs one command and prints its wall time and rusage. It is started as a small fresh process, so
# that the peak RSS it reports is the command's own: a child forked straight from this (large)
# process would inherit its high-water mark in ru_maxrss.
_RUNNER = r"""
import json, os, subprocess, sys, time
cmd, out, err = json.loads(sys.argv[1])
with open(out, "wb") as so, open(err, "wb") as se:
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=so, stderr=se)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
print(json.dumps({"wall": wall, "code": os.waitstatus_to_exitcode(status), "cpu": ru.ru_utime + ru.ru_stime,
                  "user": ru.ru_utime, "sys": ru.ru_stime, "maxrss_kb": ru.ru_maxrss}))
"""


def run_cli(path: str, out_dir: str, repeat: int, extra=(), timeout: float | None = None) -> dict:
    """Wall clock from start-up, CPU and peak RSS of ``laserpose optimize`` (best of ``repeat``);
    ``extra`` options (``--cone 0.5``); past ``timeout`` s the run is stopped and the wall is inf."""
    nc = os.path.join(out_dir, "out.ngc")
    axes = os.path.join(out_dir, "out-axes.csv")
    cmd = [sys.executable, "-m", "laserpose", "optimize", path, "--nc", nc, "--axes-csv", axes, "--output", OUTPUT,
           *extra]
    so, se = os.path.join(out_dir, "stdout"), os.path.join(out_dir, "stderr")
    runs = []
    for _ in range(repeat):
        try:
            r = subprocess.run([sys.executable, "-c", _RUNNER, json.dumps([cmd, so, se])], capture_output=True,
                               text=True, check=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"cli_wall_s": math.inf, "cli_walls_s": [math.inf], "cli_cpu_s": math.inf, "cli_user_s": math.inf,
                    "cli_sys_s": math.inf, "cli_peak_rss_bytes": 0, "timed_out": timeout}
        rec = json.loads(r.stdout)
        if rec["code"] != 0:
            with open(se) as fh:
                raise RuntimeError(f"{' '.join(cmd)} exited {rec['code']}: {fh.read()}")
        runs.append(rec)
    best = min(runs, key=lambda x: x["wall"])
    return {"cli_wall_s": best["wall"], "cli_walls_s": [x["wall"] for x in runs],
            "cli_cpu_s": min(x["cpu"] for x in runs), "cli_user_s": best["user"], "cli_sys_s": best["sys"],
            "cli_peak_rss_bytes": max(x["maxrss_kb"] for x in runs) * 1024}


# ---------------------------------------------------------------------------------------------
# Dijkstra over the pair-state graph (SPEC 4), built from the SPEC 3 formulas


def pair_state_graph(cl, plan, machine, mode="absolute"):
    """Edges (u, v, w) of the exact pair-state shortest-path problem.

    State (k, a, b): node k-1 took candidate a, node k took b (node 0: a = -1). The edge
    (k-1, z, a) -> (k, a, b) carries the arrival energy of node k (Wf, plus kappa(E) + kappa(-E)
    of a rapid move) and kappa(dE_{k-1}) of node k-1, which needs both segments; the edge into
    the sink carries node N-1's kappa(0 - E_in). Sources: the states of node 0 (weight 0).
    """
    assert mode == "absolute"
    F = plan.feed
    k_dl, j_b, j_c, m_b, m_c, k_eb, k_ec = machine.dynamics_vector()
    off = plan.cands.offsets
    B, C = plan.cands.b, plan.cands.c
    n = plan.n_nodes
    K = np.diff(off)
    # state ids
    base = np.zeros(n + 1, dtype=np.int64)
    base[1] = K[0]
    for k in range(1, n):
        base[k + 1] = base[k] + K[k - 1] * K[k]
    sink = int(base[n])
    us, vs, ws = [], [], []
    e_prev = np.zeros((1, K[0]))            # E_in at node k-1 per state (z, a); node 0: at rest
    for k in range(1, n):
        a_b = B[off[k - 1]:off[k]][:, None]
        a_c = C[off[k - 1]:off[k]][:, None]
        dB = B[off[k]:off[k + 1]][None, :] - a_b
        dC = C[off[k]:off[k + 1]][None, :] - a_c
        L = np.sqrt(plan.d2[k] + k_dl ** 2 * (dB * dB + dC * dC))
        with np.errstate(invalid="ignore", divide="ignore"):
            wb = np.where(L > 0, F[k] * dB / L, 0.0)
            wc = np.where(L > 0, F[k] * dC / L, 0.0)
        E = 0.5 * j_b * wb * wb + 0.5 * j_c * wc * wc
        tb = m_b - k_eb * np.abs(wb)
        tc = m_c - k_ec * np.abs(wc)
        Wf = tb * np.abs(dB) + tc * np.abs(dC)
        ok = (tb >= 0) & (tc >= 0)
        cut = plan.kind[k] == 0
        arrival = Wf if cut else Wf + 2 * np.abs(E)
        e_in = E if cut else np.zeros_like(E)            # (a, b)
        kz = e_prev.shape[0]
        ka, kb = E.shape
        # weight[z, a, b] = arrival[a, b] + |e_in[a, b] - e_prev[z, a]|
        w = arrival[None, :, :] + np.abs(e_in[None, :, :] - e_prev[:, :, None])
        z_i, a_i, b_i = np.meshgrid(np.arange(kz), np.arange(ka), np.arange(kb), indexing="ij")
        sel = np.broadcast_to(ok[None, :, :], w.shape)
        if k == 1:
            u = base[0] + a_i
        else:
            u = base[k - 1] + z_i * ka + a_i
        v = base[k] + a_i * kb + b_i
        us.append(u[sel])
        vs.append(v[sel])
        ws.append(w[sel])
        e_prev = e_in
    last = np.arange(base[n - 1], base[n]) if n > 1 else np.arange(base[0], base[1])
    us.append(last)
    vs.append(np.full(len(last), sink))
    ws.append(np.abs(e_prev).reshape(-1) if n > 1 else np.zeros(len(last)))
    u = np.concatenate(us)
    v = np.concatenate(vs)
    w = np.concatenate(ws)
    sources = np.arange(base[0], base[1])
    return u, v, w, sources, sink, sink + 1


def dijkstra_comparison(n: int, machine, repeat: int) -> dict:
    import networkx as nx
    import scipy
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    from laserpose.core.demo import demo_loop
    from laserpose.core.energy import Dynamics
    from laserpose.core.model import CLData
    from laserpose.core.program import build_plan
    from laserpose.core.solver import solve_global

    pts = demo_loop(n - 1)
    cl = CLData.from_arrays(pts[:, :3], pts[:, 3:], labels=["loop"])
    plan = build_plan(cl, machine)
    dyn = Dynamics.of(machine)
    t_build, (u, v, w, sources, sink, size) = best_of(lambda: pair_state_graph(cl, plan, machine), 1)
    csr = sp.csr_matrix((w, (u, v)), shape=(size, size))

    def ours_run():
        return solve_global(plan.cands, plan.kind, plan.d2, plan.feed, dyn, "absolute")

    def scipy_run():
        return dijkstra(csr, directed=True, indices=sources, min_only=True)
    # Interleaved, best of each: a burst of other load on the machine hits both alike.
    t_ours = t_scipy = math.inf
    for _ in range(max(3 * repeat, 9)):
        t, (choice, ours) = best_of(ours_run, 1)
        t_ours = min(t_ours, t)
        t, dist = best_of(scipy_run, 1)
        t_scipy = min(t_scipy, t)
    opt_scipy = float(dist[sink])

    t_nxb = time.perf_counter()
    g = nx.DiGraph()
    g.add_node("s")
    g.add_weighted_edges_from(zip(u.tolist(), v.tolist(), w.tolist()))
    g.add_weighted_edges_from(("s", int(s), 0.0) for s in sources)
    t_nxb = time.perf_counter() - t_nxb
    t_nx, opt_nx = best_of(lambda: nx.dijkstra_path_length(g, "s", sink), repeat)

    def rel(a, b):
        return abs(a - b) / max(abs(a), abs(b))
    return {"n": n, "candidates": int(plan.cands.offsets[-1]), "states": int(size), "edges": int(len(w)),
            "ours_s": t_ours, "ours_j": ours, "scipy_s": t_scipy, "scipy_j": opt_scipy,
            "networkx_s": t_nx, "networkx_j": float(opt_nx), "graph_build_s": t_build,
            "networkx_graph_build_s": t_nxb, "ratio_networkx": t_nx / t_ours, "ratio_scipy": t_scipy / t_ours,
            "rel_diff_scipy": rel(ours, opt_scipy), "rel_diff_networkx": rel(ours, float(opt_nx)),
            "scipy_version": scipy.__version__, "networkx_version": nx.__version__}


# ---------------------------------------------------------------------------------------------
# Report


def fmt_s(x: float) -> str:
    return f"{x:.3f}" if x >= 0.01 else f"{x * 1000:.2f}ms"


def machine_info() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), "?")
    except OSError:
        model = platform.processor() or "?"
    try:
        load = os.getloadavg()
        load = f", load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at start"
    except OSError:
        load = ""
    import numba
    return (f"{model}, {os.cpu_count()} logical CPUs{load}; Python {platform.python_version()}, "
            f"numpy {np.__version__}, numba {numba.__version__}")


def print_table(rows: list[dict]) -> None:
    head = ["path", "N", "read", "plan+IK", "global", "local", "evaluate", "track", "linearise", "write NC",
            "verify", "planner", "axes CSV", "blocks", "CLI wall", "CLI cpu", "CLI peak MB", "CLI us/pt"]
    out = [head]
    for r in rows:
        out.append([r["kind"], f"{r['points']:,}", *(fmt_s(r[s]) for s in STAGES), f"{r['blocks']:,}",
                    fmt_s(r["cli_wall_s"]),
                    fmt_s(r["cli_cpu_s"]), f"{r['cli_peak_rss_bytes'] / 2**20:.0f}", f"{r['cli_wall_s'] / r['points'] * 1e6:.2f}"])
    widths = [max(len(row[q]) for row in out) for q in range(len(head))]
    lines = ["| " + " | ".join(c.ljust(widths[q]) if q == 0 else c.rjust(widths[q]) for q, c in enumerate(row))
             + " |" for row in out]
    lines.insert(1, "|" + "|".join("-" * (w + 2) if q == 0 else "-" * (w + 1) + ":" for q, w in enumerate(widths))
                 + "|")
    print("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default=",".join(str(s) for s in SIZES),
                    help="comma-separated N (1e3 notation allowed); default 1e3,1e4,1e5,1e6")
    ap.add_argument("--kinds", default=",".join(KINDS), help=f"path kinds (default {','.join(KINDS)})")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement; the best is kept (default 3)")
    ap.add_argument("--dijkstra-n", type=float, default=2e4, help="N of the Dijkstra comparison (0: skip)")
    ap.add_argument("--json", metavar="OUT", help="also write the numbers as JSON")
    ap.add_argument("--cone", type=float, default=0.5, metavar="DEG",
                    help="SPEC 12 (issue 25): also run the CLI with --cone DEG on every kind at the largest size, "
                         "and on a file near the pole everywhere (default 0.5; 0: skip)")
    ap.add_argument("--pole-n", type=float, default=1e5, help="points of that near-pole file (default 1e5)")
    ap.add_argument("--pole-timeout", type=float, default=300.0, metavar="S",
                    help="stop the near-pole run after S seconds (default 300)")
    ap.add_argument("--keep", metavar="DIR", help="write the CL files into DIR and keep them")
    ap.add_argument("--apt-read", action="store_true", help="only time reading APT files (see apt above)")
    ap.add_argument("--output", choices=("joint", "tcp"), default="joint",
                    help="mode of the NC programs (SPEC 9; default joint)")
    args = ap.parse_args(argv)
    global OUTPUT
    OUTPUT = args.output
    sizes = [int(float(s)) for s in args.sizes.split(",") if s]
    kinds = [k for k in args.kinds.split(",") if k]

    from laserpose.machine import load_machine
    machine = load_machine("esamo-2545")
    print(f"# laserpose benchmarks\n\n{machine_info()}\n")
    tmp = tempfile.TemporaryDirectory(prefix="laserpose-bench-")
    work = args.keep or tmp.name
    os.makedirs(work, exist_ok=True)
    if args.apt_read:
        print("\n".join(apt_read_table(work, args.repeat)))
        return 0

    # The package's bytecode, as ``pip install`` writes it and as Python writes it on the first
    # import unless PYTHONDONTWRITEBYTECODE is set (it is, in some sandboxes: then every run of
    # the CLI compiles the sources again, 0.1 s; benchmarks/README.md).
    import compileall
    import laserpose
    compileall.compile_dir(os.path.dirname(laserpose.__file__), quiet=1)
    # Warm-up: compile (first run ever) or load the cached kernels, in this process and on disk.
    warm = os.path.join(work, "warm.csv")
    write_cl_csv(warm, "program", 2_000)
    t_cold = time.perf_counter()
    stages(warm, machine, 1)
    t_cold = time.perf_counter() - t_cold
    run_cli(warm, work, 1)
    if "apt" in kinds:       # the APT reader's first call imports polars' string kernels
        warm_apt = os.path.join(work, "warm.cls")
        write_cl_apt(warm_apt, 2_000)
        stages(warm_apt, machine, 1)

    rows = []
    small = os.path.join(work, "demo-100.csv")
    write_cl_csv(small, "demo", 100)
    hundred = run_cli(small, work, max(args.repeat, 3))
    for kind in kinds:
        for n in sizes:
            path = os.path.join(work, f"{kind}-{n}." + ("cls" if kind == "apt" else "csv"))
            if not os.path.exists(path):
                write_cl_csv(path, kind, n)
            r = {"kind": kind, "file_bytes": os.path.getsize(path)}
            r.update(stages(path, machine, args.repeat))
            r.update(run_cli(path, work, args.repeat))
            rows.append(r)
            print(f"  {kind:8s} N={n:>9,}: CLI {r['cli_wall_s']:.2f} s, "
                  f"{r['cli_peak_rss_bytes'] / 2**20:.0f} MB", file=sys.stderr, flush=True)

    cone_rows = []
    if args.cone > 0:       # SPEC 12: the beam's cone, on the kinds at the largest size and near the pole
        for kind in kinds:
            n = max(sizes)
            path = os.path.join(work, f"{kind}-{n}." + ("cls" if kind == "apt" else "csv"))
            rc = run_cli(path, work, args.repeat, ("--cone", str(args.cone)))
            cone_rows.append({"kind": kind, "points": n, **rc})
        pole_n = int(args.pole_n)
        if pole_n > 0:
            path = os.path.join(work, f"pole-{pole_n}.csv")
            write_cl_csv(path, "pole", pole_n)
            rc = run_cli(path, work, 1, ("--cone", str(args.cone)), timeout=args.pole_timeout)
            plain = run_cli(path, work, 1)
            cone_rows.append({"kind": "pole", "points": pole_n, **rc, "without_cone_wall_s": plain["cli_wall_s"]})

    print("Seconds, best of", args.repeat, "(in-process stages after warm-up; CLI = whole `laserpose optimize"
          " CL --nc OUT --axes-csv OUT` subprocess from start-up: wall clock, and user + system CPU).\n")
    print_table(rows)
    print(f"\n100-point demo file, whole CLI from start-up: {hundred['cli_wall_s']:.3f} s "
          f"(peak {hundred['cli_peak_rss_bytes'] / 2**20:.0f} MB)")
    print(f"first optimize in this process (kernels loaded from the cache, or compiled): {t_cold:.2f} s")

    # Linear growth: seconds per point and ratio between the two largest sizes.
    if len(sizes) >= 2:
        a, b = sorted(sizes)[-2:]
        print(f"\nGrowth from N = {a:,} to {b:,} (x{b / a:g}); 1.0 is linear:")
        for kind in kinds:
            ra = next(r for r in rows if r["kind"] == kind and r["points"] == a)
            rb = next(r for r in rows if r["kind"] == kind and r["points"] == b)
            parts = [f"{s} {(rb[s] / ra[s]) / (b / a):.2f}" for s in ("read", "plan_ik", "global", "write_nc",
                                                                       "verify", "planner")]
            parts.append(f"CLI {(rb['cli_wall_s'] / ra['cli_wall_s']) / (b / a):.2f}")
            print(f"  {kind:8s} " + ", ".join(parts))

    dj = None
    if args.dijkstra_n > 0:
        dj = dijkstra_comparison(int(args.dijkstra_n), machine, args.repeat)
        print(f"\nPair-state problem of the demo loop, N = {dj['n']:,} ({dj['candidates']:,} candidates, "
              f"{dj['states']:,} states, {dj['edges']:,} edges; building the graph {dj['graph_build_s']:.2f} s "
              f"with numpy, networkx graph {dj['networkx_graph_build_s']:.2f} s, not counted):\n")
        print("| method | seconds | optimum [J] | ours faster by |")
        print("|---|---:|---:|---:|")
        print(f"| laserpose global kernel | {dj['ours_s']:.4f} | {dj['ours_j']:.9f} | |")
        print(f"| scipy.sparse.csgraph.dijkstra {dj['scipy_version']} | {dj['scipy_s']:.4f} | {dj['scipy_j']:.9f} "
              f"| {dj['ratio_scipy']:.0f}x |")
        print(f"| networkx.dijkstra_path_length {dj['networkx_version']} | {dj['networkx_s']:.4f} | "
              f"{dj['networkx_j']:.9f} | {dj['ratio_networkx']:.0f}x |")
        print(f"\nrelative differences of the optima: scipy {dj['rel_diff_scipy']:.1e}, "
              f"networkx {dj['rel_diff_networkx']:.1e}")

    if cone_rows:
        print(f"\nSPEC 12, `laserpose optimize CL --nc OUT --axes-csv OUT --cone {args.cone:g}` (wall s, peak MB):\n")
        print("| path | N | CLI wall | peak MB |")
        print("|---|---:|---:|---:|")
        for r in cone_rows:
            wall = (f"> {r['timed_out']:g} (stopped)" if "timed_out" in r else f"{r['cli_wall_s']:.3f}")
            extra = (f" (without the cone {r['without_cone_wall_s']:.3f})" if "without_cone_wall_s" in r else "")
            print(f"| {r['kind']} | {r['points']:,} | {wall}{extra} | {r['cli_peak_rss_bytes'] / 2**20:.0f} |")

    # Targets
    print("\n## Targets\n")
    checks = []
    for r in cone_rows:
        limit = 10.0 if r["kind"] == "pole" else 5.0
        if r["kind"] == "pole" or r["points"] >= 1_000_000:
            checks.append((f"whole CLI with --cone {args.cone:g} (SPEC 12), {r['kind']} N={r['points']:,} <= {limit:g} s "
                           "wall", r["cli_wall_s"], r["cli_wall_s"] <= limit))
    big = [r for r in rows if r["points"] >= 1_000_000]
    for r in big:
        checks.append((f"global solve with tracking (SPEC 9), {r['kind']} N={r['points']:,} "
                       f"({r['candidates'] / r['nodes']:.1f} candidates/point) <= 1 s", r["global"],
                       r["global"] <= 1.0))
        checks.append((f"tracking of all candidate pairs (SPEC 9), {r['kind']} N={r['points']:,} <= 1 s",
                       r["track"], r["track"] <= 1.0))
        checks.append((f"local solve faster than global, {r['kind']}", r["local"], r["local"] < r["global"]))
        # issue 20, item 6: the planner model over the program's blocks (2.58e6 for the program kind) <= 1 s
        checks.append((f"planner model ({OUTPUT}), {r['kind']} N={r['points']:,} ({r['blocks']:,} blocks) <= 1 s",
                       r["planner"], r["planner"] <= 1.0))
        # issue 10: a linearised, verified program and the axes CSV in <= 6 s (joint), <= 5 s (tcp)
        limit = CLI_LIMIT_S[OUTPUT]
        checks.append((f"whole CLI ({OUTPUT}), {r['kind']} N={r['points']:,} <= {limit:g} s wall", r["cli_wall_s"],
                       r["cli_wall_s"] <= limit))
        if limit != ISSUE11_CLI_LIMIT_S:   # issue 11, item 6: the whole optimize, admissibility on
            checks.append((f"whole CLI ({OUTPUT}, admissible pairs), {r['kind']} N={r['points']:,} <= "
                           f"{ISSUE11_CLI_LIMIT_S:g} s wall", r["cli_wall_s"], r["cli_wall_s"] <= ISSUE11_CLI_LIMIT_S))
        checks.append((f"peak memory of that run <= 1.5 GB, {r['kind']}", r["cli_peak_rss_bytes"] / 2**30,
                       r["cli_peak_rss_bytes"] <= 1.5 * 2**30))
    checks.append(("100-point file, whole CLI <= 1.5 s wall", hundred["cli_wall_s"], hundred["cli_wall_s"] <= 1.5))
    if dj:
        checks.append((f">= 100x faster than networkx Dijkstra at N={dj['n']:,}", dj["ratio_networkx"],
                       dj["ratio_networkx"] >= 100 and dj["rel_diff_networkx"] <= 1e-9))
        checks.append((f">= 10x faster than scipy dijkstra at N={dj['n']:,}", dj["ratio_scipy"],
                       dj["ratio_scipy"] >= 10 and dj["rel_diff_scipy"] <= 1e-9))
    if len(sizes) >= 2:
        a, b = sorted(sizes)[-2:]
        for kind in kinds:
            ra = next(r for r in rows if r["kind"] == kind and r["points"] == a)
            rb = next(r for r in rows if r["kind"] == kind and r["points"] == b)
            work_a = sum(ra[s] for s in STAGES if s != "local")
            work_b = sum(rb[s] for s in STAGES if s != "local")
            g = (work_b / work_a) / (b / a)
            checks.append((f"linear growth {a:,} -> {b:,}, {kind}: (t_b/t_a)/(N_b/N_a) of the stages in 0.7-1.4",
                           g, 0.7 <= g <= 1.4))
    for name, val, ok in checks:
        print(f"- {'met' if ok else 'NOT met'}: {name} (measured {val:.3g})")

    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine_info(), "rows": rows, "cone_rows": cone_rows, "hundred": hundred, "dijkstra": dj,
                       "targets": [{"target": n_, "measured": v, "met": bool(o)} for n_, v, o in checks]},
                      fh, indent=2)
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
