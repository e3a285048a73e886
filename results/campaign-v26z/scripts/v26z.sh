#!/bin/bash
# campaign-v26z (rule.md): campaign-v26's default flown again on a second host, for its times.
# Resumable: run again to continue. Frozen worktree of the commit that holds rule.md's code:
#   git worktree add --detach /work/frozen-v26z 49b82a4
# Non-myopic runs go to runs/campaign-v26z (campaign-v10's lawn-mowers linked as the level, as
# in campaign-v26); the lawn-mowers flown again go to runs/campaign-v26z-lawnmower.
cd /work/main
export PYTHONPATH=/work/frozen-v26z/src BATHYPLAN_DATA=/work/shared/bathy OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for job in "sh2007-10ha nonmyopic campaign-v26z" "sh2007-5ha nonmyopic campaign-v26z" \
           "sh2007-10ha lawnmower campaign-v26z-lawnmower" "sh2007-5ha lawnmower campaign-v26z-lawnmower"; do
  set -- $job
  .venv/bin/python -m bathyplan.cli.main campaign --scenarios $1 --planners $2 --seeds 0-9 \
    --out runs/$3 --workers 2 --no-progress || exit 1
  if [ $3 = campaign-v26z ] && [ ! -e runs/campaign-v26z/$1/lawnmower ]; then  # the level, for the report
    ln -s ../../../results/campaign-v10/$1/lawnmower runs/campaign-v26z/$1/lawnmower
  fi
done
