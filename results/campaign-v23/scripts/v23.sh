#!/bin/bash
# campaign-v23 (rule.md). Resumable: run again to continue.
# Frozen worktree: git worktree add --detach /work/frozen-route 7a75bd5
# Lawn-mowers linked as campaign-v20's (sh2007: campaign-v10; canyon, synthetic: campaign-procedural).
cd /work/main
export PYTHONPATH=/work/frozen-route/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for scenario in sh2007-10ha sh2007-5ha canyon synthetic; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $scenario --planners nonmyopic --seeds 0-9 \
    --config results/campaign-v23/scripts/v23.toml --out runs/campaign-v23 --workers 2 --no-progress || exit 1
done
