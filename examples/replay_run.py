"""Replay a finished run through the live planning API, as a vehicle's software would drive it.

    python examples/replay_run.py RUNS/sh2007-5ha-nonmyopic [--out replayed.jsonl]

The run's beams (``beams.npz``) and estimated poses (``trajectory_estimated.csv``) are fed to a
:class:`bathyplan.survey.live.LiveSession` in the batches the survey recorded (``chunks.csv``),
the map is trained for each batch's duration, and the next path is asked for wherever the
survey asked for one, starting where the previous path ends. Each plan is printed as it comes.
In the ``fixed`` clock the replayed plans equal the survey's (timings aside): the script exits
with status 1, naming the first difference, if they do not. The wall clock's plans depend on
this computer's speed, so such a run is replayed but not compared.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from bathyplan.errors import BathyplanError
from bathyplan.registry import make_map, make_planner
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.live import LiveSession, fixed_clock_deadline
from bathyplan.survey.outputs import read_plans, read_recorded_beams


def replay(run_dir: Path) -> tuple[list[dict], list[dict]]:
    """(the survey's plan records, the replayed ones)."""
    scenario, config = load_run_scenario(run_dir)
    planner_name = tomllib.loads((run_dir / "config.toml").read_text())["planner"]["name"]
    planner = make_planner(planner_name, scenario, config)
    online_map = make_map(scenario, config, seed=config.survey.seed) \
        if (run_dir / "metrics.csv").exists() else None
    session = LiveSession(scenario.area, planner, online_map)

    beams = read_recorded_beams(run_dir)
    poses = np.loadtxt(run_dir / "trajectory_estimated.csv", delimiter=",", skiprows=1,
                       usecols=(0, 2, 3, 4), ndmin=2)
    recorded = read_plans(run_dir / "plans.jsonl")

    dt = 1.0 / config.sonar.ping_rate
    ds = config.vehicle.speed * dt
    budget = math.inf if config.survey.budget is None else config.survey.budget
    state = {"start": scenario.start, "pose": 0}
    replayed: list[dict] = []

    def plans_due(pings: int) -> None:
        """Ask for every plan the survey asked for at this distance, in order."""
        while len(replayed) < len(recorded) and \
                abs(recorded[len(replayed)]["distance"] - pings * ds) < 1e-3:
            available = recorded[len(replayed)]["time_available_s"]
            deadline = fixed_clock_deadline(math.inf if available is None else available,
                                            config.survey.fixed_plan_time)
            nxt = session.next_path(state["start"], deadline, distance=pings * ds,
                                    time_s=pings * dt, remaining_budget=budget - pings * ds)
            if nxt is None:
                return
            record = nxt.record
            replayed.append(record)
            end = nxt.poses[-1]
            print(f"plan {len(replayed) - 1:3d} at {pings * ds:7.1f} m: {record.get('outcome')}"
                  f" -> ({end[0]:.1f}, {end[1]:.1f}), {nxt.path.length:.0f} m,"
                  f" {len(nxt.poses)} poses")
            state["start"] = nxt.path.end

    plans_due(0)
    first = 0
    for pings, last, duration in beams.chunks:
        session.add_beams(beams.x[first:last], beams.y[first:last], beams.z[first:last],
                          beams.omega[first:last])
        first = last
        while state["pose"] < len(poses) and poses[state["pose"], 0] <= pings * dt + 1e-9:
            session.add_pose(*poses[state["pose"]])
            state["pose"] += 1
        session.train_for(duration)
        plans_due(pings)
    return recorded, replayed


def first_difference(recorded: list[dict], replayed: list[dict]) -> str | None:
    """Where the replay's decisions differ from the survey's (timings aside), or ``None``."""
    if len(recorded) != len(replayed):
        return f"{len(replayed)} plans replayed, {len(recorded)} recorded"
    for k, (old, new) in enumerate(zip(recorded, replayed, strict=True)):
        for key, value in new.items():
            if key != "timing" and old.get(key) != value:
                return f"plan {k}: {key} = {value!r}, recorded {old.get(key)!r}"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, help="write the replayed plan records (JSON lines)")
    args = parser.parse_args(argv)
    try:
        recorded, replayed = replay(args.run_dir)
    except (BathyplanError, OSError, KeyError) as exc:
        print(f"error: cannot replay {args.run_dir}: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in replayed))
    clock = tomllib.loads((args.run_dir / "config.toml").read_text())["survey"]["clock"]
    if clock != "fixed":
        print(f"{len(replayed)} plans replayed ({clock} clock: not compared)")
        return 0
    difference = first_difference(recorded, replayed)
    if difference is not None:
        print(f"the replay differs from the survey: {difference}", file=sys.stderr)
        return 1
    print(f"{len(replayed)} plans replayed, identical to the survey's")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
