# The paper's contrast (issue "contrast"): complete against one-step, with retrieve and
# sender-fixed beside them, five seeds, under the reference's rules (the quick preset keeps
# its waiting rule: a wait worth 0, the last wait valued gamma v(X_T)), with the candidate
# rows of docs/results.md, "The contrast's grid, session 12": one stroke per sender step,
# batch 64, the GroupNorm sender, ImageNet-normalised input and scaled logits, a sender lr of
# 1e-5, and the reference's 48 lr decays compressed into 700 iterations (decay_every 8).
#   python -m sketchsweep launch examples/contrast.yaml
#   python -m sketchsweep analyze results/contrast
# On this project's 2-core machine (one trial a core) a complete trial took 56-69 min, a
# one-step trial 12-27, partly beside the test suite (retrieve and sender-fixed not timed
# with these rows). Under these rows one-step waits and fails on every seed run, while
# complete escapes the race with the paper's rise and fall of steps; in 700 iterations only
# its fast seeds come near 0.80 on the seen games (docs/results.md). The rows become the
# quick preset's once a configuration meets the issue's done-when.
name: contrast
storage: results
settings: [complete, one-step, retrieve, sender-fixed]
seeds: [0, 1, 2, 3, 4]
gammas: [0.85]
preset: quick
dataset: emoji40
overrides:
  strokes_per_step: 1
  batch_size: 64
  sender_norm: group
  backbone_input: imagenet
  scale_logits: true
  sender_lr: 1.0e-5
  iterations: 700
  decay_every: 8
resources: {cpu: 1, gpu: 0}
max_failures: 1
