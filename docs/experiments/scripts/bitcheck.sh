#!/bin/bash
# usage: bitcheck.sh CODE_DIR OUT_DIR: two fixed-seed 12-iteration trials (complete, retrieve) of the code in CODE_DIR
# (a git worktree at the commit to check), each with its own fresh sender cache; compare two OUT_DIRs with bitcmp.py
cd $1
export PYTHONPATH=$1 SKETCHSWEEP_CACHE=$2/cache OMP_NUM_THREADS=1
PY=${PYTHON:-python}
for S in complete retrieve; do
$PY -m sketchsweep trial --setting $S --seed 3 --gamma 0.85 --preset quick --iterations 12 \
  --set pretrain_iterations=20 --set val_every=4 --set test_every=6 --set flush_every=4 --set val_batches=1 --set batch_size=16 --out $2/grid
done
