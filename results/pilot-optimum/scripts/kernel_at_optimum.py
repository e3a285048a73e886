"""Would another kernel be calibrated at its optimum? A lead for issue 8, not a map.

    python kernel_at_optimum.py RUN DISTANCE

At a checkpoint, with its inducing points, its noise and the beams so far (pooled as
``OnlineMap.set_variational_optimum`` pools them, each bin weighing its beams' share of the
tempered ELBO), fit the kernel's hyperparameters by the collapsed bound (Titsias: q(u) at its
optimum for every hyperparameter), for three kernels:

- ``map``: the checkpoint's Matern-5/2, its own lengthscale and output scale (not fitted);
- ``one``: one Matern-5/2, lengthscale and output scale fitted without the map's bounds;
- ``two``: the sum of two Matern-5/2s (a long and a short lengthscale), all four fitted;
- ``map+trend``: the map's Matern-5/2 at its own lengthscale (its output scale fitted) plus a
  second of a longer lengthscale (both fitted): a trend beside the map's detail.

Each is scored at its optimum over the metrics' sigma cells: the share within 2 sigma (depth
sigma: latent with the noise, no slope floor, so a few points under metrics.csv's), RMSE, and
by distance to the nearest beam.
"""
import math
import sys
from pathlib import Path

import numpy as np
import torch

from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, read_metrics
from bathyplan.survey.outputs import read_recorded_beams

torch.set_default_dtype(torch.float64)
SQRT5 = math.sqrt(5.0)


def matern(x1, x2, ls, os):
    r = torch.cdist(x1 / ls, x2 / ls).clamp_min(1e-12)
    return os * (1 + SQRT5 * r + 5.0 / 3.0 * r**2) * torch.exp(-SQRT5 * r)


def kernel(x1, x2, theta):
    return sum(matern(x1, x2, ls, os) for ls, os in theta)


def terms(theta, z_u, x, y, w, noise):
    kuu = kernel(z_u, z_u, theta) + 1e-6 * torch.eye(len(z_u))
    chol = torch.linalg.cholesky(kuu)
    a = torch.linalg.solve_triangular(chol, kernel(z_u, x, theta), upper=False)  # (m, n)
    prec = w / noise
    b = torch.eye(len(z_u)) + (a * prec) @ a.T
    chol_b = torch.linalg.cholesky(b)
    c = torch.linalg.solve_triangular(chol_b, (a @ (prec * y))[:, None], upper=False)[:, 0]
    return chol, a, prec, chol_b, c


def bound(theta, z_u, x, y, w, noise):
    chol, a, prec, chol_b, c = terms(theta, z_u, x, y, w, noise)
    quad = (prec * y**2).sum() - c @ c
    logdet = 2 * torch.log(torch.diagonal(chol_b)).sum()
    diag_k = sum(os for _, os in theta)
    trace = (prec * (diag_k - (a**2).sum(0))).sum()
    return -0.5 * (quad + logdet + trace)


def fit(theta0, z_u, x, y, w, noise, fixed=()):
    """Maximise the bound over log lengthscales and log output scales; ``fixed``: (component,
    0 for the lengthscale or 1 for the output scale) pairs kept at ``theta0``."""
    start = torch.tensor([[math.log(ls), math.log(os)] for ls, os in theta0])
    free = torch.ones_like(start, dtype=torch.bool)
    for k, j in fixed:
        free[k, j] = False
    raw = start.clone().requires_grad_(True)
    opt = torch.optim.LBFGS([raw], max_iter=60, line_search_fn="strong_wolfe")

    def params():
        return torch.where(free, raw, start)

    def closure():
        opt.zero_grad()
        loss = -bound([(torch.exp(r[0]), torch.exp(r[1])) for r in params()], z_u, x, y, w,
                      noise)
        loss.backward()
        return loss

    opt.step(closure)
    return [(float(torch.exp(r[0])), float(torch.exp(r[1]))) for r in params().detach()]


def predict(theta, z_u, x, y, w, noise, pts):
    chol, a, prec, chol_b, c = terms(theta, z_u, x, y, w, noise)
    mean_v = torch.linalg.solve_triangular(chol_b.T, c[:, None], upper=True)[:, 0]
    diag_k = sum(os for _, os in theta)
    means, variances = [], []
    for s in range(0, len(pts), 8192):
        a_s = torch.linalg.solve_triangular(chol, kernel(z_u, pts[s:s + 8192], theta), upper=False)
        means.append(a_s.T @ mean_v)
        variances.append(diag_k - (a_s**2).sum(0)
                         + (torch.linalg.solve_triangular(chol_b, a_s, upper=False)**2).sum(0))
    return torch.cat(means), torch.cat(variances).clamp_min(0)


def main():
    run, dist = Path(sys.argv[1]), float(sys.argv[2])
    scenario, config = load_run_scenario(run)
    metrics = read_metrics(run / "metrics.csv")
    count = int(metrics["beams"][np.isclose(metrics["distance_m"], dist)][0])
    online = make_map(scenario, config)
    online.load(run / "checkpoints" / f"map_{dist:08.1f}m.pt")
    recorded = read_recorded_beams(run)
    online.add_beams(recorded.x[:count], recorded.y[:count], recorded.z[:count],
                     recorded.omega[:count])
    bx, by, bz, n = online._binned_beams(0.125)
    post = online.posterior(torch.float64)
    w = torch.as_tensor(n * online._elbo_num_data() / online.num_data)
    x = post.normalise(bx, by)
    y = torch.as_tensor(bz)
    z_u = post.inducing
    beams = BeamDistance(scenario)
    beams.add(recorded.x[:count], recorded.y[:count])
    ev = GroundTruthEvaluator(scenario, config.metrics.stride, config.metrics.sigma_stride)
    cx, cy = ev.x[ev.sigma_cells], ev.y[ev.sigma_cells]
    truth = ev.truth[ev.sigma_cells]
    distance = beams(cx, cy)
    pts = post.normalise(cx, cy)
    noise = post.noise
    scale = post.scale
    print(f"{run} at {dist:.0f} m: {len(bx)} bins, noise {math.sqrt(noise) * post.output_scale:.3f} m, "
          f"prior sigma {math.sqrt(post.outputscale) * post.output_scale:.2f} m")
    kernels = {"map": [(post.lengthscale, post.outputscale)]}
    kernels["one"] = fit(kernels["map"], z_u, x, y, w, noise)
    kernels["two"] = fit([(post.lengthscale, 0.7 * post.outputscale),
                          (0.3 * post.lengthscale, 0.3 * post.outputscale)], z_u, x, y, w, noise)
    # The map's kernel with its lengthscale kept at the map's, plus a trend of a long one.
    kernels["map+trend"] = fit([(post.lengthscale, post.outputscale),
                                (5 * post.lengthscale, post.outputscale)], z_u, x, y, w, noise,
                               fixed=[(0, 0)])
    for name, theta in kernels.items():
        with torch.no_grad():
            value = float(bound([(torch.tensor(a), torch.tensor(b)) for a, b in theta],
                                z_u, x, y, w, noise))
            mean, var = predict(theta, z_u, x, y, w, noise, pts)
        depth = mean.numpy() * post.output_scale + post.output_mean
        sigma = np.sqrt(var.numpy() + noise) * post.output_scale
        err = depth - truth
        out = np.abs(err) > 2 * sigma
        desc = ", ".join(f"ls {ls * scale:.1f} m sigma {math.sqrt(os) * post.output_scale:.2f} m"
                         for ls, os in theta)
        print(f" {name} ({desc}): bound {value:.1f}; within {1 - out.mean():.4f}, "
              f"RMSE {np.sqrt(np.mean(err**2)):.3f} m")
        for lo, hi in [(0, 5), (5, 20), (20, 40), (40, 80), (80, np.inf)]:
            k = (distance >= lo) & (distance < hi)
            print(f"   {lo:>2}-{hi:<4g} m: outside {out[k].mean():.3f}, RMS error "
                  f"{np.sqrt(np.mean(err[k]**2)):.3f}, RMS sigma {np.sqrt(np.mean(sigma[k]**2)):.3f}")


if __name__ == "__main__":
    main()
