"""SVGP-UI map benchmark (paper parameters: 250 inducing points, M = 1024).

(a) milliseconds per training step, with uncertain inputs (GPyTorch's ELBO, the default), with
    the map's direct ELBO (``map/elbo.py``, ``[map] training_loss = "direct"``) and with
    deterministic inputs, and this host's float32 rates of the step's two dense kernels (a
    product and a triangular solve), which set what a step can cost here;
(b) prediction time for 10^6 points: ours against GPyTorch's own posterior (baseline), same map,
    and in the device's batches against batches of 65,536 (the default before 2026-12-16);
(c) the whole lawn-mower surveys of sh2007-5ha and sh2007-10ha with the online map, this checkout
    against a baseline commit (``--baseline-ref``, default the map before the depth prior, run
    from a git worktree in the same benchmark): final RMSE, inducing points inside the area,
    sigma contrast (median sigma > 30 m from every beam over median sigma within 2 m, at a third
    of the survey), the least share of cells within 2 sigma over the checkpoints, and wall time
    over simulated time (target <= 0.05), whole and onboard (less the metrics, checkpoints and
    logs);
(d) final RMSE with and without uncertain inputs trained on the same beams of a whole lawn-mower,
    for each navigation profile (dvl-ins, dead-reckoning, usbl), on sh2007-5ha and on the steep
    canyon, with the beams' input sigma beside the lengthscale.

    python benchmarks/bench_map.py [--quick] [--baseline-ref REF] [--scenarios A,B]
        [--seabeds A,B] [--profiles P,Q] [--skip a,b,c]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig, prediction_settings, share_inside
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import GroundTruthEvaluator, scenario_map
from bathyplan.survey.outputs import computing_platform, platform_label
from bathyplan.world.scenarios import load_scenario

BASELINE_REF = "f28a40a"  # the map standardised by its first beams, inducing points unbounded
ROOT = Path(__file__).resolve().parents[1]


def _survey(src: Path, scenario: str, out: Path, device: str = "cpu") -> float:
    """Run ``bathyplan survey`` from the package in ``src``; returns the wall time in s."""
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    device_flag = [] if device == "cpu" else ["--device", device]
    subprocess.run([sys.executable, "-m", "bathyplan.cli.main", "survey", "--scenario", scenario,
                    "--planner", "lawnmower", "--seed", "0", "--out", str(out), *device_flag],
                   env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _survey_row(label: str, scenario: str, out: Path) -> str:
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    world = load_scenario(scenario)
    state = torch.load(out / "map_final.pt", weights_only=True)
    z = state["model"]["variational_strategy.inducing_points"].double().numpy()
    z = z * state["scale"] + np.asarray(state["origin"])
    inside = share_inside(z, world.area.bounds)
    contrast = within = "not recorded"
    if "within_2sigma" in rows[0]:
        third = min(rows, key=lambda r: abs(float(r["distance_m"]) - summary["distance_m"] / 3))
        contrast = f"{float(third['sigma_far_m']) / float(third['sigma_near_m']):.1f}x"
        within = f"{100 * min(float(r['within_2sigma']) for r in rows):.1f} %"
    onboard = ""
    if "onboard_realtime_factor" in summary:  # without the metrics, checkpoints and logs
        onboard = f" (onboard {summary['onboard_realtime_factor']:.3f})"
    return (f"    {label:<9} {scenario:<12} RMSE {float(rows[0]['rmse_m']):.3f} -> "
            f"{float(rows[-1]['rmse_m']):.3f} m | inducing inside {100 * inside:5.1f} % | "
            f"sigma contrast {contrast} | least within 2 sigma {within} | wall/sim "
            f"{summary['wall_time_s'] / summary['duration_s']:.3f}{onboard}")


def _collect(scenario, config):
    result = run_survey(scenario, make_planner("lawnmower", scenario, config), config)
    return {k: np.asarray(v) for k, v in result.beams.as_dict().items()}


def _trained(scenario, beams, config, steps):
    online = scenario_map(scenario, config, seed=0)
    omega = np.stack([beams["omega_xx"], beams["omega_xy"], beams["omega_yy"]], 1)
    online.add_beams(beams["x"], beams["y"], beams["z"], omega)
    online.train(steps)
    return online


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, skip (c)")
    parser.add_argument("--offline-steps", type=int, default=3000)
    parser.add_argument("--baseline-ref", default=BASELINE_REF,
                        help="git commit whose map is the baseline of (c)")
    parser.add_argument("--scenarios", default="sh2007-5ha,sh2007-10ha", help="for (c)")
    parser.add_argument("--seabeds", default="sh2007-5ha,canyon", help="for (d)")
    parser.add_argument("--profiles", default="dvl-ins,dead-reckoning,usbl",
                        help="navigation profiles for (d)")
    parser.add_argument("--skip", default="", help="parts to skip, e.g. 'a,b,c'")
    parser.add_argument("--device", default="cpu", help="torch device of the maps (cpu, cuda)")
    args = parser.parse_args()
    try:
        MapConfig(device=args.device)  # a device that is not there: one line, before any work
    except ConfigError as exc:
        parser.error(str(exc))
    print(f"host: {platform_label(computing_platform())}")
    scenario = load_scenario("sh2007-5ha")
    base = RunConfig()
    budget = base.replace("survey", budget=600.0)
    beams = _collect(scenario, budget)

    skip = set(args.skip.split(","))
    if args.quick:
        skip.add("c")
        args.offline_steps = min(args.offline_steps, 1000)
    if "a" not in skip:
        _part_a(scenario, beams, args.device)
    if "b" not in skip:
        _part_b(scenario, beams, args.quick, args.device)
    if "c" not in skip:
        _part_c(args)
    if "d" not in skip:
        _part_d(args, base)


def _part_a(scenario, beams, device: str) -> None:
    threads = f", {torch.get_num_threads()} torch thread(s)" if device == "cpu" else ""
    print(f"(a) training step, M = 1024, 250 inducing points, on {device}{threads} "
          f"(a survey in a campaign has one: OMP_NUM_THREADS=1)")
    variants = (("uncertain inputs (the default)", {}),
                ("  the direct ELBO", {"training_loss": "direct"}),
                ("deterministic inputs", {"uncertain_inputs": False}))
    maps = [_trained(scenario, beams, MapConfig(device=device, **changes), 20)
            for _, changes in variants]
    times: list[list[float]] = [[] for _ in variants]
    for _ in range(7):  # interleaved, so that the host's drift falls on every variant alike
        for online, spent in zip(maps, times, strict=True):
            t0 = time.perf_counter()
            online.train(40)
            spent.append((time.perf_counter() - t0) / 40 * 1e3)
    medians = [statistics.median(spent) for spent in times]
    for (label, _), median in zip(variants, medians, strict=True):
        print(f"    {label:<30} {median:7.2f} ms/step (median of 7 x 40)")
    print(f"    the direct ELBO (map/elbo.py, [map] training_loss = \"direct\") against "
          f"GPyTorch's (the default): {medians[1] / medians[0]:.2f}x")
    if device == "cpu":
        _host_linear_algebra()


def _host_linear_algebra() -> None:
    """The two dense kernels a training step is made of, on this host, in float32: the
    (1024 x 250) x (250 x 250) product and the (250 x 250) triangular solve against 250 x 1024
    (K_uu's factor against K_uf). A step's milliseconds mean little without them: MKL's solve
    was measured at a fifth of its product's rate on an AMD EPYC (docs/design.md, "What a
    training step costs on this host")."""
    generator = torch.Generator().manual_seed(0)
    a = torch.randn(1024, 250, generator=generator)
    b = torch.randn(250, 250, generator=generator)
    factor = torch.linalg.cholesky(b @ b.mT + 250 * torch.eye(250))
    rhs = torch.randn(250, 1024, generator=generator)
    rates = {}
    for label, work, run in (("product", 1024 * 250 * 250, lambda: a @ b),
                             ("triangular solve", 1024 * 250 * 250 / 2,
                              lambda: torch.linalg.solve_triangular(factor, rhs, upper=False))):
        spent = []
        for _ in range(31):
            t0 = time.perf_counter()
            run()
            spent.append(time.perf_counter() - t0)
        rates[label] = work / statistics.median(spent) / 1e9
    print(f"    this host, float32: product {rates['product']:.1f} GFMA/s, triangular solve "
          f"{rates['triangular solve']:.1f} GFMA/s ({rates['triangular solve'] / rates['product']:.2f}"
          f" of the product's rate)")


def _part_b(scenario, beams, quick: bool, device: str) -> None:
    print(f"(b) prediction of 10^6 points, on {device}")
    online = _trained(scenario, beams, MapConfig(device=device), 200)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = scenario.area.bounds
    px, py = rng.uniform(x0, x1, 10**6), rng.uniform(y0, y1, 10**6)
    t0 = time.perf_counter()
    mean, std = online.predict(px, py)
    ours = time.perf_counter() - t0
    with prediction_settings():
        large = dataclasses.replace(online.posterior(), batch=65_536)
    t0 = time.perf_counter()
    large_mean, large_std = large.predict(px, py)
    large_s = time.perf_counter() - t0
    same = np.array_equal(mean, large_mean) and np.array_equal(std, large_std)
    print(f"    batches of {online.config.prediction_rows():,} points {ours:6.2f} s; of 65,536 "
          f"(before 2026-12-16) {large_s:6.2f} s; ratio {large_s / ours:4.1f}x; "
          f"{'the same' if same else 'DIFFERENT'} bits")
    n_ref = 10**5 if quick else 10**6
    t0 = time.perf_counter()
    for start in range(0, n_ref, 65_536):
        online.predict_gpytorch(px[start:start + 65_536][: n_ref - start],
                                py[start:start + 65_536][: n_ref - start])
    reference = (time.perf_counter() - t0) * 10**6 / n_ref
    print(f"    ours {ours:6.2f} s; GPyTorch posterior (baseline) {reference:6.2f} s; "
          f"ratio {reference / ours:4.1f}x")


def _part_c(args) -> None:
    print(f"(c) whole lawn-mower surveys, this checkout against {args.baseline_ref} "
          f"(one torch thread each)")
    with tempfile.TemporaryDirectory() as tmp:
        worktree = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(worktree),
                        args.baseline_ref], check=True, capture_output=True)
        try:
            for name in args.scenarios.split(","):
                for label, src in (("baseline", worktree / "src"), ("now", ROOT / "src")):
                    out = Path(tmp) / f"{label}-{name}"
                    _survey(src, name, out, args.device)
                    print(_survey_row(label, name, out), flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(worktree)], check=False, capture_output=True)


def _part_d(args, base) -> None:
    print(f"(d) uncertain against deterministic inputs on the same beams (a full lawn-mower), "
          f"{args.offline_steps} steps each, error against the ground truth at the true positions")
    for seabed in args.seabeds.split(","):
        world = load_scenario(seabed)
        evaluator = GroundTruthEvaluator(world, stride=2)
        for profile in args.profiles.split(","):
            config = base.replace("survey", budget=None).replace("navigation", profile=profile)
            beams = _collect(world, config)
            rmse, lengthscale = {}, 0.0
            for ui in (True, False):
                online = _trained(world, beams, MapConfig(uncertain_inputs=ui, device=args.device),
                                  args.offline_steps)
                rmse[ui] = evaluator(online)["rmse_m"]
                lengthscale = online.lengthscale_m if ui else lengthscale
            spread = np.sqrt(0.5 * (beams["omega_xx"] + beams["omega_yy"]))
            print(f"    {seabed:<11} {profile:<15} uncertain {rmse[True]:.4f} m, deterministic "
                  f"{rmse[False]:.4f} m, ratio {rmse[True] / rmse[False]:.3f} | input sigma "
                  f"median {np.median(spread):.2f} m, 95th pct {np.percentile(spread, 95):.2f} m,"
                  f" lengthscale {lengthscale:.1f} m", flush=True)

if __name__ == "__main__":
    main()
