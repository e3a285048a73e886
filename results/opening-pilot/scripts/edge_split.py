"""Where a run's error lies against the area's edge, half way and at the end: the share of the
squared error in the 10 m strip along the edge, and how much of the strip and of the interior
is unswept (1 m or more from every beam). Reads a full run folder (checkpoints, beams.npz).

    python edge_split.py RUN [RUN ...]
"""
import sys
from pathlib import Path

import numpy as np

from bathyplan.registry import make_map
from bathyplan.survey.evaluate import _beam_positions, checkpoint_files, load_run_scenario
from bathyplan.survey.mapping import BeamDistance, GroundTruthEvaluator, read_metrics


def at_checkpoint(run, share):
    """The run's checkpoint nearest ``share`` of its length: (distance m, evaluator, each cell's
    distance to the area's edge, to the nearest beam so far, the map's mean and sigma there)."""
    sc, cfg = load_run_scenario(run)
    ev = GroundTruthEvaluator(sc, 2)
    x0, y0, x1, y1 = sc.area.bounds
    edge = np.minimum.reduce([ev.x - x0, x1 - ev.x, ev.y - y0, y1 - ev.y])
    met = read_metrics(run / "metrics.csv")
    cps = checkpoint_files(run)
    d, path = min(cps, key=lambda c: abs(c[0] - share * cps[-1][0]))
    k = int(np.argmin(np.abs(met["distance_m"] - d)))
    bd = BeamDistance(sc)
    bd.add(*_beam_positions(run)[:, : int(met["beams"][k])])
    m = make_map(sc, cfg)
    m.load(path)
    mean, std = m.predict(ev.x, ev.y)
    return d, ev, edge, bd(ev.x, ev.y), mean, std


if __name__ == "__main__":
    for run in map(Path, sys.argv[1:]):
        out = [run.parent.parent.name + "/" + run.name]
        for frac in (0.5, 1.0):
            d, ev, edge, dist, mean, _ = at_checkpoint(run, frac)
            far = dist >= 1.0
            sq = (mean - ev.truth) ** 2
            band = edge < 10
            out.append(f"@{d:.0f} m rmse {np.sqrt(sq.mean()):.3f}: edge band {band.mean():.1%} of cells, "
                       f"{sq[band].sum() / sq.sum():.1%} of sq err, unswept {far[band].mean():.1%} (interior {far[~band].mean():.1%}); "
                       f"gaps' error in the band {sq[band & far].sum() / max(sq[far].sum(), 1e-12):.1%}")
        print(" | ".join(out), flush=True)
