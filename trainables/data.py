"""Class-labelled images, their line drawings (the sender's f_S) and fixed test games (SPEC 5).

One interface over four layouts: the bundled ``emoji40`` (a ``manifest.csv`` naming every
image's class, source picture and split), the Sketchy dataset, the reference code's layout
(``<class>/<n>_img.jpg`` beside ``<n>_ske.jpg``) and any folder of class sub-folders.
Everything is loaded into memory as uint8 arrays: the paper's 700 images at 128 px are 34 MB.
"""

from __future__ import annotations

import csv
import hashlib
import io
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from trainables.columns import SPLITS  # re-exported: data.SPLITS
from trainables.config import DataConfig
from trainables.errors import DataError
from trainables.files import cache_dir, write_atomic
from trainables.mirror import is_uri, mirror
from trainables.pixels import SKETCH_BASE, decode, fit, read_rgb, sketch_of

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
SKETCH_METHODS = ("auto", "dataset", "xdog", "canny")
NUM_CHOICES = 3

# Appendix A of the paper. Sketchy has every one of these classes.
PAPER_TRAIN = (
    "apple axe bell blimp camel cannon car_(sedan) chicken cow cup deer dolphin duck frog "
    "giraffe guitar hamburger horse knife mushroom pig pistol pizza rabbit sailboat seal shark "
    "sheep snail turtle"
).split()
PAPER_UNSEEN = "pear hammer pickup_truck songbird violin sword elephant fish penguin swan".split()
# emoji40 has no blimp or cannon emoji: airplane and rocket (two other Sketchy classes) stand in.
EMOJI40_TRAIN = [{"blimp": "airplane", "cannon": "rocket"}.get(c, c) for c in PAPER_TRAIN]
SKETCHY_PHOTOS = ("photo", "256x256/photo", "rendered_256x256/256x256/photo")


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


@dataclass
class _Tree:
    """A scanned non-manifest dataset: class name -> its image files, sorted."""

    layout: str
    root: Path
    classes: dict[str, list[Path]]
    sketch_for: Callable[[Path], Path | None] | None = None  # None: ships no sketches
    order: list[str] | None = None  # category.txt: training classes first


@dataclass
class _Entry:
    label: int
    path: Path
    source: str
    sketch: Path | None = None


@dataclass
class _Plan:
    """What to load: chosen classes and the files of every split."""

    layout: str
    root: Path
    train: list[str]
    unseen: list[str]
    splits: dict[str, list[_Entry]] = field(default_factory=dict)
    ships_sketches: bool = False


# ----------------------------------------------------------------------------- public API


def load_dataset(cfg: DataConfig, size: int = 128) -> Dataset:
    """Load ``cfg.dataset`` (``emoji40``, a folder, or a URI such as ``s3://bucket/prefix``,
    read from its local mirror: ``trainables.mirror``), split as ``cfg`` says, at ``size`` px."""
    plan = _plan(cfg)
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
        fingerprint=_fingerprint(plan, cfg),
        **splits,
    )


def test_games_path(ds: Dataset, split: str, seed: int = 0, num_choices: int = NUM_CHOICES) -> Path:
    """Cache file of the fixed test games of ``split``."""
    tail = (f"_s{seed}" if seed else "") + (
        f"_m{num_choices}" if num_choices != NUM_CHOICES else ""
    )
    return cache_dir() / "testgames" / f"{ds.fingerprint}_{split}{tail}.npz"


def test_games(
    ds: Dataset, split: str, seed: int = 0, num_choices: int = NUM_CHOICES
) -> dict[str, np.ndarray]:
    """Fixed test games of ``split``: every image is the sender once (SPEC 5).

    Returns ``sender`` int64 [N] and ``target`` int64 [N] (position of the target in its
    context) and ``context`` int64 [N, M] (indices into the split: the target, another
    instance of the sender's class, and M-1 images of M-1 other distinct classes). Written
    once to ``test_games_path`` and read back afterwards.
    """
    path = test_games_path(ds, split, seed, num_choices)
    key = f"{ds.fingerprint}/{split}/{seed}/{num_choices}"
    cached = _read_games(path, key, len(ds.split(split)))
    if cached is not None:
        return cached
    labels = ds.split(split).labels
    _check_games_possible(ds, split, labels, num_choices)
    games = _make_games(labels, _rng("games", key), num_choices)
    _write_npz(path, {**games, "key": np.array(key)})
    return games


test_games.__test__ = False  # type: ignore[attr-defined]  # not a pytest test when imported
test_games_path.__test__ = False  # type: ignore[attr-defined]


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


# ----------------------------------------------------------------------------- layouts


def _emoji40_root() -> Path:
    return Path(__file__).parent / "datasets" / "emoji40"


def _plan(cfg: DataConfig) -> _Plan:
    if cfg.dataset == "emoji40":
        root = _emoji40_root()
        if not (root / "manifest.csv").is_file():
            raise DataError(
                f"bundled dataset missing: {root / 'manifest.csv'} not found: "
                "reinstall sketchsweep or set dataset to a folder"
            )
        return _manifest_plan(root, cfg)
    root = _mirrored(cfg.dataset) if is_uri(cfg.dataset) else Path(cfg.dataset).expanduser()
    if not root.is_dir():
        raise DataError(f"dataset path {root} does not exist: set dataset to an existing folder")
    if _is_manifest(root / "manifest.csv"):
        return _manifest_plan(root, cfg)
    return _tree_plan(_scan(root), cfg)


def _mirrored(uri: str) -> Path:
    try:
        return mirror(uri)
    except DataError:
        raise
    except (OSError, ValueError) as e:  # pyarrow's errors: unreachable, refused, unknown scheme
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise DataError(
            f"dataset {uri} cannot be read ({first}): check the URI, AWS_ENDPOINT_URL and "
            "the credentials"
        ) from None


def _scan(root: Path) -> _Tree:
    for rel in SKETCHY_PHOTOS:
        photos = root / rel / "tx_000000000000"
        if photos.is_dir():
            return _sketchy_tree(root, photos)
    class_dirs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    classes = {d.name: _images_in(d) for d in class_dirs}
    if not any(classes.values()):
        raise DataError(
            f"unknown layout at {root}: no class folders with images: point dataset at a "
            "folder of class sub-folders, a Sketchy or a reference-layout tree"
        )
    if any(p.stem.endswith("_img") for files in classes.values() for p in files):
        classes = {c: [p for p in files if p.stem.endswith("_img")] for c, files in classes.items()}
        _check_not_empty(root, classes)
        return _Tree("reference", root, classes, _reference_sketch, _category_list(root, classes))
    _check_not_empty(root, classes)
    return _Tree("folders", root, classes)


def _images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file())


def _check_not_empty(root: Path, classes: dict[str, list[Path]]) -> None:
    for name, files in classes.items():
        if not files:
            raise DataError(
                f"class folder {root / name} is empty (no {'/'.join(IMAGE_EXTS)} images): "
                "add images or remove the folder"
            )


def _sketchy_tree(root: Path, photos: Path) -> _Tree:
    classes = {d.name: _images_in(d) for d in sorted(photos.iterdir()) if d.is_dir()}
    _check_not_empty(photos, classes)
    sketches = photos.parent.parent / "sketch" / "tx_000000000000"
    sketch_for = _sketchy_sketch(sketches) if sketches.is_dir() else None
    return _Tree("sketchy", root, classes, sketch_for)


def _sketchy_sketch(sketches: Path) -> Callable[[Path], Path | None]:
    """Photo ``<class>/X.jpg`` -> sketch ``<class>/X-1.png`` (else the first ``X-*.png``)."""

    def find(photo: Path) -> Path | None:
        folder = sketches / photo.parent.name
        first = folder / f"{photo.stem}-1.png"
        if first.is_file():
            return first
        others = sorted(folder.glob(f"{photo.stem}-*.png"))
        return others[0] if others else None

    return find


def _reference_sketch(image: Path) -> Path | None:
    stem = image.stem[: -len("_img")]
    for ext in (".jpg", ".png", image.suffix):
        candidate = image.with_name(f"{stem}_ske{ext}")
        if candidate.is_file():
            return candidate
    return None


def _category_list(root: Path, classes: dict[str, list[Path]]) -> list[str] | None:
    """Class order of the reference's ``category.txt`` (in the root or beside it)."""
    for path in (root / "category.txt", root.parent / "category.txt"):
        if path.is_file():
            names = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
            by_norm = {_norm(c): c for c in classes}
            missing = [n for n in names if _norm(n) not in by_norm]
            if missing:
                raise DataError(
                    f"{path} lists {missing[0]!r} but {root} has no such class folder: "
                    "fix category.txt or add the folder"
                )
            return [by_norm[_norm(n)] for n in names]
    return None


def _is_manifest(path: Path) -> bool:
    if not path.is_file():
        return False
    with path.open(newline="") as f:
        header = next(csv.reader(f), [])
    return {"path", "class", "source", "split"} <= set(header)


# ----------------------------------------------------------------------------- splits


def _manifest_plan(root: Path, cfg: DataConfig) -> _Plan:
    """Splits as the manifest says: the first n rows of each class and split."""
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
    plan = _Plan("emoji40", root, train[: cfg.train_classes], unseen[: cfg.unseen_classes])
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
    return rows


def _first_seen(names: list[str]) -> list[str]:
    return list(dict.fromkeys(names))


def _split_specs(plan: _Plan, cfg: DataConfig) -> list[tuple[str, list[str], int]]:
    return [
        ("seen", plan.train, cfg.seen_per_class),
        ("unseen_instance", plan.train, cfg.unseen_per_class),
        ("unseen_class", plan.unseen, cfg.unseen_class_per_class),
    ]


def _manifest_entries(
    root: Path, rows: list[dict[str, str]], split: str, classes: list[str], n: int
) -> list[_Entry]:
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
        entries += [_Entry(label, root / r["path"], r["source"]) for r in mine[:n]]
    return entries


def _check_sources(root: Path, plan: _Plan) -> None:
    """No source picture may appear in both seen and unseen_instance of one class."""
    for label, name in enumerate(plan.train):
        seen = {e.source for e in plan.splits["seen"] if e.label == label}
        other = {e.source for e in plan.splits["unseen_instance"] if e.label == label}
        if seen & other:
            raise DataError(
                f"{root / 'manifest.csv'}: class {name!r} has source {sorted(seen & other)[0]!r} "
                "in both seen and unseen_instance: give each source picture one split"
            )


def _tree_plan(tree: _Tree, cfg: DataConfig) -> _Plan:
    train, unseen = _choose_classes(tree, cfg)
    plan = _Plan(tree.layout, tree.root, train, unseen, ships_sketches=tree.sketch_for is not None)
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


def _choose_classes(tree: _Tree, cfg: DataConfig) -> tuple[list[str], list[str]]:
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
    order = [names[i] for i in _rng("classes", cfg.split_seed).permutation(len(names))]
    return sorted(order[:t]), sorted(order[t : t + u])


def _paper_classes(names: list[str]) -> tuple[list[str], list[str]] | None:
    """The paper's 30 + 10 classes, spelled as in ``names``, if all 40 are there."""
    by_norm = {_norm(n): n for n in names}
    for train in (PAPER_TRAIN, EMOJI40_TRAIN):
        if all(_norm(c) in by_norm for c in [*train, *PAPER_UNSEEN]):
            return [by_norm[_norm(c)] for c in train], [by_norm[_norm(c)] for c in PAPER_UNSEEN]
    return None


def _norm(name: str) -> str:
    """Loose class-name key: 'Car (sedan)', 'car_(sedan)' and 'car' -> 'car'."""
    return re.sub(r"[^a-z0-9]", "", re.sub(r"\(.*?\)", "", name.lower()))


def _check_class_count(root: Path, have: int, cfg: DataConfig) -> None:
    need = cfg.train_classes + cfg.unseen_classes
    if have < need:
        raise DataError(
            f"dataset {root} has {have} classes, the splits need {need}: "
            "set train_classes/unseen_classes smaller"
        )


def _need(tree: _Tree, name: str, have: int, need: int, fields_: str) -> None:
    if have < need:
        raise DataError(
            f"class {name!r} of {tree.root} has {have} images, the splits need {need}: "
            f"set {fields_} smaller or add images"
        )


def _shuffled(tree: _Tree, name: str, cfg: DataConfig) -> list[Path]:
    files = tree.classes[name]
    return [files[i] for i in _rng("instances", cfg.split_seed, name).permutation(len(files))]


def _entries(tree: _Tree, label: int, files: list[Path]) -> list[_Entry]:
    # Every image is its own source picture in these layouts.
    return [_Entry(label, p, p.relative_to(tree.root).as_posix(), _sketch(tree, p)) for p in files]


def _sketch(tree: _Tree, image: Path) -> Path | None:
    return tree.sketch_for(image) if tree.sketch_for is not None else None


def _rng(*parts: object) -> np.random.Generator:
    """A generator seeded by ``parts`` alone (stable across runs, platforms and classes)."""
    digest = hashlib.sha256(repr(parts).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def _fingerprint(plan: _Plan, cfg: DataConfig) -> str:
    h = hashlib.sha256()
    split_fields = (cfg.train_classes, cfg.unseen_classes, cfg.seen_per_class)
    split_fields += (cfg.unseen_per_class, cfg.unseen_class_per_class, cfg.split_seed)
    h.update(repr((plan.layout, split_fields)).encode())
    for split in SPLITS:
        for e in plan.splits[split]:
            size = e.path.stat().st_size if e.path.is_file() else -1
            h.update(
                f"{split}|{e.label}|{e.path.relative_to(plan.root).as_posix()}|{size}\n".encode()
            )
    return h.hexdigest()[:16]


# ----------------------------------------------------------------------------- pixels


def _sketch_method(wanted: str, plan: _Plan) -> str:
    if wanted not in SKETCH_METHODS:
        raise DataError(f"sketch {wanted!r} is unknown: use one of {', '.join(SKETCH_METHODS)}")
    if wanted == "auto":
        return "dataset" if plan.ships_sketches else "xdog"
    if wanted == "dataset" and not plan.ships_sketches:
        raise DataError(
            f"sketch: dataset, but the {plan.layout} dataset at {plan.root} ships no sketches: "
            "set sketch to auto, xdog or canny"
        )
    return wanted


def _load_split(entries: list[_Entry], size: int, method: str) -> Split:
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


def _dataset_sketch(e: _Entry, size: int) -> np.ndarray:
    if e.sketch is None:
        raise DataError(f"image {e.path} has no sketch beside it: add it or set sketch to xdog")
    gray = decode(e.sketch, cv2.IMREAD_GRAYSCALE)
    if gray.mean() > 127:  # black lines on white, as Sketchy and the reference ship them
        gray = 255 - gray
    return fit(gray, size)


# ----------------------------------------------------------------------------- test games


def _check_games_possible(ds: Dataset, split: str, labels: np.ndarray, m: int) -> None:
    counts = np.bincount(labels)
    counts = counts[counts > 0]
    if len(counts) < m or counts.min() < 2:
        raise DataError(
            f"split {split} of {ds.name} has {len(counts)} classes, the smallest of "
            f"{counts.min(initial=0)} images; test games need {m} classes of 2 or more images: "
            "raise that split's class count or images per class"
        )


def _make_games(labels: np.ndarray, rng: np.random.Generator, m: int) -> dict[str, np.ndarray]:
    n = len(labels)
    classes = np.unique(labels)
    members = {c: np.flatnonzero(labels == c) for c in classes}
    target = rng.integers(0, m, size=n)  # [N] position of the target in its context
    context = np.empty((n, m), np.int64)  # [N, M]
    for i in range(n):
        c = labels[i]
        same = members[c][members[c] != i]
        others = rng.choice(classes[classes != c], size=m - 1, replace=False)
        row = [int(rng.choice(members[o])) for o in others]
        row.insert(int(target[i]), int(rng.choice(same)))
        context[i] = row
    return {
        "sender": np.arange(n, dtype=np.int64),
        "context": context,
        "target": target.astype(np.int64),
    }


def _read_games(path: Path, key: str, n: int) -> dict[str, np.ndarray] | None:
    """The cached games at ``path`` if they are the ones for ``key``; None otherwise."""
    try:
        with np.load(path) as z:
            if str(z["key"]) != key or len(z["sender"]) != n:
                return None
            return {k: z[k] for k in ("sender", "context", "target")}
    except (OSError, KeyError, ValueError, EOFError):
        return None


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(path, buf.getvalue())


def _games_path_if_possible(ds: Dataset, split: str) -> str | None:
    try:
        test_games(ds, split)
    except DataError:
        return None
    return str(test_games_path(ds, split))
