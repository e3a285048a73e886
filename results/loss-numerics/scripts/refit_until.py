"""examples/refit_run.py's refit, stopped after UNTIL metres: a run's beams in its batches, each
followed by its training steps, into a map with other [map] settings, scored at the run's
checkpoints (OUT/metrics.csv) (results/loss-numerics/README.md).

    MAP_SEED=11 python refit_until.py RUN UNTIL OUT [KEY=VALUE ...]   (KEY=VALUE: TOML values)

MAP_SEED (default the run's seed) seeds the map's initial state, minibatches and input draws."""
import dataclasses, sys, tomllib
from pathlib import Path
import numpy as np, torch
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.live import LiveSession
from bathyplan.survey.loop import ChunkEvent
from bathyplan.survey.mapping import SurveyMapper, read_metrics, write_metrics
from bathyplan.survey.outputs import read_recorded_beams
from bathyplan.world.sonar import Beams
torch.set_num_threads(1)
run_dir, until, out = Path(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3])
overrides = {k: tomllib.loads(f"v = {v}")["v"] for k, v in (a.split("=", 1) for a in sys.argv[4:])}
scenario, config = load_run_scenario(run_dir)
config = dataclasses.replace(config, map=dataclasses.replace(config.map, **overrides))
import os
online_map = make_map(scenario, config, seed=int(os.environ.get("MAP_SEED", config.survey.seed)))
session = LiveSession(scenario.area, planner=None, online_map=online_map)
mapper = SurveyMapper(scenario, online_map, config.metrics)
original = read_metrics(run_dir / "metrics.csv")
beams = read_recorded_beams(run_dir)
dt = 1.0 / config.sonar.ping_rate
ds = config.vehicle.speed * dt
first = 0
for pings, last, duration in beams.chunks:
    x, y, z, omega = (a[first:last] for a in (beams.x, beams.y, beams.z, beams.omega))
    session.add_beams(x, y, z, omega)
    distance = pings * ds
    if distance > until:
        break
    k = int(np.argmin(np.abs(original["distance_m"] - distance)))
    coverage = float(original["coverage"][k]) if abs(original["distance_m"][k] - distance) < 1e-2 else float("nan")
    event = ChunkEvent(Beams(x=x, y=y, z=z, omega=omega, true_xy=np.empty((0, 2)), pings=np.empty(0, np.int64)),
                       pings * dt, distance, duration, coverage, pings, last)
    first = last
    mapper.before_training(event)
    session.train_for(duration)
    mapper(event)
out.mkdir(parents=True, exist_ok=True)
write_metrics(mapper.table(), out / "metrics.csv")
torch.save(online_map.state_dict(), out / "map.pt")
print("events", online_map.events)
