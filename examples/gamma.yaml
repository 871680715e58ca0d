# The discount's effect (the paper's complete95 and cumulative95 beside gamma = 0.85).
# 12 trials, one a core; on this project's 2-core machine, two side by side, complete takes
# 1 h 5 min-1 h 30 min and cumulative 15-60 min (15-40 at gamma 0.95, where every seed run
# chooses after one stroke): docs/results/data/table1/RUNS.md. Every trial of it has run but
# complete's seed 2 at 0.95 (complete at 0.85 in the five-seed contrast): docs/results.md,
# section "Table 1".
name: gamma
storage: results
settings: [complete, cumulative]
seeds: [0, 1, 2]
gammas: [0.85, 0.95]
preset: quick
dataset: emoji40
resources: {cpu: 1, gpu: 0}
max_failures: 1
