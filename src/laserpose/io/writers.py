"""Axes CSV and summary JSON (SPEC section 6)."""

from __future__ import annotations

import io
import json

import numpy as np

from laserpose.core.program import Result

AXES_HEADER = ["index", "contour", "x_mm", "y_mm", "z_mm", "b_deg", "c_deg", "energy_j", "segment_time_s"]


def axes_csv_bytes(res: Result) -> bytes:
    """One row a CL point in input order; floats as their shortest round-trip text (polars)."""
    import polars as pl
    cols = [np.arange(res.cl.n, dtype=np.int64), res.cl.contour.astype(np.int64),
            res.X, res.Y, res.Z, res.B, res.C, res.energy, res.time]
    out = io.BytesIO()
    pl.DataFrame(dict(zip(AXES_HEADER, cols))).write_csv(out, line_terminator="\n", quote_style="never")
    return out.getvalue()


def summary_json_bytes(summary: dict) -> bytes:
    """The summary as indented JSON (floats as Python's repr: they round-trip)."""
    return (json.dumps(summary, indent=2, allow_nan=False) + "\n").encode("utf-8")
