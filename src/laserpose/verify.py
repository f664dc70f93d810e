"""``laserpose verify``: replay an NC program against its CL data (SPEC 2, 3, 6, 8).

Every motion block's end pose goes through forward kinematics (eq 5, 6,
:func:`laserpose.kinematics.forward`); the tip and tool axis are compared with
the CL point the block should reach, every pose is checked against the
machine limits, the laser state against the contours, and each block is
timed as a controller would run it.

Matching blocks to CL points
----------------------------
Blocks are matched in order. Blocks whose comment holds ``retract`` or
``approach`` (laserpose's retract and approach-start moves) match no CL
point. The first other block (normally the ``G0`` to point 0) matches CL
point 0, each later one the next CL point. A CL point identical to the one
before it (all six values) may have no block (SPEC 6 writes none): when the
block does not match such a repeat, the repeats are skipped and the block
is matched to the point after them. Blocks left over when the CL points are
used up, and CL points (other than repeats) left without a block, are
problems.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from laserpose.errors import InputError, VerifyError
from laserpose.kinematics import ANGLE_TOL, TRAVEL_TOL, forward
from laserpose.machine import Machine
from laserpose.model import CLData
from laserpose.ncparse import NCProgram, read_nc

#: At most this many problems of one kind are listed; the rest are counted.
MAX_LISTED = 20
#: Slack on both tolerances (mm, deg) for floating-point rounding: a singular
#: pose off its CL axis by exactly singular_tol_deg must pass tol_deg = singular_tol_deg.
SLACK = 1e-9

MARKER, EXTRA = -1, -2


@dataclass
class VerifyReport:
    """What :func:`verify_program` found.

    Attributes
    ----------
    ok : bool
        Every matched block within both tolerances (plus ``SLACK``), every pose inside every
        limit, as many blocks as the CL points need, laser states right, no
        block with an unknown axis.
    problems : list of str
        One line each, ordered by NC line (first offending blocks first),
        each naming the NC line. At most ``MAX_LISTED`` of one kind are
        spelled out; a last line counts the others.
    max_tip_mm : float
        Largest distance between a block's tip and its CL point, mm.
    max_axis_deg : float
        Largest angle between a block's tool axis and its CL axis, degrees.
    block_times : ndarray, shape (n_blocks,)
        Time of every motion block, s.
    total_time_s : float
        Sum of ``block_times`` (dwell excluded).
    n_blocks : int
        Motion blocks in the program.
    n_points : int
        CL points.
    n_needed : int
        Blocks the CL points need: points that are not repeats of the one
        before, plus the retract/approach blocks found.
    match : ndarray of int64, shape (n_blocks,)
        CL point of every block; -1 for a retract/approach block, -2 for a
        block left over.
    tip_mm, axis_deg : ndarray, shape (n_blocks,)
        Deviation of every matched block (NaN for the others).
    out_of_limits : ndarray of int64
        Blocks (indices) whose pose is outside a machine limit.
    laser_wrong : ndarray of int64
        Blocks (indices) with the wrong laser state.
    dwell_time_s : float
        Sum of the program's dwells, s.
    tol_mm, tol_deg : float
        The tolerances used.
    program, cl_path, machine : str
        Names, for :meth:`format`.
    """

    ok: bool
    problems: list[str]
    max_tip_mm: float
    max_axis_deg: float
    block_times: np.ndarray
    total_time_s: float
    n_blocks: int
    n_points: int = 0
    n_needed: int = 0
    match: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    tip_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    axis_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    out_of_limits: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    laser_wrong: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    dwell_time_s: float = 0.0
    tol_mm: float = 0.001
    tol_deg: float = 0.001
    program: str = ""
    cl_path: str = ""
    machine: str = ""

    def format(self, max_problems: int = 10) -> str:
        """A short human-readable report.

        Parameters
        ----------
        max_problems : int, optional
            Problems listed at most (default 10).

        Returns
        -------
        str
            Several lines, no trailing newline.
        """
        markers = int(np.sum(self.match == MARKER)) if len(self.match) else 0
        head = f"{self.program}: {self.n_blocks} motion blocks"
        if markers:
            head += f" ({markers} retract/approach)"
        head += f" against {self.n_points} CL points of {self.cl_path}, machine {self.machine}"
        lines = [
            head,
            f"  max tip deviation   {self.max_tip_mm:.6f} mm   (tolerance {self.tol_mm:g} mm)",
            f"  max axis deviation  {self.max_axis_deg:.6f} deg  (tolerance {self.tol_deg:g} deg)",
            f"  time                {self.total_time_s:.6f} s in motion blocks"
            + (f", {self.dwell_time_s:.6f} s dwell" if self.dwell_time_s else ""),
        ]
        if self.ok:
            lines.append("  OK")
        else:
            n = len(self.problems)
            lines.append(f"  FAILED: {n} problem{'s' if n != 1 else ''}")
            lines += [f"  - {p}" for p in self.problems[:max_problems]]
            if n > max_problems:
                lines.append(f"  - ... and {n - max_problems} more")
        return "\n".join(lines)

    def summary_line(self) -> str:
        """One line: OK with the largest deviations, or the number of problems and the first one."""
        if self.ok:
            return (f"{self.program}: OK: {self.n_blocks} motion blocks reach the {self.n_points} CL points "
                    f"of {self.cl_path} (max tip deviation {self.max_tip_mm:.6f} mm, max axis deviation "
                    f"{self.max_axis_deg:.6f} deg), time {self.total_time_s:.6f} s")
        n = len(self.problems)
        return f"{self.program}: {n} problem{'s' if n != 1 else ''}; first: {self.problems[0]}"

    def check(self) -> "VerifyReport":
        """Raise :class:`VerifyError` (exit 3) with :meth:`summary_line` if not ``ok``; else return self.

        The message is one line (the CLI prints one line per error); print
        :meth:`format` for the whole report.
        """
        if not self.ok:
            raise VerifyError(self.summary_line())
        return self


@njit(cache=True)
def _dev(tip, ax, b, xyz, caxis, p):
    """Tip distance (mm) and axis angle (deg) of block b against CL point p."""
    dx = tip[b, 0] - xyz[p, 0]
    dy = tip[b, 1] - xyz[p, 1]
    dz = tip[b, 2] - xyz[p, 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    a0, a1, a2 = ax[b, 0], ax[b, 1], ax[b, 2]
    c0, c1, c2 = caxis[p, 0], caxis[p, 1], caxis[p, 2]
    x0 = a1 * c2 - a2 * c1
    x1 = a2 * c0 - a0 * c2
    x2 = a0 * c1 - a1 * c0
    ang = math.degrees(math.atan2(math.sqrt(x0 * x0 + x1 * x1 + x2 * x2), a0 * c0 + a1 * c1 + a2 * c2))
    return d, ang


@njit(cache=True)
def _match_kernel(tip, ax, marker, xyz, caxis, repeat, tol_mm, tol_deg):
    """CL point of every block (see the module notes); returns ``(match, next_point)``."""
    m = tip.shape[0]
    n = xyz.shape[0]
    match = np.empty(m, np.int64)
    p = 0
    for b in range(m):
        if marker[b]:
            match[b] = -1
            continue
        if p >= n:
            match[b] = -2
            continue
        if repeat[p]:
            d, ang = _dev(tip, ax, b, xyz, caxis, p)
            if not (d <= tol_mm and ang <= tol_deg):
                q = p
                while q < n and repeat[q]:
                    q += 1
                if q < n:
                    p = q
        match[b] = p
        p += 1
    return match, p


def _angle_deg(a, b):
    """Angle between unit vectors row by row, degrees: atan2(|a x b|, a . b)."""
    cross = np.cross(a, b)
    return np.degrees(np.arctan2(np.linalg.norm(cross, axis=1), np.einsum("ij,ij->i", a, b)))


def _check_tolerances(tol_mm, tol_deg, machine: Machine):
    for name, v in (("--tol-mm", tol_mm), ("--tol-deg", tol_deg)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise InputError(f"{name} must be a number, got {v!r}")
        if not math.isfinite(v) or v < 0:
            raise InputError(f"{name} must be a finite number >= 0, got {v!r}")
    if tol_deg < machine.singular_tol_deg:
        raise InputError(f"--tol-deg {tol_deg:g} is below the machine's singular_tol_deg "
                         f"{machine.singular_tol_deg:g} deg: the pose of a vertical tool axis may "
                         f"differ from its CL axis by that much (SPEC 2)")


class _Problems:
    """Problems by kind, each with its NC line; at most MAX_LISTED of a kind are spelled out."""

    def __init__(self):
        self.items: list[tuple[int, int, str]] = []

    def add_many(self, lines, texts_of, kind: str):
        """``lines``: NC line of each offending block, ascending; ``texts_of(k)`` the text of the k-th."""
        lines = np.asarray(lines)
        n = len(lines)
        for k in range(min(n, MAX_LISTED)):
            self.items.append((int(lines[k]), len(self.items), texts_of(k)))
        if n > MAX_LISTED:
            self.items.append((int(lines[MAX_LISTED]), len(self.items),
                               f"line {int(lines[MAX_LISTED])} and after: {n - MAX_LISTED} more {kind}"))

    def add(self, line: int, text: str):
        self.items.append((int(line), len(self.items), text))

    def sorted(self) -> list[str]:
        return [t for _, _, t in sorted(self.items)]


def verify_program(nc: NCProgram, cl: CLData, machine: Machine, tol_mm: float = 0.001,
                   tol_deg: float = 0.001) -> VerifyReport:
    """Replay an NC program against CL data and a machine.

    Parameters
    ----------
    nc : NCProgram
        The parsed program (:func:`laserpose.ncparse.parse_nc`).
    cl : CLData
        The CL points the program should reach, in order.
    machine : Machine
        Head offsets L1, L2, limits, rapid feed, k_dl and the laser codes
        (``machine.nc.laser_on``/``laser_off``; the program's laser state is
        recomputed with them).
    tol_mm : float, optional
        Largest tip deviation allowed, mm (default 0.001).
    tol_deg : float, optional
        Largest tool-axis deviation allowed, degrees (default 0.001); at
        least ``machine.singular_tol_deg``.

    Returns
    -------
    VerifyReport

    Raises
    ------
    InputError
        For a tolerance that is not a finite number >= 0, or ``tol_deg``
        below ``machine.singular_tol_deg``, or laser codes that are no M codes.
    """
    _check_tolerances(tol_mm, tol_deg, machine)
    tol_mm, tol_deg = float(tol_mm), float(tol_deg)
    m = nc.n_blocks
    n = cl.n
    pose = np.asarray(nc.pose, float).reshape(m, 5)
    line = np.asarray(nc.line, np.int64)
    probs = _Problems()
    cl_where = lambda p: f"CL point {p} ({cl.path}:{int(cl.lines[p])})"  # noqa: E731

    # Forward kinematics of every end pose.
    brad, crad = np.radians(pose[:, 3]), np.radians(pose[:, 4])
    tip, ax = forward(pose[:, 0], pose[:, 1], pose[:, 2], brad, crad, machine.l1_mm, machine.l2_mm)
    tip = tip.reshape(m, 3)
    ax = ax.reshape(m, 3)

    unknown = np.isnan(pose)
    unk_blocks = np.flatnonzero(unknown.any(axis=1))
    probs.add_many(line[unk_blocks], lambda k: (
        f"line {line[unk_blocks[k]]}: "
        + ", ".join("XYZBC"[a] for a in np.flatnonzero(unknown[unk_blocks[k]]))
        + " not known yet (no word for it before this block)"), "blocks with an unknown axis")

    # Matching.
    xyz = np.asarray(cl.xyz, float).reshape(n, 3)
    caxis = np.asarray(cl.axis, float).reshape(n, 3)
    repeat = np.zeros(n, bool)
    if n > 1:
        pts = np.concatenate([xyz, caxis], axis=1)
        repeat[1:] = np.all(pts[1:] == pts[:-1], axis=1)
    marker = np.asarray(nc.marker, bool)
    match, p_end = _match_kernel(np.ascontiguousarray(tip), np.ascontiguousarray(ax), marker,
                                 np.ascontiguousarray(xyz), np.ascontiguousarray(caxis), repeat,
                                 tol_mm + SLACK, tol_deg + SLACK)
    matched = np.flatnonzero(match >= 0)
    mp = match[matched]
    tip_dev = np.full(m, np.nan)
    axis_dev = np.full(m, np.nan)
    tip_dev[matched] = np.linalg.norm(tip[matched] - xyz[mp], axis=1)
    axis_dev[matched] = _angle_deg(ax[matched], caxis[mp])
    finite_t = tip_dev[matched][np.isfinite(tip_dev[matched])]
    finite_a = axis_dev[matched][np.isfinite(axis_dev[matched])]
    max_tip = float(finite_t.max()) if finite_t.size else 0.0
    max_axis = float(finite_a.max()) if finite_a.size else 0.0
    known = ~unknown.any(axis=1)
    within = (tip_dev[matched] <= tol_mm + SLACK) & (axis_dev[matched] <= tol_deg + SLACK)
    off = matched[known[matched] & ~within]
    probs.add_many(line[off], lambda k: (
        f"line {line[off[k]]}: tip {tip_dev[off[k]]:.6f} mm and tool axis {axis_dev[off[k]]:.6f} deg "
        f"from {cl_where(int(match[off[k]]))} (tolerance {tol_mm:g} mm, {tol_deg:g} deg)"),
        "blocks out of tolerance")

    # Block count.
    extra = np.flatnonzero(match == EXTRA)
    if extra.size:
        k = extra.size
        probs.add(line[extra[0]], f"line {line[extra[0]]}: {k} motion block{'s' if k != 1 else ''} from "
                  f"here on {'match' if k != 1 else 'matches'} no CL point (the CL data has {n} points)")
    missing = np.flatnonzero(~repeat[p_end:]) + p_end if p_end < n else np.zeros(0, np.int64)
    if missing.size:
        last = int(line[-1]) if m else 0
        where = f"after line {last}" if m else "the program has no motion block"
        k = missing.size
        probs.add(last, f"{where}: {k} CL point{'s have' if k != 1 else ' has'} no motion block "
                        f"(the first: {cl_where(int(missing[0]))})")
    n_needed = int(n - repeat.sum() + marker.sum())

    # Machine limits (inclusive; 1e-6 mm, 1e-9 rad).
    lim_bad = np.zeros((m, 5), bool)
    limits = (machine.x_mm, machine.y_mm, machine.z_mm)
    for a, (lo, hi) in enumerate(limits):
        v = pose[:, a]
        lim_bad[:, a] = (v < lo - TRAVEL_TOL) | (v > hi + TRAVEL_TOL)
    for a, (lo, hi), v in ((3, machine.b_deg, brad), (4, machine.c_deg, crad)):
        lim_bad[:, a] = (v < math.radians(lo) - ANGLE_TOL) | (v > math.radians(hi) + ANGLE_TOL)
    out_blocks = np.flatnonzero(lim_bad.any(axis=1))
    all_lims = limits + (machine.b_deg, machine.c_deg)

    def lim_text(k):
        b = out_blocks[k]
        parts = []
        for a in np.flatnonzero(lim_bad[b]):
            unit, dec = ("mm", 4) if a < 3 else ("deg", 5)
            lo, hi = all_lims[a]
            parts.append(f"{'XYZBC'[a]} {pose[b, a]:.{dec}f} {unit} outside [{lo:g}, {hi:g}]")
        return f"line {line[b]}: " + ", ".join(parts)

    probs.add_many(line[out_blocks], lim_text, "blocks outside a machine limit")

    # Laser state per contour.
    laser = np.asarray(nc.laser_for(machine.nc.laser_on, machine.nc.laser_off), bool)
    contour = np.asarray(cl.contour, np.int64)
    cutting = np.zeros(m, bool)
    checked = match != EXTRA
    if matched.size:
        pm = match[matched]
        prev_c = np.where(pm > 0, contour[np.maximum(pm - 1, 0)], -1)
        cutting[matched] = (pm > 0) & (prev_c == contour[pm]) & (contour[pm] >= 0)
    cut_off = np.flatnonzero(checked & cutting & ~laser)
    move_on = np.flatnonzero(checked & ~cutting & laser)
    laser_wrong = np.union1d(cut_off, move_on)
    if cut_off.size:
        k_of = contour[match[cut_off]]
        for k in np.unique(k_of):
            sel = cut_off[k_of == k]
            probs.add(line[sel[0]], f"line {line[sel[0]]}: laser off on {sel.size} cutting block"
                      f"{'s' if sel.size != 1 else ''} of contour {cl.labels[k]!r} "
                      f"(first at {cl_where(int(match[sel[0]]))}; laser on is {machine.nc.laser_on})")

    def on_text(k):
        b = move_on[k]
        if match[b] == MARKER:
            what = "a retract/approach block"
        elif match[b] == 0 or b == 0:
            what = "the first move (to the start point)"
        else:
            p = int(match[b])
            what = ("a move through a via point" if contour[p] < 0 or contour[p - 1] < 0
                    else "a move between contours")
            what += f" (to {cl_where(p)})"
        return f"line {line[b]}: laser on during {what}; laser off is {machine.nc.laser_off}"

    probs.add_many(line[move_on], on_text, "moves with the laser on")

    # Block times.
    times = _block_times(nc, pose, tip, machine)
    problems = probs.sorted()
    return VerifyReport(
        ok=not problems, problems=problems, max_tip_mm=max_tip, max_axis_deg=max_axis,
        block_times=times, total_time_s=float(times.sum()), n_blocks=m, n_points=n,
        n_needed=n_needed, match=match, tip_mm=tip_dev, axis_deg=axis_dev,
        out_of_limits=out_blocks.astype(np.int64), laser_wrong=laser_wrong.astype(np.int64),
        dwell_time_s=nc.dwell_time_s, tol_mm=tol_mm, tol_deg=tol_deg, program=nc.path,
        cl_path=cl.path, machine=machine.name)


def _block_times(nc: NCProgram, pose, tip, machine: Machine) -> np.ndarray:
    """Time of every block, s (see the module notes); unknown or untimed blocks 0."""
    m = len(pose)
    t = np.zeros(m)
    if m == 0:
        return t
    feed = np.asarray(nc.feed, float)
    g1 = np.asarray(nc.motion) == 1
    inv = np.asarray(nc.feed_mode) == 93
    with np.errstate(divide="ignore", invalid="ignore"):
        sel = g1 & inv
        t[sel] = 60.0 / feed[sel]
        d = np.zeros((m, 5))
        d[1:] = np.diff(pose, axis=0)
        dxyz = np.linalg.norm(d[:, :3], axis=1)
        drot = np.hypot(d[:, 3], d[:, 4])
        scale = np.where(np.asarray(nc.inch, bool), 25.4, 1.0)   # G20: F in inch/min
        upm = g1 & ~inv
        moves_xyz = np.any(d[:, :3] != 0, axis=1)
        t_upm = np.where(moves_xyz, 60.0 * dxyz / (feed * scale), 60.0 * drot / feed)
        t[upm] = np.where((dxyz[upm] == 0) & (drot[upm] == 0), 0.0, t_upm[upm])
        g0 = ~g1
        dtip = np.zeros(m)
        dtip[1:] = np.sum(((tip[1:] - tip[:-1]) / 1000.0) ** 2, axis=1)
        k = machine.k_dl_si
        L = np.sqrt(dtip + k * k * np.radians(drot) ** 2)
        t[g0] = L[g0] / machine.rapid_si
    if not (g1[0] and inv[0]):
        t[0] = 0.0      # the first block starts from an unknown position
    t[~np.isfinite(t)] = 0.0
    return t


def verify_file(program_path: str, cl: CLData, machine: Machine, tol_mm: float = 0.001,
                tol_deg: float = 0.001, dialect: str | None = None) -> VerifyReport:
    """Read an NC file and verify it (what ``laserpose verify PROGRAM CL_FILE`` runs).

    Parameters
    ----------
    program_path : str
        The NC program.
    cl : CLData
        The CL data (read by the caller, e.g. :func:`laserpose.readers.read_cl`).
    machine : Machine
        The machine; its ``[nc]`` dialect and laser codes are used to read the
        program.
    tol_mm, tol_deg : float, optional
        Tolerances (see :func:`verify_program`).
    dialect : str, optional
        Overrides the machine's dialect (``"auto"``, ``"linuxcnc"``, ``"iso"``,
        ``"sinumerik"``).

    Returns
    -------
    VerifyReport

    Raises
    ------
    InputError
        For a missing or unreadable program, a parse error or a bad tolerance.
    """
    _check_tolerances(tol_mm, tol_deg, machine)
    nc = read_nc(program_path, dialect=dialect or machine.nc.dialect, laser_on=machine.nc.laser_on,
                 laser_off=machine.nc.laser_off)
    return verify_program(nc, cl, machine, tol_mm, tol_deg)
