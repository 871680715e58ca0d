"""How a dataset's classes and images are chosen for the three splits (SPEC 5): the paper's
classes where a folder has them, else a seeded choice; seen and unseen-instance images never
share a source picture; and the fingerprint of what was chosen."""

from __future__ import annotations

import csv
import hashlib
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trainables.config import DataConfig
from trainables.errors import DataError
from trainables.results.columns import SPLITS

# Appendix A of the paper. Sketchy has every one of these classes.
PAPER_TRAIN = (
    "apple axe bell blimp camel cannon car_(sedan) chicken cow cup deer dolphin duck frog "
    "giraffe guitar hamburger horse knife mushroom pig pistol pizza rabbit sailboat seal shark "
    "sheep snail turtle"
).split()
PAPER_UNSEEN = "pear hammer pickup_truck songbird violin sword elephant fish penguin swan".split()
# emoji40 has no blimp or cannon emoji: airplane and rocket (two other Sketchy classes) stand in.
EMOJI40_TRAIN = [{"blimp": "airplane", "cannon": "rocket"}.get(c, c) for c in PAPER_TRAIN]


@dataclass
class Tree:
    """A scanned non-manifest dataset: class name -> its image files, sorted."""

    layout: str
    root: Path
    classes: dict[str, list[Path]]
    sketch_for: Callable[[Path], Path | None] | None = None  # None: ships no sketches
    order: list[str] | None = None  # category.txt: training classes first


@dataclass
class Entry:
    label: int
    path: Path
    source: str
    sketch: Path | None = None


@dataclass
class Plan:
    """What to load: chosen classes and the files of every split."""

    layout: str
    root: Path
    train: list[str]
    unseen: list[str]
    splits: dict[str, list[Entry]] = field(default_factory=dict)
    ships_sketches: bool = False


# ----------------------------------------------------------------------------- splits


def manifest_plan(root: Path, cfg: DataConfig) -> Plan:
    """Splits as the manifest says: the first n rows of each class and split. An optional
    ``sketch`` column names each image's own line drawing, used as the reference layout's
    ``_ske`` files are (so ``sketch: auto`` takes it instead of XDoG)."""
    rows = _read_manifest(root / "manifest.csv")
    train = _first_seen([r["class"] for r in rows if r["split"] != "unseen_class"])
    unseen = _first_seen([r["class"] for r in rows if r["split"] == "unseen_class"])
    if set(train) & set(unseen):
        both = sorted(set(train) & set(unseen))[0]
        raise DataError(
            f"{root / 'manifest.csv'}: class {both!r} is both training and unseen: fix the manifest"
        )
    _check_class_count(root, len(train) + len(unseen), cfg)
    if len(train) < cfg.train_classes or len(unseen) < cfg.unseen_classes:
        raise DataError(
            f"{root / 'manifest.csv'} has {len(train)} training and {len(unseen)} unseen classes, "
            f"the splits need {cfg.train_classes} and {cfg.unseen_classes}: "
            "set train_classes/unseen_classes smaller"
        )
    plan = Plan("emoji40", root, train[: cfg.train_classes], unseen[: cfg.unseen_classes])
    plan.ships_sketches = bool(rows) and "sketch" in rows[0]
    for split, classes, n in _split_specs(plan, cfg):
        plan.splits[split] = _manifest_entries(root, rows, split, classes, n)
    _check_sources(root, plan)
    return plan


def _read_manifest(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    for i, row in enumerate(rows, start=2):
        if row["split"] not in SPLITS:
            raise DataError(
                f"{path} line {i}: split {row['split']!r} is not one of {SPLITS}: fix the manifest"
            )
        sketch = _sketch_of(path.parent, row)
        if sketch is not None and not sketch.is_file():
            # every row, chosen or not: a manifest naming a missing file is itself wrong
            raise DataError(
                f"{path} line {i}: sketch {sketch} not found: "
                "add the file or fix the manifest's sketch column"
            )
    return rows


def _first_seen(names: list[str]) -> list[str]:
    return list(dict.fromkeys(names))


def _split_specs(plan: Plan, cfg: DataConfig) -> list[tuple[str, list[str], int]]:
    return [
        ("seen", plan.train, cfg.seen_per_class),
        ("unseen_instance", plan.train, cfg.unseen_per_class),
        ("unseen_class", plan.unseen, cfg.unseen_class_per_class),
    ]


def _manifest_entries(
    root: Path, rows: list[dict[str, str]], split: str, classes: list[str], n: int
) -> list[Entry]:
    entries = []
    for label, name in enumerate(classes):
        mine = [r for r in rows if r["class"] == name and r["split"] == split]
        if len(mine) < n:
            field_name = {"seen": "seen_per_class", "unseen_instance": "unseen_per_class"}.get(
                split, "unseen_class_per_class"
            )
            raise DataError(
                f"class {name!r} of {root} has {len(mine)} {split} images, the splits need {n}: "
                f"set {field_name} smaller"
            )
        entries += [
            Entry(label, root / r["path"], r["source"], _sketch_of(root, r)) for r in mine[:n]
        ]
    return entries


def _sketch_of(root: Path, row: dict[str, str]) -> Path | None:
    """The row's ``sketch`` file; None where the manifest has no such column or the cell is
    empty (then ``sketch: dataset`` fails at loading, as for a reference image without one)."""
    rel = (row.get("sketch") or "").strip()
    return root / rel if rel else None


def _check_sources(root: Path, plan: Plan) -> None:
    """No source picture may appear in both seen and unseen_instance of one class."""
    for label, name in enumerate(plan.train):
        seen = {e.source for e in plan.splits["seen"] if e.label == label}
        other = {e.source for e in plan.splits["unseen_instance"] if e.label == label}
        if seen & other:
            raise DataError(
                f"{root / 'manifest.csv'}: class {name!r} has source {sorted(seen & other)[0]!r} "
                "in both seen and unseen_instance: give each source picture one split"
            )


def tree_plan(tree: Tree, cfg: DataConfig) -> Plan:
    train, unseen = _choose_classes(tree, cfg)
    plan = Plan(tree.layout, tree.root, train, unseen, ships_sketches=tree.sketch_for is not None)
    for name in SPLITS:
        plan.splits[name] = []
    for label, name in enumerate(train):
        files = _shuffled(tree, name, cfg)
        _need(
            tree,
            name,
            len(files),
            cfg.seen_per_class + cfg.unseen_per_class,
            "seen_per_class/unseen_per_class",
        )
        plan.splits["seen"] += _entries(tree, label, files[: cfg.seen_per_class])
        rest = files[cfg.seen_per_class : cfg.seen_per_class + cfg.unseen_per_class]
        plan.splits["unseen_instance"] += _entries(tree, label, rest)
    for label, name in enumerate(unseen):
        files = _shuffled(tree, name, cfg)
        _need(tree, name, len(files), cfg.unseen_class_per_class, "unseen_class_per_class")
        plan.splits["unseen_class"] += _entries(tree, label, files[: cfg.unseen_class_per_class])
    return plan


def _choose_classes(tree: Tree, cfg: DataConfig) -> tuple[list[str], list[str]]:
    """Training and unseen classes: category.txt, else the paper's, else a seeded choice."""
    names = sorted(tree.classes)
    _check_class_count(tree.root, len(names), cfg)
    t, u = cfg.train_classes, cfg.unseen_classes
    if tree.order is not None:
        if len(tree.order) < t + u:
            raise DataError(
                f"category.txt of {tree.root} lists {len(tree.order)} classes, the splits need "
                f"{t + u}: set train_classes/unseen_classes smaller or list more classes"
            )
        return tree.order[:t], tree.order[t : t + u]
    paper = _paper_classes(names)
    if paper is not None and t <= len(paper[0]) and u <= len(paper[1]):
        return paper[0][:t], paper[1][:u]
    order = [names[i] for i in seeded_rng("classes", cfg.split_seed).permutation(len(names))]
    return sorted(order[:t]), sorted(order[t : t + u])


def _paper_classes(names: list[str]) -> tuple[list[str], list[str]] | None:
    """The paper's 30 + 10 classes, spelled as in ``names``, if all 40 are there."""
    by_norm = {norm(n): n for n in names}
    for train in (PAPER_TRAIN, EMOJI40_TRAIN):
        if all(norm(c) in by_norm for c in [*train, *PAPER_UNSEEN]):
            return [by_norm[norm(c)] for c in train], [by_norm[norm(c)] for c in PAPER_UNSEEN]
    return None


def norm(name: str) -> str:
    """Loose class-name key: 'Car (sedan)', 'car_(sedan)' and 'car' -> 'car'."""
    return re.sub(r"[^a-z0-9]", "", re.sub(r"\(.*?\)", "", name.lower()))


def _check_class_count(root: Path, have: int, cfg: DataConfig) -> None:
    need = cfg.train_classes + cfg.unseen_classes
    if have < need:
        raise DataError(
            f"dataset {root} has {have} classes, the splits need {need}: "
            "set train_classes/unseen_classes smaller"
        )


def _need(tree: Tree, name: str, have: int, need: int, fields_: str) -> None:
    if have < need:
        raise DataError(
            f"class {name!r} of {tree.root} has {have} images, the splits need {need}: "
            f"set {fields_} smaller or add images"
        )


def _shuffled(tree: Tree, name: str, cfg: DataConfig) -> list[Path]:
    files = tree.classes[name]
    return [files[i] for i in seeded_rng("instances", cfg.split_seed, name).permutation(len(files))]


def _entries(tree: Tree, label: int, files: list[Path]) -> list[Entry]:
    # Every image is its own source picture in these layouts.
    return [Entry(label, p, p.relative_to(tree.root).as_posix(), _sketch(tree, p)) for p in files]


def _sketch(tree: Tree, image: Path) -> Path | None:
    return tree.sketch_for(image) if tree.sketch_for is not None else None


def seeded_rng(*parts: object) -> np.random.Generator:
    """A generator seeded by ``parts`` alone (stable across runs, platforms and classes)."""
    digest = hashlib.sha256(repr(parts).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def fingerprint(plan: Plan, cfg: DataConfig, with_sketches: bool = False) -> str:
    """Hash of the chosen files (path and size), the split fields and, ``with_sketches`` (the
    dataset's own line drawings are used), each image's sketch file: it keys the test-games
    cache and the pretrained sender, so a rebuilt set of sketches pretrains a new sender."""
    h = hashlib.sha256()
    split_fields = (cfg.train_classes, cfg.unseen_classes, cfg.seen_per_class)
    split_fields += (cfg.unseen_per_class, cfg.unseen_class_per_class, cfg.split_seed)
    h.update(repr((plan.layout, split_fields)).encode())
    for split in SPLITS:
        for e in plan.splits[split]:
            h.update(f"{split}|{e.label}|{_file_key(plan, e.path)}\n".encode())
            if with_sketches and e.sketch is not None:
                h.update(f"sketch|{_file_key(plan, e.sketch)}\n".encode())
    return h.hexdigest()[:16]


def _file_key(plan: Plan, path: Path) -> str:
    """A file as the fingerprint sees it: its path under the dataset and its size (-1: none)."""
    size = path.stat().st_size if path.is_file() else -1
    return f"{path.relative_to(plan.root).as_posix()}|{size}"
