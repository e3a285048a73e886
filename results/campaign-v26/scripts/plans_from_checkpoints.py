"""Plan again at a finished run's own plan poses, on its map checkpoints (no training).

    python plans_from_checkpoints.py RUN [--plans 8] [--variant 'toml'] [--profile OUT.prof]
"""
import argparse, cProfile, json, math, statistics, sys, time, tomllib
from pathlib import Path
import numpy as np, torch
torch.set_num_threads(1)
from bathyplan.registry import make_map, make_planner
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.live import LiveSession
from bathyplan.survey.outputs import read_plans, read_recorded_beams
from bathyplan.world.vehicle import Pose
import dataclasses

p = argparse.ArgumentParser(); p.add_argument("run", type=Path); p.add_argument("--plans", type=int, default=8)
p.add_argument("--variant", default=""); p.add_argument("--profile")
a = p.parse_args()
scenario, config = load_run_scenario(a.run)
if a.variant:
    config = dataclasses.replace(config, bo=dataclasses.replace(config.bo, **tomllib.loads(a.variant)))
beams = read_recorded_beams(a.run)
plans = [r for r in read_plans(a.run / "plans.jsonl") if r["outcome"] == "full tree"]
pick = np.linspace(0, len(plans) - 1, min(a.plans, len(plans))).round().astype(int)
ds = config.vehicle.speed / config.sonar.ping_rate
times, cpus = [], []
prof = cProfile.Profile() if a.profile else None
for k in pick:
    r = plans[k]
    d = r["distance"]
    online = make_map(scenario, config, seed=config.survey.seed)
    ck = math.floor(d / 50.0) * 50.0
    pings = round(d / ds)
    count = next(b for pg, b, _ in beams.chunks if pg >= pings) if pings else 0
    planner = make_planner("nonmyopic", scenario, config)
    planner._opening_inset = None  # the round was flown before these plans
    session = LiveSession(scenario.area, planner, online)
    session.plans = r["index"]
    session.add_beams(beams.x[:count], beams.y[:count], beams.z[:count], beams.omega[:count])
    online.load(a.run / "checkpoints" / f"map_{ck:08.1f}m.pt")
    start = Pose(*r["start"])
    t0, c0 = time.perf_counter(), time.process_time()
    if prof: prof.enable()
    nxt = session.next_path(start, distance=d, time_s=r["time"], remaining_budget=config.survey.budget - d)
    if prof: prof.disable()
    times.append(time.perf_counter() - t0); cpus.append(time.process_time() - c0)
    rec = nxt.record
    print(f"plan at {d:7.1f} m (checkpoint {ck:.0f}): {rec['outcome']}, {times[-1]:.3f} s (CPU {cpus[-1]:.3f}), optimise_q {rec['timing'].get('optimise_q_s')}, evals {rec.get('optimiser', {}).get('evaluations')} layers {rec.get('layers')}; recorded {r['timing']['total_cpu_s']} CPU", flush=True)
print(f"median t_r {statistics.median(times):.3f} s, CPU {statistics.median(cpus):.3f} s")
if prof: prof.dump_stats(a.profile)
