"""The HTML report, the PNG figures and the progress indicator.

The report is opened in real headless Chromium (tests/browser.py): it must
draw its four figures without a JavaScript error, show the numbers of the
comparison table, and not be blank. These tests skip when chromium is
missing, except on CI (CI=true), where they fail.
"""

from __future__ import annotations

import html
import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from browser import Browser, image_stats, require_chromium

from laserpose.cli.progress import stage
from laserpose.core.compare import compare_rows, run_both
from laserpose.core.demo import demo_cl, demo_loop
from laserpose.core.model import CLData
from laserpose.core.summary import summarize
from laserpose.machine import CutSettings, load_machine
from laserpose.report.data import decimate, split_line, swing_points
from laserpose.report.html import write_report
from laserpose.report.png import PLOT_FILES, write_plots
from laserpose.report.style import METHOD_COLORS, METHOD_NAMES

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
INFEASIBLE = "infeasible at line 7"


def multi_cl(n: int = 60) -> CLData:
    """Three loops on the dome (labels with HTML in them), joined by rapid moves through via points."""
    parts, contour = [], []
    for k, (dx, dy) in enumerate([(0, 0), (900, 300), (-700, 500)]):
        p = demo_loop(n, start_deg=-60 + 40 * k)
        p[:, 0] += dx
        p[:, 1] += dy
        if k:
            via = p[0].copy()
            via[2] += 40.0
            via[3:] = (0.0, 0.0, 1.0)
            parts.append(via[None])
            contour.append([-1])
        parts.append(p)
        contour.append([k] * len(p))
    pts = np.vstack(parts)
    return CLData.from_arrays(pts[:, :3], pts[:, 3:], contour=np.concatenate(contour),
                              labels=["outer <a>", "hole 1", "hole & 2"], path="multi.csv")


@pytest.fixture(scope="module")
def machine():
    return load_machine().with_changes(cut=CutSettings(allow_swings=True))   # the paper's model


@pytest.fixture(scope="module")
def cases(machine):
    """name -> results as from run_both."""
    demo = run_both(demo_cl(), machine, "absolute")
    multi = run_both(multi_cl(), machine, "absolute")
    infeasible = dict(multi, local=INFEASIBLE)
    return {"demo": demo, "multi": multi, "infeasible": infeasible}


def _sums(results):
    return {k: (v if isinstance(v, str) else summarize(v)) for k, v in results.items()}


@pytest.fixture(scope="module")
def reports(cases, machine, tmp_path_factory):
    """name -> (path, html) of the written reports."""
    out = tmp_path_factory.mktemp("reports")
    got = {}
    for name, results in cases.items():
        path = str(out / f"{name}.html")
        got[name] = (path, write_report(results, machine, path))
    return got


# --------------------------------------------------------------------------
# The HTML text
# --------------------------------------------------------------------------

def test_demo_case_has_a_local_swing(cases):
    # The figures are only worth checking if there is something to mark.
    assert len(swing_points(cases["demo"]["local"])) == 1
    assert len(swing_points(cases["demo"]["global"])) == 0


def test_written_file_is_the_returned_text(reports):
    path, text = reports["demo"]
    with open(path, encoding="utf-8") as fh:
        assert fh.read() == text
    assert not [f for f in os.listdir(os.path.dirname(path)) if f.endswith(".tmp")]


def test_report_is_self_contained(reports):
    for _, text in reports.values():
        assert text.startswith("<!DOCTYPE html>")
        # plotly.js inline, no external script, style sheet or font.
        assert "Plotly" in text and len(text) > 3_000_000
        assert not re.search(r"<script[^>]*\ssrc=", text)
        assert not re.search(r"<link[^>]*\shref=", text)
        assert "@import" not in text
        # angles, energy, speed, between the points (issue 10), path
        assert len(re.findall(r'class="plotly-graph-div"', text)) == 5
        assert 'id="fig-between"' in text


def test_report_holds_the_comparison_table_and_machine(reports, cases, machine):
    text = reports["demo"][1]
    for row in compare_rows(_sums(cases["demo"]))[1:]:
        for cell in row:
            assert f">{html.escape(cell)}<" in text, cell
    for name, value in machine.as_table():
        assert f">{html.escape(value)}<" in text
    assert "rapid energy [J]" in text


def test_report_escapes_labels_and_lists_contours(reports, cases):
    text = reports["multi"][1]
    assert "outer &lt;a&gt;" in text and "hole &amp; 2" in text
    assert ">outer <a><" not in text
    for c in summarize(cases["multi"]["global"])["contours"]:
        assert f">{c['total_energy_j']:.3f}<" in text


def test_infeasible_local_shows_the_message_and_only_global(reports):
    text = reports["infeasible"][1]
    assert INFEASIBLE in text
    assert "Local method infeasible" in text
    assert METHOD_NAMES["local"] not in text
    assert METHOD_NAMES["global"] in text


def test_large_input_is_thinned_and_stays_small(machine, tmp_path):
    cl = demo_cl(200_000)
    results = run_both(cl, machine, "absolute")
    text = write_report(results, machine)
    assert "Plots thinned" in text and "200,001 CL points" in text
    assert len(text.encode()) < 8_000_000
    # The swing survives the thinning: its two points are drawn.
    s = swing_points(results["local"])
    assert len(s) == 1
    paths = write_plots(results, machine, str(tmp_path / "png"))
    assert all(os.path.getsize(p) > 10_000 for p in paths)


def test_decimate_keeps_extremes_and_requested_points():
    rng = np.random.default_rng(1)
    y = rng.normal(size=100_000)
    y[12_345] = 50.0
    y[67_890] = -50.0
    idx = decimate(y, 1000, keep=np.array([5, 99_998]))
    assert len(idx) <= 1000 + 2 + 2
    assert {0, 5, 12_345, 67_890, 99_998, 99_999} <= set(idx.tolist())
    assert np.all(np.diff(idx) > 0)
    assert np.array_equal(decimate(y[:10], 1000), np.arange(10))


def test_split_line_breaks_at_rapid_moves():
    y = np.arange(10.0)
    line = split_line(y, np.array([4]), 100)
    # Cutting line: NaN between point 3 and 4; rapid piece 3 -> 4 apart.
    assert np.isnan(line.y).sum() == 1
    k = int(np.flatnonzero(np.isnan(line.y))[0])
    assert line.x[k - 1] == 3 and line.x[k + 1] == 4
    assert list(line.rx[:2]) == [3, 4] and list(line.ry[:2]) == [3.0, 4.0]


def test_modules_import_no_plotting_or_display_library():
    code = ("import sys, laserpose.report.html, laserpose.report.png, laserpose.cli.progress; "
            "print([m for m in ('plotly', 'matplotlib', 'rich') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --------------------------------------------------------------------------
# In a real browser
# --------------------------------------------------------------------------

def _color_pixels(png: bytes, hex_color: str, tol: int = 40) -> int:
    from matplotlib import image as mpimg
    img = mpimg.imread(io.BytesIO(png), format="png")
    rgb = (img[..., :3] * 255).astype(int) if img.dtype != np.uint8 else img[..., :3].astype(int)
    want = np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(rgb - want) <= tol, axis=-1)))


FIGURE_COUNTS = {"n": "return document.querySelectorAll('.plotly-graph-div').length;",
                 "drawn": ("return Array.from(document.querySelectorAll('.plotly-graph-div'))"
                           ".filter(function (d) { return d._fullLayout && d.data.length > 0; }).length;"),
                 "gl": "return document.querySelectorAll('#fig-path canvas').length;",
                 "traces": ("return Array.from(document.querySelectorAll('.plotly-graph-div'))"
                            ".map(function (d) { return d.data.map(function (t) { return t.name; }); });"),
                 # Hover over point 5 of the energy plot, as a mouse would.
                 "hover": ("var gd = document.getElementById('fig-energy');"
                           "Plotly.Fx.hover(gd, {xval: 5}, ['xy']);"
                           "return gd.querySelector('.hoverlayer').textContent;")}


@pytest.fixture(scope="module")
def chromium():
    require_chromium()
    with Browser() as b:
        yield b


@pytest.mark.parametrize("name", ["demo", "multi", "infeasible"])
def test_report_renders_in_chromium(name, reports, cases, chromium, tmp_path):
    path, _ = reports[name]
    page = chromium.render(path, evaluate=FIGURE_COUNTS)
    (tmp_path / f"{name}.png").write_bytes(page.screenshot)
    assert page.severe == [], page.severe
    assert page.errors == [], page.errors
    assert page.values["n"] == 5 and page.values["drawn"] == 5     # with the between figure (issue 10)
    assert page.values["gl"] >= 1, "no WebGL canvas for the 3D view"
    assert "WebGL is not supported" not in page.text

    # The numbers of the comparison table, as formatted there, are in the page.
    rows = compare_rows(_sums(cases[name]))
    for row in rows[1:]:
        for cell in row[1:]:
            if cell:
                assert cell in page.text, cell
    assert "Rotary axes per CL point" in page.text and "Machine" in page.text
    e5 = cases[name]["global"].energy[5]
    assert page.values["hover"].startswith("5") and f"global: {e5:.4f} J" in page.values["hover"]

    # Not blank: many colours, some ink, both methods' colours drawn.
    stats = image_stats(page.screenshot)
    assert stats["height"] > 2500 and stats["colors"] > 300 and stats["ink"] > 0.03, stats
    assert _color_pixels(page.screenshot, METHOD_COLORS["global"]) > 2000
    names = [t for fig in page.values["traces"] for t in fig]
    if name == "infeasible":
        assert not any(str(t).startswith("local") for t in names)
        assert INFEASIBLE in page.text
    else:
        assert _color_pixels(page.screenshot, METHOD_COLORS["local"]) > 2000
        assert METHOD_NAMES["local"] in names
    if name == "multi":
        assert "outer <a>" in page.text
        assert "via points" in names and "rapid moves (laser off)" in names


# --------------------------------------------------------------------------
# PNG figures
# --------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["demo", "multi", "infeasible"])
def test_png_figures(name, cases, machine, tmp_path):
    from matplotlib import image as mpimg

    out = tmp_path / "figs"
    paths = write_plots(cases[name], machine, str(out))
    assert [os.path.basename(p) for p in paths] == list(PLOT_FILES)
    assert sorted(os.listdir(out)) == sorted(PLOT_FILES)  # no temporary files left
    for p in paths:
        with open(p, "rb") as fh:
            data = fh.read()
        assert data[:8] == PNG_SIGNATURE, p
        img = mpimg.imread(p)
        assert img.shape[1] == 1500 and img.shape[0] > 800, (p, img.shape)
        stats = image_stats(data)
        assert stats["colors"] > 100 and stats["ink"] > 0.01, (p, stats)
    angles = open(paths[0], "rb").read()
    assert _color_pixels(angles, METHOD_COLORS["global"]) > 1000
    has_local = _color_pixels(angles, METHOD_COLORS["local"]) > 1000
    assert has_local == (name != "infeasible")


# --------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------

class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_silent_when_not_a_terminal():
    buf = io.StringIO()
    with stage("reading CL file", delay=0, stream=buf) as st:
        st.update(5)
    assert buf.getvalue() == "" and st.done == 5 and not st.shown


def test_progress_is_silent_for_a_short_stage_on_a_terminal():
    buf = FakeTTY()
    with stage("quick", stream=buf, delay=5.0) as st:
        st.update()
    assert buf.getvalue() == "" and not st.shown


def test_progress_shows_on_a_terminal_and_leaves_a_line():
    buf = FakeTTY()
    with stage("solving [global]", total=10, delay=0, stream=buf) as st:
        for _ in range(10):
            st.update()
    assert st.shown
    assert "laserpose: solving [global]: done in" in buf.getvalue()


def test_progress_nested_and_failing_stages():
    buf = FakeTTY()
    with stage("outer", delay=0, stream=buf) as outer:
        with stage("inner", delay=0, stream=buf) as inner:
            pass
    assert outer.shown and not inner.shown
    buf = FakeTTY()
    with pytest.raises(KeyboardInterrupt):
        with stage("failing", delay=0, stream=buf) as st:
            raise KeyboardInterrupt
    assert st.shown and "done in" not in buf.getvalue()
    with stage("disabled", delay=0, stream=FakeTTY(), enabled=False) as st:
        pass
    assert not st.shown


def test_first_compile_is_said_once_terminal_or_not_with_a_measured_estimate(monkeypatch):
    """A cache miss (numba compiles) says one line, once a process, on a terminal or in a pipe,
    when the first kernel is done: its time scaled by its share of the reference compile; a cache
    hit fires no compile event at all, and ``enabled=False`` says nothing."""
    from numba import njit
    from numba.core import event

    from laserpose.cli import progress
    for stream in (FakeTTY(), io.StringIO()):
        monkeypatch.setattr(progress, "_compile_note", {"installed": False, "said": False, "split": False})
        f = njit(lambda x: x + 1)
        name = f"{f.py_func.__module__}.{f.py_func.__qualname__}"
        monkeypatch.setattr(progress, "REFERENCE_SHARES", {name.removeprefix("laserpose."): 0.25})
        listener = progress.note_first_compile(stream=stream)
        assert listener is not None and progress.note_first_compile(stream=stream) is None
        try:
            f(1)
            njit(lambda x: x * 2)(2)
        finally:
            event.unregister("numba:compile", listener)
        line = stream.getvalue()
        m = re.fullmatch(r"laserpose: compiling laserpose's kernels for this run \(numba's cache is cold: once after "
                         r"an install or an upgrade; `laserpose compile` does it ahead of time\): about (\d+) s in "
                         r"all, by the first one \((\d+\.\d) s\)\n", line)
        assert m, line
        first = float(m.group(2))
        assert abs(int(m.group(1)) - max(first / 0.25, first)) <= 0.5 + 4 * 0.05 / 0.25
    assert progress.compile_estimate(2.0, "laserpose.no.such_kernel") == 2.0 * progress.REFERENCE_KERNELS
    monkeypatch.undo()   # the module's own table
    monkeypatch.setattr(progress, "_compile_note", {"installed": False, "said": False, "split": False})
    share = progress.REFERENCE_SHARES["nc.replay._replay_kernel"]
    assert progress.compile_estimate(3.0, "laserpose.nc.replay._replay_kernel") == 3.0 / share
    progress.compile_split()   # a helper compiles the other part beside the run: the larger part's wall time
    assert progress.compile_estimate(3.0, "laserpose.nc.replay._replay_kernel") == 3.0 / share * progress.SPLIT_SHARE
    monkeypatch.setattr(progress, "_compile_note", {"installed": False, "said": False, "split": False})
    quiet = io.StringIO()
    listener = progress.note_first_compile(stream=quiet, enabled=False)
    try:
        njit(lambda x: x - 1)(1)
    finally:
        event.unregister("numba:compile", listener)
    assert quiet.getvalue() == ""


def test_browser_helper_sees_javascript_errors(chromium, tmp_path):
    # The check above is only worth something if an error would show.
    page = tmp_path / "broken.html"
    page.write_text("<!DOCTYPE html><html><body><p>hello</p>"
                    "<script>noSuchFunction();</script></body></html>", encoding="utf-8")
    got = chromium.render(str(page), wait_for="return document.readyState === 'complete';")
    assert got.errors and "noSuchFunction" in got.errors[0]
    assert any("noSuchFunction" in e["message"] for e in got.severe)
    assert image_stats(got.screenshot)["ink"] < 0.01  # a nearly blank page would fail the ink check


def test_reduction_of_a_value_shown_as_zero_is_not_a_percentage():
    """compare's reduction column: a local largest |dB| of 1e-15 deg (shown 0.000) against the
    global's printed -1436576171448967.8 %; it reads n/a, as for a zero. Values that show are
    reduced as before."""
    from laserpose.core.compare import cone_rows
    loc = {"total_energy_j": 10.0, "friction_energy_j": 8.0, "kinetic_energy_j": 2.0, "cycle_time_s": 2.0,
           "max_step_b_deg": 1e-15, "max_step_c_deg": 0.0004, "swings": 0, "reconfigurations": 0}
    glo = dict(loc, total_energy_j=6.5, max_step_b_deg=0.0143, max_step_c_deg=0.0002)
    rows = {r[0]: r[1:] for r in compare_rows({"local": loc, "global": glo})}
    assert rows["total energy [J]"] == ["10.000", "6.500", "35.0 %"]
    assert rows["largest |dB| [deg]"] == ["0.000", "0.014", "n/a"]
    assert rows["largest |dC| [deg]"] == ["0.000", "0.000", "n/a"]
    assert rows["swings (|dC| > 90 deg)"][2] == ""
    plain = {"total_energy_j": 47.091, "c_travel_deg": 180.0, "max_omega_c_deg_s": 1e-13, "cycle_time_s": 1.621,
             "reconfigurations": 0, "max_beam_tilt_deg": 0.0}
    cone = dict(plain, cone_deg=0.5, total_energy_j=0.084, c_travel_deg=0.0, max_omega_c_deg_s=0.0,
                cycle_time_s=0.4, max_beam_tilt_deg=0.3)
    rows = {r[0]: r[1:] for r in cone_rows(plain, cone)}
    assert rows["total energy [J]"][2] == "99.8 %" and rows["C travel [deg]"][2] == "100.0 %"
    assert rows["peak |omega_C| [deg/s]"] == ["0.000", "0.000", ""]


def test_global_saves_is_the_share_of_the_local_baseline(reports, cases):
    """The report's "global saves" card and the contour table's reduction are of the local
    baseline, 100 (local - global) / local (the paper's 31 % on its loop), of the energy and of the
    cycle time; computed here from the two summaries."""
    s = _sums(cases["demo"])
    lo, gl = s["local"], s["global"]
    text = reports["demo"][1]
    m = re.search(r'global saves</div><div class="v">(-?[0-9.]+) %</div><div class="s">of the energy; cycle time '
                  r'(-?[0-9.]+) % shorter', text)
    assert m, "no 'global saves' card"
    for got, key in zip(m.groups(), ("total_energy_j", "cycle_time_s")):
        want = 100.0 * (lo[key] - gl[key]) / lo[key]
        assert got == f"{want:.1f}", (key, got, want)
    assert 100.0 * (lo["total_energy_j"] - gl["total_energy_j"]) / gl["total_energy_j"] > float(m.group(1)) + 1.0
    sm = _sums(cases["multi"])
    multi = reports["multi"][1]
    for c_loc, c_glo in zip(sm["local"]["contours"], sm["global"]["contours"]):
        want = 100.0 * (c_loc["total_energy_j"] - c_glo["total_energy_j"]) / c_loc["total_energy_j"]
        row = (f"<td>{c_loc['total_energy_j']:.3f}</td><td>{c_glo['total_energy_j']:.3f}</td>"
               f"<td>{want:.1f} %</td>")
        assert row in multi, row
