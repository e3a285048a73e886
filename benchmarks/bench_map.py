"""SVGP-UI map benchmark (paper parameters: 250 inducing points, M = 1024).

(a) milliseconds per training step, with uncertain inputs and, as baseline, deterministic inputs;
(b) prediction time for 10^6 points: ours against GPyTorch's own posterior (baseline), same map;
(c) wall time of the whole lawn-mower survey on sh2007-5ha with the online map at the default
    training rate, divided by its simulated duration (target <= 0.2);
(d) final RMSE with and without uncertain inputs trained on the same beams, at the default drift
    and at 5x the default drift.

    python benchmarks/bench_map.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bathyplan.config import RunConfig
from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.planners.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import GroundTruthEvaluator
from bathyplan.survey.runner import run_to_folder
from bathyplan.world.scenarios import load_scenario


def _collect(scenario, config):
    result = run_survey(scenario, make_planner("lawnmower", scenario, config), config)
    return {k: np.asarray(v) for k, v in result.beams.as_dict().items()}


def _trained(scenario, beams, config, steps):
    online = OnlineMap(scenario.area, config, scenario.bathymetry.elevation_range, seed=0)
    omega = np.stack([beams["omega_xx"], beams["omega_xy"], beams["omega_yy"]], 1)
    online.add_beams(beams["x"], beams["y"], beams["z"], omega)
    online.train(steps)
    return online


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, skip (c)")
    parser.add_argument("--offline-steps", type=int, default=3000)
    args = parser.parse_args()
    scenario = load_scenario("sh2007-5ha")
    base = RunConfig()
    budget = base.replace("survey", budget=600.0)
    beams = _collect(scenario, budget)

    print("(a) training step, M = 1024, 250 inducing points")
    for label, ui in (("uncertain inputs", True), ("deterministic (baseline)", False)):
        online = _trained(scenario, beams, MapConfig(uncertain_inputs=ui), 20)
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            online.train(40)
            times.append((time.perf_counter() - t0) / 40 * 1e3)
        print(f"    {label:<26} {statistics.median(times):7.2f} ms/step (median of 5 x 40)")

    print("(b) prediction of 10^6 points")
    online = _trained(scenario, beams, MapConfig(), 200)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = scenario.area.bounds
    px, py = rng.uniform(x0, x1, 10**6), rng.uniform(y0, y1, 10**6)
    t0 = time.perf_counter()
    online.predict(px, py)
    ours = time.perf_counter() - t0
    n_ref = 10**5 if args.quick else 10**6
    t0 = time.perf_counter()
    for start in range(0, n_ref, 65_536):
        online.predict_gpytorch(px[start:start + 65_536][: n_ref - start],
                                py[start:start + 65_536][: n_ref - start])
    reference = (time.perf_counter() - t0) * 10**6 / n_ref
    print(f"    ours {ours:6.2f} s; GPyTorch posterior (baseline) {reference:6.2f} s; "
          f"ratio {reference / ours:4.1f}x")

    if not args.quick:
        print("(c) whole lawn-mower survey of sh2007-5ha with the online map")
        with tempfile.TemporaryDirectory() as tmp:
            info = run_to_folder(scenario, "lawnmower", base, Path(tmp) / "run", figures=False)
        print(f"    wall {info['wall_time_s']:.0f} s / simulated {info['duration_s']:.0f} s = "
              f"{info['realtime_factor']:.3f} (target <= 0.2) at "
              f"{base.map.steps_per_second:g} steps/s; RMSE {info['rmse0_m']:.3f} -> "
              f"{info['rmse_final_m']:.3f} m, coverage {100 * info['coverage']:.2f} %")

    print(f"(d) final RMSE on the same beams, {args.offline_steps} steps each")
    evaluator = GroundTruthEvaluator(scenario, stride=2)
    full = base.replace("survey", budget=None)
    for factor in (1.0, 5.0):
        config = full.replace("navigation", **vars(base.navigation.scaled(factor)))
        beams = _collect(scenario, config)
        rmse = {}
        for ui in (True, False):
            online = _trained(scenario, beams, MapConfig(uncertain_inputs=ui), args.offline_steps)
            rmse[ui] = evaluator(online)[0]
        print(f"    drift x{factor:g}: uncertain inputs {rmse[True]:.4f} m, deterministic "
              f"{rmse[False]:.4f} m (ratio {rmse[True] / rmse[False]:.3f})")


if __name__ == "__main__":
    main()
