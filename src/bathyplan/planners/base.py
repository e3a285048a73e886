"""The planner interface shared by the lawn-mower and the Bayesian-optimisation planners."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from bathyplan.world.area import SurveyArea
from bathyplan.world.vehicle import DubinsPath, Pose


@dataclass(frozen=True)
class PlanningContext:
    """What a planner knows when it is asked for the next path.

    Attributes:
        start: the estimated pose at which the next path will begin (the end of the current one).
        area: the survey area.
        distance: distance travelled so far, m.
        time: simulated time so far, s.
        remaining_budget: distance left before the survey ends, m (``inf`` without a budget).
        map: a frozen snapshot of the bathymetric map (a
            :class:`~bathyplan.map.posterior.SparsePosterior`), or ``None`` without one.
        deadline: ``time.perf_counter()`` value by which the plan must be ready (``inf``: no
            limit); set by the survey loop's clock from the time left on the current path.
        plan_index: how many plans came before this one.
    """

    start: Pose
    area: SurveyArea
    distance: float
    time: float
    remaining_budget: float
    map: Any = None
    deadline: float = math.inf
    plan_index: int = 0


@dataclass
class Plan:
    """A planner's answer.

    Attributes:
        path: the next path; it must start at ``context.start``.
        record: what the planner did (JSON-serialisable), written to the run's plan log.
    """

    path: DubinsPath
    record: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """Something that proposes the vehicle's next path."""

    name: str

    def plan(self, context: PlanningContext) -> Plan | None:
        """The next path from ``context.start``, or ``None`` when the planner has finished."""
        ...
