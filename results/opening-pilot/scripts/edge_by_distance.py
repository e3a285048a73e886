"""Half way through a run: the mean squared error and the map's mean sigma^2 by distance to the
nearest beam, in the 10 m strip along the area's edge and inside it.

    python edge_by_distance.py RUN [RUN ...]
"""
import sys, numpy as np
from pathlib import Path
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import checkpoint_files, load_run_scenario, _beam_positions
from bathyplan.survey.mapping import GroundTruthEvaluator, BeamDistance, read_metrics
for run in map(Path, sys.argv[1:]):
    sc, cfg = load_run_scenario(run)
    ev = GroundTruthEvaluator(sc, 2)
    x0, y0, x1, y1 = sc.area.bounds
    edge = np.minimum.reduce([ev.x - x0, x1 - ev.x, ev.y - y0, y1 - ev.y])
    met = read_metrics(run / "metrics.csv")
    cps = checkpoint_files(run); xy = _beam_positions(run)
    d, path = min(cps, key=lambda c: abs(c[0] - 0.5 * cps[-1][0]))
    k = int(np.argmin(np.abs(met["distance_m"] - d)))
    bd = BeamDistance(sc); bd.add(*xy[:, : int(met["beams"][k])])
    dist = bd(ev.x, ev.y)
    m = make_map(sc, cfg); m.load(path)
    mean, std = m.predict(ev.x, ev.y)
    sq = (mean - ev.truth) ** 2
    print(run.parent.parent.name, run.name, f"@{d:.0f} m")
    for lo, hi in ((1, 5), (5, 10), (10, 20), (20, 1e9)):
        for name, sel in (("edge<10m", edge < 10), ("interior", edge >= 10)):
            s = sel & (dist >= lo) & (dist < hi)
            if s.sum() < 20: continue
            print(f"   beams {lo:>3}-{hi:<5.0f} {name}: cells {s.mean():6.1%}  mse {sq[s].mean():.4f}  mean sigma^2 {np.mean(std[s]**2):.4f}  ratio {sq[s].mean() / np.mean(std[s]**2):.2f}")
