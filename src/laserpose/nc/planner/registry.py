"""The planner models by name (``[controller] planner``, SPEC 11): one module a planner."""

import laserpose.nc.planner.linuxcnc29 as linuxcnc29

#: Planner name -> module with ``NAME``, ``prepare`` and ``run``.
PLANNERS = {linuxcnc29.NAME: linuxcnc29}
