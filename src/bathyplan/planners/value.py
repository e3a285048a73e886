"""Path value V(psi), the paper's Eq. 6: the swath-area integral of an objective along a path.

The swath is what the sonar would see: at poses every ``step`` metres along the path,
``across`` points spread evenly over the swath's width (the sonar's
:class:`~bathyplan.world.sonar.SwathGeometry` at the altitude from the map's depth at nadir).
Those points are binned on a grid of ``cell`` metres, and each path's value is the sum over the
*distinct* cells it sweeps of the objective times the cell's area: sweeping the same seabed
twice (a loop, a U-turn over its own swath) adds length, never value, so V/length penalises
wasted loops. The estimate is deterministic (no random offsets), so
two headings or two candidates are compared on the same footing.

Objectives (``[bo] objective``), both in the map's relative units (unseen seabed: sigma = 1; see
:mod:`bathyplan.map.posterior`):

- ``ucb`` (the paper's): mean term + sqrt(beta) sigma. Unseen seabed scores about sqrt(beta),
  surveyed seabed a few units at most. ``[bo] mean_term`` chooses the mean term: none (the
  default), the signed anomaly (the paper's, deep seabed worth less) or its absolute value
  (:func:`ucb_mean_term`; why none, docs/design.md, "Planners").
- ``variance``: the integrated reduction of the posterior variance when the path's own swath is
  observed (closed-form conditioning of the sparse posterior), over every cell within one
  lengthscale of the swath, each counted once: the seabed a path makes known, including what
  the map infers beside its swath. So a loop, whose swaths overlap their own neighbourhood, is
  worth less per metre than a straight line over the same unseen seabed, while under ``ucb``
  (which counts swept cells only) the two are worth the same.

With a coverage belief (:class:`~bathyplan.planners.swept.SweptCells`), both objectives take a
cell no beam has reached as unseen seabed (relative sigma at least 1), so a gap between swaths
is worth what unsurveyed seabed is, whatever the map's interpolation across it says.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from bathyplan.map.base import MapPosterior, mean_elevation
from bathyplan.planners.settings import MEAN_TERMS
from bathyplan.planners.swept import SweptCells, effective_sigma, raised_sigma
from bathyplan.world.area import SurveyArea
from bathyplan.world.sonar import SwathGeometry, starboard
from bathyplan.world.vehicle import DubinsPath

if TYPE_CHECKING:
    import torch

OBJECTIVES = ("ucb", "variance")


@dataclass(frozen=True)
class SwathModel:
    """The sonar's footprint on the map: its swath geometry at the map's depth.

    Attributes:
        geometry: the sonar's swath width at an altitude.
        min_half_width: floor of the half-width, m (a map predicting a seabed above the vehicle).
    """

    geometry: SwathGeometry
    min_half_width: float = 1.0

    def half_width(self, posterior: MapPosterior, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Half-swath width (m) at local points, from the map's depth there."""
        nadir = mean_elevation(posterior, x, y)
        half = np.maximum(self.geometry.half_width(self.geometry.sonar_z - nadir),
                          self.min_half_width)
        return np.where(np.isfinite(half), half, self.min_half_width)


@dataclass(frozen=True)
class ValueSettings:
    """How a path is valued.

    Attributes:
        objective: ``ucb`` or ``variance``.
        beta: UCB weight (relative units).
        step: spacing of the sampled poses along each path, m.
        across: points across the swath at each pose.
        cell: side of the cells that swept seabed is counted in, m.
        fantasy_step, fantasy_across: observation points of the ``variance`` objective.
        unswept_prior_mean: with a coverage belief, the UCB anomaly of a cell is shrunk to the
            prior's (0) in proportion to the share of it no beam has reached.
        mean_term: the UCB's mean term, one of
            :data:`~bathyplan.planners.settings.MEAN_TERMS`.
        value_outside_area: seabed outside the survey area (``allowed``) is valued like seabed
            inside, by the map's sigma there; False: it is worth nothing
            (``[bo] value_outside_area``).
    """

    objective: str = "ucb"
    beta: float = 100.0
    step: float = 2.0
    across: int = 12
    cell: float = 4.0
    fantasy_step: float = 4.0
    fantasy_across: int = 8
    unswept_prior_mean: bool = True
    mean_term: str = "none"
    value_outside_area: bool = True


def inside_share(area: SurveyArea | None, x: np.ndarray, y: np.ndarray) -> np.ndarray | float:
    """1.0 at points inside ``area``, 0.0 outside (the shape of ``x``); 1.0 without an area."""
    if area is None:
        return 1.0
    x = np.asarray(x, dtype=np.float64)
    return area.contains(x.ravel(), np.asarray(y, dtype=np.float64).ravel()
                         ).reshape(x.shape).astype(np.float64)


ArrayT = TypeVar("ArrayT", np.ndarray, "torch.Tensor")

def ucb_mean_term(anomaly: ArrayT, how: str) -> ArrayT:
    """The mean term of the UCB from the anomaly (relative units; numpy array or torch tensor,
    any shape)."""
    if how == "signed":
        return anomaly
    if how == "absolute":
        return abs(anomaly)
    if how == "none":
        return anomaly * 0.0
    raise ValueError(f"unknown mean term {how!r}; expected one of {MEAN_TERMS}")


@dataclass
class PathValues:
    """Values of a set of paths.

    Attributes:
        value: (n,) V(psi): objective x m^2 over the distinct cells swept.
        length: (n,) path lengths, m.
        outside: (n,) share of each path's poses outside the allowed region.
        swept: (n,) distinct seabed swept, m^2.
        new: (n,) of it, seabed no beam has reached yet, m^2 (``None`` without a coverage belief).
        cells: per path, the (m, 2) lattice indices (``floor(x / cell)``, ``floor(y / cell)``)
            of the distinct cells it sweeps (``None`` unless asked for).
    """

    value: np.ndarray
    length: np.ndarray
    outside: np.ndarray
    swept: np.ndarray
    new: np.ndarray | None = None
    cells: list[np.ndarray] | None = None

    def select(self, index: np.ndarray) -> PathValues:
        """The values of the paths at ``index`` (k,)."""
        return PathValues(self.value[index], self.length[index], self.outside[index],
                          self.swept[index], None if self.new is None else self.new[index],
                          None if self.cells is None else [self.cells[i] for i in index])

    @property
    def per_metre(self) -> np.ndarray:
        """V / length: information per metre (the paper's Eq. 1)."""
        return self.value / np.maximum(self.length, 1e-9)

    @property
    def mean_objective(self) -> np.ndarray:
        """V / swept area: the mean objective over the swept seabed."""
        return self.value / np.maximum(self.swept, 1e-9)


def swath_points(
    posterior: MapPosterior, path: DubinsPath, swath: SwathModel, step: float, across: int
) -> np.ndarray:
    """Points the sonar would see along a path (a regular grid over its swath). (n, 2)."""
    pose = path.sample_every(step)
    return _swath(posterior, pose, swath, across).reshape(-1, 2)


def _swath(posterior: MapPosterior, pose: np.ndarray, swath: SwathModel, across: int,
           max_spacing: float | None = None) -> np.ndarray:
    """(n_pose, k, 2) points across the swath at each pose: ``across`` of them, or more so that
    they are at most ``max_spacing`` apart on the widest swath."""
    half = swath.half_width(posterior, pose[:, 0], pose[:, 1])
    if max_spacing is not None and len(half):
        across = max(across, math.ceil(2.0 * float(half.max()) / max_spacing))
    u = (np.arange(across) + 0.5) / across * 2.0 - 1.0
    offset = (u[None, :] * half[:, None])[..., None] * starboard(pose[:, 2])[:, None, :]
    return pose[:, None, :2] + offset  # (n_pose, across, 2)


def covered_points(posterior: MapPosterior, path: DubinsPath, swath: SwathModel,
                   cell: float) -> np.ndarray:
    """Points at most half a cell apart along and across the path's swath, so every cell of
    side ``cell`` the swath covers holds one. (n, 2)."""
    pose = path.sample_every(0.5 * cell)
    return _swath(posterior, pose, swath, 2, 0.5 * cell).reshape(-1, 2)


def path_values(
    posterior: MapPosterior,
    paths: Sequence[DubinsPath],
    swath: SwathModel,
    settings: ValueSettings,
    allowed: SurveyArea | None = None,
    margin: float = 0.0,
    swept: SweptCells | None = None,
    keep_cells: bool = False,
) -> PathValues:
    """V for each path, vectorised over all paths (one prediction for all their cells).

    Args:
        posterior: the map to value the paths on.
        paths: the candidate paths.
        swath: sonar geometry.
        settings: objective and sampling.
        allowed: region the path should stay in (the survey area), with ``margin`` m around it.
        swept: the cells beams have reached; the others count as unseen seabed.
        keep_cells: also return the cells each path sweeps (``PathValues.cells``).
    """
    # Points at most half a cell apart along and across: every cell under the swath is hit
    # whatever the sampling phase, so a second pass over the same seabed finds no new cell.
    step = min(settings.step, 0.5 * settings.cell)
    poses, owner = [], []
    for k, path in enumerate(paths):
        sampled = path.sample_every(step)
        poses.append(sampled)
        owner.append(np.full(len(sampled), k))
    pose = np.concatenate(poses)
    who = np.concatenate(owner)
    points = _swath(posterior, pose, swath, settings.across, 0.5 * settings.cell)
    cells = np.floor(points / settings.cell).astype(np.int64)
    path_of_point = np.repeat(who, points.shape[1])
    flat_cells = cells.reshape(-1, 2)
    # Distinct (path, cell) pairs: each path counts each cell once. One integer key per pair
    # (np.unique over rows is an order of magnitude slower).
    low = flat_cells.min(axis=0)
    span = flat_cells.max(axis=0) - low + 1
    code = (path_of_point * span[0] + (flat_cells[:, 0] - low[0])) * span[1] \
        + (flat_cells[:, 1] - low[1])
    code = np.unique(code)
    cell_code, path_index = code % (span[0] * span[1]), code // (span[0] * span[1])
    # The distinct cells over all paths, each predicted (and looked up) once.
    unique_code, cell_index = np.unique(cell_code, return_inverse=True)
    unique_cells = np.column_stack([unique_code // span[1] + low[0], unique_code % span[1] + low[1]])
    centres = (unique_cells + 0.5) * settings.cell
    unseen_share, ceiling = (None, None) if swept is None else swept.unswept(
        centres[:, 0], centres[:, 1], settings.cell)
    area = settings.cell**2
    n = len(paths)
    if settings.objective == "ucb":
        anomaly, sigma = posterior.predict_relative(centres[:, 0], centres[:, 1])
        anomaly = ucb_mean_term(anomaly, settings.mean_term)
        if unseen_share is not None and ceiling is not None:
            sigma = raised_sigma(sigma, unseen_share, ceiling)
            if settings.unswept_prior_mean:
                anomaly = anomaly * (1.0 - unseen_share)
        objective = anomaly + np.sqrt(settings.beta) * sigma
        if not settings.value_outside_area:
            objective = objective * inside_share(allowed, centres[:, 0], centres[:, 1])
        per_cell = objective[cell_index.ravel()]
        value = np.bincount(path_index, weights=per_cell * area, minlength=n)
    elif settings.objective == "variance":
        outside_worth = None if settings.value_outside_area else allowed
        value = np.array([_variance_reduction(posterior, path, swath, settings, swept,
                                              outside_worth) for path in paths])
    else:
        raise ValueError(f"unknown objective {settings.objective!r}; expected one of {OBJECTIVES}")
    swept_area = np.bincount(path_index, minlength=n) * area
    length = np.array([p.length for p in paths])
    if allowed is not None:
        x0, y0, x1, y1 = allowed.bounds
        out = ((pose[:, 0] < x0 - margin) | (pose[:, 0] > x1 + margin)
               | (pose[:, 1] < y0 - margin) | (pose[:, 1] > y1 + margin))
        outside = np.bincount(who, weights=out.astype(float), minlength=n) / np.maximum(
            np.bincount(who, minlength=n), 1)
    else:
        outside = np.zeros(n)
    new_area = None if unseen_share is None else np.bincount(
        path_index, weights=unseen_share[cell_index.ravel()], minlength=n) * area
    path_cells = None
    if keep_cells:
        # ``code`` is sorted, so each path's cells are one contiguous run of it.
        bounds = np.searchsorted(path_index, np.arange(n + 1))
        owned = cell_index.ravel()
        path_cells = [unique_cells[owned[a:b]] for a, b in itertools.pairwise(bounds.tolist())]
    return PathValues(value, length, outside, swept_area.astype(float), new_area, path_cells)


def _variance_reduction(posterior: MapPosterior, path: DubinsPath, swath: SwathModel,
                        settings: ValueSettings, swept: SweptCells | None = None,
                        area: SurveyArea | None = None) -> float:
    """Integrated reduction of sigma_rel^2 (m^2) when the path's swath is observed: over a grid of
    ``2 x cell`` metres covering the swath grown by one lengthscale (with ``area``, only the
    grid cells inside it). With ``swept``, a cell no beam has reached keeps sigma 1 until the
    path's own swath reaches it."""
    observed = swath_points(posterior, path, swath, settings.fantasy_step, settings.fantasy_across)
    after = posterior.condition(observed[:, 0], observed[:, 1], np.zeros(len(observed)))
    reach = posterior.lengthscale * posterior.scale
    spacing = 2.0 * settings.cell
    lo = np.floor((observed.min(axis=0) - reach) / spacing) * spacing
    hi = observed.max(axis=0) + reach
    xx, yy = np.meshgrid(np.arange(lo[0], hi[0], spacing) + 0.5 * spacing,
                         np.arange(lo[1], hi[1], spacing) + 0.5 * spacing)
    _, before = posterior.predict_relative(xx, yy)
    _, remaining = after.predict_relative(xx, yy)
    if swept is not None:
        before = swept.effective_sigma(xx, yy, before, spacing)
        cover = covered_points(posterior, path, swath, swept.cell)
        remaining = swept.with_points(cover[:, 0], cover[:, 1]).effective_sigma(
            xx, yy, remaining, spacing)
    reduction = np.clip(before**2 - remaining**2, 0.0, None) * inside_share(area, xx, yy)
    return float(reduction.sum() * spacing**2)


@dataclass(frozen=True)
class EdgeCells:
    """The seabed each edge into a rollout's centre sweeps (``[bo] rollout_after_edge``).

    Attributes:
        cells: per centre, the (m, 2) lattice indices of the cells its edge sweeps
            (:attr:`PathValues.cells`).
        cell: the lattice's cell side, m.
        sigma: the relative sigma a sample in those cells takes at most: that of seabed beams
            have swept (:func:`swept_seabed_sigma`).
    """

    cells: Sequence[np.ndarray]
    cell: float
    sigma: float

    def covered(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(n, s) booleans: sample ``[k, j]`` lies in a cell centre k's edge sweeps."""
        ix = np.floor(x / self.cell).astype(np.int64)
        iy = np.floor(y / self.cell).astype(np.int64)
        out = np.zeros(x.shape, dtype=bool)
        for k, cells in enumerate(self.cells):
            if len(cells):
                low = np.minimum(cells.min(axis=0), [ix[k].min(), iy[k].min()])
                span = int(max(cells[:, 1].max(), iy[k].max()) - low[1] + 1)
                out[k] = np.isin((ix[k] - low[0]) * span + (iy[k] - low[1]),
                                 (cells[:, 0] - low[0]) * span + (cells[:, 1] - low[1]))
        return out


def swept_seabed_sigma(posterior: MapPosterior, swept: SweptCells | None,
                       most: int = 256) -> float:
    """The median relative sigma of the map over cells beams have reached (at most ``most`` of
    them, evenly strided): what seabed looks like to the map once it has been swept. 0 without
    a coverage belief or before any beam."""
    if swept is None:
        return 0.0
    beams = swept.mask if swept.outside is None else swept.mask & ~swept.outside
    rows, cols = np.nonzero(beams)
    if len(rows) == 0:
        return 0.0
    pick = np.linspace(0, len(rows) - 1, min(most, len(rows))).round().astype(np.int64)
    x = (cols[pick] + swept.i0 + 0.5) * swept.cell
    y = (rows[pick] + swept.j0 + 0.5) * swept.cell
    return float(np.median(posterior.predict_relative(x, y)[1]))


def mean_sigma_around(
    posterior: MapPosterior, centres: np.ndarray, radius: float, samples: int,
    rng: np.random.Generator, power: int = 1, swept: SweptCells | None = None,
    edges: EdgeCells | None = None, area: SurveyArea | None = None,
) -> np.ndarray:
    """Rollout value: E[sigma_rel(X)^power] for X uniform in a disc around each centre.

    Args:
        centres: (n, 2) local points.
        power: 1 for the UCB objective (sigma), 2 for the variance objective.
        swept: the cells beams have reached; the others count as unseen seabed.
        edges: the seabed each centre's own edge sweeps. A sample there counts as swept
            seabed (sigma at most ``edges.sigma``): the edge's reward has counted it already,
            and a rollout that counted it again would make a place worth more as the end of
            a longer branch than as the next viewpoint (docs/design.md, "The rollout after
            its edge"). ``None``: the paper's rollout, on the parent's map alone.
        area: samples outside it are worth nothing (``[bo] value_outside_area = false``);
            ``None``: every sample counts.

    Returns:
        (n,) mean relative sigma (or variance).
    """
    r = radius * np.sqrt(rng.uniform(size=(len(centres), samples)))
    a = rng.uniform(0, 2 * np.pi, size=(len(centres), samples))
    x = centres[:, 0:1] + r * np.cos(a)
    y = centres[:, 1:2] + r * np.sin(a)
    _, sigma = posterior.predict_relative(x, y)
    sigma = effective_sigma(swept, x, y, sigma)
    if edges is not None:
        sigma = np.where(edges.covered(x, y), np.minimum(sigma, edges.sigma), sigma)
    return (sigma**power * inside_share(area, x, y)).mean(axis=1)
