"""At what scale does a run's final map see the seabed? (docs/design.md, "Where the final error is")

    python examples/map_resolution.py RUN [RUN ...] [--scales 1,2,3,4,5,6,8,10,12]

For each run folder (``config.toml``, ``map.npz``), the final map's mean is compared, over the
survey area's cells, with the ground truth smoothed by a Gaussian of each scale (standard
deviation, m). The scale where the two are closest is the map's effective resolution; the
seabed's relief finer than it (the truth minus that smoothing) is then about the part of the
map's error that no path could remove, only a finer map. Printed per run: its RMSE, the
closest scale, how close, and the relief finer than it. Exit 2 on a folder that is not a
finished run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from bathyplan.errors import BathyplanError, DataError
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.world.bathymetry import smoothed


def resolution(run: Path, scales: list[float]) -> None:
    """Print the run's final map against the truth smoothed at each scale."""
    scenario, _ = load_run_scenario(run)
    path = run / "map.npz"
    if not path.is_file():
        raise DataError(f"{run} has no map.npz (is it a finished run with a map?)")
    with np.load(path) as saved:
        mean = saved["mean"].astype(np.float64)
        x0, y0, cell = float(saved["x0"]), float(saved["y0"]), float(saved["cell_size"])
    bathy = scenario.bathymetry
    if not np.isclose(cell, bathy.cell_size):
        raise DataError(f"{path}: cells of {cell:g} m on a grid of {bathy.cell_size:g} m")
    rows = slice(round(y0 / cell), round(y0 / cell) + mean.shape[0])
    cols = slice(round(x0 / cell), round(x0 / cell) + mean.shape[1])
    truth = bathy.elevation.astype(np.float64)
    inside = scenario.area.cell_mask(bathy)[rows, cols] & np.isfinite(truth[rows, cols]) \
        & np.isfinite(mean)

    def rms(values: np.ndarray) -> float:
        return float(np.sqrt(np.mean(values[inside] ** 2)))

    local = truth[rows, cols]
    final = rms(mean - local)
    print(f"{run}: final RMSE {final:.4f} m over {int(inside.sum()):,} cells")
    found = []
    for scale in scales:
        smooth = smoothed(truth, scale / cell)[rows, cols]
        found.append((rms(mean - smooth), scale, rms(local - smooth)))
        print(f"    truth smoothed at {scale:g} m: map - it {found[-1][0]:.4f} m, "
              f"relief finer than it {found[-1][2]:.4f} m")
    closest, scale, finer = min(found)
    print(f"    closest at {scale:g} m ({closest:.4f} m): relief finer than that is "
          f"{finer:.4f} m of the map's {final:.4f} m")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--scales", default="1,2,3,4,5,6,8,10,12",
                        help="comma-separated smoothing scales, m")
    args = parser.parse_args(argv)
    try:
        scales = [float(s) for s in args.scales.split(",")]
    except ValueError:
        parser.error(f"--scales: not a list of numbers: {args.scales!r}")
    if not all(np.isfinite(s) and s > 0 for s in scales):
        parser.error("--scales must be positive")
    try:
        for run in args.runs:
            resolution(run, scales)
    except BathyplanError as exc:
        print(f"map_resolution: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
