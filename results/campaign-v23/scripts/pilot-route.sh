#!/bin/bash
# pilot-route (runs/pilot-route-PURPOSE.md). Resumable: run again to continue.
# Frozen worktree: git worktree add --detach /work/frozen-route 7a75bd5
cd /work/main
export PYTHONPATH=/work/frozen-route/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for seed in 9 0 1; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios sh2007-10ha --planners nonmyopic \
    --seeds $seed-$seed --config runs/pilot-route.toml --out runs/pilot-route --workers 1 --no-progress || exit 1
done
