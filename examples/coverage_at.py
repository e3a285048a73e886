"""Where had a survey swept, at a given distance, and where was its map's error then?
(docs/design.md, "Planners", "Why the saving stops short of 50 %")

    python examples/coverage_at.py RUN [RUN ...] --distance 1750 [--out coverage.png]

For each full run folder (``beams.npz``, ``checkpoints/``, ``trajectory_true.csv``), the map
checkpoint nearest ``--distance`` is scored against the ground truth in bands of distance to the
beams recorded by then (0-1, 1-5, 5-20, >= 20 m: share of the cells, share of the squared error,
RMSE) and printed; the figure shows, side by side, each run's distance to the nearest beam at
that moment with the path flown so far.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from bathyplan.errors import BathyplanError
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import checkpoint_files, load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, read_metrics


def coverage_at(run: Path, distance: float, ax: plt.Axes) -> None:
    """Print the run's error bands at the checkpoint nearest ``distance``; draw it on ``ax``."""
    scenario, config = load_run_scenario(run)
    checkpoints = checkpoint_files(run)
    if not checkpoints:
        raise BathyplanError(f"{run} has no map checkpoints")
    at, checkpoint = min(checkpoints, key=lambda c: abs(c[0] - distance))
    metrics = read_metrics(run / "metrics.csv")
    k = int(np.argmin(np.abs(metrics["distance_m"] - at)))
    with np.load(run / "beams.npz") as beams:
        count = int(metrics["beams"][k])
        x, y = beams["x"][:count], beams["y"][:count]
    seen = BeamDistance(scenario)
    seen.add(x, y)
    online = make_map(scenario, config)
    online.load(checkpoint)
    bands = GroundTruthEvaluator(scenario, config.metrics.stride).by_beam_distance(online, seen)
    print(f"{run} at {at:,.0f} m: RMSE {metrics['rmse_m'][k]:.3f} m, coverage "
          f"{100 * metrics['coverage'][k]:.1f} %")
    for band in bands:
        upper = f"{band['to_m']:g}" if band["to_m"] is not None else "inf"
        print(f"    {band['from_m']:g}-{upper} m from a beam: {100 * band['cells_share']:5.1f} % of "
              f"cells, {100 * band['squared_error_share']:3.0f} % of the squared error, RMSE "
              f"{band['rmse_m']:.3f} m")

    x0, y0, x1, y1 = scenario.area.bounds
    gx, gy = np.meshgrid(np.arange(x0, x1, 1.0), np.arange(y0, y1, 1.0))
    image = ax.imshow(np.minimum(seen(gx, gy), 30.0), origin="lower", extent=(x0, x1, y0, y1),
                      cmap="magma_r", vmin=0.0, vmax=30.0)
    track = np.loadtxt(run / "trajectory_true.csv", delimiter=",", skiprows=1)
    flown = track[track[:, 1] <= at]
    ax.plot(flown[:, 2], flown[:, 3], color="tab:cyan", lw=0.7)
    ax.set_title(f"{run.parent.name} {run.name}\n{at:,.0f} m, RMSE {metrics['rmse_m'][k]:.3f} m",
                 fontsize=9)
    ax.set_aspect("equal")
    ax.figure.colorbar(image, ax=ax, shrink=0.7, label="distance to the nearest beam (m)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--distance", type=float, required=True, help="distance flown, m")
    parser.add_argument("--out", type=Path, default=Path("coverage.png"))
    args = parser.parse_args()
    fig, axes = plt.subplots(1, len(args.runs), figsize=(4.2 * len(args.runs), 5.0),
                             squeeze=False)
    try:
        for run, ax in zip(args.runs, axes[0], strict=True):
            coverage_at(run, args.distance, ax)
    except (BathyplanError, OSError, KeyError) as exc:
        print(f"coverage_at: error: {exc}", file=sys.stderr)
        return 1
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
