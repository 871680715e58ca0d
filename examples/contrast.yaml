# The paper's contrast: complete against one-step, with retrieve and sender-fixed beside
# them, five seeds, under the reference's waiting rule (a wait worth 0, the last wait valued
# gamma v(X_T)), on the quick preset as it is (docs/fidelity.md lists where it departs from
# the paper and why).
#   python -m sketchsweep launch examples/contrast.yaml
#   python -m sketchsweep analyze results/contrast
# One trial a core: on this project's 2-core machine, beside other work, a complete trial of
# 1200 iterations took 1-2 hours and a one-step trial 18-40 min
# (docs/results/data/contrast/RUNS.md); retrieve and sender-fixed have not been run.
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
