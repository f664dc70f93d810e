"""The command line: ``laserpose optimize | compare | demo | verify | compile``.

Bad input exits 2 with one line naming file and line (SPEC 7); outputs are
written to temporary files and moved into place only when complete and
verified.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from laserpose.version import __version__
from laserpose.cli.progress import forget_compile_note, note_first_compile, stage
from laserpose.core.model import KINETIC_MODES, METHODS
from laserpose.errors import InputError, VerifyError


def _machine(spec: str, allow_swings: bool = False, work_offset: str | None = None):
    """The machine (:func:`laserpose.api.load_machine`); ``--allow-swings`` sets ``[cut]
    allow_swings`` (the paper's model, SPEC 9), ``--work-offset X,Y,Z`` (mm) replaces the machine
    file's ``[work] offset_mm`` (SPEC 10)."""
    from laserpose.api import load_machine
    m = load_machine(spec, allow_swings=allow_swings)
    if work_offset is None:
        return m
    import math
    try:
        vals = tuple(float(v) for v in work_offset.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"--work-offset must be three finite numbers X,Y,Z in mm, got {work_offset!r}")
    return load_machine(spec, allow_swings=allow_swings, work_offset_mm=vals)


def _load_inputs(args, machine_loaded=None):
    """The machine and the CL data of a command (:func:`laserpose.api.read_cl`); the reader's
    warnings go to stderr. ``machine_loaded(machine)`` is called between the two."""
    from laserpose.api import read_cl
    machine = _with_cone(_machine(args.machine, args.allow_swings, args.work_offset), getattr(args, "cone", None))
    if machine_loaded is not None:
        machine_loaded(machine)
    with stage("reading CL file"):
        cl = read_cl(args.cl_file, machine, format=args.format, units=args.units, cl_frame=args.cl_frame,
                     arc_tol_mm=args.arc_tol, feed=args.feed)
    for w in cl.warnings:
        print(f"laserpose: warning: {w}", file=sys.stderr)
    return machine, cl


def _with_cone(machine, deg: float | None):
    """``--cone DEG`` replaces the machine file's ``[cut] cone_deg`` (SPEC 12: 0 <= DEG <= 5)."""
    import math
    from dataclasses import replace

    from laserpose.api import check_bound
    if deg is None:
        return machine
    if not (math.isfinite(deg) and deg >= 0):
        raise InputError(f"--cone must be a finite number >= 0 (degrees), got {deg!r}")
    check_bound("--cone", deg, "cut.cone_deg")
    return machine.with_changes(cut=replace(machine.cut, cone_deg=float(deg)))


def _common(p: argparse.ArgumentParser, kinetic: bool = True) -> None:
    p.add_argument("--machine", default="esamo-2545", metavar="NAME|PATH",
                   help="machine preset or TOML file (default: esamo-2545)")
    if kinetic:
        p.add_argument("--kinetic", choices=KINETIC_MODES, default="absolute",
                       help="cost of kinetic-energy changes (default: absolute)")
    p.add_argument("--format", choices=("csv", "apt"), default=None,
                   help="CL input format (default: .apt .aptsource .cl .cls .clsf .ncl and files that start "
                        "like APT are APT, others CSV)")
    p.add_argument("--work-offset", metavar="X,Y,Z", default=None,
                   help="where the part frame sits in machine coordinates, mm (default: the machine file's "
                        "[work] offset_mm, else 0); the program's G54 must hold it")
    p.add_argument("--units", choices=("mm", "inch"), default=None,
                   help="APT units, overriding the file's (default: the file's UNITS, else inch where only "
                        "IPM/IPR feeds are given, else mm)")
    p.add_argument("--cl-frame", choices=("mcs", "absolute"), default="mcs",
                   help="APT values under NX MSYS: kept in the MCS (default) or mapped to the absolute frame")
    p.add_argument("--arc-tol", type=float, default=0.005, metavar="MM",
                   help="largest distance of an APT arc's chords from the arc, mm (default 0.005)")
    p.add_argument("--feed", choices=("cl", "machine"), default="cl",
                   help="cutting feed: the CL data's (APT FEDRAT, a CSV column feed_mm_min; default) or the "
                        "machine's feed_mm_min for every cut (the paper's constant F)")
    p.add_argument("--cone", type=float, default=None, metavar="DEG",
                   help="the beam's tolerance cone near the pole, deg, 0-5 (SPEC 12): points within DEG + 1 "
                        "deg of vertical may tilt their tool axis by up to DEG (default the machine file's "
                        "[cut] cone_deg, else 0: the CL axes)")
    _swing_option(p)


def _swing_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-swings", action="store_true",
                   help="the paper's model: cutting segments may swing the head with the laser on, no "
                        "reconfiguration (default: the machine file's [cut] allow_swings, else off)")


def _parser() -> argparse.ArgumentParser:
    from laserpose.machine.schema import READ_DIALECTS
    ap = argparse.ArgumentParser(prog="laserpose",
                                 description="Minimum-energy B/C poses and NC programs for 5-axis laser cutting.")
    ap.add_argument("--version", action="version", version=f"laserpose {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    o = sub.add_parser("optimize", help="poses, NC program, axes CSV and summary of a CL file")
    o.add_argument("cl_file")
    _common(o)
    o.add_argument("--method", choices=METHODS, default="global")
    o.add_argument("--nc", metavar="OUT", help="write the NC program")
    o.add_argument("--axes-csv", metavar="OUT", help="write the axes CSV")
    o.add_argument("--summary-json", metavar="OUT", help="write the summary JSON")
    _nc_options(o)
    _between_options(o)
    _report_options(o)

    c = sub.add_parser("compare", help="both methods side by side (the paper's table)")
    c.add_argument("cl_file")
    _common(c)
    _between_options(c)
    _report_options(c)

    e = sub.add_parser("estimate", help="a program's time, energy and path on the controller (SPEC 11)")
    e.add_argument("program")
    e.add_argument("cl_file", nargs="?", help="its CL data: also the planned motion's deviations from it")
    _common(e)
    e.add_argument("--dialect", choices=READ_DIALECTS, default=None,
                   help="how to read dwell words (default: as the program shows)")
    e.add_argument("--output", choices=("joint", "tcp"), default=None,
                   help="what the program's X Y Z are (default the machine's [nc] output)")

    v = sub.add_parser("verify", help="replay an NC program against its CL data (exit 3 when out of tolerance)")
    v.add_argument("program")
    v.add_argument("cl_file")
    _common(v, kinetic=False)
    v.add_argument("--tol-mm", type=float, default=0.001, help="tip tolerance, mm (default 0.001)")
    v.add_argument("--tol-deg", type=float, default=None,
                   help="tool-axis tolerance, degrees (default 0.001; at a vertical CL axis at least the "
                        "machine's singular_tol_deg)")
    v.add_argument("--dialect", choices=READ_DIALECTS, default=None,
                   help="how to read dwell words (default: as the program shows: %% and O lines ISO, ; "
                        "comments Sinumerik, else the machine file's [nc] dialect)")
    _between_options(v)

    d = sub.add_parser("demo", help="the paper-like demo loop: comparison and all outputs")
    d.add_argument("--out", default="laserpose-demo", metavar="DIR")
    d.add_argument("--machine", default="esamo-2545", metavar="NAME|PATH")
    d.add_argument("--kinetic", choices=KINETIC_MODES, default="absolute")
    _between_options(d)
    _swing_option(d)
    _report_options(d, default_note=" (default: DIR/report.html)")

    sub.add_parser("compile", help="compile every kernel into numba's cache now, ahead of the first large run "
                                   "(container images, CI); later runs load them")
    return ap


def _report_options(p: argparse.ArgumentParser, default_note: str = "") -> None:
    p.add_argument("--report", metavar="OUT.html",
                   help="write an interactive HTML report of both methods" + default_note)
    p.add_argument("--plots", metavar="DIR", help="write the report's figures as PNG files into DIR")


def _between_options(p: argparse.ArgumentParser) -> None:
    """SPEC 9: output mode and the tolerances between the CL points."""
    p.add_argument("--output", choices=("joint", "tcp"), default=None,
                   help="X Y Z words: the pivot (joint) or the tool tip (tcp, for tool-centre-point "
                        "control); default the machine's [nc] output, else joint")
    p.add_argument("--tip-tol", type=float, default=None, metavar="MM",
                   help="tip tolerance between the CL points, mm (default the machine's [cut] tip_tol_mm, 0.01)")
    p.add_argument("--axis-tol", type=float, default=None, metavar="DEG",
                   help="tool-axis tolerance between the CL points, deg (default [cut] axis_tol_deg, 0.05)")


#: The options that stand for the API's arguments, for the messages.
_BETWEEN_NAMES = ("--output", "--tip-tol", "--axis-tol")


def _written(args, machine, cl=None):
    """How a command's programs are written (:func:`laserpose.api.prepare`): the options over the
    machine file, checked before the solve (on the CL data ``cl``); a function of a result giving its
    Optimization."""
    from laserpose.api import prepare
    return prepare(machine, getattr(args, "output", None), getattr(args, "tip_tol", None),
                   getattr(args, "axis_tol", None), getattr(args, "dialect", None), getattr(args, "rapid", "g1"),
                   getattr(args, "block_numbers", False), names=_BETWEEN_NAMES, cl=cl)


def _nc_options(p: argparse.ArgumentParser) -> None:
    from laserpose.machine import DIALECTS
    p.add_argument("--dialect", choices=DIALECTS, default=None,
                   help="controller dialect (default: the machine file's [nc] dialect, else linuxcnc)")
    p.add_argument("--rapid", choices=("g1", "g0"), default="g1",
                   help="rapid moves as G1 at the rapid feed (default) or G0")
    p.add_argument("--block-numbers", action="store_true", help="number the blocks N10, N20, ...")


def _fmt_table(rows: list[list[str]]) -> str:
    widths = [max(len(r[q]) for r in rows) for q in range(len(rows[0]))]
    out = []
    for k, r in enumerate(rows):
        out.append("  ".join(v.ljust(widths[0]) if q == 0 else v.rjust(widths[q]) for q, v in enumerate(r)))
        if k == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)


def _short_summary(s: dict) -> str:
    return (f"{s['method']}: {s['points']} points, energy {s['total_energy_j']:.3f} J "
            f"(friction {s['friction_energy_j']:.3f}, kinetic {s['kinetic_energy_j']:.3f}), "
            f"cycle time {s['cycle_time_s']:.3f} s, largest step B {s['max_step_b_deg']:.3f} deg, "
            f"C {s['max_step_c_deg']:.3f} deg, swings {s['swings']}, reconfigurations {s['reconfigurations']}")


def cmd_optimize(args) -> int:
    _check_outputs(args, [("--nc", args.nc), ("--axes-csv", args.axes_csv), ("--summary-json", args.summary_json),
                          ("--report", args.report)], [args.cl_file, args.machine])
    from laserpose.cli.warm import NCHelper
    with NCHelper() as helper:   # a cold cache: the verifier's and the planner's kernels compiled beside us
        return _optimize(args, helper)


def _optimize(args, helper) -> int:
    from laserpose.core.compare import run_both
    from laserpose.core.program import optimize
    from laserpose.io.files import atomic_outputs
    from laserpose.io.writers import axes_csv_writer

    machine, cl = _load_inputs(args, lambda m: helper.start(m, args))
    written = _written(args, machine, cl)     # bad tolerances: refused before the solve
    results = None
    with stage(f"choosing poses ({args.method})"):
        if args.report or args.plots:
            results = run_both(cl, machine, args.kinetic)
            res = results[args.method]
            if isinstance(res, str):   # local infeasible: the message of a plain run
                res = optimize(cl, machine, args.method, args.kinetic)
        else:
            res = optimize(cl, machine, args.method, args.kinetic)
            res.release_candidates()   # the peak memory of a large run is still to come
    run = written(res, measure=bool(args.report))
    # The axes CSV (polars, outside the GIL, straight into its temporary file) is written while
    # the NC program is made and verified. The summary (numpy, 0.1 s for 1e6 points) is not: on a
    # thread it held the GIL against the writer's Python loop over the blocks and slowed that by
    # more than it took itself.
    with stage("linearising the cutting segments"):
        run.linearisation
    with atomic_outputs() as ao:
        if args.axes_csv:   # (a failed write is reported in the order of the options: --nc first)
            ao.write(args.axes_csv, axes_csv_writer(res), rank=1)
        with stage("writing and verifying the NC program"):
            run.nc_unchecked()
            helper.join()   # the verifier's and the planner's kernels: from the cache it filled
            data = run.nc_final(args.nc or "<program>")   # verified, planned, stopped where blends leave the cut
        if args.nc:
            ao.write(args.nc, data, rank=0)
        s = run.summary
        if args.summary_json:
            ao.write(args.summary_json, run.summary_json())
        if results is not None:
            _write_pictures(ao, results, machine, args.report, args.plots, written)
    for w in s["warnings"] + ([s["controller"]["warning"]] if "warning" in s["controller"] else []):
        print(f"laserpose: warning: {w}", file=sys.stderr)
    print(_short_summary(s))
    print(_controller_line(s["controller"]))
    return 0


def _controller_line(c: dict) -> str:
    dev = "" if c.get("max_tip_deviation_mm") is None else (
        f", planned deviation tip {c['max_tip_deviation_mm']:.4f} mm, axis {c['max_axis_deviation_deg']:.4f} deg")
    stops = f", {len(c['exact_stops'])} exact stop(s)" if c.get("exact_stops") else ""
    return (f"on the controller ({c['planner']}): {c['time_s']:.3f} s (laser on {c['laser_on_s']:.3f} s), "
            f"energy {c['energy_j']:.3f} J" + dev + stops)


def _check_outputs(args, named: list[tuple[str, str | None]], inputs: list[str]) -> None:
    """Refuse bad output paths before any work (docs/errors.md): each named output, the figures
    of ``--plots``, and two outputs that are one file (other spellings and links included)."""
    from laserpose.io.files import check_output_path, output_target
    paths = []
    for option, path in named:
        if path is not None:
            check_output_path(path, inputs, option)
            paths.append(path)
    plots = getattr(args, "plots", None)
    if plots is not None:
        from laserpose.report.png import PLOT_FILES
        if plots == "":
            raise InputError("--plots: empty path (leave the option out to skip the figures)")
        if os.path.exists(plots) and not os.path.isdir(plots):
            raise InputError("plots path exists and is not a folder", path=plots)
        if not os.path.isdir(os.path.dirname(os.path.abspath(plots))):
            raise InputError("the plots folder's parent does not exist", path=plots)
        for name in PLOT_FILES:
            p = os.path.join(plots, name)
            if os.path.isdir(plots):
                check_output_path(p, inputs, "--plots")
            paths.append(p)
    if len(set(map(output_target, paths))) != len(paths):
        raise InputError("two outputs name the same file")


def _write_pictures(ao, results, machine, report: str | None, plots: str | None, written=None) -> None:
    """HTML report and PNG figures, into the batch ``ao`` of the run's other outputs; ``written``
    (how the programs are written) adds the report's view of them on the controller."""
    if report:
        from laserpose.report.html import write_report
        ctrl = _report_controller(results, written) if written is not None else None
        with stage("writing the HTML report"):
            ao.write(report, write_report(results, machine, controller=ctrl).encode("utf-8"))
    if plots:
        from laserpose.report.png import write_plots
        with stage("drawing the PNG figures"):
            write_plots(results, machine, plots, outputs=ao)


def _report_controller(results, written) -> dict:
    """The report's view of each method's program on the controller (SPEC 11)."""
    from laserpose.report.data import controller_info
    out = {}
    with stage("planning the motion on the controller for the report"):
        for method, res in results.items():
            if isinstance(res, str):
                continue
            opt = written(res)
            prog = opt._nc_final()[1]
            lin = opt.linearisation
            out[method] = controller_info(prog, res.machine, res.cl, lin.output, lin.tip_tol_mm, lin.axis_tol_deg,
                                          res.mode)
    return out


def _print_infeasible(results: dict) -> None:
    """Under a comparison table: why a method shown as infeasible has no sequence (SPEC 10a), as a
    run of that method alone says it."""
    for method, res in results.items():
        if isinstance(res, str):
            print(getattr(res, "message", f"{method}: {res}"))


def cmd_compare(args) -> int:
    from laserpose.core.compare import compare_rows, contour_rows, run_both
    from laserpose.core.summary import summarize
    from laserpose.io.files import atomic_outputs
    _check_outputs(args, [("--report", args.report)], [args.cl_file, args.machine])
    machine, cl = _load_inputs(args)
    written = _written(args, machine)
    with stage("choosing poses (global and local)"):
        results = run_both(cl, machine, args.kinetic)
    sums = {k: (summarize(v) if not isinstance(v, str) else v) for k, v in results.items()}
    for k, v in results.items():
        if not isinstance(v, str):
            sums[k]["controller"] = written(v).controller
    if args.report or args.plots:
        with atomic_outputs() as ao:
            _write_pictures(ao, results, machine, args.report, args.plots, written)
    print(f"{cl.path}: {cl.n} points, {len(cl.labels)} contour(s), machine {machine.name}, "
          f"kinetic {args.kinetic}")
    print(_fmt_table(compare_rows(sums)))
    _print_infeasible(results)
    if len(cl.labels) > 1:
        print()
        print(_fmt_table(contour_rows(sums)))
    if machine.cut.cone_deg > 0:
        from laserpose.core.compare import cone_rows, without_cone
        with stage("choosing poses (global without the cone)"):
            plain = summarize(without_cone(cl, machine, args.kinetic))
        print()
        print(f"global with the beam's tolerance cone (SPEC 12: {sums['global']['cone_points']} of {cl.n} points "
              f"within {machine.cut.cone_deg:g} + 1 deg of the pole may tilt) and without it")
        print(_fmt_table(cone_rows(plain, sums["global"])))
    return 0


def cmd_demo(args) -> int:
    from laserpose.core.compare import compare_rows, run_both
    from laserpose.core.demo import demo_csv_text
    from laserpose.core.summary import summarize
    from laserpose.io.clcsv import parse_cl_csv
    from laserpose.io.files import atomic_outputs

    out = args.out
    if out == "":
        raise InputError("--out: empty path")
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError("output path exists and is not a folder", path=out)
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise InputError("output folder's parent does not exist", path=out)
    names = ["demo-loop.csv"] + [f"{m}{ext}" for m in ("global", "local")
                                 for ext in (".ngc", "-axes.csv", "-summary.json")]
    report = args.report or os.path.join(out, "report.html")
    inside = [os.path.join(out, n) for n in names + ([] if args.report else ["report.html"])]
    _check_outputs(args, [("--out", p) for p in inside if os.path.isdir(out)] + [("--report", args.report)],
                   [args.machine])
    machine = _machine(args.machine, args.allow_swings)
    written = _written(args, machine)
    text = demo_csv_text()
    cl_path = os.path.join(out, "demo-loop.csv")
    cl = parse_cl_csv(text, cl_path)
    written = _written(args, machine, cl)
    with stage("choosing poses (global and local)"):
        results = run_both(cl, machine, args.kinetic)
    sums = {}
    with atomic_outputs() as ao:
        ao.folder(out)   # a folder made here goes again if the run fails or is interrupted
        ao.write(cl_path, text.encode())
        for method, res in results.items():
            if isinstance(res, str):
                continue
            run = written(res, measure=True)
            nc_path = os.path.join(out, f"{method}.ngc")
            data = run.nc_final(nc_path)
            sums[method] = run.summary
            ao.write(nc_path, data)
            ao.write(os.path.join(out, f"{method}-axes.csv"), run.axes_csv())
            ao.write(os.path.join(out, f"{method}-summary.json"), run.summary_json())
        _write_pictures(ao, results, machine, report, args.plots, written)
    for k, v in results.items():
        if isinstance(v, str):
            sums[k] = v
    print(f"laserpose demo: a closed loop of {cl.n} CL points on a domed part "
          f"(like Wu, Deng, Hu 2013, Fig. 4), machine {machine.name}")
    if not machine.cut.allow_swings:
        print("no swing with the laser on (SPEC 9): admissible pairs, reconfigurations where needed")
    print(_fmt_table(compare_rows(sums)))
    _print_infeasible(results)
    if not machine.cut.allow_swings:
        # the paper's comparison, its model exactly: local swings where the default one reconfigures
        paper = _machine(args.machine, True)
        both = run_both(cl, paper, args.kinetic)
        print()
        print("the paper's model (--allow-swings): swings with the laser on allowed, no reconfiguration")
        print(_fmt_table(compare_rows({k: (summarize(v) if not isinstance(v, str) else v)
                                       for k, v in both.items()})))
        _print_infeasible(both)
    print(f"wrote {out}/: demo-loop.csv, report.html, and for each method: METHOD.ngc, METHOD-axes.csv, "
          "METHOD-summary.json" + (f"; figures in {args.plots}/" if args.plots else ""))
    return 0


def cmd_verify(args) -> int:
    from laserpose.api import _verify
    machine, cl = _load_inputs(args)
    rep = _verify(args.program, cl, machine, args.tol_mm, args.tol_deg, args.dialect, args.output, args.tip_tol,
                  args.axis_tol, ("--output", "--tol-mm", "--tol-deg", "--tip-tol", "--axis-tol"))
    print(rep.format())
    rep.check()
    return 0


def cmd_estimate(args) -> int:
    """``laserpose estimate PROGRAM [CL]``: any program the parser reads, on the machine's planner."""
    from laserpose.api import estimate
    if args.cl_file:
        machine, cl = _load_inputs(args)        # (with --cone: the machine's cone, SPEC 12)
    else:
        machine, cl = _machine(args.machine, args.allow_swings, args.work_offset), None
    with stage(f"planning the motion on the controller ({machine.controller.planner})"):
        c = estimate(args.program, machine, cl, output=args.output, dialect=args.dialect or "auto",
                     kinetic=args.kinetic)
    print(f"{args.program}: {c['blocks']} motion blocks on {machine.name}, planner {c['planner']}")
    ratio = f", ratio {c['time_s'] / c['programmed_time_s']:.2f}" if c["programmed_time_s"] > 0 else ""
    print(f"time on the controller {c['time_s']:.3f} s (programmed {c['programmed_time_s']:.3f} s{ratio})")
    print(f"laser on {c['laser_on_s']:.3f} s in {len(c['contours'])} contour(s); energy on the controller "
          f"{c['energy_j']:.3f} J (friction {c['friction_energy_j']:.3f}, kinetic {c['kinetic_energy_j']:.3f})")
    print("the blocks that lose the most time:")
    rows = [["line", "programmed [s]", "controller [s]", "lost [s]"]]
    rows += [[str(r["line"]), f"{r['programmed_s']:.4f}", f"{r['controller_s']:.4f}", f"{r['lost_s']:.4f}"]
             for r in c["lost"]]
    print(_fmt_table(rows))
    if cl is not None:
        if machine.cut.cone_deg > 0:
            print(f"(cone {machine.cut.cone_deg:g} deg, SPEC 12: the deviations are from the tool axes the blocks "
                  f"reach at the CL points, as verify --cone measures)")
        print(f"planned deviation, laser on: tip {c['max_tip_deviation_mm']:.4f} mm (line "
              f"{c['max_tip_deviation_line']}), axis {c['max_axis_deviation_deg']:.4f} deg (line "
              f"{c['max_axis_deviation_line']})")
    return 0


def cmd_compile(args) -> int:
    from laserpose.cli.warm import run_compile
    return run_compile()


COMMANDS = {"optimize": cmd_optimize, "compare": cmd_compare, "demo": cmd_demo, "verify": cmd_verify,
            "estimate": cmd_estimate, "compile": cmd_compile}


def _say_compiles(args) -> bool:
    """Whether this run says so on stderr when it compiles kernels (a cold cache): a compiled run
    (not the plain-Python path of small inputs, :mod:`laserpose.cli.jit`, whose only compile is the
    planner model's), not ``compile`` itself, and not where ``LASERPOSE_COMPILE_NOTE`` is off."""
    from laserpose.core import jit as kernels
    return (args.command != "compile" and not kernels.INTERPRETED
            and os.environ.get("LASERPOSE_COMPILE_NOTE", "on").strip().lower() not in ("off", "0", "no"))


def run(argv: list[str] | None = None) -> int:
    """Run the CLI with the signals already taken over (:func:`laserpose.cli.main`); returns the
    exit code (0 ok, 1 internal, 2 input/usage, 3 verify, 128 + N after signal N)."""
    from laserpose.io.files import Interrupted, checkpoint, interrupting_signal, journal
    listener = None
    try:
        checkpoint()   # a signal during the imports
        args = _parser().parse_args(argv)
        if _say_compiles(args):
            listener = note_first_compile()   # after the parse: --help and usage errors import no numba
        return COMMANDS[args.command](args)
    except InputError as exc:
        print(f"laserpose: error: {exc}", file=sys.stderr)
        return 2
    except VerifyError as exc:
        print(f"laserpose: verify: {exc}", file=sys.stderr)
        return 3
    except BrokenPipeError:   # stdout's reader went away (``laserpose ... | head -1``)
        try:   # no second failure when Python flushes stdout at exit
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        print("laserpose: standard output was closed before everything was printed (broken pipe): the rest "
              "is not shown", file=sys.stderr)
        return 128 + signal.SIGPIPE
    except KeyboardInterrupt as exc:   # Interrupted at a checkpoint, or a KeyboardInterrupt of ours
        signum = exc.signum if isinstance(exc, Interrupted) else (interrupting_signal() or signal.SIGINT)
        print(f"laserpose: interrupted ({signal.Signals(signum).name}); no output written", file=sys.stderr)
        journal(b"Q")   # said so: the watching parent, if it ends the run now, says it again no more
        return 128 + signum
    except SystemExit:   # argparse's --help, --version and usage errors
        raise
    except BaseException as exc:  # an internal failure, not the user's input (also a Rust panic of
        # polars, pyo3's PanicException, which is no Exception: a thread it could not start)
        if os.environ.get("LASERPOSE_DEBUG"):
            raise
        from laserpose.cli.supervise import failure, memory_limit, memory_message
        if isinstance(exc, MemoryError) or memory_limit() is not None:
            print(f"laserpose: error: {memory_message(failure(exc))}; no output written", file=sys.stderr)
            return 2
        print(f"laserpose: internal error: {type(exc).__name__}: {exc} "
              f"(set LASERPOSE_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1
    finally:
        if listener is not None:
            forget_compile_note(listener)
