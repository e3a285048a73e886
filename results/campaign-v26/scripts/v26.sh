#!/bin/bash
# campaign-v26 (rule.md). Resumable: run again to continue.
# Frozen worktree: git worktree add --detach /work/frozen-v26 <the commit of rule.md>
# Lawn-mowers linked: sh2007 from campaign-v10, canyon and synthetic from campaign-procedural.
cd /work/main
export PYTHONPATH=/work/frozen-v26/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for job in "sh2007-10ha 0-9" "sh2007-5ha 0-9" "canyon 0-9" "synthetic 0-9"; do
  set -- $job
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $1 --planners nonmyopic --seeds $2 \
    --config results/campaign-v26/scripts/v26.toml --out runs/campaign-v26 --workers 2 --no-progress || exit 1
done
