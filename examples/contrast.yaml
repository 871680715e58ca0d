# The paper's contrast (issue "contrast"): complete against one-step, with retrieve and
# sender-fixed beside them, five seeds, under the reference's rules (the quick preset keeps
# its waiting rule: a wait worth 0, the last wait valued gamma v(X_T)).
#   python -m sketchsweep launch examples/contrast.yaml
#   python -m sketchsweep analyze results/contrast
# On this project's 2-core machine: 20 trials, two at a time; not run yet (issue "contrast"
# first chooses the preset: docs/results.md, "The contrast's levers").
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
