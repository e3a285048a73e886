#!/bin/bash
# campaign-v20 (runs/campaign-v20-RULE.md). Resumable: run again to continue.
# Frozen worktree of 3623998 (the pilot's): git worktree add --detach /work/frozen-pilot 3623998
# Seeds 0-3 (sh2007) and 0-4 (canyon, synthetic) are the pilot's runs, copied in.
cd /work/main
export PYTHONPATH=/work/frozen-pilot/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for job in "sh2007-10ha 0-9" "sh2007-5ha 0-9" "canyon 0-9" "synthetic 0-9"; do
  set -- $job
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $1 --planners nonmyopic --seeds $2 \
    --config runs/pilot-opening.toml --out runs/campaign-v20 --workers 2 --no-progress || exit 1
done
