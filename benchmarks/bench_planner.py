"""Planner benchmark: the paper's Table II on this machine, and conditioning fast vs slow.

A map is trained on the first ``--warmup`` metres of the sh2007-5ha lawn-mower (the paper's
parameters: 250 inducing points, M = 1024). The non-myopic planner (depth 2, q = 3, beta 100,
c 12, gamma 0.9) then plans ``--plans`` times from poses spread over the area, with no deadline,
and the median and spread of each component are printed: optimise q candidates (all qUCB
expansions of the tree), condition q maps, optimise heading, and the whole iteration t_r. The
paper measured t_r = 15 s on a Jetson Orin (3.5 + 10.7 + 0.8 s); the target here is a median t_r
of at most 5 s.

It also conditions the map on fantasised MBES data along one edge both ways: the closed form used
by the tree, and the slow way (Adam on the ELBO over the variational parameters, hyperparameters
and inducing points frozen, as a retraining would do), and prints the time of each and the
largest difference of the posterior mean and sigma over the area.

    python benchmarks/bench_planner.py [--plans 20] [--warmup 600]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import replace

import numpy as np
import torch

from bathyplan.config import MetricsConfig, RunConfig
from bathyplan.map.posterior import matern52
from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.planners.base import PlanningContext
from bathyplan.planners.registry import make_planner
from bathyplan.planners.value import swath_points
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import SurveyMapper
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.vehicle import DubinsPath, Pose


def _spread(values: list[float]) -> str:
    q1, q3 = np.percentile(values, [25, 75])
    return (f"{statistics.median(values):7.3f} s  (IQR {q1:.3f}-{q3:.3f}, "
            f"mean {np.mean(values):.3f} ± {np.std(values):.3f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=int, default=20)
    parser.add_argument("--warmup", type=float, default=600.0)
    parser.add_argument("--slow-steps", type=int, default=1500)
    args = parser.parse_args()

    scenario = load_scenario("sh2007-5ha")
    config = RunConfig().replace("survey", budget=args.warmup)
    online = OnlineMap(scenario.area, MapConfig(), scenario.bathymetry.elevation_range, seed=0)
    mapper = SurveyMapper(scenario, online, MetricsConfig(interval=1e9, stride=8))
    run_survey(scenario, make_planner("lawnmower", scenario, config), config,
               observers=[mapper])
    posterior = online.snapshot()
    planner = make_planner("nonmyopic", scenario, config)

    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = scenario.area.bounds
    parts: dict[str, list[float]] = {"optimise_q_s": [], "condition_q_s": [], "heading_s": [],
                                     "total_s": []}
    outcomes = []
    for k in range(args.plans):
        start = Pose(float(rng.uniform(x0 + 20, x1 - 20)), float(rng.uniform(y0 + 20, y1 - 20)),
                     float(rng.uniform(-math.pi, math.pi)))
        plan = planner.plan(PlanningContext(start, scenario.area, 0.0, 0.0, math.inf,
                                            map=posterior, plan_index=k))
        outcomes.append(plan.record["outcome"])
        for name in parts:
            parts[name].append(plan.record["timing"].get(name, 0.0))
    print(f"Table II on this machine ({args.plans} plans, depth 2, q = 3, full trees: "
          f"{outcomes.count('full tree')}/{args.plans}):")
    labels = {"optimise_q_s": "optimise q candidates", "condition_q_s": "condition q maps",
              "heading_s": "optimise heading", "total_s": "whole iteration t_r"}
    for name, label in labels.items():
        print(f"    {label:<24}{_spread(parts[name])}")
    median = statistics.median(parts["total_s"])
    print(f"    paper (Jetson Orin): 3.5 + 10.7 + 0.8 = 15 s; median t_r here {median:.2f} s, "
          f"{15.0 / median:.1f}x faster; target <= 5 s: {'meets' if median <= 5 else 'MISSES'}")

    # Conditioning: closed form against the slow way, on the same fantasised data.
    edge = DubinsPath([Pose(150.0, 350.0, 0.5), Pose(200.0, 420.0, 1.2)], 10.0)
    swath = planner.swath
    pts = swath_points(posterior, edge, swath, 4.0, 8)
    mean, _ = posterior.predict_standardised(pts[:, 0], pts[:, 1])
    t0 = time.perf_counter()
    fast = posterior.condition(pts[:, 0], pts[:, 1], mean)
    fast_s = time.perf_counter() - t0

    slow_map = OnlineMap(scenario.area, MapConfig(), seed=0)
    slow_map.model.load_state_dict(online.model.state_dict())
    slow_map.likelihood.load_state_dict(online.likelihood.state_dict())
    slow_map.output_mean, slow_map.output_scale = online.output_mean, online.output_scale
    # The slow way keeps q(v) of the root as its prior term: minimise
    # -E_q[log p(y | f)] + KL(q || q_root) with Adam, which has the same optimum.
    strategy = slow_map.model.variational_strategy
    dist = strategy._variational_distribution
    root_mean = dist.variational_mean.detach().clone().double()
    root_chol = torch.tril(dist.chol_variational_covar.detach()).double()
    chol_kuu = posterior.chol_kuu.double()
    z = posterior.inducing.double()
    k_xu = matern52(posterior.normalise(pts[:, 0], pts[:, 1]).double(), z, posterior.lengthscale,
                    posterior.outputscale)
    b = torch.linalg.solve_triangular(chol_kuu, k_xu.mT, upper=False).mT
    y = torch.as_tensor(mean, dtype=torch.float64) - posterior.constant
    m = root_mean.clone().requires_grad_(True)
    raw = root_chol.clone().requires_grad_(True)
    optimizer = torch.optim.Adam([m, raw], lr=0.01)
    root_inv = torch.cholesky_inverse(root_chol)
    logdet_root = 2 * torch.log(torch.diagonal(root_chol)).sum()
    t0 = time.perf_counter()
    for _ in range(args.slow_steps):
        optimizer.zero_grad()
        s_chol = torch.tril(raw)
        cov = s_chol @ s_chol.mT
        fit = ((y - b @ m) ** 2).sum() + torch.einsum("ij,jk,ik->", b, cov, b)
        diff = m - root_mean
        kl = 0.5 * (torch.trace(root_inv @ cov) + diff @ root_inv @ diff - len(m)
                    + logdet_root - 2 * torch.log(torch.diagonal(s_chol).abs()).sum())
        loss = fit / (2 * posterior.noise) + kl
        loss.backward()
        optimizer.step()
    slow_s = time.perf_counter() - t0
    slow = replace(posterior, mean_v=m.detach().to(posterior.dtype),
                   chol_s=torch.tril(raw.detach()).to(posterior.dtype), _alpha=None, _a=None)
    gx, gy = np.meshgrid(np.linspace(x0, x1, 60), np.linspace(y0, y1, 75))
    fm, fs = fast.predict(gx, gy)
    sm, ss = slow.predict(gx, gy)
    print(f"conditioning on {len(pts)} fantasised beams: closed form {fast_s * 1e3:.1f} ms, "
          f"slow way ({args.slow_steps} Adam steps) {slow_s:.1f} s "
          f"({slow_s / fast_s:,.0f}x); max |mean diff| {np.abs(fm - sm).max():.4f} m, "
          f"max |sigma diff| {np.abs(fs - ss).max():.4f} m")


if __name__ == "__main__":
    main()
