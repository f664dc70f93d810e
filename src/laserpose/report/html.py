"""Self-contained interactive HTML report comparing the local and global poses.

``write_report`` turns the results of :func:`laserpose.core.compare.run_both` into one
HTML file that opens offline (plotly.js is embedded inline, no CDN): B and C
per point, energy per point and cumulated, angular speeds and elapsed time, a
3D view of the path with tool axes, the comparison table, per-contour numbers,
rapid moves and the machine's parameters.

The data preparation here (method order, colours, decimation, swings) is
shared with :mod:`laserpose.report.png`, which draws the same figures as PNG files.
Plotting libraries are imported only inside the functions that draw, so
importing this module stays cheap.
"""

from __future__ import annotations

import html
import math
import os

import numpy as np

from laserpose.version import __version__
from laserpose.report.data import (
    Line,
    axis_length,
    axis_points,
    decimate,
    decimation_note,
    feasible_methods,
    path_points,
    point_labels,
    rapid_points,
    split_line,
    swing_points,
)
from laserpose.report.style import (
    AXIS_COLOR,
    CONTOUR_COLORS,
    F32,
    LIMIT_COLOR,
    MAX_3D_POINTS,
    MAX_CONTOUR_ROWS,
    MAX_PLOT_POINTS,
    MAX_SWING_BANDS,
    MAX_SWING_MARKS,
    METHOD_COLORS,
    METHOD_NAMES,
    SWING_COLOR,
    VIA_COLOR,
)

# --------------------------------------------------------------------------
# HTML helpers
# --------------------------------------------------------------------------

def _esc(v) -> str:
    return html.escape(str(v), quote=True)


def _table(rows: list[list[str]], cls: str = "", header: bool = True, first_col_left: bool = True) -> str:
    out = [f'<table class="{cls}">']
    for k, r in enumerate(rows):
        tag = "th" if header and k == 0 else "td"
        cells = []
        for q, v in enumerate(r):
            align = ' class="l"' if (q == 0 and first_col_left) else ""
            cells.append(f"<{tag}{align}>{_esc(v)}</{tag}>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _fmt(v: float, fmt: str = "{:.3f}") -> str:
    return fmt.format(v)


def _reduction(lv: float, gv: float) -> str:
    return f"{100.0 * (lv - gv) / lv:.1f} %" if lv else "n/a"


def _contour_table(sums: dict, limit: int = MAX_CONTOUR_ROWS) -> tuple[str, int]:
    """HTML table of the per-contour numbers (grouped header) and the number of contours."""
    glo = sums["global"]["contours"]
    loc = sums.get("local")
    methods = ["local", "global"] if isinstance(loc, dict) else ["global"]
    cols = [("energy [J]", "total_energy_j", "{:.3f}"), ("time [s]", "cycle_time_s", "{:.3f}"),
            ("max |ΔB| [deg]", "max_step_b_deg", "{:.3f}"), ("max |ΔC| [deg]", "max_step_c_deg", "{:.3f}"),
            ("swings", "swings", "{:d}"), ("reconfigurations", "reconfigurations", "{:d}")]
    span = len(methods)
    head1 = ['<th class="l" rowspan="2">contour</th><th class="l" rowspan="2">label</th>'
             '<th rowspan="2">points</th>']
    head2 = []
    for title, key, _ in cols:
        extra = 1 if (key == "total_energy_j" and span == 2) else 0
        head1.append(f'<th class="grp" colspan="{span + extra}">{_esc(title)}</th>')
        head2 += [f"<th>{m}</th>" for m in methods] + (["<th>reduction</th>"] if extra else [])
    out = ['<table class="contours">', "<tr>" + "".join(head1) + "</tr>", "<tr>" + "".join(head2) + "</tr>"]
    for k, g in enumerate(glo[:limit]):
        by = {"global": g}
        if span == 2:
            by["local"] = loc["contours"][k]
        cells = [f'<td class="l">{g["index"]}</td>', f'<td class="l">{_esc(g["label"])}</td>',
                 f'<td>{g["points"]:,}</td>']
        for _, key, fmt in cols:
            cells += [f"<td>{fmt.format(by[m][key])}</td>" for m in methods]
            if key == "total_energy_j" and span == 2:
                cells.append(f"<td>{_reduction(by['local'][key], g[key])}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out), len(glo)


def _rapid_rows(sums: dict) -> list[list[str]]:
    methods = [m for m in ("local", "global") if isinstance(sums.get(m), dict)]
    rows = [[""] + methods]
    for label, key in (("rapid energy [J]", "rapid_energy_j"), ("rapid time [s]", "rapid_time_s"),
                       ("pierce dwell [s] (outside the cycle time)", "dwell_time_s")):
        rows.append([label] + [_fmt(sums[m][key]) for m in methods])
    rows.append(["contour energy [J] (total − rapid)"]
                + [_fmt(sums[m]["total_energy_j"] - sums[m]["rapid_energy_j"]) for m in methods])
    return rows


def _machine_table(machine) -> str:
    """The machine's (parameter, value) rows in two column pairs."""
    rows = [list(r) for r in machine.as_table()]
    half = (len(rows) + 1) // 2
    left, right = rows[:half], rows[half:] + [["", ""]] * (2 * half - len(rows))
    body = [["parameter", "value", "parameter", "value"]] + [a + b for a, b in zip(left, right)]
    out = ['<table class="machine">']
    for k, r in enumerate(body):
        tag = "th" if k == 0 else "td"
        cells = []
        for q, v in enumerate(r):
            cls = ' class="l"' if q % 2 == 0 else ""
            cells.append(f"<{tag}{cls}>{_esc(v)}</{tag}>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


_HOW_TO_READ = (
    '<p class="note">Both methods choose, at every CL point, one of the poses (X Y Z B C) that put the '
    "nozzle on the point along its tool axis; they differ in how they choose.</p>"
    '<p class="note"><b>local</b> is the usual baseline: start near C = 0 with B ≥ 0, then at each point '
    "take the pose with the smallest step |ΔB| + |ΔC|. It never looks ahead, so on a closed or winding "
    "path it can drive C into its limit and must then swing C by about half a round.</p>"
    '<p class="note"><b>global</b> minimises the total B/C energy W = friction work + kinetic energy '
    "changes (eq 12-22) over the whole program exactly. Reduction is (local − global) / local.</p>")

_CSS = """
:root { --local: %(local)s; --global: %(global)s; --swing: %(swing)s; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue",
       Arial, sans-serif; color: #1d2433; background: #f4f6f9; }
header { background: #1d2a3a; color: #fff; padding: 22px 0 18px; }
.wrap { max-width: 1240px; margin: 0 auto; padding: 0 24px; }
h1 { margin: 0 0 4px; font-size: 26px; font-weight: 650; letter-spacing: .2px; }
header p { margin: 0; color: #c9d3e0; font-size: 14px; }
h2 { font-size: 19px; margin: 0 0 6px; }
section { background: #fff; border-radius: 10px; margin: 18px 0; padding: 18px 22px;
          box-shadow: 0 1px 3px rgba(20, 30, 50, .08); }
.cards { display: grid; grid-template-columns: repeat(auto-fit, minmax(200px, 1fr)); gap: 12px;
         margin: 18px 0 0; }
.card { background: #fff; border-radius: 10px; padding: 12px 16px; box-shadow: 0 1px 3px rgba(20,30,50,.08);
        border-top: 4px solid #c5cdd8; }
.card.global { border-top-color: var(--global); } .card.local { border-top-color: var(--local); }
.card.gain { border-top-color: #2e7d32; }
.card .k { font-size: 13px; color: #5a6678; } .card .v { font-size: 24px; font-weight: 650; }
.card .s { font-size: 13px; color: #5a6678; }
.note { color: #4a5568; font-size: 14px; margin: 6px 0 0; max-width: 980px; }
.warn { background: #fff4e5; border-left: 5px solid var(--local); padding: 10px 14px; border-radius: 6px;
        margin: 14px 0 0; color: #5c3b00; }
.info { background: #eef4fb; border-left: 5px solid var(--global); padding: 10px 14px; border-radius: 6px;
        margin: 14px 0 0; color: #1d3a5c; }
table { border-collapse: collapse; margin: 8px 0; font-size: 14px; font-variant-numeric: tabular-nums; }
th, td { padding: 5px 12px; border-bottom: 1px solid #e3e7ee; text-align: right; white-space: nowrap; }
th { background: #f0f3f7; font-weight: 600; }
table.machine td:nth-child(3), table.machine th:nth-child(3) { padding-left: 40px; }
th.grp { text-align: center; border-bottom: 1px solid #cfd6e0; }
table.contours td:nth-child(3), table.contours th:nth-child(3) { border-right: 1px solid #e3e7ee; }
td.l, th.l { text-align: left; }
.scroll { overflow-x: auto; }
.tall { max-height: 460px; overflow-y: auto; border-bottom: 1px solid #e3e7ee; }
.tall table { margin: 0; }
.tall tr:first-child th { position: sticky; top: 0; z-index: 1; }
.tall tr:nth-child(2) th { position: sticky; top: 31px; z-index: 1; }
.swatch { display: inline-block; width: 12px; height: 12px; border-radius: 2px; vertical-align: -1px;
          margin-right: 4px; }
.two { display: grid; grid-template-columns: 1fr 1fr; gap: 24px; }
@media (max-width: 900px) { .two { grid-template-columns: 1fr; } }
footer { color: #6b7686; font-size: 13px; padding: 8px 0 30px; }
"""


# --------------------------------------------------------------------------
# Figures (plotly)
# --------------------------------------------------------------------------

def _fig_between(go, make_subplots, lins, max_points):
    """Tip deviation of each cutting segment as one block and as written, and its blocks (SPEC 9)."""
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=("largest tip deviation from the chord, one block (dotted) and as "
                                        "written (solid) [mm]", "blocks written for the segment"))
    for method, lin in lins:
        keep = decimate(lin.dev[:, 0], max_points)
        x = lin.seg[keep].astype(float)
        color = METHOD_COLORS[method]
        fig.add_trace(go.Scatter(x=x, y=lin.dev[keep, 0], mode="lines", name=f"{METHOD_NAMES[method]}: one block",
                                 legendgroup=method, line=dict(color=color, width=1.5, dash="dot"),
                                 hovertemplate=f"{method} one block: %{{y:.4f}} mm<extra></extra>"), row=1, col=1)
        fig.add_trace(go.Scatter(x=x, y=lin.dev[keep, 2], mode="lines", name=f"{METHOD_NAMES[method]}: as written",
                                 legendgroup=method, line=dict(color=color, width=2),
                                 hovertemplate=f"{method} written: %{{y:.4f}} mm<extra></extra>"), row=1, col=1)
        fig.add_trace(go.Scatter(x=x, y=lin.nblk[keep], mode="markers", name=f"{METHOD_NAMES[method]}: blocks",
                                 legendgroup=method, showlegend=False, marker=dict(size=5, color=color),
                                 hovertemplate=f"{method}: %{{y}} blocks<extra></extra>"), row=2, col=1)
    tol = lins[0][1].tip_tol_mm
    fig.add_hline(y=tol, line=dict(color=LIMIT_COLOR, dash="dash", width=1), row=1, col=1)
    fig.update_yaxes(type="log", row=1, col=1)
    _base_layout(fig, 560, "Between the points: the tip against the straight cut")
    fig.update_xaxes(title_text="CL point index (end of the segment)", row=2, col=1)
    return fig


def _hover_text(labels: np.ndarray | None, idx: np.ndarray, x: np.ndarray) -> np.ndarray | None:
    """Hover labels aligned with a Line's x (which may hold inserted gaps)."""
    if labels is None:
        return None
    pos = np.searchsorted(idx, np.floor(x).astype(np.int64).clip(0, max(len(labels) - 1, 0)))
    pos = pos.clip(0, len(idx) - 1)
    return labels[idx[pos]]


def _add_line(fig, go, line: Line, method: str, row: int, fmt: str, unit: str, show_legend: bool,
              labels: np.ndarray | None, shape: str = "linear", markers: bool = False):
    color = METHOD_COLORS[method]
    text = _hover_text(labels, line.idx, line.x)
    if text is not None:
        text = np.array([_esc(t) for t in text], dtype=object)
    where = " · %{text}" if text is not None else ""
    fig.add_trace(go.Scatter(
        x=line.x, y=line.y, mode="lines+markers" if markers else "lines", name=METHOD_NAMES[method],
        legendgroup=method, showlegend=show_legend,
        line=dict(color=color, width=3.5 if method == "local" else 2, shape=shape),
        marker=dict(size=4, color=color), text=text,
        hovertemplate=f"{method}: %{{y:{fmt}}} {unit}{where}<extra></extra>"), row=row, col=1)
    if len(line.rx):
        fig.add_trace(go.Scatter(
            x=line.rx, y=line.ry, mode="lines", name=f"{method}: rapid move", legendgroup=method + "-rapid",
            showlegend=show_legend, line=dict(color=color, width=1.5, dash="dot"),
            hovertemplate=f"{method} rapid: %{{y:{fmt}}} {unit}<extra></extra>"), row=row, col=1)


def _base_layout(fig, height: int, title: str):
    fig.update_layout(
        template="plotly_white", height=height, margin=dict(l=70, r=90, t=56, b=110),
        title=dict(text=title, x=0.01, font=dict(size=16)), hovermode="x unified",
        legend=dict(orientation="h", yanchor="top", y=-64 / (height - 166), xanchor="center", x=0.5),
        font=dict(family="system-ui, -apple-system, Segoe UI, Roboto, Arial, sans-serif", size=13))
    fig.update_xaxes(showspikes=True, spikemode="across", spikethickness=1, spikedash="dot",
                     spikecolor="#888", hoverformat="d")


def _end_labels(fig, methods, values, row: int, unit: str):
    """Label the end of each cumulative curve with its total; the larger one above the smaller."""
    ends = [(m, float(np.sum(values(r)))) for m, r in methods]
    top = max(v for _, v in ends)
    for method, v in ends:
        n = len(values(dict(methods)[method]))
        above = v == top and len(ends) > 1 and sum(1 for _, w in ends if w == top) == 1
        fig.add_annotation(x=max(n - 1, 0), y=v, row=row, col=1, xanchor="left",
                           yanchor="bottom" if above else ("top" if len(ends) > 1 else "middle"),
                           text=f" {v:.3f} {unit}", showarrow=False,
                           font=dict(color=METHOD_COLORS[method], size=13))


def _swing_bands(fig, methods):
    for method, res in methods:
        s = swing_points(res)
        if 0 < len(s) <= MAX_SWING_BANDS:
            for i in s:
                fig.add_vrect(x0=i - 1, x1=i, fillcolor=SWING_COLOR, opacity=0.10, line_width=0,
                              row="all", col=1)


def _fig_angles(go, make_subplots, methods, machine, labels, max_points):
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.07,
                        subplot_titles=("B (tilt) [deg]", "C (rotation) [deg]"))
    n = len(methods[0][1].B)
    markers = n <= 150
    for k, (method, res) in enumerate(methods):
        rp = rapid_points(res)
        sw = swing_points(res)[:MAX_SWING_MARKS]
        keep = np.concatenate([sw - 1, sw]) if len(sw) else None
        _add_line(fig, go, split_line(res.B, rp, max_points, keep, F32), method, 1, ".3f", "°", True, labels,
                  markers=markers)
        _add_line(fig, go, split_line(res.C, rp, max_points, keep, F32), method, 2, ".3f", "°", False, labels,
                  markers=markers)
        if len(sw):
            xs = np.column_stack([sw - 1, sw, np.full(len(sw), np.nan)]).ravel()
            ys = np.column_stack([res.C[sw - 1], res.C[sw], np.full(len(sw), np.nan)]).ravel()
            fig.add_trace(go.Scatter(
                x=xs, y=ys, mode="lines+markers", name=f"{method}: swing (|ΔC| > 90°)",
                legendgroup=method + "-swing", line=dict(color=SWING_COLOR, width=4),
                marker=dict(size=9, color=SWING_COLOR, symbol="x"),
                hovertemplate=f"{method} swing: C %{{y:.3f}}°<extra></extra>"), row=2, col=1)
        rc = res.reconf
        if len(rc):
            # laser off at the point: C before and after the re-pose, at the point's index
            pts = rc.point[:MAX_SWING_MARKS]
            xs = np.column_stack([pts, pts, np.full(len(pts), np.nan)]).ravel()
            ys = np.column_stack([rc.C[:MAX_SWING_MARKS], res.C[pts], np.full(len(pts), np.nan)]).ravel()
            fig.add_trace(go.Scatter(
                x=xs, y=ys, mode="lines+markers", name=f"{method}: reconfiguration (laser off)",
                legendgroup=method + "-reconf", line=dict(color=METHOD_COLORS[method], width=3, dash="dot"),
                marker=dict(size=10, color=METHOD_COLORS[method], symbol="diamond", line=dict(color="#000", width=1)),
                hovertemplate=f"{method} reconfiguration at point %{{x}}: C %{{y:.3f}}°<extra></extra>"), row=2, col=1)
    lo, hi = machine.c_deg
    for v, name in ((lo, "C min"), (hi, "C max")):
        if math.isfinite(v):
            fig.add_hline(y=v, row=2, col=1, line=dict(color=LIMIT_COLOR, dash="dash", width=1.5),
                          annotation_text=f"{name} {v:g}°", annotation_position="top left"
                          if v == lo else "bottom left", annotation_font=dict(color=LIMIT_COLOR, size=12))
    _swing_bands(fig, methods)
    _base_layout(fig, 640, "Rotary axes per CL point")
    fig.update_xaxes(title_text="CL point index", row=2, col=1)
    return fig


def _fig_energy(go, make_subplots, methods, labels, max_points):
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=("energy of each point, W = friction + kinetic [J]",
                                        "cumulative energy [J]"))
    n = len(methods[0][1].B)
    for method, res in methods:
        rp = rapid_points(res)
        _add_line(fig, go, split_line(res.energy, rp, max_points, dtype=F32), method, 1, ".4f", "J", True, labels,
                  markers=n <= 150)
        cum = np.cumsum(res.energy)
        _add_line(fig, go, split_line(cum, np.empty(0, dtype=np.int64), max_points), method, 2, ".3f", "J",
                  False, labels)

    _end_labels(fig, methods, lambda r: r.energy, 2, "J")
    _swing_bands(fig, methods)
    _base_layout(fig, 580, "Energy along the path")
    fig.update_xaxes(title_text="CL point index", row=2, col=1)
    return fig


def _fig_speed(go, make_subplots, methods, labels, max_points):
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        subplot_titles=("ω_B, segment arriving at the point [deg/s]",
                                        "ω_C, segment arriving at the point [deg/s]",
                                        "elapsed time [s]"))
    n = len(methods[0][1].B)
    for method, res in methods:
        rp = rapid_points(res)
        _add_line(fig, go, split_line(np.degrees(res.wb), rp, max_points, dtype=F32), method, 1, ".2f", "°/s", True,
                  labels, shape="vh" if n <= max_points else "linear")
        _add_line(fig, go, split_line(np.degrees(res.wc), rp, max_points, dtype=F32), method, 2, ".2f", "°/s", False,
                  labels, shape="vh" if n <= max_points else "linear")
        cum = np.cumsum(res.time)
        _add_line(fig, go, split_line(cum, np.empty(0, dtype=np.int64), max_points), method, 3, ".3f", "s",
                  False, labels)

    _end_labels(fig, methods, lambda r: r.time, 3, "s")
    _swing_bands(fig, methods)
    _base_layout(fig, 720, "Angular speed and cycle time")
    fig.update_xaxes(title_text="CL point index", row=3, col=1)
    return fig


def _fig_tilt(go, make_subplots, res, labels, max_points):
    """SPEC 12: where the beam tilts within its cone, and by how much (global)."""
    from laserpose.core.summary import beam_tilt_deg
    fig = make_subplots(rows=1, cols=1, subplot_titles=("angle between the beam and the CL tool axis [deg]",))
    tilt = beam_tilt_deg(res)
    _add_line(fig, go, split_line(tilt, rapid_points(res), max_points, dtype=F32), "global", 1, ".4f", "°", True,
              labels, markers=len(tilt) <= 150)
    delta = res.machine.cut.cone_deg
    fig.add_hline(y=delta, line_dash="dash", line_color="#888", annotation_text=f"cone {delta:g}°",
                  annotation_position="top left")
    _base_layout(fig, 360, "Beam tilt within the cone")
    fig.update_xaxes(title_text="CL point index", row=1, col=1)
    return fig


def _fig_path(go, methods, max_points):
    res0 = methods[-1][1]
    cl = res0.cl
    xyz, axis = cl.xyz.astype(F32), cl.axis
    swings = [(m, swing_points(r)) for m, r in methods]
    idx = path_points(cl, [s for _, s in swings], max_points)
    fig = go.Figure()
    contour = cl.contour
    labels = cl.labels
    per_trace = len(labels) <= len(CONTOUR_COLORS)
    sel_c = contour[idx]
    if per_trace:
        for k, label in enumerate(labels):
            sub = idx[sel_c == k]
            if not len(sub):
                continue
            fig.add_trace(go.Scatter3d(
                x=xyz[sub, 0], y=xyz[sub, 1], z=xyz[sub, 2], mode="lines+markers",
                name=f"contour {_esc(label)}", line=dict(color=CONTOUR_COLORS[k % len(CONTOUR_COLORS)], width=5),
                marker=dict(size=2.5, color=CONTOUR_COLORS[k % len(CONTOUR_COLORS)]),
                customdata=sub.astype(np.int32), hovertemplate=(f"point %{{customdata}} · contour {_esc(label)}<br>"
                                               "x %{x:.2f} y %{y:.2f} z %{z:.2f} mm<extra></extra>")))
    else:
        sub = idx[sel_c >= 0]
        brk = np.flatnonzero(contour[sub[1:]] != contour[sub[:-1]]) + 1
        px = [np.insert(xyz[sub, q], brk, np.nan) for q in range(3)]
        pc = np.insert(contour[sub], brk, contour[sub][brk]).astype(np.int32)
        ps = np.insert(sub, brk, sub[brk]).astype(np.int32)
        fig.add_trace(go.Scatter3d(
            x=px[0], y=px[1], z=px[2], mode="lines+markers", name="CL points (colour: contour)",
            line=dict(width=4, color=pc, colorscale="Viridis"),
            marker=dict(size=2, color=pc, colorscale="Viridis", showscale=True,
                        colorbar=dict(title="contour", len=0.6)),
            customdata=np.column_stack([ps, pc]),
            hovertemplate=("point %{customdata[0]} · contour %{customdata[1]}<br>"
                           "x %{x:.2f} y %{y:.2f} z %{z:.2f} mm<extra></extra>")))
    via = idx[sel_c < 0]
    if len(via):
        fig.add_trace(go.Scatter3d(
            x=xyz[via, 0], y=xyz[via, 1], z=xyz[via, 2], mode="markers", name="via points",
            marker=dict(size=4, color=VIA_COLOR, symbol="diamond"), customdata=via.astype(np.int32),
            hovertemplate="via point %{customdata}<br>x %{x:.2f} y %{y:.2f} z %{z:.2f} mm<extra></extra>"))
    rp = rapid_points(res0)
    if len(rp):
        rp = rp[: max_points // 2]
        nan = np.full(len(rp), np.nan)
        pts = [np.column_stack([xyz[rp - 1, q], xyz[rp, q], nan]).ravel() for q in range(3)]
        fig.add_trace(go.Scatter3d(x=pts[0], y=pts[1], z=pts[2], mode="lines", name="rapid moves (laser off)",
                                   line=dict(color=VIA_COLOR, width=3, dash="dash"), hoverinfo="skip"))
    ai = axis_points(cl.n)
    length = axis_length(xyz)
    tip = xyz[ai] + length * axis[ai]
    nan = np.full(len(ai), np.nan)
    seg = [np.column_stack([xyz[ai, q], tip[:, q], nan]).ravel() for q in range(3)]
    step = ai[1] - ai[0] if len(ai) > 1 else 1
    fig.add_trace(go.Scatter3d(x=seg[0], y=seg[1], z=seg[2], mode="lines",
                               name=f"tool axis (every {step} point{'s' if step > 1 else ''})",
                               line=dict(color=AXIS_COLOR, width=2.5), hoverinfo="skip"))
    for method, s in swings:
        if not len(s):
            continue
        s = s[:MAX_SWING_MARKS]
        both = np.unique(np.concatenate([s - 1, s]))
        res = dict(methods)[method]
        fig.add_trace(go.Scatter3d(
            x=xyz[both, 0], y=xyz[both, 1], z=xyz[both, 2], mode="markers",
            name=f"{method} swings (|ΔC| > 90°)",
            marker=dict(size=(8 if method == "local" else 6) if len(s) <= 50 else 4, color=SWING_COLOR if method == "local" else
                        METHOD_COLORS[method], symbol="circle", line=dict(color="#000", width=1)),
            customdata=np.column_stack([both, res.C[both]]),
            hovertemplate=(f"{method} swing at point %{{customdata[0]}}<br>C %{{customdata[1]:.2f}}°"
                           "<extra></extra>")))
    for method, res in methods:
        pts = res.reconf.point[:MAX_SWING_MARKS]
        if not len(pts):
            continue
        fig.add_trace(go.Scatter3d(
            x=xyz[pts, 0], y=xyz[pts, 1], z=xyz[pts, 2], mode="markers",
            name=f"{method} reconfigurations (laser off)",
            marker=dict(size=9, color=METHOD_COLORS[method], symbol="diamond", line=dict(color="#000", width=1)),
            customdata=np.column_stack([pts, res.reconf.C[:MAX_SWING_MARKS], res.C[pts]]),
            hovertemplate=(f"{method} reconfiguration at point %{{customdata[0]}}<br>C %{{customdata[1]:.2f}}° "
                           "to %{customdata[2]:.2f}°<extra></extra>")))
    fig.update_layout(
        template="plotly_white", height=660, margin=dict(l=0, r=0, t=50, b=0),
        title=dict(text="Path (CL points) and tool axes", x=0.01, font=dict(size=16)),
        legend=dict(x=0.01, y=0.95, bgcolor="rgba(255,255,255,.8)"),
        font=dict(family="system-ui, -apple-system, Segoe UI, Roboto, Arial, sans-serif", size=13),
        scene=dict(xaxis_title="x [mm]", yaxis_title="y [mm]", zaxis=dict(title="z [mm]", nticks=4),
                   camera=dict(eye=dict(x=0.55, y=-1.05, z=0.75)), **scene_aspect(xyz, tip)))
    return fig


def scene_aspect(*clouds: np.ndarray, least: float = 0.15) -> dict:
    """Plotly scene aspect: true proportions, but no side shorter than ``least`` of the longest."""
    pts = np.concatenate([c for c in clouds if len(c)]) if any(len(c) for c in clouds) else np.zeros((1, 3))
    span = np.ptp(pts, axis=0)
    top = float(span.max()) or 1.0
    ratio = np.maximum(span / top, least)
    return {"aspectmode": "manual", "aspectratio": dict(x=float(ratio[0]), y=float(ratio[1]), z=float(ratio[2]))}


# --------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------

def _cards(sums: dict, local_msg: str | None) -> str:
    glo = sums["global"]
    out = ['<div class="cards">']
    out.append(f'<div class="card global"><div class="k">global: total energy</div>'
               f'<div class="v">{glo["total_energy_j"]:.3f} J</div>'
               f'<div class="s">cycle {glo["cycle_time_s"]:.3f} s · swings {glo["swings"]} · '
               f'reconfigurations {glo["reconfigurations"]}</div></div>')
    loc = sums.get("local")
    if isinstance(loc, dict):
        out.append(f'<div class="card local"><div class="k">local: total energy</div>'
                   f'<div class="v">{loc["total_energy_j"]:.3f} J</div>'
                   f'<div class="s">cycle {loc["cycle_time_s"]:.3f} s · swings {loc["swings"]} · '
                   f'reconfigurations {loc["reconfigurations"]}</div></div>')
        out.append(f'<div class="card gain"><div class="k">global saves</div>'
                   f'<div class="v">{_reduction(loc["total_energy_j"], glo["total_energy_j"])}</div>'
                   f'<div class="s">of the energy; cycle time '
                   f'{_reduction(loc["cycle_time_s"], glo["cycle_time_s"])} shorter</div></div>')
    else:
        out.append(f'<div class="card local"><div class="k">local</div><div class="v">infeasible</div>'
                   f'<div class="s">{_esc(local_msg)}</div></div>')
    if isinstance(loc, dict):
        out.append(f'<div class="card"><div class="k">largest C step: local → global</div>'
                   f'<div class="v">{loc["max_step_c_deg"]:.1f}° → {glo["max_step_c_deg"]:.1f}°</div>'
                   f'<div class="s">B {loc["max_step_b_deg"]:.1f}° → {glo["max_step_b_deg"]:.1f}°</div></div>')
    else:
        out.append(f'<div class="card"><div class="k">largest step, global</div>'
                   f'<div class="v">C {glo["max_step_c_deg"]:.1f}°</div>'
                   f'<div class="s">B {glo["max_step_b_deg"]:.1f}°</div></div>')
    c = glo.get("controller")
    if c:
        lc = loc.get("controller") if isinstance(loc, dict) else None
        extra = (f" · local {lc['time_s']:.3f} s, global saves {_reduction(lc['time_s'], c['time_s'])}"
                 if lc else "")
        out.append(f'<div class="card"><div class="k">global on the controller ({_esc(c["planner"])})</div>'
                   f'<div class="v">{c["time_s"]:.3f} s</div>'
                   f'<div class="s">programmed {c["programmed_time_s"]:.3f} s · laser on {c["laser_on_s"]:.3f} s'
                   f' · energy {c["energy_j"]:.1f} J{extra}</div></div>')
    out.append("</div>")
    return "\n".join(out)


def _fig_controller(go, make_subplots, ctrl: dict, max_points: int):
    """SPEC 11: the planned tip speed beside the programmed one, and where the planned motion
    leaves the tolerance (issue 21): the largest deviation of each block, laser on."""
    fig = make_subplots(rows=3, cols=1, vertical_spacing=0.13,
                        subplot_titles=("tip speed [mm/s]: programmed (each block at its F) and planned "
                                        "(the controller's model)",
                                        "planned tip deviation from the CL chords, per block [mm]",
                                        "planned tool-axis deviation from a(u), per block [deg]"))
    for method, info in ctrl.items():
        color = METHOD_COLORS[method]
        if info.get("speed") is not None:
            t, v, tp, vp = info["speed"]
            step = max(1, len(t) // max_points)
            fig.add_trace(go.Scattergl(x=t[::step], y=v[::step], mode="lines", name=f"{method}: planned",
                                       line=dict(color=color, width=1.5), legendgroup=method), row=1, col=1)
            fig.add_trace(go.Scattergl(x=tp, y=vp, mode="lines", name=f"{method}: programmed",
                                       line=dict(color=color, width=1, dash="dot", shape="hv"),
                                       legendgroup=method), row=1, col=1)
        lines = info["lines"]
        step = max(1, len(lines) // max_points)
        for row, key in ((2, "btip"), (3, "baxis")):
            fig.add_trace(go.Scattergl(x=lines[::step], y=info[key][::step], mode="markers",
                                       marker=dict(color=color, size=4), name=f"{method}: {key[1:]}",
                                       legendgroup=method, showlegend=False), row=row, col=1)
    any_info = next(iter(ctrl.values()))
    for row, key in ((2, "tip_bound"), (3, "axis_bound")):
        fig.add_hline(y=any_info[key], line=dict(color=SWING_COLOR, dash="dash", width=1), row=row, col=1)
    fig.update_xaxes(title_text="time [s]", row=1, col=1)
    fig.update_xaxes(title_text="program line", row=3, col=1)
    _base_layout(fig, 760, "On the controller")
    return fig


def _lost_table(ctrl: dict) -> str:
    info = ctrl.get("global") or next(iter(ctrl.values()))
    rows = [["line", "programmed [s]", "on the controller [s]", "lost [s]"]]
    rows += [[str(r["line"]), f"{r['programmed_s']:.4f}", f"{r['controller_s']:.4f}", f"{r['lost_s']:.4f}"]
             for r in info["lost"]]
    return _table(rows)


def build_report(results: dict, machine, *, title: str | None = None,
                 max_points: int = MAX_PLOT_POINTS, max_3d_points: int = MAX_3D_POINTS,
                 controller: dict | None = None) -> str:
    """The report as an HTML string (see :func:`write_report`)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from laserpose.core.compare import compare_rows
    from laserpose.core.summary import summarize

    glo = results["global"]
    if isinstance(glo, str):
        raise ValueError("the global result is required")
    local_msg = results.get("local") if isinstance(results.get("local"), str) else None
    methods = feasible_methods(results)
    sums = {m: summarize(r) for m, r in methods}
    for m, info in (controller or {}).items():
        if m in sums:
            sums[m]["controller"] = info["summary"]
    if "local" in results and local_msg is not None:
        sums["local"] = local_msg
    cl = glo.cl
    n = cl.n
    n_via = int(np.sum(cl.contour < 0))
    labels = point_labels(cl) if (len(cl.labels) > 1 or n_via) else None
    name = os.path.basename(cl.path) if cl.path else "program"
    page_title = title or f"laserpose report: {name}"
    from laserpose.core.linearise import linearise_result
    from laserpose.core.summary import cutting_mask
    out = machine.nc.output
    lins = [(m, linearise_result(r, out, machine.cut.tip_tol_mm, machine.cut.axis_tol_deg, measure=True,
                                 cutting=cutting_mask(r))) for m, r in methods]
    added = dict(lins)["global"].inserted_blocks

    figs = [
        ("angles", _fig_angles(go, make_subplots, methods, machine, labels, max_points),
         "B and C of the chosen pose at every CL point. Dashed lines are the C limits of the machine; "
         "red marks are <b>swings</b>, cutting segments where C turns by more than 90°. The local "
         "method follows the smallest step and so can run into a C limit, where it must turn C by about "
         "half a round in one segment; the global method picks the branch that avoids this."
         + (" Dotted pieces are rapid moves between contours (laser off)." if len(rapid_points(glo)) else "")),
        ("energy", _fig_energy(go, make_subplots, methods, labels, max_points),
         "Top: the energy of each point (SPEC 3, eq 21): friction work of the segment arriving at the "
         "point plus the change of kinetic energy there (counted in mode "
         f"<code>{_esc(glo.mode)}</code>). A swing costs much more than a smooth step. Bottom: the "
         "running total; its end is the total energy of the table."),
        ("speed", _fig_speed(go, make_subplots, methods, labels, max_points),
         "Signed angular speeds ω<sub>B</sub> and ω<sub>C</sub> of each segment at constant feed "
         "(eq 13, 14), and the elapsed time. Large angular moves lengthen a segment (eq 12), so swings "
         "also cost time: the end of the bottom curve is the cycle time."),
        ("between", _fig_between(go, make_subplots, lins, max_points),
         f"SPEC 9: every cutting segment is cut as a straight line from CL point to CL point. Top: how "
         f"far the tip leaves that line if the segment were one block ({_esc(out)} output, the controller "
         f"interpolating the axes linearly), and as written, after laserpose split it (dashed: the tip "
         f"tolerance {lins[0][1].tip_tol_mm:g} mm). Bottom: blocks written for each segment (1 = none "
         f"added; {added} added in all by the global method). A swing stays one block, far out."),
        ("path", _fig_path(go, methods, max_3d_points),
         "The CL points in work coordinates, coloured by contour; grey lines are the tool axis "
         "(pointing from the cut point to the head) every few points, dashed lines rapid moves. "
         "Large circles mark where the local method swings. Drag to rotate, scroll to zoom."),
    ]
    if controller:
        figs.append(("controller", _fig_controller(go, make_subplots, controller, max_points),
                     "SPEC 11: the programs on the controller's planner model "
                     f"(<code>{_esc(machine.controller.planner)}</code>). Top: the tip speed the controller "
                     "gives (solid) beside the speed each block asks for (dotted): blends, accelerations and "
                     "short blocks make the difference. Middle and bottom: the largest deviation of the planned "
                     "motion (LinuxCNC's joint interpolation) from the CL path while each block runs, laser "
                     "on; the dashed lines are the bounds (tip tolerance + blend tolerance, twice the axis "
                     "tolerance). Below: the blocks that lose the most time.<br>" + _lost_table(controller)))
    if glo.nominal_axis is not None:
        s_g = sums["global"]
        figs.insert(1, ("tilt", _fig_tilt(go, make_subplots, glo, labels, max_points),
                        f"SPEC 12: the global method may tilt the beam within {s_g['cone_deg']:g}° of the CL tool "
                        f"axis at the {s_g['cone_points']:,} points within {s_g['cone_deg']:g} + 1° of vertical "
                        "(the local method keeps the CL axes). Where the line is above 0 the beam is tilted: "
                        "near the pole a small tilt lets B pass through it with C still, where the CL axis "
                        f"would turn C. Largest tilt {s_g['max_beam_tilt_deg']:.4f}°."))
    config = {"displaylogo": False, "responsive": True, "scrollZoom": False,
              "toImageButtonOptions": {"format": "png", "scale": 2}}
    fig_html = []
    for k, (key, fig, note) in enumerate(figs):
        div = fig.to_html(full_html=False, include_plotlyjs=(k == 0), config=config,
                          div_id=f"fig-{key}")
        fig_html.append(f'<section id="{key}">{div}<p class="note">{note}</p></section>')

    rows = compare_rows(sums)
    contour_html, n_contours = _contour_table(sums)
    note = decimation_note(n, max_points, max_3d_points)
    colors = {"local": METHOD_COLORS["local"], "global": METHOD_COLORS["global"], "swing": SWING_COLOR}
    meta = (f"{_esc(cl.path)} · {n:,} CL points · {len(cl.labels)} contour{'s' if len(cl.labels) != 1 else ''}"
            + (f" · {n_via} via point{'s' if n_via != 1 else ''}" if n_via else "")
            + f" · machine {_esc(machine.name)} · kinetic mode {_esc(glo.mode)}")
    parts = [
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_esc(page_title)}</title>",
        f"<style>{_CSS % colors}</style>", "</head>", "<body>",
        f'<header><div class="wrap"><h1>{_esc(page_title)}</h1>'
        f"<p>Cutting-head poses (X Y Z B C) with the least B/C energy (global) against the "
        f"step-by-step choice (local), after Wu, Deng, Hu 2013.</p><p>{meta}</p></div></header>",
        '<main class="wrap">',
        _cards(sums, local_msg),
    ]
    if local_msg is not None:
        parts.append(f'<div class="warn"><b>Local method infeasible:</b> {_esc(getattr(local_msg, "message", local_msg))}. '
                     "Only the global result is drawn.</div>")
    if note:
        parts.append(f'<div class="info"><b>Plots thinned.</b> {_esc(note)}</div>')
    legend = " ".join(f'<span class="swatch" style="background:{METHOD_COLORS[m]}"></span>{_esc(METHOD_NAMES[m])}'
                      for m, _ in methods)
    parts.append('<section id="comparison" class="two"><div><h2>Comparison</h2>'
                 f'<p class="note">{legend}</p>'
                 f'<div class="scroll">{_table(rows)}</div></div>'
                 f'<div><h2>How to read this</h2>{_HOW_TO_READ}</div></section>')
    parts.extend(fig_html)
    more = (f'<p class="note">First {MAX_CONTOUR_ROWS} of {n_contours:,} contours; the summary JSON '
            "holds them all.</p>" if n_contours > MAX_CONTOUR_ROWS else "")
    parts.append('<section id="contours"><h2>Contours</h2>'
                 '<p class="note">Totals of each contour, rapid moves excluded; "max |ΔC|" is the largest C '
                 "step of a cutting segment.</p>"
                 f'<div class="scroll{" tall" if n_contours > 12 else ""}">{contour_html}</div>{more}</section>')
    parts.append('<section id="rapid" class="two"><div><h2>Rapid moves and dwell</h2>'
                 '<p class="note">Moves between contours, laser off, from rest to rest at the rapid feed '
                 "(SPEC 8). Total energy = contour energies + rapid energy.</p>"
                 f"{_table(_rapid_rows(sums))}</div>")
    parts.append('<div id="machine"><h2>Machine</h2><p class="note">Parameters of the machine file used'
                 + (f" ({_esc(machine.source)})" if getattr(machine, "source", "") else "") + ".</p>"
                 f'<div class="scroll">{_machine_table(machine)}</div></div></section>')
    parts.append(f'<footer>Generated by laserpose {_esc(__version__)}. Interactive figures: drag to zoom, '
                 "double-click to reset, hover for point index and values, click a legend entry to hide "
                 "it. Self-contained: opens offline.</footer>")
    parts += ["</main>", "</body>", "</html>"]
    return "\n".join(parts) + "\n"


def write_report(results: dict, machine, path_or_none: str | None = None, *, title: str | None = None,
                 max_points: int = MAX_PLOT_POINTS, max_3d_points: int = MAX_3D_POINTS,
                 controller: dict | None = None) -> str:
    """Build the self-contained interactive HTML report, and write it when a path is given.

    Parameters
    ----------
    results : dict
        ``{"global": Result, "local": Result or str}`` as returned by
        :func:`laserpose.core.compare.run_both`; a str for ``local`` is the message
        telling why the local method is infeasible (shown in the page; only
        the global result is then drawn).
    machine : Machine
        The machine used (its C limits are drawn, its parameters tabled).
    path_or_none : str, optional
        Where to write the HTML (UTF-8). Written to a temporary file in the
        same folder and renamed into place, so no partial file is left.
    title : str, optional
        Page title; default ``"laserpose report: <CL file name>"``.
    max_points : int, optional
        Most points per line series before plots are thinned (min/max per
        bucket); the page says when they are.
    max_3d_points : int, optional
        Most CL points in the 3D view before it is thinned.
    controller : dict, optional
        Method -> the program on the controller (``summary``, ``lines``, ``btip``, ``baxis``,
        ``tip_bound``, ``axis_bound``, ``lost``, ``speed``: :func:`laserpose.report.data.controller_info`):
        the headline card, the speed and deviation figure and the blocks that lose the most time.

    Returns
    -------
    str
        The HTML text; plotly.js is embedded inline (no CDN), so the one file
        opens offline. About 5 MB: plotly.js itself is about 4.8 MB.
    """
    text = build_report(results, machine, title=title, max_points=max_points, max_3d_points=max_3d_points,
                        controller=controller)
    if path_or_none is not None:
        from laserpose.io.files import atomic_outputs
        with atomic_outputs() as ao:
            ao.write(path_or_none, text.encode("utf-8"))
    return text
