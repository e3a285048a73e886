"""Where a run's error lies against the area's edge, half way and at the end: the share of the
squared error in the 10 m strip along the edge, and how much of the strip and of the interior
is unswept (1 m or more from every beam). Reads a full run folder (checkpoints, beams.npz).

    python edge_split.py RUN [RUN ...]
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
    cps = checkpoint_files(run)
    xy = _beam_positions(run)
    out = [run.parent.parent.name + "/" + run.name]
    for frac in (0.5, 1.0):
        d, path = min(cps, key=lambda c: abs(c[0] - frac * cps[-1][0]))
        k = int(np.argmin(np.abs(met["distance_m"] - d)))
        bd = BeamDistance(sc); bd.add(*xy[:, : int(met["beams"][k])])
        far = bd(ev.x, ev.y) >= 1.0
        m = make_map(sc, cfg); m.load(path)
        mean, _ = m.predict(ev.x, ev.y)
        sq = (mean - ev.truth) ** 2
        band = edge < 10
        out.append(f"@{d:.0f} m rmse {np.sqrt(sq.mean()):.3f}: edge band {band.mean():.1%} of cells, "
                   f"{sq[band].sum() / sq.sum():.1%} of sq err, unswept {far[band].mean():.1%} (interior {far[~band].mean():.1%}); "
                   f"gaps' error in the band {sq[band & far].sum() / max(sq[far].sum(), 1e-12):.1%}")
    print(" | ".join(out), flush=True)
