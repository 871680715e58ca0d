"""A dataset given as a URI: read from its per-node mirror, refused in one line when it cannot
be (``s3://`` against moto is tests/sketchsweep/test_s3.py)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from dataset_fakes import _picture, _write, cfg, make_folders, six_classes

from trainables import data
from trainables.data import DataError, load_dataset


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path / "cache"))


# ----------------------------------------------------------------------------- object storage


def test_a_uri_is_read_from_its_mirror_fetched_again_only_where_changed(tmp_path, monkeypatch):
    """A dataset given as a URI (``file://`` here; ``s3://`` in tests/sketchsweep/test_s3.py)
    loads as its folder does, from a mirror that refetches only changed or new files."""
    from trainables import mirror

    root = make_folders(tmp_path / "shapes", six_classes())
    local = load_dataset(cfg(root), size=32)
    copies: list[str] = []
    real_copy = mirror._copy
    monkeypatch.setattr(
        mirror, "_copy", lambda fs, src, dest: (copies.append(src), real_copy(fs, src, dest))
    )
    uri = f"file://{root}"
    ds = load_dataset(cfg(uri), size=32)
    assert (ds.name, ds.root, ds.layout) == ("shapes", uri, "folders")
    assert ds.fingerprint == local.fingerprint  # same files and sizes: same sender, games
    for split in data.SPLITS:
        np.testing.assert_array_equal(ds.split(split).images, local.split(split).images)
    assert len(copies) == 6 * 7 and mirror.mirror_path(uri).is_relative_to(tmp_path / "cache")

    copies.clear()  # unchanged: nothing fetched
    load_dataset(cfg(uri), size=32)
    assert copies == []
    changed = root / "ant" / "img0.png"
    _write(changed, _picture(999))
    time.sleep(0.01)
    (root / "ant" / "img1.png").unlink()
    again = load_dataset(cfg(uri), size=32)
    assert copies == [str(changed)]
    assert not (mirror.mirror_path(uri) / "ant" / "img1.png").exists()  # gone at the source too
    assert again.fingerprint != ds.fingerprint


def test_an_empty_or_unreadable_uri_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match=r"holds no files: upload the dataset folder there"):
        load_dataset(cfg(f"file://{tmp_path / 'empty'}"), size=32)
    with pytest.raises(DataError, match=r"cannot be read .*: check the URI, AWS_ENDPOINT_URL"):
        load_dataset(cfg("nosuchscheme://bucket/x"), size=32)
