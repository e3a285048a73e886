"""Which seabed the sonar has swept: the planners' coverage belief (docs/design.md, "Planners").

A stationary GP interpolates across a gap between swaths with a sigma that reflects its
lengthscale, not the seabed: with a lengthscale of 30 m, a 20 m hole between two swaths gets a
sigma a third of the prior's, while its real error is that of unseen seabed wherever the
seabed has features shorter than the lengthscale. Hydrographic practice (IHO S-44, Order 1a and
above) asks for every cell to be ensonified for the same reason. So the planners value a cell no
beam has reached as unseen seabed (relative sigma at least 1, the prior's), whatever the map's
interpolation says, and use the map's sigma where beams were recorded.

:class:`SweptCells` is a boolean grid (corners at multiples of ``cell`` metres, so it nests in the
path value's coarser lattice), built from the beams at their *estimated* positions (what the
vehicle knows), with cells outside the survey area marked as swept (no reward for leaving it).

What an unswept cell is worth (``[bo] unswept_sigma``, see :meth:`SweptCells.with_slope_ceiling`):
``relief`` (the default) raises its sigma to at least 1, the prior's, and beside steep seabed
to the slope of the map's mean at the nearest beam times the distance to it (up to a
lengthscale), since there the seabed leaves the prior faster than the map's mean follows;
``unseen`` raises it to 1 wherever it lies; ``slope`` only to the slope floor the evaluator's
depth sigma uses (:func:`bathyplan.survey.mapping.depth_sigma`: slope times distance, at most
1), so a gap beside flat seabed is worth little more than the map's interpolation says.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt

from bathyplan.map.base import MapPosterior
from bathyplan.map.relief import mean_slope
from bathyplan.world.area import SurveyArea


@dataclass
class SweptCells:
    """A grid of cells of side ``cell`` metres: True where a beam has been (or where no beam is
    wanted, outside the area).

    The grid is finer than the path value's cells (1 m against 4 m by default), so a value cell
    half inside a swath counts as half unseen: on a coarse grid a single beam would mark a whole
    cell, and the slivers between two swaths would vanish from the planner's view.

    Attributes:
        cell: side of a cell, m.
        i0, j0: lattice index of the grid's first column and row (``floor(x / cell)``).
        mask: (rows, cols) booleans; row ``j - j0`` and column ``i - i0`` is the cell
            ``[i cell, (i + 1) cell) x [j cell, (j + 1) cell)``.
        outside: (rows, cols) booleans, the cells marked because they lie outside the area
            (None: none are).
        ceiling: (rows, cols) relative sigma an unswept cell is raised to (None: 1 everywhere,
            unseen seabed).
    """

    cell: float
    i0: int
    j0: int
    mask: np.ndarray
    outside: np.ndarray | None = None
    ceiling: np.ndarray | None = None
    _fractions: dict[int, tuple[int, int, np.ndarray, np.ndarray]] = field(
        default_factory=dict, repr=False, compare=False)

    @classmethod
    def for_area(cls, area: SurveyArea, cell: float) -> SweptCells:
        """An empty grid over the area's bounds; cells whose centre is outside the area are
        marked swept."""
        x0, y0, x1, y1 = area.bounds
        i0, j0 = int(np.floor(x0 / cell)), int(np.floor(y0 / cell))
        i1, j1 = int(np.floor(x1 / cell)), int(np.floor(y1 / cell))
        cx = (np.arange(i0, i1 + 1) + 0.5) * cell
        cy = (np.arange(j0, j1 + 1) + 0.5) * cell
        xx, yy = np.meshgrid(cx, cy)
        outside = ~area.contains(xx.ravel(), yy.ravel()).reshape(xx.shape)
        return cls(float(cell), i0, j0, outside.copy(), outside)

    @property
    def fraction(self) -> float:
        """Share of the grid's cells that are swept (outside-area cells included)."""
        return float(self.mask.mean())

    def _index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        col = np.floor(np.asarray(x, dtype=np.float64) / self.cell).astype(np.int64) - self.i0
        row = np.floor(np.asarray(y, dtype=np.float64) / self.cell).astype(np.int64) - self.j0
        inside = (row >= 0) & (row < self.mask.shape[0]) & (col >= 0) & (col < self.mask.shape[1])
        return row, col, inside

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Mark the cells holding the points (x, y) (local metres) as swept, in place."""
        row, col, inside = self._index(x, y)
        self.mask[row[inside], col[inside]] = True
        self._fractions.clear()

    def with_points(self, x: np.ndarray, y: np.ndarray) -> SweptCells:
        """A copy with the cells holding (x, y) marked swept (the ceiling is kept: a tree node
        values the seabed beside its fantasised swath as the real beams left it)."""
        copy = SweptCells(self.cell, self.i0, self.j0, self.mask.copy(), self.outside,
                          self.ceiling)
        copy.add(x, y)
        return copy

    def with_slope_ceiling(self, posterior: MapPosterior, relief: bool = False,
                           step: float = 1.0) -> SweptCells:
        """A copy whose unswept cells are raised to a ceiling from the slope seen beside them.

        The slope is that of the posterior's relative mean (prior sigmas per metre, central
        differences of ``step`` m) at the centre of the nearest cell a beam reached; the
        distance is the one between the two centres (m). Without ``relief`` the ceiling is
        slope x distance, at most 1 (the slope floor: how far the seabed would be from the map
        if it kept the slope seen at the data's edge, in prior sigmas). With ``relief`` it is
        slope x min(distance, lengthscale), at least 1: unseen seabed is worth the prior's
        sigma, and more beside seabed steep enough to leave the prior within a lengthscale.
        Before any beam the ceiling is 1 everywhere.
        """
        beams = self.mask if self.outside is None else self.mask & ~self.outside
        ceiling = np.ones(self.mask.shape)
        if beams.any():
            distance, (rows, cols) = distance_transform_edt(~beams, sampling=self.cell,
                                                           return_indices=True)
            unswept = ~self.mask
            nearest = rows[unswept] * self.mask.shape[1] + cols[unswept]
            owners, owner = np.unique(nearest, return_inverse=True)
            cx = (owners % self.mask.shape[1] + self.i0 + 0.5) * self.cell
            cy = (owners // self.mask.shape[1] + self.j0 + 0.5) * self.cell
            slope = mean_slope(lambda px, py: posterior.predict_relative(px, py)[0], cx, cy,
                               step)[owner.ravel()]
            if relief:
                reach = posterior.lengthscale * posterior.scale
                ceiling[unswept] = np.maximum(slope * np.minimum(distance[unswept], reach), 1.0)
            else:
                ceiling[unswept] = np.minimum(slope * distance[unswept], 1.0)
        return SweptCells(self.cell, self.i0, self.j0, self.mask.copy(), self.outside, ceiling)

    def swept(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where the point's cell is swept or lies outside the grid; the shape of ``x``."""
        row, col, inside = self._index(x, y)
        out = np.ones(np.shape(row), dtype=bool)
        out[inside] = self.mask[row[inside], col[inside]]
        return out

    def unswept(self, x: np.ndarray, y: np.ndarray, block: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """(share of unswept grid cells, their mean ceiling) in the ``block``-metre lattice cell
        holding each point (lattice corners at multiples of ``block``, which must be a multiple
        of ``cell``); the ceiling is 1 where a block has no unswept cell. Each the shape of
        ``x``."""
        factor = round(block / self.cell)
        if factor < 1 or abs(factor * self.cell - block) > 1e-9 * block:
            raise ValueError(f"block {block} m is not a multiple of the {self.cell} m grid")
        if factor not in self._fractions:
            self._fractions[factor] = self._block_fractions(factor)
        b0, c0, share, level = self._fractions[factor]
        col = np.floor(np.asarray(x, dtype=np.float64) / block).astype(np.int64) - c0
        row = np.floor(np.asarray(y, dtype=np.float64) / block).astype(np.int64) - b0
        inside = (row >= 0) & (row < share.shape[0]) & (col >= 0) & (col < share.shape[1])
        out, ceiling = np.zeros(np.shape(row)), np.ones(np.shape(row))
        out[inside] = share[row[inside], col[inside]]
        ceiling[inside] = level[row[inside], col[inside]]
        return out, ceiling

    def _block_fractions(self, factor: int) -> tuple[int, int, np.ndarray, np.ndarray]:
        """(first block row, first block column, unswept share per block, mean ceiling of its
        unswept cells): the mask padded with swept cells to whole blocks, then averaged."""
        r0, c0 = self.j0 // factor, self.i0 // factor
        top, left = self.j0 - r0 * factor, self.i0 - c0 * factor
        rows = -(-(top + self.mask.shape[0]) // factor) * factor
        cols = -(-(left + self.mask.shape[1]) // factor) * factor
        inner = (slice(top, top + self.mask.shape[0]), slice(left, left + self.mask.shape[1]))
        padded = np.ones((rows, cols), dtype=bool)
        padded[inner] = self.mask
        lifted = np.zeros((rows, cols))
        lifted[inner] = ~self.mask if self.ceiling is None else np.where(self.mask, 0.0,
                                                                         self.ceiling)
        shape = (rows // factor, factor, cols // factor, factor)
        count = (~padded).reshape(shape).sum(axis=(1, 3))
        level = np.where(count > 0, lifted.reshape(shape).sum(axis=(1, 3)) / np.maximum(count, 1),
                         1.0)
        return r0, c0, count / factor**2, level

    def ceiling_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The ceiling of the cell holding each point (1 outside the grid or without one)."""
        if self.ceiling is None:
            return np.ones(np.shape(x))
        row, col, inside = self._index(x, y)
        out = np.ones(np.shape(row))
        out[inside] = self.ceiling[row[inside], col[inside]]
        return out

    def effective_sigma(self, x: np.ndarray, y: np.ndarray, sigma: np.ndarray,
                        block: float | None = None) -> np.ndarray:
        """The map's relative sigma, raised towards its ceiling (1, unseen seabed, without one)
        where no beam has been: at points (``block`` None), or over the ``block``-metre lattice
        cell holding each point, in proportion to the share of it no beam has reached."""
        if block is None:
            return np.where(self.swept(x, y), sigma,
                            np.maximum(sigma, self.ceiling_at(x, y)))
        return raised_sigma(sigma, *self.unswept(x, y, block))


def raised_sigma(sigma: np.ndarray, unseen_share: np.ndarray,
                 ceiling: np.ndarray | float = 1.0) -> np.ndarray:
    """Relative sigma raised towards at least ``ceiling`` (1: unseen seabed) in proportion to
    the share of a cell no beam has reached."""
    return sigma + (np.maximum(sigma, ceiling) - sigma) * unseen_share


def effective_sigma(swept: SweptCells | None, x: np.ndarray, y: np.ndarray,
                    sigma: np.ndarray, block: float | None = None) -> np.ndarray:
    """:meth:`SweptCells.effective_sigma`, or ``sigma`` itself without a coverage belief."""
    return sigma if swept is None else swept.effective_sigma(x, y, sigma, block)
