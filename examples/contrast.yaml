# The paper's contrast: complete against one-step, with retrieve and sender-fixed beside
# them, five seeds, under the reference's waiting rule (a wait worth 0, the last wait valued
# gamma v(X_T)), on the quick preset as it is (docs/fidelity.md lists where it departs from
# the paper and why).
#   python -m sketchsweep launch examples/contrast.yaml
#   python -m sketchsweep analyze results/contrast
# One trial a core: on this project's 2-core machine, a complete trial of 1200 iterations took
# 1 h 30-1 h 38 three on the two cores and a one-step trial 15-21 min
# (docs/results/data/receiver-decay/RUNS.md: its complete and one-step trials, run one at a
# time by `sketchsweep trial` under this preset, are docs/results.md's five-seed contrast);
# of its retrieve and sender-fixed trials, seeds 0-2 of each have run (31-60 min each:
# docs/results/data/table1/RUNS.md).
name: contrast
storage: results
settings: [complete, one-step, retrieve, sender-fixed]
seeds: [0, 1, 2, 3, 4]
gammas: [0.85]
preset: quick
dataset: emoji40
overrides: {}
resources: {cpu: 1, gpu: 0}
max_failures: 1
