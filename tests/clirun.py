"""Running the CLI in the test process (exit codes and messages) and reading its outputs back."""

from __future__ import annotations

import numpy as np

from laserpose.cli import main


def run_main(capsys, *argv):
    """Run ``laserpose.cli.main``; returns (exit code, stdout, stderr). Usage errors exit via SystemExit."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def read_axes_csv(path: str) -> dict[str, np.ndarray]:
    """Read an axes CSV back: column name -> array."""
    import csv
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out = {}
    for q, name in enumerate(header):
        vals = [r[q] for r in body]
        out[name] = np.array([int(v) for v in vals]) if name in ("index", "contour") else \
            np.array([float(v) for v in vals])
    return out
