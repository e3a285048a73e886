"""Could the map calibrate its sigma on the beams it has not yet trained on? A lead for issue 8.

    python sigma_from_new_beams.py RUN DISTANCE [WINDOW]

At the checkpoint WINDOW metres (default 200) before DISTANCE, the map predicts the beams
that arrive between it and DISTANCE: beams it has not seen, as a survey would have them. The
factor kappa = (95th percentile of |z - mean| / sigma) / 1.96 says how much wider its latent
sigma had to be to cover them. The checkpoint at DISTANCE is then scored as the metrics score
it (with the slope floor) with its latent sigma as it is and multiplied by kappa.
"""
import sys
from pathlib import Path

import numpy as np

from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, depth_sigma, read_metrics
from bathyplan.survey.outputs import read_recorded_beams


class Checkpoints:
    """A run's checkpoints: the beams recorded by each and the map at each."""

    def __init__(self, run):
        self.run = run
        self.scenario, self.config = load_run_scenario(run)
        self.metrics = read_metrics(run / "metrics.csv")

    def beams_at(self, d):
        return int(self.metrics["beams"][np.isclose(self.metrics["distance_m"], d)][0])

    def map_at(self, d):
        online = make_map(self.scenario, self.config)
        online.load(self.run / "checkpoints" / f"map_{d:08.1f}m.pt")
        return online


def main():
    run, dist = Path(sys.argv[1]), float(sys.argv[2])
    window = float(sys.argv[3]) if len(sys.argv) > 3 else 200.0
    checkpoints = Checkpoints(run)
    scenario, config = checkpoints.scenario, checkpoints.config
    beams_at, map_at = checkpoints.beams_at, checkpoints.map_at
    recorded = read_recorded_beams(run)
    start, end = beams_at(dist - window), beams_at(dist)
    pick = np.random.default_rng(0).choice(np.arange(start, end), min(20_000, end - start),
                                           replace=False)
    before = map_at(dist - window)
    mean, latent = before.predict(recorded.x[pick], recorded.y[pick])
    noise = before.noise_std_m
    ratio = np.abs(recorded.z[pick] - mean) / np.sqrt(latent**2 + noise**2)
    kappa_total = np.quantile(ratio, 0.95) / 1.96
    # The factor on the latent sigma alone that covers 95 % of the new beams.
    lat_ratio = np.sqrt(np.clip((recorded.z[pick] - mean) ** 2 / 1.96**2 - noise**2, 0, None))
    kappa = max(1.0, float(np.quantile(lat_ratio / np.maximum(latent, 1e-9), 0.95)))

    now = map_at(dist)
    beams = BeamDistance(scenario)
    beams.add(recorded.x[:end], recorded.y[:end])
    ev = GroundTruthEvaluator(scenario, config.metrics.stride, config.metrics.sigma_stride)
    x, y = ev.x[ev.sigma_cells], ev.y[ev.sigma_cells]
    depth, total, lat = depth_sigma(now, x, y, beams)
    err = np.abs(depth - ev.truth[ev.sigma_cells])
    floor_part = np.sqrt(np.clip(total**2 - now.noise_std_m**2, 0, None))  # latent raised to the floor
    scaled = np.sqrt(np.maximum(kappa * lat, floor_part) ** 2 + now.noise_std_m**2)
    print(f"{run} at {dist:.0f} m (new beams {start}-{end}): kappa on the total sigma "
          f"{kappa_total:.2f}, on the latent {kappa:.2f}; within 2 sigma {np.mean(err <= 2 * total):.4f}"
          f" -> {np.mean(err <= 2 * scaled):.4f}; mean sigma {total.mean():.3f} -> {scaled.mean():.3f} m")


if __name__ == "__main__":
    main()
