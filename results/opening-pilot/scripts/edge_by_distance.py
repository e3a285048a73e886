"""Half way through a run: the mean squared error and the map's mean sigma^2 by distance to the
nearest beam, in the 10 m strip along the area's edge and inside it.

    python edge_by_distance.py RUN [RUN ...]
"""
import sys
from pathlib import Path

import numpy as np

from edge_split import at_checkpoint

for run in map(Path, sys.argv[1:]):
    d, ev, edge, dist, mean, std = at_checkpoint(run, 0.5)
    sq = (mean - ev.truth) ** 2
    print(run.parent.parent.name, run.name, f"@{d:.0f} m")
    for lo, hi in ((1, 5), (5, 10), (10, 20), (20, 1e9)):
        for name, sel in (("edge<10m", edge < 10), ("interior", edge >= 10)):
            s = sel & (dist >= lo) & (dist < hi)
            if s.sum() < 20: continue
            print(f"   beams {lo:>3}-{hi:<5.0f} {name}: cells {s.mean():6.1%}  mse {sq[s].mean():.4f}  mean sigma^2 {np.mean(std[s]**2):.4f}  ratio {sq[s].mean() / np.mean(std[s]**2):.2f}")
