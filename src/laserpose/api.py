"""The Python API: read a CL file, load a machine, optimise the poses, write and verify NC programs.

The four calls of a CAM integration (docs/api.md has an example)::

    import laserpose
    machine = laserpose.load_machine("esamo-2545")
    cl = laserpose.read_cl("part.cls", machine, cl_frame="absolute")
    run = laserpose.optimize(cl, machine)            # method "global", kinetic "absolute"
    print(run.totals["total_energy_j"])
    run.write_nc("part.ngc")                         # verified before it is written
    run.write_axes_csv("part-axes.csv")
    report = laserpose.verify("part.ngc", cl, machine)
    assert report.ok

The ``laserpose`` command line is a thin layer over these calls: the same inputs give the same
bytes (tests/test_api.py). Nothing here changes the process: no environment variable, signal
handler, import hook or numba setting (the program's own tuning lives in
:func:`laserpose.cli.script`). Bad input raises :class:`laserpose.errors.InputError` (the CLI's exit
code 2), a program out of tolerance :class:`laserpose.errors.VerifyError` (exit 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from laserpose.errors import InputError

if TYPE_CHECKING:
    from laserpose.core.linearise import Linearisation
    from laserpose.core.model import CLData
    from laserpose.core.program import Result
    from laserpose.machine import Machine
    from laserpose.nc.verify import VerifyReport

__all__ = ["read_cl", "load_machine", "optimize", "verify", "estimate", "Optimization"]


def load_machine(spec: str = "esamo-2545", *, allow_swings: bool = False,
                 work_offset_mm: tuple[float, float, float] | None = None) -> "Machine":
    """The machine: a built-in preset or a TOML machine file (SPEC 5).

    Parameters
    ----------
    spec : str, optional
        A preset name (``laserpose.machine.PRESETS``) or the path of a TOML file;
        default ``"esamo-2545"``, the paper's machine.
    allow_swings : bool, optional
        The paper's model (SPEC 9): cutting segments may swing the head with the laser on, no
        reconfiguration. False keeps the file's ``[cut] allow_swings``.
    work_offset_mm : tuple of 3 float, optional
        Where the part frame sits in machine coordinates, mm; replaces the file's ``[work]
        offset_mm`` (SPEC 10).

    Returns
    -------
    laserpose.machine.Machine

    Raises
    ------
    InputError
        For an unknown preset, a missing or malformed file or a bad offset.
    """
    from laserpose.machine import load_machine as _load
    m = _load(spec)
    if allow_swings and not m.cut.allow_swings:
        m = m.with_changes(cut=replace(m.cut, allow_swings=True))
    if work_offset_mm is not None:
        try:
            vals = tuple(float(v) for v in work_offset_mm)
        except (TypeError, ValueError):
            vals = ()
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise InputError(f"work_offset_mm must be three finite numbers X, Y, Z in mm, got {work_offset_mm!r}")
        m = m.with_changes(work_offset_mm=vals)
    return m


def read_cl(path: str, machine: "Machine | None" = None, *, format: str | None = None, units: str | None = None,
            cl_frame: str = "mcs", arc_tol_mm: float = 0.005, feed: str = "cl") -> "CLData":
    """Read the CL points of a CSV or APT / CLSF file (SPEC 6, 10).

    Parameters
    ----------
    path : str
        The CL file.
    machine : Machine, optional
        With it, a CL feed that differs from the machine's adds a warning, and a tool axis no
        pose can reach in its frame (MSYS, CSYS) is refused.
    format : {"csv", "apt"}, optional
        Default: by the extension (.apt .aptsource .cl .cls .clsf .ncl are APT) or the content.
    units : {"mm", "inch"}, optional
        APT units, overriding the file's.
    cl_frame : {"mcs", "absolute"}, optional
        APT values under NX's MSYS: kept in the MCS (default) or mapped to the absolute frame.
    arc_tol_mm : float, optional
        Largest distance of an APT arc's chords from the arc, mm (default 0.005).
    feed : {"cl", "machine"}, optional
        ``cl`` (default): each cut at the CL data's feed (APT FEDRAT, a CSV column feed_mm_min;
        SPEC 10a); ``machine``: every cut at the machine's feed_mm_min (the paper's constant F).

    Returns
    -------
    laserpose.core.model.CLData
        Points (``xyz``, unit ``axis``), contours, source lines; ``warnings`` lists what the
        reader noticed (the CLI prints them).

    Raises
    ------
    InputError
        For a missing, unreadable or malformed file (naming file and line).
    """
    from laserpose.io.apt import AptOptions
    from laserpose.io.readers import read_cl as _read
    if format not in (None, "csv", "apt"):
        raise InputError(f"format must be csv or apt, got {format!r}")
    opts = AptOptions(units=units, cl_frame=cl_frame, arc_tol_mm=arc_tol_mm, feed=feed)
    opts.check()
    return _read(path, format, machine, opts)


def settle_between(machine: "Machine", output: str | None, tip_tol_mm: float | None, axis_tol_deg: float | None,
                   names: tuple[str, str, str] = ("output", "tip_tol_mm", "axis_tol_deg")) -> tuple[str, float, float]:
    """Output mode and the tip / axis tolerances between the CL points (SPEC 9): given values over
    the machine file's ``[nc] output``, ``[cut] tip_tol_mm`` and ``axis_tol_deg``, checked against
    the bounds of those keys. ``names`` words the messages (the CLI's option names)."""
    out = output or machine.nc.output
    if out not in ("joint", "tcp"):
        raise InputError(f"{names[0]} must be joint or tcp, got {out!r}")
    tols = []
    for name, v, default, key in ((names[1], tip_tol_mm, machine.cut.tip_tol_mm, "cut.tip_tol_mm"),
                                  (names[2], axis_tol_deg, machine.cut.axis_tol_deg, "cut.axis_tol_deg")):
        if v is None:
            v = default
        elif not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a finite number > 0, got {v!r}")
        else:
            check_bound(name, v, key)
        tols.append(float(v))
    return out, tols[0], tols[1]


def check_floor(machine: "Machine", output: str, tip: float, ax: float, given: tuple, names: tuple, cl=None) -> None:
    """The tolerances a program is written to are at least what its words' rounding can meet
    (:func:`laserpose.machine.schema.check_tolerance_floor`); ``given``: whether each was given (else
    the machine file's key is named). (``cl``: unused; a bound from the CL path's fastest turn of the
    axis refused a real NX file at the default 0.05 deg.)"""
    from laserpose.machine.schema import check_tolerance_floor
    src = machine.source or machine.name
    keys = tuple(None if g else k for g, k in zip(given, ("cut.tip_tol_mm", "cut.axis_tol_deg")))
    check_tolerance_floor(tip, ax, machine.l1_mm, machine.l2_mm, output, machine.name,
                          tuple(n if g else k.split(".")[1] for g, n, k in zip(given, names, ("cut.tip_tol_mm",
                                                                                                "cut.axis_tol_deg"))),
                          tuple(None if k is None else src for k in keys), keys)


def check_bound(name: str, v: float, key: str) -> None:
    """A tolerance obeys the upper bound of the machine file's key it stands for (one table)."""
    from laserpose.machine.schema import UPPER_BOUNDS
    cap, why = UPPER_BOUNDS[key]
    if v > cap:
        raise InputError(f"{name} must be at most {cap:g} ({why}), got {v!r}")


@dataclass
class Optimization:
    """The poses of one program by one method, and how it is written (what :func:`optimize` returns).

    Attributes
    ----------
    result : laserpose.core.program.Result
        Poses and energies per CL point (``X Y Z`` mm, ``B C`` degrees, ``energy`` J, ``time`` s).
    output : {"joint", "tcp"}
        The NC program's X Y Z words: the pivot, or the tool tip for tool-centre-point control.
    tip_tol_mm, axis_tol_deg : float
        Tolerances between the CL points (SPEC 9).
    dialect : str
        The NC program's controller dialect.
    rapid : {"g1", "g0"}
        Rapid moves as G1 at the rapid feed, or G0.
    block_numbers : bool
        Whether the blocks are numbered N10, N20, ...
    measure : bool
        Whether every block's deviation is sampled (the report's numbers; else blocks far inside
        both tolerances report an analytic bound).
    """

    result: "Result"
    output: str
    tip_tol_mm: float
    axis_tol_deg: float
    dialect: str
    rapid: str = "g1"
    block_numbers: bool = False
    measure: bool = False
    _lin: "Linearisation | None" = field(default=None, repr=False)
    _blocks: object = field(default=None, repr=False)
    _nc: object = field(default=None, repr=False)
    _summary: dict | None = field(default=None, repr=False)
    _final: tuple | None = field(default=None, repr=False)

    @property
    def machine(self) -> "Machine":
        return self.result.machine

    @property
    def linearisation(self) -> "Linearisation":
        """How the cutting segments are written: blocks inserted between the CL points (SPEC 9)."""
        if self._lin is None:
            from laserpose.core.linearise import linearise_result
            from laserpose.core.summary import cutting_mask
            res = self.result
            from laserpose.machine.schema import rounding_axis_deg, rounding_tip_mm
            m = res.machine
            # to the tolerances less what the rounding of the written words can add (docs/choices.md),
            # reported with the tolerances themselves
            r_tip = rounding_tip_mm(m.l1_mm, m.l2_mm, self.output)
            lin = linearise_result(res, self.output, self.tip_tol_mm - r_tip, self.axis_tol_deg - rounding_axis_deg(),
                                   measure=self.measure, cutting=cutting_mask(res))
            self._lin = replace(lin, tip_tol_mm=self.tip_tol_mm, axis_tol_deg=self.axis_tol_deg)
        return self._lin

    @property
    def poses(self) -> dict:
        """Per CL point, input order: ``x_mm y_mm z_mm`` (pivot), ``b_deg c_deg``, ``energy_j``,
        ``segment_time_s``, and ``contour`` (numpy arrays; the axes CSV's columns)."""
        r = self.result
        return {"contour": r.cl.contour, "x_mm": r.X, "y_mm": r.Y, "z_mm": r.Z, "b_deg": r.B, "c_deg": r.C,
                "energy_j": r.energy, "segment_time_s": r.time}

    def _program(self):
        if self._blocks is None:
            from laserpose.nc.post import DIALECTS, NCOptions, program_blocks
            lin = self.linearisation
            opts = NCOptions.of(self.machine, rapid=self.rapid, output=lin.output, tip_tol_mm=lin.tip_tol_mm)
            self._blocks = program_blocks(self.result, DIALECTS[self.dialect], opts, lin)
        return self._blocks

    def _base_summary(self) -> dict:
        if self._summary is None:
            from laserpose.core.summary import between_summary, summarize
            s = summarize(self.result)
            s.update(between_summary(self.linearisation, self._program().n))
            self._summary = s
        return self._summary

    @property
    def summary(self) -> dict:
        """The summary JSON's content (SPEC 6, 9 and 11): totals, per contour, warnings, blocks, and
        the ``controller`` block (the program on the machine's planner model)."""
        s = dict(self._base_summary())
        s["controller"] = self.controller
        return s

    @property
    def controller(self) -> dict:
        """The program on the controller (SPEC 11): time, laser-on time, energy, the planned
        motion's deviations, and ``exact_stops``, the blocks that stop at both ends because the
        blended motion would leave the cut there (:meth:`nc_program` writes them)."""
        return self._nc_final()[2]

    def _nc_final(self, path: str = "<program>"):
        if self._final is None:
            data = self.nc_unchecked()
            prog = self.check_nc(data, path)
            self._final = keep_to_path(self, data, prog, path)
        return self._final

    @property
    def totals(self) -> dict:
        """The program's totals: ``total_energy_j``, ``friction_energy_j``, ``kinetic_energy_j``,
        ``cycle_time_s``, ``points``, ``swings``, ``reconfigurations``, ``blocks``."""
        s = self._base_summary()
        keys = ("points", "total_energy_j", "friction_energy_j", "kinetic_energy_j", "cycle_time_s", "swings",
                "reconfigurations", "blocks", "inserted_blocks", "max_step_b_deg", "max_step_c_deg")
        return {k: s[k] for k in keys if k in s}

    @property
    def warnings(self) -> list[str]:
        """What the summary warns of (the CLI prints each on stderr)."""
        return list(self._base_summary()["warnings"])

    def nc_unchecked(self):
        """The NC program's UTF-8 text as a uint8 array (bytes with block numbers), not yet verified."""
        if self._nc is None:
            text = self._program().text()
            if self.block_numbers:
                from laserpose.nc.post import DIALECTS
                from laserpose.nc.post.core import _number
                text = b"\n".join(_number(text.tobytes()[:-1].split(b"\n"), DIALECTS[self.dialect])) + b"\n"
            self._nc = text
        return self._nc

    def check_nc(self, data, path: str = "<program>"):
        """Replay the program ``data`` against the CL points (between the blocks too); returns the
        parsed program.

        Raises
        ------
        VerifyError
            Where it does not reproduce them (an internal fault).
        """
        from laserpose.nc.checks import check_written_program
        lin = self.linearisation
        return check_written_program(data, self.result, path, self.dialect, lin.output, lin.tip_tol_mm,
                                     lin.axis_tol_deg)

    def nc_final(self, path: str = "<program>"):
        """The NC program as written (a uint8 array): verified against the CL points, planned on
        the controller, with exact stops where the blended motion would leave the cut (SPEC 11)."""
        return self._nc_final(path)[0]

    def nc_program(self) -> bytes:
        """The NC program (UTF-8 bytes): :meth:`nc_final`."""
        return bytes(self.nc_final())

    def write_nc(self, path: str) -> None:
        """Write the NC program to ``path``, verified first; the file appears only complete."""
        from laserpose.io.files import atomic_outputs
        data = self.nc_final(path)
        with atomic_outputs() as ao:
            ao.write(path, data)

    def axes_csv(self) -> bytes:
        """The axes CSV (SPEC 6): one row a CL point, input order."""
        from laserpose.io.writers import axes_csv_bytes
        return axes_csv_bytes(self.result)

    def write_axes_csv(self, path: str) -> None:
        """Write the axes CSV to ``path`` (streamed; the file appears only complete)."""
        from laserpose.io.files import atomic_outputs
        from laserpose.io.writers import axes_csv_writer
        with atomic_outputs() as ao:
            ao.write(path, axes_csv_writer(self.result))

    def summary_json(self) -> bytes:
        """The summary as the CLI's ``--summary-json`` writes it."""
        from laserpose.io.writers import summary_json_bytes
        return summary_json_bytes(self.summary)


def optimize(cl: "CLData", machine: "Machine", method: str = "global", kinetic: str = "absolute", *,
             output: str | None = None, tip_tol_mm: float | None = None, axis_tol_deg: float | None = None,
             dialect: str | None = None, rapid: str = "g1", block_numbers: bool = False,
             measure: bool = False, keep_candidates: bool = True) -> Optimization:
    """Minimum-energy B/C poses of a program (SPEC 3-9), ready to be written as an NC program.

    Parameters
    ----------
    cl : CLData
        From :func:`read_cl`.
    machine : Machine
        From :func:`load_machine`.
    method : {"global", "local"}, optional
        The paper's global DP (default) or its local, greedy method (SPEC 4).
    kinetic : {"absolute", "positive", "signed"}, optional
        Cost of kinetic-energy changes (eq 16; default ``absolute``).
    output : {"joint", "tcp"}, optional
        The program's X Y Z words (default: the machine's ``[nc] output``).
    tip_tol_mm, axis_tol_deg : float, optional
        Tolerances between the CL points (default: the machine's ``[cut]`` keys).
    dialect : str, optional
        Controller dialect (``laserpose.machine.DIALECTS``; default the machine's ``[nc] dialect``).
    rapid : {"g1", "g0"}, optional
        Rapid moves as G1 at the rapid feed (default) or G0.
    block_numbers : bool, optional
        Number the blocks N10, N20, ...
    measure : bool, optional
        Sample every block's deviation (slower; the summary's deviations are then measured).
    keep_candidates : bool, optional
        False lets go of every candidate pose once the choice is made (saves memory on large
        programs; the HTML report needs them).

    Returns
    -------
    Optimization
        ``totals``, ``poses``, ``summary``, ``nc_program()``, ``write_nc()``, ``axes_csv()``,
        ``write_axes_csv()``.

    Raises
    ------
    InputError
        For unreachable points, no feasible sequence, or a bad option.
    """
    from laserpose.core.model import KINETIC_MODES, METHODS
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if kinetic not in KINETIC_MODES:
        raise InputError(f"kinetic must be one of {', '.join(KINETIC_MODES)}, got {kinetic!r}")
    opt = prepare(machine, output, tip_tol_mm, axis_tol_deg, dialect, rapid, block_numbers, cl=cl)
    from laserpose.core.program import optimize as _optimize
    res = _optimize(cl, machine, method, kinetic)
    if not keep_candidates:
        res.release_candidates()
    return opt(res, measure=measure)


def prepare(machine: "Machine", output: str | None = None, tip_tol_mm: float | None = None,
            axis_tol_deg: float | None = None, dialect: str | None = None, rapid: str = "g1",
            block_numbers: bool = False, names: tuple[str, str, str] = ("output", "tip_tol_mm", "axis_tol_deg"),
            cl=None):
    """Check how a program is to be written before the poses are chosen (the tolerances against
    what the written words can meet, on the CL data ``cl`` where given); returns a function of a
    :class:`~laserpose.core.program.Result` (and ``measure``) giving its :class:`Optimization`,
    one per result: its program is verified and planned once, for the outputs, the summary and the
    report alike (a measured one serves where none is asked: measuring changes no block)."""
    from laserpose.machine import DIALECTS
    out, tip, ax = settle_between(machine, output, tip_tol_mm, axis_tol_deg, names)
    check_floor(machine, out, tip, ax, (tip_tol_mm is not None, axis_tol_deg is not None), names[1:], cl)
    dia = dialect or machine.nc.dialect
    if dia not in DIALECTS:
        raise InputError(f"dialect must be one of {', '.join(DIALECTS)}, got {dia!r}")
    if rapid not in ("g1", "g0"):
        raise InputError(f"rapid must be g1 or g0, got {rapid!r}")
    made: dict = {}

    def written(res, measure=False):
        hit = made.get(id(res))
        if hit is not None and hit[0] is res and (hit[1].measure or not measure):
            return hit[1]
        opt = Optimization(res, out, tip, ax, dia, rapid, bool(block_numbers), measure)
        made[id(res)] = (res, opt)
        return opt
    return written


def _insert_lines(data, before: dict):
    """The program bytes with ``before[L]`` (lines) inserted before its line L (1-based)."""
    import numpy as np
    buf = data if isinstance(data, np.ndarray) else np.frombuffer(bytes(data), np.uint8)
    nl = np.flatnonzero(buf == 10)
    parts, at = [], 0
    for line in sorted(before):
        start = 0 if line <= 1 else int(nl[line - 2]) + 1
        parts.append(buf[at:start].tobytes())
        parts.append("".join(x + "\n" for x in before[line]).encode())
        at = start
    parts.append(buf[at:].tobytes())
    return np.frombuffer(b"".join(parts), np.uint8)


def keep_to_path(opt: Optimization, data, prog, path: str):
    """SPEC 11: plan a written program on the machine's planner model; where the planned motion,
    laser on, leaves the tip bound (``tip_tol + blend_tol``) or the axis bound (``2 axis_tol``)
    while a block runs, both joins of that block become exact stops (the dialect's ``exact_stop``
    before the block before it, its path tolerance again after it), and the program is planned
    again (at most three rounds; docs/choices.md says what the stops cost).

    Returns the program's bytes (uint8), its parse and the controller block.
    """
    import numpy as np

    from laserpose.nc.planner import plan, plan_on_path
    from laserpose.nc.post import DIALECTS
    machine, lin, kinetic = opt.machine, opt.linearisation, opt.result.mode
    dialect = DIALECTS[opt.dialect]
    tip_bound, axis_bound = lin.tip_tol_mm + machine.blend_tol_mm, 2.0 * lin.axis_tol_deg
    whole = plan(prog, machine, kinetic=kinetic)
    if dialect.exact_stop is None:
        c = whole.summary()
        c["path_check"] = (f"not done: the planner model is LinuxCNC's, the program's dialect {opt.dialect} "
                           "blends by its controller's own rules")
        c["exact_stops"] = []
        return data, prog, c
    original, lines0, stops = data, prog.line, set()
    known: dict = {}   # the stretches of one round that the next one's stops leave as they were
    for attempt in range(4):
        p, dev, bt, ba = plan_on_path(prog, machine, opt.result.cl, lin.output, kinetic=kinetic, known=known)
        # where a blend leaves the path (a block's own path is SPEC 9's, checked before)
        bad = np.flatnonzero(((bt > tip_bound) | (ba > axis_bound)) & p.blended())
        if len(bad) == 0 or dialect.exact_stop is None or attempt == 3:
            break
        # motion-block ordinals (stable under inserted lines): each such block and the one before
        ords = np.searchsorted(prog.line, p.inp.line[bad])
        new = set(ords.tolist()) | set((ords - 1)[ords > 0].tolist())
        if new <= stops:
            break
        stops |= new
        runs = sorted(stops)
        before: dict[int, list[str]] = {}
        first = runs[0]
        for q, k in enumerate(runs):
            if q + 1 < len(runs) and runs[q + 1] == k + 1:
                continue
            before.setdefault(int(lines0[first]), []).append(dialect.exact_stop)
            if k + 1 < len(lines0):
                before.setdefault(int(lines0[k + 1]), []).append(dialect.path_tolerance(machine.blend_tol_mm))
            if q + 1 < len(runs):
                first = runs[q + 1]
        data = _insert_lines(original, before)
        prog = opt.check_nc(data, path)
    c = p.summary(dev)
    c["exact_stops"] = [int(prog.line[k]) for k in sorted(stops)]
    if len(bad):
        c["warning"] = (f"the planned motion leaves the path at {len(bad)} block(s) even with exact stops "
                        f"(tip {dev['max_tip_deviation_mm']:.4f} mm at line {dev['max_tip_deviation_line']}, axis "
                        f"{dev['max_axis_deviation_deg']:.4f} deg at line {dev['max_axis_deviation_line']})")
    return data, prog, c


def estimate(program: str, machine: "Machine", cl: "CLData | None" = None, *, output: str | None = None,
             dialect: str = "auto", kinetic: str = "absolute") -> dict:
    """A program's time, energy and path on the controller (SPEC 11; ``laserpose estimate``).

    Parameters
    ----------
    program : str
        Path of an NC program the parser reads (laserpose's or another's).
    machine : Machine
        Its ``[axes]`` limits and ``[controller]`` planner.
    cl : CLData, optional
        The CL data the program cuts: then also the planned motion's deviations from it. With the
        machine's ``[cut] cone_deg`` above 0 (``--cone``, SPEC 12) the deviations are from the tool
        axes the blocks reach at the CL points (:func:`laserpose.nc.verify.reached_axes`, as
        ``verify --cone`` measures), so the beam's tilt within the cone is no deviation.
    output : {"joint", "tcp"}, optional
        What the program's X Y Z are (default the machine's ``[nc] output``).
    dialect : {"auto", "linuxcnc", "iso", "sinumerik"}, optional
        How to read dwell words.
    kinetic : {"absolute", "positive", "signed"}, optional

    Returns
    -------
    dict
        The controller block: ``planner``, ``time_s``, ``laser_on_s``, ``energy_j``,
        ``programmed_time_s``, ``standstill_s``, ``contours``, ``lost`` (the 10 blocks that lose the
        most time) and, with ``cl``, ``max_tip_deviation_mm``, ``max_axis_deviation_deg`` and their
        lines; plus ``blocks``, the number of motion blocks.

    Raises
    ------
    InputError
        For a missing or malformed program.
    """
    from laserpose.nc.parser import read_nc, tcp_lines
    from laserpose.nc.planner import plan, plan_on_path
    prog = read_nc(program, dialect=dialect, laser_on=machine.nc.laser_on, laser_off=machine.nc.laser_off,
                   tcp_lines=tcp_lines(machine.nc))
    if cl is None:
        c = plan(prog, machine, kinetic=kinetic).summary()
    else:
        output = output or machine.nc.output
        if machine.cut.cone_deg > 0:
            # SPEC 12: the beam may tilt within the cone; the tool axes the blocks reach are the
            # reference between the points, as verify --cone measures the planner against them
            from laserpose.nc.verify import reached_axes
            cl = replace(cl, axis=reached_axes(prog, cl, machine, machine.cut.cone_deg, output=output)[0])
        p, dev, _, _ = plan_on_path(prog, machine, cl, output, kinetic=kinetic)
        c = p.summary(dev)
    c["blocks"] = int(len(prog.line))
    return c


def verify(program: str, cl: "CLData", machine: "Machine", *, tol_mm: float = 0.001, tol_deg: float | None = None,
           dialect: str | None = None, output: str | None = None, tip_tol_mm: float | None = None,
           axis_tol_deg: float | None = None) -> "VerifyReport":
    """Replay an NC program file against its CL data (what ``laserpose verify`` runs).

    Parameters
    ----------
    program : str
        Path of the NC program.
    cl : CLData
        Its CL data (:func:`read_cl`).
    machine : Machine
        The machine (:func:`load_machine`); its ``[nc]`` laser codes read the program.
    tol_mm : float, optional
        Tip tolerance at the CL points, mm (default 0.001).
    tol_deg : float, optional
        Tool-axis tolerance, degrees (default 0.001; a block at a singular CL axis may be off it by
        the machine's ``singular_tol_deg``).
    dialect : {"auto", "linuxcnc", "iso", "sinumerik"}, optional
        Default: as the program's text shows, else the machine's.
    output, tip_tol_mm, axis_tol_deg : optional
        The program's mode and the tolerances between the CL points it was written to (default:
        the machine's).

    Returns
    -------
    laserpose.nc.verify.VerifyReport
        ``ok``, ``problems``, ``max_tip_mm``, ``max_axis_deg``, ``format()``; ``check()`` raises
        :class:`~laserpose.errors.VerifyError` when not ``ok``.

    Raises
    ------
    InputError
        For a missing or malformed program or a bad tolerance.
    """
    return _verify(program, cl, machine, tol_mm, tol_deg, dialect, output, tip_tol_mm, axis_tol_deg,
                   ("output", "tol_mm", "tol_deg", "tip_tol_mm", "axis_tol_deg"))


def _verify(program, cl, machine, tol_mm, tol_deg, dialect, output, tip_tol_mm, axis_tol_deg, names):
    from laserpose.nc.verify import verify_file
    if tol_deg is None:
        tol_deg = 0.001
    for name, v, key in ((names[1], tol_mm, "cut.tip_tol_mm"), (names[2], tol_deg, "cut.axis_tol_deg")):
        if math.isfinite(v):    # NaN, inf and negative values: verify_program words them
            check_bound(name, v, key)
    out, tip, ax = settle_between(machine, output, tip_tol_mm, axis_tol_deg, (names[0],) + tuple(names[3:]))
    rep = verify_file(program, cl, machine, tol_mm, tol_deg, dialect=dialect, output=out, tip_tol=tip, axis_tol=ax)
    if rep.ok and _program_dialect(program, dialect, machine) == "linuxcnc":
        # the planner model is LinuxCNC's: it judges LinuxCNC programs (an ISO or Sinumerik program
        # runs on another controller, with its own blending words)
        # with the cone (SPEC 12) the tool axes the blocks reach are the reference between the points
        ref = getattr(rep, "reference_axis", None)
        _verify_planned(rep, program, cl if ref is None else replace(cl, axis=ref), machine, dialect, out, tip, ax)
    return rep


def _program_dialect(program: str, dialect: str | None, machine) -> str:
    """The dialect a program is read in: the given one, else what its text shows, else the machine's."""
    if dialect not in (None, "auto"):
        return dialect
    from laserpose.io.files import read_text_file
    from laserpose.nc.verify import detect_dialect
    return detect_dialect(read_text_file(program, what="NC program")[:65536], program) or machine.nc.dialect


def _verify_planned(rep, program, cl, machine, dialect, output, tip_tol, axis_tol) -> None:
    """SPEC 11: the blended motion on the controller's planner keeps to the path, laser on (tip
    within ``tip_tol + blend_tol``, axis within ``2 axis_tol``) at every block that blends with a
    neighbour; else a problem naming the block's line. (A block that stops at both ends moves on its
    own path, which SPEC 9's check of the blocks judged.) The report's ``planned`` holds the
    controller block."""
    import numpy as np

    from laserpose.nc.parser import read_nc, tcp_lines
    from laserpose.nc.planner import plan_on_path
    prog = read_nc(program, dialect=dialect or "auto", laser_on=machine.nc.laser_on,
                   laser_off=machine.nc.laser_off, tcp_lines=tcp_lines(machine.nc))
    p, dev, bt, ba = plan_on_path(prog, machine, cl, output)
    rep.planned = p.summary(dev)
    rep.planned["tip_bound_mm"] = tip_tol + machine.blend_tol_mm
    rep.planned["axis_bound_deg"] = 2.0 * axis_tol
    blended = p.blended()
    for what, arr, bound, unit in (("tip", bt, rep.planned["tip_bound_mm"], "mm"),
                                   ("tool axis", ba, rep.planned["axis_bound_deg"], "deg")):
        bad = (arr > bound) & blended
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            rep.ok = False
            rep.problems.append(f"line {int(p.inp.line[k])}: the blended motion on the controller leaves the path "
                                f"there: {what} {arr[k]:.6g} {unit} off, more than {bound:g} {unit} (SPEC 11; "
                                f"{int(bad.sum())} block(s) in all)")
            return
