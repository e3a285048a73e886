"""Where the refits of campaign-v20's sh2007-10ha seed 1 (examples/refit_run.py ...
--until 1200 --save-map) err: RMSE,
share within 2 sigma and mean sigma against its beams up to 1,150 m, the RMS error and share
of the squared error by distance to the nearest beam, and the mean of the cells 50 m or more
from every beam against the chart's centre (and the truth's).

    [OPTIMUM=1] python where_error.py MAPDIR...   (each MAPDIR holds the refit's map.pt)

OPTIMUM=1 first sets q(u) to its ELBO optimum on those beams (OnlineMap.set_variational_optimum)."""
import sys
from pathlib import Path
import numpy as np, torch
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, mean_elevation
from bathyplan.survey.outputs import read_recorded_beams
torch.set_num_threads(1)
run = Path("runs/campaign-v20/sh2007-10ha/nonmyopic/seed001")
scenario, config = load_run_scenario(run)
beams = read_recorded_beams(run)
ds = config.vehicle.speed / config.sonar.ping_rate
last = [l for p, l, d in beams.chunks if p * ds <= 1150.0][-1]
bd = BeamDistance(scenario); bd.add(beams.x[:last], beams.y[:last])
ev = GroundTruthEvaluator(scenario, stride=4)
dist = bd(ev.x, ev.y)
bands = [(0, 5), (5, 20), (20, 50), (50, 100), (100, np.inf)]
print("map            RMSE   " + "  ".join(f"rmse {a}-{b}m (share)" for a, b in bands) + "  far(>50m) mean-centre, truth-centre")
import os
OPT = os.environ.get("OPTIMUM") == "1"
for folder in sys.argv[1:]:
    m = make_map(scenario, config, seed=0)
    m.load(Path(folder) / "map.pt")
    if OPT:
        m.add_beams(beams.x[:last], beams.y[:last], beams.z[:last], beams.omega[:last])
        m.set_variational_optimum()
    mean = mean_elevation(m, ev.x, ev.y)
    err2 = (mean - ev.truth) ** 2
    cells = []
    for a, b in bands:
        k = (dist >= a) & (dist < b)
        cells.append(f"{np.sqrt(err2[k].mean()):.3f} ({err2[k].sum() / err2.sum():.2f})")
    far = dist >= 50
    score = ev(m, bd)
    print(f"{Path(folder).name:<12} {np.sqrt(err2.mean()):.3f} w2s {100*score['within_2sigma']:.2f}% ms {score['mean_sigma_m']:.3f} " + "  ".join(f"{c:>22}" for c in cells)
          + f"  {np.mean(mean[far] - m.output_mean):+.3f}, {np.mean(ev.truth[far] - m.output_mean):+.3f}  (cells {far.mean():.2f})")
