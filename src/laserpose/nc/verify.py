"""``laserpose verify``: replay an NC program against its CL data (SPEC 2, 3, 6, 8).

Every motion block's end pose goes through forward kinematics (eq 5, 6,
:func:`laserpose.core.kinematics.forward`); the tip and tool axis are compared with
the CL point the block should reach, every pose is checked against the
machine limits, the laser state against the contours, and each block is
timed as a controller would run it.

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
from dataclasses import dataclass, field

import numpy as np
from numba import prange

from laserpose.core.jit import njit

from laserpose.core.energy import path_length
from laserpose.core.kinematics import ANGLE_TOL, TRAVEL_TOL, pivot
from laserpose.core.linearise import (
    CHECK_SAMPLES,
    EXACT_SHARE,
    axis_angle,
    block_deviation,
    chord_distance,
    chord_tip_bound,
    deviation_bound,
)
from laserpose.core.model import CLData
from laserpose.core.parallel import CHUNKS, chunk
from laserpose.core.tracking import arc_angle, slerp, track
from laserpose.errors import InputError, VerifyError
from laserpose.machine import Machine
from laserpose.nc.parser import NCProgram, parse_nc, tcp_lines

#: At most this many problems of one kind are listed; the rest are counted.
MAX_LISTED = 20
#: Slack of the between-block check (SPEC 9: checks use v = k/64 and allow 5 %).
BETWEEN_SLACK = 1.05
#: Slack on both tolerances (mm, deg) for floating-point rounding: a singular
#: pose off its CL axis by exactly singular_tol_deg must pass tol_deg = singular_tol_deg.
SLACK = 1e-9

MARKER, EXTRA = -1, -2


def _nanmax(a) -> float:
    a = np.asarray(a, float)
    return float(np.nanmax(a)) if a.size and not np.isnan(a).all() else 0.0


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
    model_times : ndarray, shape (n_blocks,)
        The model's time (eq 12 at the cutting or rapid feed) of the segment each block ends:
        a cutting segment's blocks together at its last block, NaN where not timed.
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
    model_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tol_mm: float = 0.001
    tol_deg: float = 0.001
    between_tip_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    between_axis_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    swings: int = 0
    output: str = "joint"
    tip_tol: float = 0.01
    axis_tol: float = 0.05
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
            f"  between the blocks' ends ({self.output}): tip {_nanmax(self.between_tip_mm):.6f} mm "
            f"(tolerance {self.tip_tol:g} mm), axis {_nanmax(self.between_axis_deg):.6f} deg "
            f"(tolerance {self.axis_tol:g} deg)" + (f", {self.swings} swing(s) checked at their ends"
                                                    if self.swings else ""),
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


# Flag bits of a block (``_replay_kernel``): unknown axis a is bit a, axis a
# outside its limit bit 5 + a; then out of tolerance, laser off while
# cutting, laser on while not cutting.
_UNKNOWN = 0x1F
_LIMIT_SHIFT = 5
_LIMIT = 0x1F << _LIMIT_SHIFT
_OFF = 1 << 10
_CUT_OFF = 1 << 11
_MOVE_ON = 1 << 12
_BETWEEN = 1 << 13      # between its ends, out of the tip / axis tolerance of its CL segment
_CHORD = 1 << 14        # an inner block off its segment's chord
_ORDER = 1 << 15        # an inner block not after the one before it on the chord
_SWING = 1 << 16        # out of tolerance between its ends, its pair not admissible (a swing)
_TIME = 1 << 17         # block time differs from the model's
_RAPID_ON = 1 << 18     # G0 with the laser on
_STRAY = 1 << 19        # a laser-off move the program has no reason for

#: Where a laser-off move kind may stand (bits of ``LaserOffMove.where``).
AT_CONTOUR_END, AT_CONTOUR_START, AT_PROGRAM_START, AT_PROGRAM_END, AT_INTERIOR = 1, 2, 4, 8, 16
#: Shapes of a laser-off move kind (``LaserOffMove.shape``): along the anchor's tool axis (up to
#: ``lift_mm``), a fixed pose, a re-pose (tip held ``lift_mm`` out along the axis, any head axis),
#: back at the anchor point (after a re-pose: same tip and axis, another pose).
ALONG, FIXED, REPOSE, BACK = 0, 1, 2, 3
#: Time tolerance: relative, and the rounding of laserpose's words (F 4 decimals, X/Y/Z 4, B/C 5).
TIME_REL = 1e-6
F_ROUND = 0.5e-4
POS_ROUND_MM = 0.5e-4
ANG_ROUND_RAD = math.radians(0.5e-5)


@njit(cache=True, error_model="numpy", inline="always")
def _tip_dist(tx, ty, tz, xyz, p):
    """Distance (mm) of a block's tip from CL point p."""
    dx = tx - xyz[p, 0]
    dy = ty - xyz[p, 1]
    dz = tz - xyz[p, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, error_model="numpy", inline="always")
def _axis_dev(a0, a1, a2, caxis, p):
    """Angle (deg, atan2(|a x c|, a . c)) of a block's tool axis from that of CL point p."""
    c0, c1, c2 = caxis[p, 0], caxis[p, 1], caxis[p, 2]
    x0 = a1 * c2 - a2 * c1
    x1 = a2 * c0 - a0 * c2
    x2 = a0 * c1 - a1 * c0
    return math.degrees(math.atan2(math.sqrt(x0 * x0 + x1 * x1 + x2 * x2), a0 * c0 + a1 * c1 + a2 * c2))


@njit(cache=True, error_model="numpy", inline="always")
def _dev(tx, ty, tz, a0, a1, a2, xyz, caxis, p):
    """Tip distance (mm) and axis angle (deg) of a block against CL point p."""
    return _tip_dist(tx, ty, tz, xyz, p), _axis_dev(a0, a1, a2, caxis, p)


@njit(cache=True, error_model="numpy", inline="always")
def _matches(tx, ty, tz, a0, a1, a2, xyz, caxis, p, tol_mm, tol_deg):
    # the angle only where the tip is near (most blocks tested against a point are far from it)
    return _tip_dist(tx, ty, tz, xyz, p) <= tol_mm and _axis_dev(a0, a1, a2, caxis, p) <= tol_deg


@njit(cache=True, error_model="numpy", inline="always")
def _inner_of(tx, ty, tz, a0, a1, a2, xyz, caxis, contour, repeat, p, tol_mm, tol_deg, tip_tol):
    """The segment q (>= p, past repeats) of which a laser-on block not at CL point p is an inner
    block: on the chord into q within ``tip_tol``, q - 1 and q of one contour; else -1."""
    n = xyz.shape[0]
    if p <= 0 or p >= n or _matches(tx, ty, tz, a0, a1, a2, xyz, caxis, p, tol_mm, tol_deg):
        return -1
    q = p
    while q < n and repeat[q]:
        q += 1
    if q >= n or contour[q] < 0 or contour[q] != contour[q - 1]:
        return -1
    if q != p and _matches(tx, ty, tz, a0, a1, a2, xyz, caxis, q, tol_mm, tol_deg):   # (p: seen above)
        return -1
    if chord_distance(tx, ty, tz, xyz[q - 1], xyz[q]) > tip_tol:
        return -1
    return q


@njit(cache=True, error_model="numpy")
def _forward_range(pose, l1, l2, tcp, bdir, cdir, tip, ax, lo, hi):
    """Tip (mm) and tool axis of the end poses of blocks ``lo:hi`` into ``tip``, ``ax``: eq 5, 6 in
    the operation order of :func:`laserpose.core.kinematics.forward` (model angles = direction x NC
    values; in ``tcp`` mode the X Y Z words are the tip)."""
    for b in range(lo, hi):
        br = math.radians(pose[b, 3])
        cr = math.radians(pose[b, 4])
        mbr = br if bdir == 1 else -br
        mcr = cr if cdir == 1 else -cr
        sb, cb, sc, cc = math.sin(mbr), math.cos(mbr), math.sin(mcr), math.cos(mcr)
        if tcp:
            tip[b, 0], tip[b, 1], tip[b, 2] = pose[b, 0], pose[b, 1], pose[b, 2]
        else:
            tip[b, 0] = pose[b, 0] - l2 * sb * cc - l1 * sc
            tip[b, 1] = pose[b, 1] - l2 * sb * sc + l1 * cc
            tip[b, 2] = pose[b, 2] - l2 * cb
        ax[b, 0], ax[b, 1], ax[b, 2] = sb * cc, sb * sc, cb


@njit(cache=True, error_model="numpy", inline="always")
def _block_end(b, mb, tip, ax, xyz, caxis):
    """Where block b (matched ``mb``, see :func:`_replay_kernel`) ends on its CL segment: ``u_end``
    (along the chord for an inner block, else 1) and the axis error there (rad), with the tip and
    axis deviation (mm, deg) of a block matched to a CL point (else NaN)."""
    tx, ty, tz = tip[b, 0], tip[b, 1], tip[b, 2]
    a0, a1, a2 = ax[b, 0], ax[b, 1], ax[b, 2]
    if mb <= -3:
        seg = -3 - mb
        p0 = xyz[seg - 1]
        p1 = xyz[seg]
        dxv = p1[0] - p0[0]
        dyv = p1[1] - p0[1]
        dzv = p1[2] - p0[2]
        dd = dxv * dxv + dyv * dyv + dzv * dzv
        th = arc_angle(caxis[seg - 1], caxis[seg])
        if dd > 1e-6:        # where the block is along the chord, by its tip ...
            u_end = ((tx - p0[0]) * dxv + (ty - p0[1]) * dyv + (tz - p0[2]) * dzv) / dd
        elif th > 1e-9:      # ... or, turning on the spot, by its axis along a(u)
            ca = caxis[seg - 1]
            u_end = axis_angle(a0, a1, a2, ca[0], ca[1], ca[2]) / th
        else:
            u_end = 0.5
        rx, ry, rz = slerp(caxis[seg - 1], caxis[seg], th, min(1.0, max(0.0, u_end)))
        return u_end, axis_angle(a0, a1, a2, rx, ry, rz), np.nan, np.nan
    if mb >= 0:
        d, ang = _dev(tx, ty, tz, a0, a1, a2, xyz, caxis, mb)
        return 1.0, math.radians(ang) if math.isfinite(ang) else 0.0, d, ang
    return 1.0, 0.0, np.nan, np.nan


@njit(cache=True, error_model="numpy", inline="always")
def _block_time(b, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid):
    """Time of block b from block b-1's end (module notes; the first block has no move before it),
    with its tip path (m^2) and rotary distance (deg) for the model's rapid time."""
    if b == 0:
        dx = dy = dz = db = dc = 0.0
        dtip = 0.0
    else:
        dx, dy, dz = pose[b, 0] - pose[b - 1, 0], pose[b, 1] - pose[b - 1, 1], pose[b, 2] - pose[b - 1, 2]
        db, dc = pose[b, 3] - pose[b - 1, 3], pose[b, 4] - pose[b - 1, 4]
        qx = (tip[b, 0] - tip[b - 1, 0]) / 1000.0
        qy = (tip[b, 1] - tip[b - 1, 1]) / 1000.0
        qz = (tip[b, 2] - tip[b - 1, 2]) / 1000.0
        dtip = qx * qx + qy * qy + qz * qz
    dxyz = math.sqrt(dx * dx + dy * dy + dz * dz)
    drot = math.hypot(db, dc)
    g1 = motion[b] == 1
    inv = feed_mode[b] == 93
    if g1 and inv:
        t = 60.0 / feed[b]
    elif g1:
        if dxyz == 0 and drot == 0:
            t = 0.0
        elif dx != 0 or dy != 0 or dz != 0:
            t = 60.0 * dxyz / (feed[b] * (25.4 if inch[b] else 1.0))
        else:
            t = 60.0 * drot / feed[b]
    else:
        r = math.radians(drot)
        t = path_length(dtip, r, 0.0, k_dl) / rapid
    if (b == 0 and not (g1 and inv)) or not math.isfinite(t):
        t = 0.0
    return t, dtip, drot


@njit(cache=True, error_model="numpy", inline="always")
def _round_share(t, b, motion, feed, f_round):
    """The rounding of block b's F word in its time ``t`` (s)."""
    return t * f_round / feed[b] if motion[b] == 1 and feed[b] > 0 else 0.0


@njit(cache=True, error_model="numpy")
def _match_blocks(tip, ax, pose, laser, xyz, caxis, contour, repeat, tol_mm, tol_deg, tip_tol, between_check,
                  mv_anchor, mv_where, mv_lift, mv_pose, mv_type):
    """The CL point of every block, in block order (each block's depends on the ones before; see the
    module notes): ``match`` as :func:`_replay_kernel`, whether a block is a detour (``stray``) or
    the return after a re-pose (``back``), the first CL point no block reached, the laser-off moves
    of ``mv_*``, the blocks left over and the first of them (-1)."""
    m = tip.shape[0]
    n = xyz.shape[0]
    match = np.empty(m, np.int64)
    stray = np.zeros(m, np.bool_)
    back = np.zeros(m, np.bool_)
    n_marker = 0
    n_extra = 0
    first_extra = -1
    p = 0
    for b in range(m):
        tx, ty, tz = tip[b, 0], tip[b, 1], tip[b, 2]
        a0, a1, a2 = ax[b, 0], ax[b, 1], ax[b, 2]
        pp = p
        fits = False
        if pp < n:
            if repeat[pp]:
                q = pp
                while q < n and repeat[q]:
                    q += 1
                ok_p, d_p = _within(tip, ax, b, xyz, caxis, pp, tol_mm, tol_deg)
                if q < n:
                    ok_q, d_q = _within(tip, ax, b, xyz, caxis, q, tol_mm, tol_deg)
                    if not ok_p or (ok_q and d_q <= d_p):
                        pp = q
            fits, _ = _within(tip, ax, b, xyz, caxis, pp, tol_mm, tol_deg)
        kind = -1
        if not fits and not laser[b]:
            kind = _laser_off_move(tip, ax, pose, b, xyz, caxis, contour, repeat, p - 1, pp, mv_anchor,
                                   mv_where, mv_lift, mv_pose, mv_type, tol_mm, tol_deg)
        inner = -1
        if kind < 0 and pp < n and between_check and laser[b] and not (fits and pp == p):   # (fits: at p)
            inner = _inner_of(tx, ty, tz, a0, a1, a2, xyz, caxis, contour, repeat, p, tol_mm, tol_deg, tip_tol)
        if kind >= 0:
            mb = MARKER
            n_marker += 1
            back[b] = mv_type[kind] == BACK
        elif pp >= n:
            mb = EXTRA
            n_extra += 1
            if first_extra < 0:
                first_extra = b
        elif inner > 0:
            # an inner block of segment q (SPEC 9 linearisation); repeats before q have no block
            p = inner
            mb = -3 - p
        elif not fits and not laser[b] and b + 1 < m and (
                _within(tip, ax, b + 1, xyz, caxis, pp, tol_mm, tol_deg)[0]
                or (not laser[b + 1] and _laser_off_move(tip, ax, pose, b + 1, xyz, caxis, contour, repeat, p - 1,
                                                         pp, mv_anchor, mv_where, mv_lift, mv_pose, mv_type,
                                                         tol_mm, tol_deg) >= 0)):
            mb = MARKER   # a detour: the next block goes on as this one should have
            stray[b] = True
        else:
            mb = pp
            p = pp + 1
        match[b] = mb
    return match, stray, back, p, n_marker, n_extra, first_extra

@njit(cache=True, error_model="numpy", inline="always")
def _within(tip, ax, b, xyz, caxis, p, tol_mm, tol_deg):
    d = _tip_dist(tip[b, 0], tip[b, 1], tip[b, 2], xyz, p)
    return d <= tol_mm and _axis_dev(ax[b, 0], ax[b, 1], ax[b, 2], caxis, p) <= tol_deg, d


@njit(cache=True, error_model="numpy")
def _laser_off_move(tip, ax, pose, b, xyz, caxis, contour, repeat, last, nxt, mv_anchor, mv_where, mv_lift,
                    mv_pose, mv_type, tol_mm, tol_deg):
    """The first laser-off move kind (index into ``mv_*``) that block b is, or -1.

    A kind stands where its anchor CL point (the last reached, or the next) is what ``mv_where``
    allows: a contour's last, first or an interior point, the program's first or last point. By its
    shape (``mv_type``): ``ALONG``, the block's tip on the line from the anchor along the anchor's
    tool axis, ``mv_lift`` mm long (beyond the point itself), with the anchor's axis; ``FIXED``, the
    block's words are ``mv_pose``; ``REPOSE``, the tip at the end of that line, any axis;
    ``BACK``, at the anchor again (tip and axis). The last point reached stands for the repeats
    after it (they have no block)."""
    n = xyz.shape[0]
    while 0 <= last < n - 1 and repeat[last + 1]:
        last += 1
    for k in range(mv_anchor.shape[0]):
        a = last if mv_anchor[k] == 0 else nxt
        if a < 0 or a >= n:
            continue
        w = mv_where[k]
        ok = (w & AT_PROGRAM_START and a == 0 and last < 0) or (w & AT_PROGRAM_END and a == n - 1 and a == last)
        if contour[a] >= 0:
            end = a == n - 1 or contour[a + 1] != contour[a]
            start = a == 0 or contour[a - 1] != contour[a]
            ok = ok or (w & AT_CONTOUR_END and end) or (w & AT_CONTOUR_START and start)
            ok = ok or (w & AT_INTERIOR and not end and not start)
        if not ok:
            continue
        if mv_type[k] == BACK:
            if _within(tip, ax, b, xyz, caxis, a, tol_mm, tol_deg)[0]:
                return k
            continue
        if mv_type[k] == FIXED:
            same = True
            for q in range(5):
                if not abs(pose[b, q] - mv_pose[k, q]) <= (tol_mm if q < 3 else tol_deg):
                    same = False
            if same:
                return k
            continue
        s = 0.0
        for q in range(3):
            s += (tip[b, q] - xyz[a, q]) * caxis[a, q]
        if s < tol_mm or s > mv_lift[k] + tol_mm or (mv_type[k] == REPOSE and s < mv_lift[k] - tol_mm):
            continue
        off = 0.0
        for q in range(3):
            e = tip[b, q] - xyz[a, q] - s * caxis[a, q]
            off += e * e
        _, ang = _dev(tip[b, 0], tip[b, 1], tip[b, 2], ax[b, 0], ax[b, 1], ax[b, 2], xyz, caxis, a)
        if math.sqrt(off) <= tol_mm and (ang <= tol_deg or mv_type[k] == REPOSE):
            return k
    return -1


@njit(cache=True)
def _replay_arrays(m, n):
    """The arrays of :func:`_replay_kernel` for m blocks and n CL points (made outside it: numba
    would start threads for each array statement of a parallel function)."""
    return (np.zeros(n, np.bool_), np.empty((m, 3)), np.empty((m, 3)),
            np.full((m, 2), np.nan),   # between the ends: tip (mm), axis (deg), sampled or a bound
            np.full(m, np.nan),        # a cutting block's end: its distance from its segment's chord
            np.empty(m), np.empty(m), np.empty(m), np.full(m, np.nan), np.zeros(m, np.uint32),
            np.zeros(CHUNKS, np.int64), np.zeros(CHUNKS), np.zeros(CHUNKS), np.zeros(CHUNKS, np.int64))


@njit(cache=True, error_model="numpy", parallel=True)
def _replay_kernel(pose, motion, feed_mode, feed, inch, laser, xyz, caxis, contour, l1, l2,
                   lim, tol_mm, tol_deg, k_dl, rapid, tcp, bdir, cdir, tip_tol, axis_tol, singular_tol,
                   allow_swings, between_check, cut_feed, mv_anchor, mv_where, mv_lift, mv_pose, mv_type,
                   t_rel, f_round, pos_round, ang_round):
    """Kinematics, matching, deviations, limits, laser and times of every block.

    The matching is one pass in block order (:func:`_match_blocks`); kinematics and everything
    after the matching run in chunks of blocks on all cores, each block written by one chunk, so
    the results are the same on any number of threads.

    Parameters
    ----------
    pose : ndarray, shape (m, 5)
        End poses X, Y, Z (mm), B, C (deg).
    motion, feed_mode, feed, inch, laser : ndarray, shape (m,)
        As :class:`laserpose.nc.parser.NCProgram` (laser for the machine's codes).
    xyz, caxis : ndarray, shape (n, 3)
        CL tips (mm) and unit axes.
    contour : ndarray of int64, shape (n,)
    l1, l2 : float
        Head offsets, mm (eq 5, 6).
    lim : ndarray, shape (5, 2)
        Lowest and highest allowed value per axis, tolerance included: mm for
        X, Y, Z, rad for B, C.
    tol_mm, tol_deg : float
        Tolerances, ``SLACK`` included.
    k_dl, rapid : float
        Eq-12 rotary length factor (m/rad) and rapid feed (m/s).
    tcp : bool
        X Y Z words are the tip (SPEC 9 ``tcp``), else the pivot.
    bdir, cdir : int
        NC value = direction x model angle (SPEC 9).
    tip_tol, axis_tol : float
        Between-block tolerances, mm and rad, slack included (SPEC 9: v = k/64, 5 %).
    singular_tol : float
        rad.
    allow_swings : bool
        A laser-on block out of tolerance between its ends whose pair is not admissible
        (tracking from its start pose does not reach its end pose) passes, checked at its ends.
    between_check : bool
        Check between the ends and take inner blocks (else block ends only, as before SPEC 9).
    cut_feed : float
        Cutting feed, m/s.
    mv_anchor, mv_where, mv_lift : ndarray, shape (k,)
    mv_pose : ndarray, shape (k, 5)
    mv_type : ndarray, shape (k,)
        The laser-off moves that reach no CL point (:func:`laser_off_moves`; NaN: no fixed pose).
    t_rel, f_round, pos_round, ang_round : float
        Time tolerance: relative, plus the rounding of the written F (units of F), X/Y/Z (mm)
        and B/C (rad) words.

    Returns
    -------
    match : ndarray of int64, shape (m,)
        CL point of every block; ``MARKER`` for a laser-off move of ``mv_*`` or a stray one,
        ``EXTRA`` for a block left over, -3 - q for an inner block of segment q.
    tip_dev, axis_dev : ndarray, shape (m,)
        mm and deg; NaN for blocks without a CL point.
    times : ndarray, shape (m,)
        s.
    flags : ndarray of uint32, shape (m,)
        ``_UNKNOWN``, ``_LIMIT``, ``_OFF``, ``_CUT_OFF``, ``_MOVE_ON``, ``_BETWEEN``, ``_CHORD``,
        ``_ORDER``, ``_SWING``, ``_TIME``, ``_RAPID_ON``, ``_STRAY`` bits.
    repeat : ndarray of bool, shape (n,)
        CL points equal (all six values) to the one before.
    p_end : int
        First CL point no block reached.
    any_flags : int
        OR of all flags.
    max_tip, max_axis : float
        Largest finite deviations of the matched blocks (0 if none).
    n_marker, n_extra, first_extra : int
        Laser-off moves of ``mv_*``, blocks left over and the first of them (-1).
    model_times : ndarray, shape (m,)
        s, the model's time (eq 12) of the segment a block ends (NaN where not timed).
    """
    m = pose.shape[0]
    n = xyz.shape[0]
    (repeat, tip, ax, between, chord_end, tip_dev, axis_dev, times, model_times, flags, c_any, c_tip, c_axis,
     c_swing) = _replay_arrays(m, n)
    for q in prange(CHUNKS):
        lo1, hi1 = chunk(q, 1, n)
        for k in range(lo1, hi1):
            repeat[k] = (xyz[k, 0] == xyz[k - 1, 0] and xyz[k, 1] == xyz[k - 1, 1] and xyz[k, 2] == xyz[k - 1, 2]
                         and caxis[k, 0] == caxis[k - 1, 0] and caxis[k, 1] == caxis[k - 1, 1]
                         and caxis[k, 2] == caxis[k - 1, 2])
        lo1, hi1 = chunk(q, 0, m)
        _forward_range(pose, l1, l2, tcp, bdir, cdir, tip, ax, lo1, hi1)
    match, stray_b, back_b, p_end, n_marker, n_extra, first_extra = _match_blocks(
        tip, ax, pose, laser, xyz, caxis, contour, repeat, tol_mm, tol_deg, tip_tol, between_check, mv_anchor,
        mv_where, mv_lift, mv_pose, mv_type)
    # The rest per block, in chunks on all cores: what a block takes from the ones before (the
    # previous block's end, the last block at a CL point, the time since then) is found again at a
    # chunk's start from the matches.
    for q in prange(CHUNKS):
        lo, hi = chunk(q, 0, m)
        if lo >= hi:
            continue
        qa = np.zeros(5)       # the block's start and end (words, model rad) for the between check
        qb = np.zeros(5)
        no_knots = np.empty(0, np.int64)
        no_f = np.empty(0)
        seg_p = -1             # the CL segment the last cutting block lay on, and its u there
        seg_u = 0.0
        prev_err = 0.0         # axis error at the previous block's end
        if lo > 0:
            u0, prev_err, d0, ang0 = _block_end(lo - 1, match[lo - 1], tip, ax, xyz, caxis)
            if match[lo - 1] <= -3:
                seg_p = -3 - match[lo - 1]
                seg_u = u0
            br = math.radians(pose[lo - 1, 3])
            cr = math.radians(pose[lo - 1, 4])
            qa[0], qa[1], qa[2] = pose[lo - 1, 0], pose[lo - 1, 1], pose[lo - 1, 2]
            qa[3] = br if bdir == 1 else -br
            qa[4] = cr if cdir == 1 else -cr
        last_b = lo - 1       # the block that reached the last CL point (its pose: the cut from it)
        while last_b >= 0 and match[last_b] < 0 and not back_b[last_b]:
            last_b -= 1
        k = lo - 1
        while k >= 0 and match[k] < 0:
            k -= 1
        last_pt = match[k] if k >= 0 else -1
        rs = lo - 1
        while rs >= 0 and match[rs] < 0 and match[rs] != MARKER:
            rs -= 1
        acc_t = 0.0           # time of the blocks since then (a segment's inner blocks), and its rounding
        acc_r = 0.0
        for k in range(rs + 1, lo):
            t = _block_time(k, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid)[0]
            acc_t += t
            acc_r += _round_share(t, k, motion, feed, f_round)
        c_or = 0
        mx_tip = 0.0
        mx_axis = 0.0
        nsw = 0
        for b in range(lo, hi):
            x, y, z, bd, cd = pose[b, 0], pose[b, 1], pose[b, 2], pose[b, 3], pose[b, 4]
            br = math.radians(bd)          # NC values (limits)
            cr = math.radians(cd)
            mbr = br if bdir == 1 else -br  # model angles (kinematics)
            mcr = cr if cdir == 1 else -cr
            tx, ty, tz = tip[b, 0], tip[b, 1], tip[b, 2]
            f = 0
            for a in range(5):
                if math.isnan(pose[b, a]):
                    f |= 1 << a
            if tcp:   # the words are the tip; the travel limits hold for the pivot (eq 7)
                sb, cb, sc, cc = math.sin(mbr), math.cos(mbr), math.sin(mcr), math.cos(mcr)
                v = (tx + l2 * sb * cc + l1 * sc, ty + l2 * sb * sc - l1 * cc, tz + l2 * cb, br, cr)
            else:
                v = (x, y, z, br, cr)
            for a in range(5):
                if v[a] < lim[a, 0] or v[a] > lim[a, 1]:
                    f |= 1 << (_LIMIT_SHIFT + a)
            if motion[b] == 0 and laser[b]:
                f |= _RAPID_ON
            mb = match[b]
            stray = stray_b[b]
            if stray:
                f |= _STRAY
            cutting = False
            inner = mb <= -3
            seg = -3 - mb if inner else mb
            u_end, end_err, d, ang = _block_end(b, mb, tip, ax, xyz, caxis)
            tip_dev[b] = d
            axis_dev[b] = ang
            if inner:
                cutting = True
                if end_err > axis_tol:
                    f |= _CHORD
                if seg == seg_p and u_end <= seg_u or u_end <= 0.0 or u_end >= 1.0:
                    f |= _ORDER
            elif mb >= 0:
                if math.isfinite(d) and d > mx_tip:
                    mx_tip = d
                if math.isfinite(ang) and ang > mx_axis:
                    mx_axis = ang
                if (f & _UNKNOWN) == 0 and not (d <= tol_mm and ang <= tol_deg):
                    f |= _OFF
                kc = contour[mb]
                cutting = mb > 0 and contour[mb - 1] == kc and kc >= 0
                if between_check and cutting:
                    chord_end[b] = chord_distance(tx, ty, tz, xyz[mb - 1], xyz[mb])
            if mb != EXTRA and not stray:
                if cutting and not laser[b]:
                    f |= _CUT_OFF
                elif not cutting and laser[b]:
                    f |= _MOVE_ON
            # between the block's ends (SPEC 9), for a cutting block after a block on the same segment
            # or at its start point
            qb[0], qb[1], qb[2], qb[3], qb[4] = x, y, z, mbr, mcr
            if between_check and cutting and b > 0 and laser[b] and (f & _UNKNOWN) == 0:
                ptx, pty, ptz = tip[b - 1, 0], tip[b - 1, 1], tip[b - 1, 2]
                ua = seg_u if seg_p == seg else 0.0
                p0 = xyz[seg - 1]
                p1 = xyz[seg]
                th = arc_angle(caxis[seg - 1], caxis[seg])
                ub = min(1.0, max(0.0, u_end))
                terr = max(chord_distance(ptx, pty, ptz, p0, p1), chord_distance(tx, ty, tz, p0, p1))
                bt, ba = deviation_bound(qa[3], qa[4], qb[3], qb[4], ua, ub, th, l1, l2, tcp,
                                         max(prev_err, end_err), terr)
                if not (tcp or bt <= tip_tol) and ba <= axis_tol:
                    bt = min(bt, chord_tip_bound(ptx, pty, ptz, tx, ty, tz, qa[3], qa[4], qb[3], qb[4], p0, p1,
                                                 l1, l2)[0])
                between[b, 0] = bt
                between[b, 1] = math.degrees(ba)
                if not (bt <= EXACT_SHARE * tip_tol and ba <= EXACT_SHARE * axis_tol):
                    # within by the bound: the bound stands for it; else sampled
                    dt, da = bt, ba
                    if not (bt <= tip_tol and ba <= axis_tol):
                        dt, da = block_deviation(qa, qb, ua, ub, p0, p1, caxis[seg - 1], caxis[seg], th, l1, l2,
                                                 tcp, CHECK_SAMPLES, bt, ba, terr, max(prev_err, end_err))
                    if not (dt <= tip_tol and da <= axis_tol):
                        swing = False
                        if ua == 0.0 and ub == 1.0 and not inner:
                            _, b1, c1, c_reg, fl = track(caxis[seg - 1], caxis[seg], qa[3], qa[4], singular_tol,
                                                         qb[4], no_knots, no_f, no_f)
                            tolc = math.radians(1e-6)
                            if fl & 1:
                                swing = not (qb[3] == 0.0 and abs(qb[4] - c_reg) <= 0.5 * math.pi)
                            else:
                                swing = not (abs(b1 - qb[3]) <= tolc and abs(c1 - qb[4]) <= tolc)
                        if swing:
                            nsw += 1
                            if not allow_swings:
                                f |= _SWING
                        else:
                            f |= _BETWEEN
                    between[b, 0] = dt
                    between[b, 1] = math.degrees(da)
            if inner:
                seg_p = seg
                seg_u = u_end
            else:
                seg_p = -1
            prev_err = end_err
            qa[0], qa[1], qa[2], qa[3], qa[4] = qb[0], qb[1], qb[2], qb[3], qb[4]

            t, dtip, drot = _block_time(b, pose, tip, motion, feed_mode, feed, inch, k_dl, rapid)
            times[b] = t
            g1 = motion[b] == 1

            # time against the model (eq 12): a cutting segment at the feed, its blocks (inner ones
            # included) together, from the block that reached the CL point before; every other move
            # alone at the rapid feed
            acc_t += t
            acc_r += _round_share(t, b, motion, feed, f_round)
            timed = b > 0 and not stray and (mb >= 0 or mb == MARKER) and (f & _UNKNOWN) == 0
            if timed and cutting and last_b >= 0:
                sq = 0.0
                for a in range(3):
                    e = (xyz[mb, a] - xyz[last_pt, a]) / 1000.0
                    sq += e * e
                rb = math.radians(bd - pose[last_b, 3])
                rc = math.radians(cd - pose[last_b, 4])
                tm = path_length(sq, rb, rc, k_dl) / cut_feed
                model_times[b] = tm
                if not abs(acc_t - tm) <= t_rel * tm + acc_r + 2.0 * math.sqrt(2.0) * k_dl * ang_round / cut_feed:
                    f |= _TIME
            elif timed and not cutting:
                r = math.radians(drot)
                tm = path_length(dtip, r, 0.0, k_dl) / rapid
                model_times[b] = tm
                allow = (t_rel * tm + acc_r + 2.0 * (math.sqrt(3.0) * pos_round + (abs(l1) + abs(l2)) * ang_round)
                         / 1000.0 / rapid + 2.0 * math.sqrt(2.0) * k_dl * ang_round / rapid)
                if not abs(acc_t - tm) <= allow:
                    f |= _TIME
            if mb >= 0 or mb == MARKER:
                acc_t = 0.0
                acc_r = 0.0
            if mb >= 0:
                last_b = b
                last_pt = mb
            elif back_b[b]:   # back at the point after a re-pose: the next cut starts from this pose
                last_b = b
            flags[b] = f
            c_or |= f
        c_any[q] = c_or
        c_tip[q] = mx_tip
        c_axis[q] = mx_axis
        c_swing[q] = nsw
    any_flags = 0
    max_tip = 0.0
    max_axis = 0.0
    n_swing = 0
    for q in range(CHUNKS):
        any_flags |= c_any[q]
        max_tip = max(max_tip, c_tip[q])
        max_axis = max(max_axis, c_axis[q])
        n_swing += c_swing[q]
    return (match, tip_dev, axis_dev, times, flags, repeat, p_end, any_flags, max_tip, max_axis, n_marker,
            n_extra, first_extra, between, n_swing, chord_end, model_times)


@dataclass(frozen=True)
class LaserOffMove:
    """A laser-off move that reaches no CL point, as SPEC 8/9 write it: its tip on the line from a
    CL point along that point's tool axis (``lift_mm`` long), the head at that point's axis; or a
    fixed pose (``pose``, NC words X Y Z B C).

    Attributes
    ----------
    name : str
    anchor : {"last", "next"}
        The CL point reached last (a retract leaves it) or the one to reach next (an approach
        starts above it).
    where : int
        Where the anchor may stand: ``AT_CONTOUR_END``, ``AT_CONTOUR_START``,
        ``AT_PROGRAM_START``, ``AT_PROGRAM_END`` bits.
    lift_mm : float
    pose : tuple of 5 floats, optional
    """

    name: str
    anchor: str
    where: int
    lift_mm: float
    pose: tuple | None = None
    shape: int = ALONG


def laser_off_moves(machine: Machine) -> list[LaserOffMove]:
    """The laser-off moves a program for ``machine`` may have besides the moves to CL points: the
    retract from a contour's last point and the approach to its first (``[nc] retract_mm``,
    SPEC 8), the approach from the clearance above the first point and the retract to the clearance
    above the last (``[nc] clearance_mm``), the park pose (``[nc] park``), and a reconfiguration's
    retract, re-pose and return at an interior point (SPEC 9, ``reconfigure_mm``). A new move of the
    writer joins this list."""
    nc = machine.nc
    moves = []
    if nc.retract_mm > 0:
        moves += [LaserOffMove("retract", "last", AT_CONTOUR_END, nc.retract_mm),
                  LaserOffMove("approach", "next", AT_CONTOUR_START, nc.retract_mm)]
    h = getattr(nc, "clearance_mm", 0.0)
    if h > 0:
        moves += [LaserOffMove("approach from clearance", "next", AT_PROGRAM_START, h),
                  LaserOffMove("retract to clearance", "last", AT_PROGRAM_END, h)]
    if getattr(nc, "park", None) is not None:
        moves.append(LaserOffMove("park", "last", AT_PROGRAM_END, 0.0, tuple(float(v) for v in nc.park), FIXED))
    r = machine.reconfigure_mm
    if r > 0:    # SPEC 9 reconfiguration at an interior point: retract, re-pose about the tip, back
        moves += [LaserOffMove("reconfiguration retract", "last", AT_INTERIOR, r),
                  LaserOffMove("re-pose", "last", AT_INTERIOR, r, None, REPOSE),
                  LaserOffMove("reconfiguration approach", "last", AT_INTERIOR, 0.0, None, BACK)]
    return moves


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
                   tol_deg: float = 0.001, output: str | None = None, tip_tol: float | None = None,
                   axis_tol: float | None = None, allow_swings: bool = True) -> VerifyReport:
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
        Largest tool-axis deviation allowed, degrees (default 0.001); at
        least ``machine.singular_tol_deg``.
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
    output = output or machine.nc.output
    between_check = tip_tol is not None or axis_tol is not None
    tip_tol = machine.cut.tip_tol_mm if tip_tol is None else float(tip_tol)
    axis_tol = machine.cut.axis_tol_deg if axis_tol is None else float(axis_tol)
    m = nc.n_blocks
    n = cl.n
    pose = np.ascontiguousarray(np.asarray(nc.pose, float).reshape(m, 5))
    line = np.asarray(nc.line, np.int64)
    probs = _Problems()
    cl_where = lambda p: f"CL point {p} ({cl.path}:{int(cl.lines[p])})"  # noqa: E731

    # Machine limits (inclusive; 1e-6 mm, 1e-9 rad).
    limits = machine.part_limits     # NC words are in the part frame; travel at part + work offset
    all_lims = limits + (machine.b_deg, machine.c_deg)
    lim = np.array([(lo - TRAVEL_TOL, hi + TRAVEL_TOL) for lo, hi in limits]
                   + [(math.radians(lo) - ANGLE_TOL, math.radians(hi) + ANGLE_TOL)
                      for lo, hi in (machine.b_deg, machine.c_deg)], float)
    laser = np.asarray(nc.laser_for(machine.nc.laser_on, machine.nc.laser_off), bool)
    contour = np.asarray(cl.contour, np.int64)
    moves = laser_off_moves(machine)
    (match, tip_dev, axis_dev, times, flags, repeat, p_end, any_flags, max_tip, max_axis, n_marker,
     n_extra, first_extra, between, n_swing, chord_end, model_times) = _replay_kernel(
        pose, np.asarray(nc.motion, np.int8), np.asarray(nc.feed_mode, np.int16),
        np.asarray(nc.feed, float), np.asarray(nc.inch, bool), laser,
        np.ascontiguousarray(np.asarray(cl.xyz, float).reshape(n, 3)),
        np.ascontiguousarray(np.asarray(cl.axis, float).reshape(n, 3)), contour,
        float(machine.l1_mm), float(machine.l2_mm), lim, tol_mm + SLACK, tol_deg + SLACK,
        float(machine.k_dl_si), float(machine.rapid_si), output == "tcp", int(machine.b_direction),
        int(machine.c_direction), tip_tol * BETWEEN_SLACK + SLACK, math.radians(axis_tol * BETWEEN_SLACK) + SLACK,
        math.radians(machine.singular_tol_deg), bool(allow_swings), between_check, float(machine.feed_si),
        np.array([0 if mv.anchor == "last" else 1 for mv in moves], np.int64),
        np.array([mv.where for mv in moves], np.int64), np.array([mv.lift_mm for mv in moves], float),
        np.array([mv.pose if mv.pose is not None else (np.nan,) * 5 for mv in moves], float).reshape(-1, 5),
        np.array([mv.shape for mv in moves], np.int64), TIME_REL, F_ROUND, POS_ROUND_MM, ANG_ROUND_RAD)

    def blocks(mask):
        # only offending programs pay for a search of the flags
        return np.flatnonzero(flags & mask) if any_flags & mask else np.zeros(0, np.int64)

    unk_blocks = blocks(_UNKNOWN)
    probs.add_many(line[unk_blocks], lambda k: (
        f"line {line[unk_blocks[k]]}: "
        + ", ".join("XYZBC"[a] for a in range(5) if flags[unk_blocks[k]] >> a & 1)
        + " not known yet (no word for it before this block)"), "blocks with an unknown axis")

    off = blocks(_OFF)

    def chord_text(b):
        d = chord_end[b]
        return "" if not np.isfinite(d) else (f"; off the chord of its CL segment by {d:.6f} mm "
                                              f"(tolerance {tip_tol:g} mm)")

    probs.add_many(line[off], lambda k: (
        f"line {line[off[k]]}: tip {tip_dev[off[k]]:.6f} mm and tool axis {axis_dev[off[k]]:.6f} deg "
        f"from {cl_where(int(match[off[k]]))} (tolerance {tol_mm:g} mm, {tol_deg:g} deg)"
        + chord_text(off[k])), "blocks out of tolerance")

    def seg_of(b):
        return int(-3 - match[b]) if match[b] <= -3 else int(match[b])

    for mask, what in ((_BETWEEN, "out of tolerance between its ends"),
                       (_SWING, "a swing: its end is not the pose tracking reaches (not admissible)")):
        bad = blocks(mask)
        probs.add_many(line[bad], lambda k, bad=bad, what=what: (
            f"line {line[bad[k]]}: {what}: tip {between[bad[k], 0]:.6f} mm off the chord, tool axis "
            f"{between[bad[k], 1]:.6f} deg off a(u) of the CL segment into {cl_where(seg_of(bad[k]))} "
            f"(tolerance {tip_tol:g} mm, {axis_tol:g} deg)"), f"blocks {what}")
    chord = blocks(_CHORD)
    probs.add_many(line[chord], lambda k: (
        f"line {line[chord[k]]}: an inner block off its CL segment (into {cl_where(seg_of(chord[k]))}): its "
        f"tool axis is more than {axis_tol:g} deg from a(u) there"), "inner blocks off their segment")
    order = blocks(_ORDER)
    probs.add_many(line[order], lambda k: (
        f"line {line[order[k]]}: an inner block out of order on the chord of the CL segment into "
        f"{cl_where(seg_of(order[k]))} (not after the block before it)"), "inner blocks out of order")

    # Block count.
    if n_extra:
        k = n_extra
        probs.add(line[first_extra], f"line {line[first_extra]}: {k} motion block{'s' if k != 1 else ''} "
                  f"from here on {'match' if k != 1 else 'matches'} no CL point (the CL data has {n} points)")
    missing = np.flatnonzero(~repeat[p_end:]) + p_end if p_end < n else np.zeros(0, np.int64)
    if missing.size:
        last = int(line[-1]) if m else 0
        where = f"after line {last}" if m else "the program has no motion block"
        k = missing.size
        probs.add(last, f"{where}: {k} CL point{'s have' if k != 1 else ' has'} no motion block "
                        f"(the first: {cl_where(int(missing[0]))})")
    n_needed = int(n - int(np.count_nonzero(repeat)) + n_marker)

    out_blocks = blocks(_LIMIT)

    def lim_text(k):
        b = out_blocks[k]
        shown, what = pose[b], "XYZBC"
        if output == "tcp":   # the travel limits hold for the pivot, which the tip words only imply
            mb, mc = np.radians(pose[b, 3] * machine.b_direction), np.radians(pose[b, 4] * machine.c_direction)
            shown = [*pivot(pose[b, :3], mb, mc, machine.l1_mm, machine.l2_mm), pose[b, 3], pose[b, 4]]
            what = ("pivot X", "pivot Y", "pivot Z", "B", "C")
        parts = []
        for a in range(5):
            if flags[b] >> (_LIMIT_SHIFT + a) & 1:
                unit, dec = ("mm", 4) if a < 3 else ("deg", 5)
                lo, hi = all_lims[a]
                parts.append(f"{what[a]} {float(shown[a]):.{dec}f} {unit} outside [{lo:g}, {hi:g}]")
        return f"line {line[b]}: " + ", ".join(parts)

    probs.add_many(line[out_blocks], lim_text, "blocks outside a machine limit")

    # Laser state per contour.
    cut_off = blocks(_CUT_OFF)
    move_on = blocks(_MOVE_ON)
    laser_wrong = blocks(_CUT_OFF | _MOVE_ON)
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

    # What the machine will do: times, G0 and dwell with the laser on, moves with no reason.
    slow = blocks(_TIME)

    def time_text(k):
        b = slow[k]
        if match[b] >= 0 and match[b] > 0 and contour[match[b]] >= 0 and contour[match[b] - 1] == contour[match[b]]:
            what = f"the cut to {cl_where(int(match[b]))} at {machine.feed_mm_min:g} mm/min"
        else:
            what = f"a laser-off move at the rapid feed {machine.rapid_mm_min:g} mm/min"
        mode = "G93" if nc.feed_mode[b] == 93 else "G94" if nc.motion[b] == 1 else "G0"
        return (f"line {line[b]}: runs {times[b]:.6g} s ({mode}), the model {model_times[b]:.6g} s for {what} "
                f"(eq 12): F word or feed mode wrong")

    probs.add_many(line[slow], time_text, "blocks with the wrong time")
    rapid_on = blocks(_RAPID_ON)
    probs.add_many(line[rapid_on], lambda k: f"line {line[rapid_on[k]]}: rapid move (G0) with the laser on",
                   "rapid moves with the laser on")
    stray = blocks(_STRAY)
    probs.add_many(line[stray], lambda k: (
        f"line {line[stray[k]]}: a laser-off move to X{pose[stray[k], 0]:.4f} Y{pose[stray[k], 1]:.4f} "
        f"Z{pose[stray[k], 2]:.4f} that is none of the moves the program has here (SPEC 8: the move to the "
        f"next CL point" + (", a retract or an approach along a tool axis" if moves else "") + ")"),
        "laser-off moves with no reason")
    dwell_on = _dwells_in_cuts(nc, machine)
    probs.add_many(dwell_on, lambda k: (
        f"line {dwell_on[k]}: dwell with the laser on inside a cut (only the pierce dwell, right after "
        f"{machine.nc.laser_on} and before the first move, may have the laser on)"), "dwells inside a cut")

    if not machine.cut.allow_swings:
        bad = _inadmissible(pose, match, laser, flags, contour, cl, machine, tol_deg)
        probs.add_many(line[bad], lambda k: (
            f"line {line[bad[k]]}: laser on through a block that is not admissible (SPEC 9: from B "
            f"{pose[bad[k] - 1, 3]:.5f} C {pose[bad[k] - 1, 4]:.5f} the tracked tool axis does not reach its "
            f"B {pose[bad[k], 3]:.5f} C {pose[bad[k], 4]:.5f}, or leaves a limit between the points: a swing "
            f"with the beam on; --allow-swings checks block ends only)"), "inadmissible laser-on blocks")

    problems = probs.sorted()
    return VerifyReport(
        ok=not problems, problems=problems, max_tip_mm=float(max_tip), max_axis_deg=float(max_axis),
        block_times=times, total_time_s=float(times.sum()), n_blocks=m, n_points=n,
        n_needed=n_needed, match=match, tip_mm=tip_dev, axis_deg=axis_dev,
        out_of_limits=out_blocks.astype(np.int64), laser_wrong=laser_wrong.astype(np.int64),
        dwell_time_s=nc.dwell_time_s, model_times=model_times, tol_mm=tol_mm, tol_deg=tol_deg, program=nc.path,
        cl_path=cl.path, machine=machine.name, between_tip_mm=between[:, 0], between_axis_deg=between[:, 1],
        swings=int(n_swing), output=output, tip_tol=tip_tol, axis_tol=axis_tol)


@njit(cache=True)
def _pair_blocks(laser, match, flags, contour, unknown):
    """The laser-on cutting blocks b of :func:`_inadmissible` (matched to CL point p = match[b] from
    p - 1, both of one contour, b and b - 1 of known poses) and their points: ``(blocks, points)``."""
    m = match.shape[0]
    sel = np.zeros(m, np.bool_)
    cnt = 0
    for b in range(1, m):
        p = match[b]
        if (laser[b] and p > 0 and (flags[b] & unknown) == 0 and contour[p] >= 0 and contour[p - 1] == contour[p]
                and (flags[b - 1] & unknown) == 0):
            sel[b] = True
            cnt += 1
    blk = np.empty(cnt, np.int64)
    pts = np.empty(cnt, np.int64)
    k = 0
    for b in range(1, m):
        if sel[b]:
            blk[k] = b
            pts[k] = match[b]
            k += 1
    return blk, pts


def _inadmissible(pose, match, laser, flags, contour, cl: CLData, machine: Machine, tol_deg: float) -> np.ndarray:
    """Laser-on cutting blocks (matched to CL point p from p-1, both of one contour, arriving from
    the block before) whose pose pair is not admissible (SPEC 9), the tracked end within
    ``tol_deg`` of the written one (its angles are rounded)."""
    from laserpose.core.admissible import block_admissible
    b, p = _pair_blocks(laser, match, flags, contour, _UNKNOWN)
    if b.size == 0:
        return b
    lim = np.array([v for pair in machine.part_limits for v in pair], float)   # NC words: part frame
    rad = np.radians
    ok = block_admissible(np.ascontiguousarray(cl.axis, float), np.ascontiguousarray(cl.xyz, float), p, b, pose,
                          int(machine.b_direction), int(machine.c_direction), math.radians(tol_deg),
                          math.radians(machine.singular_tol_deg), float(machine.l1_mm), float(machine.l2_mm), lim,
                          rad(np.array(machine.model_b_deg, float)), rad(np.array(machine.model_c_deg, float)))
    return b[~ok]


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
    return verify_program(nc, cl, machine, tol_mm, tol_deg, output, tip_tol, axis_tol, allow_swings)


_ISO_START = re.compile(r"\s*%[^\n]*\n(?:\s*(?:\([^\n]*\))?\s*\n)*\s*O\d+")
_SINUMERIK_WORDS = re.compile(r"^\s*(?:N\d+\s*)?(?:G70\b|G71\b|G700\b|G710\b|TRAORI\b)", re.M)
_DWELL_P = re.compile(r"\s*(?:N\d+\s*)?(G0*4)\s*P\s*([-+]?[\d.]+)", re.I)


def detect_dialect(text: str, path: str) -> str | None:
    """The dialect a program's text shows (``verify`` without ``--dialect``), or None.

    ISO/Fanuc: it starts with ``%`` and an ``O`` program number; Sinumerik: a ``;`` comment, or
    ``G70``/``G71``/``TRAORI`` in its first 64 kB. Cheap on a million lines (a search for one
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

