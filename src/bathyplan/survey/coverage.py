"""Coverage: the share of the survey area's grid cells inside at least one swath so far."""

from __future__ import annotations

import math

import numpy as np

from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry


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
