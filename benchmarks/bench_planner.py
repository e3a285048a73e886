"""Planner benchmark: the paper's Table II on this machine, and conditioning fast vs slow.

A map is trained on the first ``--warmup`` metres of the ``--scenario`` lawn-mower (the paper's
parameters: 250 inducing points, M = 1024). The non-myopic planner (depth 2, q = 3, beta 100,
c 12, gamma 0.9) then plans ``--plans`` times from poses spread over the area, with no deadline,
and the median and spread of each component are printed: optimise q candidates (all qUCB
expansions of the tree), condition q maps, optimise heading, and the whole iteration t_r. The
paper measured t_r = 15 s on a Jetson Orin (3.5 + 10.7 + 0.8 s); the target here is a median t_r
of at most 5 s.

It times one qUCB evaluation with its gradient (what BoTorch's optimiser repeats about 40 times
per tree expansion) three ways on the same map and batches: BoTorch's classes with its own
``GPyTorchPosterior``, with the ``DenseGPyTorchPosterior``, and the planner's
``PenalisedQUCB`` (the same operations on plain tensors), as ratios, and checks that all three
give the same values and gradients to the bit (``--acquisition-evals 0`` skips it); then one
call of ten restarts against five calls of two (what batching the tree's five depth-1
optimisations into one would save). ``--botorch-qucb`` also plans the same poses with
BoTorch's classes in the planner (its qUCB before 2026-12-21) first, as the baseline of the
ratios, which then also say whether the viewpoints are the same.

It also conditions a map (the trained kernel and inducing points, q at the prior) on real and
fantasised beams both ways: the closed form used by the tree, and the slow way (GPyTorch's ELBO
maximised over q by Adam, hyperparameters and inducing points frozen, as a retraining would do),
and prints the time of each and the largest difference of posterior mean and sigma over the area.

With ``--objectives ucb,variance`` the same poses are planned with each path-value objective
(``[bo] objective``) in turn, and each one's median t_r is printed as a ratio of the first's
(wall and CPU time, and the tree's optimisations); each ``--variant "key=value, ..."`` (``[bo]``
settings in TOML syntax) adds one more planner, e.g. ``--variant 'batch_siblings = false'``.

    python benchmarks/bench_planner.py [--plans 20] [--warmup 600] [--objectives ucb,variance]
        [--scenario sh2007-5ha] [--variant 'frontier_in_batch = "always"']
        [--prediction-batch 65536] [--slow-steps 0] [--acquisition-evals 0] [--botorch-qucb]

The planner is given the warm-up's beams, so its coverage belief (unswept seabed valued by the
relief beside it) is active as in a survey; ``--no-beams`` plans without it. Plans cost more
later in a survey and on larger areas than after a short warm-up on 5 ha: ``--scenario
sh2007-10ha --warmup 3000`` measures that case. A survey's own plans cost more still: on
campaign-v20's sh2007-10ha runs, replayed on an idle host, the tree's optimisations take about
twice this benchmark's (``results/idle-replay``). The issue's t_r target is judged on a
campaign's plans; ``examples/replay_run.py RUN --out R`` times a finished run's plans again.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import statistics
import time
import tomllib

import numpy as np
import torch
from botorch.acquisition import qUpperConfidenceBound
from botorch.acquisition.penalized import PenalizedAcquisitionFunction
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.sampling import SobolQMCNormalSampler

from bathyplan.config import RunConfig
from bathyplan.errors import BathyplanError, ConfigError
from bathyplan.map.svgp import MapConfig
from bathyplan.planners import acquisition as planner_acquisition
from bathyplan.planners.acquisition import DiscPenalty, PenalisedQUCB, PosteriorModel
from bathyplan.planners.base import PlanningContext
from bathyplan.planners.value import swath_points
from bathyplan.registry import make_planner
from bathyplan.survey.live import LiveSession
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import SurveyMapper, scenario_map
from bathyplan.survey.outputs import computing_platform, platform_label
from bathyplan.survey.settings import MetricsConfig
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.vehicle import DubinsPath, Pose


def _spread(values: list[float]) -> str:
    q1, q3 = np.percentile(values, [25, 75])
    return (f"{statistics.median(values):7.3f} s  (IQR {q1:.3f}-{q3:.3f}, "
            f"mean {np.mean(values):.3f} ± {np.std(values):.3f})")


def _table_two(planner, posterior, scenario, plans: int, label: str, beams
               ) -> tuple[dict[str, float], list]:
    """Plan ``plans`` times from poses spread over the area (the same poses for every call),
    with the warm-up's ``beams`` (the planner's coverage belief, as in a survey; ``None``:
    without one); print each component's spread and return the median t_r and the chosen
    viewpoints: (the median of each timing in the plan records, the viewpoints)."""
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = scenario.area.bounds
    parts: dict[str, list[float]] = {"optimise_q_s": [], "condition_q_s": [], "heading_s": [],
                                     "total_s": [], "total_cpu_s": []}
    outcomes, viewpoints = [], []
    for k in range(plans):
        start = Pose(float(rng.uniform(x0 + 20, x1 - 20)), float(rng.uniform(y0 + 20, y1 - 20)),
                     float(rng.uniform(-math.pi, math.pi)))
        plan = planner.plan(PlanningContext(start, scenario.area, 0.0, 0.0, math.inf,
                                            map=posterior, plan_index=k, beams=beams))
        outcomes.append(plan.record["outcome"])
        viewpoints.append(plan.record["viewpoint"])
        for name in parts:
            parts[name].append(plan.record["timing"].get(name, 0.0))
    print(f"Table II on this machine, {label} ({plans} plans, depth 2, q = 3, "
          f"full trees: {outcomes.count('full tree')}/{plans}):")
    labels = {"optimise_q_s": "optimise q candidates", "condition_q_s": "condition q maps",
              "heading_s": "optimise heading", "total_s": "whole iteration t_r",
              "total_cpu_s": "its CPU time"}
    for name, label in labels.items():
        print(f"    {label:<24}{_spread(parts[name])}")
    median = statistics.median(parts["total_s"])
    print(f"    paper (Jetson Orin): 3.5 + 10.7 + 0.8 = 15 s; median t_r here {median:.2f} s, "
          f"{15.0 / median:.1f}x faster; target <= 1 s: {'meets' if median <= 1 else 'MISSES'}")
    medians = {name: statistics.median(values) for name, values in parts.items()}
    return medians, viewpoints


class _GPyTorchSampled(PosteriorModel):
    """The planner's model with BoTorch's own posterior: the baseline of the evaluation timing."""

    posterior_class = GPyTorchPosterior


def _botorch_qucb(model, seed: int, exclude, weight: float, beta: float = 100.0,
                  mc_samples: int = 64, pending=None):
    """BoTorch's qUCB on ``model`` less the penalty of the ``exclude`` disc (x, y, radius; None:
    no penalty): what ``PenalisedQUCB`` computes."""
    acquisition = qUpperConfidenceBound(
        model, beta=beta, sampler=SobolQMCNormalSampler(torch.Size([mc_samples]), seed=seed),
        X_pending=pending)
    if exclude is None:
        return acquisition
    return PenalizedAcquisitionFunction(acquisition, DiscPenalty(exclude[:2], exclude[2]),
                                        weight)


@contextlib.contextmanager
def _botorch_classes_in_the_planner():
    """The planner's qUCB as it was before 2026-12-21: BoTorch's classes, same arguments."""
    original = planner_acquisition._ucb_acquisition

    def botorch_acquisition(posterior, beta, q, seed, mc_samples, exclude, mean_term,
                            pending=None, closed_form_gradient=False):
        has_pending = pending is not None and len(pending) > 0
        if q == 1 and not has_pending:
            return original(posterior, beta, q, seed, mc_samples, exclude, mean_term, pending,
                            closed_form_gradient)
        model = PosteriorModel(posterior, mean_term=mean_term,
                               closed_form_gradient=closed_form_gradient)
        return _botorch_qucb(
            model, seed, exclude, planner_acquisition._penalty_weight(beta), beta, mc_samples,
            torch.as_tensor(pending, dtype=torch.float64) if has_pending else None)

    planner_acquisition._ucb_acquisition = botorch_acquisition
    try:
        yield
    finally:
        planner_acquisition._ucb_acquisition = original


def _acquisition_evaluations(posterior, scenario, evals: int) -> None:
    """Time ``evals`` qUCB evaluations with their gradient (q = 3, the planner's beta, samples
    and excluded disc) three ways, on the raw-sample batch (64) and the restart batch (2) of
    BoTorch's optimiser; print the medians of 5 repeats (CPU time), their ratios and whether
    all give the same values and gradients."""
    x0, y0, x1, y1 = scenario.area.bounds
    centre = (0.5 * (x0 + x1), 0.5 * (y0 + y1))
    generator = torch.Generator().manual_seed(0)
    print(f"One qUCB evaluation with its gradient ({evals} per repeat, CPU time, median of 5):")
    plain_ms = {}
    for batch in (64, 10, 2):
        unit = torch.rand(batch, 3, 2, generator=generator, dtype=torch.float64)
        points = torch.tensor([x0, y0], dtype=torch.float64) + unit * torch.tensor(
            [x1 - x0, y1 - y0], dtype=torch.float64)
        points[0, 0] = torch.tensor(centre, dtype=torch.float64) + 10.0  # inside the disc
        times, results = {}, {}
        for label, acquisition in (
                ("GPyTorchPosterior", _botorch_qucb(_GPyTorchSampled(posterior), 1,
                                                    (*centre, 30.0), 22.0)),
                ("DenseGPyTorchPosterior", _botorch_qucb(PosteriorModel(posterior), 1,
                                                         (*centre, 30.0), 22.0)),
                ("PenalisedQUCB", PenalisedQUCB(PosteriorModel(posterior), 100.0, 64, 1,
                                                exclude=(*centre, 30.0), weight=22.0))):

            def once(acquisition=acquisition, points=points):
                x = points.clone().requires_grad_(True)
                value = acquisition(x)
                (gradient,) = torch.autograd.grad(value.sum(), x)
                return value.detach(), gradient

            results[label] = once()
            times[label] = _median_ms(once, evals)
        (v0, g0), *others = results.values()
        same = all(torch.equal(v0, v) and torch.equal(g0, g) for v, g in others)
        base, dense, plain = times.values()
        plain_ms[batch] = plain
        print(f"    batch {batch:>2} x q 3: GPyTorchPosterior {base:.3f} ms, "
              f"DenseGPyTorchPosterior {dense:.3f} ms ({dense / base:.2f}x), PenalisedQUCB "
              f"{plain:.3f} ms ({plain / dense:.2f}x the dense one's); "
              f"{'the same' if same else 'OTHER'} values and gradients")
    # The tree's five depth-1 expansions optimise independently, two restarts each: one call
    # for all ten restarts against five calls of two (the rows of a batch round as a batch does).
    print(f"    ten restarts in one call against five calls of two: {plain_ms[10]:.3f} ms "
          f"against {5 * plain_ms[2]:.3f} ms, {plain_ms[10] / (5 * plain_ms[2]):.2f}x")


def _median_ms(call, evals: int) -> float:
    """Median over 5 repeats of the CPU milliseconds per call of ``call`` (``evals`` a repeat)."""
    repeats = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(evals):
            call()
        repeats.append((time.process_time() - t0) / evals * 1e3)
    return statistics.median(repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=int, default=20)
    parser.add_argument("--warmup", type=float, default=600.0)
    parser.add_argument("--scenario", default="sh2007-5ha")
    parser.add_argument("--no-beams", action="store_true",
                        help="plan without the warm-up's beams (no coverage belief), as the "
                             "benchmark did before 2026-12-15")
    parser.add_argument("--slow-steps", type=int, default=3000,
                        help="Adam steps of the slow conditioning (0: skip that comparison)")
    parser.add_argument("--slow-lr", type=float, default=0.05)
    parser.add_argument("--real-beams", type=int, default=2000)
    parser.add_argument("--acquisition-evals", type=int, default=200,
                        help="qUCB evaluations per repeat of the posterior-class timing "
                             "(0: skip it)")
    parser.add_argument("--device", default="cpu", help="torch device of the map (cpu, cuda)")
    parser.add_argument("--botorch-qucb", action="store_true",
                        help="first plan the same poses with BoTorch's qUCB classes in the "
                             "planner (before 2026-12-21), the baseline of the ratios")
    parser.add_argument("--objectives", default="ucb",
                        help="path-value objectives to time on the same poses, the first the "
                             "baseline (e.g. ucb,variance)")
    parser.add_argument("--variant", action="append", default=[],
                        help="[bo] settings of one more planner to time on the same poses, in "
                             "TOML syntax (e.g. 'frontier_in_batch = \"always\"'); repeatable")
    parser.add_argument("--prediction-batch", type=int, action="append", default=[],
                        help="also time the default planner on the same map predicting in "
                             "batches of this many points (e.g. 65536, the default before "
                             "2026-12-16); repeatable")
    args = parser.parse_args()
    try:
        variants = {text: tomllib.loads(text.replace(",", "\n")) for text in args.variant}
    except tomllib.TOMLDecodeError as exc:
        parser.error(f"--variant: {exc}")
    try:
        MapConfig(device=args.device)  # a device that is not there: one line, before any work
    except ConfigError as exc:
        parser.error(str(exc))
    print(f"host: {platform_label(computing_platform())}")

    try:
        scenario = load_scenario(args.scenario)
    except BathyplanError as exc:
        parser.error(str(exc))
    # The planners time the tree on the warm-up's map: the round (the non-myopic default
    # opening, a fixed path with no search) would be the first plan of each.
    config = RunConfig().replace("survey", budget=args.warmup).replace("bo", opening="none")
    online = scenario_map(scenario, MapConfig(device=args.device), seed=0)
    mapper = SurveyMapper(scenario, online, MetricsConfig(interval=1e9, stride=8))
    warmup = run_survey(scenario, LiveSession(scenario.area,
                                              make_planner("lawnmower", scenario, config), online),
                        config, observers=[mapper])
    beams = None if args.no_beams else warmup.beams
    posterior = online.snapshot()
    planner = make_planner("nonmyopic", scenario, config)
    settings = {f"objective {name}": {"objective": name} for name in args.objectives.split(",")}
    settings.update(variants)
    runs = {}
    if args.botorch_qucb:
        with _botorch_classes_in_the_planner():
            runs["BoTorch's qUCB classes"] = _table_two(
                make_planner("nonmyopic", scenario, config), posterior, scenario, args.plans,
                "BoTorch's qUCB classes", beams)
    for label, overrides in settings.items():
        try:
            chosen = make_planner("nonmyopic", scenario, config.replace("bo", **overrides))
        except ConfigError as exc:
            parser.error(f"{label}: {exc}")
        runs[label] = _table_two(chosen, posterior, scenario, args.plans, label, beams)
    for batch in args.prediction_batch:
        label = f"prediction batch {batch}"
        runs[label] = _table_two(make_planner("nonmyopic", scenario, config),
                                 dataclasses.replace(posterior, batch=batch), scenario,
                                 args.plans, label, beams)
    baseline = next(iter(runs))
    base = runs[baseline][0]
    for label, (medians, viewpoints) in list(runs.items())[1:]:
        same = "the same" if viewpoints == runs[baseline][1] else "other"
        # CPU time beside wall time: on a shared machine the wall time also measures the load.
        print(f"    {label}: median t_r {medians['total_s']:.2f} s, "
              f"{medians['total_s'] / base['total_s']:.2f}x the {baseline}'s (CPU time "
              f"{medians['total_cpu_s'] / base['total_cpu_s']:.2f}x; optimise q candidates "
              f"{medians['optimise_q_s'] / base['optimise_q_s']:.2f}x); {same} viewpoints")
    if args.acquisition_evals > 0:
        _acquisition_evaluations(posterior, scenario, args.acquisition_evals)
    if args.slow_steps <= 0:
        return

    # Conditioning: closed form against the slow way on the same data. The map's kernel and
    # inducing points, q reset to the prior; data: real beams of the warm-up plus MBES beams
    # fantasised along one edge. Fast: the closed-form update. Slow: GPyTorch's ELBO maximised
    # over q by Adam, full batch (what retraining a child map does, without the hyperparameters).
    edge = DubinsPath([Pose(150.0, 350.0, 0.5), Pose(200.0, 420.0, 1.2)], 10.0)
    pts = swath_points(posterior, edge, planner.swath, 4.0, 8)
    fantasy, _ = posterior.predict_standardised(pts[:, 0], pts[:, 1])
    rng = np.random.default_rng(2)
    x0, y0, x1, y1 = scenario.area.bounds
    pick = rng.choice(online.num_data, size=args.real_beams, replace=False)
    real_xy = online._x[pick] * online.scale + online.origin
    real_z = (online._z[pick] - online.output_mean) / online.output_scale
    x = np.concatenate([real_xy[:, 0], pts[:, 0]])
    y = np.concatenate([real_xy[:, 1], pts[:, 1]])
    values = np.concatenate([real_z, fantasy])

    # The last iterate, not an average: the slow way is judged on where its optimiser ended.
    slow_map = scenario_map(scenario, MapConfig(dtype="float64", uncertain_inputs=False,
                                                average_decay=0.0, device=args.device), seed=0)
    slow_map.model.load_state_dict(online.model.state_dict())
    slow_map.likelihood.load_state_dict(online.likelihood.state_dict())
    slow_map.model.double()
    slow_map.likelihood.double()
    slow_map.output_mean, slow_map.output_scale = online.output_mean, online.output_scale
    dist = slow_map.model.variational_strategy._variational_distribution
    with torch.no_grad():
        dist.variational_mean.zero_()
        dist.chol_variational_covar.copy_(torch.eye(len(dist.variational_mean),
                                                    dtype=torch.float64))
    prior = slow_map.posterior(torch.float64)
    t0 = time.perf_counter()
    fast = prior.condition(x, y, values)
    fast_s = time.perf_counter() - t0

    for param in (*slow_map.model.hyperparameters(), *slow_map.likelihood.parameters()):
        param.requires_grad_(False)
    slow_map.model.variational_strategy.inducing_points.requires_grad_(False)
    slow_map._size = len(values)
    inputs = torch.as_tensor((np.stack([x, y], 1) - slow_map.origin) / slow_map.scale)
    slow_map._minibatch = lambda: (inputs, torch.as_tensor(values))
    slow_map.optimizer = torch.optim.Adam(slow_map.model.variational_parameters(),
                                          lr=args.slow_lr)
    t0 = time.perf_counter()
    slow_map.train(args.slow_steps)
    slow_s = time.perf_counter() - t0
    slow = slow_map.posterior(torch.float64)
    # The negative ELBO at the slow way's q and at the closed form's q, on the same data: the
    # closed form is the optimum, so its value is the lower.
    with torch.no_grad():
        slow_loss = float(slow_map._loss(*slow_map._minibatch()))
        dist.variational_mean.copy_(fast.mean_v)
        dist.chol_variational_covar.copy_(fast.chol_s)
        fast_loss = float(slow_map._loss(*slow_map._minibatch()))

    gx, gy = np.meshgrid(np.linspace(x0, x1, 60), np.linspace(y0, y1, 75))
    fm, fs = fast.predict(gx, gy)
    sm, ss = slow.predict(gx, gy)
    print(f"conditioning on {len(values)} beams ({len(pts)} fantasised): closed form "
          f"{fast_s * 1e3:.1f} ms, slow way ({args.slow_steps} Adam steps on the ELBO) "
          f"{slow_s:.1f} s ({slow_s / fast_s:,.0f}x); |mean diff| median "
          f"{np.median(np.abs(fm - sm)):.4f} m, max {np.abs(fm - sm).max():.4f} m; "
          f"|sigma diff| median {np.median(np.abs(fs - ss)):.4f} m, max "
          f"{np.abs(fs - ss).max():.4f} m (mean sigma {fs.mean():.4f} m); negative ELBO: slow "
          f"{slow_loss:.5f}, closed form {fast_loss:.5f}")

if __name__ == "__main__":
    main()
