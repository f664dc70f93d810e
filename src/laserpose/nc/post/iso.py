"""ISO / Fanuc-style dialect: ``%`` and a program number, ``( )`` comments, ``G04 P`` ms, ``M30``."""

from laserpose.nc.post.core import Dialect

ISO = Dialect(
    name="iso",
    comment_open="(", comment_close=")",
    start=("%", "O1000"),
    preamble=("G17 G40 G49 G80 G90 G94 G21",),
    tcp_on=("G43.4 H{tool}",),
    tcp_off=("G49",),
    postamble=("G94", "M30"),
    end=("%",),
    dwell=lambda s: f"G04 P{round(s * 1000):d}",
)
