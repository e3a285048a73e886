"""Where is a finished run's final error: at the area's edge, in the interior, in gaps?
(docs/design.md, "Seabed outside the area")

    python examples/edge_band.py RUN [RUN ...]

For each run folder with a map (``map.npz``, ``beams.npz``), the final map's error against the
ground truth is split by distance to the area's edge (0-10 m, 10-30 m, the rest: share of the
cells, RMSE, share of the squared error), and the cells 5 m or more from every beam (gaps) are
given apart. Rectangular areas only (the distance to the edge is to the bounding box).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt

from bathyplan.errors import BathyplanError
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.outputs import map_window

BANDS = ((0.0, 10.0), (10.0, 30.0), (30.0, np.inf))


def edge_bands(run: Path) -> tuple[tuple[float, float, float], list[tuple[float, float, float]]]:
    """((share, RMSE, share of the squared error) of the gaps, the same per edge band)."""
    scenario, _ = load_run_scenario(run)
    with np.load(run / "map.npz") as grid:
        mean, cell = grid["mean"], float(grid["cell_size"])
        x0, y0 = float(grid["x0"]), float(grid["y0"])
    rows, cols = map_window(scenario)
    error = mean - scenario.bathymetry.elevation[rows, cols]
    ny, nx = mean.shape
    xx, yy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * cell, y0 + (np.arange(ny) + 0.5) * cell)
    bx0, by0, bx1, by1 = scenario.area.bounds
    to_edge = np.minimum.reduce([xx - bx0, bx1 - xx, yy - by0, by1 - yy])
    with np.load(run / "beams.npz") as beams:
        col = np.floor((beams["x"] - x0) / cell).astype(np.int64)
        row = np.floor((beams["y"] - y0) / cell).astype(np.int64)
    hit = np.zeros(mean.shape, dtype=bool)
    ok = (row >= 0) & (row < ny) & (col >= 0) & (col < nx)
    hit[row[ok], col[ok]] = True
    gap = distance_transform_edt(~hit) * cell >= 5.0
    valid = np.isfinite(error)
    total = float(np.sum(error[valid] ** 2))

    def summary(mask: np.ndarray) -> tuple[float, float, float]:
        mask = mask & valid
        if not mask.any():
            return 0.0, float("nan"), 0.0
        squared = error[mask] ** 2
        return float(mask.sum() / valid.sum()), float(np.sqrt(squared.mean())), \
            float(squared.sum() / total)

    return summary(gap), [summary((to_edge >= lo) & (to_edge < hi)) for lo, hi in BANDS]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    args = parser.parse_args()
    for run in args.runs:
        try:
            gaps, bands = edge_bands(run)
        except (BathyplanError, OSError, KeyError) as exc:
            print(f"error: {run}: {exc}", file=sys.stderr)
            return 2
        text = [f"gaps (>= 5 m from a beam) {100 * gaps[0]:.1f} % of cells, RMSE {gaps[1]:.3f} m, "
                f"{100 * gaps[2]:.0f} % of the squared error"]
        for (lo, hi), (share, rmse, squared) in zip(BANDS, bands, strict=True):
            where = f"{lo:g}-{hi:g} m" if np.isfinite(hi) else f">= {lo:g} m"
            text.append(f"{where} from the edge: {100 * share:.0f} % of cells, RMSE {rmse:.3f} m, "
                        f"{100 * squared:.0f} %")
        print(f"{run}\n  " + "\n  ".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
