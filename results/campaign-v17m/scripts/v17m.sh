#!/bin/bash
# campaign-v17m (runs/campaign-v17m-RULE.md): the myopic planner under the default endgame. Resumable.
# The code is a frozen worktree of 30513b4: git worktree add --detach /work/frozen-v17m 30513b4
cd /work/main
export PYTHONPATH=/work/frozen-v17m/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for sc in sh2007-5ha sh2007-10ha; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $sc --planners myopic --seeds 0-9 \
    --out runs/campaign-v17m --workers 2 --no-progress || exit 1
done
