"""Where the part could sit: a work offset that puts every pose inside the X/Y/Z travel (SPEC 10a).

CL data from a CAM system is in the part's frame. Where a point lies out of the travel and no
work offset is set, the error names ``--work-offset`` with an offset that works, found here from
the candidate poses of every point (B/C limits applied, travel ignored): an offset works when
every point keeps a candidate whose pivot lies inside the travel.
"""

from __future__ import annotations

import math

import numpy as np

from laserpose.core.kinematics import TRAVEL_TOL, inverse
from laserpose.errors import PointError


def _inside(cands, lo, hi, offset) -> np.ndarray:
    """Per point: whether a candidate's pivot + ``offset`` lies inside [lo, hi]."""
    ok = np.ones(len(cands.x), dtype=bool)
    for v, q in ((cands.x, 0), (cands.y, 1), (cands.z, 2)):
        w = v + offset[q]
        ok &= (w >= lo[q] - TRAVEL_TOL) & (w <= hi[q] + TRAVEL_TOL)
    counts = np.diff(cands.offsets)
    if np.any(counts == 0):
        return np.zeros(len(counts), dtype=bool)
    return np.logical_or.reduceat(ok, cands.offsets[:-1])


def work_offset_for(xyz, axis, group, machine) -> tuple[float, float, float] | None:
    """An offset (mm) that puts a pose of every CL point inside the travel, or None where none is found.

    Tries the offset that centres the box of all candidate pivots in the travel, then the one
    that centres the candidates nearest that box's centre; each rounded to whole mm where that
    still works, else to 0.001 mm. ``machine`` is read for its limits and head offsets only.
    """
    lim = np.array([machine.x_mm, machine.y_mm, machine.z_mm], dtype=float)
    if not np.all(np.isfinite(lim)):
        return None
    lo, hi = lim[:, 0], lim[:, 1]
    inf = (-math.inf, math.inf)
    try:
        cands = inverse(xyz, axis, group, machine.l1_mm, machine.l2_mm, inf, inf, inf,
                        tuple(np.radians(machine.model_b_deg)), tuple(np.radians(machine.model_c_deg)),
                        math.radians(machine.singular_tol_deg))
    except PointError:
        return None                                   # a B/C limit is in the way: no offset helps
    if cands.x.size == 0:
        return None
    piv = np.column_stack([cands.x, cands.y, cands.z])
    centre = 0.5 * (lo + hi)
    tries = []
    box_c = 0.5 * (piv.min(axis=0) + piv.max(axis=0))
    tries.append(centre - box_c)
    # per point the candidate nearest the box's centre
    d = np.sum((piv - box_c) ** 2, axis=1)
    counts = np.diff(cands.offsets)
    seg = np.repeat(np.arange(len(counts)), counts)
    best = np.lexsort((d, seg))[cands.offsets[:-1]]     # per point its candidate nearest box_c
    near = piv[best]
    tries.append(centre - 0.5 * (near.min(axis=0) + near.max(axis=0)))
    for o in tries:
        for digits in (0, 3):
            r = np.round(o, digits)
            if _inside(cands, lo, hi, r).all():
                return tuple(float(v) + 0.0 for v in r)
    return None
