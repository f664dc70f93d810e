"""What ``laserpose verify`` found, and its wording: :class:`VerifyReport` and the problem list."""


from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from laserpose.errors import VerifyError
from laserpose.nc.matching import MARKER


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
