#!/bin/bash
# campaign-v18 (runs/campaign-v18-RULE.md). Resumable: run again to continue.
# The code is a frozen worktree of 795ba46: git worktree add --detach /work/frozen-v18 795ba46
cd /work/main
export PYTHONPATH=/work/frozen-v18/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for sc in sh2007-10ha sh2007-5ha canyon,synthetic; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $sc --planners nonmyopic --seeds 0-9 \
    --config runs/v18.toml --out runs/campaign-v18 --workers 2 --no-progress || exit 1
done
