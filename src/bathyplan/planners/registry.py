"""Planners by name, for the command line, configuration files and campaigns.

The built-in planners are registered here; other packages add theirs through the
``bathyplan.planners`` entry-point group, each entry naming a factory
``factory(scenario, config) -> Planner`` (a :class:`~bathyplan.planners.base.Planner` class with
that constructor signature will do). In a package's ``pyproject.toml``::

    [project.entry-points."bathyplan.planners"]
    spiral = "my_package.spiral:SpiralPlanner"

A factory's ``needs_map`` attribute (default ``False``) says whether the planner plans on the map;
it is read before the planner is built, so a survey knows whether to train a map and which
budget to give.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import metadata

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.planners.adaptive import AdaptiveLinePlanner
from bathyplan.planners.base import Planner
from bathyplan.planners.bo import MyopicPlanner, NonMyopicPlanner
from bathyplan.planners.lawnmower import LawnmowerPlanner
from bathyplan.planners.value import SwathModel
from bathyplan.world.scenarios import Scenario

ENTRY_POINT_GROUP = "bathyplan.planners"

PlannerFactory = Callable[[Scenario, RunConfig], Planner]


def _lawnmower(scenario: Scenario, config: RunConfig) -> Planner:
    return LawnmowerPlanner(scenario.bathymetry, scenario.area, config.vehicle,
                            config.sonar.swath_factor, config.lawnmower)


def _adaptive(scenario: Scenario, config: RunConfig) -> Planner:
    return AdaptiveLinePlanner(scenario.bathymetry, scenario.area, config.vehicle,
                               config.sonar.swath_factor, config.lawnmower)


def _bo(kind: type[MyopicPlanner] | type[NonMyopicPlanner]) -> PlannerFactory:
    def factory(scenario: Scenario, config: RunConfig) -> Planner:
        swath = SwathModel(-config.vehicle.depth, config.sonar.swath_factor / 2)
        return kind(scenario.area, swath, config.vehicle.turning_radius, config.bo,
                    seed=config.survey.seed)
    factory.needs_map = True  # type: ignore[attr-defined]
    return factory


_BUILT_IN: dict[str, PlannerFactory] = {
    "lawnmower": _lawnmower,
    "adaptive": _adaptive,
    "myopic": _bo(MyopicPlanner),
    "nonmyopic": _bo(NonMyopicPlanner),
}


def available_planners() -> dict[str, PlannerFactory]:
    """Every planner by name: the built-in ones, then those of installed plug-ins.

    Raises:
        ConfigError: a plug-in's entry point cannot be loaded, or reuses a built-in name.
    """
    planners = dict(_BUILT_IN)
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if entry.name in _BUILT_IN:
            raise ConfigError(f"planner plug-in {entry.value!r} reuses the built-in name "
                              f"{entry.name!r}")
        try:
            planners[entry.name] = entry.load()
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"planner plug-in {entry.name!r} ({entry.value}) cannot be "
                              f"loaded: {exc}") from None
    return planners


def needs_map(name: str) -> bool:
    """Whether the planner called ``name`` plans on the map.

    Raises:
        ConfigError: no planner has that name.
    """
    return bool(getattr(_factory(name), "needs_map", False))


def make_planner(name: str, scenario: Scenario, config: RunConfig) -> Planner:
    """Build the planner called ``name``.

    Raises:
        ConfigError: no planner has that name.
    """
    return _factory(name)(scenario, config)


def _factory(name: str) -> PlannerFactory:
    planners = available_planners()
    if name not in planners:
        raise ConfigError(f"unknown planner {name!r}; choose one of: {', '.join(planners)}")
    return planners[name]
