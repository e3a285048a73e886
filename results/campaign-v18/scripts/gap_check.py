"""Does the planner's relief ceiling say which gaps hold the map's error?

At one checkpoint of a finished run (checkpoints, beams.npz and metrics.csv in its folder), the
planner's gaps (planners/endgame.find_gaps on its coverage belief) with, per gap: area, the mean
squared ceiling (the relief-raised relative sigma the planner values an unswept cell at), the
expected squared error that implies (ceiling^2 x prior sigma^2, m^2) and the map's true squared
error there.

    python gap_check.py RUN_DIR --at 4000
"""
import argparse
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt, label
from scipy.stats import spearmanr

from bathyplan.planners.swept import SweptCells
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import _beam_positions, checkpoint_files, load_run_scenario
from bathyplan.survey.mapping import GroundTruthEvaluator, read_metrics

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("--at", type=float, required=True)
args = parser.parse_args()
scenario, config = load_run_scenario(args.run)
metrics = read_metrics(args.run / "metrics.csv")
distance, path = min(checkpoint_files(args.run), key=lambda c: abs(c[0] - args.at))
k = int(np.argmin(np.abs(metrics["distance_m"] - distance)))
beam_xy = _beam_positions(args.run)[:, : int(metrics["beams"][k])]
online_map = make_map(scenario, config)
online_map.load(path)
posterior = online_map.snapshot()
bo = config.bo
swept = SweptCells.for_area(scenario.area, bo.coverage_cell)
swept.add(beam_xy[0], beam_xy[1])
swept = swept.with_slope_ceiling(posterior, relief=True)
inside = ~swept.outside
beams = swept.mask & inside
far = distance_transform_edt(~beams, sampling=swept.cell)
groups, count = label(inside & ~swept.mask & (far >= bo.endgame_gap), structure=np.ones((3, 3)))
evaluator = GroundTruthEvaluator(scenario, config.metrics.stride)
mean, _ = online_map.predict(evaluator.x, evaluator.y)
_, latent = posterior.predict_relative(evaluator.x, evaluator.y)
squared = (mean - evaluator.truth) ** 2
row, col, ok = swept._index(evaluator.x, evaluator.y)
owner = np.zeros(len(squared), int)
owner[ok] = groups[row[ok], col[ok]]
prior = posterior.prior_std * posterior.output_scale
print(f"{args.run} at {distance:.0f} m: rmse {np.sqrt(squared.mean()):.4f} m, {count} gaps, "
      f"prior sigma {prior:.3f} m; gaps hold {squared[owner > 0].sum() / squared.sum():.3f} of "
      f"the squared error on {np.mean(owner > 0):.3f} of the cells")
rows = []
for g in range(1, count + 1):
    cells = groups == g
    area = cells.sum() * swept.cell**2
    if area < 25:
        continue
    c2 = float(np.mean(swept.ceiling[cells] ** 2))
    true = squared[owner == g]
    rows.append((area, c2, area * c2 * prior**2, float(true.mean()), float(true.sum())
                 * (scenario.bathymetry.cell_size * config.metrics.stride) ** 2,
                 float(np.mean(latent[owner == g] ** 2)), float(far[cells].max())))
rows.sort(key=lambda r: -r[4])
print("  area m2 | mean ceiling^2 | expected sq err m2*m2 | true mean sq err m2 | true sq err x area"
      " | map's mean latent sigma^2 (relative) | deepest cell from the beams m")
for r in rows[:15]:
    print(f"  {r[0]:7.0f} | {r[1]:6.2f} | {r[2]:9.1f} | {r[3]:.4f} | {r[4]:9.1f} | {r[5]:.3f} | {r[6]:.1f}")
a = np.array(rows)
if len(a) > 3:
    print(f"  rank correlation with the gap's true squared error: by area {spearmanr(a[:, 0], a[:, 4])[0]:.2f}, "
          f"by expected error {spearmanr(a[:, 2], a[:, 4])[0]:.2f}, by area x the map's latent sigma^2 "
          f"{spearmanr(a[:, 0] * a[:, 5], a[:, 4])[0]:.2f}; of mean error with mean ceiling^2 "
          f"{spearmanr(a[:, 1], a[:, 3])[0]:.2f}, with the map's latent sigma^2 "
          f"{spearmanr(a[:, 5], a[:, 3])[0]:.2f}, with the gap's depth {spearmanr(a[:, 6], a[:, 3])[0]:.2f}"
          f"  ({len(a)} gaps of 25 m2 or more)")
