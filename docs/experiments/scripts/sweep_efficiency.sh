#!/bin/bash
# Sweep efficiency (issue 6): two quick trials (seeds 0 and 1 of SETTING, default complete)
# launched together on two cores, against the same two one after the other with `sketchsweep trial`.
# Usage: [SETTING=complete] bash docs/experiments/scripts/sweep_efficiency.sh [WORKDIR]   (default: ./sweep_efficiency)
# Prints the wall clocks and the ratio; /usr/bin/time -v logs (peak RSS) land in WORKDIR.
set -euo pipefail
work=${1:-sweep_efficiency}
setting=${SETTING:-complete}
mkdir -p "$work"
cd "$work"
cat > pair.yaml <<YAML
name: pair
storage: results
settings: [$setting]
seeds: [0, 1]
gammas: [0.85]
preset: quick
dataset: emoji40
resources: {cpu: 1, gpu: 0}
max_failures: 1
YAML
python -m sketchsweep pretrain-sender > pretrain.log 2>&1   # the cache, outside the timings
t0=$(date +%s)
/usr/bin/time -v python -m sketchsweep launch pair.yaml > launch.log 2> launch.time
t1=$(date +%s)
for s in 0 1; do
  /usr/bin/time -v python -m sketchsweep trial --setting "$setting" --seed $s --gamma 0.85 \
    --out results/seq_s$s > trial_s$s.log 2> trial_s$s.time
done
t2=$(date +%s)
python - "$t0" "$t1" "$t2" <<'PY'
import sys
t0, t1, t2 = map(int, sys.argv[1:])
print(f"together {t1 - t0} s, one after the other {t2 - t1} s, ratio {(t1 - t0) / (t2 - t1):.3f}")
PY
grep -H "Maximum resident" launch.time trial_s*.time
