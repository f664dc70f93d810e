"""The compiled verifier and the bytes reader against independent references.

``verify_program_numpy`` below is the verifier as it was before the single
compiled pass (:func:`laserpose.nc.verify._replay_kernel`): vectorized numpy,
forward kinematics by :func:`laserpose.core.kinematics.forward`. It is kept here,
frozen, as the reference, with its own constants, problem list, tolerance checks
and report record (nothing from ``laserpose.nc.verify``): every report field of
the fast path must equal it (floats to 1e-9 relative; NaN where it has NaN), on
programs laserpose writes in the three dialects and on broken ones. ``parse_nc`` of the bytes must give
the same program, or the same error, as ``parse_nc`` of the text.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest
from numba import njit

from laserpose.core.kinematics import ANGLE_TOL, TRAVEL_TOL, forward
from laserpose.core.model import CLData
from laserpose.errors import InputError
from laserpose.machine import Machine, NCSettings
from laserpose.nc.parser import NCProgram, parse_nc
from laserpose.nc.verify import VerifyReport, verify_program

# ---------------------------------------------------------------------------
# the reference: the numpy verifier (frozen copy)
# ---------------------------------------------------------------------------

MAX_LISTED = 20                 # problems of one kind spelled out
SLACK = 1e-9                    # mm and deg on both tolerances
MARKER, EXTRA = -1, -2          # match of a retract/approach block, of a block left over
AT_CONTOUR_END, AT_CONTOUR_START, AT_PROGRAM_START, AT_PROGRAM_END, AT_INTERIOR = 1, 2, 4, 8, 16
TIME_REL = 1e-6                 # time tolerance: relative, and the rounding of F, X/Y/Z, B/C words
F_ROUND = 0.5e-4
POS_ROUND_MM = 0.5e-4
ANG_ROUND_RAD = math.radians(0.5e-5)


@dataclass(frozen=True)
class _Move:
    anchor: str
    where: int
    lift_mm: float
    pose: tuple | None = None
    shape: str = "along"


def _laser_off_moves(machine: Machine) -> list:
    """SPEC 8: the retract from a contour's last point, the approach to its first, along the tool axis;
    the approach from the clearance above the first point, the retract above the last, the park pose."""
    nc = machine.nc
    out = []
    if nc.retract_mm > 0:
        out += [_Move("last", AT_CONTOUR_END, nc.retract_mm), _Move("next", AT_CONTOUR_START, nc.retract_mm)]
    if nc.clearance_mm > 0:
        out += [_Move("next", AT_PROGRAM_START, nc.clearance_mm), _Move("last", AT_PROGRAM_END, nc.clearance_mm)]
    if nc.park is not None:
        out.append(_Move("last", AT_PROGRAM_END, 0.0, tuple(nc.park), "fixed"))
    r = machine.reconfigure_mm
    if r > 0:
        out += [_Move("last", AT_INTERIOR, r), _Move("last", AT_INTERIOR, r, None, "repose"),
                _Move("last", AT_INTERIOR, 0.0, None, "back")]
    return out


@dataclass
class RefReport:
    """The reference's report: the fields of a VerifyReport, by the same names."""

    ok: bool
    problems: list
    max_tip_mm: float
    max_axis_deg: float
    block_times: np.ndarray
    total_time_s: float
    n_blocks: int
    n_points: int
    n_needed: int
    match: np.ndarray
    tip_mm: np.ndarray
    axis_deg: np.ndarray
    out_of_limits: np.ndarray
    laser_wrong: np.ndarray
    dwell_time_s: float
    model_times: np.ndarray
    tol_mm: float
    tol_deg: float
    program: str
    cl_path: str
    machine: str
    # SPEC 9's check between the blocks: off where verify_program is given no tip/axis tolerance
    # (as in every call here; tests/test_between.py checks it), so no deviation, no swing, and the
    # machine's mode and [cut] tolerances reported
    between_tip_mm: np.ndarray
    between_axis_deg: np.ndarray
    swings: int
    output: str
    tip_tol: float
    axis_tol: float
    planned: dict | None = None     # SPEC 11: set by laserpose.verify only (the planner model)


def _check_tolerances(tol_mm, tol_deg, machine: Machine):
    for name, v in (("--tol-mm", tol_mm), ("--tol-deg", tol_deg)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise InputError(f"{name} must be a number, got {v!r}")
        if not math.isfinite(v) or v < 0:
            raise InputError(f"{name} must be a finite number >= 0, got {v!r}")


class _Problems:
    """Problems by kind with their NC lines, sorted by line; MAX_LISTED of a kind, then a count."""

    def __init__(self):
        self.items = []

    def add_many(self, lines, texts_of, kind):
        lines = np.asarray(lines)
        for k in range(min(len(lines), MAX_LISTED)):
            self.items.append((int(lines[k]), len(self.items), texts_of(k)))
        if len(lines) > MAX_LISTED:
            self.items.append((int(lines[MAX_LISTED]), len(self.items),
                               f"line {int(lines[MAX_LISTED])} and after: {len(lines) - MAX_LISTED} more {kind}"))

    def add(self, line, text):
        self.items.append((int(line), len(self.items), text))

    def sorted(self):
        return [t for _, _, t in sorted(self.items)]

@njit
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


def _match_ref(tip, ax, pose, laser, xyz, caxis, contour, repeat, moves, tol_mm, tol_deg, ptol):
    """CL point of every block (module notes of laserpose.nc.verify), plain Python: returns
    ``(match, stray, back, n_marker, next_point)`` (back: a reconfiguration's return to its point)."""
    m, n = len(tip), len(xyz)

    def dev(b, p):
        return float(np.linalg.norm(tip[b] - xyz[p])), float(_angle_deg(ax[b][None], caxis[p][None])[0])

    def within(b, p):
        d, a = dev(b, p)
        return d <= tol_mm and a <= ptol[p]

    def is_move(b, last, nxt):
        while 0 <= last < n - 1 and repeat[last + 1]:
            last += 1
        for mv in moves:
            a = last if mv.anchor == "last" else nxt
            if not (0 <= a < n):
                continue
            here = set()
            if a == 0 and last < 0:
                here.add(AT_PROGRAM_START)
            if a == n - 1 and a == last:
                here.add(AT_PROGRAM_END)
            if contour[a] >= 0 and (a == n - 1 or contour[a + 1] != contour[a]):
                here.add(AT_CONTOUR_END)
            if contour[a] >= 0 and (a == 0 or contour[a - 1] != contour[a]):
                here.add(AT_CONTOUR_START)
            if contour[a] >= 0 and not here & {AT_CONTOUR_START, AT_CONTOUR_END}:
                here.add(AT_INTERIOR)
            if not any(mv.where & w for w in here):
                continue
            if mv.shape == "back":
                if within(b, a):
                    return mv
                continue
            if mv.pose is not None:
                d = np.abs(pose[b] - np.asarray(mv.pose))
                if np.all(d[:3] <= tol_mm) and np.all(d[3:] <= tol_deg):
                    return mv
                continue
            s = float(np.dot(tip[b] - xyz[a], caxis[a]))
            off = float(np.linalg.norm(tip[b] - xyz[a] - s * caxis[a]))
            lo = mv.lift_mm - tol_mm if mv.shape == "repose" else tol_mm
            if lo <= s <= mv.lift_mm + tol_mm and off <= tol_mm and (mv.shape == "repose" or dev(b, a)[1] <= ptol[a]):
                return mv
        return None

    match = np.empty(m, np.int64)
    stray = np.zeros(m, bool)
    back = np.zeros(m, bool)
    n_marker = 0
    p = 0
    for b in range(m):
        pp = p
        if pp < n and repeat[pp]:
            q = pp
            while q < n and repeat[q]:
                q += 1
            if q < n and (not within(b, pp) or (within(b, q) and dev(b, q)[0] <= dev(b, pp)[0])):
                pp = q
        fits = pp < n and within(b, pp)
        mv = None if fits or laser[b] else is_move(b, p - 1, pp)
        if mv is not None:
            match[b] = MARKER
            n_marker += 1
            back[b] = mv.shape == "back"
        elif pp >= n:
            match[b] = EXTRA
        elif not fits and not laser[b] and b + 1 < m and (within(b + 1, pp)
                                                          or (not laser[b + 1] and is_move(b + 1, p - 1, pp))):
            match[b] = MARKER
            stray[b] = True
        else:
            match[b] = pp
            p = pp + 1
    return match, stray, back, n_marker, p


def _model_times_ref(match, stray, back, unknown, cutting, pose, tip, times, feed, g1, xyz, machine):
    """Model time of every block and the blocks off it (module notes of laserpose.nc.verify)."""
    m = len(match)
    model = np.full(m, np.nan)
    bad = np.zeros(m, bool)
    k = machine.k_dl_si
    acc_t = acc_r = 0.0
    last_b = last_pt = -1
    for b in range(m):
        acc_t += times[b]
        acc_r += times[b] * F_ROUND / feed[b] if g1[b] and feed[b] > 0 else 0.0
        timed = b > 0 and not stray[b] and match[b] != EXTRA and not unknown[b]
        tm = None
        if timed and cutting[b] and last_b >= 0:
            d = (xyz[match[b]] - xyz[last_pt]) / 1000.0
            r = np.radians(pose[b, 3:] - pose[last_b, 3:])
            tm = math.sqrt(d @ d + k * k * (r @ r)) / machine.feed_si
            allow = TIME_REL * tm + acc_r + 2 * math.sqrt(2) * k * ANG_ROUND_RAD / machine.feed_si
        elif timed and not cutting[b]:
            d = (tip[b] - tip[b - 1]) / 1000.0
            r = math.radians(math.hypot(*(pose[b, 3:] - pose[b - 1, 3:])))
            tm = math.sqrt(d @ d + k * k * r * r) / machine.rapid_si
            allow = (TIME_REL * tm + acc_r + 2 * (math.sqrt(3) * POS_ROUND_MM + (abs(machine.l1_mm) + abs(machine.l2_mm))
                                                  * ANG_ROUND_RAD) / 1000.0 / machine.rapid_si
                     + 2 * math.sqrt(2) * k * ANG_ROUND_RAD / machine.rapid_si)
        if tm is not None:
            model[b] = tm
            bad[b] = not abs(acc_t - tm) <= allow
        if match[b] >= 0 or match[b] == MARKER:
            acc_t = acc_r = 0.0
        if match[b] >= 0:
            last_b, last_pt = b, match[b]
        elif back[b]:      # back at the point after a re-pose: the next cut starts from this pose
            last_b = b
    return model, bad


def _angle_deg(a, b):
    """Angle between unit vectors row by row, degrees: atan2(|a x b|, a . b)."""
    cross = np.cross(a, b)
    return np.degrees(np.arctan2(np.linalg.norm(cross, axis=1), np.einsum("ij,ij->i", a, b)))


def verify_program_numpy(nc: NCProgram, cl: CLData, machine: Machine, tol_mm: float = 0.001,
                         tol_deg: float = 0.001) -> RefReport:
    """The verifier as it was (numpy); the same arguments and report fields as :func:`verify_program`."""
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
    laser = np.asarray(nc.laser_for(machine.nc.laser_on, machine.nc.laser_off), bool)
    contour = np.asarray(cl.contour, np.int64)
    # a singular CL axis (SPEC 2: polar angle <= singular_tol_deg) lets its pose's axis be off by that much
    singular = np.degrees(np.arctan2(np.hypot(caxis[:, 0], caxis[:, 1]), caxis[:, 2])) <= machine.singular_tol_deg
    ptol = np.where(singular, max(tol_deg, machine.singular_tol_deg), tol_deg) + SLACK
    match, stray, back, n_marker, p_end = _match_ref(tip, ax, pose, laser, xyz, caxis, contour, repeat,
                                               _laser_off_moves(machine), tol_mm + SLACK, tol_deg + SLACK, ptol)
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
    within = (tip_dev[matched] <= tol_mm + SLACK) & (axis_dev[matched] <= ptol[mp])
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
    n_needed = int(n - repeat.sum() + n_marker)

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
    cutting = np.zeros(m, bool)
    checked = (match != EXTRA) & ~stray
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

    # Block times, and what the machine will do.
    times = _block_times(nc, pose, tip, machine)
    model, slow = _model_times_ref(match, stray, back, unknown.any(axis=1), cutting, pose, tip, times,
                                   np.asarray(nc.feed, float), np.asarray(nc.motion) == 1, xyz, machine)
    slow = np.flatnonzero(slow)

    def time_text(k):
        b = slow[k]
        if cutting[b]:
            what = f"the cut to {cl_where(int(match[b]))} at {machine.feed_mm_min:g} mm/min"
        else:
            what = f"a laser-off move at the rapid feed {machine.rapid_mm_min:g} mm/min"
        mode = "G93" if nc.feed_mode[b] == 93 else "G94" if nc.motion[b] == 1 else "G0"
        return (f"line {line[b]}: runs {times[b]:.6g} s ({mode}), the model {model[b]:.6g} s for {what} "
                f"(eq 12): F word or feed mode wrong")

    probs.add_many(line[slow], time_text, "blocks with the wrong time")
    rapid_on = np.flatnonzero((np.asarray(nc.motion) == 0) & laser)
    probs.add_many(line[rapid_on], lambda k: f"line {line[rapid_on[k]]}: rapid move (G0) with the laser on",
                   "rapid moves with the laser on")
    st = np.flatnonzero(stray)
    probs.add_many(line[st], lambda k: (
        f"line {line[st[k]]}: a laser-off move to X{pose[st[k], 0]:.4f} Y{pose[st[k], 1]:.4f} "
        f"Z{pose[st[k], 2]:.4f} that is none of the moves the program has here (SPEC 8: the move to the "
        f"next CL point" + (", a retract or an approach along a tool axis" if _laser_off_moves(machine) else "")
        + ")"), "laser-off moves with no reason")
    dwell_on = _dwells_in_cuts_ref(nc, laser, machine)
    probs.add_many(dwell_on, lambda k: (
        f"line {dwell_on[k]}: dwell with the laser on inside a cut (only the pierce dwell, right after "
        f"{machine.nc.laser_on} and before the first move, may have the laser on)"), "dwells inside a cut")
    # The modal state (issue 23) is no part of the replay: its checks (laserpose.nc.modal, tested
    # against edited programs in test_robustness3.py) run here on the reference's own match.
    from laserpose.nc import modal
    out = machine.nc.output
    modal.check_tcp(nc, machine, out, probs)
    modal.check_g64(nc, machine.cut.tip_tol_mm, probs)
    modal.check_m_codes(nc, machine, probs)
    modal.check_laser(nc, machine, probs)
    modal.check_dwells(nc, probs)
    modal.check_retracts(nc, cl, machine, out, match, tol_mm, probs, cl_where)
    problems = probs.sorted()
    return RefReport(
        ok=not problems, problems=problems, max_tip_mm=max_tip, max_axis_deg=max_axis,
        block_times=times, model_times=model, total_time_s=float(times.sum()), n_blocks=m, n_points=n,
        n_needed=n_needed, match=match, tip_mm=tip_dev, axis_deg=axis_dev,
        out_of_limits=out_blocks.astype(np.int64), laser_wrong=laser_wrong.astype(np.int64),
        dwell_time_s=nc.dwell_time_s, tol_mm=tol_mm, tol_deg=tol_deg, program=nc.path,
        cl_path=cl.path, machine=machine.name, between_tip_mm=np.full(m, np.nan),
        between_axis_deg=np.full(m, np.nan), swings=0, output=machine.nc.output, tip_tol=machine.cut.tip_tol_mm,
        axis_tol=machine.cut.axis_tol_deg)


def _dwells_in_cuts_ref(nc: NCProgram, laser, machine: Machine) -> np.ndarray:
    """Dwell lines with the laser on after a motion block of the same laser-on stretch (a line loop)."""
    from laserpose.nc.parser import m_code_number
    on, off = m_code_number(machine.nc.laser_on), m_code_number(machine.nc.laser_off)
    events = sorted([(int(ln), "m", int(c)) for ln, c in zip(nc.m_line, nc.m_code) if c in (on, off)]
                    + [(int(ln), "b", 0) for ln in nc.line] + [(int(ln), "d", 0) for ln in nc.dwell_line],
                    key=lambda e: (e[0], "mbd".index(e[1])))
    lit, moved, out = False, False, []
    for ln, kind, code in events:
        if kind == "m":
            lit, moved = code == on, False
        elif kind == "b":
            moved = True
        elif lit and moved:
            out.append(ln)
    return np.asarray(out, np.int64)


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



# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------

from test_verify import MACHINE, POSES, _two_contours, cl_of, program  # noqa: E402  (shared fixtures)

_FLOATS = ("max_tip_mm", "max_axis_deg", "total_time_s", "dwell_time_s")
_EXACT = ("ok", "problems", "n_blocks", "n_points", "n_needed", "tol_mm", "tol_deg", "program", "cl_path",
          "machine", "swings", "output", "tip_tol", "axis_tol", "planned")
_ARRAYS = ("match", "out_of_limits", "laser_wrong")
_FLOAT_ARRAYS = ("block_times", "model_times", "tip_mm", "axis_deg", "between_tip_mm", "between_axis_deg")


def assert_same_report(fast: VerifyReport, ref: RefReport):
    """Every field equal; floats to 1e-9 relative (deviations near 0 to 1e-9 absolute), NaN where NaN."""
    for f in _EXACT:
        assert getattr(fast, f) == getattr(ref, f), f
    for f in _FLOATS:
        assert getattr(fast, f) == pytest.approx(getattr(ref, f), rel=1e-9, abs=1e-9), f
    for f in _ARRAYS:
        a, b = getattr(fast, f), getattr(ref, f)
        assert a.dtype == b.dtype and np.array_equal(a, b), f
    for f in _FLOAT_ARRAYS:
        a, b = getattr(fast, f), getattr(ref, f)
        assert a.shape == b.shape, f
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=f)
    fields = set(_FLOATS + _EXACT + _ARRAYS + _FLOAT_ARRAYS)
    assert fields == set(RefReport.__dataclass_fields__) == set(VerifyReport.__dataclass_fields__)


def both(text, cl, machine=MACHINE, dialect="auto", **tol):
    """Parse ``text`` (str and bytes must agree), verify it both ways, compare; the fast report."""
    nc = parse_nc(text, "p.ngc", dialect=dialect, laser_on=machine.nc.laser_on, laser_off=machine.nc.laser_off)
    assert_same_program(nc, parse_nc(text.encode(), "p.ngc", dialect=dialect, laser_on=machine.nc.laser_on,
                                     laser_off=machine.nc.laser_off))
    fast = verify_program(nc, cl, machine, **tol)
    assert_same_report(fast, verify_program_numpy(nc, cl, machine, **tol))
    return fast


def assert_same_program(a: NCProgram, b: NCProgram):
    for f in a.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f
        else:
            assert x == y, f


def _loops(k=4, npts=40, seed=0):
    """k tilted circles, with a via point between them and one repeated point: CL data of ~k*npts points."""
    rng = np.random.default_rng(seed)
    xyz, ax, contour = [], [], []
    th = np.linspace(0, 2 * np.pi, npts)
    for j in range(k):
        c = rng.uniform([800, 600, 100], [3500, 1800, 150])
        r = rng.uniform(30, 150)
        tilt = rng.uniform(0, 0.6)
        xyz.append(np.column_stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th), np.full(npts, c[2])]))
        ax.append(np.column_stack([tilt * np.cos(th + j), tilt * np.sin(th + j), np.ones(npts)]))
        contour.append(np.full(npts, j))
        if j < k - 1:
            xyz.append(c[None] + [0, 0, 20.0])
            ax.append([[0.0, 0.1, 1.0]])
            contour.append([-1])
    xyz[0] = np.vstack([xyz[0][:5], xyz[0][4:]])   # a repeat (SPEC 6 writes no block for it)
    ax[0] = np.vstack([ax[0][:5], ax[0][4:]])
    contour[0] = np.r_[contour[0][:5], contour[0][4:]]
    return CLData.from_arrays(np.vstack(xyz), np.vstack(ax), np.concatenate(contour),
                              [f"c{j}" for j in range(k)], path="loops.csv")


def _written(dialect, retract=0.0, block_numbers=False, rapid="g1", cl=None):
    """A program laserpose writes for ``cl``: (text, CL data, machine, plan result)."""
    from laserpose.nc import post
    from laserpose.core.program import optimize
    m = MACHINE.with_changes(nc=NCSettings(dialect=dialect, retract_mm=retract, pierce_dwell_s=0.25))
    cl = _loops() if cl is None else cl
    res = optimize(cl, m)
    opts = post.NCOptions(rapid=rapid, retract_mm=retract, pierce_dwell_s=0.25, block_numbers=block_numbers)
    return post.write_program(res, post.DIALECTS[dialect], opts).decode(), cl, m, res


def _motion_lines(text):
    lines = text.split("\n")
    return lines, [k for k, s in enumerate(lines) if re.search(r"\bG[01]\b.*X", s) or s.lstrip("N0123456789 ").startswith("X")]


# ---------------------------------------------------------------------------
# programs laserpose writes
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso", "sinumerik"])
@pytest.mark.parametrize(("retract", "block_numbers", "rapid"),
                         [(0.0, False, "g1"), (5.0, True, "g1"), (0.0, True, "g0"), (5.0, False, "g0")])
def test_written_programs_match_reference(dialect, retract, block_numbers, rapid):
    text, cl, m, _ = _written(dialect, retract, block_numbers, rapid)
    rep = both(text, cl, m, dialect)
    assert rep.ok, rep.problems
    assert ((rep.match == -1).sum() > 0) == (retract > 0)      # retract/approach blocks
    both(text, _two_contours(), m, dialect)            # the wrong CL data: many problems


def _mutations(text, rng):
    """Broken variants of a written program: (name, text)."""
    lines, mot = _motion_lines(text)
    out = []

    def with_lines(new):
        return "\n".join(new)

    for name, k in (("first", mot[0]), ("middle", mot[len(mot) // 2]), ("last", mot[-1])):
        s = lines[k]
        for delta in (0.0005, 0.01, 3.0):
            t = re.sub(r"X(-?\d+\.\d+)", lambda mm: f"X{float(mm.group(1)) + delta:.4f}", s, count=1)
            out.append((f"x+{delta}@{name}", with_lines(lines[:k] + [t] + lines[k + 1:])))
        t = re.sub(r"C(-?\d+\.\d+)", lambda mm: f"C{float(mm.group(1)) + 0.01:.5f}", s, count=1)
        out.append((f"c+0.01@{name}", with_lines(lines[:k] + [t] + lines[k + 1:])))
        out.append((f"delete@{name}", with_lines(lines[:k] + lines[k + 1:])))
        out.append((f"duplicate@{name}", with_lines(lines[:k + 1] + [s] + lines[k + 1:])))
    ks = sorted(rng.choice(mot, 30, replace=False))
    out.append(("perturb-30", with_lines([re.sub(r"Y(-?\d+\.\d+)", lambda mm: f"Y{float(mm.group(1)) + 0.2:.4f}", s)
                                          if k in ks else s for k, s in enumerate(lines)])))
    out.append(("delete-30", with_lines([s for k, s in enumerate(lines) if k not in ks])))
    out.append(("no-laser-on", text.replace("M3\n", "\n").replace("M03\n", "\n")))
    out.append(("laser-always-on", text.replace("M5\n", "\n").replace("M05\n", "\n")))
    out.append(("no-B-first", with_lines(lines[:mot[0]] + [re.sub(r" B-?\d+\.\d+", "", lines[mot[0]])]
                                         + lines[mot[0] + 1:])))
    out.append(("no-axes-first", with_lines(lines[:mot[0]] + [re.sub(r" [YZBC]-?\d+\.\d+", "", lines[mot[0]])]
                                            + lines[mot[0] + 1:])))
    out.append(("G20", text.replace("G21", "G20", 1).replace("G71", "G70", 1)))
    out.append(("G94", text.replace("G93", "G94")))
    out.append(("truncated", with_lines(lines[:mot[len(mot) // 3]] + ["M2"])))
    return out


@pytest.mark.parametrize("dialect", ["linuxcnc", "iso", "sinumerik"])
def test_broken_programs_match_reference(dialect):
    text, cl, m, _ = _written(dialect, retract=5.0, block_numbers=dialect != "iso")
    rng = np.random.default_rng(3)
    failed = 0
    for name, bad in _mutations(text, rng):
        try:
            rep = both(bad, cl, m, dialect)
        except InputError as exc:        # e.g. G94 without a feed: the bytes give the same error
            with pytest.raises(InputError) as info:
                parse_nc(bad.encode(), "p.ngc", dialect=dialect)
            assert str(info.value) == str(exc), name
            continue
        failed += not rep.ok
    assert failed >= 20


def test_other_machines_and_tolerances_match_reference():
    text, cl, m, _ = _written("linuxcnc", retract=5.0)
    narrow = m.with_changes(x_mm=(0.0, 2000.0), y_mm=(700.0, 2500.0), z_mm=(0.0, 300.0), b_deg=(-10.0, 10.0),
                            c_deg=(-90.0, 90.0))
    assert not both(text, cl, narrow).ok
    both(text, cl, m.with_changes(nc=NCSettings(laser_on="M10", laser_off="M11")))
    both(text, cl, m.with_changes(rapid_mm_min=5000.0, k_dl_mm_per_rad=0.0))
    for tol in ({"tol_mm": 0.0}, {"tol_mm": 1e-4, "tol_deg": 0.001}, {"tol_mm": 50.0, "tol_deg": 30.0}):
        both(text, cl, m, **tol)
    few = CLData.from_arrays(cl.xyz[:50], cl.axis[:50], cl.contour[:50], cl.labels, path="few.csv")
    both(text, few, m)                                              # blocks left over
    more = CLData.from_arrays(np.vstack([cl.xyz, cl.xyz[:7]]), np.vstack([cl.axis, cl.axis[:7]]),
                              np.r_[cl.contour, cl.contour[:7]], cl.labels, path="more.csv")
    both(text, more, m)                                             # CL points left without a block
    both("G21 G90\nM2\n", cl, m)                                    # no motion block at all


def test_hand_written_programs_match_reference():
    cl = cl_of(POSES)
    both(program(POSES), cl)
    both(program(POSES[:3] + [POSES[2]] * 3 + POSES[3:]), cl)
    both(program(POSES).replace("G93", "G94 G20"), cl)
    both("G21 G90 G94\nG0 X0 Y0 Z0 B0 C0\nG1 X3 Y4 F600\nG1 B30 C40 F100\nG1 X6 Y8 B0 C0 F300\nG1 X6\n"
         "G20 G1 X1 Y0 F10\nM2\n", CLData.from_arrays(np.zeros((1, 3)), [[0, 0, 1]]))
    both("G21 G90\nG0 X1000 Y1000 Z500 B0 C0\nG0 X1300\nG0 C90\nG4 P1.5\nM2\n", cl)


@pytest.mark.parametrize("seed", range(6))
def test_random_block_arrays_match_reference(seed):
    """Hand-made NCProgram arrays (NaN axes, zero and NaN feeds, markers, G0/G1, G93/G94, inch) and CL repeats."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    xyz = rng.uniform([0, 0, 0], [4000, 2400, 900], (n, 3))
    ax = rng.normal(size=(n, 3))
    ax[:, 2] = np.abs(ax[:, 2]) + 0.3
    ax /= np.linalg.norm(ax, axis=1)[:, None]
    rep = rng.random(n) < 0.2
    rep[0] = False
    for k in np.flatnonzero(rep):
        xyz[k], ax[k] = xyz[k - 1], ax[k - 1]
    contour = np.where(rng.random(n) < 0.1, -1, rng.integers(0, 3, n))
    cl = CLData.from_arrays(xyz, ax, contour, ["a", "b", "c"], path="r.csv")
    m = int(n + rng.integers(-n // 3 - 1, n // 3 + 2)) if n > 3 else n
    m = max(m, 0)
    src = rng.integers(0, n, m) if rng.random() < 0.3 else np.minimum(np.arange(m), n - 1)
    b = np.radians(rng.uniform(-140, 140, m))
    c = np.radians(rng.uniform(-370, 370, m))
    tips = xyz[src]
    pose = np.column_stack([tips[:, 0] + 800 * np.sin(b), tips[:, 1], tips[:, 2] + 800 * np.cos(b),
                            np.degrees(b), np.degrees(c)])
    good = rng.random(m) < 0.5
    from laserpose.core.kinematics import pivot
    bb, cc = np.radians(pose[:, 3]), np.radians(pose[:, 4])
    piv = np.column_stack(pivot(tips, bb, cc, MACHINE.l1_mm, MACHINE.l2_mm))
    pose[good, :3] = piv[good]
    pose[rng.random((m, 5)) < 0.03] = np.nan
    pose[rng.random((m, 5)) < 0.05] = 0.0
    feed = rng.choice([0.0, np.nan, 1.0, 60.0, 5000.0], m)
    nc = NCProgram(path="r.ngc", line=np.arange(m, dtype=np.int64) * 2 + 3,
                   motion=rng.integers(0, 2, m).astype(np.int8),
                   feed_mode=rng.choice([93, 94], m).astype(np.int16), feed=feed, pose=pose,
                   laser=rng.random(m) < 0.5, marker=rng.random(m) < 0.05, inch=rng.random(m) < 0.1)
    for tol in ({}, {"tol_mm": 0.5, "tol_deg": 0.2}):
        with np.errstate(all="ignore"):
            ref = verify_program_numpy(nc, cl, MACHINE, **tol)
        assert_same_report(verify_program(nc, cl, MACHINE, **tol), ref)


def test_one_block_and_empty_cl():
    cl = cl_of(POSES[:1])
    both(program(POSES[:1]), cl)
    both(program(POSES[:2]), cl)


# ---------------------------------------------------------------------------
# parse_nc of bytes
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("text", [
    "G0 X1.2.3\n", "G0 X1 (abc\n", "G0 X1\nG7000\n", "G1 X1\n", "G0 X1 X2\n", "(é) G0 X1 G7000\n",
    "(cl data é.csv)\nG0 X1 Y2 Z3 B4 C5\nG1 X2 F1 A3\n", "G0 X1é\n", "(ü)\nG0 X1\n%\nG0 X2\n",
    "G93 G1 X1 F1\nG1 X2\n", "G0 X" + "9" * 400 + "\n", "X1.23456789012345678901234 M2.0000000000000000000001\nX2\n",
    "N10 G0 X1\r\nN20 G1 X2 F10 (retract)\r\nM30\r\n",
])
def test_bytes_and_text_parse_alike(text):
    try:
        a = parse_nc(text, "p.ngc")
    except InputError as exc:
        with pytest.raises(InputError) as info:
            parse_nc(text.encode(), "p.ngc")
        assert str(info.value) == str(exc)
        return
    assert_same_program(a, parse_nc(text.encode(), "p.ngc"))


def test_bytes_must_be_utf8():
    with pytest.raises(UnicodeDecodeError):
        parse_nc(b"(\xff)\nG0 X1\n", "p.ngc")


def test_check_written_program():
    from laserpose.errors import VerifyError
    from laserpose.nc.checks import check_written_program
    text, cl, m, res = _written("linuxcnc")
    check_written_program(text.encode(), res, "out.ngc", "linuxcnc")
    lines, mot = _motion_lines(text)
    bad = "\n".join(lines[:mot[3]] + lines[mot[3] + 1:]).encode()
    ref = verify_program_numpy(parse_nc(bad.decode(), "out.ngc", dialect="linuxcnc"), res.cl, m)
    with pytest.raises(VerifyError) as info:
        check_written_program(bad, res, "out.ngc", "linuxcnc")
    assert str(info.value) == "out.ngc: the written program fails verification: " + "; ".join(ref.problems[:3])
