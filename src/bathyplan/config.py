"""Configuration as dataclasses, readable from and writable to TOML.

Every tunable number of the simulator and planners lives here with its default and unit. A TOML
file holds one table per dataclass (``[vehicle]``, ``[sonar]``, ``[navigation]``, ``[survey]``,
``[lawnmower]``); keys left out keep their defaults, unknown keys are refused.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig
from bathyplan.planners.settings import BOConfig


def _require_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{type(obj).__name__}.{name} must be positive, got {value!r}")


def _require_non_negative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"{type(obj).__name__}.{name} must be non-negative, got {value!r}")


@dataclass(frozen=True)
class VehicleConfig:
    """AUV kinematics (the paper's Lolo).

    Attributes:
        speed: constant surge speed in m/s.
        depth: constant depth below the surface in m.
        turning_radius: minimum turning radius of the Dubins paths in m.
    """

    speed: float = 0.8
    depth: float = 1.0
    turning_radius: float = 10.0

    def __post_init__(self) -> None:
        _require_positive(self, "speed", "turning_radius")
        _require_non_negative(self, "depth")


@dataclass(frozen=True)
class SonarConfig:
    """Multibeam echosounder.

    Attributes:
        n_beams: beams per ping, spread evenly over the fan.
        fan_angle_deg: full across-track opening angle in degrees.
        ping_rate: pings per second.
        range_noise_std: 1-sigma range noise in m, added to the true slant range.
    """

    n_beams: int = 64
    fan_angle_deg: float = 90.0
    ping_rate: float = 20.0
    range_noise_std: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.n_beams, int) or self.n_beams < 1:
            raise ConfigError(f"SonarConfig.n_beams must be a positive integer, got {self.n_beams!r}")
        _require_positive(self, "fan_angle_deg", "ping_rate")
        _require_non_negative(self, "range_noise_std")
        if self.fan_angle_deg >= 180.0:
            raise ConfigError("SonarConfig.fan_angle_deg must be below 180 degrees")

    @property
    def swath_factor(self) -> float:
        """Swath width divided by altitude: 2 tan(fan / 2)."""
        return 2.0 * math.tan(math.radians(self.fan_angle_deg) / 2.0)


@dataclass(frozen=True)
class NavigationConfig:
    """Dead-reckoning drift of a DVL-aided INS (1-sigma values).

    The defaults give a horizontal error of about 0.1 % of distance travelled.

    Attributes:
        initial_position_std: error of the initial position fix in m (per axis).
        heading_bias_std: constant heading bias in rad (0.001 rad = 0.1 % lateral drift).
        speed_scale_std: constant relative speed-scale error (0.001 = 0.1 % along-track drift).
        velocity_noise_std: white velocity noise density in m/s/sqrt(Hz) (a random walk in position).
    """

    initial_position_std: float = 0.1
    heading_bias_std: float = 0.001
    speed_scale_std: float = 0.001
    velocity_noise_std: float = 0.005

    def __post_init__(self) -> None:
        _require_non_negative(
            self, "initial_position_std", "heading_bias_std", "speed_scale_std",
            "velocity_noise_std",
        )

    def scaled(self, factor: float) -> NavigationConfig:
        """The same drift model with every error scaled by ``factor``."""
        return NavigationConfig(*(factor * getattr(self, f.name) for f in dataclasses.fields(self)))


@dataclass(frozen=True)
class SurveyConfig:
    """The survey loop.

    Attributes:
        seed: seed of every random draw of the run.
        budget: distance budget in m; ``None`` ends the survey when the planner has no more paths.
        replan_distance: a new plan is requested when this much path remains, in m.
        chunk_duration: simulated seconds processed per vectorised step of the loop.
        trajectory_rate: rows per simulated second written to the trajectory CSV files.
        clock: ``fixed`` or ``wall``. While the vehicle flies the rest of its current path
            (``replan_distance`` at most) the planner works; in ``wall`` mode its deadline is that
            time divided by ``hardware_factor`` of measured wall time, so slowness has
            consequences (fail-safes); in ``fixed`` mode each plan is charged ``fixed_plan_time``
            and, if that fits, the planner runs to completion, so a seed reproduces bit for bit.
        fixed_plan_time: simulated seconds charged per plan in ``fixed`` mode.
        hardware_factor: in ``wall`` mode, how much slower the target computer is than this one.
    """

    seed: int = 0
    budget: float | None = None
    replan_distance: float = 20.0
    chunk_duration: float = 10.0
    trajectory_rate: float = 1.0
    clock: str = "fixed"
    fixed_plan_time: float = 5.0
    hardware_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.budget is not None:
            _require_positive(self, "budget")
        _require_positive(self, "chunk_duration", "trajectory_rate")
        _require_non_negative(self, "replan_distance", "fixed_plan_time")
        _require_positive(self, "hardware_factor")
        if self.clock not in ("fixed", "wall"):
            raise ConfigError(f"SurveyConfig.clock must be 'fixed' or 'wall', got {self.clock!r}")


@dataclass(frozen=True)
class LawnmowerConfig:
    """Lawn-mower pattern.

    Attributes:
        overlap: minimum overlap between neighbouring swaths at the area's shallowest depth.
    """

    overlap: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 <= self.overlap < 1.0:
            raise ConfigError(f"LawnmowerConfig.overlap must be in [0, 1), got {self.overlap!r}")


@dataclass(frozen=True)
class MetricsConfig:
    """Map evaluation during a survey (SPEC §5).

    Attributes:
        interval: distance between checkpoints of RMSE and coverage, m.
        stride: evaluate every ``stride``-th ground-truth cell along each axis (1 = full
            resolution).
        save_checkpoints: write the map state at every checkpoint (for ``bathyplan evaluate``).
    """

    interval: float = 50.0
    stride: int = 1
    save_checkpoints: bool = True

    def __post_init__(self) -> None:
        _require_positive(self, "interval")
        if not isinstance(self.stride, int) or self.stride < 1:
            raise ConfigError(f"MetricsConfig.stride must be a positive integer, got {self.stride!r}")


@dataclass(frozen=True)
class RunConfig:
    """Everything a survey run needs besides the scenario."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    survey: SurveyConfig = field(default_factory=SurveyConfig)
    lawnmower: LawnmowerConfig = field(default_factory=LawnmowerConfig)
    map: MapConfig = field(default_factory=MapConfig)
    bo: BOConfig = field(default_factory=BOConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)

    def replace(self, section: str, **changes: Any) -> RunConfig:
        """A copy with some values of one section changed (values of ``None`` are ignored,
        except for ``budget``, which ``None`` means unlimited)."""
        kept = {k: v for k, v in changes.items() if v is not None or k == "budget"}
        try:
            updated = dataclasses.replace(getattr(self, section), **kept)
        except TypeError as exc:
            raise ConfigError(f"unknown key in [{section}]: {exc}") from None
        return dataclasses.replace(self, **{section: updated})

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested dictionary; ``None`` values are left out (TOML has no null)."""
        out: dict[str, dict[str, Any]] = {}
        for f in dataclasses.fields(self):
            section = dataclasses.asdict(getattr(self, f.name))
            out[f.name] = {k: v for k, v in section.items() if v is not None}
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunConfig:
        """Build from a nested dictionary, refusing unknown sections and keys."""
        sections = {f.name: f for f in dataclasses.fields(cls)}
        kwargs = {}
        for name, values in data.items():
            if name not in sections:
                continue  # other tables (scenario, map, planner) belong to other readers
            section_type = type(getattr(cls(), name))
            known = {f.name for f in dataclasses.fields(section_type)}
            if not isinstance(values, dict):
                raise ConfigError(f"[{name}] must be a table")
            unknown = set(values) - known
            if unknown:
                raise ConfigError(f"unknown key(s) in [{name}]: {', '.join(sorted(unknown))}")
            kwargs[name] = section_type(**values)
        return cls(**kwargs)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning a missing or malformed file into a :class:`ConfigError`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"configuration file not found: {path}")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def write_toml(data: dict[str, Any], path: str | Path) -> None:
    """Write a nested dictionary as TOML."""
    with Path(path).open("wb") as fh:
        tomli_w.dump(data, fh)
