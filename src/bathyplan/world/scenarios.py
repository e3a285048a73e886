"""Scenarios: a ground-truth seabed, a survey area and a start pose.

Named scenarios (docs/design.md, "Scenarios and evaluation"), in the local frame of their grid:

- ``sh2007-5ha``: ``sh2007.bag`` (real, 0.5 m), area x [100, 300] y [300, 550] m, 5.0 ha;
- ``sh2007-10ha``: the same grid, area x [110, 360] y [100, 500] m, 10.0 ha;
- ``synthetic``: the procedural seabed of :mod:`bathyplan.world.synthetic`, area x [20, 220]
  y [20, 220] m, 4.0 ha;
- ``canyon``: the steep procedural seabed of the same module (a canyon, slopes of 10-20
  degrees, 30 m of relief), the same area.

Every scenario starts at the south-west corner of its area's bounding box (for a polygon, the
vertex nearest it), heading along the long side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bathyplan.errors import ConfigError
from bathyplan.world import datacache
from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.loaders import load_bag, load_bathymetry
from bathyplan.world.synthetic import canyon_seabed, synthetic_seabed
from bathyplan.world.vehicle import Pose


@dataclass
class Scenario:
    """A survey problem.

    Attributes:
        name: label used in outputs.
        bathymetry: the ground truth.
        area: the survey area (validated against the ground truth).
        start: the vehicle's starting (estimated) pose.
        source: where the bathymetry came from (absolute file path, or the procedural
            seabed's name).
        cell_size: the cell size the file was read with, where it needed one (point clouds,
            arrays without one).
        positive_down: the file holds depths, not elevations.
    """

    name: str
    bathymetry: Bathymetry
    area: SurveyArea
    start: Pose
    source: str
    cell_size: float | None = None
    positive_down: bool = False

    def describe(self) -> str:
        """One-line description."""
        return f"{self.name}: {self.bathymetry!r}, {self.area.describe()}"


@dataclass(frozen=True)
class _NamedScenario:
    description: str
    area: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max
    data: datacache.DataFile | None  # None: the synthetic seabed


NAMED_SCENARIOS: dict[str, _NamedScenario] = {
    "sh2007-5ha": _NamedScenario(
        "Portsmouth Harbor sand waves and western flat strip (real BAG, 0.5 m)",
        (100.0, 300.0, 300.0, 550.0), datacache.SH2007),
    "sh2007-10ha": _NamedScenario(
        "Portsmouth Harbor sand waves, mound and channel edge (real BAG, 0.5 m)",
        (110.0, 360.0, 100.0, 500.0), datacache.SH2007),
    "synthetic": _NamedScenario(
        "procedural seabed: slope, sand waves, channel, mounds, flat strip (offline)",
        (20.0, 220.0, 20.0, 220.0), None),
    "canyon": _NamedScenario(
        "procedural steep seabed: a meandering canyon, walls of 10-20 degrees, 30 m relief "
        "(offline)", (20.0, 220.0, 20.0, 220.0), None),
}
_GENERATORS = {"synthetic": synthetic_seabed, "canyon": canyon_seabed}


def default_start(area: SurveyArea) -> Pose:
    """The south-west corner of the area (nearest vertex for a polygon), along the long side."""
    x0, y0, _, _ = area.bounds
    vertices = np.asarray(area.vertices)
    corner = vertices[np.argmin(np.hypot(vertices[:, 0] - x0, vertices[:, 1] - y0))]
    yaw = math.pi / 2 if area.long_axis == "y" else 0.0
    return Pose(float(corner[0]), float(corner[1]), yaw)


def seabed_per_seed(name: str) -> bool:
    """Whether the named scenario draws a new seabed for each seed (a procedural one) rather
    than flying the same seabed with every seed (a real one)."""
    return name in NAMED_SCENARIOS and NAMED_SCENARIOS[name].data is None


def load_scenario(name: str, seed: int = 0, data_dir: Path | None = None) -> Scenario:
    """Build a named scenario.

    Args:
        name: one of :data:`NAMED_SCENARIOS`.
        seed: seed of a procedural seabed (named real scenarios ignore it).
        data_dir: the data cache folder; default :func:`bathyplan.world.datacache.cache_dir`.

    Raises:
        ConfigError: unknown name.
        DataError: the scenario's data file is missing and cannot be fetched.
    """
    if name not in NAMED_SCENARIOS:
        raise ConfigError(f"unknown scenario {name!r}; choose one of: "
                          f"{', '.join(NAMED_SCENARIOS)} (or give --bathymetry FILE --area ...)")
    spec = NAMED_SCENARIOS[name]
    if spec.data is None:
        bathymetry, source = _GENERATORS[name](seed), name
    else:
        path = datacache.fetch(spec.data, data_dir)
        bathymetry, source = load_bag(path), str(path)
    area = SurveyArea.rectangle(*spec.area)
    area.validate_against(bathymetry)
    return Scenario(name, bathymetry, area, default_start(area), source)


def user_scenario(
    path: str | Path,
    area: SurveyArea,
    cell_size: float | None = None,
    positive_down: bool = False,
    start: Pose | None = None,
    name: str | None = None,
) -> Scenario:
    """A scenario on a user's bathymetry file.

    Raises:
        DataError: the file cannot be read.
        AreaError: the area is not covered by valid data.
    """
    bathymetry = load_bathymetry(path, cell_size=cell_size, positive_down=positive_down)
    area.validate_against(bathymetry)
    return Scenario(name or Path(path).stem, bathymetry, area, start or default_start(area),
                    str(Path(path).resolve()), cell_size, positive_down)
