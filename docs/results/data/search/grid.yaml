# The contrast's race as a search: the levers the 60-iteration probes of docs/experiments/
# tried by hand (the receiver's lr, the sender's lr, the wait logit's bias, the batch), drawn
# at random and run as complete's probes were, 60 iterations on seeds 0-2, validation every 10.
# ASHA stops a trial whose validation accuracy at iteration 20 is not in the best third of
# those seen there (the race into waiting is decided by iterations 25-100), so most of the
# budget goes to the points that escape it.
#   python -m sketchsweep launch examples/search.yaml --dry-run    # its 36 trials
#   python -m sketchsweep launch examples/search.yaml
#   python -m sketchsweep analyze results/search     # a point's seeds as one setting
# Sized for this project's 2 cores, one trial a core (docs/experiments/search.md): a complete
# iteration takes 4-6.5 s at batch 64 and about half at 32, so a full trial (60 iterations and
# its test games at 0 and 60) about 7 min, one stopped at 20 about 3: 36 trials in about 2
# hours, beside the sender's pretraining (4 min, or none once it is cached).
name: search
storage: results
settings: [complete]
seeds: [0, 1, 2]
gammas: [0.85]
preset: quick
dataset: emoji40
overrides: {iterations: 60, val_every: 10}
resources: {cpu: 1, gpu: 0}
max_failures: 1
search:
  space:
    lr: {loguniform: [1.0e-4, 1.0e-3]}           # quick: 3e-4; the probes tried 5e-4 to 1e-3
    sender_lr: {loguniform: [3.0e-6, 1.0e-4]}    # quick: 1e-5; the probes tried 1e-5 and 3e-5
    wait_bias: {uniform: [-4.0, 0.0]}            # waiting-rule.md tried -2 and -4
    batch_size: {choice: [32, 64]}               # quick: 64; the probes tried 32 and 64
  num_samples: 12       # points, each run on seeds 0, 1 and 2
  algorithm: random     # or optuna / hyperopt: pip install -e ".[optuna]" / ".[hyperopt]"
  scheduler: asha
  metric: val_acc
  mode: max
  grace_period: 20      # ASHA's rungs: iterations 20 and 60
  reduction_factor: 3
  seed: 0
