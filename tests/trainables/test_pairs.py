"""trainables.pairs without a trained pair: which splits a dataset gives an evaluation, the
unseen-class pool of a dataset of other classes, and which two trials may cross-play."""

from __future__ import annotations

import numpy as np
import pytest
from dataset_fakes import SMALL_CFG, cfg, make_manifest, make_reference, make_sketchy

from trainables.config import make_config
from trainables.data import DataError, load_dataset, test_games
from trainables.pairs import evaluation_data, mismatch, unseen_only

TRAIN, UNSEEN = ["ant", "bee", "cat"], ["dog", "eel", "fox"]


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SKETCHSWEEP_CACHE", str(tmp_path / "cache"))


def _trial_cfg(root):
    return make_config(
        "quick", dataset=str(root), canvas_size=32, **{**SMALL_CFG, "unseen_class_per_class": 2}
    )


def test_the_own_dataset_and_one_of_the_same_classes_play_all_three_splits(tmp_path):
    own = make_manifest(tmp_path / "own", TRAIN, UNSEEN, per=1)
    c = _trial_cfg(own)
    ev = evaluation_data(c, None)
    assert ev.splits == ("seen", "unseen_instance", "unseen_class") and "own dataset" in ev.note
    # the reference layout, its category.txt listing the same training classes first
    classes = TRAIN + ["gnu", "hen", "owl"]
    ref = make_reference(tmp_path / "ref", dict.fromkeys(classes, 4), classes)
    ev = evaluation_data(c, cfg(ref, unseen_class_per_class=2), trained=["Ant", "bee", "cat"])
    assert ev.splits == ("seen", "unseen_instance", "unseen_class")
    assert ev.ds.layout == "reference" and "the trial's 3 training classes" in ev.note


def test_other_classes_give_one_unseen_class_pool(tmp_path):
    own = make_manifest(tmp_path / "own", TRAIN, UNSEEN, per=1)
    counts = dict.fromkeys(["ant", "gnu", "hen", "owl", "yak", "elk"], 4)
    sk = make_sketchy(tmp_path / "sketchy", counts)
    data = cfg(sk, unseen_class_per_class=2)
    full = load_dataset(data, size=32)
    ev = evaluation_data(_trial_cfg(own), data, trained=TRAIN)
    assert ev.splits == ("unseen_class",)
    assert "unseen-class games only" in ev.note and "its 5 classes" in ev.note
    assert "(1 training class left out)" in ev.note
    pool = ev.ds.unseen_class
    assert ev.ds.seen is pool and ev.ds.unseen_instance is pool  # one split under three names
    assert sorted(ev.ds.unseen_classes) == ["elk", "gnu", "hen", "owl", "yak"]
    # ant's images are gone, everyone else's kept: its seen + unseen-instance 2 + 2, else 2
    n_of = {c: (4 if c in full.train_classes else 2) for c in counts}
    assert len(pool) == sum(n for c, n in n_of.items() if c != "ant")
    names = [ev.ds.unseen_classes[k] for k in pool.labels]
    assert {c: names.count(c) for c in set(names)} == {c: n for c, n in n_of.items() if c != "ant"}
    assert all(f"/{c}/" in p for c, p in zip(names, pool.paths))  # labels follow the images
    assert ev.ds.fingerprint != full.fingerprint
    games = test_games(ev.ds, "unseen_class")
    assert len(games["sender"]) == len(pool)


def test_a_dataset_of_only_trained_classes_has_nothing_unseen_to_play(tmp_path):
    sk = make_sketchy(tmp_path / "sk", dict.fromkeys(["ant", "bee", "cat", "dog"], 4))
    ds = load_dataset(cfg(sk, train_classes=2, unseen_classes=2, unseen_class_per_class=2), 32)
    with pytest.raises(DataError, match="has no class the pair did not train on"):
        unseen_only(ds, {"ant", "bee", "cat", "dog"})
    pooled, left_out = unseen_only(ds, {"ANT"})  # names compared loosely (splits.norm)
    counts = np.bincount(pooled.unseen_class.labels).tolist()
    assert left_out == 1 and dict(zip(pooled.unseen_classes, counts)) == {
        c: 4 if c in ds.train_classes else 2 for c in ("bee", "cat", "dog")
    }


def test_which_trials_may_cross_play():
    a = make_config("quick", setting="complete")
    assert mismatch(a, make_config("quick", setting="sender-fixed", seed=3, gamma=0.95)) is None
    assert mismatch(a, make_config("quick", setting="one-step", lr=1e-3)) is None
    assert mismatch(a, make_config("quick", canvas_size=32)) == "canvas_size 64 vs 32"
    assert mismatch(a, make_config("quick", strokes_per_step=5)) == "strokes_per_step 1 vs 5"
    assert mismatch(a, make_config("quick", train_classes=5)) == "train_classes 30 vs 5"
