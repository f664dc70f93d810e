"""Post-processors: one shared writer (:mod:`.core`), one small dialect module per controller.

``DIALECTS`` maps a dialect name to its :class:`~laserpose.post.core.Dialect`.
"""

from laserpose.post.core import Dialect, NCOptions, write_program
from laserpose.post.iso import ISO
from laserpose.post.linuxcnc import LINUXCNC
from laserpose.post.sinumerik import SINUMERIK

DIALECTS: dict[str, Dialect] = {d.name: d for d in (LINUXCNC, ISO, SINUMERIK)}

__all__ = ["DIALECTS", "Dialect", "NCOptions", "write_program"]
