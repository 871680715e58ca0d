"""How well a receiver *could* read the fixed pretrained sender's canvases
(docs/experiments/ceilings.md holds what it found).

Before any game is played: the pretrained sender draws every image's line drawing for T
steps, greedy and without noise; for each k = 1..T a fresh receiver of the configured kind
(bias-free K/Q on f_R, the preset's logit scale, dropout and lr) learns by cross-entropy to
pick the target among the M context images from the canvas after k steps, on random seen
games as training draws them. Its accuracy on the fixed seen and unseen-instance test games
after each budget of updates says whether later steps carry information (the table rises
with k) and how fast a receiver can learn (it rises with updates).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch

from trainables.config import TrialConfig
from trainables.data import test_games
from trainables.pretrain import draw
from trainables.receiver import Receiver
from trainables.results.columns import SPLITS
from trainables.trial import Trial

BUDGETS = (30, 100, 300, 1500)
"""The default budgets of updates (``sketchsweep ceiling`` and ``evaluate --newcomer``)."""

MEASURED = SPLITS[:2]
"""The splits a ceiling scores: seen and unseen-instance games (the receiver trains on seen
classes; unseen classes have nothing a supervised receiver could learn from)."""


@torch.no_grad()
def _canvas_feats(trial, split: str, steps: int) -> torch.Tensor:
    """f_R trunk of each image's canvas after every one of ``steps`` steps: [T, N, D]."""

    a = trial.agents
    sketch = trial.splits[split]["sketch"]
    a.sender.eval()
    out = []
    for lo in range(0, len(sketch), 64):
        canvases = draw(a.sender, a.renderer, sketch[lo : lo + 64], steps)
        out.append(torch.stack([a.embed(c) for c in canvases]))
    a.sender.train()
    return torch.cat(out, 1)


def ceiling(
    cfg: TrialConfig,
    updates: list[int],
    dataset=None,
    sender_init: bytes | dict | None = None,
    steps: int | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """{"k": [1..T], "updates": [...], "acc": {split: [[acc per budget] per k]}, "games":
    {split: test games}}; T is ``steps`` (default max_steps; a newcomer to a one-step pair
    reads one step). ``log`` gets a line when the canvases are drawn and after each k."""

    say = log or (lambda line: None)
    start = time.perf_counter()
    torch.manual_seed(cfg.seed)
    trial = Trial(cfg, sender_init=sender_init, dataset=dataset)
    a, m, t_max = trial.agents, cfg.game.num_choices, steps or cfg.game.max_steps
    feats = {s: _canvas_feats(trial, s, t_max) for s in MEASURED}
    images = " and ".join(f"{feats[s].shape[1]} {s}" for s in MEASURED)
    say(f"drew the canvases of {images} images over {t_max} steps "
        f"({time.perf_counter() - start:.0f} s)")  # fmt: skip
    games = {s: test_games(trial.ds, s, num_choices=m) for s in MEASURED}
    blank = a.embed(torch.zeros(1, 1, cfg.renderer.canvas_size, cfg.renderer.canvas_size,
                                device=trial.device))
    tail = a.embed.tail
    acc = {s: [] for s in MEASURED}
    for k in range(1, t_max + 1):
        torch.manual_seed(cfg.seed * 1000 + k)
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + k)
        rec = Receiver(a.receiver.key.in_features, cfg.receiver.embed_dim, 0.0,
                       cfg.receiver.scale_logits).to(trial.device)
        opt = torch.optim.Adam(rec.parameters(), lr=cfg.optim.lr)

        def logits(split, sender, ctx, train, k=k, rec=rec):
            cur = feats[split][k - 1][sender]
            prev = feats[split][k - 2][sender] if k > 1 else blank.expand_as(cur)
            ctx_f = trial.splits[split]["feats"][ctx]
            keys = rec.context_keys(tail(ctx_f, train))
            return rec.logits(keys, tail(prev, train), tail(cur, train))[:, :m]

        rows = {s: [] for s in MEASURED}
        for step in range(1, max(updates) + 1):
            sender, ctx, target = trial.sample_games("seen", cfg.optim.batch_size, gen)
            loss = torch.nn.functional.cross_entropy(
                logits("seen", sender, ctx, True), target.to(trial.device))
            opt.zero_grad()
            loss.backward()
            opt.step()
            if step in updates:
                with torch.no_grad():
                    for s in MEASURED:
                        g = games[s]
                        pred = logits(s, torch.as_tensor(g["sender"]).long(),
                                      torch.as_tensor(g["context"]).long(), False).argmax(-1)
                        hit = pred.cpu() == torch.as_tensor(g["target"]).long()
                        rows[s].append(float(hit.float().mean()))
        for s in MEASURED:
            acc[s].append(rows[s])
        say(f"k = {k} of {t_max}: seen {rows['seen'][-1]:.3f} after {max(updates)} updates "
            f"({time.perf_counter() - start:.0f} s)")  # fmt: skip
    n = {s: len(games[s]["target"]) for s in MEASURED}
    return {"k": list(range(1, t_max + 1)), "updates": sorted(updates), "acc": acc, "games": n}


def format_table(result: dict) -> str:
    """A markdown table: a row per k, a column per (split, budget)."""
    head = [f"{s} @{u}" for s in MEASURED for u in result["updates"]]
    lines = ["| k | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
    for i, k in enumerate(result["k"]):
        vals = [result["acc"][s][i][j] for s in MEASURED for j in range(len(result["updates"]))]
        lines.append(f"| {k} | " + " | ".join(f"{v:.3f}" for v in vals) + " |")
    gain = np.mean([result["acc"]["seen"][-1][j] - result["acc"]["seen"][0][j]
                    for j in range(len(result["updates"]))])
    lines.append(f"\nseen accuracy at k = T minus k = 1, mean over budgets: {gain:+.3f}")
    return "\n".join(lines)
