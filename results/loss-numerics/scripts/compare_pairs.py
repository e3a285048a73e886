"""Pairs of refits that share a map seed, GPyTorch's loss against the direct one: RMSE at five
distances and the least share within 2 sigma.  python compare_pairs.py REFIT_DIR MAPSEED_DIR"""
import csv, os, sys
import numpy as np
def read(p):
    rows = list(csv.DictReader(open(p)))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
refit, mapseed = sys.argv[1], sys.argv[2]
pairs = [("s1 (run's)", f"{refit}/g32-s1/metrics.csv", f"{refit}/d32-s1/metrics.csv")]
for ms in range(11, 17):
    g, d = f"{mapseed}/g32-m{ms}/metrics.csv", f"{mapseed}/d32-m{ms}/metrics.csv"
    if os.path.exists(g) and os.path.exists(d):
        pairs.append((f"m{ms}", g, d))
at = (600, 800, 1000, 1100, 1150)
print("pair        " + "  ".join(f"RMSE@{a} g/d" for a in at) + "   least within g/d")
diffs = {a: [] for a in at}
for name, gp, dp in pairs:
    g, d = read(gp), read(dp)
    cells = []
    for a in at:
        i = np.flatnonzero(np.abs(g["distance_m"] - a) < 1e-6)[0]; j = np.flatnonzero(np.abs(d["distance_m"] - a) < 1e-6)[0]
        cells.append(f"{g['rmse_m'][i]:.3f}/{d['rmse_m'][j]:.3f}"); diffs[a].append(d['rmse_m'][j] - g['rmse_m'][i])
    mg, md = g["distance_m"] <= 1200, d["distance_m"] <= 1200
    print(f"{name:<11} " + "  ".join(f"{c:>14}" for c in cells) + f"   {100*g['within_2sigma'][mg].min():.2f}/{100*d['within_2sigma'][md].min():.2f} %")
for a in at:
    v = np.array(diffs[a]); print(f"direct - gpytorch RMSE at {a} m: mean {v.mean():+.3f}, median {np.median(v):+.3f}, {np.sum(v>0)} of {len(v)} worse")
