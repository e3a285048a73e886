"""Planner time on a finished run's own plans: its poses, maps and beams, no training.

    python benchmarks/replan_run.py RUN [--plans 12] [--variant 'batch_siblings = false'] ...

For each of ``--plans`` of the run's full-tree plans (evenly spread over the survey), the map
is the run's checkpoint at or before the plan's distance (``[metrics] save_checkpoints``, on in
campaigns), the coverage belief the run's beams up to the plan, and the start the plan's.
There the non-myopic planner with the run's own settings, then one with each ``--variant``
(``[bo]`` settings in TOML syntax), plans in turn, with the round already flown and no
deadline. It prints each planner's median t_r (wall and CPU, from the plan records, as the
campaign report takes them), its qUCB evaluations, and the ratios to the first planner.

Why not ``bench_planner.py``: its poses after a lawn-mower warm-up cost about half a survey's
plans (``results/idle-replay``). Why not ``examples/replay_run.py``: it repeats a run's plans
exactly, but trains the map all the way and plans with one setting. Here each plan is
another draw from the pose (a fresh planner), so compare planners within one
run of this script, not with the run's recorded times. Not in ``make bench``: it needs a run.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tomllib
from pathlib import Path

import numpy as np
import torch

from bathyplan.errors import BathyplanError
from bathyplan.map.svgp import OnlineMap
from bathyplan.registry import make_map, make_planner
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.live import LiveSession
from bathyplan.survey.outputs import read_plans, read_recorded_beams
from bathyplan.world.sonar import BeamStore
from bathyplan.world.vehicle import Pose


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished non-myopic run's folder")
    parser.add_argument("--plans", type=int, default=12)
    parser.add_argument("--variant", action="append", default=[],
                        help="[bo] settings of one more planner, in TOML syntax; repeatable")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        times = replan(args.run, args.plans, args.variant)
    except (BathyplanError, OSError, KeyError, tomllib.TOMLDecodeError) as exc:
        print(f"error: cannot re-plan {args.run}: {exc}", file=sys.stderr)
        return 2
    labels = ["the run's settings", *(" ".join(v.split()) for v in args.variant)]
    base = None
    for label, rows in zip(labels, times, strict=True):
        wall, cpu, evals = (statistics.median(r[k] for r in rows) for k in range(3))
        base = base or (wall, cpu)
        print(f"{label:<40} median t_r {wall:.3f} s (CPU {cpu:.3f} s), {evals:.0f} qUCB "
              f"evaluations; {wall / base[0]:.2f} x wall, {cpu / base[1]:.2f} x CPU")
    return 0


def replan(run: Path, plans: int, variants: list[str]) -> list[list[tuple[float, float, int]]]:
    """Per planner, per pose: (t_r, CPU t_r, qUCB evaluations) from the plan records."""
    scenario, config = load_run_scenario(run)
    # The round is flown first or never; these plans come after it.
    configs = [config.replace("bo", opening="none")]
    configs += [configs[0].replace("bo", **tomllib.loads(v)) for v in variants]
    recorded = [p for p in read_plans(run / "plans.jsonl") if p.get("outcome") == "full tree"]
    if not recorded:
        raise BathyplanError(f"{run}: no full-tree plans to re-plan")
    beams = read_recorded_beams(run)
    pings_per_metre = config.sonar.ping_rate / config.vehicle.speed
    budget = math.inf if config.survey.budget is None else config.survey.budget
    times: list[list[tuple[float, float, int]]] = [[] for _ in configs]
    pick = np.unique(np.linspace(0, len(recorded) - 1, min(plans, len(recorded))).round())
    for k in pick.astype(int):
        plan = recorded[k]
        distance = plan["distance"]
        pings = round(distance * pings_per_metre)
        count = next((b for p, b, _ in beams.chunks if p >= pings), len(beams.x))
        online = make_map(scenario, config, seed=config.survey.seed)
        if not isinstance(online, OnlineMap):
            raise BathyplanError(f"{run}: its map is not the built-in SVGP-UI map")
        # The checkpoint holds all a prediction needs; the beams are the coverage belief's.
        online.load(run / "checkpoints" / f"map_{math.floor(distance / 50.0) * 50.0:08.1f}m.pt")
        seen = BeamStore()
        seen.extend(beams.x[:count], beams.y[:count], beams.z[:count], beams.omega[:count])
        for j, planner_config in enumerate(configs):
            session = LiveSession(scenario.area, make_planner("nonmyopic", scenario,
                                                              planner_config), online)
            session.beams = seen
            session.plans = plan["index"]
            record = session.next_path(Pose(*plan["start"]), distance=distance,
                                       time_s=plan["time"],
                                       remaining_budget=budget - distance).record
            timing = record["timing"]
            times[j].append((timing["total_s"], timing["total_cpu_s"],
                             record.get("optimiser", {}).get("evaluations", 0)))
            print(f"  {distance:7.1f} m, planner {j}: {record['outcome']}, t_r "
                  f"{timing['total_s']:.3f} s (CPU {timing['total_cpu_s']:.3f} s)", flush=True)
    return times


if __name__ == "__main__":
    raise SystemExit(main())
