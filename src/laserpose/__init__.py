"""laserpose: minimum-energy B/C poses for 5-axis 3D laser cutting.

The core (``kinematics``, ``energy``, ``solver``) is pure functions over numpy
arrays; readers, writers, the CLI and reports sit at the edges and call it.
The contract for every number is ``SPEC.md`` (Wu, Deng, Hu, Chinese J. Lasers
40(1) 0103005, 2013).
"""

__version__ = "0.1.0"
