#!/bin/bash
# campaign-v22m (rule.md). Resumable: run again to continue.
# Frozen worktree: git worktree add --detach /work/frozen-v22m e0adf5b
# Lawn-mowers linked from campaign-v6 (as campaign-v17m).
cd /work/main
export PYTHONPATH=/work/frozen-v22m/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for scenario in sh2007-5ha sh2007-10ha; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $scenario --planners myopic --seeds 0-9 \
    --config runs/v22m.toml --out runs/campaign-v22m --workers 2 --no-progress || exit 1
done
