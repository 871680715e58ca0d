"""``sketchsweep data info|sheet``: what a dataset holds, and a contact sheet to eyeball it."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import TextIO

import cv2
import numpy as np

from trainables.config import DataConfig, make_config
from trainables.data import SPLITS, DataError, Dataset, describe, load_dataset
from trainables.errors import UserError
from trainables.results.files import is_uri

THUMB = 48
"""Side of one thumbnail in the contact sheet, in pixels."""
LABEL_WIDTH = 150
"""Width of the class-name column of the sheet."""
MAX_PER_ROW = 20
"""Most images of one class shown in the sheet."""
HEADER = 36
"""Height of a header row of the sheet: the split over its columns, then image or sketch."""


def data_config(dataset: str, sets: list[str] | None = None) -> DataConfig:
    """The data config a trial would have with ``--set key=value`` of the data fields (the
    split: classes and images per class, the sketch source). A URI is checked first (it is
    read from its local mirror, trainables.mirror)."""
    from sketchsweep.cli import parse_sets

    over = parse_sets(sets)
    fields = [f.name for f in dataclasses.fields(DataConfig)]
    for key in over:
        if key not in fields:
            raise UserError(f"--set {key}: not a data field: use one of {', '.join(fields[1:])}")
    if is_uri(dataset):
        from sketchsweep.checks import check_dataset_uri

        check_dataset_uri(dataset)
    return make_config("paper", **over, dataset=dataset).data


def info(
    dataset: str, as_json: bool, out: TextIO | None = None, sets: list[str] | None = None
) -> int:
    """Print what ``dataset`` holds (``as_json``: one JSON object); returns the exit code."""
    out = out or sys.stdout
    summary = describe(load_dataset(data_config(dataset, sets)))
    if as_json:
        out.write(json.dumps(summary) + "\n")
        return 0
    for key in ("name", "layout", "root", "resolution", "sketch_source", "fingerprint"):
        out.write(f"{key}: {summary[key]}\n")
    out.write(
        f"train_classes ({len(summary['train_classes'])}): {' '.join(summary['train_classes'])}\n"
    )
    out.write(
        f"unseen_classes ({len(summary['unseen_classes'])}): {' '.join(summary['unseen_classes'])}\n"
    )
    for split in SPLITS:
        out.write(f"{split}: {summary[split]} images, test games {summary['test_games'][split]}\n")
    return 0


def sheet(dataset: str, out_png: str, sets: list[str] | None = None) -> int:
    """Write a contact sheet: a row per class, each image followed by its sketch."""
    if not out_png.lower().endswith(".png"):
        raise DataError(f"contact sheet {out_png} must be a .png file: end --out with .png")
    canvas = contact_sheet(load_dataset(data_config(dataset, sets)))
    Path(out_png).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(out_png, cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR)):
        raise DataError(f"cannot write {out_png}: choose a writable --out path")
    print(f"wrote {out_png} ({canvas.shape[1]}x{canvas.shape[0]})")
    return 0


def contact_sheet(ds: Dataset) -> np.ndarray:
    """uint8 [H, W, 3] RGB: a header naming the columns, a row per training class (its seen
    images, then its unseen instances, each beside its sketch), a second header and a row per
    unseen class. Sketches are drawn black on white, as every canvas is shown."""
    train = [
        [("seen", ds.seen, label), ("unseen instance", ds.unseen_instance, label)]
        for label in range(len(ds.train_classes))
    ]
    unseen = [[("unseen class", ds.unseen_class, label)] for label in range(len(ds.unseen_classes))]
    rows = []
    for title, block, names in (
        ("training class", train, ds.train_classes),
        ("unseen class", unseen, ds.unseen_classes),
    ):
        if block:
            rows.append(_header(title, _groups(block[0])))
            rows += [_row(name, parts) for name, parts in zip(names, block)]
    width = max(r.shape[1] for r in rows)
    return np.concatenate(
        [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    )


def _groups(parts: list) -> list[tuple[str, int]]:
    """(split, images shown) of one row's parts, at most MAX_PER_ROW images in all."""
    out, left = [], MAX_PER_ROW
    for title, split, label in parts:
        n = min(int((split.labels == label).sum()), left)
        out.append((title, n))
        left -= n
    return out


def _text(img: np.ndarray, text: str, x: int, y: int, scale: float = 0.42) -> None:
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 1, cv2.LINE_AA)


def _header(title: str, groups: list[tuple[str, int]]) -> np.ndarray:
    """The column labels over a block of rows: ``title`` over the names, each split over its
    columns, and under it image / sketch over each column."""
    width = LABEL_WIDTH + 2 * THUMB * sum(n for _, n in groups)
    img = np.full((HEADER, width, 3), 255, np.uint8)
    _text(img, title, 3, HEADER - 8)
    x = LABEL_WIDTH
    for split, n in groups:
        if n:
            _text(img, f"{split} ({n})", x + 3, 14)
            cv2.line(img, (x, 2), (x, HEADER - 1), (128, 128, 128), 1)
        for i in range(n):
            _text(img, "image", x + 2 * i * THUMB + 5, HEADER - 8, 0.35)
            _text(img, "sketch", x + (2 * i + 1) * THUMB + 3, HEADER - 8, 0.35)
        x += 2 * THUMB * n
    return img


def _row(title: str, parts: list) -> np.ndarray:
    thumbs = []
    for _, split, label in parts:
        for i in np.flatnonzero(split.labels == label):
            sketch = np.repeat(255 - split.sketches[i][..., None], 3, axis=2)  # black on white
            thumbs += [_thumb(split.images[i]), _thumb(sketch)]
    thumbs = thumbs[: 2 * MAX_PER_ROW]
    label = np.full((THUMB, LABEL_WIDTH, 3), 255, np.uint8)
    _text(label, title[:22], 3, THUMB // 2 + 4)
    return np.concatenate([label, *thumbs], axis=1)


def _thumb(image: np.ndarray) -> np.ndarray:
    small = cv2.resize(image, (THUMB - 2, THUMB - 2), interpolation=cv2.INTER_AREA)
    return np.pad(small, ((1, 1), (1, 1), (0, 0)), constant_values=128)


def add_parsers(subparsers: argparse._SubParsersAction) -> None:
    """Register ``data info`` and ``data sheet`` on the CLI's subparsers."""
    data = subparsers.add_parser("data", help="inspect a dataset")
    sub = data.add_subparsers(dest="data_command", required=True)
    p = sub.add_parser("info", help="classes, split sizes and test-game files of a dataset")
    _dataset_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_info_cmd)
    p = sub.add_parser(
        "sheet", help="contact sheet PNG: every image beside its sketch, columns labelled"
    )
    _dataset_args(p)
    p.add_argument("--out", required=True, help="PNG file to write")
    p.set_defaults(func=_sheet_cmd)


def _dataset_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dataset", default="emoji40", help="'emoji40' (bundled), a folder, or s3://... gs://..."
    )
    p.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="a data field, e.g. train_classes=5"
    )


def _info_cmd(args: argparse.Namespace) -> int:
    return info(args.dataset, args.json, sets=args.set)


def _sheet_cmd(args: argparse.Namespace) -> int:
    return sheet(args.dataset, args.out, sets=args.set)
