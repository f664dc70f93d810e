"""What stopped a sequence (SPEC 10a): the limit, the swing or the torque, at the CL line where the
last candidate was lost.

The solvers report only the first node that no sequence reaches. Here the poses of the node
before that the solver's own rules reach are found again (a forward pass of reachability with the
same feasibility, admissibility and re-poses), and for each of them the step into the node is
followed as SPEC 9 tracks it: whether the track leaves the B, C or X/Y/Z limits (and by how much),
ends on no candidate (a swing with the laser on), or needs a motor torque M_max - k_E*|w| below
zero. The message names what stopped every one of them.
"""

from __future__ import annotations

import math

import numpy as np

from laserpose.core.admissible import ANGLE_TOL, END_TOL, TRAVEL_TOL, _hit
from laserpose.core.energy import CUT, Dynamics, segment
from laserpose.core.jit import njit
from laserpose.core.kinematics import pivot
from laserpose.core.tracking import END_SINGULAR, JUMP, U_ONE, track


SWING = "a swing with the laser on"
TORQUE = "torque"


@njit(cache=True)
def reached_kernel(offsets, cb, cc, kind, d2, feed, dyn, adm, aoff, use_adm, roff, rw, stop):
    """The candidates of node ``stop - 1`` that a feasible (with ``use_adm``: admissible on cutting
    segments) sequence from node 0 reaches, re-posing where ``roff[i] >= 0`` (the table of
    :func:`laserpose.core.reconfigure.repose_table`, an entry ``inf`` where no re-pose is possible),
    as :func:`laserpose.core.reconfigure.lex_kernel` and the global kernel see it.

    Returns ``(reached, reposed)``: bool per candidate of node ``stop - 1``, reached by the path
    itself, and reached only by a re-pose at node ``stop - 1`` (for the cutting step into ``stop``).
    """
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    R = np.ones(offsets[1] - offsets[0], np.bool_)
    pair = False
    for i in range(1, stop + 1):
        kp = offsets[i] - offsets[i - 1]
        op = offsets[i - 1]
        X = R.copy()
        if kind[i] == 0 and pair and roff[i - 1] >= 0:
            ro = roff[i - 1]
            for b in range(kp):
                if R[b]:
                    for b2 in range(kp):
                        if rw[ro + b * kp + b2] < np.inf:
                            X[b2] = True
        if i == stop:
            return R, X & ~R
        kc = offsets[i + 1] - offsets[i]
        oc = offsets[i]
        N = np.zeros(kc, np.bool_)
        for b in range(kp):
            if not X[b]:
                continue
            for c in range(kc):
                if N[c]:
                    continue
                ok = segment(d2[i], cb[oc + c] - cb[op + b], cc[oc + c] - cc[op + b], feed[i], kdl, jb, jc, mb, mc,
                             keb, kec)[5]
                if ok and (kind[i] != 0 or not use_adm or adm[aoff[i] + b * kc + c]):
                    N[c] = True
        R = N
        pair = kind[i] == 0
    return R, R & ~R


def _track(a0, a1, b0, c0, singular_tol):
    """SPEC 9's track of a segment from (b0, c0): (knot u, B, C arrays, b1, c1, c_reg, flags)."""
    cap = 256
    while True:
        ku, kb, kc = np.empty(cap, np.int64), np.empty(cap), np.empty(cap)
        nk, b1, c1, creg, flags = track(a0, a1, float(b0), float(c0), singular_tol, math.nan, ku, kb, kc)
        if nk <= cap:
            return ku[:nk] / U_ONE, kb[:nk], kc[:nk], b1, c1, creg, flags
        cap = int(nk)


def _deg(rad: float) -> str:
    """An angle in degrees as a message shows it (4 decimals at most, no -0)."""
    return f"{round(math.degrees(float(rad)), 4) + 0.0:g}"


class _Limits:
    """The limits as the kernels take them, and how a message names them (NC values, part frame)."""

    def __init__(self, machine):
        self.m = machine
        self.blim = np.radians(np.array(machine.model_b_deg, dtype=float))
        self.clim = np.radians(np.array(machine.model_c_deg, dtype=float))
        self.lim = np.array(machine.part_limits, dtype=float)
        self.bdir = getattr(machine, "b_direction", 1)
        self.cdir = getattr(machine, "c_direction", 1)

    def b_text(self) -> str:
        lo, hi = self.m.b_deg
        return f"the B limits [{lo:g}, {hi:g}] deg"

    def c_text(self) -> str:
        lo, hi = self.m.c_deg
        return f"the C limits [{lo:g}, {hi:g}] deg"

    def xyz_text(self, q: int) -> str:
        lo, hi = (self.m.x_mm, self.m.y_mm, self.m.z_mm)[q]
        off = self.m.work_offset_mm[q]
        return f"the {'XYZ'[q]} travel [{lo:g}, {hi:g}] mm" + (f" (work offset {off:g})" if off else "")


def _worst(v, lo, hi, tol):
    """The value of ``v`` furthest outside [lo, hi] (beyond ``tol``), or None where all are inside."""
    bad = (v < lo - tol) | (v > hi + tol)
    if not bad.any():
        return None
    w = v[bad]
    return w[np.argmax(np.maximum(lo - w, w - hi))]


def _leaves(lims: _Limits, u, kb, kc, p0, p1, l1, l2):
    """What the tracked poses leave: [(axis, limit text, the value reached)], empty where none."""
    out = []
    for name, v, lim, sign, text in (("B", kb, lims.blim, lims.bdir, lims.b_text()),
                                     ("C", kc, lims.clim, lims.cdir, lims.c_text())):
        worst = _worst(v, lim[0], lim[1], ANGLE_TOL)
        if worst is not None:
            out.append((name, text, f"{name} would reach {_deg(worst * sign)} deg"))
    tip = p0[None, :] + u[:, None] * (p1 - p0)[None, :]
    piv = np.column_stack(pivot(tip, kb, kc, l1, l2))
    for q in range(3):
        worst = _worst(piv[:, q], lims.lim[q][0], lims.lim[q][1], TRAVEL_TOL)
        if worst is not None:
            worst += lims.m.work_offset_mm[q]
            out.append(("XYZ"[q], lims.xyz_text(q), f"the pivot would reach {'XYZ'[q]} = {worst:.6g} mm"))
    return out


def _torque(plan, dynv, node, a, c):
    """(B infeasible, C infeasible, |w_B|, |w_C|) of the step from global candidate a to c."""
    kdl, jb, jc, mb, mc, keb, kec = (float(v) for v in dynv)
    cands = plan.cands
    _, wb, wc, _, _, ok = segment(float(plan.d2[node]), float(cands.b[c] - cands.b[a]), float(cands.c[c] - cands.c[a]),
                                  float(plan.feed[node]), kdl, jb, jc, mb, mc, keb, kec)
    return (not ok) and mb - keb * abs(wb) < 0.0, (not ok) and mc - kec * abs(wc) < 0.0, abs(wb), abs(wc)


def start_poses(plan, dynv, exc, allow_swings: bool):
    """(global candidate indices of node - 1 to follow the step from, how many of them only a re-pose
    there reaches, whether they are the poses the solver's rules reach): for ``local`` the pose it
    chose (``exc.choice``, and ``exc.reposed``: those a re-pose reaches); for ``global`` those the
    forward pass of :func:`reached_kernel` finds with the solver's tables (``exc.tables`` =
    ``(adm, aoff, roff, rw)``; the paper's model: every pair admissible, no re-pose); every pose
    where neither is known."""
    node = exc.index
    o = plan.cands.offsets
    op = int(o[node - 1])
    if getattr(exc, "choice", None) is not None:
        picks = {int(exc.choice[node - 1])}
        reposed = set(getattr(exc, "reposed", ())) - picks
        return np.array(sorted(op + b for b in picks | reposed), dtype=np.int64), len(reposed), True
    tables = getattr(exc, "tables", None)
    if tables is None and allow_swings:
        tables = (np.ones(1, np.bool_), np.zeros(plan.n_nodes, np.int64), np.full(plan.n_nodes, -1, np.int64),
                  np.empty(0))
    if tables is None or exc.method != "global":
        return np.arange(op, int(o[node]), dtype=np.int64), 0, False
    adm, aoff, roff, rw = tables
    reached, reposed = reached_kernel(o, plan.cands.b, plan.cands.c, np.ascontiguousarray(plan.kind, np.int8),
                                      np.ascontiguousarray(plan.d2, float), np.ascontiguousarray(plan.feed, float),
                                      dynv, adm, aoff, not allow_swings, roff, rw, node)
    idx = np.flatnonzero(reached | reposed)
    if idx.size == 0:                                      # (not expected: the node before is reached)
        return np.arange(op, int(o[node]), dtype=np.int64), 0, False
    return op + idx, int(reposed.sum()), True


def why_text(plan, machine, exc, admissible: bool, line_before: int, line: int) -> tuple[str, str]:
    """(cause, detail) of the InfeasibleError ``exc``: what stopped every step into its node from the
    poses of the node before that the solver reached (:func:`start_poses`)."""
    node = exc.index
    lims = _Limits(machine)
    dynv = Dynamics.of(machine).vector()
    starts, n_reposed, reached = start_poses(plan, dynv, exc, not admissible)
    mb, mc, keb, kec = float(dynv[3]), float(dynv[4]), float(dynv[5]), float(dynv[6])
    o = plan.cands.offsets
    ends = range(int(o[node]), int(o[node + 1]))
    cut = plan.kind[node] == CUT
    stol = math.radians(machine.singular_tol_deg)
    causes: dict[str, list] = {}       # cause -> [(pose text, detail)]
    motors: set[str] = set()
    steps = torque_b = torque_c = 0
    wmax = [0.0, 0.0]
    for a in starts:
        pose = f"B {_deg(plan.cands.b[a] * lims.bdir)}, C {_deg(plan.cands.c[a] * lims.cdir)}"
        if admissible and cut:
            u, kb, kc, b1, c1, creg, flags = _track(plan.axis[node - 1], plan.axis[node], plan.cands.b[a],
                                                    plan.cands.c[a], stol)
            if flags & JUMP:
                causes.setdefault(SWING, []).append(
                    (pose, "the tool axis turns C by more than 5 deg in the smallest tracking step"))
                continue
            out = _leaves(lims, u, kb, kc, plan.xyz[node - 1], plan.xyz[node], machine.l1_mm, machine.l2_mm)
            if out:
                for _, text, how in out:
                    causes.setdefault(text, []).append((pose, how))
                continue
            hit = [c for c in ends if _hit(flags, b1, c1, creg, 0.0, plan.cands.b[c], plan.cands.c[c], END_TOL)]
            if not hit:
                causes.setdefault(SWING, []).append(
                    (pose, f"the track ends at B {_deg(b1 * lims.bdir)}, C "
                           f"{_deg(c1 * lims.cdir)} deg, which no pose of the point is: every pose "
                           "there needs a swing (B's sign or C by half a turn or more)"))
                continue
            targets = hit
        else:
            targets = list(ends)
        tb_any = tc_any = False
        go_on = False
        for c in targets:
            bad_b, bad_c, wb, wc = _torque(plan, dynv, node, a, c)
            steps += 1
            torque_b += bad_b
            torque_c += bad_c
            if bad_b:
                wmax[0] = max(wmax[0], wb)
                tb_any = True
            if bad_c:
                wmax[1] = max(wmax[1], wc)
                tc_any = True
            go_on |= not (bad_b or bad_c)
        if go_on:
            causes.setdefault("", []).append((pose, ""))
            continue
        motors |= {"B"} if tb_any else set()
        motors |= {"C"} if tc_any else set()
        causes.setdefault(TORQUE, []).append((pose, ""))
    names = [k for k in causes if k]
    shown = [(f"the {' and '.join(sorted(motors))} motor torque" + ("s" if len(motors) > 1 else "")) if k == TORQUE
             else k for k in names]
    cause = " and ".join(shown)
    if exc.method == "local" and reached and getattr(exc, "restart", False):
        # SPEC 9's rule at a contour's start: local takes its start pose again, any it can reach
        who = (f"the {len(starts)} start poses the baseline may take at line {line_before}" if len(starts) > 1 else
               f"the one start pose the baseline may take at line {line_before}")
        n_reposed = 0
    elif exc.method == "local" and reached:
        who = f"the pose the baseline chose at line {line_before}"
    elif reached:
        who = (f"the {len(starts)} poses that reach line {line_before}" if len(starts) > 1 else
               f"the one pose that reaches line {line_before}")
    else:
        who = f"every pose at line {line_before}"
    if n_reposed:
        who += f" ({n_reposed} of them by a re-pose there)" if exc.method != "local" else \
            f" and the {n_reposed} a re-pose there reaches"
    parts = []
    for k in names:
        rows = causes[k]
        if k == TORQUE:
            continue
        groups: dict[str, list[str]] = {}
        for pose, d in rows:
            groups.setdefault(d, []).append(pose)
        listed = "; ".join(f"from {', '.join(f'({q})' for q in poses[:3])}"
                           f"{f' and {len(poses) - 3} more' if len(poses) > 3 else ''}: {d}"
                           for d, poses in list(groups.items())[:3])
        if len(groups) > 3:
            listed += f"; ... ({len(groups) - 3} more)"
        one = len(rows) == 1
        verb = f"need{'s' if one else ''} {SWING}" if k == SWING else f"leave{'s' if one else ''} {k} on the way"
        parts.append(f"{len(rows)} {verb} ({listed})")
    if steps and (torque_b or torque_c):
        tq = []
        if torque_b:
            tq.append(f"{torque_b} need{'s' if torque_b == 1 else ''} a B motor torque M_max - k_E*|w| below zero "
                      f"(|w_B| up to {math.degrees(wmax[0]):.4g} deg/s, the motor allows {math.degrees(mb / keb):.4g})")
        if torque_c:
            tq.append(f"{torque_c} need{'s' if torque_c == 1 else ''} a C motor torque M_max - k_E*|w| below zero "
                      f"(|w_C| up to {math.degrees(wmax[1]):.4g} deg/s, the motor allows {math.degrees(mc / kec):.4g})")
        along = " along the tracks" if admissible and cut else ""
        parts.append(f"of the {steps} step{'s' if steps > 1 else ''} into line {line}{along}, " + ", ".join(tq))
    if "" in causes:
        parts.append(f"{len(causes[''])} would go on: the solver lost them earlier")
    return cause, f"; from {who}: " + "; ".join(parts) if parts else ""
