#!/bin/bash
# campaign-v19 (runs/campaign-v19-RULE.md). Resumable: run again to continue.
# The code is a frozen worktree of 44952d4: git worktree add --detach /work/frozen-v19 44952d4
cd /work/main
export PYTHONPATH=/work/frozen-v19/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for sc in sh2007-10ha sh2007-5ha; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $sc --planners nonmyopic --seeds 0-9 \
    --config runs/v19.toml --out runs/campaign-v19 --workers 2 --no-progress || exit 1
done
