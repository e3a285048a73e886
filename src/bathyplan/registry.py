"""Planners, sonars and map models by name, for the command line, configuration files and
campaigns.

The built-in ones are registered here; other packages add theirs through entry points, one group
per kind, each entry naming a factory:

- ``bathyplan.planners``: ``factory(scenario, config) -> Planner``
  (:class:`~bathyplan.planners.base.Planner`); chosen by ``--planner NAME``. A factory's
  ``needs_map`` attribute (default ``False``) says whether the planner plans on the map; it is
  read before the planner is built, so a survey knows whether to train a map and which budget
  to give. A factory's ``settings_sections`` attribute names the planner-specific sections of
  the configuration it reads (of ``lawnmower`` and ``bo``); the others are left out of its runs'
  settings fingerprint, so a campaign keeps its finished runs when a setting they never read
  changes. Without the attribute every section counts. A planner class with that constructor
  and those attributes will do.
- ``bathyplan.sonars``: ``factory(scenario, config) -> Sonar``
  (:class:`~bathyplan.world.sonar.Sonar`); chosen by ``[sonar] model``.
- ``bathyplan.maps``: ``factory(scenario, config, seed) -> MapModel``
  (:class:`~bathyplan.map.base.MapModel`); chosen by ``[map] model``.

``config`` is the run's whole :class:`~bathyplan.config.RunConfig`. In a package's
``pyproject.toml``::

    [project.entry-points."bathyplan.planners"]
    spiral = "my_package.spiral:SpiralPlanner"

This module sits with :mod:`bathyplan.config` above the world, the map and the planners: it
assembles them, they never import it.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import metadata
from typing import Any, Generic, TypeVar

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.map.base import MapModel
from bathyplan.planners.adaptive import AdaptiveLinePlanner
from bathyplan.planners.base import Planner
from bathyplan.planners.bo import MyopicPlanner, NonMyopicPlanner
from bathyplan.planners.lawnmower import LawnmowerPlanner
from bathyplan.planners.opening import opening_inset
from bathyplan.planners.value import SwathModel
from bathyplan.survey.mapping import scenario_map
from bathyplan.world.scenarios import Scenario
from bathyplan.world.sonar import Multibeam, Sonar, SwathGeometry

PLANNER_GROUP = "bathyplan.planners"
SONAR_GROUP = "bathyplan.sonars"
MAP_GROUP = "bathyplan.maps"

PlannerFactory = Callable[[Scenario, RunConfig], Planner]
SonarFactory = Callable[[Scenario, RunConfig], Sonar]
MapFactory = Callable[[Scenario, RunConfig, int], MapModel]

Factory = TypeVar("Factory", bound=Callable[..., Any])


class Registry(Generic[Factory]):
    """Factories of one kind by name: the built-in ones, then those of installed plug-ins.

    Args:
        kind: what the factories make, for messages ("planner").
        group: the entry-point group plug-ins register in.
        built_in: the package's own factories by name.
    """

    def __init__(self, kind: str, group: str, built_in: dict[str, Factory]) -> None:
        self.kind = kind
        self.group = group
        self.built_in = built_in

    def available(self) -> dict[str, Factory]:
        """Every factory by name (plug-ins are looked up afresh, so one installed since is seen).

        Raises:
            ConfigError: a plug-in's entry point cannot be loaded, or reuses a built-in name.
        """
        factories = dict(self.built_in)
        for entry in metadata.entry_points(group=self.group):
            if entry.name in self.built_in:
                raise ConfigError(f"{self.kind} plug-in {entry.value!r} reuses the built-in name "
                                  f"{entry.name!r}")
            try:
                factories[entry.name] = entry.load()
            except (ImportError, AttributeError) as exc:
                raise ConfigError(f"{self.kind} plug-in {entry.name!r} ({entry.value}) cannot be "
                                  f"loaded: {exc}") from None
        return factories

    def get(self, name: str) -> Factory:
        """The factory called ``name``.

        Raises:
            ConfigError: none has that name.
        """
        factories = self.available()
        if name not in factories:
            raise ConfigError(f"unknown {self.kind} {name!r}; choose one of: "
                              f"{', '.join(factories)}")
        return factories[name]


# --- sonars ---------------------------------------------------------------------------------
def _multibeam(scenario: Scenario, config: RunConfig) -> Sonar:
    return Multibeam(config.sonar, scenario.bathymetry, config.vehicle.depth)


SONARS: Registry[SonarFactory] = Registry("sonar", SONAR_GROUP, {"multibeam": _multibeam})


def make_sonar(scenario: Scenario, config: RunConfig) -> Sonar:
    """The sonar ``config.sonar.model`` names, over the scenario's ground truth.

    Raises:
        ConfigError: no sonar has that name.
    """
    return SONARS.get(config.sonar.model)(scenario, config)


def swath_geometry(scenario: Scenario, config: RunConfig) -> SwathGeometry:
    """The swath geometry of the run's sonar (what planners are given; never the sonar, which
    holds the ground truth)."""
    return make_sonar(scenario, config).geometry


# --- map models -----------------------------------------------------------------------------
def _svgp_ui(scenario: Scenario, config: RunConfig, seed: int) -> MapModel:
    return scenario_map(scenario, config.map, seed=seed)


MAPS: Registry[MapFactory] = Registry("map model", MAP_GROUP, {"svgp-ui": _svgp_ui})


def make_map(scenario: Scenario, config: RunConfig, seed: int = 0) -> MapModel:
    """The map model ``config.map.model`` names, for a survey of ``scenario``.

    Raises:
        ConfigError: no map model has that name.
    """
    return MAPS.get(config.map.model)(scenario, config, seed)


# --- planners -------------------------------------------------------------------------------
PLANNER_SECTIONS = ("lawnmower", "bo")
"""The configuration sections only some planners read (see ``settings_sections`` above)."""


def _lawnmower(scenario: Scenario, config: RunConfig) -> Planner:
    return LawnmowerPlanner(scenario.bathymetry, scenario.area, config.vehicle,
                            swath_geometry(scenario, config), config.lawnmower)


def _adaptive(scenario: Scenario, config: RunConfig) -> Planner:
    return AdaptiveLinePlanner(scenario.bathymetry, scenario.area, config.vehicle,
                               swath_geometry(scenario, config), config.lawnmower)


_lawnmower.settings_sections = ("lawnmower",)  # type: ignore[attr-defined]
_adaptive.settings_sections = ("lawnmower",)  # type: ignore[attr-defined]


def _bo(kind: type[MyopicPlanner] | type[NonMyopicPlanner]) -> PlannerFactory:
    def factory(scenario: Scenario, config: RunConfig) -> Planner:
        geometry = swath_geometry(scenario, config)
        inset = opening_inset(scenario.bathymetry, scenario.area, geometry) \
            if kind.opening_for(config.bo) == "perimeter" else None
        return kind(scenario.area, SwathModel(geometry), config.vehicle.turning_radius,
                    config.bo, seed=config.survey.seed, opening_inset=inset)
    factory.needs_map = True  # type: ignore[attr-defined]
    factory.settings_sections = ("bo",)  # type: ignore[attr-defined]
    return factory


PLANNERS: Registry[PlannerFactory] = Registry("planner", PLANNER_GROUP, {
    "lawnmower": _lawnmower,
    "adaptive": _adaptive,
    "myopic": _bo(MyopicPlanner),
    "nonmyopic": _bo(NonMyopicPlanner),
})


def available_planners() -> dict[str, PlannerFactory]:
    """Every planner by name: the built-in ones, then those of installed plug-ins.

    Raises:
        ConfigError: a plug-in's entry point cannot be loaded, or reuses a built-in name.
    """
    return PLANNERS.available()


def needs_map(name: str) -> bool:
    """Whether the planner called ``name`` plans on the map.

    Raises:
        ConfigError: no planner has that name.
    """
    return bool(getattr(PLANNERS.get(name), "needs_map", False))


def unread_sections(name: str) -> tuple[str, ...]:
    """The planner-specific configuration sections the planner called ``name`` does not read
    (left out of its runs' settings fingerprint).

    Raises:
        ConfigError: no planner has that name.
    """
    read = getattr(PLANNERS.get(name), "settings_sections", PLANNER_SECTIONS)
    return tuple(section for section in PLANNER_SECTIONS if section not in read)


def make_planner(name: str, scenario: Scenario, config: RunConfig) -> Planner:
    """Build the planner called ``name``.

    Raises:
        ConfigError: no planner has that name.
    """
    return PLANNERS.get(name)(scenario, config)
