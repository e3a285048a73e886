"""Survey areas: a rectangle or polygon in the grid's local frame, checked against the data."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import Polygon

from bathyplan.errors import AreaError
from bathyplan.world.bathymetry import Bathymetry

#: Largest share of no-data cells inside an area that is still accepted.
MAX_NODATA_SHARE = 0.01


@dataclass(frozen=True)
class SurveyArea:
    """A simple polygon in the local frame (x east, y north, m).

    Args:
        vertices: (n, 2) polygon vertices, n >= 3, in order; the polygon closes itself.
    """

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        if len(self.vertices) < 3:
            raise AreaError("a survey area needs at least 3 vertices")
        if not np.isfinite(np.asarray(self.vertices, dtype=float)).all():
            raise AreaError("survey area vertices must be finite numbers")
        poly = Polygon(self.vertices)
        if not poly.is_valid or poly.area <= 0:
            raise AreaError("the survey area polygon is degenerate or self-intersecting")

    @classmethod
    def rectangle(cls, x_min: float, x_max: float, y_min: float, y_max: float) -> SurveyArea:
        """The rectangle [x_min, x_max] x [y_min, y_max]."""
        if not (x_max > x_min and y_max > y_min):
            raise AreaError(f"empty rectangle [{x_min}, {x_max}] x [{y_min}, {y_max}]")
        return cls(((x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max)))

    @cached_property
    def polygon(self) -> Polygon:
        """The area as a shapely polygon."""
        return Polygon(self.vertices)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max)."""
        return tuple(float(v) for v in self.polygon.bounds)  # type: ignore[return-value]

    @property
    def size_m2(self) -> float:
        """Area in square metres."""
        return float(self.polygon.area)

    @property
    def is_rectangle(self) -> bool:
        """Whether the area is an axis-aligned rectangle."""
        x0, y0, x1, y1 = self.bounds
        return abs(self.size_m2 - (x1 - x0) * (y1 - y0)) < 1e-9 * self.size_m2

    @property
    def long_axis(self) -> str:
        """``"y"`` when the bounding box is at least as tall as wide, else ``"x"``."""
        x0, y0, x1, y1 = self.bounds
        return "y" if (y1 - y0) >= (x1 - x0) else "x"

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Boolean mask of the points (x, y) inside the area (boundary included)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if self.is_rectangle:
            x0, y0, x1, y1 = self.bounds
            return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        return shapely.covers(self.polygon, shapely.points(x, y))

    def cell_mask(self, bathymetry: Bathymetry) -> np.ndarray:
        """(ny, nx) boolean: grid cells whose centre lies inside the area."""
        xs, ys = bathymetry.cell_centres()
        xx, yy = np.meshgrid(xs, ys)
        return self.contains(xx, yy)

    def validate_against(self, bathymetry: Bathymetry) -> None:
        """Refuse an area that leaves the grid or holds more than 1 % no-data cells.

        Raises:
            AreaError: naming the problem.
        """
        x0, y0, x1, y1 = self.bounds
        if x0 < 0 or y0 < 0 or x1 > bathymetry.width or y1 > bathymetry.height:
            raise AreaError(
                f"survey area x [{x0:g}, {x1:g}] y [{y0:g}, {y1:g}] m is partly outside the grid "
                f"{bathymetry.name!r} (x [0, {bathymetry.width:g}] y [0, {bathymetry.height:g}] m "
                f"in the local frame)")
        mask = self.cell_mask(bathymetry)
        cells = int(mask.sum())
        if cells == 0:
            raise AreaError("the survey area holds no grid cell centre; make it larger")
        share = float(bathymetry.nodata_mask[mask].sum()) / cells
        if share > MAX_NODATA_SHARE:
            raise AreaError(f"{100 * share:.1f} % of the survey area is no-data in "
                            f"{bathymetry.name!r} (at most {100 * MAX_NODATA_SHARE:g} % allowed)")

    def describe(self) -> str:
        """One-line description for listings and logs."""
        x0, y0, x1, y1 = self.bounds
        shape = "rectangle" if self.is_rectangle else f"polygon of {len(self.vertices)} vertices"
        return (f"{shape} x [{x0:g}, {x1:g}] y [{y0:g}, {y1:g}] m, "
                f"{self.size_m2 / 10_000:.2f} ha")


def parse_area(text: str) -> SurveyArea:
    """Parse an area given on the command line.

    Accepted forms: ``x_min,x_max,y_min,y_max`` (a rectangle), ``x1 y1, x2 y2, ...`` or
    ``POLYGON((x1 y1, x2 y2, ...))`` (a polygon), all in the local frame in metres.
    """
    body = text.strip()
    if body.upper().startswith("POLYGON"):
        try:
            geom = shapely.from_wkt(body)
        except shapely.errors.ShapelyError as exc:
            raise AreaError(f"cannot parse area polygon {text!r}: {exc}") from None
        if not isinstance(geom, shapely.Polygon):
            raise AreaError(f"the area must be one POLYGON, got a {geom.geom_type}")
        if len(geom.interiors):
            raise AreaError("the area polygon has holes; holes are not supported (survey the "
                            "parts as separate areas)")
        return SurveyArea(tuple(map(tuple, np.asarray(geom.exterior.coords)[:-1])))
    parts = [p.strip() for p in body.split(",") if p.strip()]
    try:
        if all(len(p.split()) == 1 for p in parts):
            numbers = [float(p) for p in parts]
            if len(numbers) != 4:
                raise ValueError
            return SurveyArea.rectangle(*numbers)
        points = [tuple(float(v) for v in p.split()) for p in parts]
        if any(len(p) != 2 for p in points):
            raise ValueError
    except ValueError:
        raise AreaError(f"cannot parse area {text!r}: give x_min,x_max,y_min,y_max or "
                        f"'x1 y1, x2 y2, x3 y3, ...' in metres") from None
    return SurveyArea(tuple(points))  # type: ignore[arg-type]
