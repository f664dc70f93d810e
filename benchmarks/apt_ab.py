"""Read an APT file with the reader of a git revision and with the working tree's, interleaved.

    PYTHONPATH=src python benchmarks/apt_ab.py FILE [--rev REV] [--repeat N] [--travel]

Prints whether every array and field of the two ``CLData`` is the same to the bit, and the best
CPU and wall seconds of each reader (``parse_apt`` on the decoded text; ``--travel``: with a
travel of +-1e5 mm, so the bounds of arcs and curves are checked as a machine's are). Both run in
one process, one after the other, so that a loaded host slows both alike (issue 22 item 11).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import laserpose.io.apt as new


def _old(rev: str):
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    text = subprocess.run(["git", "-C", root, "show", f"{rev}:src/laserpose/io/apt.py"], check=True,
                          capture_output=True, text=True).stdout
    path = os.path.join(tempfile.mkdtemp(), "apt_old.py")
    with open(path, "w") as fh:
        fh.write(text)
    spec = importlib.util.spec_from_file_location("apt_old", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["apt_old"] = mod          # (dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def _same(a, b) -> str | None:
    """The first field where two CLData differ (None: none)."""
    for k, x in vars(a).items():
        y = getattr(b, k)
        if isinstance(x, np.ndarray):
            if not (x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()):
                return k
        elif k == "reader":
            for kk, xx in x.items():
                yy = y[kk]
                if isinstance(xx, np.ndarray):
                    if xx.tobytes() != yy.tobytes():
                        return f"reader.{kk}"
                elif kk == "full_circles":
                    if len(xx) != len(yy) or any(str(u) != str(v) for u, v in zip(xx, yy)):
                        return f"reader.{kk}"
                elif xx != yy:
                    return f"reader.{kk}"
        elif x != y:
            return k
    return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--rev", default="HEAD")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--travel", action="store_true")
    args = ap.parse_args()
    old = _old(args.rev)
    with open(args.file) as fh:
        text = fh.read()
    travel = (np.full(3, -1e5), np.full(3, 1e5), 1100.0, (0.0, 0.0, 0.0)) if args.travel else None
    a = old.parse_apt(text, args.file, None, travel)
    b = new.parse_apt(text, args.file, None, travel)
    diff = _same(a, b)
    print(f"{args.file}: {b.n:,} points; {'the same to the bit' if diff is None else 'DIFFERENT: ' + diff}")
    best = {"old": [9e9, 9e9], "new": [9e9, 9e9]}
    for _ in range(args.repeat):
        for name, mod in (("old", old), ("new", new)):
            t, w = time.process_time(), time.perf_counter()
            mod.parse_apt(text, args.file, None, travel)
            best[name] = [min(best[name][0], time.process_time() - t), min(best[name][1], time.perf_counter() - w)]
    (oc, ow), (nc, nw) = best["old"], best["new"]
    print(f"{args.rev}: {oc:.3f} s CPU, {ow:.3f} s wall; working tree: {nc:.3f} s CPU, {nw:.3f} s wall; "
          f"CPU ratio {nc / oc:.3f}")
    sys.exit(0 if diff is None else 1)


if __name__ == "__main__":
    main()
