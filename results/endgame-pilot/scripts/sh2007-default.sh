#!/bin/bash
# After the endgame's sh2007-5ha seed 1 finishes, stop that campaign (seeds 2-3 left for later)
# and fly the default non-myopic planner on seeds 0-1 with the same code on this host: the pairs.
cd /work/main
while [ ! -f runs/endgame-sh2007/sh2007-5ha/nonmyopic/seed001/summary.json ]; do sleep 20; done
pkill -f "endgame-sh2007.sh"; pkill -f "out runs/endgame-sh2007"
export PYTHONPATH=/work/frozen-endgame/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
.venv/bin/python -m bathyplan.cli.main campaign --scenarios sh2007-5ha --planners nonmyopic --seeds 0-1 \
  --out runs/default-sh2007 --workers 1 --no-progress
