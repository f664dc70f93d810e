"""Summary numbers of a result (SPEC sections 6 and 8)."""

from __future__ import annotations

import numpy as np

from laserpose.version import __version__
from laserpose.core.energy import CUT
from laserpose.core.program import Result

SWING_DEG = 90.0

#: Near-vertical C travel (issue 13): segments whose two tool axes tilt less than this (degrees)...
NEAR_VERTICAL_DEG = 1.0
#: ... and a contour whose C turns at least this much over them (degrees) ...
C_TRAVEL_MIN_DEG = 90.0
#: ... at more than this per mm of their path is warned about (docs/choices.md).
C_PER_MM_MAX = 2.0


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


def c_travel_warnings(res: Result, cut: np.ndarray | None = None) -> list[str]:
    """Warnings where C turns far more than the path goes, near the vertical (docs/choices.md).

    Near a vertical tool axis C is ill-conditioned: noise of 2e-5 in i and j of a vertical cut
    (a tilt of 0.001-0.004 degrees, just above ``singular_tol_deg``) turned C by 5850 degrees on
    a straight 199 mm line, and the cycle time from 0.66 s to 51 s. Per contour, over the cutting
    segments whose two tool axes tilt less than ``NEAR_VERTICAL_DEG``: a C travel of at least
    ``C_TRAVEL_MIN_DEG`` at more than ``C_PER_MM_MAX`` degrees per mm of tip path is named, with
    its CL lines, its tilts, its time, and the ``singular_tol_deg`` that would treat these points
    as vertical.

    Returns
    -------
    list of str
        One line per contour warned about, in contour order.
    """
    cl = res.cl
    if cut is None:
        cut = cutting_mask(res)
    tilt = np.degrees(np.arctan2(np.hypot(cl.axis[:, 0], cl.axis[:, 1]), cl.axis[:, 2]))
    near = cut.copy()
    near[1:] &= (tilt[1:] < NEAR_VERTICAL_DEG) & (tilt[:-1] < NEAR_VERTICAL_DEG)
    near[0] = False
    seg = np.flatnonzero(near)
    if seg.size == 0:
        return []
    k = len(cl.labels)
    idx = cl.contour[seg]
    travel = np.bincount(idx, weights=np.abs(res.dc[seg]), minlength=k)
    length = np.bincount(idx, weights=np.linalg.norm(cl.xyz[seg] - cl.xyz[seg - 1], axis=1), minlength=k)
    out = []
    tol = res.machine.singular_tol_deg
    for q in np.flatnonzero((travel >= C_TRAVEL_MIN_DEG) & (travel > C_PER_MM_MAX * np.maximum(length, 1e-300))):
        s = seg[idx == q]
        tilts = np.r_[tilt[s], tilt[s - 1]]
        t = float(res.time[s].sum())
        step = np.linalg.norm(cl.xyz[s] - cl.xyz[s - 1], axis=1) / 1000.0      # each at its own feed (SPEC 10a)
        t_path = float(np.sum(step / res.plan.feed[res.plan.node_of_point[s]]))
        calm = float(tilts.max()) * 1.01
        out.append(f"contour {cl.labels[q]!r} ({cl.path}:{int(cl.lines[s[0] - 1])}-{int(cl.lines[s[-1]])}): C turns "
                   f"{travel[q]:.0f} deg over {length[q]:.1f} mm of near-vertical path (tool axis tilt "
                   f"{tilts.min():.4g}-{tilts.max():.4g} deg), {travel[q] / max(length[q], 1e-300):.3g} deg/mm: "
                   f"{t:.3g} s where the path alone takes {t_path:.3g} s; noise in a vertical tool axis? "
                   + (f"singular_tol_deg = {calm:.2g} (now {tol:g}) would treat these points as vertical"
                      if calm <= 1.0 else "smooth the tool axes"))
    return out


def cone_summary(res: Result, cut: np.ndarray | None = None) -> dict:
    """SPEC 12's keys: the cone (deg), the points that could tilt, and the largest angle between a
    used tool axis and its CL axis (deg; without a cone, the singular points' tilt to vertical);
    with the C travel (sum of |dC| over the cutting segments, deg) and the peak |omega_C| (deg/s)
    that ``compare`` shows with and without the cone."""
    plan = res.plan
    nop = plan.node_of_point
    cone = plan.cone
    points = int(cone.node[nop].sum()) if cone is not None else 0
    if res.nominal_axis is not None:
        tilt = float(beam_tilt_deg(res).max(initial=0.0))
    else:
        sing = plan.cands.singular[nop]
        ax = res.cl.axis[sing]
        tilt = float(np.degrees(np.arctan2(np.hypot(ax[:, 0], ax[:, 1]), ax[:, 2])).max(initial=0.0))
    if cut is None:
        cut = cutting_mask(res)
    return {"cone_deg": float(res.machine.cut.cone_deg), "cone_points": points, "max_beam_tilt_deg": tilt,
            "c_travel_deg": float(np.abs(res.dc[cut]).sum()),
            "max_omega_c_deg_s": float(np.degrees(np.abs(res.wc[cut]).max(initial=0.0)))}


def beam_tilt_deg(res: Result) -> np.ndarray:
    """Angle between the used tool axis and the CL axis of every point, deg (0 without a cone)."""
    if res.nominal_axis is None:
        return np.zeros(res.cl.n)
    a, n = res.cl.axis, res.nominal_axis
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, n), axis=1), np.einsum("ij,ij->i", a, n)))


def summarize(res: Result) -> dict:
    """The summary JSON of SPEC 6 and 8 as a dict.

    ``total_energy_j`` is the sum of the per-point energies (eq 22 over the
    program, rapid moves included); contour totals exclude rapid moves.
    ``warnings`` lists what :func:`c_travel_warnings` finds.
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
        "warnings": c_travel_warnings(res, cut),
        **cone_summary(res, cut),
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
