#!/bin/bash
# campaign-v17 (runs/campaign-v17-RULE.md). Resumable: run again to continue.
cd /work/main
export PYTHONPATH=/work/frozen-v17/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
PY=.venv/bin/python
$PY -m bathyplan.cli.main campaign --scenarios canyon,synthetic --planners nonmyopic --seeds 0-9 \
  --config runs/v17.toml --out runs/campaign-v17 --workers 2 --no-progress || exit 1
[ -e runs/campaign-v17.stop-after-procedural ] && exit 0
$PY -m bathyplan.cli.main campaign --scenarios sh2007-5ha,sh2007-10ha --planners nonmyopic --seeds 0-9 \
  --config runs/v17.toml --out runs/campaign-v17-sh2007 --workers 2 --no-progress
