#!/bin/bash
# Resume campaign-v17's sh2007 part (results/campaign-v17/rule.md): the finished runs are skipped.
# The code is a frozen worktree of 51c704f: git worktree add --detach /work/frozen-v17 51c704f
cd /work/main
export PYTHONPATH=/work/frozen-v17/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for sc in sh2007-5ha sh2007-10ha; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $sc --planners nonmyopic --seeds 0-9 \
    --config runs/v17.toml --out runs/campaign-v17-sh2007 --workers 2 --no-progress || exit 1
done
