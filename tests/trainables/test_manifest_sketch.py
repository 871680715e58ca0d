"""A manifest's optional ``sketch`` column: each image's shipped line drawing is its f_S,
exactly as the reference layout's ``_ske`` files are; without the column nothing changes."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest
from dataset_fakes import _write, cfg, make_manifest

from trainables.data import DataError, load_dataset, sketch_of
from trainables.pixels import SKETCH_BASE, fit, read_rgb

TRAIN, UNSEEN = ["ant", "bee", "cat"], ["eel", "fly", "gnu"]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path / "cache"))


def _drawing(k: int, side: int = 32) -> np.ndarray:
    """Black lines on white, different for every ``k`` (so a mix-up of rows would show)."""
    img = np.full((side, side), 255, np.uint8)
    cv2.line(img, (2, 2 + k % 27), (29, 29 - k % 23), 0, 1)
    cv2.circle(img, (16, 16), 3 + k % 11, 0, 1)
    return img


def _add_sketches(root: Path, blank_row: int | None = None) -> list[np.ndarray]:
    """Give every manifest row a ``sketch`` under ``sketches/`` (not beside the image, to show
    the path is relative to the manifest); returns the drawings in row order."""
    with (root / "manifest.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    drawings = []
    for k, row in enumerate(rows):
        rel = "sketches/" + row["path"].removeprefix("images/")
        drawings.append(_drawing(k))
        _write(root / rel, drawings[-1])
        row["sketch"] = "" if k == blank_row else rel
    with (root / "manifest.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, ["path", "class", "source", "split", "sketch"])
        w.writeheader()
        w.writerows(rows)
    return drawings


def _row_of(root: Path) -> dict[str, int]:
    with (root / "manifest.csv").open(newline="") as f:
        return {str(root / r["path"]): k for k, r in enumerate(csv.DictReader(f))}


def _xdog(path: str, size: int = 32) -> np.ndarray:
    """f_S of the image as the loader makes it: XDoG at SKETCH_BASE px, resized to ``size``."""
    return fit(sketch_of(fit(read_rgb(Path(path)), SKETCH_BASE), "xdog"), size)


def test_sketch_column_is_the_sketch(tmp_path):
    root = make_manifest(tmp_path / "emo", TRAIN, UNSEEN, 2)
    drawings = _add_sketches(root)
    ds = load_dataset(cfg(root), size=32)
    assert (ds.layout, ds.sketch_source) == ("emoji40", "dataset")
    rows = _row_of(root)
    for split in ("seen", "unseen_instance", "unseen_class"):
        s = ds.split(split)
        for path, sketch in zip(s.paths, s.sketches, strict=True):
            shipped = drawings[rows[path]]
            # black on white as shipped, white lines on black as f_S gives them
            assert np.array_equal(sketch, 255 - shipped)
            assert not np.array_equal(sketch, _xdog(path))
    assert load_dataset(cfg(root, sketch="dataset"), size=32).sketch_source == "dataset"


def test_sketch_column_is_resized_like_reference_sketches(tmp_path):
    root = make_manifest(tmp_path / "emo", TRAIN, UNSEEN, 2)
    drawings = _add_sketches(root)
    ds = load_dataset(cfg(root), size=16)
    first = drawings[_row_of(root)[ds.seen.paths[0]]]
    want = cv2.resize(255 - first, (16, 16), interpolation=cv2.INTER_AREA)
    assert ds.seen.sketches.shape[1:] == (16, 16) and np.array_equal(ds.seen.sketches[0], want)


def test_without_the_column_nothing_changes(tmp_path):
    plain = make_manifest(tmp_path / "plain", TRAIN, UNSEEN, 2)
    shipped = make_manifest(tmp_path / "shipped", TRAIN, UNSEEN, 2)
    _add_sketches(shipped)
    a = load_dataset(cfg(plain), size=32)
    assert a.sketch_source == "xdog"
    for path, sketch in zip(a.seen.paths, a.seen.sketches, strict=True):
        assert np.array_equal(sketch, _xdog(path))
    # the column does not touch images, splits or the fingerprint; xdog can still be asked for
    b = load_dataset(cfg(shipped, sketch="xdog"), size=32)
    assert b.sketch_source == "xdog" and a.fingerprint == b.fingerprint
    assert np.array_equal(a.seen.sketches, b.seen.sketches)
    assert np.array_equal(a.unseen_class.images, b.unseen_class.images)
    assert [Path(p).name for p in a.seen.paths] == [Path(p).name for p in b.seen.paths]


def test_missing_sketch_file_is_one_line_error(tmp_path):
    root = make_manifest(tmp_path / "emo", TRAIN, UNSEEN, 2)
    _add_sketches(root)
    gone = root / "sketches" / "bee" / "seen_1_0.png"  # a row the small splits do not choose
    gone.unlink()
    with pytest.raises(DataError) as err:
        load_dataset(cfg(root), size=32)
    msg = str(err.value)
    assert "\n" not in msg and str(gone) in msg and "manifest.csv line " in msg
    assert msg.endswith("not found: add the file or fix the manifest's sketch column")


def test_empty_sketch_cell_needs_xdog(tmp_path):
    root = make_manifest(tmp_path / "emo", TRAIN, UNSEEN, 2)
    _add_sketches(root, blank_row=0)
    with pytest.raises(DataError, match=r"seen_0_0\.png has no sketch beside it"):
        load_dataset(cfg(root), size=32)
    assert load_dataset(cfg(root, sketch="xdog"), size=32).sketch_source == "xdog"


def test_shipped_sketches_key_the_sender(tmp_path):
    """The fingerprint (the pretrained sender's and test games' key) covers the sketch files
    where they are used: a rebuilt set of sketches must not reuse a sender cached for the old."""
    root = make_manifest(tmp_path / "emo", TRAIN, UNSEEN, 2)
    _add_sketches(root)
    before = load_dataset(cfg(root), size=32)
    with (root / "manifest.csv").open(newline="") as f:
        first = next(csv.DictReader(f))["sketch"]
    _write(root / first, np.pad(_drawing(99), 4, constant_values=255))  # another file size
    after = load_dataset(cfg(root), size=32)
    assert after.fingerprint != before.fingerprint
    # with XDoG the shipped files are not used, so they do not change the key
    assert (load_dataset(cfg(root, sketch="xdog"), size=32).fingerprint
            == load_dataset(cfg(make_manifest(tmp_path / "plain", TRAIN, UNSEEN, 2),
                                sketch="xdog"), size=32).fingerprint)
