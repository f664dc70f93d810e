"""Benchmark laserpose.io.textfmt against naive Python formatting.

Usage::

    python benchmarks/bench_textfmt.py [--max-n 1000000] [--repeat 3] [--skip-slow]

Prints wall-clock seconds (best of ``--repeat`` runs) for n = 1e3 .. 1e6 rows:

* NC blocks ``G1 X%.4f Y%.4f Z%.4f B%.5f C%.5f F%.4f`` (6 values a row):
  ``fixed_lines`` with the numba kernel, with the pure-Python engine, and a
  naive f-string join;
* a 9-column round-trip CSV (2 int64 + 7 float64 columns):
  ``roundtrip_csv_bytes`` with polars, with the pure-Python engine, and a
  naive ``",".join(map(repr, row))`` join.

numba compile / cache-load time and polars' import are excluded: both are
warmed up before timing.  (Those one-off costs are what ``engine="auto"``
avoids for small inputs; see the constants in ``laserpose.io.textfmt``.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    from laserpose.io import textfmt as tf
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from laserpose.io import textfmt as tf

PREFIXES = [b"G1 X", b" Y", b" Z", b" B", b" C", b" F"]
DECIMALS = [4, 4, 4, 5, 5, 4]
HEADER = ["i", "seg", "x", "y", "z", "b", "c", "energy", "t"]


def nc_values(n, rng):
    return np.column_stack(
        [rng.uniform(-500, 500, n) for _ in range(3)]
        + [rng.uniform(-120, 120, n), rng.uniform(-360, 360, n), rng.uniform(100, 5000, n)]
    )


def csv_columns(n, rng):
    return [np.arange(n, dtype=np.int64), rng.integers(0, 50, n)] + [
        rng.normal(size=n) * 10.0 ** rng.uniform(-3, 6, n) for _ in range(7)
    ]


def naive_nc(v):
    return "".join(
        f"G1 X{a:.4f} Y{b:.4f} Z{c:.4f} B{d:.5f} C{e:.5f} F{f:.4f}\n"
        for a, b, c, d, e, f in v.tolist()
    ).encode()


def naive_csv(header, cols):
    rows = zip(*[c.tolist() for c in cols])
    lines = [",".join(header)] + [",".join(map(repr, r)) for r in rows]
    return ("\n".join(lines) + "\n").encode()


def best(fn, repeat):
    t = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--skip-slow", action="store_true", help="skip the pure-Python columns (shown as nan)"
    )
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    # warm-up: compile / load the numba kernel, import polars
    tf.fixed_lines(PREFIXES, nc_values(10, rng), DECIMALS, engine="numba")
    try:
        tf.roundtrip_csv_bytes(HEADER, csv_columns(10, rng), engine="polars")
        have_polars = True
    except ImportError:
        have_polars = False

    sizes = [n for n in (1_000, 10_000, 100_000, 1_000_000) if n <= args.max_n]
    cols = [
        ("nc numba", "nc python", "nc f-string"),
        ("csv polars", "csv python", "csv naive repr"),
    ]
    print("seconds, best of %d (numba compile and polars import excluded)" % args.repeat)
    print("%10s" % "n" + "".join("%16s" % c for group in cols for c in group))
    for n in sizes:
        v = nc_values(n, rng)
        cc = csv_columns(n, rng)
        # naive Python at 1e6 rows takes seconds: run it once there
        rep_slow = 1 if n >= 1_000_000 else args.repeat
        nan = float("nan")
        if args.skip_slow:
            def best_slow(fn, repeat):
                return nan
        else:
            best_slow = best
        row = [
            best(lambda: tf.fixed_lines(PREFIXES, v, DECIMALS, engine="numba"), args.repeat),
            best_slow(lambda: tf.fixed_lines(PREFIXES, v, DECIMALS, engine="python"), rep_slow),
            best_slow(lambda: naive_nc(v), rep_slow),
            best(lambda: tf.roundtrip_csv_bytes(HEADER, cc, engine="polars"), args.repeat)
            if have_polars
            else nan,
            best_slow(lambda: tf.roundtrip_csv_bytes(HEADER, cc, engine="python"), rep_slow),
            best_slow(lambda: naive_csv(HEADER, cc), rep_slow),
        ]
        print("%10d" % n + "".join("%16.4f" % t for t in row))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
