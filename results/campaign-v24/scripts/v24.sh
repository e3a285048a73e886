#!/bin/bash
# campaign-v24 (rule.md). Resumable: run again to continue.
# Frozen worktree: git worktree add --detach /work/frozen-map 4441b20
cd /work/main
export PYTHONPATH=/work/frozen-map/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
# The order as amended at 22:57 UTC (rule.md): each scenario's lawn-mower, then its non-myopic runs.
while pgrep -f "campaign --scenarios sh2007-5ha --planners lawnmower" > /dev/null; do sleep 20; done
for job in "lawnmower sh2007-5ha" "nonmyopic sh2007-5ha" "lawnmower sh2007-10ha" "nonmyopic sh2007-10ha" \
           "lawnmower canyon" "nonmyopic canyon" "lawnmower synthetic" "nonmyopic synthetic" \
           "myopic sh2007-5ha" "myopic sh2007-10ha"; do
  set -- $job
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $2 --planners $1 --seeds 0-9 \
    --config results/campaign-v24/scripts/v24.toml --out runs/campaign-v24 --workers 2 --no-progress || exit 1
done
