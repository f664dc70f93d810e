"""``laserpose verify``: replay an NC program against its CL data (SPEC 2, 3, 6, 8).

Every motion block's end pose goes through forward kinematics (eq 5, 6,
:func:`laserpose.core.kinematics.forward`); the tip and tool axis are compared with
the CL point the block should reach, every pose is checked against the
machine limits, the laser state against the contours, and each block is
timed as a controller would run it.

:func:`verify_program` runs three steps: the replay (:func:`laserpose.nc.replay.replay_program`,
one kernel: kinematics, times, limits, laser, and the matching of blocks to CL points with the
rules of :mod:`laserpose.nc.matching`), the report (:mod:`laserpose.nc.verify_report`: the
kernel's flags worded, concern by concern) and the checks of the modal state
(:mod:`laserpose.nc.modal`).

Matching blocks to CL points
----------------------------
Blocks are matched in order: the first (normally the ``G0`` to point 0) to CL point 0, each
later one to the next CL point. A CL point identical to the one before it (all six values) may
have no block (SPEC 6 writes none): a block that fits the point after the repeats as well as the
repeat (or only that point) goes to the point after them. A laser-off block that fits no CL point
may be one of the moves SPEC 8 writes (:func:`laser_off_moves`: the retract along the tool axis of
a contour's last point, the approach along that of its first, ``retract_mm`` long); it then matches
no CL point. A laser-off block that is none of them, where the next block goes on as it should
have, is a detour (reported). Comments count for nothing. Blocks left over when the CL points are
used up, and CL points (other than repeats) left without a block, are problems.

Between the blocks (SPEC 9)
---------------------------
A laser-on block inside a contour whose end is not the next CL point p (within the point
tolerances) but lies on the chord from p-1 to p (within the tip tolerance) is an *inner* block of
segment p (``match`` -3 - p): it must come after the block before it on that chord and its tool
axis must be a(u) there. Every laser-on block is checked between its ends against its segment:
the tip within ``tip_tol`` of the chord and the axis within ``axis_tol`` of a(u), sampled at
v = k/64 with 5 % slack (an analytic bound from the B, C changes skips the sampling where it
proves the block within). X Y Z words are the tip in ``tcp`` mode, the pivot in ``joint`` mode;
B and C words are NC values (direction x model angle).

Laser
-----
A block matched to CL point p arrives from point p-1 (a skipped repeat is
the same point). It is a cutting block when p-1 and p belong to the same
contour (contour >= 0): the laser must be on. Every other block -- the first
one, moves between contours or through via points, retract and approach
blocks -- must have the laser off.

Block times
-----------
* ``G1`` in ``G93``: ``60 / F`` s.
* ``G1`` in ``G94`` (LinuxCNC's rule): the X/Y/Z distance / F when X, Y or Z
  moves (F in mm/min, or inch/min under ``G20``), else the rotary distance
  ``sqrt(dB^2 + dC^2)`` (degrees) / F (deg/min); 0 if nothing moves.
* ``G0``: ``L / F_rapid`` with L the eq-12 length of the move (tip path in m
  from forward kinematics, plus ``k_dl`` times the B/C change in rad) and
  ``F_rapid = machine.rapid_si`` (m/s).
* The first block starts from an unknown position: a ``G93`` ``G1`` takes its
  ``60 / F``, anything else is not timed (0).
Dwell (``G4``) is reported apart (:attr:`VerifyReport.dwell_time_s`), as the
summary JSON does (SPEC 8).

What the machine will do (issue 13)
-----------------------------------
Each cutting segment's blocks together must take the model's t_s (eq 12 over the CL segment with
the program's B/C changes, at ``feed_mm_min``), each laser-off block its own eq-12 time at
``rapid_mm_min`` (tip path by forward kinematics), within ``TIME_REL`` plus the rounding of the F,
X/Y/Z and B/C words; no ``G0`` with the laser on; no dwell with the laser on but the pierce dwell
(between the laser-on code and the contour's first move).
"""

from __future__ import annotations

import math
import re
from functools import partial

import numpy as np

from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.machine import Machine
from laserpose.nc.matching import (  # noqa: F401  (_dev, LaserOffMove, ...: the verifier's names too)
    ANG_ROUND_RAD, _BETWEEN, BETWEEN_SLACK, _CHORD, _CUT_OFF, _dev, F_ROUND, laser_off_moves, LaserOffMove, _LIMIT,
    _LIMIT_SHIFT, MARKER, _MOVE_ON, _OFF, _ORDER, _pair_blocks, POS_ROUND_MM, _RAPID_ON, SLACK, _STRAY, _SWING,
    _TIME, TIME_REL, _UNKNOWN,
)
from laserpose.nc.parser import NCProgram, parse_nc, tcp_lines
from laserpose.nc.replay import _replay_kernel, replay_program  # noqa: F401  (_replay_kernel)
from laserpose.nc.verify_report import (  # noqa: F401  (MAX_LISTED)
    MAX_LISTED, _Problems, VerifyReport, cl_where, report_inadmissible, report_laser, report_limits, report_machine_run,
    report_matching,
)


def _dwells_in_cuts(nc: NCProgram, machine: Machine) -> np.ndarray:
    """NC lines of dwells with the laser on that are no pierce dwell: a motion block came after
    the laser was switched on."""
    dl = np.asarray(nc.dwell_line, np.int64)
    if dl.size == 0:
        return dl
    from laserpose.nc.parser import m_code_number
    on, off = m_code_number(machine.nc.laser_on), m_code_number(machine.nc.laser_off)
    ml, mc = np.asarray(nc.m_line, np.int64), np.asarray(nc.m_code, np.int64)
    sel = (mc == on) | (mc == off)
    ml, mc = ml[sel], mc[sel]
    bl = np.asarray(nc.line, np.int64)
    if ml.size == 0 or bl.size == 0:
        return np.zeros(0, np.int64)
    k = np.searchsorted(ml, dl, side="right") - 1      # the laser code in force at each dwell
    lit = (k >= 0) & (mc[np.maximum(k, 0)] == on)
    switched = np.where(k >= 0, ml[np.maximum(k, 0)], 0)
    j = np.searchsorted(bl, dl, side="left") - 1       # the last motion block before the dwell
    moved = (j >= 0) & (bl[np.maximum(j, 0)] > switched)
    return dl[lit & moved]


def _check_tolerances(tol_mm, tol_deg, machine: Machine):
    for name, v in (("--tol-mm", tol_mm), ("--tol-deg", tol_deg)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise InputError(f"{name} must be a number, got {v!r}")
        if not math.isfinite(v) or v < 0:
            raise InputError(f"{name} must be a finite number >= 0, got {v!r}")


def point_tolerances(cl: CLData, machine: Machine, tol_deg: float) -> np.ndarray:
    """Tool-axis tolerance (deg) of a block at each CL point: ``tol_deg``, and at a singular CL
    axis (polar angle at most ``singular_tol_deg``, SPEC 2) at least ``singular_tol_deg``, the
    most its pose's axis (B = 0) may differ from it. Every other pose reproduces its CL axis to
    rounding: a looser tolerance there would let an inner block of a segment that turns the axis
    about a standing tip pass for the segment's end."""
    a = np.asarray(cl.axis, float).reshape(-1, 3)
    singular = np.arctan2(np.hypot(a[:, 0], a[:, 1]), a[:, 2]) <= math.radians(machine.singular_tol_deg)
    return np.where(singular, max(tol_deg, machine.singular_tol_deg), tol_deg)


def verify_program(nc: NCProgram, cl: CLData, machine: Machine, tol_mm: float = 0.001,
                   tol_deg: float = 0.001, output: str | None = None, tip_tol: float | None = None,
                   axis_tol: float | None = None, allow_swings: bool = True,
                   cone_deg: float = 0.0) -> VerifyReport:
    """Replay an NC program against CL data and a machine.

    Parameters
    ----------
    nc : NCProgram
        The parsed program (:func:`laserpose.nc.parser.parse_nc`).
    cl : CLData
        The CL points the program should reach, in order.
    machine : Machine
        Head offsets L1, L2, limits, rapid feed, k_dl and the laser codes
        (``machine.nc.laser_on``/``laser_off``; the program's laser state is
        recomputed with them).
    tol_mm : float, optional
        Largest tip deviation allowed, mm (default 0.001).
    tol_deg : float, optional
        Largest tool-axis deviation allowed, degrees (default 0.001); at a
        singular CL axis at least ``machine.singular_tol_deg`` (:func:`point_tolerances`).
    output : str, optional
        ``joint`` (X Y Z words are the pivot) or ``tcp`` (the tip); default the machine's.
    tip_tol, axis_tol : float, optional
        Between the ends of every laser-on block (SPEC 9, v = k/64, 5 % slack): the tip within
        ``tip_tol`` mm of its CL segment's chord, the axis within ``axis_tol`` degrees of a(u).
        Both None (the default here): block ends only, as before SPEC 9 (the CLI's ``verify`` and the
        check of written programs pass the machine's ``[cut]`` tolerances). A laser-on block whose end is no CL point must lie on the
        chord of the segment into the next one (within ``tip_tol``), after the block before it.
    allow_swings : bool, optional
        A block out of tolerance between its ends whose pair is not admissible (the tracked pose at
        its end is not its end pose: a swing) is checked at its ends only (counted in
        ``swings``). Default True until the methods use admissible pairs only (issue 11).
    cone_deg : float, optional
        SPEC 12: the beam may tilt within this cone of the CL axes (:func:`_verify_cone`).

    Returns
    -------
    VerifyReport

    Raises
    ------
    InputError
        For a tolerance that is not a finite number >= 0, or laser codes that are no M codes.
    """
    _check_tolerances(tol_mm, tol_deg, machine)
    if cone_deg > 0:
        return _verify_cone(nc, cl, machine, float(tol_mm), float(tol_deg), output, tip_tol, axis_tol, allow_swings,
                            float(cone_deg))
    tol_mm, tol_deg = float(tol_mm), float(tol_deg)
    output = output or machine.nc.output
    between_check = tip_tol is not None or axis_tol is not None
    tip_tol = machine.cut.tip_tol_mm if tip_tol is None else float(tip_tol)
    axis_tol = machine.cut.axis_tol_deg if axis_tol is None else float(axis_tol)
    r = replay_program(nc, cl, machine, output, tol_mm, tol_deg, point_tolerances(cl, machine, tol_deg) + SLACK,
                       tip_tol, axis_tol, allow_swings, between_check)

    # The report: each concern's problems in turn (their order breaks ties on a line).
    probs = _Problems()
    n_needed = report_matching(probs, r, cl, tol_mm, tol_deg, tip_tol, axis_tol)
    out_blocks = report_limits(probs, r, machine, output)
    laser_wrong = report_laser(probs, r, cl, machine)
    report_machine_run(probs, r, nc, cl, machine, _dwells_in_cuts(nc, machine))
    if not machine.cut.allow_swings:
        bad, bad_from = _inadmissible(r.pose, r.match, r.laser, r.flags, r.contour, cl, machine,
                                      max(tol_deg, machine.singular_tol_deg))
        report_inadmissible(probs, r, bad, bad_from)

    # What the controller does with the program's modal state (issue 23, nc/modal.py)
    from laserpose.nc import modal
    modal.check_tcp(nc, machine, output, probs)
    modal.check_g64(nc, tip_tol, probs)
    modal.check_m_codes(nc, machine, probs)
    modal.check_laser(nc, machine, probs)
    modal.check_dwells(nc, probs)
    modal.check_retracts(nc, cl, machine, output, r.match, tol_mm, probs, partial(cl_where, cl))

    problems = probs.sorted()
    return VerifyReport(
        ok=not problems, problems=problems, max_tip_mm=float(r.max_tip), max_axis_deg=float(r.max_axis),
        block_times=r.times, total_time_s=float(r.times.sum()), n_blocks=nc.n_blocks, n_points=cl.n,
        n_needed=n_needed, match=r.match, tip_mm=r.tip_dev, axis_deg=r.axis_dev,
        out_of_limits=out_blocks, laser_wrong=laser_wrong,
        dwell_time_s=nc.dwell_time_s, model_times=r.model_times, tol_mm=tol_mm, tol_deg=tol_deg, program=nc.path,
        cl_path=cl.path, machine=machine.name, between_tip_mm=r.between[:, 0], between_axis_deg=r.between[:, 1],
        swings=int(r.n_swing), output=output, tip_tol=tip_tol, axis_tol=axis_tol)


def _inadmissible(pose, match, laser, flags, contour, cl: CLData, machine: Machine, tol_deg: float):
    """Laser-on cutting blocks (matched to CL point p from p-1, both of one contour, arriving from
    the pose at p-1: the block before, or the one before the segment's inner blocks) whose pose pair
    is not admissible (SPEC 9), the tracked end within ``tol_deg`` of the written one (its angles
    are rounded): ``(blocks, the blocks their pairs start from)``."""
    from laserpose.core.admissible import block_admissible
    b, s, p = _pair_blocks(laser, match, flags, contour, _UNKNOWN)
    if b.size == 0:
        return b, s
    lim = np.array([v for pair in machine.part_limits for v in pair], float)   # NC words: part frame
    rad = np.radians
    ok = block_admissible(np.ascontiguousarray(cl.axis, float), np.ascontiguousarray(cl.xyz, float), p, b, s, pose,
                          int(machine.b_direction), int(machine.c_direction), math.radians(tol_deg),
                          math.radians(machine.singular_tol_deg), float(machine.l1_mm), float(machine.l2_mm), lim,
                          rad(np.array(machine.model_b_deg, float)), rad(np.array(machine.model_c_deg, float)))
    return b[~ok], s[~ok]


def verify_file(program_path: str, cl: CLData, machine: Machine, tol_mm: float = 0.001,
                tol_deg: float = 0.001, dialect: str | None = None, output: str | None = None,
                tip_tol: float | None = None, axis_tol: float | None = None,
                allow_swings: bool = True) -> VerifyReport:
    """Read an NC file and verify it (what ``laserpose verify PROGRAM CL_FILE`` runs).

    Parameters
    ----------
    program_path : str
        The NC program.
    cl : CLData
        The CL data (read by the caller, e.g. :func:`laserpose.io.readers.read_cl`).
    machine : Machine
        The machine; its ``[nc]`` dialect and laser codes are used to read the
        program.
    tol_mm, tol_deg : float, optional
        Tolerances (see :func:`verify_program`).
    dialect : str, optional
        ``"auto"``, ``"linuxcnc"``, ``"iso"`` or ``"sinumerik"``; default: the one the program's
        text shows (:func:`detect_dialect`), else the machine's.

    Returns
    -------
    VerifyReport

    Raises
    ------
    InputError
        For a missing or unreadable program, a parse error or a bad tolerance.
    """
    _check_tolerances(tol_mm, tol_deg, machine)
    from laserpose.io.files import read_text_file
    text = read_text_file(program_path, what="NC program")
    shown = detect_dialect(text, program_path) if dialect is None else dialect
    nc = parse_nc(text, program_path, dialect=shown or machine.nc.dialect, laser_on=machine.nc.laser_on,
                  laser_off=machine.nc.laser_off, tcp_lines=tcp_lines(machine.nc))
    if shown is None and nc.dwell_line.size:
        guessed = _dwell_dialect(text, program_path, nc)
        if guessed != nc.dialect:
            nc = parse_nc(text, program_path, dialect=guessed, laser_on=machine.nc.laser_on,
                          laser_off=machine.nc.laser_off, tcp_lines=tcp_lines(machine.nc))
    return verify_program(nc, cl, machine, tol_mm, tol_deg, output, tip_tol, axis_tol, allow_swings,
                          cone_deg=machine.cut.cone_deg)


def reached_axes(nc: NCProgram, cl: CLData, machine: Machine, cone_deg: float, tol_mm: float = 0.001,
                 tol_deg: float = 0.001, output: str | None = None,
                 allow_swings: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tool axes a program's blocks reach at the CL points, where its beam may tilt within
    ``cone_deg`` of the CL axes (SPEC 12): the reference of ``verify --cone`` (SPEC 9's checks and
    the planner's, SPEC 11) and of ``estimate --cone`` (the planned path's deviations).

    The blocks are matched to the CL points as :func:`verify_program` does, with the axis tolerance
    widened by the cone; a matched block's axis is its pose's, by forward kinematics (eq 5, 6). A
    point that no block matches keeps its CL axis.

    Returns
    -------
    axis : (n, 3) float64
        The reference tool axes (unit), the CL points' order.
    hit : (k,) int64
        The blocks that matched a CL point, in program order.
    pts : (k,) int64
        The CL point each of them matched.
    """
    from dataclasses import replace

    from laserpose.core.kinematics import forward
    # (admissibility along the CL axes' slerp is no test of a tilted beam: the caller checks the
    # blocks against the axes returned here)
    loose = machine.with_changes(cut=replace(machine.cut, allow_swings=True))
    first = verify_program(nc, cl, loose, float(tol_mm), float(tol_deg) + float(cone_deg), output,
                           allow_swings=allow_swings)
    # (its problems are not the program's: a retract or approach runs along the tilted axis; a block
    # beyond the cone matches no CL point here, and verify's second pass finds it off its nominal axis)
    pose = np.asarray(nc.pose, float).reshape(-1, 5)
    used = np.array(cl.axis, dtype=float, copy=True)
    hit = np.flatnonzero(first.match >= 0)
    pts = first.match[hit]
    _, ax = forward(pose[hit, 0], pose[hit, 1], pose[hit, 2], np.radians(machine.b_direction * pose[hit, 3]),
                    np.radians(machine.c_direction * pose[hit, 4]), machine.l1_mm, machine.l2_mm)
    # the last block to reach a point holds its pose (after a reconfiguration there: the new one)
    used[pts] = ax
    return used, hit, pts


def _verify_cone(nc: NCProgram, cl: CLData, machine: Machine, tol_mm: float, tol_deg: float, output, tip_tol,
                 axis_tol, allow_swings: bool, cone_deg: float) -> VerifyReport:
    """:func:`verify_program` of a program whose beam may tilt within ``cone_deg`` of the CL axes
    (SPEC 12): the blocks are matched to the CL points with the axis tolerance widened by the cone;
    the tool axes they reach there are the reference (SPEC 9's checks run against their slerp),
    and between the points that slerp must stay within the cone of the nominal one (v = k/64, with
    the 5 % slack of SPEC 9)."""
    from dataclasses import replace

    from laserpose.core.cone import segment_gaps
    n = cl.n
    used, hit, pts = reached_axes(nc, cl, machine, cone_deg, tol_mm, tol_deg, output, allow_swings)
    rep = verify_program(nc, replace(cl, axis=used), machine, tol_mm, tol_deg, output, tip_tol, axis_tol,
                         allow_swings)
    contour = np.asarray(cl.contour)
    seg = np.flatnonzero((contour[1:] == contour[:-1]) & (contour[1:] >= 0)) + 1
    gaps = segment_gaps(used, np.ascontiguousarray(cl.axis, dtype=float), seg.astype(np.int64), 64)
    bad = seg[gaps > cone_deg * BETWEEN_SLACK + SLACK]
    block_of = np.full(n, -1, np.int64)
    block_of[pts[::-1]] = hit[::-1]         # the first block to reach each point
    line = np.asarray(nc.line, np.int64)
    extra = []
    for p in bad[:MAX_LISTED]:
        b = block_of[p]
        g = float(gaps[np.searchsorted(seg, p)])
        where = f"line {int(line[b])}" if b >= 0 else "a block"
        extra.append(f"{where}: the tool axis between CL points {p - 1} and {p} ({cl.path}:{int(cl.lines[p])}) "
                     f"leaves the cone: {g:.6f} deg from the slerp of the CL axes (cone {cone_deg:g} deg)")
    if len(bad) > MAX_LISTED:
        extra.append(f"... and {len(bad) - MAX_LISTED} more segments out of the cone")
    tilt = np.degrees(np.arctan2(np.linalg.norm(np.cross(used, cl.axis), axis=1), np.einsum("ij,ij->i", used, cl.axis)))
    rep.problems = [p + f" (with the cone of {cone_deg:g} deg)" for p in rep.problems + extra]
    rep.ok = rep.ok and not extra
    rep.max_beam_tilt_deg = float(tilt.max(initial=0.0))
    rep.cone_deg = float(cone_deg)
    rep.reference_axis = used       # (the planner's check of laserpose.verify runs against these too)
    return rep


_ISO_START = re.compile(r"\s*%[^\n]*\n(?:\s*(?:\([^\n]*\))?\s*\n)*\s*O\d+")
_SINUMERIK_WORDS = re.compile(r"^\s*(?:N\d+\s*)?(?:G70\b|G71\b|G700\b|G710\b|TRAORI\b)", re.M)
_PAREN_OR_G64 = re.compile(r"^[ \t]*(?:N\d+[ \t]*)?(?:\(|.*\bG0*64\b)", re.M | re.I)
_DWELL_P = re.compile(r"\s*(?:N\d+\s*)?(G0*4)\s*P\s*([-+]?[\d.]+)", re.I)


def detect_dialect(text: str, path: str) -> str | None:
    """The dialect a program's text shows (``verify`` without ``--dialect``), or None.

    ISO/Fanuc: it starts with ``%`` and an ``O`` program number; Sinumerik: a ``;`` comment where
    the first 64 kB hold no ``( )`` comment line and no ``G64`` (LinuxCNC's marks: it reads ``;``
    comments too), or ``G70``/``G71``/``TRAORI`` in its first 64 kB. Cheap on a million lines (a search for one
    character, patterns on the start only).

    Raises
    ------
    InputError
        When the text shows both.
    """
    head = text[:65536]
    found = []
    if _ISO_START.match(head):
        found.append("iso")
    semi = text.find(";")
    while semi >= 0:
        start = text.rfind("\n", 0, semi) + 1
        if "(" not in text[start:semi]:      # not inside a ( ) comment
            # LinuxCNC reads ';' comments too: one is Sinumerik's only where the text has no ( )
            # comment line and no G64 (issue 23: one ';' made a LinuxCNC program Sinumerik)
            if not _PAREN_OR_G64.search(head):
                found.append("sinumerik")
            break
        end = text.find("\n", semi)
        semi = -1 if end < 0 else text.find(";", end)
    if "sinumerik" not in found and _SINUMERIK_WORDS.search(head):
        found.append("sinumerik")
    if len(found) > 1:
        raise InputError("the program looks like ISO (% and O lines) and like Sinumerik (; comments, "
                         "G70/G71): give --dialect", path=path)
    return found[0] if found else None


def _dwell_dialect(text: str, path: str, nc: NCProgram) -> str:
    """For a program whose text shows no dialect: LinuxCNC (P in seconds), unless a P dwell is written
    ISO's way, ``G04 P<integer>`` (milliseconds?): refused, not guessed."""
    lines = np.asarray(nc.dwell_line, np.int64)[np.asarray(nc.dwell_letter) == "P"]
    if lines.size == 0:
        return nc.dialect
    buf = np.frombuffer(text.encode("utf-8"), np.uint8)
    starts = np.r_[0, np.flatnonzero(buf == 10) + 1]
    for ln in lines:
        a = int(starts[ln - 1])
        b = int(starts[ln]) - 1 if ln < starts.size else buf.size
        s = bytes(buf[a:b]).decode("utf-8")
        mm = _DWELL_P.match(s)
        if not mm or (mm.group(1).upper() != "G4" and "." not in mm.group(2)):
            raise InputError(f"dwell {s.strip()!r}: P is milliseconds in ISO, seconds in LinuxCNC, and the "
                             "program shows neither dialect (ISO's % and O lines, Sinumerik's ; comments): "
                             "give --dialect", path=path, line=int(ln))
    return "linuxcnc"

