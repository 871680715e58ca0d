"""Tiny dataset trees of each layout (folders, Sketchy, the reference's, a manifest), written
by the data tests (test_data.py, test_data_uri.py)."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

from trainables import data
from trainables.config import DataConfig

SMALL = dict(train_classes=3, unseen_classes=3, seen_per_class=2, unseen_per_class=2)
SMALL_CFG = dict(SMALL, unseen_class_per_class=3)


def _picture(seed: int, side: int = 32) -> np.ndarray:
    """A BGR picture: a dark filled shape on white; ``seed`` picks shape, colour and place."""
    rng = np.random.default_rng(seed)
    img = np.full((side, side, 3), 255, np.uint8)
    colour = tuple(int(c) for c in rng.integers(0, 160, 3))
    c = (int(rng.integers(10, side - 10)), int(rng.integers(10, side - 10)))
    if seed % 2:
        cv2.circle(img, c, 7, colour, -1)
    else:
        cv2.rectangle(img, (c[0] - 6, c[1] - 6), (c[0] + 6, c[1] + 6), colour, -1)
    return img


def _line_drawing(seed: int, side: int = 32) -> np.ndarray:
    """A gray sketch as Sketchy ships them: black lines on white."""
    img = np.full((side, side), 255, np.uint8)
    cv2.circle(img, (side // 2, side // 2), 5 + seed % 7, 0, 1)
    return img


def _write(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)


def make_folders(root: Path, counts: dict[str, int], ext: str = "png") -> Path:
    for k, (name, n) in enumerate(counts.items()):
        for i in range(n):
            _write(root / name / f"img{i}.{ext}", _picture(100 * k + i))
    return root


def make_sketchy(root: Path, counts: dict[str, int], prefix: str = "") -> Path:
    base = root / prefix if prefix else root
    for k, (name, n) in enumerate(counts.items()):
        for i in range(n):
            stem = f"n0{k}_{i}"
            _write(base / "photo/tx_000000000000" / name / f"{stem}.jpg", _picture(100 * k + i))
            # photo 0 of each class has only a second sketch: the loader takes the first one
            num = 2 if i == 0 else 1
            _write(base / "sketch/tx_000000000000" / name / f"{stem}-{num}.png", _line_drawing(i))
    return root


def make_reference(root: Path, counts: dict[str, int], category: list[str] | None) -> Path:
    for k, (name, n) in enumerate(counts.items()):
        for i in range(n):
            _write(root / name / f"{i}_img.jpg", _picture(100 * k + i))
            _write(root / name / f"{i}_ske.jpg", _line_drawing(i))
    if category is not None:
        (root / "category.txt").write_text("\n".join(category) + "\n")
    return root


def make_manifest(root: Path, train: list[str], unseen: list[str], per: int, shared=False) -> Path:
    """An emoji40-style tree: ``per`` sources per class and split, 2 pictures each."""
    rows = []
    for k, name in enumerate(train + unseen):
        splits = ["unseen_class"] if name in unseen else ["seen", "unseen_instance"]
        for split in splits:
            for i in range(per):
                source = f"{name}_{i}" if shared else f"{name}_{split}_{i}"
                for v in range(2):
                    rel = f"images/{name}/{split}_{i}_{v}.png"
                    _write(root / rel, _picture(1000 * k + 10 * i + v))
                    rows.append([rel, name, source, split])
    with (root / "manifest.csv").open("w", newline="") as f:
        csv.writer(f).writerows([["path", "class", "source", "split"], *rows])
    return root


def six_classes(n: int = 7) -> dict[str, int]:
    return {c: n for c in ["ant", "bee", "cat", "dog", "eel", "fox"]}


def cfg(root: Path, **kw) -> DataConfig:
    return DataConfig(dataset=str(root), **{**SMALL_CFG, **kw})


def _check_splits(ds: data.Dataset) -> None:
    assert len(ds.train_classes) == 3 and len(ds.unseen_classes) == 3
    assert not set(ds.train_classes) & set(ds.unseen_classes)
    assert (len(ds.seen), len(ds.unseen_instance), len(ds.unseen_class)) == (6, 6, 9)
    for split, top in [("seen", 3), ("unseen_instance", 3), ("unseen_class", 3)]:
        s = ds.split(split)
        assert s.images.shape == (len(s), 32, 32, 3) and s.images.dtype == np.uint8
        assert s.sketches.shape == (len(s), 32, 32) and s.sketches.dtype == np.uint8
        assert s.labels.dtype == np.int64 and set(s.labels.tolist()) == set(range(top))
        assert np.bincount(s.labels).tolist() == [len(s) // top] * top
    all_paths = ds.seen.paths + ds.unseen_instance.paths + ds.unseen_class.paths
    assert len(set(all_paths)) == 21  # no image in two splits
    assert not set(ds.seen.sources) & set(ds.unseen_instance.sources)


# ----------------------------------------------------------------------------- layouts
