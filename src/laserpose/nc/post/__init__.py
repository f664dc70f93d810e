"""Post-processors: one shared writer (:mod:`.core`), one small dialect module per controller.

``DIALECTS`` maps a dialect name to its :class:`~laserpose.nc.post.core.Dialect`.
"""

from laserpose.nc.post.core import Dialect, NCOptions, program_blocks, write_program
from laserpose.nc.post.iso import ISO
from laserpose.nc.post.linuxcnc import LINUXCNC
from laserpose.nc.post.sinumerik import SINUMERIK

DIALECTS: dict[str, Dialect] = {d.name: d for d in (LINUXCNC, ISO, SINUMERIK)}

__all__ = ["DIALECTS", "Dialect", "NCOptions", "program_blocks", "write_program"]
