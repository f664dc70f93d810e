"""laserpose: minimum-energy B/C poses for 5-axis 3D laser cutting.

The core (``laserpose.core``: kinematics, energy, solver) is pure functions over numpy
arrays; files (``io``), the machine file (``machine``), G-code (``nc``), pictures (``report``)
and the command line (``cli``) sit at the edges and call it. The contract for every number is
``SPEC.md`` (Wu, Deng, Hu, Chinese J. Lasers 40(1) 0103005, 2013).
"""

__version__ = "0.1.0"
