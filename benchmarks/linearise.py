#!/usr/bin/env python
"""Blocks and controller time: SPEC 9's halving against the longest admissible steps (issue 21 item 5).

Usage (from the repository root)::

    python benchmarks/linearise.py              # about two minutes
    python benchmarks/linearise.py --json out.json

Writes each program of the LinuxCNC tests (``tests/test_lcnc_planner.py``'s parts and
``tests/test_lcnc_motion.py``'s paths, joint on ``esamo-2545``, tcp on ``linuxcnc-5axiskins``
with the part moved to its middle, as the tests do) twice with ``laserpose optimize``: its cutting
segments split by SPEC 9's halving alone, and into blocks as long as the tolerance lets them be
(:func:`laserpose.core.linearise._greedy`, the default), under the same rule for what a block
must meet. Prints a markdown table: motion blocks, the time on the controller (the planner model
``linuxcnc-2.9``, held against LinuxCNC's own planner by ``tests/test_lcnc_planner.py``), its
exact stops, and the planned motion's largest tip and axis deviation, laser on.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import laserpose.core.linearise as lin  # noqa: E402
from laserpose.cli import main as cli_main  # noqa: E402


def _parts() -> dict[str, tuple[np.ndarray, str]]:
    from test_lcnc_motion import _paths
    from test_lcnc_planner import parts
    out = dict(parts())
    for name, cl in _paths().items():
        if name != "demo":          # (the planner tests' demo16)
            out.setdefault(name, (cl, ""))
    return out


def _run(d: Path, name: str, cl: np.ndarray, variant: str, output: str, longest: bool) -> dict:
    from test_lcnc_motion import CONES
    from test_lcnc_planner import _machine_file
    machine = _machine_file(d, "esamo-2545" if output == "joint" else "linuxcnc-5axiskins", variant)
    offset = np.zeros(3) if output == "joint" else -np.round(cl[:, :3].mean(axis=0))
    csv = d / f"{name}.csv"
    csv.write_text("x,y,z,i,j,k\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in cl) + "\n")
    summary = d / f"{name}-{output}-{longest}.json"
    args = ["optimize", str(csv), "--nc", str(d / f"{name}-{output}-{longest}.ngc"), "--summary-json", str(summary),
            "--machine", str(machine), "--output", output,
            "--work-offset=" + ",".join(repr(float(v)) for v in offset)]
    if name in CONES:
        args += ["--cone", str(CONES[name])]
    lin.LONGEST_STEPS = longest
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            code = cli_main(args)
    finally:
        lin.LONGEST_STEPS = True
    if code != 0:
        raise SystemExit(f"laserpose {' '.join(args)} exited {code}")
    s = json.loads(summary.read_text())
    c = s["controller"]
    return {"blocks": s["blocks"], "time_s": c["time_s"], "stops": len(c.get("exact_stops", [])),
            "tip_mm": c["max_tip_deviation_mm"], "axis_deg": c["max_axis_deviation_deg"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for output in ("joint", "tcp"):
            for name, (cl, variant) in _parts().items():
                before = _run(d, name, cl, variant, output, False)
                after = _run(d, name, cl, variant, output, True)
                rows.append({"part": name, "mode": output, "halving": before, "longest": after})
    print("| part | mode | blocks halving | blocks longest | controller s halving | controller s longest | change "
          "| exact stops | planned tip mm | planned axis deg |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        b, a = r["halving"], r["longest"]
        print(f"| {r['part']} | {r['mode']} | {b['blocks']} | {a['blocks']} | {b['time_s']:.3f} | {a['time_s']:.3f} | "
              f"{100 * (a['time_s'] / b['time_s'] - 1):+.1f} % | {b['stops']} / {a['stops']} | "
              f"{b['tip_mm']:.4f} / {a['tip_mm']:.4f} | {b['axis_deg']:.4f} / {a['axis_deg']:.4f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
