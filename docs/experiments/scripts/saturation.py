"""How saturated the receiver's first-step policy is: at init, and in probe checkpoints.

    python docs/experiments/scripts/saturation.py [PROBE_DIR ...]

For a fresh quick-preset trial with raw and with scaled logits, then for each probe folder
(``sketchsweep trial --out DIR``, its newest checkpoint), plays 256 greedy seen games and
prints the mean of the first step's largest probability, the share of games where it is
above 0.99 (a policy whose gradient has all but vanished), and the mean pi_R(wait).
docs/results.md quotes it.
"""

from __future__ import annotations

import glob
import json
import sys

import torch
from trainables.trainable import Trial

from trainables.config import make_config
from trainables.results.storage import latest_checkpoint

ROWS = ("sender_norm", "backbone_input", "scale_logits", "backbone")


def stats(trial: Trial, label: str) -> None:
    batch = trial.random_batch("seen", 256, torch.Generator().manual_seed(123))
    p = trial.play(batch).probs[:, 0]  # first step, [B, M + 1]
    top = p.max(1).values
    print(f"{label}: largest first-step probability {top.mean():.3f} on average, above 0.99 "
          f"in {(top > 0.99).float().mean():.3f} of the games; pi_R(wait) {p[:, -1].mean():.3f}")


def main(folders: list[str]) -> None:
    torch.set_num_threads(1)
    for name, sets in (("raw logits [ref]", {}), ("scale_logits: true", {"scale_logits": True})):
        stats(Trial(make_config("quick", setting="complete", **sets)), f"init, {name}")
    for folder in folders:
        flat = json.load(open(glob.glob(f"{folder}/configs/*.json")[0]))
        over = {k: flat[k] for k in ROWS if k in flat}
        cfg = make_config("quick", setting=flat["setting"], seed=flat["seed"], **over)
        trial = Trial(cfg)
        trial.load_bytes(latest_checkpoint(folder, cfg.name))
        stats(trial, f"{folder} at {trial.iteration}")


if __name__ == "__main__":
    main(sys.argv[1:])
