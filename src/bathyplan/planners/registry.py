"""Planners by name, for the command line and configuration files."""

from __future__ import annotations

from collections.abc import Callable

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.planners.base import Planner
from bathyplan.planners.lawnmower import LawnmowerPlanner
from bathyplan.world.scenarios import Scenario


def _lawnmower(scenario: Scenario, config: RunConfig) -> Planner:
    return LawnmowerPlanner(scenario.bathymetry, scenario.area, config.vehicle,
                            config.sonar.swath_factor, config.lawnmower)


#: Planner factories: ``factory(scenario, config) -> Planner``.
PLANNERS: dict[str, Callable[[Scenario, RunConfig], Planner]] = {
    "lawnmower": _lawnmower,
}


def make_planner(name: str, scenario: Scenario, config: RunConfig) -> Planner:
    """Build the planner called ``name``.

    Raises:
        ConfigError: no planner has that name.
    """
    if name not in PLANNERS:
        raise ConfigError(f"unknown planner {name!r}; choose one of: {', '.join(PLANNERS)}")
    return PLANNERS[name](scenario, config)
