#!/bin/bash
# pilot-opening (runs/pilot-opening-PURPOSE.md). Resumable: run again to continue.
cd /work/main
export PYTHONPATH=/work/frozen-pilot/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for job in "synthetic 0-4" "canyon 0-4" "sh2007-10ha 0-3" "sh2007-5ha 0-3"; do
  set -- $job
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $1 --planners nonmyopic --seeds $2 \
    --config runs/pilot-opening.toml --out runs/pilot-opening --workers 2 --no-progress || exit 1
done
