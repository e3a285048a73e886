"""Is a checkpoint's miscalibration the variational q's lag? Compare the checkpoint's map with the
optimal q(u) (closed form, same inducing points and hyperparameters, the ELBO's per-cell
tempering) on the beams so far, by distance to the nearest beam.

    python optimal_q.py RUN DISTANCE   (RUN: a run folder with beams.npz and checkpoints/)

The bands' depth sigma is the latent sigma with the noise, without the metrics' slope floor, so
their shares within 2 sigma are a few points below metrics.csv's; the line "as the metrics
score it" gives the checkpoint's and the optimum's share as metrics.csv computes it."""
import sys, csv, math, numpy as np, torch
from dataclasses import replace
from pathlib import Path
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator
run, dist = Path(sys.argv[1]), float(sys.argv[2])
scenario, config = load_run_scenario(run)
rows = {round(float(r['distance_m']), 1): r for r in csv.DictReader(open(run / 'metrics.csv'))}
nb = int(rows[round(dist, 1)]['beams'])
m = make_map(scenario, config); m.load(run / 'checkpoints' / f'map_{dist:08.1f}m.pt')
post = m.posterior(torch.float64)
with np.load(run / 'beams.npz') as b:
    bx, by, bz = (b[k][:nb].astype(float) for k in ('x', 'y', 'z'))
cells = len(np.unique(np.floor(bx) * 1e6 + np.floor(by)))
noise_eff = post.noise * nb / cells
# The optimum is the prior q (v ~ N(0, I)) conditioned on every beam with the tempered noise:
# SparsePosterior.condition's closed form, applied chunk by chunk (Bayesian updating is
# sequential), so the (beams x inducing) kernel never has to fit in memory at once.
m_inducing = len(post.inducing)
opt = replace(post, mean_v=torch.zeros(m_inducing, dtype=torch.float64),
              chol_s=torch.eye(m_inducing, dtype=torch.float64), _alpha=None, _a=None, _cast={})
zs = (bz - post.output_mean) / post.output_scale
for s in range(0, nb, 100_000):
    opt = opt.condition(bx[s:s + 100_000], by[s:s + 100_000], zs[s:s + 100_000], noise_eff)
bd = BeamDistance(scenario); bd.add(bx, by)
ev = GroundTruthEvaluator(scenario, config.metrics.stride, config.metrics.sigma_stride)
x, y = ev.x[ev.sigma_cells], ev.y[ev.sigma_cells]; truth = ev.truth[ev.sigma_cells]
d = bd(x, y); noise_m = math.sqrt(post.noise) * post.output_scale
print(f'{run} at {dist} m: beams {nb}, cells {cells}, tempering {nb/cells:.1f}, ls {post.lengthscale*post.scale:.1f} m')
for name, p in (('checkpoint', post), ('optimal q', opt)):
    mean, lat = p.predict(x, y); tot = np.sqrt(lat**2 + noise_m**2)
    err = mean - truth; out = np.abs(err) > 2 * tot
    print(f' {name}: within {1 - out.mean():.4f} rmse {np.sqrt(np.mean(err**2)):.3f}; |v| {float(p.mean_v.norm()):.2f}')
    for lo, hi in [(0, 5), (5, 20), (20, 40), (40, 80), (80, 1e9)]:
        k = (d >= lo) & (d < hi)
        print(f'   {lo:>2}-{hi:<4g} cells {k.mean():.3f} outside {out[k].mean():.3f} rms err {np.sqrt(np.mean(err[k]**2)):.3f} rms sigma {np.sqrt(np.mean(tot[k]**2)):.3f} mean err {err[k].mean():+.3f}')
for name, p in (('checkpoint', post), ('optimal q', opt)):
    m.posterior = lambda dtype=None, p=p: p  # the evaluator reads the map through its posterior
    print(f' as the metrics score it, {name}: within {ev(m, bd)["within_2sigma"]:.4f}')
