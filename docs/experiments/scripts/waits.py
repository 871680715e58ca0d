"""What a wait is worth to the receiver, checkpoint by checkpoint (issue "contrast").

    python docs/experiments/scripts/waits.py DIR [DIR ...] [--every N] [--games 256]

For each trial folder (``sketchsweep trial --out DIR``) and each checkpoint it kept (a trial
keeps its newest two; ``--every N`` takes every N-th, and always the newest), plays 256 seen
games greedily with v_phi and prints, at the first step, the mean of:

- ``wait``: pi_R(wait);
- ``choice``: what a choice is worth under the receiver's own image probabilities,
  sum_i p_i / (1 - p_wait) * (+1 if i is the target else -1);
- ``v1``: v_phi(X_1), the value the actor's advantage subtracts;
- ``wait_value``: what the surrogate credits a wait with, gamma v_phi(X_2) (in one-step X_2
  is the extra step drawn only for this bootstrap, a state v_phi is never fitted on);
- ``wait_wins``: the share of games where ``wait_value`` exceeds ``choice``.

docs/results.md ("What a wait is worth") quotes it.
"""

from __future__ import annotations

import argparse
import glob
import json

import torch
from trainables.trainable import Trial

from trainables.config import from_flat
from trainables.game import Play, rollout
from trainables.results import columns
from trainables.results.storage import join, latest_checkpoint, list_files, resolve


def trial_of(folder: str) -> Trial:
    """The trial stored in ``folder`` (its one config), untrained: load a checkpoint into it."""
    return Trial(from_flat(json.load(open(glob.glob(f"{folder}/configs/*.json")[0]))))


def checkpoints(folder: str, name: str) -> list[int]:
    """The iterations of ``name``'s checkpoints in the trial folder ``folder``."""
    fs, root = resolve(folder)
    names = list_files(fs, join(root, "checkpoints", name))
    return sorted(int(m["it"]) for n in names if (m := columns.CHECKPOINT_FILE.match(n)))


@torch.no_grad()
def worth(trial: Trial, games: int) -> dict[str, float]:
    cfg = trial.cfg
    batch = trial.random_batch("seen", games, torch.Generator().manual_seed(123))
    play = Play(cfg.steps, early_decision=cfg.rules.early_decision, with_values=True,
                bootstrap_last=True, record_all=True)
    trial.agents.eval()
    try:
        ro = rollout(trial.agents, batch, play, timeout_reward=cfg.game.timeout_reward)
    finally:
        trial.agents.train()
    p = ro.probs[:, 0]  # [B, M + 1]
    images = p[:, :-1] / p[:, :-1].sum(1, keepdim=True)
    sign = -torch.ones_like(images)
    sign[torch.arange(len(sign)), ro.target] = 1.0
    choice = (images * sign).sum(1)
    wait_value = cfg.game.gamma * ro.next_values[:, 0]
    return {
        "wait": p[:, -1].mean().item(),
        "choice": choice.mean().item(),
        "v1": ro.values[:, 0].mean().item(),
        "wait_value": wait_value.mean().item(),
        "wait_wins": (wait_value > choice).float().mean().item(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--every", type=int, default=1, help="every N-th checkpoint")
    ap.add_argument("--games", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("| trial | iteration | pi_R(wait) | a choice is worth | v(X_1) | gamma v(X_2) | "
          "games where the wait is worth more |")
    print("|---|---|---|---|---|---|---|")
    for folder in args.folders:
        trial = trial_of(folder)
        found = checkpoints(folder, trial.cfg.name)
        picked = sorted(set(found[:: args.every] + found[-1:]))
        for it in picked:
            trial.load_bytes(latest_checkpoint(folder, trial.cfg.name, before=it + 1))
            w = worth(trial, args.games)
            print(f"| {folder.rstrip('/').split('/')[-1]} | {it} | {w['wait']:.2f} | "
                  f"{w['choice']:+.2f} | {w['v1']:+.2f} | {w['wait_value']:+.2f} | "
                  f"{w['wait_wins']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
