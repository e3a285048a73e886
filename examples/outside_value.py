"""How much of each flown edge's value came from seabed outside the survey area?
(docs/design.md, "Seabed outside the area")

    python examples/outside_value.py RUN

For each plan of a finished non-myopic or myopic run folder (``plans.jsonl``, ``beams.npz``,
``checkpoints/``), the edge that was flown (from the plan's start to its viewpoint at its
arrival heading) is valued on the map checkpoint at or before the plan, with the coverage
belief of the beams recorded by then, once as the planner valued it and once with the seabed
outside the area worth nothing. The share of the value that came from outside is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from bathyplan.errors import BathyplanError
from bathyplan.planners.swept import SweptCells
from bathyplan.planners.value import path_values
from bathyplan.registry import make_map, make_planner
from bathyplan.survey.evaluate import checkpoint_files, load_run_scenario
from bathyplan.survey.mapping import read_metrics
from bathyplan.world.vehicle import DubinsPath, Pose


def outside_shares(run: Path) -> list[tuple[float, float]]:
    """(distance of the plan, share of its edge's value from outside the area) per plan."""
    scenario, config = load_run_scenario(run)
    planner_name = json.loads((run / "plans.jsonl").read_text().splitlines()[0])["planner"]
    planner = make_planner(planner_name, scenario, config)
    online = make_map(scenario, config, seed=config.survey.seed)
    with np.load(run / "beams.npz") as beams:
        bx, by = beams["x"], beams["y"]
    metrics = read_metrics(run / "metrics.csv")
    checkpoints = checkpoint_files(run)
    inside_only = dataclasses.replace(planner.value_settings, value_outside_area=False)
    shares = []
    for line in (run / "plans.jsonl").read_text().splitlines()[1:]:
        plan = json.loads(line)
        distance, path_file = max((c for c in checkpoints if c[0] <= plan["distance"]),
                                  key=lambda c: c[0])
        online.load(path_file)
        posterior = online.snapshot()
        k = int(np.argmin(np.abs(metrics["distance_m"] - distance)))
        swept = SweptCells.for_area(scenario.area, planner.config.coverage_cell)
        swept.add(bx[:int(metrics["beams"][k])], by[:int(metrics["beams"][k])])
        edge = DubinsPath([Pose(*plan["start"]), Pose(*plan["viewpoint"], plan["heading"])],
                          planner.turning_radius)
        values = [path_values(posterior, [edge], planner.swath, settings, allowed=scenario.area,
                              swept=swept).value[0]
                  for settings in (planner.value_settings, inside_only)]
        shares.append((plan["distance"], 1.0 - values[1] / values[0]))
    return shares


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    args = parser.parse_args()
    try:
        shares = outside_shares(args.run)
    except (BathyplanError, OSError, KeyError, ValueError) as exc:
        print(f"error: {args.run}: {exc}", file=sys.stderr)
        return 2
    for distance, share in shares:
        print(f"plan at {distance:7.0f} m: {100 * share:5.1f} % of its edge's value from outside")
    values = np.array([s for _, s in shares])
    print(f"{len(values)} plans: median {100 * np.median(values):.1f} %, "
          f"{int((values > 0.05).sum())} over 5 %, most {100 * values.max():.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
