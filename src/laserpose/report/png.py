"""The report's figures as PNG files, for documents (matplotlib, Agg).

``write_plots`` draws ``angles.png``, ``energy.png``, ``speed.png`` and
``path3d.png`` with the colours, swing marks and decimation of
:mod:`laserpose.report.html`. Figures are made with :class:`matplotlib.figure.Figure`
and its Agg canvas directly, so no pyplot state or display is involved and the
user's matplotlib backend setting does not matter.
"""

from __future__ import annotations

import io
import math
import os

import numpy as np

from laserpose.report.data import (
    axis_length,
    axis_points,
    feasible_methods,
    path_points,
    rapid_points,
    split_line,
    swing_points,
)
from laserpose.report.style import (
    AXIS_COLOR,
    CONTOUR_COLORS,
    LIMIT_COLOR,
    MAX_SWING_MARKS,
    METHOD_COLORS,
    METHOD_NAMES,
    SWING_COLOR,
    VIA_COLOR,
)

#: Names of the files written, in order.
PLOT_FILES = ("angles.png", "energy.png", "speed.png", "path3d.png")
#: Most points per line series in a PNG (min/max per bucket above that).
MAX_PNG_POINTS = 20000
DPI = 150
WIDTH_IN = 10.0

_STYLE = {
    "font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "legend.fontsize": 9,
    "axes.spines.top": False, "axes.spines.right": False, "axes.grid": True, "grid.color": "#e4e7ec",
    "grid.linewidth": 0.8, "axes.edgecolor": "#9aa3af", "xtick.color": "#333", "ytick.color": "#333",
    "savefig.facecolor": "white", "figure.facecolor": "white",
}


def _figure(height_in: float, rows: int = 1, **kw):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(WIDTH_IN, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    if rows:
        axes = fig.subplots(rows, 1, sharex=True, squeeze=False, **kw)[:, 0]
        return fig, axes
    return fig, None


def _line(ax, y, res, method, max_points, keep=None, step=False, width=None):
    ln = split_line(y, rapid_points(res), max_points, keep)
    color = METHOD_COLORS[method]
    lw = width or (2.4 if method == "local" else 1.4)
    kw = dict(drawstyle="steps-pre") if step else {}
    ax.plot(ln.x, ln.y, color=color, lw=lw, label=METHOD_NAMES[method], solid_capstyle="butt", **kw)
    if len(ln.rx):
        ax.plot(ln.rx, ln.ry, color=color, lw=1.0, ls=":", label=f"{method}: rapid move")


def _swing_spans(axes, methods):
    for _, res in methods:
        s = swing_points(res)
        if 0 < len(s) <= 40:
            for ax in axes:
                for i in s:
                    ax.axvspan(i - 1, i, color=SWING_COLOR, alpha=0.10, lw=0)


def _legend(fig, axes):
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 4), frameon=False)


def _finish(fig, path: str, out) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png", metadata={"Software": "laserpose"})
    out.write(path, buf.getvalue())
    return path


def _angles(methods, machine, name, path, max_points, out):
    fig, (ab, ac) = _figure(6.2, 2)
    for method, res in methods:
        sw = swing_points(res)[:MAX_SWING_MARKS]
        keep = np.concatenate([sw - 1, sw]) if len(sw) else None
        _line(ab, res.B, res, method, max_points, keep)
        _line(ac, res.C, res, method, max_points, keep)
        if len(sw):
            xs = np.column_stack([sw - 1, sw, np.full(len(sw), np.nan)]).ravel()
            ys = np.column_stack([res.C[sw - 1], res.C[sw], np.full(len(sw), np.nan)]).ravel()
            ac.plot(xs, ys, color=SWING_COLOR, lw=3, marker="x", ms=7, mew=2,
                    label=f"{method}: swing (|ΔC| > 90°)")
    for v, lab in ((machine.c_deg[0], "C min"), (machine.c_deg[1], "C max")):
        if math.isfinite(v):
            ac.axhline(v, color=LIMIT_COLOR, ls="--", lw=1)
            ac.annotate(f"{lab} {v:g}°", (0.005, v), xycoords=("axes fraction", "data"), fontsize=8,
                        color=LIMIT_COLOR, va="bottom" if v == machine.c_deg[0] else "top")
    _swing_spans((ab, ac), methods)
    ab.set_ylabel("B [deg]")
    ac.set_ylabel("C [deg]")
    ac.set_xlabel("CL point index")
    ab.set_title("B (tilt)", loc="left")
    ac.set_title("C (rotation); dashed: C limits", loc="left")
    fig.suptitle(f"Rotary axes per CL point — {name}", fontsize=13, fontweight="bold", x=0.01, ha="left")
    _legend(fig, (ab, ac))
    return _finish(fig, path, out)


def _energy(methods, name, path, max_points, out):
    fig, (ae, ac) = _figure(6.0, 2)
    n = 0
    for method, res in methods:
        n = len(res.energy)
        _line(ae, res.energy, res, method, max_points)
        cum = np.cumsum(res.energy)
        _line(ac, cum, res, method, max_points)
    ends = sorted(((float(np.sum(r.energy)), m) for m, r in methods), reverse=True)
    for k, (v, method) in enumerate(ends):
        ac.annotate(f" {v:.3f} J", (n - 1, v), fontsize=9, color=METHOD_COLORS[method], fontweight="bold",
                    va="bottom" if (k == 0 and len(ends) > 1) else ("top" if len(ends) > 1 else "center"))
    _swing_spans((ae, ac), methods)
    ae.set_ylabel("energy [J]")
    ac.set_ylabel("cumulative [J]")
    ac.set_xlabel("CL point index")
    ae.set_title("energy of each point, W = friction + kinetic", loc="left")
    ac.set_title("cumulative energy; the end is the total", loc="left")
    ac.margins(x=0.08)
    fig.suptitle(f"Energy along the path — {name}", fontsize=13, fontweight="bold", x=0.01, ha="left")
    _legend(fig, (ae, ac))
    return _finish(fig, path, out)


def _speed(methods, name, path, max_points, out):
    fig, (ab, ac, at) = _figure(7.2, 3)
    n = 0
    for method, res in methods:
        n = len(res.time)
        step = n <= max_points
        _line(ab, np.degrees(res.wb), res, method, max_points, step=step)
        _line(ac, np.degrees(res.wc), res, method, max_points, step=step)
        _line(at, np.cumsum(res.time), res, method, max_points)
    ends = sorted(((float(np.sum(r.time)), m) for m, r in methods), reverse=True)
    for k, (v, method) in enumerate(ends):
        at.annotate(f" {v:.3f} s", (n - 1, v), fontsize=9, color=METHOD_COLORS[method], fontweight="bold",
                    va="bottom" if (k == 0 and len(ends) > 1) else ("top" if len(ends) > 1 else "center"))
    _swing_spans((ab, ac, at), methods)
    ab.set_ylabel("ω_B [deg/s]")
    ac.set_ylabel("ω_C [deg/s]")
    at.set_ylabel("time [s]")
    at.set_xlabel("CL point index")
    ab.set_title("ω_B of the segment arriving at each point", loc="left")
    ac.set_title("ω_C of the segment arriving at each point", loc="left")
    at.set_title("elapsed time; the end is the cycle time", loc="left")
    at.margins(x=0.08)
    fig.suptitle(f"Angular speed and cycle time — {name}", fontsize=13, fontweight="bold", x=0.01, ha="left")
    _legend(fig, (ab, ac, at))
    return _finish(fig, path, out)


def _path3d(methods, name, path, out):
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    res0 = methods[-1][1]
    cl = res0.cl
    xyz, axis, contour = cl.xyz, cl.axis, cl.contour
    swings = [(m, swing_points(r)) for m, r in methods]
    idx = path_points(cl, [s for _, s in swings])
    fig, _ = _figure(6.4, rows=0)
    ax = fig.add_subplot(projection="3d")
    sel = contour[idx]
    few = len(cl.labels) <= len(CONTOUR_COLORS)
    for k in range(len(cl.labels)):
        sub = idx[sel == k]
        if not len(sub):
            continue
        color = CONTOUR_COLORS[k % len(CONTOUR_COLORS)] if few else None
        if color is None:
            import matplotlib
            color = matplotlib.colormaps["viridis"](k / max(1, len(cl.labels) - 1))
        ax.plot(xyz[sub, 0], xyz[sub, 1], xyz[sub, 2], color=color, lw=1.8,
                label=f"contour {cl.labels[k]}" if few else None)
    via = idx[sel < 0]
    if len(via):
        ax.scatter(xyz[via, 0], xyz[via, 1], xyz[via, 2], color=VIA_COLOR, marker="D", s=14, label="via points")
    rp = rapid_points(res0)[:5000]
    if len(rp):
        segs = np.stack([xyz[rp - 1], xyz[rp]], axis=1)
        ax.add_collection3d(Line3DCollection(segs, colors=VIA_COLOR, linestyles="--", linewidths=1.0,
                                             label="rapid moves (laser off)"))
    ai = axis_points(cl.n)
    length = axis_length(xyz)
    segs = np.stack([xyz[ai], xyz[ai] + length * axis[ai]], axis=1)
    step = int(ai[1] - ai[0]) if len(ai) > 1 else 1
    ax.add_collection3d(Line3DCollection(segs, colors=AXIS_COLOR, linewidths=0.9,
                                         label=f"tool axis (every {step} point{'s' if step > 1 else ''})"))
    for method, s in swings:
        if not len(s):
            continue
        s = s[:MAX_SWING_MARKS]
        both = np.unique(np.concatenate([s - 1, s]))
        ax.scatter(xyz[both, 0], xyz[both, 1], xyz[both, 2], s=60 if method == "local" else 36,
                   color=SWING_COLOR if method == "local" else METHOD_COLORS[method], edgecolors="black",
                   linewidths=0.6, depthshade=False, label=f"{method} swings (|ΔC| > 90°)", zorder=5)
    pts = np.concatenate([xyz, segs[:, 1]]) if len(xyz) else np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    top = float(span.max()) or 1.0
    pad = 0.04 * top
    for q, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        setter(lo[q] - pad, hi[q] + pad)
    ax.set_box_aspect(tuple(np.maximum((span + 2 * pad) / (top + 2 * pad), 0.15)), zoom=1.1)
    ax.view_init(elev=28, azim=-60)
    ax.set_xlabel("x [mm]", labelpad=10)
    ax.set_ylabel("y [mm]", labelpad=10)
    ax.set_zlabel("z [mm]")
    ax.zaxis.set_major_locator(MaxNLocator(4))
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", frameon=False, fontsize=9)
    fig.suptitle(f"Path (CL points) and tool axes — {name}", fontsize=13, fontweight="bold", x=0.01, ha="left")
    return _finish(fig, path, out)


def write_plots(results: dict, machine, out_dir: str, *, max_points: int = MAX_PNG_POINTS,
                outputs=None) -> list[str]:
    """Write the report's figures as PNG files for documents.

    Parameters
    ----------
    results : dict
        ``{"global": Result, "local": Result or str}`` as returned by
        :func:`laserpose.core.compare.run_both`; an infeasible (str) ``local`` is left
        out of the figures.
    machine : Machine
        The machine used (its C limits are drawn).
    out_dir : str
        Folder to write into; created if missing. The four files are written
        to temporary files and renamed into place together, so an error
        leaves none of them half written.
    max_points : int, optional
        Most points per line series before thinning (min/max per bucket).
    outputs : laserpose.io.files.AtomicOutputs, optional
        The batch the figures join (the CLI's, with the run's other outputs: all or none of
        them appear); default: a batch of their own, committed here.

    Returns
    -------
    list of str
        Paths of ``angles.png``, ``energy.png``, ``speed.png`` and
        ``path3d.png`` (1500 px wide, 150 dpi), in that order.
    """
    import matplotlib

    methods = feasible_methods(results)
    if not methods or methods[-1][0] != "global":
        raise ValueError("the global result is required")
    name = os.path.basename(methods[-1][1].cl.path) or "program"
    if isinstance(results.get("local"), str):
        name += " (local method infeasible)"
    paths = [os.path.join(out_dir, f) for f in PLOT_FILES]
    from contextlib import nullcontext

    from laserpose.io.files import atomic_outputs

    with matplotlib.rc_context(_STYLE), (nullcontext(outputs) if outputs is not None else atomic_outputs()) as out:
        out.folder(out_dir)
        _angles(methods, machine, name, paths[0], max_points, out)
        _energy(methods, name, paths[1], max_points, out)
        _speed(methods, name, paths[2], max_points, out)
        _path3d(methods, name, paths[3], out)
    return paths
