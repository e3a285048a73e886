"""sigma_from_new_beams.py along a whole run, with a longer memory.

    python sigma_from_new_beams_run.py RUN [UNTIL]   (checkpoints every 100 m up to UNTIL m)

Every 100 m window of beams is predicted by the checkpoint at its start (the map had not
trained on them). At each checkpoint, kappa >= 1 is the factor on the latent sigma that covers
95 % of the beams of the last four windows (400 m) pooled; the checkpoint is scored as the
metrics score it, with its latent sigma as it is and times kappa. Prints each checkpoint and
the least share within 2 sigma both ways.
"""
import sys
from pathlib import Path

import numpy as np
from sigma_from_new_beams import Checkpoints

from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, depth_sigma
from bathyplan.survey.outputs import read_recorded_beams

STEP_M, MEMORY = 100.0, 4


def main():
    run = Path(sys.argv[1])
    checkpoints = Checkpoints(run)
    scenario, config, metrics = checkpoints.scenario, checkpoints.config, checkpoints.metrics
    beams_at, map_at = checkpoints.beams_at, checkpoints.map_at
    until = float(sys.argv[2]) if len(sys.argv) > 2 else float(metrics["distance_m"][-1])
    recorded = read_recorded_beams(run)
    ev = GroundTruthEvaluator(scenario, config.metrics.stride, config.metrics.sigma_stride)
    x, y = ev.x[ev.sigma_cells], ev.y[ev.sigma_cells]
    truth = ev.truth[ev.sigma_cells]
    rng = np.random.default_rng(0)

    needed = []  # per window: the latent-sigma factor each of its sampled beams needs
    least = [1.0, 1.0]
    beams = BeamDistance(scenario)
    done = 0
    d = STEP_M
    while d <= until + 1e-6:
        before = map_at(d - STEP_M)
        start, end = beams_at(d - STEP_M), beams_at(d)
        pick = rng.choice(np.arange(start, end), min(5_000, end - start), replace=False)
        mean, latent = before.predict(recorded.x[pick], recorded.y[pick])
        excess = (recorded.z[pick] - mean) ** 2 / 1.96**2 - before.noise_std_m**2
        needed.append(np.sqrt(np.clip(excess, 0, None)) / np.maximum(latent, 1e-9))
        kappa = max(1.0, float(np.quantile(np.concatenate(needed[-MEMORY:]), 0.95)))
        now = map_at(d)
        beams.add(recorded.x[done:end], recorded.y[done:end])
        done = end
        depth, total, lat = depth_sigma(now, x, y, beams)
        err = np.abs(depth - truth)
        noise = now.noise_std_m
        floor_part = np.sqrt(np.clip(total**2 - noise**2, 0, None))
        scaled = np.sqrt(np.maximum(kappa * lat, floor_part) ** 2 + noise**2)
        within = (np.mean(err <= 2 * total), np.mean(err <= 2 * scaled))
        least = [min(a, b) for a, b in zip(least, within, strict=True)]
        print(f"{d:6.0f} m: kappa {kappa:.2f}; within {within[0]:.4f} -> {within[1]:.4f}; "
              f"mean sigma {total.mean():.3f} -> {scaled.mean():.3f} m", flush=True)
        d += STEP_M
    print(f"{run}: least within 2 sigma {least[0]:.4f} -> {least[1]:.4f}")


if __name__ == "__main__":
    main()
