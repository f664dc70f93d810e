"""The command line: ``laserpose optimize | compare | demo | verify``.

Bad input exits 2 with one line naming file and line (SPEC 7); outputs are
written to temporary files and moved into place only when complete and
verified.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from laserpose import __version__
from laserpose.cli.progress import forget_compile_note, note_first_compile, stage
from laserpose.core.model import KINETIC_MODES, METHODS
from laserpose.errors import InputError, VerifyError


def _machine(spec: str, allow_swings: bool = False):
    """The machine; ``--allow-swings`` sets ``[cut] allow_swings`` (the paper's model, SPEC 9)."""
    from dataclasses import replace

    from laserpose.machine import load_machine
    m = load_machine(spec)
    if allow_swings and not m.cut.allow_swings:
        m = m.with_changes(cut=replace(m.cut, allow_swings=True))
    return m


def _load_inputs(args):
    """The machine and the CL data of a command; the reader's warnings go to stderr."""
    from laserpose.io.apt import AptOptions
    from laserpose.io.readers import read_cl
    machine = _with_work_offset(_machine(args.machine, args.allow_swings), args.work_offset)
    opts = AptOptions(units=args.units, cl_frame=args.cl_frame, arc_tol_mm=args.arc_tol)
    opts.check()
    with stage("reading CL file"):
        cl = read_cl(args.cl_file, args.format, machine, opts)
    for w in cl.warnings:
        print(f"laserpose: warning: {w}", file=sys.stderr)
    return machine, cl


def _with_work_offset(machine, text: str | None):
    """``--work-offset X,Y,Z`` (mm) replaces the machine file's ``[work] offset_mm`` (SPEC 10)."""
    if text is None:
        return machine
    import math
    parts = text.split(",")
    try:
        vals = tuple(float(v) for v in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"--work-offset must be three finite numbers X,Y,Z in mm, got {text!r}")
    return machine.with_changes(work_offset_mm=vals)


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
    _report_options(c)

    v = sub.add_parser("verify", help="replay an NC program against its CL data (exit 3 when out of tolerance)")
    v.add_argument("program")
    v.add_argument("cl_file")
    _common(v, kinetic=False)
    v.add_argument("--tol-mm", type=float, default=0.001, help="tip tolerance, mm (default 0.001)")
    v.add_argument("--tol-deg", type=float, default=None,
                   help="tool-axis tolerance, degrees (default 0.001, at least the machine's singular_tol_deg)")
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


def _check_bound(opt: str, v: float, key: str) -> None:
    """A tolerance option obeys the upper bound of the machine file's key it stands for (one table)."""
    from laserpose.machine.schema import UPPER_BOUNDS
    cap, why = UPPER_BOUNDS[key]
    if v > cap:
        raise InputError(f"{opt} must be at most {cap:g} ({why}), got {v!r}")


def _between(args, machine) -> tuple[str, float, float]:
    """Output mode and the tip / axis tolerances of a command (options over the machine file)."""
    import math
    out = getattr(args, "output", None) or machine.nc.output
    tols = []
    for opt, v, default, key in (
            ("--tip-tol", getattr(args, "tip_tol", None), machine.cut.tip_tol_mm, "cut.tip_tol_mm"),
            ("--axis-tol", getattr(args, "axis_tol", None), machine.cut.axis_tol_deg, "cut.axis_tol_deg")):
        if v is None:
            v = default
        elif not (math.isfinite(v) and v > 0):
            raise InputError(f"{opt} must be a finite number > 0, got {v!r}")
        else:
            _check_bound(opt, v, key)
        tols.append(float(v))
    return out, tols[0], tols[1]


def _linearise(res, args, measure: bool = False):
    """The linearisation of a result's cutting segments (SPEC 9) by the command's options."""
    from laserpose.core.linearise import linearise_result
    from laserpose.core.summary import cutting_mask
    out, tip, ax = _between(args, res.machine)
    return linearise_result(res, out, tip, ax, measure=measure, cutting=cutting_mask(res))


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


def _dialect_name(args, machine) -> str:
    return getattr(args, "dialect", None) or machine.nc.dialect


def _program(res, args, machine, lin):
    """The program's blocks (``.text()`` formats them, ``.n`` counts the motion blocks)."""
    from laserpose.nc.post import DIALECTS, NCOptions, program_blocks
    opts = NCOptions.of(machine, rapid=getattr(args, "rapid", "g1"), output=lin.output,
                        tip_tol_mm=lin.tip_tol_mm)
    return program_blocks(res, DIALECTS[_dialect_name(args, machine)], opts, lin)


def _nc_bytes(res, args, machine, lin) -> tuple:
    """The NC program's UTF-8 bytes (a uint8 array, as formatted: written and checked without a
    copy; bytes with block numbers), and its number of motion blocks."""
    from laserpose.nc.post.core import _number
    blocks = _program(res, args, machine, lin)
    text = blocks.text()
    if getattr(args, "block_numbers", False):
        from laserpose.nc.post import DIALECTS
        text = b"\n".join(_number(text.tobytes()[:-1].split(b"\n"), DIALECTS[_dialect_name(args, machine)])) + b"\n"
    return text, blocks.n


def _check_nc(data, res, out_path: str, args, lin) -> None:
    """Replay the program just written against its CL data (between the blocks too) before it
    is moved into place."""
    from laserpose.nc.checks import check_written_program
    check_written_program(data, res, out_path, _dialect_name(args, res.machine), lin.output, lin.tip_tol_mm,
                          lin.axis_tol_deg)


def cmd_optimize(args) -> int:
    from laserpose.core.compare import run_both
    from laserpose.core.program import optimize
    from laserpose.core.summary import between_summary, summarize
    from laserpose.io.files import atomic_outputs
    from laserpose.io.writers import axes_csv_writer, summary_json_bytes

    _check_outputs(args, [("--nc", args.nc), ("--axes-csv", args.axes_csv), ("--summary-json", args.summary_json),
                          ("--report", args.report)], [args.cl_file, args.machine])
    machine, cl = _load_inputs(args)
    _between(args, machine)     # bad tolerances: refused before the solve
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
    # The axes CSV (polars, outside the GIL, straight into its temporary file) is written while
    # the NC program is made and verified. The summary (numpy, 0.1 s for 1e6 points) is not: on a
    # thread it held the GIL against the writer's Python loop over the blocks and slowed that by
    # more than it took itself.
    with stage("linearising the cutting segments"):
        lin = _linearise(res, args, measure=bool(args.report))
    with atomic_outputs() as ao:
        if args.axes_csv:   # (a failed write is reported in the order of the options: --nc first)
            ao.write(args.axes_csv, axes_csv_writer(res), rank=1)
        if args.nc:
            with stage("writing and verifying the NC program"):
                data, n_blocks = _nc_bytes(res, args, machine, lin)
                ao.write(args.nc, data, rank=0)   # to its temporary file while it is verified; moved only after
                _check_nc(data, res, args.nc, args, lin)
        else:
            n_blocks = _program(res, args, machine, lin).n
        s = summarize(res)
        s.update(between_summary(lin, n_blocks))
        if args.summary_json:
            ao.write(args.summary_json, summary_json_bytes(s))
        if results is not None:
            _write_pictures(ao, results, machine, args.report, args.plots)
    for w in s["warnings"]:
        print(f"laserpose: warning: {w}", file=sys.stderr)
    print(_short_summary(s))
    return 0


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


def _write_pictures(ao, results, machine, report: str | None, plots: str | None) -> None:
    """HTML report and PNG figures, into the batch ``ao`` of the run's other outputs."""
    if report:
        from laserpose.report.html import write_report
        with stage("writing the HTML report"):
            ao.write(report, write_report(results, machine).encode("utf-8"))
    if plots:
        from laserpose.report.png import write_plots
        with stage("drawing the PNG figures"):
            write_plots(results, machine, plots, outputs=ao)


def cmd_compare(args) -> int:
    from laserpose.core.compare import compare_rows, contour_rows, run_both
    from laserpose.core.summary import summarize
    from laserpose.io.files import atomic_outputs
    _check_outputs(args, [("--report", args.report)], [args.cl_file, args.machine])
    machine, cl = _load_inputs(args)
    with stage("choosing poses (global and local)"):
        results = run_both(cl, machine, args.kinetic)
    sums = {k: (summarize(v) if not isinstance(v, str) else v) for k, v in results.items()}
    if args.report or args.plots:
        with atomic_outputs() as ao:
            _write_pictures(ao, results, machine, args.report, args.plots)
    print(f"{cl.path}: {cl.n} points, {len(cl.labels)} contour(s), machine {machine.name}, "
          f"kinetic {args.kinetic}")
    print(_fmt_table(compare_rows(sums)))
    if len(cl.labels) > 1:
        print()
        print(_fmt_table(contour_rows(sums)))
    return 0


def cmd_demo(args) -> int:
    from laserpose.core.compare import compare_rows, run_both
    from laserpose.core.demo import demo_csv_text
    from laserpose.core.summary import between_summary, summarize
    from laserpose.io.clcsv import parse_cl_csv
    from laserpose.io.files import atomic_outputs
    from laserpose.io.writers import axes_csv_bytes, summary_json_bytes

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
    _between(args, machine)
    text = demo_csv_text()
    cl_path = os.path.join(out, "demo-loop.csv")
    cl = parse_cl_csv(text, cl_path)
    with stage("choosing poses (global and local)"):
        results = run_both(cl, machine, args.kinetic)
    sums = {}
    with atomic_outputs() as ao:
        ao.folder(out)   # a folder made here goes again if the run fails or is interrupted
        ao.write(cl_path, text.encode())
        for method, res in results.items():
            if isinstance(res, str):
                continue
            lin = _linearise(res, args, measure=True)
            data, n_blocks = _nc_bytes(res, args, machine, lin)
            s = summarize(res)
            s.update(between_summary(lin, n_blocks))
            sums[method] = s
            nc_path = os.path.join(out, f"{method}.ngc")
            _check_nc(data, res, nc_path, args, lin)
            ao.write(nc_path, data)
            ao.write(os.path.join(out, f"{method}-axes.csv"), axes_csv_bytes(res))
            ao.write(os.path.join(out, f"{method}-summary.json"), summary_json_bytes(s))
        _write_pictures(ao, results, machine, report, args.plots)
    for k, v in results.items():
        if isinstance(v, str):
            sums[k] = v
    print(f"laserpose demo: a closed loop of {cl.n} CL points on a domed part "
          f"(like Wu, Deng, Hu 2013, Fig. 4), machine {machine.name}")
    if not machine.cut.allow_swings:
        print("no swing with the laser on (SPEC 9): admissible pairs, reconfigurations where needed")
    print(_fmt_table(compare_rows(sums)))
    if not machine.cut.allow_swings:
        # the paper's comparison, its model exactly: local swings where the default one reconfigures
        paper = _machine(args.machine, True)
        both = run_both(cl, paper, args.kinetic)
        print()
        print("the paper's model (--allow-swings): swings with the laser on allowed, no reconfiguration")
        print(_fmt_table(compare_rows({k: (summarize(v) if not isinstance(v, str) else v)
                                       for k, v in both.items()})))
    print(f"wrote {out}/: demo-loop.csv, report.html, and for each method: METHOD.ngc, METHOD-axes.csv, "
          "METHOD-summary.json" + (f"; figures in {args.plots}/" if args.plots else ""))
    return 0


def cmd_verify(args) -> int:
    import math

    from laserpose.nc.verify import verify_file
    machine, cl = _load_inputs(args)
    tol_deg = args.tol_deg if args.tol_deg is not None else max(0.001, machine.singular_tol_deg)
    for name, v, key in (("--tol-mm", args.tol_mm, "cut.tip_tol_mm"), ("--tol-deg", tol_deg, "cut.axis_tol_deg")):
        if math.isfinite(v):    # NaN, inf and negative values: verify_program words them
            _check_bound(name, v, key)
    output, tip_tol, axis_tol = _between(args, machine)
    rep = verify_file(args.program, cl, machine, args.tol_mm, tol_deg, dialect=args.dialect, output=output,
                      tip_tol=tip_tol, axis_tol=axis_tol)
    print(rep.format())
    rep.check()
    return 0


COMMANDS = {"optimize": cmd_optimize, "compare": cmd_compare, "demo": cmd_demo, "verify": cmd_verify}


def run(argv: list[str] | None = None) -> int:
    """Run the CLI with the signals already taken over (:func:`laserpose.cli.main`); returns the
    exit code (0 ok, 1 internal, 2 input/usage, 3 verify, 128 + N after signal N)."""
    from laserpose.io.files import Interrupted, checkpoint, interrupting_signal
    listener = None
    try:
        checkpoint()   # a signal during the imports
        args = _parser().parse_args(argv)
        listener = note_first_compile()   # after the parse: --help and usage errors import no numba
        return COMMANDS[args.command](args)
    except InputError as exc:
        print(f"laserpose: error: {exc}", file=sys.stderr)
        return 2
    except VerifyError as exc:
        print(f"laserpose: verify: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt as exc:   # Interrupted at a checkpoint, or a KeyboardInterrupt of ours
        signum = exc.signum if isinstance(exc, Interrupted) else (interrupting_signal() or signal.SIGINT)
        print(f"laserpose: interrupted ({signal.Signals(signum).name}); no output written", file=sys.stderr)
        return 128 + signum
    except Exception as exc:  # an internal failure, not the user's input
        if os.environ.get("LASERPOSE_DEBUG"):
            raise
        print(f"laserpose: internal error: {type(exc).__name__}: {exc} "
              f"(set LASERPOSE_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1
    finally:
        if listener is not None:
            forget_compile_note(listener)
