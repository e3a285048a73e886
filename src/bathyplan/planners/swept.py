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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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
    """

    cell: float
    i0: int
    j0: int
    mask: np.ndarray
    _fractions: dict[int, tuple[int, int, np.ndarray]] = field(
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
        mask = ~area.contains(xx.ravel(), yy.ravel()).reshape(xx.shape)
        return cls(float(cell), i0, j0, mask)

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
        """A copy with the cells holding (x, y) marked swept."""
        copy = SweptCells(self.cell, self.i0, self.j0, self.mask.copy())
        copy.add(x, y)
        return copy

    def swept(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True where the point's cell is swept or lies outside the grid; the shape of ``x``."""
        row, col, inside = self._index(x, y)
        out = np.ones(np.shape(row), dtype=bool)
        out[inside] = self.mask[row[inside], col[inside]]
        return out

    def unswept_fraction(self, x: np.ndarray, y: np.ndarray, block: float) -> np.ndarray:
        """Share of unswept grid cells in the ``block``-metre lattice cell holding each point
        (lattice corners at multiples of ``block``, which must be a multiple of ``cell``)."""
        factor = round(block / self.cell)
        if factor < 1 or abs(factor * self.cell - block) > 1e-9 * block:
            raise ValueError(f"block {block} m is not a multiple of the {self.cell} m grid")
        if factor not in self._fractions:
            self._fractions[factor] = self._block_fractions(factor)
        b0, c0, grid = self._fractions[factor]
        col = np.floor(np.asarray(x, dtype=np.float64) / block).astype(np.int64) - c0
        row = np.floor(np.asarray(y, dtype=np.float64) / block).astype(np.int64) - b0
        inside = (row >= 0) & (row < grid.shape[0]) & (col >= 0) & (col < grid.shape[1])
        out = np.zeros(np.shape(row))
        out[inside] = grid[row[inside], col[inside]]
        return out

    def _block_fractions(self, factor: int) -> tuple[int, int, np.ndarray]:
        """(first block row, first block column, unswept share per block): the mask padded with
        swept cells to whole blocks, then averaged."""
        r0, c0 = self.j0 // factor, self.i0 // factor
        top, left = self.j0 - r0 * factor, self.i0 - c0 * factor
        rows = -(-(top + self.mask.shape[0]) // factor) * factor
        cols = -(-(left + self.mask.shape[1]) // factor) * factor
        padded = np.ones((rows, cols), dtype=bool)
        padded[top:top + self.mask.shape[0], left:left + self.mask.shape[1]] = self.mask
        unswept = ~padded.reshape(rows // factor, factor, cols // factor, factor)
        return r0, c0, unswept.mean(axis=(1, 3))

    def effective_sigma(self, x: np.ndarray, y: np.ndarray, sigma: np.ndarray,
                        block: float | None = None) -> np.ndarray:
        """The map's relative sigma, raised towards at least 1 (unseen seabed) where no beam has
        been: at points (``block`` None), or over the ``block``-metre lattice cell holding each
        point, in proportion to the share of it no beam has reached."""
        if block is None:
            return np.where(self.swept(x, y), sigma, np.maximum(sigma, 1.0))
        return raised_sigma(sigma, self.unswept_fraction(x, y, block))


def raised_sigma(sigma: np.ndarray, unseen_share: np.ndarray) -> np.ndarray:
    """Relative sigma raised towards at least 1 (unseen seabed) in proportion to the share of a
    cell no beam has reached."""
    return sigma + (np.maximum(sigma, 1.0) - sigma) * unseen_share


def effective_sigma(swept: SweptCells | None, x: np.ndarray, y: np.ndarray,
                    sigma: np.ndarray, block: float | None = None) -> np.ndarray:
    """:meth:`SweptCells.effective_sigma`, or ``sigma`` itself without a coverage belief."""
    return sigma if swept is None else swept.effective_sigma(x, y, sigma, block)
