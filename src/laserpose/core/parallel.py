"""How the kernels that run on all cores split their work: a few chunks of a range, one thread a
chunk (``numba.prange`` over the chunk numbers), each with its own scratch. Every result is written
by one iteration alone, so it is the same, bit for bit, on any number of threads."""

from __future__ import annotations

from laserpose.core.jit import njit

#: Chunks a range is split into (a few per core, so that uneven chunks even out).
CHUNKS = 8


@njit(cache=True, inline="always")
def chunk(q, lo, hi):
    """``(start, stop)`` of chunk ``q`` (0 .. CHUNKS - 1) of ``range(lo, hi)``."""
    step = (hi - lo + CHUNKS - 1) // CHUNKS
    return lo + q * step, min(hi, lo + (q + 1) * step)
