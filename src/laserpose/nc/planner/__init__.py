"""Planner models: what a controller's trajectory planner makes of a program (SPEC 11).

One module a planner (as ``nc/post`` holds one module a dialect), behind :data:`PLANNERS`;
:func:`plan` runs one over the blocks the parser read (:class:`~laserpose.nc.parser.NCProgram`)
and :mod:`.motion` turns its servo-period poses into time, energy and deviations.
"""

from __future__ import annotations

from laserpose.nc.planner.motion import Plan, PlanInput, plan, plan_input, plan_on_path
from laserpose.nc.planner.registry import PLANNERS

__all__ = ["PLANNERS", "Plan", "PlanInput", "plan", "plan_input", "plan_on_path"]
