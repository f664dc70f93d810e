"""How far the planned motion leaves the cut (SPEC 11, issue 21): the tip from the CL chords and the
tool axis from a(u), laser on, period by period, with LinuxCNC's joint interpolation."""

from __future__ import annotations

import math

import numpy as np

from laserpose.core.jit import njit_always as njit   # (a search per servo period)
from laserpose.core.kinematics import forward, pivot


def joints_of(samples: np.ndarray, machine, output: str) -> np.ndarray:
    """The machine's joints (pivot X Y Z, NC B C) of the planner's poses: a joint program's X Y Z
    are the pivot; a tcp program's the tip (SPEC 2: pivot = tip + the head's offsets)."""
    j = np.array(samples, float, copy=True)
    if output == "tcp":
        b = np.radians(j[:, 3] * machine.b_direction)
        c = np.radians(j[:, 4] * machine.c_direction)
        j[:, 0], j[:, 1], j[:, 2] = pivot(j[:, :3], b, c, machine.l1_mm, machine.l2_mm)
    return j


def tip_and_axis(joints: np.ndarray, machine) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics (SPEC eq 5, 6) of joint poses (pivot, NC B C): tip (m, 3) mm, axis (m, 3)."""
    b = np.radians(joints[:, 3] * machine.b_direction)
    c = np.radians(joints[:, 4] * machine.c_direction)
    return forward(joints[:, 0], joints[:, 1], joints[:, 2], b, c, machine.l1_mm, machine.l2_mm)


def cut_segments(cl) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The CL chords a laser-on motion follows: start and end points (k, 3), axes (k, 2, 3), in
    order (consecutive points of one contour; repeated points left out), and for each chord the
    first and one-past-last chord of its contour (k, 2) int64."""
    xyz, ax = np.asarray(cl.xyz, float), np.asarray(cl.axis, float)
    contour = np.asarray(cl.contour)
    same = (contour[1:] == contour[:-1]) & (contour[1:] >= 0)
    same &= np.any(xyz[1:] != xyz[:-1], axis=1) | np.any(ax[1:] != ax[:-1], axis=1)
    k = np.flatnonzero(same)
    cid = contour[k + 1]
    new = np.r_[True, cid[1:] != cid[:-1]] if len(k) else np.zeros(0, bool)
    first = np.flatnonzero(new)
    ends = np.r_[first[1:], len(k)]
    which = np.cumsum(new) - 1
    span = np.stack([first[which], ends[which]], axis=1).astype(np.int64) if len(k) else np.zeros((0, 2), np.int64)
    return (np.ascontiguousarray(xyz[k]), np.ascontiguousarray(xyz[k + 1]),
            np.ascontiguousarray(np.stack([ax[k], ax[k + 1]], axis=1)), np.ascontiguousarray(span))


#: Chords per group of the search's bounding spheres, small and large (a laser-on run's first
#: sample searches all the rest; the others a window of 66 chords).
GROUP = 8
BIG_GROUP = 256


def chord_groups(p0, p1, size: int = GROUP) -> tuple[np.ndarray, np.ndarray]:
    """Bounding spheres of consecutive chords, ``size`` at a time: centres (g, 3) and radii (g,)
    mm, each radius with a margin over rounding, so that no point of a group's chords lies outside
    its sphere."""
    k = len(p0)
    g = (k + size - 1) // size
    if k == 0:
        return np.zeros((0, 3)), np.zeros(0)
    pad = g * size - k   # the last group padded with its own last chord
    ends = np.stack([np.concatenate([p0, np.repeat(p0[-1:], pad, axis=0)]),
                     np.concatenate([p1, np.repeat(p1[-1:], pad, axis=0)])], axis=1).reshape(g, 2 * size, 3)
    centre = 0.5 * (ends.min(axis=1) + ends.max(axis=1))
    radius = np.sqrt(((ends - centre[:, None, :]) ** 2).sum(axis=2)).max(axis=1) * (1 + 1e-12) + 1e-9
    return np.ascontiguousarray(centre), radius


def cut_path(cl) -> tuple:
    """What the search of :func:`path_deviation` needs of the CL data, made once a plan: the chords
    (:func:`cut_segments`), their groups' spheres (:func:`chord_groups`) and the search's memory
    (each chord's last distance and the tip's motion then, inf: never; then the tip's motion so
    far and the last tip: a (2 k + 4,) array)."""
    p0, p1, a01, span = cut_segments(cl)
    k = len(p0)
    state = np.full(2 * k + 4, np.inf)
    state[2 * k] = 0.0
    return (p0, p1, a01, span) + chord_groups(p0, p1) + chord_groups(p0, p1, BIG_GROUP) + (state,)


@njit(cache=True)
def _chord(tip, s, p0, p1, q):
    """Distance of sample ``s``'s tip from chord ``q``, and its projection u on it."""
    dx = p1[q, 0] - p0[q, 0]
    dy = p1[q, 1] - p0[q, 1]
    dz = p1[q, 2] - p0[q, 2]
    ll = dx * dx + dy * dy + dz * dz
    u = 0.0
    if ll > 0.0:
        u = ((tip[s, 0] - p0[q, 0]) * dx + (tip[s, 1] - p0[q, 1]) * dy + (tip[s, 2] - p0[q, 2]) * dz) / ll
        u = min(1.0, max(0.0, u))
    ex = tip[s, 0] - (p0[q, 0] + u * dx)
    ey = tip[s, 1] - (p0[q, 1] + u * dy)
    ez = tip[s, 2] - (p0[q, 2] + u * dz)
    return math.sqrt(ex * ex + ey * ey + ez * ez), u


@njit(cache=True)
def _sphere_gap(tip, s, centre, radius, g):
    """A lower bound of the distance of sample ``s``'s tip from every chord of group ``g``."""
    cd = math.sqrt((tip[s, 0] - centre[g, 0]) ** 2 + (tip[s, 1] - centre[g, 1]) ** 2
                   + (tip[s, 2] - centre[g, 2]) ** 2)
    return cd * (1.0 - 1e-12) - radius[g]


@njit(cache=True)
def _deviations(tip, axis, laser, p0, p1, a01, span, window, centre, radius, centre2, radius2, state, out_tip,
                out_axis, out_seg):
    """Per laser-on sample: the distance of its tip from the nearest CL chord near the last one
    (a forward search within the last one's contour; the whole rest at the start of each laser-on
    run) and the angle of its axis from slerp(a0, a1, u) at the tip's projection u on that chord
    (degrees). Within a run the search keeps to one contour: where another contour's chords lie
    on this one's (a second pass over the same edge) a nearer one of them is not the cut, and
    its axes are not the reference (the NX file nx_variable_contour_ust_a2.cls: a tip 3.6 mm off,
    measured against the next contour's chords for the rest of the run).

    The nearest chord is found exactly, without the distance of every chord of the range: a chord
    is left out where a lower bound of its distance exceeds that of the last sample's chord (which
    is taken first): its distance when last taken less the tip's motion since (the triangle
    inequality, on ``state``), or its group's bounding sphere (:data:`GROUP` chords: ``centre``,
    ``radius``; :data:`BIG_GROUP`: ``centre2``, ``radius2``). The chord
    chosen, its u and both deviations are those of a search over all of them, to the bit (the
    earliest of equal distances; a chord left out is farther than the one chosen)."""
    n = tip.shape[0]
    k = p0.shape[0]
    last = state[:k]
    when = state[k:2 * k]
    moved = state[2 * k]
    ptr = 0
    was_on = False
    for s in range(n):
        # the tip's motion so far, rounded up (a bound may only be too low)
        if state[2 * k + 1] != math.inf:
            dm = math.sqrt((tip[s, 0] - state[2 * k + 1]) ** 2 + (tip[s, 1] - state[2 * k + 2]) ** 2
                           + (tip[s, 2] - state[2 * k + 3]) ** 2)
            moved = moved + dm * (1.0 + 1e-14) + 4.5e-16 * moved + 1e-300
        state[2 * k + 1] = tip[s, 0]
        state[2 * k + 2] = tip[s, 1]
        state[2 * k + 3] = tip[s, 2]
        if not laser[s]:
            was_on = False
            out_tip[s] = 0.0
            out_axis[s] = 0.0
            out_seg[s] = -1
            continue
        if was_on:
            lo = max(ptr - 2, span[ptr, 0])
            hi = min(ptr + window, span[ptr, 1])
        else:
            lo = max(ptr - 2, 0)
            hi = k
        was_on = True
        bound, _ = _chord(tip, s, p0, p1, ptr)
        bound = bound * (1.0 + 1e-12) + 1e-9
        best = math.inf
        bu = 0.0
        bq = ptr
        q = lo
        while q < hi:
            if q == lo or q % BIG_GROUP == 0:
                g = q // BIG_GROUP
                if _sphere_gap(tip, s, centre2, radius2, g) > bound:
                    q = min((g + 1) * BIG_GROUP, hi)
                    continue
            if q == lo or q % GROUP == 0:
                g = q // GROUP
                if _sphere_gap(tip, s, centre, radius, g) > bound:
                    q = min((g + 1) * GROUP, hi)
                    continue
            if last[q] != math.inf and last[q] - (moved - when[q]) > bound:
                q += 1
                continue
            d, u = _chord(tip, s, p0, p1, q)
            last[q] = d
            when[q] = moved
            if d < best:
                best = d
                bu = u
                bq = q
            q += 1
        ptr = bq
        out_tip[s] = best
        out_seg[s] = bq
        # the reference axis: slerp of the chord's axes at u
        c0 = a01[bq, 0, 0] * a01[bq, 1, 0] + a01[bq, 0, 1] * a01[bq, 1, 1] + a01[bq, 0, 2] * a01[bq, 1, 2]
        om = math.acos(max(-1.0, min(1.0, c0)))
        if om < 1e-12:
            r0, r1, r2 = a01[bq, 0, 0], a01[bq, 0, 1], a01[bq, 0, 2]
        else:
            w0 = math.sin((1.0 - bu) * om) / math.sin(om)
            w1 = math.sin(bu * om) / math.sin(om)
            r0 = w0 * a01[bq, 0, 0] + w1 * a01[bq, 1, 0]
            r1 = w0 * a01[bq, 0, 1] + w1 * a01[bq, 1, 1]
            r2 = w0 * a01[bq, 0, 2] + w1 * a01[bq, 1, 2]
        dot = (r0 * axis[s, 0] + r1 * axis[s, 1] + r2 * axis[s, 2])
        nr = math.sqrt(r0 ** 2 + r1 ** 2 + r2 ** 2)
        na = math.sqrt(axis[s, 0] ** 2 + axis[s, 1] ** 2 + axis[s, 2] ** 2)
        out_axis[s] = math.degrees(math.acos(max(-1.0, min(1.0, dot / (nr * na)))))
    state[2 * k] = moved


def path_deviation(joints: np.ndarray, laser: np.ndarray, cl, machine, window: int = 64, path=None):
    """Deviation of sampled joint poses from the CL path, laser on (SPEC 11).

    Parameters
    ----------
    joints : (m, 5) float64
        Joint poses (pivot X Y Z mm in the part frame, NC B C degrees), one a servo period.
    laser : (m,) bool
        The laser is on.
    cl : CLData
        The CL points the program cuts.
    path : tuple, optional
        :func:`cut_path` of ``cl``, made once for the calls of one plan (its stretches, in order:
        the search remembers what it measured).

    Returns
    -------
    tip_mm, axis_deg : (m,) float64
        Distance of the tip from the nearest CL chord, angle of the axis from a(u) there (0 where
        the laser is off).
    seg : (m,) int64
        That chord's index among :func:`cut_segments` (-1: laser off).
    """
    tip, axis = tip_and_axis(joints, machine)
    p0, p1, a01, span, centre, radius, centre2, radius2, state = cut_path(cl) if path is None else path
    m = len(joints)
    out_t, out_a, out_s = np.zeros(m), np.zeros(m), np.full(m, -1, np.int64)
    if len(p0):
        _deviations(np.ascontiguousarray(tip), np.ascontiguousarray(axis), np.ascontiguousarray(laser, np.bool_),
                    p0, p1, a01, span, window, centre, radius, centre2, radius2, state, out_t, out_a, out_s)
    return out_t, out_a, out_s
