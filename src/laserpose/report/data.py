"""Data preparation shared by the HTML report and the PNG figures: method order, decimation,
swings, rapid moves and the 3D path."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from laserpose.core.summary import SWING_DEG, cutting_mask
from laserpose.report.style import (
    MAX_3D_POINTS,
    MAX_AXES,
    MAX_PLOT_POINTS,
    MAX_SWING_MARKS,
)


def feasible_methods(results: dict) -> list[tuple[str, object]]:
    """The ``(method, Result)`` pairs to draw, local first, infeasible ones left out.

    Parameters
    ----------
    results : dict
        ``{"global": Result, "local": Result or str}`` as from ``run_both``.

    Returns
    -------
    list of (str, Result)
    """
    return [(m, results[m]) for m in ("local", "global")
            if m in results and not isinstance(results[m], str)]


def decimate(y: np.ndarray, max_points: int, keep: np.ndarray | None = None) -> np.ndarray:
    """Indices of the points of one series to draw.

    Every index when there are at most ``max_points``; otherwise the first and
    last point, the indices in ``keep``, and the minimum and the maximum of
    ``y`` in each of about ``max_points / 2`` equal buckets, so that peaks
    (swings, energy spikes) stay visible.

    Parameters
    ----------
    y : ndarray, shape (n,)
        The values drawn.
    max_points : int
        Target number of points (exceeded only by ``keep``).
    keep : ndarray of int, optional
        Indices always kept.

    Returns
    -------
    ndarray of int64
        Sorted, unique indices.
    """
    y = np.asarray(y, dtype=float)
    n = len(y)
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    buckets = max(1, max_points // 2 - 1)
    width = math.ceil(n / buckets)
    buckets = math.ceil(n / width)
    pad = buckets * width - n
    lo = np.concatenate([y, np.full(pad, np.inf)]).reshape(buckets, width)
    hi = np.concatenate([y, np.full(pad, -np.inf)]).reshape(buckets, width)
    start = np.arange(buckets, dtype=np.int64) * width
    parts = [start + np.argmin(lo, axis=1), start + np.argmax(hi, axis=1),
             np.array([0, n - 1], dtype=np.int64)]
    if keep is not None and len(keep):
        parts.append(np.asarray(keep, dtype=np.int64))
    return np.unique(np.concatenate(parts))


def cutting_points(res) -> np.ndarray:
    """Mask of points arrived at by a cutting segment: the summary's own definition."""
    return cutting_mask(res)


def swing_points(res) -> np.ndarray:
    """Indices of points arrived at by a swing: a cutting segment with |ΔC| > 90°."""
    return np.flatnonzero(cutting_points(res) & (np.abs(res.dc) > SWING_DEG))


def rapid_points(res) -> np.ndarray:
    """Indices ``i > 0`` of points arrived at by a rapid move (segment ``i-1 -> i``)."""
    idx = np.flatnonzero(res.rapid)
    return idx[idx > 0]


@dataclass
class Line:
    """One method's series, decimated, split into cutting and rapid parts.

    Attributes
    ----------
    x, y : ndarray
        Cutting line; NaN in ``y`` (and a half index in ``x``) breaks it at
        rapid moves.
    rx, ry : ndarray
        Rapid moves as separate pieces, NaN-separated (empty if none or if
        they are not told apart).
    idx : ndarray of int
        Point indices kept (for hover text).
    """

    x: np.ndarray
    y: np.ndarray
    rx: np.ndarray
    ry: np.ndarray
    idx: np.ndarray


def split_line(y: np.ndarray, rapid_idx: np.ndarray, max_points: int,
               extra_keep: np.ndarray | None = None, dtype=np.float64) -> Line:
    """Decimate ``y`` and draw its rapid segments apart from the cutting line.

    Rapid segments are told apart only while they are few (at most a quarter
    of ``max_points``); with more, the line is drawn through them.

    Parameters
    ----------
    y : ndarray, shape (n,)
    rapid_idx : ndarray of int
        Points arrived at by a rapid move (from :func:`rapid_points`).
    max_points : int
    extra_keep : ndarray of int, optional
        Indices that must be drawn (swings).
    dtype : numpy dtype, optional
        Of the arrays drawn (``float32`` halves the size of a report).

    Returns
    -------
    Line
    """
    y = np.asarray(y, dtype=float)
    apart = 0 < len(rapid_idx) <= max(1, max_points // 4)
    keep = [] if extra_keep is None else [np.asarray(extra_keep, dtype=np.int64)]
    if apart:
        keep += [rapid_idx - 1, rapid_idx]
    keep = np.unique(np.concatenate(keep)) if keep else None
    idx = decimate(y, max_points, keep)
    x = idx.astype(float)
    yy = y[idx]
    if not apart:
        return Line(x.astype(dtype), yy.astype(dtype), np.empty(0, dtype), np.empty(0, dtype), idx)
    is_rapid = np.zeros(len(y), dtype=bool)
    is_rapid[rapid_idx] = True
    brk = np.flatnonzero(is_rapid[idx[1:]] & (idx[1:] == idx[:-1] + 1)) + 1
    x = np.insert(x, brk, x[brk] - 0.5)
    yy = np.insert(yy, brk, np.nan)
    rx = np.column_stack([rapid_idx - 1, rapid_idx, np.full(len(rapid_idx), np.nan)]).ravel()
    ry = np.column_stack([y[rapid_idx - 1], y[rapid_idx], np.full(len(rapid_idx), np.nan)]).ravel()
    return Line(x.astype(dtype), yy.astype(dtype), rx.astype(dtype), ry.astype(dtype), idx)


def point_labels(cl) -> np.ndarray:
    """Per-point contour label for hover text (``"via"`` for via points)."""
    labels = np.array(list(cl.labels) + ["via"], dtype=object)
    return labels[np.where(cl.contour >= 0, cl.contour, len(cl.labels))]


def axis_length(xyz: np.ndarray) -> float:
    """Length (mm) of a drawn tool axis: 6 % of the path's bounding box diagonal."""
    if len(xyz) == 0:
        return 10.0
    diag = float(np.linalg.norm(np.ptp(xyz, axis=0)))
    return 0.06 * diag if diag > 0 else 10.0


def path_points(cl, swing_idx: list[np.ndarray], max_points: int = MAX_3D_POINTS) -> np.ndarray:
    """Indices of CL points drawn in the 3D view: every point, or a stride plus contour ends and swings."""
    n = cl.n
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    step = math.ceil(n / max_points)
    parts = [np.arange(0, n, step, dtype=np.int64), np.array([n - 1], dtype=np.int64)]
    change = np.flatnonzero(cl.contour[1:] != cl.contour[:-1])
    if len(change) <= max_points // 4:
        parts += [change, change + 1]
    for s in swing_idx:
        s = s[:MAX_SWING_MARKS]
        parts += [s - 1, s]
    return np.unique(np.concatenate(parts))


def axis_points(n: int, max_axes: int = MAX_AXES) -> np.ndarray:
    """Indices of the points whose tool axis is drawn (every few points)."""
    step = max(1, math.ceil(n / max_axes))
    return np.arange(0, n, step, dtype=np.int64)


def decimation_note(n: int, max_points: int = MAX_PLOT_POINTS, max_3d: int = MAX_3D_POINTS) -> str:
    """A sentence telling whether and how the plots were thinned, or ``""``."""
    if n <= max_points and n <= max_3d:
        return ""
    parts = [f"This program has {n:,} CL points."]
    if n > max_points:
        parts.append(f"Line plots show about {max_points:,} points per series: the smallest and "
                     f"largest value of each of {max_points // 2:,} equal runs of points, so peaks "
                     "and swings stay visible (hover shows their true point index).")
    if n > max_3d:
        parts.append(f"The 3D view shows every {math.ceil(n / max_3d)}th point plus contour ends "
                     "and swings.")
    parts.append("Tables and totals use every point.")
    return " ".join(parts)


#: The report draws the planned speed of programs of at most this many servo periods.
MAX_SPEED_PERIODS = 2_000_000


def controller_info(prog, machine, cl, output: str, tip_tol: float, axis_tol: float,
                    kinetic: str = "absolute") -> dict:
    """What the report shows of a program on the controller (SPEC 11, issue 21).

    Returns a dict: ``summary`` (the controller block), ``lines``, ``btip``, ``baxis`` (each
    block's line and largest planned deviation, laser on), ``tip_bound``, ``axis_bound``
    (``tip_tol + blend_tol``, ``2 axis_tol``), ``lost`` (the 10 blocks that lose the most time) and
    ``speed`` (planned tip speed against time, and the programmed one; None for a program of more
    than :data:`MAX_SPEED_PERIODS` periods).
    """
    from laserpose.nc.planner import plan, plan_on_path
    from laserpose.nc.planner.deviation import joints_of, tip_and_axis
    from laserpose.nc.planner.motion import joint_filter
    p, dev, btip, baxis = plan_on_path(prog, machine, cl, output, kinetic=kinetic)
    info = {"summary": p.summary(dev), "lines": p.inp.line, "btip": btip, "baxis": baxis,
            "tip_bound": tip_tol + machine.blend_tol_mm, "axis_bound": 2.0 * axis_tol, "lost": p.lost(10),
            "speed": None}
    if p.n_cycles <= MAX_SPEED_PERIODS:
        ps = plan(prog, machine, samples=True, kinetic=kinetic)
        tip, _ = tip_and_axis(joints_of(joint_filter(ps.samples, ps.inp.pos[0]), machine, output), machine)
        v = np.r_[0.0, np.linalg.norm(np.diff(tip, axis=0), axis=1) / ps.period_s]
        t = np.arange(len(v)) * ps.period_s
        ptip, _ = tip_and_axis(joints_of(ps.inp.pos, machine, output), machine)
        seg = np.linalg.norm(np.diff(ptip, axis=0), axis=1)
        pt = ps.inp.programmed_s + np.where(ps.inp.wait, ps.inp.wait_s, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            vp = np.where(ps.inp.programmed_s > 0, seg / ps.inp.programmed_s, 0.0)
        tp = np.r_[0.0, np.cumsum(pt)]
        info["speed"] = (t, v, tp, np.r_[vp, 0.0])
    return info
