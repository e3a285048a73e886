"""Planners by name, for the command line and configuration files."""

from __future__ import annotations

from collections.abc import Callable

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.planners.base import Planner
from bathyplan.planners.bo import MyopicPlanner, NonMyopicPlanner
from bathyplan.planners.lawnmower import LawnmowerPlanner
from bathyplan.planners.value import SwathModel
from bathyplan.world.scenarios import Scenario


def _lawnmower(scenario: Scenario, config: RunConfig) -> Planner:
    return LawnmowerPlanner(scenario.bathymetry, scenario.area, config.vehicle,
                            config.sonar.swath_factor, config.lawnmower)


def _bo(kind: type[MyopicPlanner] | type[NonMyopicPlanner]):
    def factory(scenario: Scenario, config: RunConfig) -> Planner:
        swath = SwathModel(-config.vehicle.depth, config.sonar.swath_factor / 2)
        return kind(scenario.area, swath, config.vehicle.turning_radius, config.bo,
                    seed=config.survey.seed)
    return factory


#: Planner factories: ``factory(scenario, config) -> Planner``.
PLANNERS: dict[str, Callable[[Scenario, RunConfig], Planner]] = {
    "lawnmower": _lawnmower,
    "myopic": _bo(MyopicPlanner),
    "nonmyopic": _bo(NonMyopicPlanner),
}

#: Planners that plan on the map (they need ``with_map`` and a distance budget).
MAP_PLANNERS = frozenset({"myopic", "nonmyopic"})


def make_planner(name: str, scenario: Scenario, config: RunConfig) -> Planner:
    """Build the planner called ``name``.

    Raises:
        ConfigError: no planner has that name.
    """
    if name not in PLANNERS:
        raise ConfigError(f"unknown planner {name!r}; choose one of: {', '.join(PLANNERS)}")
    return PLANNERS[name](scenario, config)
