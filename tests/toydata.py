"""A toy dataset of drawn shapes, in the plain class-folder layout, for fast tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

SHAPES = ("circle", "square", "triangle", "hbars", "vbars", "cross", "ring", "diagonal")


def _draw(shape: str, rng: np.random.Generator, size: int = 128) -> np.ndarray:
    img = np.full((size, size, 3), 255, np.uint8)
    color = tuple(int(c) for c in rng.integers(0, 160, 3))
    cx, cy = (size // 2 + rng.integers(-10, 11, 2)).tolist()
    r = int(size * rng.uniform(0.25, 0.35))
    if shape == "circle":
        cv2.circle(img, (cx, cy), r, color, -1)
    elif shape == "square":
        cv2.rectangle(img, (cx - r, cy - r), (cx + r, cy + r), color, -1)
    elif shape == "triangle":
        pts = np.array([[cx, cy - r], [cx - r, cy + r], [cx + r, cy + r]], np.int32)
        cv2.fillPoly(img, [pts], color)
    elif shape == "hbars":
        for dy in (-r, 0, r):
            cv2.rectangle(img, (cx - r, cy + dy - 5), (cx + r, cy + dy + 5), color, -1)
    elif shape == "vbars":
        for dx in (-r, 0, r):
            cv2.rectangle(img, (cx + dx - 5, cy - r), (cx + dx + 5, cy + r), color, -1)
    elif shape == "cross":
        cv2.rectangle(img, (cx - r, cy - 6), (cx + r, cy + 6), color, -1)
        cv2.rectangle(img, (cx - 6, cy - r), (cx + 6, cy + r), color, -1)
    elif shape == "ring":
        cv2.circle(img, (cx, cy), r, color, 8)
    else:
        cv2.line(img, (cx - r, cy - r), (cx + r, cy + r), color, 10)
    return img


def make_toy_dataset(root: Path, classes: int = 8, per_class: int = 6, seed: int = 0) -> Path:
    """root/<shape>/<n>.png: ``classes`` shapes x ``per_class`` jittered instances."""
    rng = np.random.default_rng(seed)
    for shape in SHAPES[:classes]:
        folder = root / shape
        folder.mkdir(parents=True, exist_ok=True)
        for n in range(per_class):
            cv2.imwrite(str(folder / f"{n}.png"), _draw(shape, rng)[..., ::-1])
    return root


def toy_overrides(dataset: Path, **over) -> dict:
    """Config fields (over the quick preset) for a trial that runs in seconds."""
    base = dict(
        dataset=str(dataset), canvas_size=32, train_classes=5, unseen_classes=3,
        seen_per_class=3, unseen_per_class=2, unseen_class_per_class=3, sender_width=8,
        curve_samples=12, pretrain_iterations=20, pretrain_batch=8, batch_size=8,
        iterations=6, val_every=3, val_batches=2, test_every=3, flush_every=3, warmup=2,
        decay_every=10,
        # the quick preset's science rows before they became the contrast's: the tests
        # were sized for five strokes a step and the BatchNorm sender
        strokes_per_step=5, sender_norm="batch", backbone_input="raw_bgr", scale_logits=False,
        sender_lr=3e-5,
    )
    base.update(over)
    return base
