"""What the controller will do with a program's modal state (issue 23): ``verify``'s checks of the
tool-centre point switches, the path tolerance ``G64``, the M codes, the S words, the laser at the
end, the retract and approach around contours and the dwells.

Each check adds its problems (NC line, text) to the verifier's list; none changes the replay.

* **Tool-centre point control.** Its switches: ISO's ``G43.4`` (on) and ``G49`` (off), Sinumerik's
  ``TRAORI``/``TRAORI(n)`` (on) and ``TRAFOOF`` (off), and the machine's own ``[nc] tcp_on`` /
  ``tcp_off`` where they are M codes. State: off at the start. A ``joint`` program must have it off
  at every motion block; a ``tcp`` program on, where its dialect (ISO, Sinumerik) or the machine has a
  switch (LinuxCNC's tool-tip kinematics has none: it is the machine's configuration).
* **G64** (LinuxCNC: path blending): a bare ``G64`` blends corners by any amount, ``G64 P`` by up to P
  mm; a P above the tip tolerance (plus the rounding of its 4 decimals) is refused, one at or below
  it is accepted anywhere (a join may ask for less).
* **M codes.** One rule for which may stand where: the laser's on and off codes, the program end
  (``M2``, ``M30``, where the reader stops), the machine's tool-centre point M codes; any other is
  refused, the ones that stop, pause, loop or call with what they do.
* **S words**: no ``S0`` with the laser on (a cut with no power).
* **The end**: the laser off when the program ends.
* **Retract and approach** (``[nc] retract_mm > 0``): between two contours the head leaves the last
  point along its tool axis by the retract and comes down to the next one the same way.
* **Dwells**: none longer than the longest pierce dwell (60 s).
"""

from __future__ import annotations

import math

import numpy as np

from laserpose.core.kinematics import forward
from laserpose.machine import Machine
from laserpose.machine.schema import RESERVED_M, UPPER_BOUNDS, m_number
from laserpose.nc.parser import NCProgram, _laser_state, _modal_at, m_code_number

#: Rounding of a written G64 P word (4 decimals).
G64_ROUND = 0.5e-4


def _tcp_state(nc: NCProgram, machine: Machine):
    """Switch lines (1-based, ascending), on/off, words: the program's G43.4/G49/TRAORI/TRAFOOF and
    the machine's M-code switches."""
    lines, on, words = np.asarray(nc.tcp_line, np.int64), np.asarray(nc.tcp_on, bool), list(nc.tcp_word)
    if nc.dialect != "iso" and "G43.4" not in words:   # LinuxCNC's G49 cancels a tool length offset only
        keep = np.array([w != "G49" for w in words], bool)
        lines, on, words = lines[keep], on[keep], [w for w in words if w != "G49"]
    lines, on = [lines], [on]
    for key, state in (("tcp_on", True), ("tcp_off", False)):
        v = getattr(machine.nc, key)
        code = m_number(v) if v else None
        if code is not None:
            sel = np.asarray(nc.m_code) == code
            lines.append(np.asarray(nc.m_line, np.int64)[sel])
            on.append(np.full(int(sel.sum()), state))
            words += [f"M{code}"] * int(sel.sum())
    lines = np.concatenate(lines)
    o = np.argsort(lines, kind="stable")
    return lines[o], np.concatenate(on)[o], [words[k] for k in o]


def check_tcp(nc: NCProgram, machine: Machine, output: str, probs) -> None:
    """Tool-centre point control at every motion block as ``output`` needs it."""
    t_line, t_on, t_word = _tcp_state(nc, machine)
    line = np.asarray(nc.line, np.int64)
    if line.size == 0:
        return
    k = np.searchsorted(t_line, line, side="right") - 1      # the switch in force at each block
    state = np.where(k >= 0, t_on[np.maximum(k, 0)] if t_on.size else False, False)
    has_switch = nc.dialect in ("iso", "sinumerik") or machine.nc.tcp_on is not None or bool(t_on.any())
    if output == "joint":
        bad = np.flatnonzero(state)
        why = ("tool-centre point control is on ({w} at line {s}) in a joint program: the controller takes the "
               "pivot's X Y Z for the tool tip, {d:g} mm off")
    elif has_switch:
        bad = np.flatnonzero(~state)
        why = ("tool-centre point control is off ({w}) in a tcp program: the controller moves the pivot to the "
               "tip's X Y Z, {d:g} mm off")
    else:
        return
    if bad.size == 0:
        return
    b = int(bad[0])
    kk = int(k[b])
    w = (f"{t_word[kk]} at line {t_line[kk]}" if kk >= 0 else "never switched on") if output == "tcp" else t_word[kk]
    off = math.hypot(machine.l1_mm, machine.l2_mm)
    probs.add(int(line[b]), f"line {line[b]}: " + why.format(w=w, s=t_line[kk] if kk >= 0 else 0, d=round(off, 1))
              + (f" ({bad.size} motion blocks)" if bad.size > 1 else ""))


def check_g64(nc: NCProgram, tip_tol: float, probs) -> None:
    """LinuxCNC's G64: bare, or with a P above the tip tolerance."""
    if nc.dialect not in ("linuxcnc", "auto"):
        return
    for ln, p in zip(np.asarray(nc.g64_line).tolist(), np.asarray(nc.g64_p).tolist()):
        if math.isnan(p):
            probs.add(ln, f"line {ln}: bare G64: LinuxCNC then blends corners by any amount (write G64 P<tolerance>, "
                          f"at most the tip tolerance {tip_tol:g} mm)")
        elif p > tip_tol + G64_ROUND:
            probs.add(ln, f"line {ln}: G64 P{p:g} lets LinuxCNC blend corners by up to {p:g} mm, more than the tip "
                          f"tolerance {tip_tol:g} mm")


def allowed_m_codes(machine: Machine) -> dict[int, str]:
    """The M codes a program may hold, and what each is."""
    nc = machine.nc
    codes = {2: "program end", 30: "program end", m_code_number(nc.laser_on): "laser on",
             m_code_number(nc.laser_off, "laser-off"): "laser off"}
    for key in ("tcp_on", "tcp_off"):
        v = getattr(nc, key)
        code = m_number(v) if v else None
        if code is not None:
            codes[code] = key.replace("_", " ")
    return codes


def check_m_codes(nc: NCProgram, machine: Machine, probs) -> None:
    """Every M code is one of :func:`allowed_m_codes`."""
    ok = allowed_m_codes(machine)
    code = np.asarray(nc.m_code, np.int64)
    bad = np.flatnonzero(~np.isin(code, list(ok)))
    if bad.size == 0:
        return
    lines = np.asarray(nc.m_line, np.int64)[bad]
    known = ", ".join(f"{what} M{c}" for c, what in sorted(ok.items(), key=lambda kv: kv[1]))

    def text(k):
        c = int(code[bad[k]])
        what = RESERVED_M.get(c)
        head = f"line {lines[k]}: M{c} " + (f"{what}" if what else "is none of the program's M codes")
        return head + f": a program may hold only {known}"
    probs.add_many(lines, text, "M codes that are none of the program's")


def check_laser(nc: NCProgram, machine: Machine, probs) -> None:
    """No S0 with the laser on; the laser off at the end."""
    on, off = m_code_number(machine.nc.laser_on), m_code_number(machine.nc.laser_off, "laser-off")
    ml, mc = np.asarray(nc.m_line, np.int64) - 1, np.asarray(nc.m_code, np.int64)
    s_line = np.asarray(nc.s_line, np.int64)
    zero = s_line[np.asarray(nc.s_value) == 0]
    if zero.size:
        lit = zero[_laser_state(ml, mc, on, off, zero - 1)]
        probs.add_many(lit, lambda k: f"line {lit[k]}: S0 with the laser on: the cut goes on with no power",
                       "S0 words with the laser on")
    ev = np.flatnonzero((mc == on) | (mc == off))
    if ev.size and mc[ev[-1]] == on:
        last = int(ml[ev[-1]]) + 1
        probs.add(max(last, nc.n_lines), f"line {last}: the program ends with the laser on ({machine.nc.laser_on} "
                                         f"at line {last} and no {machine.nc.laser_off} after it)")


def check_dwells(nc: NCProgram, probs) -> None:
    """No dwell longer than the longest pierce dwell."""
    cap = UPPER_BOUNDS["nc.pierce_dwell_s"][0]
    long_ = np.flatnonzero(np.asarray(nc.dwell_s) > cap)
    lines = np.asarray(nc.dwell_line, np.int64)[long_]
    probs.add_many(lines, lambda k: (f"line {lines[k]}: a dwell of {float(nc.dwell_s[long_[k]]):.6g} s, more than "
                                     f"{cap:g} s (the longest pierce dwell): a typo, or a program that waits for "
                                     "nothing"), "dwells that are too long")


def check_retracts(nc: NCProgram, cl, machine: Machine, output: str, match, tol_mm: float, probs, cl_where) -> None:
    """With ``[nc] retract_mm > 0``: the block after a contour's last point is its retract, the block
    before a contour's first point the approach (their tips ``retract_mm`` along the tool axis). A
    missing retract is named at the move that leaves instead, a missing approach at the arrival."""
    r = machine.nc.retract_mm
    if r <= 0 or cl.n < 2:
        return
    contour = np.asarray(cl.contour)
    match = np.asarray(match)
    m = match.size
    # the blocks matched to each CL point: its last one, its first one
    blk = np.full(cl.n, -1, np.int64)
    hit = np.flatnonzero(match >= 0)
    blk[match[hit]] = hit
    blk_first = np.full(cl.n, -1, np.int64)
    blk_first[match[hit[::-1]]] = hit[::-1]
    ends = np.flatnonzero((contour[:-1] >= 0) & (contour[1:] != contour[:-1]))        # last points
    starts = np.flatnonzero((contour[1:] >= 0) & (contour[1:] != contour[:-1])) + 1   # first points
    pose = np.asarray(nc.pose, float)
    slack = tol_mm + 1e-6
    for pts, step, what in ((ends, 1, "retract from"), (starts, -1, "approach to")):
        b = (blk if step == 1 else blk_first)[pts]
        pts, b = pts[b >= 0], b[b >= 0]
        q = b + step
        inside = (q >= 0) & (q < m)
        qq = np.clip(q, 0, max(m - 1, 0))
        x = pose[qq]
        if output == "tcp":
            tip = x[:, :3]
        else:
            tip, _ = forward(x[:, 0], x[:, 1], x[:, 2], np.radians(x[:, 3] * machine.b_direction),
                             np.radians(x[:, 4] * machine.c_direction), machine.l1_mm, machine.l2_mm)
            tip = np.asarray(tip).reshape(-1, 3)
        want = np.asarray(cl.xyz, float)[pts] + r * np.asarray(cl.axis, float)[pts]
        with np.errstate(invalid="ignore"):
            ok = inside & (match[qq] < 0) & (np.linalg.norm(tip - want, axis=1) <= slack)
        bad = np.flatnonzero(~ok)
        # named at the move that leaves without the retract, the one that arrives without the approach
        at = np.where(inside, qq, b) if step == 1 else b
        lines = np.asarray(nc.line, np.int64)[at[bad]]
        probs.add_many(lines, lambda k, bad=bad, lines=lines, what=what, pts=pts: (
            f"line {lines[k]}: no {what} {cl_where(int(pts[bad[k]]))}: with retract_mm = {r:g} the head leaves a "
            f"contour's last point and reaches the next one's first point {r:g} mm along the tool axis; here it "
            "crosses at cut height"), f"contours without a {what.split()[0]}")
