"""Within 2 sigma of a checkpoint as the metrics score it, and with the latent sigma clamped at the prior.

    python sigma_clamped.py RUN DISTANCE   (RUN: a run folder with beams.npz and checkpoints/)
"""
import sys, numpy as np
from pathlib import Path
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, depth_sigma, read_metrics
from bathyplan.survey.outputs import read_recorded_beams
run, dist = Path(sys.argv[1]), float(sys.argv[2])
sc, cfg = load_run_scenario(run)
met = read_metrics(run / 'metrics.csv'); n = int(met['beams'][np.isclose(met['distance_m'], dist)][0])
m = make_map(sc, cfg); m.load(run / 'checkpoints' / f'map_{dist:08.1f}m.pt')
rb = read_recorded_beams(run); bd = BeamDistance(sc); bd.add(rb.x[:n], rb.y[:n])
ev = GroundTruthEvaluator(sc, cfg.metrics.stride, cfg.metrics.sigma_stride)
x, y = ev.x[ev.sigma_cells], ev.y[ev.sigma_cells]
mean, total, latent = depth_sigma(m, x, y, bd)
err = np.abs(mean - ev.truth[ev.sigma_cells])
cap = np.sqrt(m.prior_std_m**2 + m.noise_std_m**2)
print(f"{run} @ {dist:.0f}: within {np.mean(err <= 2*total):.4f}; clamped at prior {np.mean(err <= 2*np.minimum(total, cap)):.4f}; latent>prior {np.mean(latent > m.prior_std_m):.3f}")
