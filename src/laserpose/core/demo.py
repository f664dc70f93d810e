"""The demo: a closed cutting loop on a domed part, like the paper's Fig. 4.

About 100 points on a sphere cap, cut clockwise; the tool axis is the
surface normal, 6-9 degrees off vertical, its azimuth winding once round.
The loop starts where a local choice starts near C = -60 deg and so runs
into the C limit of -360 deg before it closes.
"""

from __future__ import annotations

import numpy as np

from laserpose.core.model import CLData

CENTER = (2000.0, 1200.0)
SPHERE_R = 1900.0      # mm, radius of the dome
TOP_Z = 150.0          # mm, top of the dome
SEMI_AXES = (300.0, 200.0)


def demo_loop(n: int = 100, start_deg: float = -60.0) -> np.ndarray:
    """CL points ``(x, y, z, i, j, k)`` of the demo loop, shape (n + 1, 6).

    ``n`` distinct points clockwise round an ellipse projected onto a sphere
    cap, and the first point repeated at the end (a closed loop, SPEC 3).
    """
    t = np.radians(start_deg) - np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    # A slightly wavy ellipse so that the steps are not all alike.
    a, b = SEMI_AXES
    wave = 1.0 + 0.04 * np.sin(3 * t)
    dx = a * wave * np.cos(t)
    dy = b * wave * np.sin(t)
    cz = TOP_Z - SPHERE_R
    z = cz + np.sqrt(SPHERE_R ** 2 - dx ** 2 - dy ** 2)
    normal = np.stack([dx, dy, z - cz], axis=1) / SPHERE_R
    pts = np.column_stack([CENTER[0] + dx, CENTER[1] + dy, z, normal])
    return np.vstack([pts, pts[:1]])


def demo_cl(n: int = 100) -> CLData:
    """The demo loop as :class:`CLData` (one contour, label ``loop``)."""
    pts = demo_loop(n)
    return CLData.from_arrays(pts[:, :3], pts[:, 3:], labels=["loop"], path="demo-loop.csv")


def demo_csv_text(n: int = 100) -> str:
    """The demo loop as CL CSV text (with a header)."""
    rows = ["# laserpose demo: closed loop on a domed part, cut clockwise (like Wu et al. 2013, Fig. 4)",
            "x,y,z,i,j,k"]
    for p in demo_loop(n):
        rows.append(",".join(repr(float(v)) for v in p))
    return "\n".join(rows) + "\n"
