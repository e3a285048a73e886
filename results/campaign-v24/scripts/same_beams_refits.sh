#!/bin/bash
# The same beams, the old step: each run's own beams (runs/campaign-v24, beams.npz) refitted with
# inducing_step = 0 (examples/refit_run.py), so that the only difference is the map's step.
# Run 2026-12-24 00:44-02:13 UTC beside the campaign; done: lm0-lm6 and seed 2's two
# map-seed refits; stopped before lm7 (the rest not run). Compare with same_beams_paired.py DIR.
cd /work/main
export PYTHONPATH=/work/frozen-map/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
R=${OUT:-refits}
mkdir -p "$R"
go() { local run=$1 label=$2; shift 2
  [ -f $R/$label/metrics.csv ] && return
  .venv/bin/python /work/frozen-map/examples/refit_run.py $run --out $R/$label "$@" > $R/$label.log 2>&1
  echo "$label rc=$? $(date +%T)" >> $R/done.txt; }
go runs/campaign-v24/sh2007-5ha/lawnmower/seed002 lm2-step0 --map inducing_step=0
go runs/campaign-v24/sh2007-5ha/lawnmower/seed002 lm2-step0.05-ms1 --map-seed 1
go runs/campaign-v24/sh2007-5ha/lawnmower/seed002 lm2-step0-ms1 --map inducing_step=0 --map-seed 1
for s in 0 1 3 4 5 6 7 8 9; do
  go runs/campaign-v24/sh2007-5ha/lawnmower/seed00$s lm$s-step0 --map inducing_step=0
done
go runs/campaign-v20/canyon/nonmyopic/seed000 can0-step0-ms1 --map-seed 1
go runs/campaign-v20/canyon/nonmyopic/seed000 can0-step0.05-ms1 --map inducing_step=0.05 --map-seed 1
