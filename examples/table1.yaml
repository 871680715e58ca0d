# The paper's Table 1 on the bundled data: every setting, three seeds, the quick preset.
# 18 trials, one a core; on this project's 2-core machine, two trials side by side, a trial
# takes 1 h 5 min-1 h 30 min (complete), 1-1.5 h (max-step), 36-60 min (sender-fixed), 31-39
# min (retrieve), 22-60 min (cumulative: 22 when it chooses after one stroke, 52-60 when it
# waits) and 15-21 min (one-step): docs/results/data/receiver-decay/RUNS.md and
# docs/results/data/table1/RUNS.md. Run it in parts by stopping (Ctrl-C) and relaunching,
# which resumes.
#   python -m sketchsweep launch examples/table1.yaml
#   python -m sketchsweep analyze results/table1
name: table1
storage: results
settings: [complete, max-step, sender-fixed, one-step, retrieve, cumulative]
seeds: [0, 1, 2]
gammas: [0.85]
preset: quick
dataset: emoji40
overrides: {}
resources: {cpu: 1, gpu: 0}
max_failures: 1
