#!/usr/bin/env python
"""The demo programs on LinuxCNC 2.9's own motion controller: its motion time beside laserpose's.

Usage (from the repository root, as root or a user who may run LinuxCNC; needs the Debian
package ``linuxcnc-uspace``)::

    python benchmarks/linuxcnc.py              # about a minute: each program runs in real time
    python benchmarks/linuxcnc.py --json out.json

Writes the demo (``laserpose demo``) in each output mode, runs its programs headless through
LinuxCNC's task, trajectory planner and motion controller (``tests/lcnc_motion.py``: joint
programs on ``trivkins`` XYZBC with the limits of ``esamo-2545``, tcp programs on
``5axiskins`` with the ``linuxcnc-5axiskins`` preset), samples the joints at the servo period
and prints a markdown table: laserpose's cycle time (the sum of the programmed G93 block
times), LinuxCNC's motion time of the laser-on part and of the whole program, and the largest
distance of the tip (forward kinematics of the sampled joints) from the CL chords and angle of
the tool axis from the reference axis (``lcnc_motion.axis_deviation``), laser on.
docs/linuxcnc.md holds the table and what it shows.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import lcnc_motion as lm

from laserpose.cli import main as laserpose


def _machine_file(name: str) -> Path:
    import laserpose.machine
    return Path(laserpose.machine.__file__).with_name("presets") / f"{name}.toml"


def _cl_points(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", comments="#", skiprows=2)


def laser_on_time(r: lm.ProgramRun) -> float:
    """Servo cycles from the first to the last laser-on cycle in which a joint moves."""
    moving = np.r_[False, np.any(np.abs(np.diff(r.joints, axis=0)) > 1e-9, axis=1)]
    k = np.flatnonzero(moving & r.laser)
    return 0.0 if len(k) == 0 else (k[-1] - k[0] + 1) * r.period_s


#: (mode, preset, kinematics, work offset mm): joint programs on trivkins with the paper's machine;
#: tcp programs on 5axiskins with its sample's preset, the demo part moved into its +-500 mm travel
#: by the work offset.
MODES = [("joint", "esamo-2545", "trivkins", (0.0, 0.0, 0.0)),
         ("tcp", "linuxcnc-5axiskins", "5axiskins", (-2000.0, -1200.0, -100.0))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="also write the rows as JSON to this file")
    ap.add_argument("--lin-acc", type=float, default=lm.LINEAR_ACC_MM_S2,
                    help="X/Y/Z acceleration limit, mm/s^2 (default %(default)g)")
    ap.add_argument("--keep", help="write the programs and run folders here (default: a temp folder)")
    a = ap.parse_args(argv)
    if lm._linuxcnc_missing():
        print(lm._linuxcnc_missing(), file=sys.stderr)
        return 1
    work = Path(a.keep or tempfile.mkdtemp(prefix="laserpose-lcnc-"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for mode, machine, kins, offset in MODES:
        out = work / mode
        # demo takes the work offset from the machine file ([work] offset_mm, SPEC 10)
        machine_file = work / f"{machine}.toml"
        machine_file.write_text(_machine_file(machine).read_text()
                                + f"\n[work]\noffset_mm = [{', '.join(repr(v) for v in offset)}]\n")
        code = laserpose(["demo", "--out", str(out), "--machine", str(machine_file), "--output", mode])
        if code != 0:
            raise SystemExit(f"laserpose demo ({mode}) exited {code}")
        m = lm.SimMachine.from_machine_file(machine_file, kins, linear_acc=a.lin_acc)
        names = ["global", "local"]
        progs = [out / f"{n}.ngc" for n in names]
        first = lm.motion_targets(progs[0].read_text())[0][1]
        runs = lm.run_programs(progs, m, out / "run", home=lm.home_at(m, first, offset), timeout=120,
                               mdi=[["G64", lm.work_offset_mdi(offset)]] * len(progs))
        cl = _cl_points(out / "demo-loop.csv")
        for n, p, r in zip(names, progs, runs):
            s = json.loads((out / f"{n}-summary.json").read_text())
            text = p.read_text()
            tip, axis = lm.tip_and_axis(r.joints[r.laser], m)
            moved = np.column_stack([cl[:, :3] + offset, cl[:, 3:]])
            dev = lm.polyline_distance(tip, moved[:, :3]) if len(tip) else np.array([np.nan])
            adev = lm.axis_deviation(tip, axis, moved) if len(tip) else np.array([np.nan])
            rows.append({
                "program": n, "mode": mode, "lin_acc_mm_s2": a.lin_acc, "machine": machine, "kins": kins,
                "blocks": len(lm.motion_targets(text)),
                "g64_p": lm.blend_tolerance(text),
                "laserpose_cycle_time_s": s["cycle_time_s"],
                "linuxcnc_laser_on_s": laser_on_time(r),
                "linuxcnc_whole_s": r.motion_time_s,
                "max_tip_dev_mm": float(dev.max()),
                "max_axis_dev_deg": float(adev.max()),
                "errors": r.errors, "finished": r.finished,
            })
    print("| program | mode | machine (kinematics) | X/Y/Z acc mm/s² | motion blocks | G64 P "
          "| laserpose cycle time s | LinuxCNC laser on s | ratio | LinuxCNC whole program s "
          "| max tip deviation mm | max axis deviation ° | errors |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for w in rows:
        print(f"| {w['program']} | {w['mode']} | {w['machine']} ({w['kins']}) | {w['lin_acc_mm_s2']:g} | {w['blocks']} "
              f"| {w['g64_p'] if w['g64_p'] is not None else 'none'} | {w['laserpose_cycle_time_s']:.3f} "
              f"| {w['linuxcnc_laser_on_s']:.3f} | {w['linuxcnc_laser_on_s'] / w['laserpose_cycle_time_s']:.2f} "
              f"| {w['linuxcnc_whole_s']:.3f} | {w['max_tip_dev_mm']:.3f} | {w['max_axis_dev_deg']:.3f} "
              f"| {'; '.join(w['errors']) or ('none' if w['finished'] else 'did not finish')} |")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
