"""Planners: given the vehicle's next starting pose and the map, return the next path.

All planners implement :class:`~bathyplan.planners.base.Planner`. :func:`make_planner` builds one
by name; a user's planner only needs to implement the interface.
"""

from bathyplan.planners.base import Plan, Planner, PlanningContext
from bathyplan.planners.registry import PLANNERS, make_planner

__all__ = ["PLANNERS", "Plan", "Planner", "PlanningContext", "make_planner"]
