"""Planner model ``linuxcnc-2.9``: what LinuxCNC 2.9's task and trajectory planner do with the blocks.

A reimplementation of the rules of LinuxCNC 2.9 (``src/emc/task/emccanon.cc``, ``src/emc/tp/tp.c``,
``tc.c``, ``blendmath.c`` at about the Debian package's commit f1270d6ed7), read from its source
and written anew (the source is GPL-2; no code of it is here). SPEC 11; docs/linuxcnc.md has the
rules and how the model was held against the real planner.

Per block (emccanon, the interpreter):

- the path length is the X/Y/Z length, or the B/C length (degrees) of a rotary-only block;
- the requested speed is ``max(0.1, length * F) / 60`` in G93, ``F / 60`` in G94, the axes'
  limit for ``G0``; every speed is bounded by each axis's share of the block
  (``length / max_i(|d_i| / vmax_i)``), and likewise the acceleration;
- the speed is bounded by one block per servo period (``length / period``).

The queue (tp.c ``tpAddLine``): a block that moves B or C gets no tangent or arc blend, only the
parabolic blend of ``G64`` (whose acceleration is halved for the block and the one after it); an
X/Y/Z-only join within the kink ratio is tangent (the speed carries over, with the look-ahead's
final speeds and the kink's reduced acceleration); a reversal sharper than 178 degrees stops. A
rapid and a feed move do not blend. ``G61.1`` stops at every block. An M code (laser on/off) or a
dwell empties the queue: the block before it ends at rest.

Per servo period (tp.c ``tpRunCycle``): the trapezoidal velocity update, the split cycle at a
block's end, the parabolic blend that starts the next block while this one decelerates below
its blend speed (bounded by ``G64 P``: ``2 sqrt(a T / cos theta)``), and the velocity ramp of
short tangent blocks.

Not modelled (documented in docs/linuxcnc.md): the circular blend arcs that LinuxCNC 2.9 inserts
at X/Y/Z-only corners that are not tangent (such joins are modelled as parabolic blends), the
naive CAM detector's merging of collinear X/Y/Z-only blocks (G93 programs change the feed rate at
every block, which stops it), feed override, spindle synchronisation, arcs (G2/G3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from laserpose.core.jit import njit_always as njit   # (the servo loop: compiled for small inputs too)

NAME = "linuxcnc-2.9"

# Term conditions (tc.h).
STOP = 0
EXACT = 1
PARABOLIC = 2
TANGENT = 3

# Constants of tp.c / tc.h / emccanon.cc.
_POS_EPS = 1e-12          # TP_POS_EPSILON
_VEL_EPS = 1e-8           # TP_VEL_EPSILON
_TIME_EPS = 1e-12         # TP_TIME_EPSILON
_MIN_ARC_ANGLE = 1e-3     # TP_MIN_ARC_ANGLE (rad)
_MIN_COS_THETA = math.cos(math.pi / 2.0 - _MIN_ARC_ANGLE)
_CANON_TINY = 1e-7        # emccanon's "tiny": an axis that moves less does not count
_CART_FUZZ = 1e-6         # CART_FUZZ (posemath): a line shorter is of zero length
KINK_RATIO = 0.1          # [TRAJ] ARC_BLEND_KINK_RATIO default
RAMP_FREQ = 100.0         # [TRAJ] ARC_BLEND_RAMP_FREQ default (Hz)
SETTLE = 4                # periods the joint interpolator takes to rest after the planner stops
MAX_FEED_SCALE = 1.0      # [DISPLAY] MAX_FEED_OVERRIDE default
BLEND_DIST_FRACTION = 0.5


# ---------------------------------------------------------------------------------------------
# Queue set-up: what emccanon and tpAddLine make of each block.
# ---------------------------------------------------------------------------------------------
#: Segment kinds: a block's line, or a blend arc LinuxCNC inserts at an X/Y/Z-only corner.
LINE = 0
ARC = 1
BLEND_ACC_RATIO_TANGENTIAL = 0.5
BLEND_ACC_RATIO_NORMAL = math.sqrt(1.0 - BLEND_ACC_RATIO_TANGENTIAL ** 2)
ARC_GAP_CYCLES = 4        # [TRAJ] ARC_BLEND_GAP_CYCLES default
_ANGLE_EPS = 1e-6         # TP_ANGLE_EPSILON
_MIN_ARC_LENGTH = 1e-6    # TP_MIN_ARC_LENGTH


@njit(cache=True)
def prepare(pos, rapid, g93, feed, term0, tol, wait, atspeed, vmax, amax, v_limit, period,
            spos, epos, block, kind, arc, target, nominal, reqvel, maxvel, maxacc, term, segtol, uvec,
            rotary, blend_prev, finalized, kink_vel, finalvel, seg_wait):
    """The planner's queue: one line a block, and the blend arcs LinuxCNC inserts (tpAddLine).

    Parameters
    ----------
    pos : (n + 1, 5) float64
        Start pose, then the end pose of each block: X, Y, Z (mm), B, C (degrees), as the
        program's coordinates.
    rapid, g93 : (n,) bool
        ``G0``; inverse-time feed.
    feed : (n,) float64
        F: 1/min in G93, mm/min (deg/min for a rotary-only block) in G94.
    term0 : (n,) int8
        The term condition of ``G64``/``G61``/``G61.1`` in force (PARABOLIC or STOP).
    tol : (n,) float64
        ``G64 P`` in force (mm; 0: none).
    wait : (n,) bool
        The queue empties before the block (an M code or a dwell before it).
    atspeed : (n,) bool
        The first feed block after a spindle (laser) start ``M3``/``M4``: motion waits for the
        spindle at speed there, so the block before it stops and no blend arc consumes it.
    vmax, amax : (5,) float64
        Axis velocity and acceleration limits (mm/s, deg/s; mm/s^2, deg/s^2).
    v_limit : float
        ``[TRAJ] MAX_LINEAR_VELOCITY`` (mm/s).
    period : float
        Servo (and trajectory) period, s.

    The remaining arguments are outputs with room for 2 n segments (written in place):
    ``spos``/``epos`` (start and end pose), ``block`` (the block a segment reports: a blend arc
    takes the id of the block after it, as in LinuxCNC), ``kind``, ``arc`` (center xyz, unit
    vectors from the center to the arc's start and across, radius, angle, and the length of a
    consumed line before the arc), and the per-segment planner state.

    Returns
    -------
    int
        The number of segments.
    """
    n = len(rapid)
    m = 0
    for k in range(n):
        c = m
        for a in range(5):
            spos[c, a] = pos[k, a]
            epos[c, a] = pos[k + 1, a]
        block[c] = k
        kind[c] = LINE
        cart = False
        ang = False
        lx = 0.0
        la = 0.0
        for i in range(3):
            d = pos[k + 1, i] - pos[k, i]
            lx += d * d
            if abs(d) >= _CANON_TINY:
                cart = True
        for i in range(3, 5):
            d = pos[k + 1, i] - pos[k, i]
            la += d * d
            if abs(d) >= _CANON_TINY:
                ang = True
        lx = math.sqrt(lx)
        la = math.sqrt(la)
        rotary[c] = la >= _CART_FUZZ
        if lx >= _CART_FUZZ:
            target[c] = lx
            for i in range(3):
                uvec[c, i] = (pos[k + 1, i] - pos[k, i]) / lx
        else:
            target[c] = la
            for i in range(3):
                uvec[c, i] = 0.0
        nominal[c] = target[c]
        # the axes' share of the block (emccanon getStraightVelocity / getStraightAcceleration)
        tv = 0.0
        ta = 0.0
        for i in range(5):
            d = abs(pos[k + 1, i] - pos[k, i])
            if d < _CANON_TINY or (i < 3 and not cart) or (i >= 3 and not ang):
                continue
            tv = max(tv, d / vmax[i])
            ta = max(ta, d / amax[i])
        dtot = lx if cart else la
        v_ax = dtot / tv if tv > 0.0 else 0.0
        maxacc[c] = dtot / ta if ta > 0.0 else 0.0
        # the requested speed: the interpreter's feed rate (G93: length * F), capped by the axes
        if rapid[k]:
            v = v_ax
        elif g93[k]:
            # find_straight_length: X/Y/Z unless only rotary axes move
            moved_xyz = (pos[k + 1, 0] != pos[k, 0]) or (pos[k + 1, 1] != pos[k, 1]) or \
                (pos[k + 1, 2] != pos[k, 2])
            same_bc = (pos[k + 1, 3] == pos[k, 3]) and (pos[k + 1, 4] == pos[k, 4])
            length = lx if (moved_xyz or same_bc) else la
            v = max(0.1, length * feed[k]) / 60.0
        else:
            v = feed[k] / 60.0
        reqvel[c] = min(v, v_ax)
        maxvel[c] = min(v_ax, target[c] / period)          # tcClampVelocityByLength
        term[c] = term0[k]
        segtol[c] = tol[k]
        kink_vel[c] = -1.0
        finalvel[c] = 0.0
        finalized[c] = False
        blend_prev[c] = False
        seg_wait[c] = wait[k]
        m += 1
        if wait[k] or k == 0:
            continue
        # the join with the last segment in the queue (tpFinalizeAndEnqueue)
        p = c - 1
        if rapid[block[p]] != rapid[k] or atspeed[k]:
            term[p] = STOP                            # handleModeChange, tcFlagEarlyStop
        if term[p] != STOP and not rotary[p] and not rotary[c] and kind[p] == LINE:
            dot = 0.0
            for i in range(3):
                dot += uvec[p, i] * uvec[c, i]
            if dot < math.cos(math.pi * (1.0 - 2.0 / 180.0)):
                term[p] = STOP                        # sharp corner (tpSetupTangent)
            else:
                v1 = min(maxvel[p], reqvel[p] * MAX_FEED_SCALE)
                v2 = min(maxvel[c], reqvel[c] * MAX_FEED_SCALE)
                vm = min(v1, v2)
                a_inst = vm / period
                scale = 0.0
                for i in range(3):
                    scale = max(scale, abs(a_inst * (uvec[c, i] - uvec[p, i])) / amax[i])
                if scale < KINK_RATIO:
                    term[p] = TANGENT
                    kink_vel[c] = vm
                    maxacc[c] *= 1.0 - scale
                    maxacc[p] *= 1.0 - scale
                else:
                    kink_vel[c] = vm * KINK_RATIO / scale
                    if term[p] == PARABOLIC:
                        m = _blend_arc(p, c, atspeed[block[p]], period, amax, vmax, spos, epos, block, kind, arc, target,
                                       nominal, reqvel, maxvel, maxacc, term, segtol, uvec, rotary,
                                       blend_prev, finalized, kink_vel, finalvel, seg_wait, m)
        c = m - 1
        blend_prev[c] = term[c - 1] == PARABOLIC       # tcCheckLastParabolic
        # tcFinalizeLength of the segment before this block's line
        for j in range(c - 1, max(c - 3, -1), -1):
            if not finalized[j]:
                maxvel[j] = min(maxvel[j], target[j] / period)
                finalized[j] = True
    # look-ahead (tpRunOptimization, run as every block is added: here its fixed point)
    for k in range(m - 2, -1, -1):
        q = k + 1
        if term[k] != TANGENT or seg_wait[q]:
            continue
        a_q = scaled_acc(maxacc[q], term[q], blend_prev[q], kind[q])
        if not finalized[q]:
            tri = math.sqrt(a_q * target[q] * BLEND_DIST_FRACTION)
            finalvel[k] = min(maxvel[k], min(tri, max_target_vel(reqvel[q], maxvel[q],
                                                                 _pure_rot(rotary[q], uvec, q), v_limit)))
            continue
        vs = math.sqrt(finalvel[q] * finalvel[q] + 2.0 * a_q * target[q])
        lim = maxvel[k]
        if kink_vel[k] >= 0.0:
            lim = min(lim, kink_vel[k])
        lim = min(lim, maxvel[q])
        finalvel[k] = min(vs, lim)
    return m


@njit(cache=True)
def _blend_arc(p, c, p_atspeed, period, amax, vmax, spos, epos, block, kind, arc, target, nominal, reqvel, maxvel,
               maxacc, term, segtol, uvec, rotary, blend_prev, finalized, kink_vel, finalvel, seg_wait, m):
    """tpCreateLineLineBlend: a circular arc within the blend tolerance joins line p to line c.

    Returns the new segment count (the arc is inserted before c; p may be consumed into it).
    Where LinuxCNC gives up on the arc (a tolerance or length too small, the tangent fallback of
    tpCheckTangentPerformance) the queue is left as it is or the join made tangent.
    """
    dot = 0.0
    for i in range(3):
        dot += uvec[p, i] * uvec[c, i]
    dot = max(-1.0, min(1.0, dot))
    theta = math.acos(-dot) / 2.0
    if math.pi / 2.0 - theta < _ANGLE_EPS or theta < _ANGLE_EPS:
        return m
    nrm = np.empty(3)
    bino = np.empty(3)
    bino[0] = uvec[p, 1] * uvec[c, 2] - uvec[p, 2] * uvec[c, 1]
    bino[1] = uvec[p, 2] * uvec[c, 0] - uvec[p, 0] * uvec[c, 2]
    bino[2] = uvec[p, 0] * uvec[c, 1] - uvec[p, 1] * uvec[c, 0]
    nb = math.sqrt(bino[0] ** 2 + bino[1] ** 2 + bino[2] ** 2)
    nn = 0.0
    for i in range(3):
        nrm[i] = uvec[c, i] - uvec[p, i]
        nn += nrm[i] * nrm[i]
    nn = math.sqrt(nn)
    for i in range(3):
        bino[i] /= nb
        nrm[i] /= nn
    phi = math.pi - 2.0 * theta
    l1 = min(target[p], nominal[p] * BLEND_DIST_FRACTION)
    l2 = target[c] * BLEND_DIST_FRACTION
    # tcFindBlendTolerance
    t1 = segtol[p] if segtol[p] > 0.0 else nominal[p] * 0.25
    t2 = segtol[c] if segtol[c] > 0.0 else nominal[c] * 0.25
    tol_b = min(min(min(t1, t2), nominal[p] * 0.25), nominal[c] * 0.25)
    a_max = _inscribed(bino, amax)
    a_n = a_max * BLEND_ACC_RATIO_NORMAL
    v_req = max(min(reqvel[p], maxvel[p]), min(reqvel[c], maxvel[c]))
    v_goal = v_req
    v_planar = _inscribed(bino, vmax)
    phi_eff = min(phi, math.pi * 0.49)
    vm1 = min(maxvel[p], maxvel[c] / math.cos(phi_eff))
    vm2 = min(maxvel[c], maxvel[p] / math.cos(phi_eff))
    area = vm1 * vm2 / 2.0 * math.sin(phi)
    base = 0.0
    for i in range(3):
        base += (uvec[c, i] * vm2 - uvec[p, i] * vm1) ** 2
    base = math.sqrt(base)
    v_alt = 2.0 * area / base if base > 0.0 else 0.0
    v_goal = min(v_goal, max(v_alt, v_planar))
    # blendComputeParameters
    h_tol = tol_b / (1.0 - math.sin(theta))
    d_tol = math.cos(theta) * h_tol
    d_geom = min(min(l1, l2), d_tol)
    r_geom = math.tan(theta) * d_geom
    v_plan = min(math.sqrt(a_n * r_geom), v_goal)
    a_par = a_max * 0.5
    v_tri = math.sqrt(2.0 * a_par * d_geom)
    t_bl = min(v_tri, v_plan) / a_par
    r_blend = min(t_bl * v_plan / phi, r_geom)
    r_plan = max(v_plan * v_plan / a_n, r_blend)
    d_plan = r_plan / math.tan(theta)
    v_actual = min(v_plan, v_req)
    s_arc = r_plan * phi
    if r_plan < _POS_EPS or s_arc < _MIN_ARC_LENGTH:
        return m
    # blendCheckConsume
    l_prev = target[p] - d_plan
    consume = (l_prev / v_plan < ARC_GAP_CYCLES * period) and not blend_prev[p] and not p_atspeed
    arc_len = s_arc + (l_prev if consume else 0.0)
    # tpCheckTangentPerformance (the arc finalized first)
    arc_maxvel = min(v_plan, arc_len / period)
    if arc_maxvel < kink_vel[c]:
        term[p] = TANGENT
        maxacc[c] *= 1.0 - KINK_RATIO
        maxacc[p] *= 1.0 - KINK_RATIO
        return m
    kink_vel[c] = -1.0
    # the arc's geometry: from P - d u1 to P + d u2 about P + n R / sin(theta)
    pt = np.empty(3)
    a0 = np.empty(3)
    a1 = np.empty(3)
    ctr = np.empty(3)
    for i in range(3):
        pt[i] = spos[c, i]
        a0[i] = pt[i] - d_plan * uvec[p, i]
        a1[i] = pt[i] + d_plan * uvec[c, i]
        ctr[i] = pt[i] + nrm[i] * r_plan / math.sin(theta)
    # the arc takes p's slot when it consumes p, else it goes before c (c moves one back)
    line_start = spos[p].copy()
    if consume:
        sl = p
        nc = c
    else:
        _copy_seg(c, c + 1, spos, epos, block, kind, arc, target, nominal, reqvel, maxvel, maxacc, term,
                  segtol, uvec, rotary, blend_prev, finalized, kink_vel, finalvel, seg_wait)
        sl = c
        nc = c + 1
        for i in range(3):
            epos[p, i] = a0[i]
        target[p] = l_prev
        term[p] = TANGENT
    s = sl
    for a in range(5):
        if a < 3:
            spos[s, a] = line_start[a] if consume else a0[a]
            epos[s, a] = a1[a]
        else:
            spos[s, a] = spos[nc, a]
            epos[s, a] = spos[nc, a]
    block[s] = block[nc]
    kind[s] = ARC
    for i in range(3):
        arc[s, i] = ctr[i]
        arc[s, 3 + i] = (a0[i] - ctr[i]) / r_plan
        arc[s, 6 + i] = 0.0
    # across: from the center toward the arc's end, the part normal to the start vector
    dd = 0.0
    for i in range(3):
        dd += (a1[i] - ctr[i]) / r_plan * arc[s, 3 + i]
    ln = 0.0
    for i in range(3):
        arc[s, 6 + i] = (a1[i] - ctr[i]) / r_plan - dd * arc[s, 3 + i]
        ln += arc[s, 6 + i] ** 2
    ln = math.sqrt(ln)
    for i in range(3):
        arc[s, 6 + i] /= ln
    arc[s, 9] = r_plan
    arc[s, 10] = phi
    arc[s, 11] = l_prev if consume else 0.0
    if not consume:
        for i in range(3):
            uvec[s, i] = arc[s, 6 + i]
    target[s] = arc_len
    nominal[s] = arc_len
    reqvel[s] = v_actual
    maxvel[s] = arc_maxvel
    maxacc[s] = a_max
    term[s] = TANGENT
    segtol[s] = segtol[nc]
    rotary[s] = False
    blend_prev[s] = False
    finalized[s] = True
    kink_vel[s] = -1.0
    finalvel[s] = 0.0
    seg_wait[s] = seg_wait[p] if consume else False
    # the next line starts at the arc's end
    for i in range(3):
        spos[nc, i] = a1[i]
    target[nc] = target[nc] - d_plan
    return nc + 1


@njit(cache=True)
def _copy_seg(src, dst, spos, epos, block, kind, arc, target, nominal, reqvel, maxvel, maxacc, term, segtol,
              uvec, rotary, blend_prev, finalized, kink_vel, finalvel, seg_wait):
    for a in range(5):
        spos[dst, a] = spos[src, a]
        epos[dst, a] = epos[src, a]
    for a in range(12):
        arc[dst, a] = arc[src, a]
    for a in range(3):
        uvec[dst, a] = uvec[src, a]
    block[dst] = block[src]
    kind[dst] = kind[src]
    target[dst] = target[src]
    nominal[dst] = nominal[src]
    reqvel[dst] = reqvel[src]
    maxvel[dst] = maxvel[src]
    maxacc[dst] = maxacc[src]
    term[dst] = term[src]
    segtol[dst] = segtol[src]
    rotary[dst] = rotary[src]
    blend_prev[dst] = blend_prev[src]
    finalized[dst] = finalized[src]
    kink_vel[dst] = kink_vel[src]
    finalvel[dst] = finalvel[src]
    seg_wait[dst] = seg_wait[src]


@njit(cache=True)
def _inscribed(normal, bounds):
    """calculateInscribedDiameter: the limit in the plane of ``normal`` of per-axis ``bounds``."""
    ext = np.empty(3)
    for j in range(3):
        s2 = 0.0
        for i in range(3):
            v = -normal[i] * normal[j] + (1.0 if i == j else 0.0)
            if i == j:
                v = max(abs(v), _POS_EPS)
            s2 += v * v
        ext[j] = bounds[j] / math.sqrt(s2)
    return min(ext[0], min(ext[1], ext[2]))


@njit(cache=True, inline="always")
def scaled_acc(a, term_k, blend_prev_k, kind_k):
    """tpGetScaledAccel: halved for a segment that blends parabolically with either neighbour,
    and by the tangential share on a blend arc."""
    if term_k == PARABOLIC or blend_prev_k:
        a *= 0.5
    if kind_k == ARC:
        a *= BLEND_ACC_RATIO_TANGENTIAL
    return a


@njit(cache=True, inline="always")
def max_target_vel(target_vel, maxvel_k, pure_rotary, v_limit):
    """tpGetMaxTargetVel: the speed bounded by feed override, the linear limit and the segment's own."""
    v = target_vel * MAX_FEED_SCALE
    if not pure_rotary:
        v = min(v, v_limit)
    return min(v, maxvel_k)


@njit(cache=True, inline="always")
def _pure_rot(rot, uvec, k):
    """tcPureRotaryCheck: only rotary axes move."""
    return rot and uvec[k, 0] == 0.0 and uvec[k, 1] == 0.0 and uvec[k, 2] == 0.0


@njit(cache=True, inline="always")
def _sat(x, m):
    return max(-m, min(m, x))


@njit(cache=True, inline="always")
def _acc_toward(dv, dt, a_max, shortcuts):
    """``_sat(dv / dt, a_max)``; with ``shortcuts`` no division where dv is beyond ``a_max dt``
    either way by more than rounding (the bound is the result then)."""
    if shortcuts and a_max > 0.0:
        lim = a_max * dt * 1.000001
        if dv > lim:
            return a_max
        if dv < -lim:
            return -a_max
    return _sat(dv / dt, a_max)


# Packed per-segment arrays of the servo loop (few arguments a call: numba passes each array).
# geo (m, 25): start pose, end pose, arc (center, start and across unit vectors, radius, angle,
# consumed line length), unit X/Y/Z direction.
G_SP, G_EP, G_ARC, G_UV, G_N = 0, 5, 10, 22, 25
# fs (m, F_N): float state
(F_TARGET, F_REQVEL, F_MAXVEL, F_MAXACC, F_TOL, F_FINALVEL, F_PROGRESS, F_CURVEL, F_VBS, F_BLENDVEL,
 F_CYCLE, F_TERMVEL, F_BV_THIS, F_BV_NEXT, F_N) = range(15)
# fl (m, B_N): int8 flags
(B_TERM, B_KIND, B_BPREV, B_FINAL, B_FDEC, B_BLEND, B_SPLIT, B_ACTIVE, B_REMOVE, B_RAMP, B_PROT, B_WAIT,
 B_RAPID, B_N) = range(14)


def queue_arrays(cap):
    """Room for ``cap`` segments: ``(G, F)``, the servo loop's geometry and float state, whose
    columns :func:`prepare` writes in place (:func:`prepare_views` names them)."""
    return np.zeros((cap, G_N)), np.zeros((cap, F_N))


def prepare_views(G, F):
    """The columns of :func:`queue_arrays` that :func:`prepare` fills: ``spos, epos, arc, uvec``
    and ``target, reqvel, maxvel, maxacc, segtol, finalvel``."""
    return ((G[:, G_SP:G_SP + 5], G[:, G_EP:G_EP + 5], G[:, G_ARC:G_ARC + 12], G[:, G_UV:G_UV + 3]),
            (F[:, F_TARGET], F[:, F_REQVEL], F[:, F_MAXVEL], F[:, F_MAXACC], F[:, F_TOL], F[:, F_FINALVEL]))


def pack(m, G, F, block, kind, term, rotary, blend_prev, finalized, rapid, seg_wait, period, v_limit):
    """The queue of :func:`prepare` (written into :func:`queue_arrays`) as the servo loop's
    packed arrays ``(geo, fs, fl, block)``: the first ``m`` rows, no copies of the geometry."""
    geo, fs = G[:m], F[:m]
    fl = np.zeros((m, B_N), np.int8)
    # tpComputeBlendVelocity's angle: cos of half the angle between the directions (numpy's
    # arccos and cos, as they were measured against LinuxCNC)
    cos_t = np.zeros(max(m - 1, 0))
    if m > 1:
        uv = geo[:, G_UV:G_UV + 3]
        cos_t = np.cos(np.arccos(-np.clip((uv[:-1] * uv[1:]).sum(axis=1), -1.0, 1.0)) / 2.0)
    _pack_kernel(m, fs, fl, block, kind, term, rotary, blend_prev, finalized, np.asarray(rapid, np.bool_),
                 seg_wait, period, v_limit, geo, cos_t)
    return geo, fs, fl, np.ascontiguousarray(block[:m])


@njit(cache=True, inline="always")
def _nmin(a, b):
    """numpy's ``minimum`` of two floats (a NaN wins)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@njit(cache=True, inline="always")
def _nmax(a, b):
    """numpy's ``maximum`` of two floats (a NaN wins)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@njit(cache=True, error_model="numpy")
def _pack_kernel(m, fs, fl, block, kind, term, rotary, blend_prev, finalized, rapid, seg_wait, period, v_limit,
                 geo, cos_t):
    """The flags of each segment, its period, and tpComputeBlendVelocity for every segment and the
    one after it (the planner computes it every period, from values that do not change: here
    once): ``F_BV_THIS``, the blend speed of each segment into the next, ``F_BV_NEXT``, of the
    next out of it (0 for the last). IEEE division (a speed of 0 gives inf or NaN, no blend)."""
    for k in range(m):
        fs[k, F_CYCLE] = period
        fl[k, B_TERM] = term[k]
        fl[k, B_KIND] = kind[k]
        fl[k, B_BPREV] = blend_prev[k]
        fl[k, B_FINAL] = finalized[k]
        fl[k, B_PROT] = rotary[k] and geo[k, G_UV] == 0.0 and geo[k, G_UV + 1] == 0.0 and geo[k, G_UV + 2] == 0.0
        fl[k, B_WAIT] = seg_wait[k]
        fl[k, B_RAPID] = rapid[block[k]]
    if m < 2:
        return
    acc0, vr0 = _blend_reach(fs, fl, 0, v_limit)
    for k in range(m - 1):
        acc1, vr1 = _blend_reach(fs, fl, k + 1, v_limit)
        t_reach = _nmin(fs[k, F_TARGET] / vr0, fs[k + 1, F_TARGET] / vr1)
        t_blend = _nmin(t_reach, _nmax(vr0 / acc0, vr1 / acc1))
        vb1 = _nmin(vr0, t_blend * acc0)
        vb2 = _nmin(vr1, t_blend * acc1)
        tol = fs[k, F_TOL]
        vt = math.inf
        if tol > 0.0 and cos_t[k] > _MIN_COS_THETA:
            vt = 2.0 * math.sqrt(acc0 * tol / cos_t[k])
        fs[k, F_BV_THIS] = _nmin(vb1, vt)
        fs[k, F_BV_NEXT] = _nmin(vb2, vt)
        acc0, vr0 = acc1, vr1
    fs[m - 1, F_BV_THIS] = 0.0
    fs[m - 1, F_BV_NEXT] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _blend_reach(fs, fl, k, v_limit):
    """Segment k's acceleration (tpGetScaledAccel) and the speed it can reach for a blend."""
    acc = fs[k, F_MAXACC] * (0.5 if (fl[k, B_TERM] == PARABOLIC or fl[k, B_BPREV] != 0) else 1.0) \
        * (BLEND_ACC_RATIO_TANGENTIAL if fl[k, B_KIND] == ARC else 1.0)
    tv = _nmin(fs[k, F_REQVEL], fs[k, F_MAXVEL])
    if fl[k, B_PROT] == 0:
        tv = _nmin(tv, v_limit)
    length = fs[k, F_TARGET] * (1.0 if fl[k, B_FINAL] != 0 else 0.5)
    return acc, _nmin(math.sqrt(acc * length), tv)


@njit(cache=True)
def reset(fs, fl, i0, i1, period):
    """Segments ``i0 .. i1 - 1`` of the packed queue back to their state before :func:`run`."""
    for k in range(i0, i1):
        fs[k, F_PROGRESS] = 0.0
        fs[k, F_CURVEL] = 0.0
        fs[k, F_VBS] = 0.0
        fs[k, F_BLENDVEL] = 0.0
        fs[k, F_CYCLE] = period
        fs[k, F_TERMVEL] = 0.0
        for j in (B_FDEC, B_BLEND, B_SPLIT, B_ACTIVE, B_REMOVE, B_RAMP):
            fl[k, j] = 0


# ---------------------------------------------------------------------------------------------
# The servo cycles: one loop, no calls with array arguments inside it (numba counts the
# references of every array passed, about 30 ns each here: more than the work of a period).
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _kappa(de, kinetic):
    if kinetic == 1:
        return max(de, 0.0)
    if kinetic == 2:
        return de
    return abs(de)


@njit(cache=True)
def run(geo, fs, fl, block, i0, i1, wait_s, v_limit, period, samples, seg_of, out_cycles, econst, kinetic,
        blk_e, blk_span, skip_idle, shortcuts=True):
    """Run the trajectory planner over segments ``i0 .. i1 - 1``, one servo period a step, from
    rest at segment i0's start (tp.c ``tpRunCycle`` and what it calls).

    Parameters
    ----------
    geo, fs, fl, block
        The queue (:func:`pack`); ``fs`` and ``fl`` also hold the loop's state.
    i0, i1 : int
        The segments to run (``i0`` after a wait or the first: the queue starts empty).
    wait_s : (n,) float64
        Time the planner stands still before block k when it waits (dwell, task latency).
    samples : (c, 5) float64
        Where to write the planner's pose at the end of each period (rows beyond ``c`` are not
        written; a (0, 5) array only counts).
    seg_of : (c,) int64
        The block reported at each period (LinuxCNC's ``motion.program-line``: of the faster
        segment while two blend; -1 while the planner stands).
    out_cycles : (n,) int64
        Periods each block is the reported one.
    econst : (6,) float64
        ``J_B, J_Cz, M_Bmax, M_Cmax, k_EB, k_EC`` (SI) for the energy of the motion.
    kinetic : int
        0 ``absolute``, 1 ``positive``, 2 ``signed`` (SPEC 3's κ).
    blk_e : (n, 2) float64
        Friction and kinetic energy (J) of the joint motion while the block is the reported one:
        LinuxCNC's joint command is ``(p[k-3] + 4 p[k-2] + p[k-1]) / 6`` of the planner's poses
        p (measured, docs/linuxcnc.md), two periods behind, so its step goes to the block
        reported two periods before; between consecutive joint poses ω = Δθ / period, friction
        ``(M_max - k_E |ω|) |Δθ|`` and κ of the change of ``½ J ω²`` (SPEC 11).
    blk_span : (n, 2) int64
        First and last period (of the joint motion, counted from this run's start; -1: none) in
        which a joint moves while the block is the reported one.
    skip_idle : int
        Periods of the first wait not to stand (the run before this one settled in them).
    shortcuts : bool
        Leave out the work of a period whose result is known without it (the root of the
        trapezoid's speed where the target speed bounds it, the end-of-segment check where the
        segment's end is farther than a period can reach): the same results, bit for bit, as
        without them (tests/test_planner.py runs both).

    Returns
    -------
    int
        The number of periods run: standing still before a block, and the joint interpolator's
        :data:`SETTLE` periods of settling at the end (its last step to rest), included.
    """
    cur = np.empty(5)
    for a in range(5):
        cur[a] = geo[i0, G_SP + a] if i1 > i0 else 0.0
    cap = samples.shape[0]
    hist = np.empty((4, 5))          # the last three planner poses, the last joint pose
    for r in range(4):
        for a in range(5):
            hist[r, a] = cur[a]
    e_prev = 0.0
    lag1 = -1
    lag2 = -1
    cyc = 0
    i = i0
    skip = skip_idle
    standing = 0
    settle = SETTLE
    last_b = -1
    while True:
        rep = -1
        if standing > 0:
            standing -= 1
        elif i >= i1:
            if settle == 0:
                break
            settle -= 1
        elif fl[i, B_WAIT] and not fl[i, B_ACTIVE] and fs[i, F_PROGRESS] == 0.0 and skip >= 0:
            standing = int(round(wait_s[block[i]] / period)) - skip
            skip = -1                    # stood (or skipped) this wait: not again
            continue
        else:
            skip = 0
            nx = i + 1 if (i + 1 < i1 and not fl[i + 1, B_WAIT]) else -1
            nx2 = i + 2 if (nx >= 0 and i + 2 < i1 and not fl[i + 2, B_WAIT]) else -1
            if not fl[i, B_ACTIVE]:
                # tpActivateSegment: short tangent segments ramp their speed instead
                tv = min(fs[i, F_REQVEL], max_target_vel(fs[i, F_REQVEL], fs[i, F_MAXVEL], fl[i, B_PROT], v_limit))
                den = fs[i, F_CURVEL] + min(fs[i, F_FINALVEL], tv)
                seg_t = 2.0 * (fs[i, F_TARGET] - fs[i, F_PROGRESS]) / den if den > 0.0 else math.inf
                if seg_t < 1.0 / RAMP_FREQ and not fl[i, B_RAPID] and fl[i, B_TERM] == TANGENT:
                    fl[i, B_RAMP] = 1
                fl[i, B_ACTIVE] = 1
                fl[i, B_BLEND] = 0
                fl[i, B_FDEC] = 0
            rep = i
            # the updates of this period: (segment, its next, target speed override), up to two
            ka = -1
            kb = -1
            nb = -1
            tvb = -1.0
            if fl[i, B_SPLIT]:
                # tpHandleSplitCycle: i ends, its next runs the rest of the period
                if not fl[i, B_REMOVE]:
                    fs[i, F_PROGRESS] = fs[i, F_TARGET]
                    fl[i, B_REMOVE] = 1
                    if nx >= 0:
                        if fl[i, B_TERM] == TANGENT:
                            fs[nx, F_CYCLE] = period - fs[i, F_CYCLE]
                            fs[nx, F_CURVEL] = fs[i, F_TERMVEL]
                        kb = nx
                        nb = nx2
            elif not fl[i, B_REMOVE]:
                fs[i, F_CYCLE] = period
                ka = i
            for stage in range(2):
                if stage == 0:
                    k, kn, tvo = ka, nx, -1.0
                else:
                    k, kn, tvo = kb, nb, tvb
                if k < 0:
                    continue
                # ---- tpUpdateCycle(k, kn) ----
                v0 = fs[k, F_CURVEL]
                if not fl[k, B_BLEND]:
                    fs[k, F_VBS] = v0
                term = fl[k, B_TERM]
                a_max = scaled_acc(fs[k, F_MAXACC], term, fl[k, B_BPREV], fl[k, B_KIND])
                dt_k = fs[k, F_CYCLE]
                tgt = fs[k, F_TARGET]
                tvel = fs[k, F_REQVEL] if tvo < 0.0 else tvo
                tv = min(fs[k, F_REQVEL], max_target_vel(tvel, fs[k, F_MAXVEL], fl[k, B_PROT], v_limit))
                vf = 0.0                                       # tpGetRealFinalVel
                if term == TANGENT:
                    vn = 0.0
                    if kn >= 0:
                        vn = min(fs[kn, F_REQVEL], max_target_vel(fs[kn, F_REQVEL], fs[kn, F_MAXVEL],
                                                                 fl[kn, B_PROT], v_limit))
                    vf = min(fs[k, F_FINALVEL], min(tv, vn))
                pr = fs[k, F_PROGRESS]
                dx = tgt - pr
                if fl[k, B_RAMP] and term == TANGENT and vf >= _VEL_EPS:
                    vavg = 0.5 * (v0 + vf)
                    dtr = max(dx / vavg, 1e-16) if vavg > _VEL_EPS else 1e-16
                    acc = _sat((vf - v0) / dtr, a_max)
                    vdes = vf
                else:
                    # findTrapezoidalDesiredVel: the largest speed that can still end at vf within dx
                    # (its root only where that may be below tv; above, tv bounds it: the same acc)
                    dtt = max(dt_k, _TIME_EPS)
                    t3 = a_max * dtt * 0.5
                    disc = vf * vf + a_max * (2.0 * dx - v0 * dtt) + t3 * t3
                    lim = tv + t3
                    if shortcuts and tv >= 0.0 and disc > lim * lim * 1.000001:
                        acc = _acc_toward(tv - v0, dtt, a_max, shortcuts)
                        vdes = -t3 + math.sqrt(disc) if acc < 0.0 else math.inf
                    else:
                        vdes = -t3
                        if disc > t3 * t3:
                            vdes += math.sqrt(disc)
                        acc = _acc_toward(_sat(vdes, tv) - v0, dtt, a_max, shortcuts)
                # tcUpdateDistFromAccel
                v_next = v0 + acc * dt_k
                if v_next < 0.0:
                    v_next = 0.0
                    if dx < v0 * dt_k:
                        pr = tgt
                else:
                    pr = min(pr + (v_next + v0) * 0.5 * dt_k, tgt)
                fs[k, F_PROGRESS] = pr
                fs[k, F_CURVEL] = v_next
                fl[k, B_FDEC] = abs(vdes - v_next) < _VEL_EPS and acc < 0.0
                # tpCheckEndCondition
                fs[k, F_CYCLE] = period
                dx = tgt - pr
                split_t = -1.0
                split_v = 0.0
                if dx <= _POS_EPS:
                    fs[k, F_PROGRESS] = tgt
                    split_t, split_v = 0.0, v_next
                    if term == STOP or term == EXACT:
                        fl[k, B_REMOVE] = 1
                elif term != STOP and term != EXACT and (
                        not shortcuts or dx <= (max(v_next, vf) + a_max * period) * period * 1.000001 + 1e-9):
                    # (farther than the segment can reach in a period at any speed the check allows: no
                    # split, as the check below would find at the cost of up to five divisions and a root)
                    v_f = vf
                    v_avg = 0.5 * (v_next + v_f)
                    dt = _TIME_EPS / 2.0
                    go = True
                    if v_avg > _VEL_EPS:
                        dt = max(dt, dx / v_avg)
                    elif dx > v_avg * period and dx > _POS_EPS:
                        go = False
                    if go:
                        a = (v_f - v_next) / dt
                        if abs(a) > a_max:
                            a = a_max if a > 0 else -a_max
                            disc = (v_next / a) * (v_next / a) + 2.0 / a * dx
                            if disc < 0.0:
                                go = False
                            elif disc < _TIME_EPS * _TIME_EPS:
                                dt = -v_next / a
                            elif a > 0.0:
                                dt = -v_next / a + math.sqrt(disc)
                            else:
                                dt = -v_next / a - math.sqrt(disc)
                            if go:
                                v_f = v_next + dt * a
                        if go:
                            if dt < _TIME_EPS:
                                fs[k, F_PROGRESS] = tgt
                                split_t, split_v = 0.0, v_f
                            elif dt < period:
                                split_t, split_v = dt, v_f
                if split_t >= 0.0 and not (fl[k, B_SPLIT] and split_t > 0.0):   # tcSetSplitCycle
                    fl[k, B_SPLIT] = 1
                    fs[k, F_CYCLE] = split_t
                    fs[k, F_TERMVEL] = split_v
                # ---- after i's regular update: the parabolic blend into nx ----
                if stage == 0 and nx >= 0 and fl[i, B_TERM] == PARABOLIC:
                    # tpComputeBlendVelocity (from values that do not change: computed by pack)
                    fs[i, F_BLENDVEL] = fs[i, F_BV_THIS]
                    fs[nx, F_BLENDVEL] = fs[i, F_BV_NEXT]
                    if fl[i, B_FDEC] and fs[i, F_CURVEL] < fs[i, F_BLENDVEL]:
                        fl[i, B_BLEND] = 1
                    if fl[i, B_BLEND]:
                        # tpUpdateBlend: the next segment's speed follows this one's slowing down
                        vs = fs[i, F_VBS]
                        prog = max(min((vs - fs[i, F_CURVEL]) / max(vs, _VEL_EPS), 1.0), 0.0)
                        tvb = prog * fs[nx, F_BLENDVEL] * (vs / fs[i, F_BLENDVEL])
                        kb = nx
                        nb = -1
            if kb >= 0:
                if ka < 0:
                    # the split period reports the next segment unless i (tangent) took longer
                    if not (fs[i, F_CYCLE] > fs[kb, F_CYCLE] and fl[i, B_TERM] == TANGENT):
                        rep = kb
                elif not fs[i, F_CURVEL] > fs[kb, F_CURVEL]:
                    rep = kb
            rep = block[rep]
            out_cycles[rep] += 1
        # ---- the planner's pose: the head's point plus the blending next's displacement ----
        if i < i1:
            for q in range(2):
                k = i if q == 0 else i + 1
                if q == 1 and (k >= i1 or fl[k, B_WAIT] or fs[k, F_PROGRESS] == 0.0):
                    break
                sp = fs[k, F_PROGRESS]
                if fl[k, B_KIND] == LINE:
                    f = sp / fs[k, F_TARGET]
                    for a in range(5):
                        v = f * (geo[k, G_EP + a] - geo[k, G_SP + a])
                        cur[a] = geo[k, G_SP + a] + v if q == 0 else cur[a] + v
                else:
                    r = geo[k, G_ARC + 9]
                    ll = geo[k, G_ARC + 11]
                    for a in range(3):
                        v = _arc_coord(geo[k, G_SP + a], geo[k, G_ARC + a], geo[k, G_ARC + 3 + a],
                                       geo[k, G_ARC + 6 + a], r, ll, sp)
                        cur[a] = v if q == 0 else cur[a] + v - geo[k, G_SP + a]
                    if q == 0:
                        cur[3] = geo[k, G_SP + 3]
                        cur[4] = geo[k, G_SP + 4]
        # ---- the joint interpolator and the energy of its step (SPEC 11) ----
        moving = False
        db = 0.0
        dc = 0.0
        for a in range(5):
            jv = (hist[0, a] + 4.0 * hist[1, a] + hist[2, a]) / 6.0
            if abs(jv - hist[3, a]) > 1e-9:
                moving = True
            if a == 3:
                db = math.radians(jv - hist[3, a])
            elif a == 4:
                dc = math.radians(jv - hist[3, a])
            hist[3, a] = jv
            hist[0, a] = hist[1, a]
            hist[1, a] = hist[2, a]
            hist[2, a] = cur[a]
        # the step's block: reported two periods before; where the planner stood then, the one
        # that starts to move (reported a period before), else the one that came to rest
        b = lag1 if lag1 >= 0 else (lag2 if lag2 >= 0 else last_b)
        lag1 = lag2
        lag2 = rep
        last_b = b
        if b >= 0:
            wb = db / period
            wc = dc / period
            e = 0.5 * econst[0] * wb * wb + 0.5 * econst[1] * wc * wc
            blk_e[b, 0] += (econst[2] - econst[4] * abs(wb)) * abs(db) + (econst[3] - econst[5] * abs(wc)) * abs(dc)
            blk_e[b, 1] += _kappa(e - e_prev, kinetic)
            e_prev = e
            if moving:
                if blk_span[b, 0] < 0:
                    blk_span[b, 0] = cyc
                blk_span[b, 1] = cyc
        if cyc < cap:
            samples[cyc, :] = cur
            seg_of[cyc] = rep
        cyc += 1
        if i < i1 and rep >= 0 and fl[i, B_REMOVE]:
            i += 1
    return cyc


@njit(cache=True, inline="always")
def _arc_coord(start, center, e0, e1, r, ll, sp):
    """One coordinate of a blend arc's point at progress ``sp``: its consumed line part from
    ``start`` to the arc's start, then the circle about ``center`` from ``e0`` towards ``e1``."""
    if sp < ll:
        a0 = center + r * e0
        return start + (sp / ll) * (a0 - start)
    ang = (sp - ll) / r
    return center + r * (math.cos(ang) * e0 + math.sin(ang) * e1)


@njit(cache=True, parallel=True)
def run_groups(geo, fs, fl, block, starts, wait_s, v_limit, period, out_cycles, econst, kinetic, blk_e, blk_span,
               group_cycles):
    """:func:`run` over independent stretches of the queue at once (one thread a stretch).

    The queue empties at every wait (an M code, a dwell): the head stands still there, so the
    stretches between waits are planned alone. ``starts`` (g + 1,) bounds the stretches; each one
    after the first starts at a wait of at least :data:`SETTLE` periods, in which the stretch before
    it settles (so that the sum is the one run, period for period). ``group_cycles`` (g,) gets each stretch's
    periods; the spans in ``blk_span`` are counted from each stretch's start.
    """
    g = len(starts) - 1
    for q in prange(g):
        c = run(geo, fs, fl, block, starts[q], starts[q + 1], wait_s, v_limit, period, np.empty((0, 5)),
                np.empty(0, np.int64), out_cycles, econst, kinetic, blk_e, blk_span, SETTLE if q > 0 else 0)
        group_cycles[q] = c
