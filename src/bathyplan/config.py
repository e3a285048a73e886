"""Configuration as dataclasses, readable from and writable to TOML.

:class:`RunConfig` gathers every section of a run; each section's dataclass lives beside the code
it configures (``world.vehicle.VehicleConfig``, ``world.sonar.SonarConfig``,
``world.navigation.NavigationConfig``, ``map.svgp.MapConfig``, ``planners.settings.BOConfig``,
``planners.lawnmower.LawnmowerConfig``, ``survey.settings.SurveyConfig`` and ``MetricsConfig``).
This module sits above them all and only the survey, the experiments, the command line and the
registry import it, so that the world and the planners stay free of the run's assembly. A TOML
file holds one table per section; keys left out keep their defaults; unknown tables and keys and
values of the wrong type are refused.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig
from bathyplan.planners.lawnmower import LawnmowerConfig
from bathyplan.planners.settings import BOConfig
from bathyplan.survey.settings import MetricsConfig, SurveyConfig
from bathyplan.world.navigation import NavigationConfig
from bathyplan.world.sonar import SonarConfig
from bathyplan.world.vehicle import VehicleConfig

OTHER_TABLES = {
    "scenario": {"name", "bathymetry", "area", "polygon", "cell_size", "positive_down",
                 "source", "start", "grid_crs", "grid_cell_size_m"},
    "planner": {"name"},
}
"""Tables a run's TOML may hold besides the :class:`RunConfig` sections, with their keys
(``source`` and ``start`` are what a run folder's ``config.toml`` records, so that it can be given
back as ``--config``)."""


def check_value_type(where: str, value: Any, expected: Any) -> None:
    """Refuse a TOML value whose type is not the field's: booleans are not numbers, strings are
    not numbers, an integer is a valid float.

    Args:
        where: ``section.key`` for the message.
        expected: the field's annotation (``float``, ``int``, ``bool``, ``str``, ``float | None``).
    """
    options = typing.get_args(expected) or (expected,)
    for option in options:
        if option is type(None) and value is None:
            return
        if option is bool and isinstance(value, bool):
            return
        if option is int and isinstance(value, int) and not isinstance(value, bool):
            return
        if option is float and isinstance(value, int | float) and not isinstance(value, bool):
            return
        if option is str and isinstance(value, str):
            return
    names = " or ".join("none" if o is type(None) else getattr(o, "__name__", str(o))
                        for o in options)
    raise ConfigError(f"{where} must be {names}, got {value!r}")


def is_run_record(data: dict[str, Any]) -> bool:
    """Whether TOML ``data`` is a run folder's ``config.toml`` (it names the planner and the
    scenario's source) rather than a file a user wrote."""
    return "name" in data.get("planner", {}) and "source" in data.get("scenario", {})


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
            if section == "navigation" and "profile" in kept:
                # Another profile starts from its own values, not from the old profile's.
                updated = NavigationConfig(**kept)
            else:
                updated = dataclasses.replace(getattr(self, section), **kept)
        except TypeError as exc:
            raise ConfigError(f"unknown key in [{section}]: {exc}") from None
        sections: dict[str, Any] = {section: updated}
        return dataclasses.replace(self, **sections)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested dictionary; ``None`` values are left out (TOML has no null)."""
        out: dict[str, dict[str, Any]] = {}
        for f in dataclasses.fields(self):
            section = dataclasses.asdict(getattr(self, f.name))
            out[f.name] = {k: v for k, v in section.items() if v is not None}
        return out

    @classmethod
    def settings_left_out(cls, data: dict[str, Any]) -> list[str]:
        """``section.key`` of every setting with a value by default that ``data`` does not set.

        A run folder's ``config.toml`` records every such setting, so in a run's record these
        are the settings added after the run was made: given back as ``--config`` they take
        today's defaults, which the run did not have.
        """
        left_out = []
        for name, values in cls().to_dict().items():
            given = data.get(name, {})
            left_out += [f"{name}.{key}" for key in values
                         if not isinstance(given, dict) or key not in given]
        return left_out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunConfig:
        """Build from a nested dictionary, refusing unknown sections and keys."""
        sections = {f.name for f in dataclasses.fields(cls)}
        unknown_tables = set(data) - sections - set(OTHER_TABLES)
        if unknown_tables:
            raise ConfigError(f"unknown table(s) [{'], ['.join(sorted(unknown_tables))}]; known: "
                              f"{', '.join(sorted(sections | set(OTHER_TABLES)))}")
        for name, keys in OTHER_TABLES.items():
            values = data.get(name, {})
            if not isinstance(values, dict):
                raise ConfigError(f"[{name}] must be a table")
            if set(values) - keys:
                raise ConfigError(f"unknown key(s) in [{name}]: "
                                  f"{', '.join(sorted(set(values) - keys))}")
        defaults = cls()
        kwargs = {}
        for name, values in data.items():
            if name not in sections:
                continue  # [scenario] and [planner] belong to other readers
            section_type = type(getattr(defaults, name))
            hints = typing.get_type_hints(section_type)
            if not isinstance(values, dict):
                raise ConfigError(f"[{name}] must be a table")
            unknown = set(values) - set(hints)
            if unknown:
                raise ConfigError(f"unknown key(s) in [{name}]: {', '.join(sorted(unknown))}")
            for key, value in values.items():
                check_value_type(f"[{name}] {key}", value, hints[key])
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
