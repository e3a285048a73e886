"""Settings of the survey loop and of the map's evaluation during a survey."""

from __future__ import annotations

from dataclasses import dataclass

from bathyplan.errors import ConfigError
from bathyplan.validation import require_non_negative, require_positive

MAX_SEED = 2**32 - 1
"""Seeds are 0 ... 2^32 - 1 (NumPy's and torch's generators take any of them)."""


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
        if not (isinstance(self.seed, int) and not isinstance(self.seed, bool)
                and 0 <= self.seed <= MAX_SEED):
            raise ConfigError(f"the seed must be an integer in 0 ... {MAX_SEED}, got {self.seed!r}")
        if self.budget is not None:
            require_positive(self, "budget")
        require_positive(self, "chunk_duration", "trajectory_rate")
        require_non_negative(self, "replan_distance", "fixed_plan_time")
        require_positive(self, "hardware_factor")
        if self.clock not in ("fixed", "wall"):
            raise ConfigError(f"SurveyConfig.clock must be 'fixed' or 'wall', got {self.clock!r}")


@dataclass(frozen=True)
class MetricsConfig:
    """Map evaluation during a survey (docs/design.md, "Scenarios and evaluation").

    Attributes:
        interval: distance between checkpoints of RMSE and coverage, m.
        stride: evaluate every ``stride``-th ground-truth cell along each axis (1 = full
            resolution).
        sigma_stride: the sigma diagnostics (mean sigma, the share within 2 sigma, the sigma
            near and far from the beams) use every ``sigma_stride``-th of those cells along each
            axis, the RMSE all of them. The posterior variance costs a matrix product per cell
            where the mean costs a dot product, so at 2 the checkpoints cost about half as
            much (1 = every cell, as before 2026-12-17).
        save_checkpoints: write the map state at every checkpoint (for ``bathyplan evaluate``).
    """

    interval: float = 50.0
    stride: int = 1
    sigma_stride: int = 2
    save_checkpoints: bool = True

    def __post_init__(self) -> None:
        require_positive(self, "interval")
        for name in ("stride", "sigma_stride"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"MetricsConfig.{name} must be a positive integer, got "
                                  f"{value!r}")
