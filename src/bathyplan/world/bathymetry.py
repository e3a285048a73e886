"""The ground-truth seabed: a regular elevation grid with a georeference.

Frames. Every computation happens in the grid's *local frame*: x east and y north in metres from
the grid's outer south-west corner. The georeference maps it to the grid's projected coordinate
reference system (easting = origin_easting + x, northing = origin_northing + y). Keeping the
numbers small avoids the float32 rounding of raw UTM coordinates (a northing of 4.8e6 m has only
0.5 m resolution in float32).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from bathyplan.errors import DataError


@dataclass(frozen=True)
class GeoReference:
    """Where the local frame sits in the grid's projected CRS.

    Attributes:
        origin_easting: easting of the grid's outer south-west corner, in CRS units (m).
        origin_northing: northing of the grid's outer south-west corner.
        crs_wkt: the CRS as WKT, or ``None`` when the source has none (a plain local grid).
    """

    origin_easting: float = 0.0
    origin_northing: float = 0.0
    crs_wkt: str | None = None

    def to_projected(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local (x, y) to projected (easting, northing), in float64."""
        return (np.asarray(x, np.float64) + self.origin_easting,
                np.asarray(y, np.float64) + self.origin_northing)

    def to_local(self, easting: np.ndarray, northing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Projected (easting, northing) to local (x, y), in float64."""
        return (np.asarray(easting, np.float64) - self.origin_easting,
                np.asarray(northing, np.float64) - self.origin_northing)


MAX_ABS_ELEVATION = 12_000.0
"""No seabed is deeper than 11 km nor land higher than 9 km: larger values are not elevations."""


class Bathymetry:
    """A regular elevation grid (metres, positive up) with no-data cells as NaN.

    ``elevation[i, j]`` is the cell whose centre lies at local
    ``x = (j + 0.5) * cell_size``, ``y = (i + 0.5) * cell_size``: row 0 is the SOUTH edge.

    Args:
        elevation: (ny, nx) elevations in metres, positive up; NaN where there is no data.
        cell_size: cell edge length in metres.
        georef: the grid's georeference.
        name: a label for messages and figures.
    """

    def __init__(
        self,
        elevation: np.ndarray,
        cell_size: float,
        georef: GeoReference | None = None,
        name: str = "bathymetry",
    ) -> None:
        elevation = np.asarray(elevation, dtype=np.float32)
        if elevation.ndim != 2 or min(elevation.shape) < 2:
            raise DataError(f"{name}: the elevation grid must be 2-D with at least 2x2 cells, "
                            f"got shape {elevation.shape}")
        if not (np.isfinite(cell_size) and cell_size > 0):
            raise DataError(f"{name}: cell size must be positive, got {cell_size!r}")
        elevation = np.asarray(elevation, dtype=np.float64)
        elevation = np.where(np.isfinite(elevation), elevation, np.nan)
        if not np.isfinite(elevation).any():
            raise DataError(f"{name}: the grid holds no valid elevation")
        extreme = float(np.nanmax(np.abs(elevation)))
        if extreme > MAX_ABS_ELEVATION:
            raise DataError(f"{name}: an elevation of {extreme:.3g} m is beyond any seabed on "
                            f"Earth (|z| <= {MAX_ABS_ELEVATION:.0f} m); is it a no-data value "
                            f"the file does not declare, or not in metres?")
        elevation = elevation.astype(np.float32)
        self.elevation = elevation
        self.cell_size = float(cell_size)
        self.georef = georef or GeoReference()
        self.name = name
        self._flat = np.ascontiguousarray(elevation, dtype=np.float64).ravel()

    # --- geometry -------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) = (rows, columns)."""
        return self.elevation.shape  # type: ignore[return-value]

    @property
    def width(self) -> float:
        """East-west extent of the grid in m."""
        return self.shape[1] * self.cell_size

    @property
    def height(self) -> float:
        """South-north extent of the grid in m."""
        return self.shape[0] * self.cell_size

    @property
    def nodata_mask(self) -> np.ndarray:
        """(ny, nx) boolean, True where the grid has no data."""
        return np.isnan(self.elevation)

    @property
    def elevation_range(self) -> tuple[float, float]:
        """(lowest, highest) valid elevation in m."""
        return float(np.nanmin(self.elevation)), float(np.nanmax(self.elevation))

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Local x of the columns (nx,) and y of the rows (ny,) at cell centres."""
        ny, nx = self.shape
        return ((np.arange(nx) + 0.5) * self.cell_size, (np.arange(ny) + 0.5) * self.cell_size)

    def north_up(self) -> np.ndarray:
        """The elevation grid with row 0 at the NORTH edge (image and GeoTIFF order)."""
        return self.elevation[::-1]

    # --- sampling -------------------------------------------------------------------------
    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of the elevation at local points.

        Between the outermost cell centres and the grid's outer edge the value is held from the
        nearest centres. Points outside the grid, or whose interpolation touches a no-data cell,
        give NaN.

        Args:
            x, y: local coordinates in m, any (matching) shape.

        Returns:
            Elevations in m (float64), the shape of ``x``.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        ny, nx = self.shape
        u = x / self.cell_size - 0.5
        v = y / self.cell_size - 0.5
        outside = (x < 0) | (y < 0) | (x > self.width) | (y > self.height) | ~np.isfinite(u + v)
        u = np.clip(np.nan_to_num(u), 0.0, nx - 1.0)
        v = np.clip(np.nan_to_num(v), 0.0, ny - 1.0)
        j0 = np.minimum(u.astype(np.intp), nx - 2)
        i0 = np.minimum(v.astype(np.intp), ny - 2)
        fu = u - j0
        fv = v - i0
        base = i0 * nx + j0
        z00 = self._flat[base]
        z01 = self._flat[base + 1]
        z10 = self._flat[base + nx]
        z11 = self._flat[base + nx + 1]
        z = (z00 * (1 - fu) + z01 * fu) * (1 - fv) + (z10 * (1 - fu) + z11 * fu) * fv
        return np.where(outside, np.nan, z)

    def __repr__(self) -> str:
        ny, nx = self.shape
        return f"Bathymetry({self.name!r}, {ny}x{nx} cells of {self.cell_size:.4g} m)"


FINE_RELIEF_SCALES_M = (2.0, 5.0, 10.0)
"""The scales at which campaign reports give the seabed's fine relief (:func:`fine_relief_rms`)."""


def fine_relief_rms(bathymetry: Bathymetry, mask: np.ndarray,
                    scales_m: tuple[float, ...] = FINE_RELIEF_SCALES_M) -> dict[float, float]:
    """RMS of the seabed's relief finer than each scale, over the masked cells.

    The relief finer than a scale s is the elevation minus its Gaussian smoothing of standard
    deviation s (no-data cells and cells beyond the grid left out of the smoothing by
    normalised convolution). It is about the error of a map that smooths the seabed at that
    scale, however dense its beams: a floor set by the seabed and the map's resolution, not by
    a path (docs/design.md, "Where the final error is"). Near the grid's edge or a hole the
    smoothing is one-sided and adds a part of the local slope.

    Args:
        bathymetry: the seabed.
        mask: (ny, nx) boolean, the cells to score (a survey area's ``cell_mask``).
        scales_m: the smoothing scales, m, each positive.

    Returns:
        {scale: RMS in m} over the masked cells that hold data; NaN if none does.

    Raises:
        DataError: a mask of another shape, or a scale that is not positive.
    """
    if mask.shape != bathymetry.shape:
        raise DataError(f"{bathymetry.name}: a cell mask of shape {mask.shape} for a grid of "
                        f"{bathymetry.shape}")
    if not all(np.isfinite(s) and s > 0 for s in scales_m):
        raise DataError(f"fine relief scales must be positive, got {scales_m}")
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return {float(s): float("nan") for s in scales_m}
    # Only the cells within 4 sigma of the mask weigh in the smoothing: crop to them.
    pad = int(np.ceil(4.0 * max(scales_m) / bathymetry.cell_size))
    r0, r1 = max(rows.min() - pad, 0), rows.max() + pad + 1
    c0, c1 = max(cols.min() - pad, 0), cols.max() + pad + 1
    elevation = bathymetry.elevation[r0:r1, c0:c1].astype(np.float64)
    inside = mask[r0:r1, c0:c1]
    scored = inside & np.isfinite(elevation)
    result = {}
    for scale in scales_m:
        residual = (elevation - smoothed(elevation, scale / bathymetry.cell_size))[scored]
        result[float(scale)] = (float(np.sqrt(np.mean(residual ** 2))) if residual.size
                                else float("nan"))
    return result


def smoothed(elevation: np.ndarray, sigma_cells: float) -> np.ndarray:
    """Gaussian smoothing of a grid with no-data, by normalised convolution.

    Args:
        elevation: (ny, nx) grid, NaN where there is no data.
        sigma_cells: the Gaussian's standard deviation, in cells.

    Returns:
        (ny, nx) float64: the weighted mean of the valid cells around each cell (the cells
        beyond the grid and the no-data cells carry no weight); NaN where none is near.
    """
    elevation = np.asarray(elevation, dtype=np.float64)
    valid = np.isfinite(elevation)
    weight = gaussian_filter(valid.astype(np.float64), sigma_cells, mode="constant")
    total = gaussian_filter(np.where(valid, elevation, 0.0), sigma_cells, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(weight > 1e-9, total / weight, np.nan)
