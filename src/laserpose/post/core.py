"""The shared post-processor: program structure, blocks and number formats (SPEC 6, 8).

A dialect only says how comments, dwell, start and end look. Motion blocks
are formatted in bulk (:mod:`laserpose.textfmt`): a million blocks must not
take a Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from laserpose import __version__
from laserpose.energy import CUT
from laserpose.plan import Result


@dataclass(frozen=True)
class Dialect:
    """How one controller family writes the parts that differ."""

    name: str
    comment_open: str
    comment_close: str
    dwell: Callable[[float], str]
    start: tuple[str, ...] = ()
    preamble: tuple[str, ...] = ()
    postamble: tuple[str, ...] = ()
    end: tuple[str, ...] = ()

    def comment(self, text: str) -> str:
        """A comment line; parentheses in the text are replaced (no nesting in LinuxCNC)."""
        text = text.replace("(", "[").replace(")", "]").replace("\n", " ").replace("\r", " ")
        return f"{self.comment_open}{text}{self.comment_close}"


@dataclass(frozen=True)
class NCOptions:
    """Choices of one program: rapid style, block numbers, laser codes, dwell, retract."""

    rapid: str = "g1"            # "g1" (G1 at the rapid feed in G93) or "g0"
    block_numbers: bool = False
    laser_on: str = "M3"
    laser_off: str = "M5"
    pierce_dwell_s: float = 0.0
    retract_mm: float = 0.0
    header: tuple[str, ...] = field(default_factory=tuple)


def _fmt_rows(prefix: str, values: np.ndarray, decimals, suffix: str = "") -> list[str]:
    from laserpose.textfmt import fixed_lines
    if len(values) == 0:
        return []
    names = [" X", " Y", " Z", " B", " C", " F"][: values.shape[1]]
    prefixes = [(prefix + names[0]).encode()] + [nm.encode() for nm in names[1:]]
    text = fixed_lines(prefixes, np.ascontiguousarray(values, dtype=float), list(decimals),
                       (suffix + "\n").encode())
    return text.decode("ascii").splitlines()


POSE_DECIMALS = (4, 4, 4, 5, 5)
FEED_DECIMALS = 4


def write_program(res: Result, dialect: Dialect, opts: NCOptions) -> bytes:
    """The NC program of a result, as bytes.

    G0 to the pose of point 0, laser on (and pierce dwell), G93, then one
    ``G1 X Y Z B C F`` block per later point with ``F = 60 / t_s`` (block time
    t_s in s, SPEC 6), repeated points without a block; between contours:
    laser off, retract, rapid blocks through the via points, approach, laser
    on (SPEC 8). X, Y, Z with 4 decimals, B and C with 5, F with 4.
    """
    cl = res.cl
    m = res.machine
    out: list[str] = list(dialect.start)
    c = dialect.comment
    out.append(c(f"laserpose {__version__}: machine {m.name}, method {res.method}, "
                 f"kinetic {res.mode}"))
    out.append(c(f"CL data {cl.path}: {cl.n} points, {len(cl.labels)} contours"))
    out.append(c(f"total energy {res.energy.sum():.6f} J, cycle time {res.time.sum():.6f} s, "
                 f"feed {m.feed_mm_min:g} mm/min, G93 inverse time"))
    for h in opts.header:
        out.append(c(h))
    out.extend(dialect.preamble)

    pose = np.column_stack([res.X, res.Y, res.Z, res.B, res.C])
    nop = res.plan.node_of_point
    # A repeat of a contour's first point shares that node's arriving kind but is no rapid move.
    kind = np.where(res.repeat, CUT, res.plan.kind[nop])
    keep = ~res.repeat
    keep[0] = False
    r = opts.retract_mm
    rapid_s = m.rapid_mm_min / 60.0   # mm/s
    axis = cl.axis

    def rapid_prefix():
        return "G0" if opts.rapid == "g0" else "G1"

    def rapid_block(p_xyz, b, cc, t, note):
        vals = np.array([[*p_xyz, b, cc] + ([] if opts.rapid == "g0" else [60.0 / t])])
        dec = POSE_DECIMALS + (() if opts.rapid == "g0" else (FEED_DECIMALS,))
        return _fmt_rows(rapid_prefix(), vals, dec, f" {c(note)}" if note else "")

    out.append(c(f"start: point 0, contour {cl.labels[cl.contour[0]]!r}" if cl.contour[0] >= 0
                 else "start: via point"))
    out.extend(_fmt_rows("G0", pose[:1], POSE_DECIMALS))
    laser = False
    g93 = False
    n = cl.n
    p = 1
    if cl.contour[0] >= 0:
        out.append(opts.laser_on)
        laser = True
        if opts.pierce_dwell_s > 0:
            out.append(dialect.dwell(opts.pierce_dwell_s))
    while p < n:
        if not g93:
            out.append("G93")
            g93 = True
        if kind[p] == CUT:
            q = p
            while q < n and kind[q] == CUT:
                q += 1
            sel = np.flatnonzero(keep[p:q]) + p
            vals = np.column_stack([pose[sel], 60.0 / res.time[sel]])
            out.extend(_fmt_rows("G1", vals, POSE_DECIMALS + (FEED_DECIMALS,)))
            p = q
            continue
        # A rapid move into point p (laser off; retract / approach around contours).
        if laser:
            out.append(opts.laser_off)
            laser = False
        prev = p - 1
        if r > 0 and cl.contour[prev] >= 0:
            out.extend(rapid_block(pose[prev, :3] + r * axis[prev], pose[prev, 3], pose[prev, 4],
                                   r / rapid_s, "retract"))
        if keep[p]:
            t = res.time[p] - (res.plan.extra_time[nop[p]] if r > 0 else 0.0)
            if t > 0:
                if r > 0 and cl.contour[p] >= 0:
                    target = pose[p, :3] + r * axis[p]
                    out.extend(rapid_block(target, pose[p, 3], pose[p, 4], t, "approach start"))
                else:
                    out.extend(rapid_block(pose[p, :3], pose[p, 3], pose[p, 4], t, ""))
        if r > 0 and cl.contour[p] >= 0:
            out.extend(rapid_block(pose[p, :3], pose[p, 3], pose[p, 4], r / rapid_s, ""))
        if cl.contour[p] >= 0:
            out.append(c(f"contour {cl.labels[cl.contour[p]]!r}"))
            out.append(opts.laser_on)
            laser = True
            if opts.pierce_dwell_s > 0:
                out.append(dialect.dwell(opts.pierce_dwell_s))
        p += 1
    if laser:
        out.append(opts.laser_off)
    out.extend(dialect.postamble)
    out.extend(dialect.end)
    if opts.block_numbers:
        out = _number(out, dialect)
    return ("\n".join(out) + "\n").encode("utf-8")


def _number(lines: list[str], dialect: Dialect) -> list[str]:
    numbered = []
    k = 10
    for line in lines:
        if line in dialect.start or line in dialect.end or line.startswith(dialect.comment_open):
            numbered.append(line)
        else:
            numbered.append(f"N{k} {line}")
            k += 10
    return numbered

