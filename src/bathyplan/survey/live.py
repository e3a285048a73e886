"""The live planning API: what a vehicle's mission software talks to (docs/design.md, "Baselines
and field use").

A :class:`LiveSession` holds the planner, the online map and every beam received so far. The
vehicle feeds it beams (local x, y, elevation z and the input covariance Omega) and navigation
poses as they arrive, has it train the map (``train`` for a number of optimiser steps, or
``train_for`` for the steps owed to a span of mission time), and asks it for the next path when
the current one is nearly flown. The simulator's survey loop (:mod:`bathyplan.survey.loop`)
drives the same object in the same way, so what a mission gets is what the campaigns measured.

Training happens on request, in the caller's thread: a background thread would make the map,
and so the plans, depend on the scheduler, and reproducible plans matter more here than the
seconds a thread would save.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from bathyplan.errors import ConfigError
from bathyplan.planners.base import Planner, PlanningContext
from bathyplan.world.area import SurveyArea
from bathyplan.world.sonar import BeamStore
from bathyplan.world.vehicle import DubinsPath, Pose

if TYPE_CHECKING:
    from bathyplan.map.base import MapModel


def fixed_clock_deadline(time_available: float, fixed_plan_time: float) -> float:
    """The ``fixed`` clock's deadline (a ``time.perf_counter()`` value): no limit when the
    planner's nominal ``fixed_plan_time`` fits in the time available, else now (the planner
    then falls back at once). Independent of how fast this computer is, so runs reproduce."""
    return time.perf_counter() if fixed_plan_time > time_available else math.inf


@dataclass
class NextPath:
    """A planner's answer, ready for a vehicle.

    Attributes:
        path: the Dubins path, starting at the requested pose.
        poses: (n, 3) x, y, yaw (local frame, m and rad) every ``spacing`` m along it, both ends
            included.
        record: what the planner did (JSON-serialisable), as written to ``plans.jsonl``.
    """

    path: DubinsPath
    poses: np.ndarray
    record: dict[str, Any] = field(default_factory=dict)


class LiveSession:
    """Beams and poses in, the next path out.

    Args:
        area: the survey area (local frame).
        planner: anything with the :class:`~bathyplan.planners.base.Planner` interface.
        online_map: the map to train and to plan on (``None`` for planners that need none).

    Example:
        >>> session = LiveSession(area, make_planner("nonmyopic", scenario, config), online_map)
        >>> session.add_beams(x, y, z, omega)        # as each batch of pings arrives
        >>> session.train_for(20.0)                  # the optimiser steps owed to 20 s
        >>> nxt = session.next_path(end_of_current_path, deadline=time.perf_counter() + 5.0)
    """

    def __init__(self, area: SurveyArea, planner: Planner,
                 online_map: MapModel | None = None) -> None:
        if getattr(planner, "needs_map", False) and online_map is None:
            raise ConfigError(f"planner {planner.name!r} plans on a map; give the session one")
        self.area = area
        self.planner = planner
        self.map = online_map
        self.beams = BeamStore()
        self.poses: list[tuple[float, float, float, float]] = []
        self.plans = 0
        self._owed_steps = 0.0

    # --- what the vehicle reports ---------------------------------------------------------
    def add_beams(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, omega: np.ndarray) -> None:
        """Record a batch of beams: (n,) local x, y (m, from the estimated pose), elevation z (m,
        positive up) and (n, 3) input covariance [xx, xy, yy] (m^2); the map takes them too."""
        x, y, z = (np.asarray(a, dtype=np.float64).ravel() for a in (x, y, z))
        omega = np.asarray(omega, dtype=np.float64).reshape(-1, 3)
        if not len(x) == len(y) == len(z) == len(omega):
            raise ValueError("x, y, z and omega must hold the same number of beams")
        self.beams.extend(x, y, z, omega)
        if self.map is not None:
            self.map.add_beams(x, y, z, omega)

    def add_pose(self, time_s: float, x: float, y: float, yaw: float) -> None:
        """Record a navigation pose (the vehicle's estimate, local frame)."""
        self.poses.append((float(time_s), float(x), float(y), float(yaw)))

    # --- the map ----------------------------------------------------------------------------
    def train(self, steps: int) -> int:
        """Run ``steps`` optimiser steps on the map now; returns the steps taken."""
        return self.map.train(steps) if self.map is not None and steps > 0 else 0

    def train_for(self, duration_s: float) -> int:
        """Run the steps owed to ``duration_s`` seconds of mission at the map's
        ``steps_per_second`` (fractions carry over to the next call)."""
        if self.map is None:
            return 0
        self._owed_steps += self.map.steps_per_second * duration_s
        steps = int(self._owed_steps)
        self._owed_steps -= steps
        return self.train(steps)

    # --- planning ---------------------------------------------------------------------------
    def next_path(self, start: Pose, deadline: float = math.inf, spacing: float = 5.0,
                  distance: float = 0.0, time_s: float = 0.0,
                  remaining_budget: float = math.inf) -> NextPath | None:
        """The next path from ``start`` (where the current one ends), or ``None`` when the
        planner has finished.

        Args:
            deadline: ``time.perf_counter()`` value by which the plan must be ready; the BO
                planners' fail-safes answer in time.
            spacing: along-path spacing of the returned poses, m.
            distance, time_s, remaining_budget: the mission so far (m, s) and the distance left.
        """
        if not spacing > 0:
            raise ConfigError("spacing must be positive")
        context = PlanningContext(
            start=start, area=self.area, distance=distance, time=time_s,
            remaining_budget=remaining_budget,
            map=self.map.snapshot() if self.map is not None else None, deadline=deadline,
            plan_index=self.plans, beams=self.beams)
        plan = self.planner.plan(context)
        if plan is None:
            return None
        self.plans += 1
        samples = np.append(np.arange(0.0, plan.path.length, spacing), plan.path.length)
        return NextPath(plan.path, plan.path.sample(samples), plan.record)
