"""Summary numbers of a result (SPEC sections 6 and 8)."""

from __future__ import annotations

import numpy as np

from laserpose import __version__
from laserpose.core.energy import CUT
from laserpose.core.program import Result

SWING_DEG = 90.0


def cutting_mask(res: Result) -> np.ndarray:
    """Points arrived at by a cutting segment (not a rapid move, not a repeat, not a start)."""
    nop = res.plan.node_of_point
    return (res.plan.kind[nop] == CUT) & ~res.repeat & (nop > 0)


def _steps(res: Result, mask: np.ndarray) -> dict:
    db = np.abs(res.db[mask])
    dc = np.abs(res.dc[mask])
    return {
        "max_step_b_deg": float(db.max(initial=0.0)),
        "max_step_c_deg": float(dc.max(initial=0.0)),
        "swings": int(np.sum(dc > SWING_DEG)),
    }


def _per_contour(res: Result, cut: np.ndarray) -> list[dict]:
    """Contour totals in one pass over the points (a program may hold thousands of contours)."""
    cl = res.cl
    k = len(cl.labels)
    inside = cl.contour >= 0
    idx = cl.contour[inside]
    c_cut = cut[inside]

    def total(values, where=None):
        w = values[inside] if where is None else np.where(where, values[inside], 0.0)
        return np.bincount(idx, weights=w, minlength=k)

    def peak(values):
        out = np.zeros(k)
        np.maximum.at(out, idx, np.where(c_cut, np.abs(values[inside]), 0.0))
        return out

    points = np.bincount(idx, minlength=k)
    energy = total(res.energy - res.rapid_energy)
    time = total(res.time, c_cut)
    swings = np.bincount(idx, weights=(c_cut & (np.abs(res.dc[inside]) > SWING_DEG)).astype(float),
                         minlength=k)
    max_b, max_c = peak(res.db), peak(res.dc)
    reconf = np.bincount(cl.contour[res.reconf.point], minlength=k)
    return [{"index": q, "label": label, "points": int(points[q]), "total_energy_j": float(energy[q]),
             "cycle_time_s": float(time[q]), "max_step_b_deg": float(max_b[q]),
             "max_step_c_deg": float(max_c[q]), "swings": int(swings[q]), "reconfigurations": int(reconf[q])}
            for q, label in enumerate(cl.labels)]


def reconfigure_points(res: Result) -> list[dict]:
    """SPEC 9's ``reconfigure_points``: contour, axes-CSV index and the pose before, per
    reconfiguration."""
    rc = res.reconf
    return [{"contour": int(res.cl.contour[p]), "index": int(p), "b_before_deg": float(b), "c_before_deg": float(c)}
            for p, b, c in zip(rc.point, rc.B, rc.C)]


def summarize(res: Result) -> dict:
    """The summary JSON of SPEC 6 and 8 as a dict.

    ``total_energy_j`` is the sum of the per-point energies (eq 22 over the
    program, rapid moves included); contour totals exclude rapid moves.
    """
    cl = res.cl
    cut = cutting_mask(res)
    rapid_e = float(res.rapid_energy.sum())
    contours = _per_contour(res, cut)
    # the laser goes on at every contour start and after every reconfiguration
    dwell = res.machine.nc.pierce_dwell_s * (len(cl.labels) + len(res.reconf))
    out = {
        "laserpose_version": __version__,
        "method": res.method,
        "machine": res.machine.name,
        "input": cl.path,
        "points": cl.n,
        "total_energy_j": float(res.energy.sum()),
        "friction_energy_j": float(res.friction.sum()),
        "kinetic_energy_j": float(res.kinetic.sum()),
        "cycle_time_s": float(res.time.sum()),
        **_steps(res, cut),
        "allow_swings": bool(res.machine.cut.allow_swings),
        "reconfigurations": len(res.reconf),
        "reconfigure_points": reconfigure_points(res),
        "kinetic_mode": res.mode,
        "normalized_axes": int(cl.normalized_axes),
        "singular_points": int(res.plan.cands.singular[res.plan.node_of_point].sum()),
        "contours": contours,
        "rapid_energy_j": rapid_e,
        "rapid_time_s": float(res.time[res.rapid].sum()),
        "dwell_time_s": float(dwell),
    }
    out.update(cl.info)
    return out


def between_summary(lin, blocks: int) -> dict:
    """SPEC 9's summary keys: the output mode, motion blocks written, blocks the linearisation
    inserted, and the largest tip / axis deviation of the laser-on blocks as written."""
    return {"output": lin.output, "blocks": int(blocks), "inserted_blocks": lin.inserted_blocks,
            "max_tip_deviation_mm": lin.max_tip_deviation_mm,
            "max_axis_deviation_deg": lin.max_axis_deviation_deg,
            "tip_tol_mm": lin.tip_tol_mm, "axis_tol_deg": lin.axis_tol_deg}
