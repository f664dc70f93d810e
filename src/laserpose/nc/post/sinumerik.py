"""Siemens Sinumerik dialect: ``;`` comments, ``G4 F`` seconds, ``M30``."""

from laserpose.nc.post.core import Dialect

SINUMERIK = Dialect(
    name="sinumerik",
    comment_open="; ", comment_close="",
    preamble=("G17 G40 G90 G94 G71",),
    tcp_on=("TRAORI", "ORIAXES"),
    tcp_off=("TRAFOOF",),
    postamble=("G94", "M30"),
    dwell=lambda s: f"G4 F{s:.3f}",
)
