"""Physical sense of a run, checked before any work starts.

The configuration's own checks (``bathyplan.config``) know each value alone; these know the
scenario too: the vehicle must clear the seabed, turn inside the area, and the survey must fit
in memory and end in a sensible time.
"""

from __future__ import annotations

import numpy as np

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.world.scenarios import Scenario

MIN_ALTITUDE_M = 2.0
"""The vehicle must fly at least this high above the area's shallowest seabed, m."""

MAX_BEAMS = 50_000_000
"""Beams one run may store (about 2 GB with their input covariances; 9x the sh2007-5ha run)."""

MAX_TRAIN_STEPS = 1_000_000
"""Map optimiser steps one run may take (hours at about 20 ms a step)."""


def check_geometry(scenario: Scenario, config: RunConfig) -> None:
    """The vehicle clears the shallowest seabed and can turn inside the area.

    Raises:
        ConfigError: it cannot.
    """
    bathymetry, area = scenario.bathymetry, scenario.area
    shallowest = float(np.nanmax(bathymetry.elevation[area.cell_mask(bathymetry)]))
    depth = config.vehicle.depth
    altitude = -depth - shallowest
    if altitude < MIN_ALTITUDE_M:
        raise ConfigError(
            f"the vehicle at {depth:g} m depth would fly {altitude:.1f} m above the area's "
            f"shallowest seabed (elevation {shallowest:.1f} m); it needs at least "
            f"{MIN_ALTITUDE_M:g} m (a smaller --vehicle-depth, or another area)")
    x0, y0, x1, y1 = area.bounds
    shorter = min(x1 - x0, y1 - y0)
    radius = config.vehicle.turning_radius
    if 2.0 * radius > shorter:
        raise ConfigError(
            f"a turning radius of {radius:g} m does not fit the area: its shorter side is "
            f"{shorter:.0f} m, so the radius must be at most {shorter / 2:.0f} m")


def check_size(config: RunConfig, distance: float, with_map: bool) -> None:
    """A survey of ``distance`` metres fits in memory and ends in a sensible time.

    Raises:
        ConfigError: it would store more than :data:`MAX_BEAMS` beams or train more than
            :data:`MAX_TRAIN_STEPS` steps.
    """
    duration = distance / config.vehicle.speed
    beams = duration * config.sonar.ping_rate * config.sonar.n_beams
    if beams > MAX_BEAMS:
        raise ConfigError(
            f"a {distance:.0f} m survey at {config.vehicle.speed:g} m/s, "
            f"{config.sonar.ping_rate:g} pings/s of {config.sonar.n_beams} beams would record "
            f"{beams:.3g} beams, more than {MAX_BEAMS:,}; raise the speed or lower the ping "
            f"rate, the beams or the budget")
    steps = duration * config.map.steps_per_second
    if with_map and steps > MAX_TRAIN_STEPS:
        raise ConfigError(
            f"a {duration / 3600:.3g} h survey at {config.map.steps_per_second:g} map steps/s "
            f"would train {steps:.3g} steps, more than {MAX_TRAIN_STEPS:,}; raise the speed or "
            f"lower steps_per_second or the budget")
