# Every setting once on the bundled emoji40 data, sized for a laptop (2 cores: ~minutes a trial).
#   python -m sketchsweep launch examples/quick.yaml --dry-run
#   python -m sketchsweep launch examples/quick.yaml
# Relaunching the same file resumes: finished trials are kept, the others continue.
name: quick
storage: results            # a folder (relative to where you launch) or s3://bucket/prefix
settings: [complete, max-step, sender-fixed, one-step, retrieve, cumulative]
seeds: [0]
gammas: [0.85]
preset: quick               # trainables/config.py PRESETS: 64 px canvas, EfficientNet-Lite0
dataset: emoji40
overrides: {}               # any flat TrialConfig field, e.g. {iterations: 3000}
resources: {cpu: 1, gpu: 0} # per trial; torch threads follow cpu
max_failures: 1
