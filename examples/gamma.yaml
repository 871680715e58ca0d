# The discount's effect (the paper's complete95 and cumulative95 beside gamma = 0.85).
name: gamma
storage: results
settings: [complete, cumulative]
seeds: [0, 1, 2]
gammas: [0.85, 0.95]
preset: quick
dataset: emoji40
resources: {cpu: 1, gpu: 0}
max_failures: 1
