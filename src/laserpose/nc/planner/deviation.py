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


def cut_segments(cl) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CL chords a laser-on motion follows: start and end points (k, 3) and axes (k, 2, 3),
    in order (consecutive points of one contour; repeated points left out)."""
    xyz, ax = np.asarray(cl.xyz, float), np.asarray(cl.axis, float)
    contour = np.asarray(cl.contour)
    same = (contour[1:] == contour[:-1]) & (contour[1:] >= 0)
    same &= np.any(xyz[1:] != xyz[:-1], axis=1) | np.any(ax[1:] != ax[:-1], axis=1)
    k = np.flatnonzero(same)
    return (np.ascontiguousarray(xyz[k]), np.ascontiguousarray(xyz[k + 1]),
            np.ascontiguousarray(np.stack([ax[k], ax[k + 1]], axis=1)))


@njit(cache=True)
def _deviations(tip, axis, laser, p0, p1, a01, window, out_tip, out_axis, out_seg):
    """Per laser-on sample: the distance of its tip from the nearest CL chord near the last one
    (a forward search; the whole rest at the start of each laser-on run) and the angle of its
    axis from slerp(a0, a1, u) at the tip's projection u on that chord (degrees)."""
    n = tip.shape[0]
    k = p0.shape[0]
    ptr = 0
    was_on = False
    for s in range(n):
        if not laser[s]:
            was_on = False
            out_tip[s] = 0.0
            out_axis[s] = 0.0
            out_seg[s] = -1
            continue
        lo = max(ptr - 2, 0)
        hi = k if not was_on else min(ptr + window, k)
        was_on = True
        best = math.inf
        bu = 0.0
        bq = ptr
        for q in range(lo, hi):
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
            d = math.sqrt(ex * ex + ey * ey + ez * ez)
            if d < best:
                best = d
                bu = u
                bq = q
        ptr = bq
        out_tip[s] = best
        out_seg[s] = bq
        # the reference axis: slerp of the chord's axes at u
        c0 = a01[bq, 0, 0] * a01[bq, 1, 0] + a01[bq, 0, 1] * a01[bq, 1, 1] + a01[bq, 0, 2] * a01[bq, 1, 2]
        om = math.acos(max(-1.0, min(1.0, c0)))
        ref = np.empty(3)
        if om < 1e-12:
            for i in range(3):
                ref[i] = a01[bq, 0, i]
        else:
            w0 = math.sin((1.0 - bu) * om) / math.sin(om)
            w1 = math.sin(bu * om) / math.sin(om)
            for i in range(3):
                ref[i] = w0 * a01[bq, 0, i] + w1 * a01[bq, 1, i]
        dot = (ref[0] * axis[s, 0] + ref[1] * axis[s, 1] + ref[2] * axis[s, 2])
        nr = math.sqrt(ref[0] ** 2 + ref[1] ** 2 + ref[2] ** 2)
        na = math.sqrt(axis[s, 0] ** 2 + axis[s, 1] ** 2 + axis[s, 2] ** 2)
        out_axis[s] = math.degrees(math.acos(max(-1.0, min(1.0, dot / (nr * na)))))


def path_deviation(joints: np.ndarray, laser: np.ndarray, cl, machine, window: int = 64):
    """Deviation of sampled joint poses from the CL path, laser on (SPEC 11).

    Parameters
    ----------
    joints : (m, 5) float64
        Joint poses (pivot X Y Z mm in the part frame, NC B C degrees), one a servo period.
    laser : (m,) bool
        The laser is on.
    cl : CLData
        The CL points the program cuts.

    Returns
    -------
    tip_mm, axis_deg : (m,) float64
        Distance of the tip from the nearest CL chord, angle of the axis from a(u) there (0 where
        the laser is off).
    seg : (m,) int64
        That chord's index among :func:`cut_segments` (-1: laser off).
    """
    tip, axis = tip_and_axis(joints, machine)
    p0, p1, a01 = cut_segments(cl)
    m = len(joints)
    out_t, out_a, out_s = np.zeros(m), np.zeros(m), np.full(m, -1, np.int64)
    if len(p0):
        _deviations(np.ascontiguousarray(tip), np.ascontiguousarray(axis), np.ascontiguousarray(laser, np.bool_),
                    p0, p1, a01, window, out_t, out_a, out_s)
    return out_t, out_a, out_s
