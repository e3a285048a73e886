"""The planner interface shared by the lawn-mower and the Bayesian-optimisation planners.

As BoTorch's acquisition functions rely on ``Model.posterior`` alone, planners rely on a frozen
map posterior alone: :class:`~bathyplan.map.base.MapPosterior`, in the planning context.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from bathyplan.world.area import SurveyArea
from bathyplan.world.vehicle import DubinsPath, Pose

if TYPE_CHECKING:
    from bathyplan.map.base import MapPosterior
    from bathyplan.world.sonar import BeamStore


@dataclass(frozen=True)
class PlanningContext:
    """What a planner knows when it is asked for the next path.

    Attributes:
        start: the estimated pose at which the next path will begin (the end of the current one).
        area: the survey area.
        distance: distance travelled so far, m.
        time: simulated time so far, s.
        remaining_budget: distance left before the survey ends, m (``inf`` without a budget).
        map: a frozen snapshot of the bathymetric map, or ``None`` without one.
        deadline: ``time.perf_counter()`` value by which the plan must be ready (``inf``: no
            limit); set by the survey loop's clock from the time left on the current path.
        plan_index: how many plans came before this one.
        beams: every beam recorded so far (a :class:`~bathyplan.world.sonar.BeamStore`, at the
            estimated positions), or ``None``; read it, never change it.
    """

    start: Pose
    area: SurveyArea
    distance: float
    time: float
    remaining_budget: float
    map: MapPosterior | None = None
    deadline: float = math.inf
    plan_index: int = 0
    beams: BeamStore | None = None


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
    """Something that proposes the vehicle's next path.

    Attributes:
        name: the planner's name in run folders and reports.
        needs_map: it plans on the map (the survey then trains one, and gives the planner the
            lawn-mower's length as its budget unless one is set).
    """

    name: str
    needs_map: bool

    def plan(self, context: PlanningContext) -> Plan | None:
        """The next path from ``context.start``, or ``None`` when the planner has finished."""
        ...

    def nominal_length(self, start: Pose) -> float | None:
        """The length of everything it would fly from ``start``, m, if it knows it in advance
        (a fixed pattern), else ``None`` (for the progress bar)."""
        ...
