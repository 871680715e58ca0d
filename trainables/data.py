"""Class-labelled images, their line drawings (the sender's f_S) and fixed test games (SPEC 5).

One interface over four layouts: the bundled ``emoji40`` (a ``manifest.csv`` naming every
image's class, source picture and split), the Sketchy dataset, the reference code's layout
(``<class>/<n>_img.jpg`` beside ``<n>_ske.jpg``) and any folder of class sub-folders.
Everything is loaded into memory as uint8 arrays: the paper's 700 images at 128 px are 34 MB.

This module is the data API (``load_dataset``, ``test_games``, ``describe``) and the pixels of
a split; the layouts are ``layouts.py``, the choice of classes and images ``splits.py``, the
fixed test games ``testgames.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import get_args

import cv2
import numpy as np

from trainables.config import DataConfig, SketchMethod
from trainables.errors import DataError  # re-exported
from trainables.layouts import plan_of
from trainables.pixels import SKETCH_BASE, decode, fit, read_rgb, sketch_of
from trainables.results.columns import SPLITS  # re-exported: data.SPLITS
from trainables.results.files import is_uri
from trainables.splits import EMOJI40_TRAIN, PAPER_TRAIN, PAPER_UNSEEN, Entry, Plan, fingerprint
from trainables.testgames import NUM_CHOICES, test_games, test_games_path

__all__ = [  # the data API; its parts live in layouts.py, splits.py and testgames.py
    "EMOJI40_TRAIN", "NUM_CHOICES", "PAPER_TRAIN", "PAPER_UNSEEN", "SPLITS", "DataError",
    "Dataset", "Split", "describe", "load_dataset", "sketch_of", "test_games", "test_games_path",
]  # fmt: skip


@dataclass
class Split:
    """The images of one split, in a fixed order (the order test games index into)."""

    images: np.ndarray  # uint8 [N, H, W, 3] RGB
    sketches: np.ndarray  # uint8 [N, H, W], f_S output: white lines on black
    labels: np.ndarray  # int64 [N], index into the split group's class list
    sources: list[str]  # source picture of each image
    paths: list[str]  # file of each image

    def __len__(self) -> int:
        return len(self.labels)


@dataclass
class Dataset:
    name: str
    root: str
    layout: str  # emoji40 | sketchy | reference | folders
    train_classes: list[str]
    unseen_classes: list[str]
    seen: Split
    unseen_instance: Split
    unseen_class: Split
    sketch_source: str  # 'dataset', 'xdog' or 'canny'
    resolution: int
    fingerprint: str  # hash of the chosen files, their sizes and the split fields

    def classes_of(self, split: str) -> list[str]:
        """Class names that the labels of ``split`` index into."""
        return self.unseen_classes if split == "unseen_class" else self.train_classes

    def split(self, name: str) -> Split:
        """The split called ``name`` (one of SPLITS)."""
        if name not in SPLITS:
            raise DataError(f"unknown split {name!r}: use one of {', '.join(SPLITS)}")
        return getattr(self, name)


# ----------------------------------------------------------------------------- public API


def load_dataset(cfg: DataConfig, size: int = 128) -> Dataset:
    """Load ``cfg.dataset`` (``emoji40``, a folder, or a URI such as ``s3://bucket/prefix``,
    read from its local mirror: ``trainables.mirror``), split as ``cfg`` says, at ``size`` px."""
    plan = plan_of(cfg)
    method = _sketch_method(cfg.sketch, plan)
    splits = {s: _load_split(plan.splits[s], size, method) for s in SPLITS}
    if cfg.dataset == "emoji40":
        name, root = "emoji40", str(plan.root)
    elif is_uri(cfg.dataset):  # read from its mirror; named and shown as the URI
        name, root = cfg.dataset.rstrip("/").rsplit("/", 1)[-1], cfg.dataset
    else:
        name, root = plan.root.name, str(plan.root)
    return Dataset(
        name=name,
        root=root,
        layout=plan.layout,
        train_classes=plan.train,
        unseen_classes=plan.unseen,
        sketch_source=method,
        resolution=size,
        fingerprint=fingerprint(plan, cfg, with_sketches=method == "dataset"),
        **splits,
    )


def describe(ds: Dataset) -> dict:
    """A JSON-able summary of ``ds`` (what ``sketchsweep data info`` prints)."""
    return {
        "name": ds.name,
        "layout": ds.layout,
        "root": ds.root,
        "train_classes": list(ds.train_classes),
        "unseen_classes": list(ds.unseen_classes),
        **{s: len(ds.split(s)) for s in SPLITS},
        "resolution": ds.resolution,
        "sketch_source": ds.sketch_source,
        "fingerprint": ds.fingerprint,
        "test_games": {s: _games_path_if_possible(ds, s) for s in SPLITS},
    }


# ----------------------------------------------------------------------------- pixels


def _sketch_method(wanted: str, plan: Plan) -> str:
    if wanted not in get_args(SketchMethod):
        known = ", ".join(get_args(SketchMethod))
        raise DataError(f"sketch {wanted!r} is unknown: use one of {known}")
    if wanted == "auto":
        return "dataset" if plan.ships_sketches else "xdog"
    if wanted == "dataset" and not plan.ships_sketches:
        raise DataError(
            f"sketch: dataset, but the {plan.layout} dataset at {plan.root} ships no sketches: "
            "set sketch to auto, xdog or canny"
        )
    return wanted


def _load_split(entries: list[Entry], size: int, method: str) -> Split:
    images = np.empty((len(entries), size, size, 3), np.uint8)
    sketches = np.empty((len(entries), size, size), np.uint8)
    for i, e in enumerate(entries):
        rgb = read_rgb(e.path)
        images[i] = fit(rgb, size)
        sketches[i] = (
            _dataset_sketch(e, size)
            if method == "dataset"
            else fit(sketch_of(fit(rgb, SKETCH_BASE), method), size)
        )
    return Split(
        images=images,
        sketches=sketches,
        labels=np.array([e.label for e in entries], np.int64),
        sources=[e.source for e in entries],
        paths=[str(e.path) for e in entries],
    )


def _dataset_sketch(e: Entry, size: int) -> np.ndarray:
    if e.sketch is None:
        raise DataError(f"image {e.path} has no sketch beside it: add it or set sketch to xdog")
    gray = decode(e.sketch, cv2.IMREAD_GRAYSCALE)
    if gray.mean() > 127:  # black lines on white, as Sketchy and the reference ship them
        gray = 255 - gray
    return fit(gray, size)


def _games_path_if_possible(ds: Dataset, split: str) -> str | None:
    try:
        test_games(ds, split)
    except DataError:
        return None
    return str(test_games_path(ds, split))
