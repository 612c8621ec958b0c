#!/bin/bash
cd /work/wt/detector
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
E=/work/main/.venv/bin/egrap
( $E dataset --out data/western_digital --devices western_digital --seeds 0-5 --per-state 2 --augmented 1 > logs/gen_wd.log 2>&1
  $E dataset --out data/unseen --seeds 100-101 --augmented 0 > logs/gen_unseen.log 2>&1 ) &
( $E dataset --out data/samsung --devices samsung --seeds 0-5 --per-state 2 --augmented 1 > logs/gen_sam.log 2>&1
  $E dataset --out data/seagate --devices seagate --seeds 0-5 --per-state 2 --augmented 1 > logs/gen_sea.log 2>&1 ) &
wait
echo done > logs/gen.done
