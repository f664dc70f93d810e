"""Axes CSV and summary JSON (SPEC section 6)."""

from __future__ import annotations

import io
import json

import numpy as np

from laserpose.core.program import Result

AXES_HEADER = ["index", "contour", "x_mm", "y_mm", "z_mm", "b_deg", "c_deg", "energy_j", "segment_time_s"]


def _write_axes_csv(res: Result, target) -> None:
    """One row a CL point in input order; floats as their shortest round-trip text (polars)."""
    import polars as pl
    cols = [np.arange(res.cl.n, dtype=np.int64), res.cl.contour.astype(np.int64),
            res.X, res.Y, res.Z, res.B, res.C, res.energy, res.time]
    pl.DataFrame(dict(zip(AXES_HEADER, cols))).write_csv(target, line_terminator="\n", quote_style="never")


def axes_csv_bytes(res: Result) -> bytes:
    """The axes CSV (one row a CL point in input order) as bytes."""
    out = io.BytesIO()
    _write_axes_csv(res, out)
    return out.getvalue()


def axes_csv_writer(res: Result):
    """The axes CSV as a function that writes it to a file path (for
    :meth:`laserpose.io.files.AtomicOutputs.write`): polars streams it there, so the text of a
    large program (145 MB for 1e6 points) is never held in memory; the same bytes as
    :func:`axes_csv_bytes`."""
    return lambda path: _write_axes_csv(res, path)


def summary_json_bytes(summary: dict) -> bytes:
    """The summary as indented JSON (floats as Python's repr: they round-trip)."""
    return (json.dumps(summary, indent=2, allow_nan=False) + "\n").encode("utf-8")
