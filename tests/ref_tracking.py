"""Plain-Python reference of SPEC 9's tracking, written from the SPEC alone (test oracle).

Recursive halving of the 1/64 steps, candidate poses enumerated over a window of windings and
sorted by (cost, canonical order), the singular stretch filled in afterwards. Angles in rad.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi
MIN_STEP = 2.0 ** -26
MAX_DC = math.radians(5.0)


def slerp(a0, a1, u):
    """a(u) = slerp(a0, a1, u) of SPEC 9 (normalised lerp for nearly equal axes)."""
    dot = sum(p * q for p, q in zip(a0, a1))
    cross = (a0[1] * a1[2] - a0[2] * a1[1], a0[2] * a1[0] - a0[0] * a1[2], a0[0] * a1[1] - a0[1] * a1[0])
    theta = math.atan2(math.sqrt(sum(c * c for c in cross)), dot)
    if theta < 1e-9:
        v = [p + u * (q - p) for p, q in zip(a0, a1)]
        n = math.sqrt(sum(c * c for c in v))
        return tuple(c / n for c in v)
    w0 = math.sin((1 - u) * theta) / math.sin(theta)
    w1 = math.sin(u * theta) / math.sin(theta)
    return tuple(w0 * p + w1 * q for p, q in zip(a0, a1))


def polar(a):
    return math.atan2(math.hypot(a[0], a[1]), a[2])


def all_poses(a, c_near):
    """Every pose (B, C) of axis a with C within 3 turns of c_near, in canonical order."""
    beta = polar(a)
    out = []
    for bb, c0 in ((beta, math.atan2(a[1], a[0])), (-beta, math.atan2(-a[1], -a[0]))):
        m0 = round((c_near - c0) / TWO_PI)
        for m in range(m0 - 3, m0 + 4):
            out.append((bb, c0 + TWO_PI * m))
    out.sort(key=lambda p: (-p[0], p[1]))
    return out


def nearest(a, bp, cp):
    poses = all_poses(a, cp)
    costs = [abs(b - bp) + abs(c - cp) for b, c in poses]
    best = min(costs)
    return poses[costs.index(best)]


def track_ref(a0, a1, b0, c0, tol, c_end=math.nan):
    """Knots ``[(u, B, C)]`` of the track from (b0, c0), and the C of the last regular pose."""
    knots = [[0.0, b0, c0, polar(a0) <= tol and b0 == 0.0]]
    flags = {"jump": False}

    def prev_pose():
        # the pose the next choice is measured from: the last knot, or, after singular knots,
        # B = 0 and the C of the last regular knot
        if knots[-1][3]:
            reg = [k for k in knots if not k[3]]
            return 0.0, (reg[-1][2] if reg else c0)
        return knots[-1][1], knots[-1][2]

    def step(ua, ub):
        a = slerp(a0, a1, ub)
        if (polar(a) <= tol) != knots[-1][3] and ub - ua > MIN_STEP:
            # into or out of a singular stretch: halved down to the smallest step, so that the
            # regular poses around a stretch lie at its borders (C carried continuously)
            mid = 0.5 * (ua + ub)
            step(ua, mid)
            step(mid, ub)
            return
        if polar(a) <= tol:
            knots.append([ub, 0.0, math.nan, True])
            return
        bp, cp = prev_pose()
        b, c = nearest(a, bp, cp)
        if not knots[-1][3] and abs(c - cp) > MAX_DC:
            if ub - ua > MIN_STEP:
                mid = 0.5 * (ua + ub)
                step(ua, mid)
                step(mid, ub)
                return
            flags["jump"] = True
        knots.append([ub, b, c, False])

    for k in range(64):
        step(k / 64, (k + 1) / 64)

    # singular stretches: C linear in u between the regular poses around them
    n = len(knots)
    i = 0
    while i < n:
        if knots[i][3] and math.isnan(knots[i][2]):
            j = i
            while j < n and knots[j][3] and (math.isnan(knots[j][2])):
                j += 1
            ua, ca = knots[i - 1][0], knots[i - 1][2]
            if j < n:
                ub, cb = knots[j][0], knots[j][2]
            else:
                ub, cb = 1.0, (c_end if not math.isnan(c_end) else ca)
            for k in range(i, j):
                knots[k][2] = ca + (cb - ca) * (knots[k][0] - ua) / (ub - ua)
            i = j
        else:
            i += 1
    reg = [k for k in knots if not k[3]]
    c_reg = reg[-1][2] if reg else c0
    return [(u, b, c) for u, b, c, _ in knots], c_reg, flags["jump"]
