"""A few whole test games, step by step, for the game viewer (docs/layout.md, games/).

At every evaluation point a trial replays, greedily as the test does, one fixed test game per
class of each split: the first game whose sender image is of that class. The choice depends
only on the dataset's fixed test games, so every trial of an experiment records the same
games. Each game becomes one row: the canvas after every step up to the one the game ended
at, the receiver's M + 1 probabilities at each of those steps, the target, the choice, and
the sender's line drawing, its image and the context images, all images as PNG bytes. The
last three never change, so they are in the rows of iteration 0 only (empty elsewhere): in
every row they would make 86 % of an evaluation point's bytes (docs/benchmarks.md, games/).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
import torch

from trainables.data import SPLITS

if TYPE_CHECKING:
    from trainables.trial import Trial


def png(img: np.ndarray) -> bytes:
    """PNG bytes of a uint8 [H, W] grey or [H, W, 3] RGB image."""
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise RuntimeError(f"cannot encode a {img.shape} image as PNG")
    return buf.tobytes()


def chosen_games(labels: np.ndarray, sender: np.ndarray) -> np.ndarray:
    """Indices of the first game of each class (ascending class) among fixed test games whose
    sender images have ``labels[sender]``."""
    cls = np.asarray(labels)[np.asarray(sender)]
    return np.asarray([int(np.argmax(cls == c)) for c in np.unique(cls)], dtype=np.int64)


def record_games(
    trial: Trial,
    games: dict[str, dict[str, np.ndarray]],
    keys: dict,
    images: bool | None = None,
) -> list[dict]:
    """One row per recorded game of every split in ``games`` (columns: docs/layout.md, games),
    ``keys`` (trial, setting, seed, gamma, iteration) in each; the images at iteration 0 only,
    or wherever ``images`` says (an evaluation's games have no iteration 0 to take them from)."""
    rows: list[dict[str, Any]] = []
    if images is None:
        images = keys.get("iteration") == 0
    for split in (s for s in SPLITS if s in games):
        g, data = games[split], trial.ds.split(split)
        idx = chosen_games(data.labels, g["sender"])
        ro = trial.play(trial.fixed_batch(split, g, idx), keep_canvases=True)
        names = trial.ds.classes_of(split)
        rows += _rows(ro, g, idx, data, names, {**keys, "split": split}, images)
    return rows


def _rows(ro, g, idx, data, class_names: list[str], keys: dict, images: bool) -> list[dict]:
    canv = (ro.canvases[:, :, 0].clamp(0, 1) * 255).round().to(torch.uint8).cpu().numpy()
    probs = ro.probs.float().cpu().numpy()  # [B, R, M + 1]
    ended = ro.game_steps.cpu().numpy()  # [B] 1..T
    actions, correct = ro.actions.cpu().numpy(), ro.correct.cpu().numpy()
    rows = []
    for b, game in enumerate(idx):
        n, sender, ctx = int(ended[b]), int(g["sender"][game]), g["context"][game]
        rows.append(
            {
                **keys,
                "game": int(game),
                "label": int(data.labels[sender]),
                "class_name": class_names[int(data.labels[sender])],
                "target": int(g["target"][game]),
                "choice": int(actions[b, n - 1]),
                "choice_step": n,
                "correct": bool(correct[b]),
                "canvases": [png(c) for c in canv[b, :n]],
                "probs": probs[b, :n].astype(np.float64).tolist(),
                "sketch": png(data.sketches[sender]) if images else b"",
                "sender_image": png(data.images[sender]) if images else b"",
                "context": [png(data.images[int(c)]) for c in ctx] if images else [],
                "context_classes": [class_names[int(data.labels[int(c)])] for c in ctx],
            }
        )
    return rows
