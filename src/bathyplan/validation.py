"""Checks shared by the configuration dataclasses (no heavy imports: the world modules use
them)."""

from __future__ import annotations

import math

from bathyplan.errors import ConfigError


def require_positive(obj: object, *names: str) -> None:
    """Raise :class:`ConfigError` unless every named attribute is a finite number > 0."""
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{type(obj).__name__}.{name} must be positive, got {value!r}")


def require_non_negative(obj: object, *names: str) -> None:
    """Raise :class:`ConfigError` unless every named attribute is a finite number >= 0."""
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"{type(obj).__name__}.{name} must be non-negative, got {value!r}")
