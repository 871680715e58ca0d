"""A new participant: how fast a fresh receiver learns a trained sender's convention.

The paper calls a convention symbolic when "new communication participants" can tell its
categories apart without grounding them to referents. Here a newcomer is the ``ceiling``
probe's receiver (trainables/ceiling.py: the trial's receiver kind, logit scale and lr, fresh
weights, cross-entropy on random seen games, no game played) trained on the canvases the
sender draws after k = 1..T steps, T the steps the trial's setting allows; its accuracy on the
fixed seen and unseen-instance test games after each budget of updates is the convention's
learnability. It learns once from the sender before the game (the pretrained one: iconic
line drawings) and once from the sender at the checkpoint (the evolved sketches), from the
same initial weights and the same games, so the two rows differ only by the sender.
"""

from __future__ import annotations

from collections.abc import Callable

from trainables.ceiling import MEASURED, ceiling
from trainables.data import load_dataset
from trainables.pairs import Pair
from trainables.results.columns import NEWCOMER_SENDERS


def newcomer(
    pair: Pair,
    pretrained: dict | bytes,
    updates: list[int],
    dataset=None,
    log: Callable[[str], None] | None = None,
) -> list[dict]:
    """Rows of newcomer/ (docs/layout.md): a fresh receiver learning from ``pretrained`` (the
    sender's weights before the game) and from ``pair``'s sender, for every k, budget in
    ``updates`` and measured split; ``dataset``: the pair's own, loaded (None: load it);
    ``log`` gets ceiling's progress lines, each naming the trial and the sender."""

    cfg = pair.cfg
    if dataset is None:
        dataset = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    keys = {"trial": pair.name, "setting": cfg.game.setting, "seed": cfg.seed,
            "gamma": cfg.game.gamma, "iteration": pair.iteration}  # fmt: skip
    rows = []
    senders = zip(NEWCOMER_SENDERS, (pretrained, pair.sender), (0, pair.iteration))
    for sender, weights, at in senders:
        say = None if log is None else (lambda line, s=sender: log(f"{pair.name}, {s}: {line}"))
        out = ceiling(cfg, updates, dataset=dataset, sender_init=weights, steps=cfg.steps,
                      log=say)  # fmt: skip
        rows += [
            {**keys, "sender": sender, "sender_iteration": at, "k": k, "updates": budget,
             "split": split, "acc": out["acc"][split][i][j], "games": out["games"][split]}
            for i, k in enumerate(out["k"])
            for j, budget in enumerate(out["updates"])
            for split in MEASURED
        ]  # fmt: skip
    return rows
