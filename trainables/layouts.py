"""The dataset layouts: the bundled emoji40 (a manifest.csv), Sketchy, the reference code's
(``<class>/<n>_img.jpg`` beside ``<n>_ske.jpg``), any folder of class sub-folders, and a URI
read from its local mirror, each scanned into a Plan of files per split."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

from trainables.config import DataConfig
from trainables.errors import DataError
from trainables.mirror import mirror
from trainables.results.files import is_uri
from trainables.splits import Plan, Tree, manifest_plan, norm, tree_plan

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
SKETCHY_PHOTOS = ("photo", "256x256/photo", "rendered_256x256/256x256/photo")


# ----------------------------------------------------------------------------- layouts



def folder_problem(path: str | Path) -> str | None:
    """Why ``path`` cannot be a dataset folder ('does not exist: ...', 'is a file, not a
    folder: ...'), or None where it is a folder."""
    p = Path(path).expanduser()
    if p.is_dir():
        return None
    if p.exists():
        return "is a file, not a folder: set dataset to the folder that holds the images"
    return "does not exist: set dataset to an existing folder"


def dataset_problem(path: str | Path) -> str | None:
    """The one line every command refuses a dataset folder ``path`` with (``folder_problem``
    and the fix), or None where it is a folder."""
    problem = folder_problem(path)
    return f"dataset {path} {problem} (or emoji40, the bundled one)" if problem else None

def emoji40_root() -> Path:
    return Path(__file__).parent / "datasets" / "emoji40"


def plan_of(cfg: DataConfig) -> Plan:
    if cfg.dataset == "emoji40":
        root = emoji40_root()
        if not (root / "manifest.csv").is_file():
            raise DataError(
                f"bundled dataset missing: {root / 'manifest.csv'} not found: "
                "reinstall sketchsweep or set dataset to a folder"
            )
        return manifest_plan(root, cfg)
    root = _mirrored(cfg.dataset) if is_uri(cfg.dataset) else Path(cfg.dataset).expanduser()
    problem = dataset_problem(root)
    if problem:
        raise DataError(problem)
    if is_manifest(root / "manifest.csv"):
        return manifest_plan(root, cfg)
    return tree_plan(_scan(root), cfg)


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


def _scan(root: Path) -> Tree:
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
        return Tree("reference", root, classes, _reference_sketch, _category_list(root, classes))
    _check_not_empty(root, classes)
    return Tree("folders", root, classes)


def _images_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file())


def _check_not_empty(root: Path, classes: dict[str, list[Path]]) -> None:
    for name, files in classes.items():
        if not files:
            raise DataError(
                f"class folder {root / name} is empty (no {'/'.join(IMAGE_EXTS)} images): "
                "add images or remove the folder"
            )


def _sketchy_tree(root: Path, photos: Path) -> Tree:
    classes = {d.name: _images_in(d) for d in sorted(photos.iterdir()) if d.is_dir()}
    _check_not_empty(photos, classes)
    sketches = photos.parent.parent / "sketch" / "tx_000000000000"
    sketch_for = _sketchy_sketch(sketches) if sketches.is_dir() else None
    return Tree("sketchy", root, classes, sketch_for)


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
            by_norm = {norm(c): c for c in classes}
            missing = [n for n in names if norm(n) not in by_norm]
            if missing:
                raise DataError(
                    f"{path} lists {missing[0]!r} but {root} has no such class folder: "
                    "fix category.txt or add the folder"
                )
            return [by_norm[norm(n)] for n in names]
    return None


def is_manifest(path: Path) -> bool:
    if not path.is_file():
        return False
    with path.open(newline="") as f:
        header = next(csv.reader(f), [])
    return {"path", "class", "source", "split"} <= set(header)
