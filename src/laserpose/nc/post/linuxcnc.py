"""LinuxCNC dialect: ``( )`` comments, ``G4 P`` seconds, ``M2``."""

from laserpose.nc.post.core import Dialect

LINUXCNC = Dialect(
    name="linuxcnc",
    comment_open="(", comment_close=")",
    preamble=("G21 G90 G94",),
    postamble=("G94", "M2"),
    dwell=lambda s: f"G4 P{s:.3f}",
)
