"""Score a run's map at a checkpoint against the same map with q(u) at its ELBO optimum.

    python examples/map_at_optimum.py RUNS/sh2007-10ha/nonmyopic/seed001 800

The checkpoint's inducing points and hyperparameters stay; only the variational distribution
moves, to its closed-form optimum under the map's own training ELBO on the beams recorded up
to the checkpoint (``OnlineMap.set_variational_optimum``). Both maps are scored as the metrics
score them (the share of cells within 2 sigma, RMSE), and by distance to the nearest beam
(each band's share of cells outside 2 sigma, its RMS error and its RMS sigma). A map that is
calibrated only away from its optimum owes its calibration to the optimiser, not the model
(docs/design.md, "The map at its optimum").

Needs a run folder with ``beams.npz``, ``metrics.csv`` and ``checkpoints/`` (``[metrics]
save_checkpoints``, on in campaigns).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from bathyplan.errors import BathyplanError, DataError
from bathyplan.map.svgp import OnlineMap
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, depth_sigma, read_metrics
from bathyplan.survey.outputs import read_recorded_beams

BANDS_M = [(0.0, 5.0), (5.0, 20.0), (20.0, 40.0), (40.0, 80.0), (80.0, np.inf)]


def score(online: OnlineMap, evaluator: GroundTruthEvaluator, beams: BeamDistance) -> str:
    """The metrics' share within 2 sigma and RMSE, then the bands by distance to a beam."""
    scores = evaluator(online, beams)
    x, y = evaluator.x[evaluator.sigma_cells], evaluator.y[evaluator.sigma_cells]
    mean, total_std, _ = depth_sigma(online, x, y, beams)
    error = mean - evaluator.truth[evaluator.sigma_cells]
    distance = beams(x, y)
    lines = [f"within 2 sigma {scores['within_2sigma']:.4f}, RMSE {scores['rmse_m']:.4f} m"]
    for low, high in BANDS_M:
        band = (distance >= low) & (distance < high)
        if band.any():
            lines.append(
                f"  {low:>3.0f}-{high:<4.0f} m from a beam: {band.mean():6.1%} of cells, "
                f"{np.mean(np.abs(error[band]) > 2 * total_std[band]):6.1%} outside 2 sigma, "
                f"RMS error {np.sqrt(np.mean(error[band] ** 2)):.3f} m, "
                f"RMS sigma {np.sqrt(np.mean(total_std[band] ** 2)):.3f} m")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run folder")
    parser.add_argument("distance", type=float, help="a checkpoint's distance, m")
    args = parser.parse_args(argv)
    try:
        scenario, config = load_run_scenario(args.run)
        metrics = read_metrics(args.run / "metrics.csv")
        rows = np.flatnonzero(np.isclose(metrics["distance_m"], args.distance, atol=0.05))
        if not len(rows):
            raise DataError(f"{args.run}: no checkpoint at {args.distance} m")
        count = int(metrics["beams"][rows[0]])
        online = make_map(scenario, config)
        if not isinstance(online, OnlineMap):
            raise DataError(f"{args.run}: its map is not the built-in SVGP-UI map")
        online.load(args.run / "checkpoints" / f"map_{args.distance:08.1f}m.pt")
        recorded = read_recorded_beams(args.run)
        online.add_beams(recorded.x[:count], recorded.y[:count], recorded.z[:count],
                         recorded.omega[:count])
        beams = BeamDistance(scenario)
        beams.add(recorded.x[:count], recorded.y[:count])
        evaluator = GroundTruthEvaluator(scenario, config.metrics.stride,
                                         config.metrics.sigma_stride)
        print(f"{args.run} at {args.distance:.0f} m ({count} beams, lengthscale "
              f"{online.lengthscale_m:.1f} m, prior sigma {online.prior_std_m:.2f} m)")
        print("the map: " + score(online, evaluator, beams))
        online.set_variational_optimum()
        print("q at its ELBO optimum: " + score(online, evaluator, beams))
    except BathyplanError as exc:
        print(f"map_at_optimum: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
