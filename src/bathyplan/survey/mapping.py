"""The online map inside the survey loop, and its evaluation against the ground truth.

:class:`SurveyMapper` observes the survey loop: after every chunk of pings it ingests the new beams,
runs ``steps_per_second x chunk duration`` optimiser steps (the remainder carries over, so the
rate holds on average), and at every ``metrics.interval`` metres records a :class:`MetricRow`.

RMSE(0), the first row, is the paper's prior map: the constant map at the first beams' mean depth
(docs/design.md, "Evaluation"), computed directly, so that thresholds relative to it mean what
they meant in the paper.
The map's own prior (the chart's centre, see :class:`~bathyplan.map.svgp.DepthPrior`) is usually
better than that.

Diagnostics of the map's uncertainty, at every checkpoint (docs/design.md, "Map"):

- ``within_2sigma``: share of area cells with ``|mean - truth| <= 2 sigma``, sigma the depth
  sigma of :func:`depth_sigma` (the likelihood's noise included, and the slope floor beside the
  data; what the GeoTIFF's sigma band holds); 95 % for a calibrated Gaussian map;
- ``sigma_near_m`` / ``sigma_far_m``: median latent sigma (what planners steer by) in cells within
  ``NEAR_M`` of a beam and farther than ``FAR_M`` from every beam (NaN where there is no such cell);
- ``rmse_swept_m`` / ``gap_error_share``: the RMSE over swept seabed (cells within
  ``SWEPT_M`` of a beam) and the share of the squared error in the rest, the gaps (NaN before
  any beam): whether the map's error at that moment is the map's (its capacity, the sonar) or
  the path's (seabed not yet swept);
- ``inducing_inside``: share of inducing points inside the area's bounding box;
- ``lengthscale_m``, ``prior_sigma_m``, ``noise_sigma_m``: the learned hyperparameters in metres.

The slope floor (:func:`slope_floor`, docs/design.md, "Map"): beside the seabed it has seen, the
map's mean returns to the chart's centre within a lengthscale, while a seabed that keeps the
slope seen at the edge of the data is off by that slope times the distance. A cell's depth sigma
uses the larger of the map's latent sigma and that product (never more than the prior sigma):
the uncertainty a stationary kernel leaves out where the seabed has a trend. Planners and the
near/far sigmas use the latent sigma alone.

Where the final map's error is (``summary.json``'s ``final_error_by_beam_distance``): the area's
cells in bands of distance to the nearest beam (:data:`BEAM_DISTANCE_BANDS_M`), each with its
share of the cells and of the squared error, its RMSE, its RMS depth sigma and its share within
2 sigma. Swept seabed (under 1 m) is limited by the map's capacity and the sonar; the farther
bands are the gaps a planner left, limited by how far the map can interpolate.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import distance_transform_edt

from bathyplan.errors import DataError
from bathyplan.map.base import MapModel, mean_elevation
from bathyplan.map.relief import mean_slope
from bathyplan.map.svgp import DepthPrior, MapConfig, OnlineMap
from bathyplan.survey.settings import MetricsConfig
from bathyplan.world.scenarios import Scenario

if TYPE_CHECKING:
    from bathyplan.survey.loop import ChunkEvent

NEAR_M = 2.0
FAR_M = 30.0
BEAM_DISTANCE_BANDS_M = (0.0, 1.0, 5.0, 20.0, math.inf)
"""Edges of the distance bands (m) of :meth:`GroundTruthEvaluator.by_beam_distance`: on the
swath (a beam in the cell or the next), narrow gaps, wide gaps, unseen seabed."""
SWEPT_M = BEAM_DISTANCE_BANDS_M[1]
"""A cell nearer than this to a beam is swept seabed (the first band)."""

DIAGNOSTIC_FIELDS = ("inducing_inside", "lengthscale_m", "prior_sigma_m", "noise_sigma_m")
"""What :meth:`~bathyplan.map.base.MapModel.diagnostics` may give (NaN where it does not)."""

METRIC_FIELDS = ("distance_m", "time_s", "beams", "rmse_m", "coverage", "mean_sigma_m",
                 "train_steps", "within_2sigma", "sigma_near_m", "sigma_far_m",
                 "rmse_swept_m", "gap_error_share", *DIAGNOSTIC_FIELDS)
_FORMATS = {"distance_m": "%.3f", "time_s": "%.3f", "beams": "%d", "train_steps": "%d"}


def chart_prior(scenario: Scenario) -> DepthPrior:
    """The depth prior a surveyor would take from a chart: the ground truth inside the area.

    Only its robust range is used (the lawn-mower uses the same grid's shallowest depth).
    """
    bathy = scenario.bathymetry
    mask = scenario.area.cell_mask(bathy) & ~bathy.nodata_mask
    return DepthPrior.from_elevations(bathy.elevation[mask])


def scenario_map(scenario: Scenario, config: MapConfig, seed: int = 0) -> OnlineMap:
    """The online map of a survey of ``scenario``: its area, chart prior and plausible depths."""
    return OnlineMap(scenario.area, config, scenario.bathymetry.elevation_range, seed=seed,
                     prior=chart_prior(scenario))


class BeamDistance:
    """Distance from grid cells to the nearest beam, for the sigma-contrast diagnostics.

    Beams are marked on a grid at the ground truth's resolution over the area's bounding box
    grown by ``FAR_M``; the distance is an exact Euclidean distance transform of that grid.
    """

    def __init__(self, scenario: Scenario) -> None:
        x0, y0, x1, y1 = scenario.area.bounds
        self.cell = float(scenario.bathymetry.cell_size)
        self.x0, self.y0 = x0 - FAR_M, y0 - FAR_M
        self.shape = (int(np.ceil((y1 - y0 + 2 * FAR_M) / self.cell)),
                      int(np.ceil((x1 - x0 + 2 * FAR_M) / self.cell)))
        self.hit = np.zeros(self.shape, bool)
        self._transform: tuple[np.ndarray, np.ndarray] | None = None

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Mark the cells holding beams at local (x, y)."""
        col = np.floor((np.asarray(x) - self.x0) / self.cell).astype(np.int64)
        row = np.floor((np.asarray(y) - self.y0) / self.cell).astype(np.int64)
        ok = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        self.hit[row[ok], col[ok]] = True
        self._transform = None

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance (m) from each local point to the nearest beam cell (inf before any beam)."""
        return self.nearest(x, y)[0]

    def nearest(self, x: np.ndarray, y: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance (m) from each local point to the nearest beam cell, and that cell's centre
        (x, y); inf and NaN before any beam. Each the shape of ``x``."""
        if not self.hit.any():
            return (np.full(np.shape(x), np.inf), np.full(np.shape(x), np.nan),
                    np.full(np.shape(x), np.nan))
        if self._transform is None:
            self._transform = distance_transform_edt(~self.hit, sampling=self.cell,
                                                     return_indices=True)
        distance, (rows, cols) = self._transform
        col = np.clip(((np.asarray(x) - self.x0) / self.cell).astype(np.int64), 0, self.shape[1] - 1)
        row = np.clip(((np.asarray(y) - self.y0) / self.cell).astype(np.int64), 0, self.shape[0] - 1)
        near_x = self.x0 + (cols[row, col] + 0.5) * self.cell
        near_y = self.y0 + (rows[row, col] + 0.5) * self.cell
        return distance[row, col], near_x, near_y


def slope_floor(online_map: MapModel, distance: np.ndarray, near_x: np.ndarray,
                near_y: np.ndarray, step: float = 1.0) -> np.ndarray:
    """The slope of the map's mean at each point's nearest beam (m/m, central differences of
    ``step`` m) times the distance to it (m): how far the point would be from the mean if the
    seabed kept the slope seen at the edge of the data. Zero on the beams, NaN before any.

    Args:
        distance, near_x, near_y: from :meth:`BeamDistance.nearest`, any matching shape.
    """
    distance = np.asarray(distance, dtype=np.float64)
    floor = np.where(np.isfinite(distance), 0.0, np.nan)
    beside = np.isfinite(distance) & (distance > 0)
    if not beside.any():
        return floor
    nearest = np.column_stack([np.asarray(near_x)[beside], np.asarray(near_y)[beside]])
    points, owner = np.unique(nearest, axis=0, return_inverse=True)
    slope = mean_slope(lambda px, py: mean_elevation(online_map, px, py), points[:, 0],
                       points[:, 1], step)
    floor[beside] = slope[owner.ravel()] * distance[beside]
    return floor


def depth_sigma(online_map: MapModel, x: np.ndarray, y: np.ndarray,
                beams: BeamDistance | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The map's mean, depth sigma and latent sigma at local points (each the shape of ``x``).

    The depth sigma is the latent sigma, raised to the slope floor (:func:`slope_floor`, at most
    the prior sigma) when ``beams`` are given, with the likelihood's noise added.
    """
    mean, latent = online_map.predict(x, y)
    diagnostics = online_map.diagnostics()
    sigma = latent
    if beams is not None and beams.hit.any():
        floor = slope_floor(online_map, *beams.nearest(x, y))
        prior = float(diagnostics.get("prior_sigma_m", np.inf))
        sigma = np.maximum(latent, np.minimum(np.nan_to_num(floor), prior))
    return mean, _depth_sigma(sigma, float(diagnostics.get("noise_sigma_m", np.nan))), latent


class GroundTruthEvaluator:
    """Scores a map's posterior against the ground-truth cells inside the area.

    Args:
        scenario: ground truth and area.
        stride: use every ``stride``-th cell along each axis (1 = the ground truth's resolution).
        sigma_stride: the sigma diagnostics use every ``sigma_stride``-th of those cells along
            each axis (see :class:`~bathyplan.survey.settings.MetricsConfig`).
    """

    def __init__(self, scenario: Scenario, stride: int = 1, sigma_stride: int = 1) -> None:
        bathy = scenario.bathymetry
        mask = scenario.area.cell_mask(bathy) & ~bathy.nodata_mask
        sub = np.zeros_like(mask)
        sub[::stride, ::stride] = True
        rows, cols = np.nonzero(mask & sub)
        xs, ys = bathy.cell_centres()
        self.x, self.y = xs[cols], ys[rows]
        self.truth = bathy.elevation[rows, cols].astype(np.float64)
        step = stride * sigma_stride
        on_sigma_grid = (rows % step == 0) & (cols % step == 0)
        self.sigma_cells = np.nonzero(on_sigma_grid)[0]
        self._other_cells = np.nonzero(~on_sigma_grid)[0]

    def reference_rmse(self, constant: float) -> float:
        """RMSE of the constant map at ``constant`` m (the paper's prior map)."""
        return float(np.sqrt(np.mean((constant - self.truth) ** 2)))

    def as_prior_map(self, scores: dict[str, float], constant: float) -> dict[str, float]:
        """The first checkpoint's ``scores``: the RMSE of the paper's prior map (the constant
        ``constant`` m, :meth:`reference_rmse`), and no error split, which would be the
        untrained map's."""
        return {**scores, "rmse_m": self.reference_rmse(constant), "rmse_swept_m": math.nan,
                "gap_error_share": math.nan}

    def __call__(self, online_map: MapModel, beams: BeamDistance | None = None
                 ) -> dict[str, float]:
        """RMSE and the uncertainty diagnostics (see the module docstring).

        Args:
            beams: where the beams so far are; without them the near/far sigmas are NaN and the
                depth sigma has no slope floor.
        """
        x, y = self.x[self.sigma_cells], self.y[self.sigma_cells]
        mean_at_sigma_cells, total_std, std = depth_sigma(online_map, x, y, beams)
        # The mean of the other cells only: predicting all of them again cost a fifth of a
        # checkpoint's evaluation (sigma_stride 2).
        mean = np.empty(len(self.x))
        mean[self.sigma_cells] = mean_at_sigma_cells
        if len(self._other_cells):
            mean[self._other_cells] = mean_elevation(online_map, self.x[self._other_cells],
                                                     self.y[self._other_cells])
        error = mean - self.truth
        given = online_map.diagnostics()
        diagnostics = {name: float(given.get(name, np.nan)) for name in DIAGNOSTIC_FIELDS}
        near = far = swept_rmse = gap_share = np.nan
        if beams is not None:
            distance = beams(self.x, self.y)
            if beams.hit.any():
                squared = error**2
                swept = distance < SWEPT_M
                if swept.any():
                    swept_rmse = float(np.sqrt(np.mean(squared[swept])))
                gap_share = float(squared[~swept].sum() / max(float(squared.sum()), 1e-300))
            distance_to_beams = distance[self.sigma_cells]
            close, distant = distance_to_beams <= NEAR_M, distance_to_beams > FAR_M
            near = float(np.median(std[close])) if close.any() else np.nan
            far = float(np.median(std[distant])) if distant.any() else np.nan
        within = np.abs(error[self.sigma_cells]) <= 2.0 * total_std
        return {"rmse_m": float(np.sqrt(np.mean(error**2))), "mean_sigma_m": float(np.mean(std)),
                "within_2sigma": float(np.mean(within)),
                "sigma_near_m": near, "sigma_far_m": far, "rmse_swept_m": swept_rmse,
                "gap_error_share": gap_share, **diagnostics}

    def by_beam_distance(self, online_map: MapModel, beams: BeamDistance
                         ) -> list[dict[str, float | None]]:
        """The map's error in bands of distance to the nearest beam (see the module docstring).

        Args:
            beams: where the beams are.

        Returns:
            One dict per band that holds a cell: ``from_m``, ``to_m`` (``None`` for no upper
            edge), ``cells_share``, ``squared_error_share``, ``rmse_m``, ``sigma_m`` (RMS of the
            depth sigma, noise included) and ``within_2sigma``.
        """
        distance = beams(self.x, self.y)
        mean, total_std, _ = depth_sigma(online_map, self.x, self.y, beams)
        squared = (mean - self.truth) ** 2
        total = float(squared.sum()) or 1.0
        bands = []
        for low, high in itertools.pairwise(BEAM_DISTANCE_BANDS_M):
            inside = (distance >= low) & ((distance < high) | math.isinf(high))
            if not inside.any():
                continue
            bands.append({
                "from_m": low, "to_m": high if math.isfinite(high) else None,
                "cells_share": float(inside.mean()),
                "squared_error_share": float(squared[inside].sum() / total),
                "rmse_m": float(np.sqrt(squared[inside].mean())),
                "sigma_m": float(np.sqrt(np.mean(total_std[inside] ** 2))),
                "within_2sigma": float(np.mean(squared[inside] <= 4.0 * total_std[inside] ** 2)),
            })
        return bands


def _depth_sigma(latent_std: np.ndarray, noise_std: float) -> np.ndarray:
    """A cell's depth sigma: the latent sigma with the likelihood's noise (when the map has one)."""
    return np.sqrt(latent_std**2 + noise_std**2) if math.isfinite(noise_std) else latent_std


@dataclass
class MetricRow:
    distance_m: float
    time_s: float
    beams: int
    rmse_m: float
    coverage: float
    mean_sigma_m: float
    train_steps: int
    within_2sigma: float
    sigma_near_m: float
    sigma_far_m: float
    rmse_swept_m: float
    gap_error_share: float
    inducing_inside: float
    lengthscale_m: float
    prior_sigma_m: float
    noise_sigma_m: float


class SurveyMapper:
    """Records the metrics of the map the survey trains, at checkpoints.

    The map itself is fed and trained by the survey's
    :class:`~bathyplan.survey.live.LiveSession`; the loop calls :meth:`before_training` after
    each chunk's beams reached the map and ``self(event)`` after the chunk's training.

    Args:
        scenario: ground truth and area (for the evaluation).
        online_map: the map the session trains.
        metrics: checkpoint interval and stride.
        checkpoint_dir: where to save the map state at each checkpoint (``None``: do not save).
    """

    def __init__(
        self,
        scenario: Scenario,
        online_map: MapModel,
        metrics: MetricsConfig,
        checkpoint_dir: Path | None = None,
    ) -> None:
        self.map = online_map
        self.metrics = metrics
        self.evaluate = GroundTruthEvaluator(scenario, metrics.stride, metrics.sigma_stride)
        self.beam_distance = BeamDistance(scenario)
        self.checkpoint_dir = checkpoint_dir
        if checkpoint_dir is not None:
            checkpoint_dir.mkdir(parents=True, exist_ok=True)
        self.rows: list[MetricRow] = []
        self._next_checkpoint = 0.0

    def before_training(self, event: ChunkEvent) -> None:
        """Note where the chunk's beams are; the first chunk's beams set the prior map (the
        paper's RMSE(0)): record it untrained."""
        self.beam_distance.add(event.beams.x, event.beams.y)
        if not self.rows:
            self._record(0.0, 0.0, 0, 0.0)
            self._next_checkpoint = self.metrics.interval

    def __call__(self, event: ChunkEvent) -> None:
        if event.distance >= self._next_checkpoint - 1e-6:
            self._record(event.distance, event.time, self.map.num_data, event.coverage)
            while self._next_checkpoint <= event.distance + 1e-6:
                self._next_checkpoint += self.metrics.interval

    def finish(self, distance: float, time: float, coverage: float) -> None:
        """Record the final state, unless the last checkpoint already did."""
        if not self.rows or abs(self.rows[-1].distance_m - distance) > 1e-6:
            self._record(distance, time, self.map.num_data, coverage)

    def error_by_beam_distance(self) -> list[dict[str, float | None]]:
        """The current map's error by distance to the beams so far
        (:meth:`GroundTruthEvaluator.by_beam_distance`)."""
        return self.evaluate.by_beam_distance(self.map, self.beam_distance)

    def _record(self, distance: float, time: float, beams: int, coverage: float) -> None:
        scores = self.evaluate(self.map, self.beam_distance)
        if not self.rows and self.map.first_beams_mean is not None:
            scores = self.evaluate.as_prior_map(scores, self.map.first_beams_mean)
        self.rows.append(MetricRow(distance_m=distance, time_s=time, beams=beams,
                                   coverage=coverage, train_steps=self.map.steps, **scores))
        if self.checkpoint_dir is not None and self.metrics.save_checkpoints:
            self.map.save(self.checkpoint_dir / f"map_{distance:08.1f}m.pt")

    def table(self) -> np.ndarray:
        """The metric rows as a (rows, len(METRIC_FIELDS)) array."""
        return np.array([[asdict(r)[f] for f in METRIC_FIELDS] for r in self.rows], dtype=float)


def write_metrics(table: np.ndarray, path: Path) -> None:
    """Write ``metrics.csv``."""
    np.savetxt(path, table, delimiter=",", header=",".join(METRIC_FIELDS), comments="",
               fmt=[_FORMATS.get(f, "%.6f") for f in METRIC_FIELDS])


def read_metrics(path: Path) -> dict[str, np.ndarray]:
    """Read ``metrics.csv`` into columns (by the names in its header).

    Raises:
        DataError: the file is missing or not a table of numbers under a header.
    """
    try:
        with path.open() as fh:
            names = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise DataError(f"{path}: not a readable metrics table ({exc})") from None
    if data.shape[1] != len(names) or "distance_m" not in names or "rmse_m" not in names:
        raise DataError(f"{path}: not a bathyplan metrics table")
    return {name: data[:, k] for k, name in enumerate(names)}
