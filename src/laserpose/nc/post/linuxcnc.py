"""LinuxCNC dialect: ``( )`` comments, ``G4 P`` seconds, ``M2``."""

from laserpose.nc.post.core import Dialect

LINUXCNC = Dialect(
    name="linuxcnc",
    comment_open="(", comment_close=")",
    preamble=("G17 G40 G49 G80 G90 G94 G21",),
    path_tolerance=lambda tol: f"G64 P{tol:.4f}",
    exact_stop="G61",
    tcp_note="LinuxCNC: a tool-tip kinematics module such as 5axiskins, pivot length = l2_mm",
    postamble=("G94", "M2"),
    dwell=lambda s: f"G4 P{s:.3f}",
)
