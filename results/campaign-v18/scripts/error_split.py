"""Where a run's map error lies, checkpoint by checkpoint: on swept seabed (cells within 1 m of
a beam) or in the gaps (farther). Reads a finished run folder's checkpoints, beams.npz and
metrics.csv (not an archived one: the archive drops them).

    python error_split.py RUN_DIR [--every-m 250] [--level 0.1598]
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bathyplan.registry import make_map
from bathyplan.survey.evaluate import _beam_positions, checkpoint_files, load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, read_metrics

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("--every-m", type=float, default=250.0)
parser.add_argument("--level", type=float, default=float("nan"))
parser.add_argument("--half-of", type=float, default=None,
                    help="only the checkpoints nearest half this length (m) and at the level")
args = parser.parse_args()
scenario, config = load_run_scenario(args.run)
metrics = read_metrics(args.run / "metrics.csv")
beam_xy = _beam_positions(args.run)
evaluator = GroundTruthEvaluator(scenario, config.metrics.stride)
online_map = make_map(scenario, config)
seen = BeamDistance(scenario)
added, rows, next_m = 0, [], 0.0
checkpoints = checkpoint_files(args.run)
reach = next((d for d, r in zip(metrics["distance_m"], metrics["rmse_m"]) if r <= args.level),
             None)
wanted = None
if args.half_of is not None:
    half = min(checkpoints, key=lambda c: abs(c[0] - args.half_of / 2))[0]
    wanted = {half, reach}
for distance, path in checkpoints:
    if wanted is not None:
        if distance not in wanted:
            continue
    elif distance < next_m - 1e-6 and distance != reach and path != checkpoints[-1][1]:
        continue
    if distance >= next_m - 1e-6:
        next_m += args.every_m
    k = int(np.argmin(np.abs(metrics["distance_m"] - distance)))
    count = int(metrics["beams"][k])
    if count == 0:
        continue
    seen.add(*beam_xy[:, added:count])
    added = max(added, count)
    online_map.load(path)
    near = seen(evaluator.x, evaluator.y)
    mean, _ = online_map.predict(evaluator.x, evaluator.y)
    squared = (mean - evaluator.truth) ** 2
    swept = near < 1.0
    rows.append({
        "distance_m": distance, "rmse_m": float(np.sqrt(squared.mean())),
        "swept_share": float(swept.mean()),
        "rmse_swept_m": float(np.sqrt(squared[swept].mean())),
        "rmse_gaps_m": float(np.sqrt(squared[~swept].mean())) if (~swept).any() else None,
        "gap_squared_error_share": float(squared[~swept].sum() / squared.sum()),
        "reached": bool(distance == reach),
    })
    r = rows[-1]
    print(f"{distance:7.0f} m  rmse {r['rmse_m']:.4f}  swept {r['swept_share']:.3f} "
          f"(rmse {r['rmse_swept_m']:.4f})  gaps rmse {r['rmse_gaps_m'] or float('nan'):.4f} "
          f"holding {r['gap_squared_error_share']:.3f} of the squared error"
          + ("  <- reaches the level" if r["reached"] else ""), file=sys.stderr)
json.dump(rows, sys.stdout, indent=1)
