"""Paired by seed on the same beams: campaign-v24's sh2007-5ha lawn-mowers (inducing_step 0.05)
against their refits with the old step (same_beams_refits.sh): whole-area and swept RMSE.

    python same_beams_paired.py REFIT_DIR
"""
import csv, os, sys, numpy as np
from scipy import stats
rows=[]
for s in range(10):
    r=f'{sys.argv[1]}/lm{s}-step0/metrics.csv'
    if not os.path.exists(r): continue
    a={round(float(x['distance_m'])):x for x in csv.DictReader(open(r))}
    b={round(float(x['distance_m'])):x for x in csv.DictReader(open(f'results/campaign-v24/sh2007-5ha/lawnmower/seed{s:03d}/metrics.csv'))}
    rows.append((s,a,b))
print(len(rows),'seeds', [s for s,_,_ in rows])
ds=sorted(rows[0][1])
def ci(x):
    t=stats.t.ppf(0.975,len(x)-1)*x.std(ddof=1)/np.sqrt(len(x)); return x.mean(),x.mean()-t,x.mean()+t
for d in ds[4::4]+[ds[-1]]:
    for k in ('rmse_m','rmse_swept_m'):
        x=np.array([float(b[d][k])-float(a[d][k]) for _,a,b in rows])
        m,lo,hi=ci(x); base=np.mean([float(a[d][k]) for _,a,b in rows])
        print(f'{d:5d} {k:13s} old {base:.4f} new-old {m:+.4f} [{lo:+.4f},{hi:+.4f}] lower {int((x<0).sum())}/{len(x)}', end='  ')
    print()
