"""Do the gaps a survey left carry more error beside steep seabed? (docs/design.md, "Planners")

    python examples/gap_relief.py RUN [RUN ...] [--radius 15] [--near 2] [--far 30]

For each finished run with a map (``map.npz``, ``beams.npz``), the cells between ``--near`` and
``--far`` metres from every beam are the gaps. Each gap cell is given the relief the map has
seen around it: the slope of the final map's mean, averaged over the swept cells (cells holding
a beam) within ``--radius`` metres (gap cells with none are left out). The gap cells are split
into terciles of that relief, and the RMSE of each tercile against the ground truth is printed,
lowest relief first.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt, uniform_filter

from bathyplan.errors import BathyplanError
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.outputs import map_window


def gap_relief(run: Path, radius: float, near: float, far: float) -> tuple[float, list[float]]:
    """(share of the map window's cells in the gaps, RMSE of the gap cells per relief tercile)."""
    scenario, _ = load_run_scenario(run)
    with np.load(run / "map.npz") as grid:
        mean, x0, y0 = grid["mean"], float(grid["x0"]), float(grid["y0"])
        cell = float(grid["cell_size"])
    with np.load(run / "beams.npz") as beams:
        col = np.floor((beams["x"] - x0) / cell).astype(np.int64)
        row = np.floor((beams["y"] - y0) / cell).astype(np.int64)
    rows, cols = map_window(scenario)
    truth = scenario.bathymetry.elevation[rows, cols]
    hit = np.zeros(mean.shape, bool)
    inside = (row >= 0) & (row < hit.shape[0]) & (col >= 0) & (col < hit.shape[1])
    hit[row[inside], col[inside]] = True
    distance = distance_transform_edt(~hit) * cell
    slope = np.hypot(*np.gradient(mean, cell))
    size = 2 * int(radius / cell) + 1
    # The mean slope over the swept cells of each neighbourhood: what the map has seen there.
    swept_share = uniform_filter(hit.astype(float), size)
    seen = uniform_filter(np.where(hit, slope, 0.0), size) / np.maximum(swept_share, 1e-12)
    error = mean - truth
    # A gap cell with no swept cell within the radius has no relief seen beside it: left out.
    gap = np.isfinite(error) & (distance > near) & (distance < far) & (swept_share > 1e-9)
    if gap.sum() < 3:
        return float(gap.mean()), []
    relief, squared = seen[gap], error[gap] ** 2
    low, high = np.quantile(relief, [1 / 3, 2 / 3])
    terciles = (relief < low, (relief >= low) & (relief < high), relief >= high)
    return float(gap.mean()), [float(np.sqrt(squared[t].mean())) for t in terciles if t.any()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--radius", type=float, default=15.0, help="neighbourhood, m")
    parser.add_argument("--near", type=float, default=2.0, help="a gap starts this far, m")
    parser.add_argument("--far", type=float, default=30.0, help="and ends this far, m")
    args = parser.parse_args()
    for run in args.runs:
        try:
            share, rmse = gap_relief(run, args.radius, args.near, args.far)
        except (BathyplanError, OSError, KeyError) as exc:
            print(f"gap_relief: {run}: {exc}", file=sys.stderr)
            return 1
        terciles = ", ".join(f"{value:.3f}" for value in rmse) or "too few gap cells"
        print(f"{run}: gaps {100 * share:.1f} % of the cells; RMSE by relief tercile (m): "
              f"{terciles}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
