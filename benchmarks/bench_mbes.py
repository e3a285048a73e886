"""MBES simulation throughput in beams per wall-clock second.

Measures, on sh2007 along the sh2007-5ha lawn-mower's first lines:

- ``vectorised``: :meth:`bathyplan.world.sonar.Multibeam.ping` on chunks of 10 s of pings;
- ``survey loop``: the same plus drift, storage and coverage (``run_survey`` with a budget);
- ``baseline``: a straightforward per-beam reference (march each ray in 5 cm steps with scalar
  bilinear look-ups), measured in the same run on a few pings.

Prints medians over repeats and the ratios against the sonar's real-time rate (1,280 beams/s) and
against the baseline. Target: vectorised >= 100x real time.

    python benchmarks/bench_mbes.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from bathyplan.config import RunConfig
from bathyplan.planners.base import PlanningContext
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.survey.outputs import computing_platform, platform_label
from bathyplan.world.navigation import DriftSimulator
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import Multibeam, starboard

REALTIME = 64 * 20  # beams per second of the paper's MBES


def reference_ping(bathy, pose, sonar_z, angles, step=0.05):
    """Per-beam scalar ray march: the obvious implementation the vectorised one replaces."""
    hits = 0
    side = starboard(np.array(pose[2]))
    for angle in angles:
        r = 0.0
        while r < 80.0:
            r += step
            off = r * math.sin(angle)
            x, y = pose[0] + off * side[0], pose[1] + off * side[1]
            if sonar_z - r * math.cos(angle) <= float(bathy.sample(x, y)):
                hits += 1
                break
    return hits


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    print(f"host: {platform_label(computing_platform())}")

    scenario = load_scenario("sh2007-5ha")
    config = RunConfig()
    planner = make_planner("lawnmower", scenario, config)
    first = planner.plan(PlanningContext(scenario.start, scenario.area, 0.0, 0.0, math.inf))
    ds = config.vehicle.speed / config.sonar.ping_rate
    poses = first.path.sample(np.arange(0.0, first.path.length, ds))
    rng = np.random.default_rng(0)
    nav_all = DriftSimulator(config.navigation, config.vehicle.speed, rng).propagate(
        poses, 1 / config.sonar.ping_rate)
    sonar = Multibeam(config.sonar, scenario.bathymetry, config.vehicle.depth)
    chunk = 200

    rates = []
    for _ in range(args.repeats):
        beams, t0 = 0, time.perf_counter()
        for start in range(0, len(poses), chunk):
            part = type(nav_all)(nav_all.estimated[start:start + chunk],
                                 nav_all.true[start:start + chunk],
                                 nav_all.covariance[start:start + chunk])
            beams += len(sonar.ping(part, rng))
        rates.append(beams / (time.perf_counter() - t0))
    vectorised = statistics.median(rates)

    loop_rates = []
    for _ in range(max(3, args.repeats // 2)):
        cfg = config.replace("survey", budget=500.0)
        result = run_survey(scenario, make_planner("lawnmower", scenario, cfg), cfg)
        loop_rates.append(len(result.beams) / result.wall_time)
    loop = statistics.median(loop_rates)

    base_rates = []
    for k in range(3):
        pose = nav_all.true[100 + 50 * k]
        t0 = time.perf_counter()
        hits = reference_ping(scenario.bathymetry, pose, sonar.sonar_z, sonar.angles)
        base_rates.append(hits / (time.perf_counter() - t0))
    baseline = statistics.median(base_rates)

    print(f"{'measure':<28}{'beams/s (median)':>18}{'x real time':>14}{'x baseline':>13}")
    for name, rate in (("vectorised ping", vectorised), ("survey loop (all parts)", loop),
                       ("baseline per-beam march", baseline)):
        print(f"{name:<28}{rate:>18,.0f}{rate / REALTIME:>14.1f}{rate / baseline:>13.1f}")
    verdict = "meets" if vectorised >= 100 * REALTIME else "MISSES"
    print(f"target >= 100x real time ({100 * REALTIME:,} beams/s): {verdict}")


if __name__ == "__main__":
    main()
