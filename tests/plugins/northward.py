"""A planner plug-in: two 60 m legs straight ahead, then done."""

import math

from bathyplan.planners.base import Plan, PlanningContext
from bathyplan.world.vehicle import DubinsPath, Pose


class NorthwardPlanner:
    """The smallest planner a plug-in can hold (``factory(scenario, config)`` is its class)."""

    name = "northward"
    needs_map = False

    def __init__(self, scenario, config):
        self.turning_radius = config.vehicle.turning_radius
        self.legs = 0

    def nominal_length(self, start: Pose) -> float:
        return 120.0

    def plan(self, context: PlanningContext) -> Plan | None:
        if self.legs == 2:
            return None
        self.legs += 1
        s = context.start
        end = Pose(s.x + 60.0 * math.cos(s.yaw), s.y + 60.0 * math.sin(s.yaw), s.yaw)
        return Plan(DubinsPath([s, end], self.turning_radius), {"planner": self.name})
