"""The NC block formatter (laserpose.io.textfmt.fixed_lines) against a Python f-string join.

    python benchmarks/bench_textfmt.py [--max-n 1000000] [--repeat 3]

Seconds (best of ``--repeat``) for n = 1e3 .. max-n blocks ``G1 X Y Z B C F`` (4, 4, 4, 5, 5, 4
decimals), the compiled kernel loaded from its cache first.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from laserpose.io.textfmt import fixed_lines

PREFIXES = [b"G1 X", b" Y", b" Z", b" B", b" C", b" F"]
DECIMALS = [4, 4, 4, 5, 5, 4]


def best(fn, repeat):
    out = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--max-n", type=float, default=1e6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    fixed_lines(PREFIXES, np.ones((2, 6)), DECIMALS)
    print("| n | fixed_lines s | f-string s | ratio |\n|---:|---:|---:|---:|")
    n = 1000
    while n <= args.max_n:
        v = np.column_stack([rng.uniform(-500, 500, (n, 3)), rng.uniform(-120, 120, n), rng.uniform(-360, 360, n),
                             rng.uniform(100, 5000, n)])
        a = best(lambda: fixed_lines(PREFIXES, v, DECIMALS), args.repeat)
        b = best(lambda: "".join(f"G1 X{p:.4f} Y{q:.4f} Z{r:.4f} B{s:.5f} C{t:.5f} F{u:.4f}\n"
                                 for p, q, r, s, t, u in v.tolist()).encode(), args.repeat)
        print(f"| {n:,} | {a:.4f} | {b:.4f} | {b / a:.0f}x |", flush=True)
        n *= 10


if __name__ == "__main__":
    main()
