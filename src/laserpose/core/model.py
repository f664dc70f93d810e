"""Plain data passed between the readers, the core and the writers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # numpy only for the annotations here: the CLI's --help imports this module
    import numpy as np

#: The kinetic modes of eq 16 (SPEC 3), in the order of the kernels' integer codes.
KINETIC_MODES = ("absolute", "positive", "signed")
#: The two methods of the paper (SPEC 4).
METHODS = ("global", "local")


@dataclass
class CLData:
    """CL points of a program, as read from a file (SPEC sections 1, 6, 8).

    Attributes
    ----------
    xyz : ndarray, shape (n, 3)
        Cut points, mm.
    axis : ndarray, shape (n, 3)
        Unit tool axes (normalised by the reader).
    contour : ndarray of int64, shape (n,)
        Contour index from 0 in order of first appearance; -1 for via points.
    labels : list of str
        Contour labels, by contour index.
    lines : ndarray of int64, shape (n,)
        1-based source line of each point.
    path : str
        Source file, for messages.
    normalized_axes : int
        Tool axes whose length differed from 1 by more than 1e-9.
    info : dict
        Reader extras for the summary (e.g. ``cl_feed_mm_min``).
    warnings : list of str
    reader : dict
        Reader data the edges use and the summary does not show (APT: the
        frame statement of each point, the full circles).
    feed : ndarray, shape (n,), or None
        The CL data's feed of the move arriving at each point, mm/min (APT ``FEDRAT`` in force, a
        CSV's ``feed_mm_min`` column); NaN where the data gives none; None: no feeds (SPEC 10a).
    """

    xyz: np.ndarray
    axis: np.ndarray
    contour: np.ndarray
    labels: list[str]
    lines: np.ndarray
    path: str = "<memory>"
    normalized_axes: int = 0
    info: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    reader: dict = field(default_factory=dict)
    feed: "np.ndarray | None" = None

    @property
    def n(self) -> int:
        return len(self.xyz)

    @classmethod
    def from_arrays(cls, xyz, axis, contour=None, labels=None, path="<memory>") -> "CLData":
        """CL data from arrays (tests, demo); the axes are normalised here."""
        import numpy as np
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        axis = np.asarray(axis, dtype=float).reshape(-1, 3)
        norm = np.linalg.norm(axis, axis=1)
        axis = axis / norm[:, None]
        n = len(xyz)
        if contour is None:
            contour = np.zeros(n, dtype=np.int64)
        contour = np.asarray(contour, dtype=np.int64)
        if labels is None:
            labels = [str(k) for k in range(int(contour.max(initial=-1)) + 1)]
        return cls(xyz, axis, contour, list(labels), np.arange(1, n + 1), path,
                   int(np.sum(np.abs(norm - 1.0) > 1e-9)))


def segment_feeds(cl: CLData, machine, first_point=None):
    """Cutting feed (m/s) of the segment arriving at each node (SPEC 10a): the CL data's feed of its
    first point where it gives one, else the machine's ``feed_mm_min`` (a scalar without CL feeds:
    the paper's constant F)."""
    import numpy as np
    if cl.feed is None:
        return machine.feed_si
    f = np.asarray(cl.feed, dtype=float)
    if first_point is not None:
        f = f[first_point]
    return np.where(np.isnan(f), machine.feed_si, f / 60000.0)
