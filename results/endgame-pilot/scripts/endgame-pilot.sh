#!/bin/bash
# Pilot of [bo] endgame: the non-myopic planner on the seeds campaign-procedural's extension
# flies with the defaults (7-9, paired), then on synthetic seeds 3 and 6 (chosen: the default
# never reached there or left a corner).
cd /work/main
export PYTHONPATH=/work/frozen-endgame/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
.venv/bin/python -m bathyplan.cli.main campaign --scenarios canyon,synthetic --planners nonmyopic --seeds 7-9 \
  --config runs/endgame/endgame.toml --out runs/endgame-pilot --workers 1 --no-progress
.venv/bin/python -m bathyplan.cli.main campaign --scenarios synthetic --planners nonmyopic --seeds 3,6 \
  --config runs/endgame/endgame.toml --out runs/endgame-pilot-chosen --workers 1 --no-progress
