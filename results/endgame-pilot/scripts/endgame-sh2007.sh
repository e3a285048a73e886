#!/bin/bash
# [bo] endgame on sh2007-5ha, seeds 0-3 (non-myopic), paired with campaign-v10's runs of the
# same seeds (valid only where the plans before the first endgame plan are v10's, checked after).
cd /work/main
export PYTHONPATH=/work/frozen-endgame/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
.venv/bin/python -m bathyplan.cli.main campaign --scenarios sh2007-5ha --planners nonmyopic --seeds 0-3 \
  --config runs/endgame/endgame.toml --out runs/endgame-sh2007 --workers 1 --no-progress
