"""The run against its refits in four numerics (g32, d32, g64, d64 in REFIT_DIR/{k}-s{SEED}):
share within 2 sigma, RMSE and mean sigma per 100 m.  python compare_numerics.py SEED REFIT_DIR"""
import sys, csv
import numpy as np
def read(p):
    rows = list(csv.DictReader(open(p)))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
seed, folder = sys.argv[1], sys.argv[2]; until = 1600
orig = read(f"/work/main/runs/campaign-v20/sh2007-10ha/nonmyopic/seed00{seed}/metrics.csv")
runs = {"run": orig}
import os
for k in ("g32", "d32", "g64", "d64"):
    p = f"{folder}/{k}-s{seed}/metrics.csv"
    if os.path.exists(p): runs[k] = read(p)
d = orig["distance_m"]; keep = d <= until
print("dist  " + "  ".join(f"{k:>16}" for k in runs))
for i in np.flatnonzero(keep)[::2]:
    cells = []
    for k, r in runs.items():
        j = np.flatnonzero(np.abs(r["distance_m"] - d[i]) < 1e-6)
        cells.append(f"{100*r['within_2sigma'][j[0]]:6.2f}% {r['rmse_m'][j[0]]:.3f} {r['mean_sigma_m'][j[0]]:.3f}" if len(j) else " " * 16)
    print(f"{d[i]:5.0f} " + "  ".join(cells))
for k, r in runs.items():
    m = r["distance_m"] <= until
    w = r["within_2sigma"][m]
    print(k, "least within 2 sigma %.2f %% at %.0f m" % (100 * w.min(), r["distance_m"][m][w.argmin()]))
