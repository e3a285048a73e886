"""Planners: given the vehicle's next starting pose and the map, return the next path.

All planners implement :class:`~bathyplan.planners.base.Planner`;
:func:`bathyplan.registry.make_planner` builds one by name. A user's planner only needs
to implement the interface.
"""

from bathyplan.planners.base import Plan, Planner, PlanningContext

__all__ = ["Plan", "Planner", "PlanningContext"]
