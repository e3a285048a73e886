"""Coverage: the share of the survey area's grid cells inside at least one swath so far."""

from __future__ import annotations

import math

import numpy as np

from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.sonar import SwathGeometry


class CoverageTracker:
    """Marks the ground-truth cells that the sonar's swaths have swept.

    A swath is the strip between the outermost beams of consecutive pings. Each ping's beam
    footprints are joined by straight segments sampled at half a cell, and every ``ping_stride``-th
    ping is used, so that along-track and across-track sampling are both finer than a cell.

    Args:
        bathymetry: defines the cells.
        area: the cells counted are those whose centre lies inside it.
        ping_spacing: along-track distance between pings, m.
    """

    def __init__(self, bathymetry: Bathymetry, area: SurveyArea, ping_spacing: float) -> None:
        self.cell_size = bathymetry.cell_size
        self.area_mask = area.cell_mask(bathymetry)
        self.covered = np.zeros(bathymetry.shape, dtype=bool)
        self.ping_stride = max(1, math.floor(0.5 * self.cell_size / max(ping_spacing, 1e-9)))
        self._area_cells = int(self.area_mask.sum())

    def add(self, true_xy: np.ndarray, pings: np.ndarray) -> None:
        """Mark the swath of a batch of beams.

        Args:
            true_xy: (n, 2) true beam footprints, ordered by ping and port to starboard.
            pings: (n,) ping index of each beam within its batch.
        """
        keep = pings % self.ping_stride == 0
        xy, ping = true_xy[keep], pings[keep]
        if xy.shape[0] == 0:
            return
        same = ping[1:] == ping[:-1]
        start, stop = xy[:-1][same], xy[1:][same]
        if start.shape[0]:
            longest = float(np.max(np.linalg.norm(stop - start, axis=1)))
            n_sub = max(1, math.ceil(longest / (0.5 * self.cell_size)))
            t = np.linspace(0.0, 1.0, n_sub + 1)[None, :, None]
            points = (start[:, None, :] + (stop - start)[:, None, :] * t).reshape(-1, 2)
            points = np.concatenate([points, xy])
        else:
            points = xy
        ny, nx = self.covered.shape
        j = np.floor(points[:, 0] / self.cell_size).astype(np.intp)
        i = np.floor(points[:, 1] / self.cell_size).astype(np.intp)
        inside = (i >= 0) & (i < ny) & (j >= 0) & (j < nx)
        self.covered[i[inside], j[inside]] = True

    @property
    def fraction(self) -> float:
        """Share of the area's cells covered so far, in [0, 1]."""
        if self._area_cells == 0:
            return 0.0
        return float((self.covered & self.area_mask).sum()) / self._area_cells


SWEEP_BOUND_SHARES = tuple(round(0.05 * k, 2) for k in range(21))
"""Coverage shares (0, 0.05, ..., 1) at which :func:`sweep_bound` is recorded."""


def sweep_bound(bathymetry: Bathymetry, area: SurveyArea, swath: SwathGeometry,
                shares: tuple[float, ...] = SWEEP_BOUND_SHARES) -> list[float]:
    """The least distance that could sweep each share of the area: no path covers ``share`` of
    the area's cells in less.

    A path of length L sweeps at most the integral of its swath width along it, so covering a
    set of cells takes at least the sum over them of cell area / swath width there. The least
    such sum for a given share takes the cells of widest swath (deepest seabed) first. No
    overlap and no turns are counted, so real paths need more; what it bounds is how much
    distance a share of coverage can cost at best on this seabed, with this sonar. The width
    is the swath's over each cell's own depth; a real fan's reach is set by the depth under
    its outer beams, so on sloping seabed the bound is close, not exact.

    Args:
        bathymetry: the ground truth (its cells and elevations).
        area: the cells counted are those whose centre lies inside it, as in
            :class:`CoverageTracker`.
        swath: the sonar's swath geometry.
        shares: coverage shares in [0, 1], ascending.

    Returns:
        The least distance in m for each share (``inf`` for shares that take cells where the
        seabed reaches the sonar).
    """
    elevation = bathymetry.elevation[area.cell_mask(bathymetry)]
    elevation = elevation[np.isfinite(elevation)]
    if elevation.size == 0:
        return [0.0 if s == 0 else math.inf for s in shares]
    width = 2.0 * np.asarray(swath.half_width(swath.sonar_z - elevation), dtype=np.float64)
    with np.errstate(divide="ignore"):
        per_cell = np.sort(bathymetry.cell_size**2 / width)  # m of path per cell, least first
    cumulative = np.concatenate([[0.0], np.cumsum(per_cell)])
    counts = np.round(np.asarray(shares) * per_cell.size).astype(np.intp)
    return [float(cumulative[n]) for n in counts]
