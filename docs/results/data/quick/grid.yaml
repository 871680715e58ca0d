# The quick start: the paper's contrast on the bundled emoji40 data, on a laptop (2 cores:
# one trial a core). complete learns to choose with fewer strokes as it learns; one-step,
# which must decide after a single stroke, drifts into waiting and fails.
#   python -m sketchsweep launch examples/quick.yaml --dry-run
#   python -m sketchsweep launch examples/quick.yaml
#   python -m sketchsweep analyze results/quick
# Relaunching the same file resumes: finished trials are kept, the others continue.
name: quick
storage: results            # a folder (relative to where you launch) or s3://bucket/prefix
settings: [complete, one-step]
seeds: [0]
gammas: [0.85]
preset: quick               # trainables/config.py PRESETS: 64 px canvas, EfficientNet-Lite0
dataset: emoji40
overrides: {iterations: 1000} # the preset's first 1000 of 1200 iterations (same schedule)
resources: {cpu: 1, gpu: 0} # per trial; torch threads follow cpu
max_failures: 1
