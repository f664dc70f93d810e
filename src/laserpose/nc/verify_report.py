"""What ``laserpose verify`` found, and its wording: :class:`VerifyReport`, the problem list
(:class:`_Problems`) and the wording of the replay's flags by concern (``report_*``: the matching,
the machine limits, the laser, what the machine will do, admissibility)."""


from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from laserpose.core.kinematics import pivot
from laserpose.errors import VerifyError
from laserpose.nc.matching import (
    _BETWEEN, _CHORD, _CUT_OFF, _LIMIT, _LIMIT_SHIFT, MARKER, _MOVE_ON, _OFF, _ORDER, _RAPID_ON, _STRAY, _SWING, _TIME,
    _UNKNOWN,
)


#: At most this many problems of one kind are listed; the rest are counted.
MAX_LISTED = 20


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
    planned: dict | None = None       # SPEC 11: the program on the controller's planner model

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
        if self.planned is not None:
            c = self.planned
            lines.append(f"  planned motion ({c['planner']}): {c['time_s']:.3f} s on the controller, tip "
                         f"{c['max_tip_deviation_mm']:.6f} mm (bound {c['tip_bound_mm']:g} mm), axis "
                         f"{c['max_axis_deviation_deg']:.6f} deg (bound {c['axis_bound_deg']:g} deg), laser on")
        cone = getattr(self, "cone_deg", 0.0)     # set by a verify with the cone (SPEC 12)
        if cone > 0:
            lines.insert(3, f"  beam tilt           {self.max_beam_tilt_deg:.6f} deg from the CL axes at most "
                            f"(cone {cone:g} deg; the tool axes reached are the reference between)")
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


# ---------------------------------------------------------------------------
# the wording of what the replay found (laserpose.nc.replay.Replay), by concern
# ---------------------------------------------------------------------------


def cl_where(cl, p: int) -> str:
    """CL point ``p`` as the problems name it: its index, file and line."""
    return f"CL point {p} ({cl.path}:{int(cl.lines[p])})"


def report_matching(probs: _Problems, r, cl, tol_mm: float, tol_deg: float, tip_tol: float,
                    axis_tol: float) -> int:
    """The problems of the matching of blocks to CL points.

    Parameters
    ----------
    probs : _Problems
        Gets the blocks with an unknown axis, those out of tolerance at their ends or between them
        (a swing apart), inner blocks off their segment or out of order, and the blocks or CL points
        left over.
    r : Replay
        What the replay found (:func:`laserpose.nc.replay.replay_program`).
    cl : CLData
    tol_mm, tol_deg, tip_tol, axis_tol : float
        The tolerances, as the messages name them.

    Returns
    -------
    int
        Blocks the CL data needs: its points but the repeats, and the retract/approach blocks.
    """
    line, flags, match, m, n = r.line, r.flags, r.match, len(r.line), cl.n
    unk_blocks = r.blocks(_UNKNOWN)
    probs.add_many(line[unk_blocks], lambda k: (
        f"line {line[unk_blocks[k]]}: "
        + ", ".join("XYZBC"[a] for a in range(5) if flags[unk_blocks[k]] >> a & 1)
        + " not known yet (no word for it before this block)"), "blocks with an unknown axis")

    off = r.blocks(_OFF)

    def chord_text(b):
        d = r.chord_end[b]
        return "" if not np.isfinite(d) else (f"; off the chord of its CL segment by {d:.6f} mm "
                                              f"(tolerance {tip_tol:g} mm)")

    probs.add_many(line[off], lambda k: (
        f"line {line[off[k]]}: tip {r.tip_dev[off[k]]:.6f} mm and tool axis {r.axis_dev[off[k]]:.6f} deg "
        f"from {cl_where(cl, int(match[off[k]]))} (tolerance {tol_mm:g} mm, {tol_deg:g} deg)"
        + chord_text(off[k])), "blocks out of tolerance")

    def seg_of(b):
        return int(-3 - match[b]) if match[b] <= -3 else int(match[b])

    for mask, what in ((_BETWEEN, "out of tolerance between its ends"),
                       (_SWING, "a swing: its end is not the pose tracking reaches (not admissible)")):
        bad = r.blocks(mask)
        probs.add_many(line[bad], lambda k, bad=bad, what=what: (
            f"line {line[bad[k]]}: {what}: tip {r.between[bad[k], 0]:.6f} mm off the chord, tool axis "
            f"{r.between[bad[k], 1]:.6f} deg off a(u) of the CL segment into {cl_where(cl, seg_of(bad[k]))} "
            f"(tolerance {tip_tol:g} mm, {axis_tol:g} deg)"), f"blocks {what}")
    chord = r.blocks(_CHORD)
    probs.add_many(line[chord], lambda k: (
        f"line {line[chord[k]]}: an inner block off its CL segment (into {cl_where(cl, seg_of(chord[k]))}): its "
        f"tool axis is more than {axis_tol:g} deg from a(u) there"), "inner blocks off their segment")
    order = r.blocks(_ORDER)
    probs.add_many(line[order], lambda k: (
        f"line {line[order[k]]}: an inner block out of order on the chord of the CL segment into "
        f"{cl_where(cl, seg_of(order[k]))} (not after the block before it)"), "inner blocks out of order")

    # Block count.
    if r.n_extra:
        k = r.n_extra
        probs.add(line[r.first_extra], f"line {line[r.first_extra]}: {k} motion block{'s' if k != 1 else ''} "
                  f"from here on {'match' if k != 1 else 'matches'} no CL point (the CL data has {n} points)")
    p_end = r.p_end
    missing = np.flatnonzero(~r.repeat[p_end:]) + p_end if p_end < n else np.zeros(0, np.int64)
    if missing.size:
        last = int(line[-1]) if m else 0
        where = f"after line {last}" if m else "the program has no motion block"
        k = missing.size
        probs.add(last, f"{where}: {k} CL point{'s have' if k != 1 else ' has'} no motion block "
                        f"(the first: {cl_where(cl, int(missing[0]))})")
    return int(n - int(np.count_nonzero(r.repeat)) + r.n_marker)


def report_limits(probs: _Problems, r, machine, output: str) -> np.ndarray:
    """The blocks outside a machine limit (the part frame's: NC words are in it), each axis out named
    with its value and range (in ``tcp`` output the pivot's X Y Z, which the travel limits hold for).
    Returns those blocks (int64)."""
    line, pose, flags = r.line, r.pose, r.flags
    all_lims = machine.part_limits + (machine.b_deg, machine.c_deg)
    out_blocks = r.blocks(_LIMIT)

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
    return out_blocks.astype(np.int64)


def report_laser(probs: _Problems, r, cl, machine) -> np.ndarray:
    """The laser state per contour: cutting blocks with the laser off (counted by contour) and laser-off
    moves (the first one, between contours, through via points, retracts and approaches) with it on.
    Returns the blocks with the wrong laser state (int64)."""
    line, match, contour = r.line, r.match, r.contour
    cut_off = r.blocks(_CUT_OFF)
    move_on = r.blocks(_MOVE_ON)
    laser_wrong = r.blocks(_CUT_OFF | _MOVE_ON)
    if cut_off.size:
        k_of = contour[match[cut_off]]
        for k in np.unique(k_of):
            sel = cut_off[k_of == k]
            probs.add(line[sel[0]], f"line {line[sel[0]]}: laser off on {sel.size} cutting block"
                      f"{'s' if sel.size != 1 else ''} of contour {cl.labels[k]!r} "
                      f"(first at {cl_where(cl, int(match[sel[0]]))}; laser on is {machine.nc.laser_on})")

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
            what += f" (to {cl_where(cl, p)})"
        return f"line {line[b]}: laser on during {what}; laser off is {machine.nc.laser_off}"

    probs.add_many(line[move_on], on_text, "moves with the laser on")
    return laser_wrong.astype(np.int64)


def report_machine_run(probs: _Problems, r, nc, cl, machine, dwell_on: np.ndarray) -> None:
    """What the machine will do (issue 13): blocks whose time is not the model's (eq 12), rapid moves
    with the laser on, laser-off moves with no reason, and the dwells ``dwell_on`` (NC lines) with the
    laser on inside a cut."""
    line, pose, match, contour, times = r.line, r.pose, r.match, r.contour, r.times
    slow = r.blocks(_TIME)

    def time_text(k):
        b = slow[k]
        if match[b] >= 0 and match[b] > 0 and contour[match[b]] >= 0 and contour[match[b] - 1] == contour[match[b]]:
            what = f"the cut to {cl_where(cl, int(match[b]))} at {r.cut_feed[match[b]] * 60000.0:g} mm/min"
        else:
            what = f"a laser-off move at the rapid feed {machine.rapid_mm_min:g} mm/min"
        mode = "G93" if nc.feed_mode[b] == 93 else "G94" if nc.motion[b] == 1 else "G0"
        return (f"line {line[b]}: runs {times[b]:.6g} s ({mode}), the model {r.model_times[b]:.6g} s for {what} "
                f"(eq 12): F word or feed mode wrong")

    probs.add_many(line[slow], time_text, "blocks with the wrong time")
    rapid_on = r.blocks(_RAPID_ON)
    probs.add_many(line[rapid_on], lambda k: f"line {line[rapid_on[k]]}: rapid move (G0) with the laser on",
                   "rapid moves with the laser on")
    stray = r.blocks(_STRAY)
    probs.add_many(line[stray], lambda k: (
        f"line {line[stray[k]]}: a laser-off move to X{pose[stray[k], 0]:.4f} Y{pose[stray[k], 1]:.4f} "
        f"Z{pose[stray[k], 2]:.4f} that is none of the moves the program has here (SPEC 8: the move to the "
        f"next CL point" + (", a retract or an approach along a tool axis" if r.moves else "") + ")"),
        "laser-off moves with no reason")
    probs.add_many(dwell_on, lambda k: (
        f"line {dwell_on[k]}: dwell with the laser on inside a cut (only the pierce dwell, right after "
        f"{machine.nc.laser_on} and before the first move, may have the laser on)"), "dwells inside a cut")


def report_inadmissible(probs: _Problems, r, bad: np.ndarray, bad_from: np.ndarray) -> None:
    """The laser-on blocks ``bad`` whose pose pair (from the blocks ``bad_from``) is not admissible
    (SPEC 9: a swing with the beam on)."""
    line, pose = r.line, r.pose
    probs.add_many(line[bad], lambda k: (
        f"line {line[bad[k]]}: laser on through a block that is not admissible (SPEC 9: from B "
        f"{pose[bad_from[k], 3]:.5f} C {pose[bad_from[k], 4]:.5f} the tracked tool axis does not reach its "
        f"B {pose[bad[k], 3]:.5f} C {pose[bad[k], 4]:.5f}, or leaves a limit between the points: a swing "
        f"with the beam on; --allow-swings checks block ends only)"), "inadmissible laser-on blocks")
