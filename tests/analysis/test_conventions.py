"""analysis.conventions: the two measures against direct computations, and on a fake experiment."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from analysis_fakes import CLASS_NAMES, N_CLASSES, fake_images, fake_vectors
from scipy.stats import pearsonr

from analysis import conventions as cv
from analysis.load import NoData, load
from trainables.errors import UserError


def test_semanticity_matches_a_direct_computation():
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(5), 4)
    feats = rng.normal(size=(20, 8))
    vectors = rng.normal(size=(7, 50))  # 7 classes named, 5 present
    means = np.stack([feats[labels == c].mean(0) for c in range(5)])
    v = vectors[:5]
    sims_f, sims_w = [], []
    for i in range(5):
        for j in range(i + 1, 5):
            sims_f.append(means[i] @ means[j] / np.linalg.norm(means[i]) / np.linalg.norm(means[j]))
            sims_w.append(v[i] @ v[j] / np.linalg.norm(v[i]) / np.linalg.norm(v[j]))
    expected = pearsonr(sims_f, sims_w)[0]
    assert cv.semanticity(feats, labels, vectors) == pytest.approx(expected)
    # features that are the word vectors themselves: r = 1
    assert cv.semanticity(v[labels], labels, vectors) == pytest.approx(1.0)


def test_symbolicity_separable_and_random():
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(10), 20)
    centres = rng.normal(size=(10, 16)) * 10
    feats = centres[labels] + rng.normal(size=(200, 16))
    assert cv.symbolicity(feats, labels) == pytest.approx(1.0)
    noise = rng.normal(size=(600, 16))
    random_labels = np.repeat(np.arange(3), 200)
    acc = np.mean([cv.symbolicity(noise, random_labels, seed=s) for s in range(3)])
    assert abs(acc - 1 / 3) < 0.1
    with pytest.raises(NoData):
        cv.symbolicity(feats, np.zeros(200))


def test_pixel_features_shape():
    x = np.zeros((4, 32, 32), np.uint8)
    x[:, :2] = 255
    f = cv.pixel_features(x, side=16)
    assert f.shape == (4, 256) and f[0, 0] == pytest.approx(1.0) and f[0, 16] == 0.0
    assert cv.pixel_features(np.zeros((2, 32, 32, 3), np.uint8)).shape == (2, 256)


def test_convention_metrics_on_a_fake_experiment(experiment):
    r = load(experiment)
    per_trial = cv.convention_per_trial(
        r, features_fn=cv.pixel_features, vectors_fn=fake_vectors, images_fn=fake_images
    )
    assert len(per_trial) == 9 + 3  # 9 trials + images once per seed
    assert (per_trial.loc[per_trial["setting"] != "images", "iteration"] == 40).all()
    assert per_trial["symbolicity"].min() == pytest.approx(1.0)  # the fake canvases are separable
    sym, sem = cv.convention_metrics(per_trial)
    assert sym["label"].tolist() == ["images", "complete", "complete (γ=0.95)", "max-step"]
    assert sym["n_seeds"].tolist() == [3, 3, 3, 3]
    s = per_trial[per_trial["trial"].str.startswith("max-step")]["semanticity"]
    row = sem[sem["label"] == "max-step"].iloc[0]
    assert row["mean"] == pytest.approx(s.mean()) and row["sd"] == pytest.approx(s.std(ddof=1))
    # semanticity of one trial, directly
    z = r.canvases("complete_s1_g0.85", 40)
    direct = cv.semanticity(
        cv.pixel_features(z["canvases"]), z["labels"], fake_vectors(CLASS_NAMES)
    )
    got = per_trial.set_index("trial").loc["complete_s1_g0.85", "semanticity"]
    assert got == pytest.approx(direct)


def test_at_picks_that_point_and_drops_trials_without_it(experiment):
    (experiment / "sketches" / "max-step_s1_g0.85" / "iter_20.npz").unlink()
    r = load(experiment)
    sk = cv.sketch_features(r, at=20, features_fn=cv.pixel_features)
    assert len(sk) == 8 and {s.iteration for s in sk} == {20}


def test_a_truncated_npz_falls_back_to_the_previous_point(experiment):
    f = experiment / "sketches" / "complete_s0_g0.85" / "iter_40.npz"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.warns(UserWarning, match="unreadable sketches"):
        sk = cv.sketch_features(load(experiment), features_fn=cv.pixel_features)
    assert {s.trial: s.iteration for s in sk}["complete_s0_g0.85"] == 20


def test_missing_vectors_give_nan_semanticity_with_a_warning(experiment):
    def no_vectors(names):
        raise FileNotFoundError("glove")

    with pytest.warns(UserWarning, match="semanticity skipped"):
        pt = cv.convention_per_trial(
            load(experiment),
            features_fn=cv.pixel_features,
            vectors_fn=no_vectors,
            images_fn=fake_images,
        )
    assert pt["semanticity"].isna().all() and pt["symbolicity"].notna().all()


def test_plots(experiment, tmp_path):
    r = load(experiment)
    out = cv.evolution_grid(r, "complete_s0_g0.85", tmp_path / "evo.png")
    assert out.stat().st_size > 1000
    rng = np.random.default_rng(0)
    labels = np.repeat(np.arange(N_CLASSES), 6)
    out = cv.tsne_plot(rng.normal(size=(36, 8)), labels, CLASS_NAMES, tmp_path / "t.png", "t")
    assert out.stat().st_size > 1000
    with pytest.raises(NoData):
        cv.evolution_grid(r, "nope", tmp_path / "x.png")


def test_backbone_features_of_canvases_with_the_real_backbone():
    x = np.random.default_rng(0).integers(0, 255, size=(3, 32, 32), dtype=np.uint8)
    f = cv.backbone_features(x, "efficientnet_lite0", batch=2)
    assert f.shape[0] == 3 and f.ndim == 2 and np.isfinite(f).all()


def test_default_images_and_vectors_fit_together():
    images, labels, names = cv.dataset_images({"dataset": "emoji40", "canvas_size": 32}, {})
    assert images.dtype == np.uint8 and images.shape[1:] == (32, 32, 3)
    assert len(images) == len(labels) and labels.max() < len(names)
    vec = cv.default_vectors(names)
    assert vec.shape == (len(names), 50)
    assert np.isfinite(cv.semanticity(cv.pixel_features(images), labels, vec))


def test_the_references_semanticity_takes_every_ordered_pair():
    """semantic_correlation in the reference loops cate_i over the classes and cate_j over the
    classes, i = j included, and takes Pearson r of the two lists of cosines."""
    rng = np.random.default_rng(1)
    labels = np.repeat(np.arange(4), 3)
    feats = rng.normal(size=(12, 6))
    vectors = rng.normal(size=(4, 50))
    means = [feats[labels == c].mean(0) for c in range(4)]

    def cos(a, b):
        return a @ b / np.linalg.norm(a) / np.linalg.norm(b)

    x = [cos(vectors[i], vectors[j]) for i in range(4) for j in range(4)]
    y = [cos(means[i], means[j]) for i in range(4) for j in range(4)]
    assert cv.semanticity_reference(feats, labels, vectors) == pytest.approx(pearsonr(x, y)[0])
    # the diagonal (1 on both sides) pulls r up against ours over i < j
    assert cv.semanticity_reference(feats, labels, vectors) > cv.semanticity(
        feats, labels, vectors
    )


def test_the_references_symbolicity_trains_on_seven_a_class_and_keeps_its_best():
    rng = np.random.default_rng(0)
    labels = np.tile(np.arange(5), 10)  # 10 canvases a class, interleaved: 7 train, 3 test
    centres = rng.normal(size=(5, 16)) * 5
    feats = centres[labels] + rng.normal(size=(50, 16))
    assert cv.symbolicity_reference(feats, labels) == pytest.approx(1.0)
    noise = rng.normal(size=(300, 16))
    acc = cv.symbolicity_reference(noise, np.repeat(np.arange(3), 100), epochs=31)
    # the best of 4 test points on 279 canvases of pure noise: above chance by luck only
    assert 1 / 3 - 0.05 < acc < 1 / 3 + 0.15
    with pytest.raises(NoData, match="more than 7"):
        cv.symbolicity_reference(feats[:35], labels[:35])


def test_both_measures_side_by_side_on_a_fake_experiment(experiment):
    r = load(experiment)
    with pytest.warns(UserWarning, match="needs more than 7 canvases a class"):
        per_trial = cv.convention_per_trial(
            r,
            features_fn=cv.pixel_features,
            vectors_fn=fake_vectors,
            images_fn=fake_images,
            measures=("ours", "reference"),
        )
    assert per_trial["measure"].value_counts().to_dict() == {"ours": 12, "reference": 12}
    ref = per_trial[per_trial["measure"] == "reference"].set_index("trial")
    z = r.canvases("complete_s1_g0.85", 40)
    direct = cv.semanticity_reference(
        cv.pixel_features(z["canvases"]), z["labels"], fake_vectors(CLASS_NAMES)
    )
    assert ref.loc["complete_s1_g0.85", "semanticity"] == pytest.approx(direct)
    # the fake trials draw too few canvases a class for the reference's 7-a-class split
    assert ref["symbolicity"].isna().all()
    sym, sem = cv.convention_metrics(per_trial)
    assert sym["measure"].tolist() == ["ours"] * 4
    assert sem["measure"].tolist() == ["ours"] * 4 + ["reference"] * 4
    with pytest.raises(UserError, match="unknown convention measure word2vec"):
        cv.convention_per_trial(r, measures=("word2vec",))


def test_table2_intervals_against_hand_computed_numbers():
    """Table 2 (and the symbolicity table) carry Table 1's bootstrap interval over seeds: at 3
    seeds the range of the three, at {0, 1, 1, 1} [0.25, 1] (tests/analysis/test_stats.py
    works both out), none below 3 seeds."""
    from analysis.report import _table_md

    rows = [("complete", 0.85, [0.2, 0.5, 0.3]), ("max-step", 0.85, [0.0, 1.0, 1.0, 1.0]),
            ("one-step", 0.85, [0.4, 0.6]), ("images", math.nan, [0.7, 0.7, 0.7])]  # fmt: skip
    per_trial = pd.DataFrame(
        [{"trial": f"{s}_s{i}", "setting": s, "seed": i, "gamma": g, "iteration": 40,
          "symbolicity": v, "semanticity": v} for s, g, vs in rows for i, v in enumerate(vs)]
    )  # fmt: skip
    sym, sem = cv.convention_metrics(per_trial)
    got = sem.set_index("label")[["ci_low", "ci_high"]]
    assert got.loc["complete"].tolist() == pytest.approx([0.2, 0.5], abs=1e-12)
    assert got.loc["max-step"].tolist() == pytest.approx([0.25, 1.0], abs=1e-12)
    assert got.loc["images"].tolist() == pytest.approx([0.7, 0.7])
    assert got.loc["one-step"].isna().all()
    md = _table_md(sem, "correlation")
    assert "| complete | 0.33 ± 0.15 [0.20, 0.50] | 3 | 40 |" in md  # SD of 0.2, 0.5, 0.3
    assert "| one-step | 0.50 ± 0.14 | 2 | 40 |" in md
