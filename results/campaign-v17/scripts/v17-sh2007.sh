#!/bin/bash
# campaign-v17's sh2007 part (runs/campaign-v17-RULE.md): 5 ha first, then 10 ha. Resumable.
cd /work/main
while kill -0 15664 2>/dev/null; do sleep 30; done
export PYTHONPATH=/work/frozen-v17/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for sc in sh2007-5ha sh2007-10ha; do
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $sc --planners nonmyopic --seeds 0-9 \
    --config runs/v17.toml --out runs/campaign-v17-sh2007 --workers 2 --no-progress || exit 1
done
