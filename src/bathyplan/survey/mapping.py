"""The online map inside the survey loop, and its evaluation against the ground truth.

:class:`SurveyMapper` observes the survey loop: after every chunk of pings it ingests the new beams,
runs ``steps_per_second x chunk duration`` optimiser steps (the remainder carries over, so the
rate holds on average), and at every ``metrics.interval`` metres records RMSE(d), coverage(d) and
the mean posterior sigma (SPEC §5). RMSE(0) is the prior map's error: the constant map at the
first beams' mean depth, before any training.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bathyplan.config import MetricsConfig
from bathyplan.map.svgp import OnlineMap
from bathyplan.survey.loop import ChunkEvent
from bathyplan.world.scenarios import Scenario

METRIC_FIELDS = ("distance_m", "time_s", "beams", "rmse_m", "coverage", "mean_sigma_m",
                 "train_steps")


class GroundTruthEvaluator:
    """RMSE of a map's posterior mean against the ground-truth cells inside the area.

    Args:
        scenario: ground truth and area.
        stride: use every ``stride``-th cell along each axis (1 = the ground truth's resolution).
    """

    def __init__(self, scenario: Scenario, stride: int = 1) -> None:
        bathy = scenario.bathymetry
        mask = scenario.area.cell_mask(bathy) & ~bathy.nodata_mask
        sub = np.zeros_like(mask)
        sub[::stride, ::stride] = True
        rows, cols = np.nonzero(mask & sub)
        xs, ys = bathy.cell_centres()
        self.x, self.y = xs[cols], ys[rows]
        self.truth = bathy.elevation[rows, cols].astype(np.float64)

    def __call__(self, online_map: OnlineMap) -> tuple[float, float]:
        """(RMSE, mean posterior sigma) in metres."""
        mean, std = online_map.predict(self.x, self.y)
        return float(np.sqrt(np.mean((mean - self.truth) ** 2))), float(np.mean(std))


@dataclass
class MetricRow:
    distance_m: float
    time_s: float
    beams: int
    rmse_m: float
    coverage: float
    mean_sigma_m: float
    train_steps: int


class SurveyMapper:
    """Trains the map online and records the metrics at checkpoints.

    Args:
        scenario: ground truth and area (for the evaluation).
        online_map: the map to train.
        metrics: checkpoint interval and stride.
        checkpoint_dir: where to save the map state at each checkpoint (``None``: do not save).
    """

    def __init__(
        self,
        scenario: Scenario,
        online_map: OnlineMap,
        metrics: MetricsConfig,
        checkpoint_dir: Path | None = None,
    ) -> None:
        self.map = online_map
        self.metrics = metrics
        self.evaluate = GroundTruthEvaluator(scenario, metrics.stride)
        self.checkpoint_dir = checkpoint_dir
        if checkpoint_dir is not None:
            checkpoint_dir.mkdir(parents=True, exist_ok=True)
        self.rows: list[MetricRow] = []
        self._owed_steps = 0.0
        self._next_checkpoint = 0.0

    def __call__(self, event: ChunkEvent) -> None:
        beams = event.beams
        self.map.add_beams(beams.x, beams.y, beams.z, beams.omega)
        if not self.rows:
            self._record(0.0, 0.0, 0, 0.0)  # the prior map: RMSE(0)
            self._next_checkpoint = self.metrics.interval
        self._owed_steps += self.map.config.steps_per_second * event.duration
        steps = int(self._owed_steps)
        self._owed_steps -= steps
        self.map.train(steps)
        if event.distance >= self._next_checkpoint - 1e-6:
            self._record(event.distance, event.time, self.map.num_data, event.coverage)
            while self._next_checkpoint <= event.distance + 1e-6:
                self._next_checkpoint += self.metrics.interval

    def finish(self, distance: float, time: float, coverage: float) -> None:
        """Record the final state, unless the last checkpoint already did."""
        if not self.rows or abs(self.rows[-1].distance_m - distance) > 1e-6:
            self._record(distance, time, self.map.num_data, coverage)

    def _record(self, distance: float, time: float, beams: int, coverage: float) -> None:
        rmse, sigma = self.evaluate(self.map)
        self.rows.append(MetricRow(distance, time, beams, rmse, coverage, sigma, self.map.steps))
        if self.checkpoint_dir is not None and self.metrics.save_checkpoints:
            self.map.save(self.checkpoint_dir / f"map_{distance:08.1f}m.pt")

    def table(self) -> np.ndarray:
        """The metric rows as a (rows, len(METRIC_FIELDS)) array."""
        return np.array([[getattr(r, f) for f in METRIC_FIELDS] for r in self.rows], dtype=float)


def write_metrics(table: np.ndarray, path: Path) -> None:
    """Write ``metrics.csv``."""
    np.savetxt(path, table, delimiter=",", header=",".join(METRIC_FIELDS), comments="",
               fmt=["%.3f", "%.3f", "%d", "%.6f", "%.6f", "%.6f", "%d"])


def read_metrics(path: Path) -> dict[str, np.ndarray]:
    """Read ``metrics.csv`` into columns."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, k] for k, name in enumerate(METRIC_FIELDS)}
