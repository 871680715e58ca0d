"""Symbolicity and semanticity (Table 2) of a trial's final canvases; SPEC section 6. The figures
(t-SNE, Fig. 4; evolution grids, Fig. 5; symbolicity bars) live in convention_plots and are
re-exported here.

Features come from a ``features_fn(arrays, backbone) -> [N, D]``: by default the trial's frozen
pretrained backbone (``trainables.backbones``), or flattened downsampled pixels when the environment
sets ``SKETCHSWEEP_ANALYSIS_FEATURES=pixels`` (no weights needed: a quick look, not the paper's
measure). ``arrays`` are uint8 canvases [N, H, W] or RGB images [N, H, W, 3].
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import pandas as pd

from analysis import stats
from analysis.aggregate import label, over_seeds, sort_settings
from analysis.convention_plots import (  # noqa: F401  (the figures, re-exported)
    evolution_grid,
    one_thread,
    plot_symbolicity,
    tsne_plot,
)
from analysis.load import NoData, Results
from analysis.words import word_vectors
from trainables.config import DataConfig
from trainables.data import load_dataset
from trainables.errors import UserError

FeaturesFn = Callable[[np.ndarray, str], np.ndarray]
VectorsFn = Callable[[list[str]], np.ndarray]
ImagesFn = Callable[[dict[str, Any], dict[str, Any]], tuple[np.ndarray, np.ndarray, list[str]]]
FEATURES_ENV = "SKETCHSWEEP_ANALYSIS_FEATURES"


# ---------------------------------------------------------------- the two measures


def symbolicity(
    features: np.ndarray, labels: np.ndarray, seed: int = 0, test_size: float = 0.3
) -> float:
    """Test accuracy of a linear classifier (logistic regression on standardised features)
    trained on a stratified 70/30 split of ``features`` [N, D] by ``labels`` [N]."""
    from sklearn.linear_model import LogisticRegression  # lazy: scikit-learn is slow to import
    from sklearn.model_selection import train_test_split
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    labels = np.asarray(labels)
    if len(np.unique(labels)) < 2:
        raise NoData("symbolicity needs at least two classes")
    try:
        split = train_test_split(
            features, labels, test_size=test_size, random_state=seed, stratify=labels
        )
    except ValueError:  # a class too small to stratify: plain split
        split = train_test_split(features, labels, test_size=test_size, random_state=seed)
    x_tr, x_te, y_tr, y_te = split
    clf = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
    with one_thread():
        clf.fit(x_tr, y_tr)
        return float(clf.score(x_te, y_te))


def symbolicity_reference(
    features: np.ndarray,
    labels: np.ndarray,
    seed: int = 0,
    train_per_class: int = 7,
    epochs: int = 701,
    lr: float = 1e-4,
    batch: int = 8,
    eval_every: int = 10,
) -> float:
    """The reference's symbolicity (``classification/train.py``): a linear layer with softmax on
    the frozen ``features`` [N, D], trained by Adam (``lr``, betas 0.9/0.999, cross-entropy,
    batches of ``batch``, shuffled) for ``epochs`` epochs on the first ``train_per_class``
    canvases of each class in their order; tested on the rest every ``eval_every`` epochs. It
    returns the best test accuracy seen, as the reference keeps its maximum."""
    import torch  # lazy: torch, only for the reference's measure

    labels = np.asarray(labels)
    classes = np.unique(labels)
    if len(classes) < 2:
        raise NoData("symbolicity needs at least two classes")
    rank = np.zeros(len(labels), np.int64)  # the index of a canvas within its class
    for c in classes:
        rank[labels == c] = np.arange(int((labels == c).sum()))
    train, test = rank < train_per_class, rank >= train_per_class
    if not test.any():
        raise NoData(
            f"the reference's symbolicity needs more than {train_per_class} canvases a class"
        )
    index = {c: i for i, c in enumerate(classes)}
    y = torch.tensor([index[c] for c in labels])
    x = torch.as_tensor(np.asarray(features, np.float32))
    with one_thread():
        gen = torch.Generator().manual_seed(seed)
        torch.manual_seed(seed)
        layer = torch.nn.Linear(x.shape[1], len(classes))
        opt = torch.optim.Adam(layer.parameters(), lr=lr, betas=(0.9, 0.999))
        x_tr, y_tr = x[torch.from_numpy(train)], y[torch.from_numpy(train)]
        x_te, y_te = x[torch.from_numpy(test)], y[torch.from_numpy(test)]
        best = 0.0
        for epoch in range(epochs):
            for rows in torch.randperm(len(x_tr), generator=gen).split(batch):
                opt.zero_grad()
                torch.nn.functional.cross_entropy(layer(x_tr[rows]), y_tr[rows]).backward()
                opt.step()
            if epoch % eval_every == 0:
                with torch.no_grad():
                    acc = (layer(x_te).argmax(1) == y_te).float().mean().item()
                best = max(best, acc)
    return float(best)


def _cosines(x: np.ndarray, pairs: str) -> np.ndarray:
    """Cosine similarity of pairs of rows of ``x`` [C, D]: ``upper`` the pairs i < j,
    [C(C-1)/2]; ``all`` every ordered pair, i = j included, [C * C]."""
    x = x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)
    sim = x @ x.T
    return sim.ravel() if pairs == "all" else sim[np.triu_indices(len(x), k=1)]


def semanticity(
    features: np.ndarray, labels: np.ndarray, class_vectors: np.ndarray, pairs: str = "upper"
) -> float:
    """Pearson r between the class-pair cosine similarities of the per-class mean features and
    those of the class word vectors (``class_vectors`` [C, d], row c = label c), over the pairs
    i < j (``pairs="upper"``) or every ordered pair (``"all"``). Only classes present in
    ``labels`` count. (r of similarities = r of cosine distances 1 - sim.)"""
    from scipy.stats import pearsonr  # lazy: scipy.stats is slow to import

    labels = np.asarray(labels)
    classes = np.unique(labels)
    if len(classes) < 3:
        raise NoData("semanticity needs at least three classes")
    means = np.stack([features[labels == c].mean(axis=0) for c in classes])
    return float(pearsonr(_cosines(means, pairs), _cosines(class_vectors[classes], pairs))[0])


def semanticity_reference(
    features: np.ndarray, labels: np.ndarray, class_vectors: np.ndarray
) -> float:
    """The reference's semanticity (``semantic_correlation``): ``semanticity`` over every
    ordered pair of classes, i = j included (each pair counts twice, and the C diagonal pairs
    are 1 on both sides)."""
    return semanticity(features, labels, class_vectors, pairs="all")


MEASURES: dict[str, tuple[Callable[..., float], Callable[..., float]]] = {
    "ours": (symbolicity, semanticity),
    "reference": (symbolicity_reference, semanticity_reference),
}
"""(symbolicity, semanticity) of each measure; docs/fidelity.md says how the two differ."""


# ---------------------------------------------------------------- features


def backbone_features(
    arrays: np.ndarray, backbone: str, batch: int = 64, weights: str = ""
) -> np.ndarray:
    """Frozen ``backbone`` features [N, D] of uint8 canvases [N, H, W] or images [N, H, W, 3]."""
    import torch  # lazy: torch, only for a backbone's features (pixels need none)

    from trainables.backbones import load_backbone  # lazy: torch

    net = load_backbone(backbone, weights=weights).eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(arrays), batch):
            x = torch.from_numpy(np.ascontiguousarray(arrays[i : i + batch])).float() / 255.0
            x = x.unsqueeze(1) if x.ndim == 3 else x.permute(0, 3, 1, 2)  # [B, 1|3, H, W]
            out.append(net(x).float().reshape(len(x), -1).numpy())
    return np.concatenate(out) if out else np.zeros((0, 0), np.float32)


def pixel_features(arrays: np.ndarray, backbone: str = "", side: int = 16) -> np.ndarray:
    """Grey pixels block-averaged to ``side`` x ``side`` and flattened, [N, side*side]: a cheap
    stand-in for a backbone (tests, machines without weights)."""
    x = np.asarray(arrays, np.float32) / 255.0
    x = x.mean(axis=-1) if x.ndim == 4 else x  # [N, H, W]
    n, h, w = x.shape
    bh, bw = max(h // side, 1), max(w // side, 1)
    x = x[:, : bh * (h // bh), : bw * (w // bw)]
    x = x.reshape(n, h // bh, bh, w // bw, bw).mean(axis=(2, 4))
    return x.reshape(n, -1)


def default_features_fn() -> FeaturesFn:
    """The backbone, or pixels when $SKETCHSWEEP_ANALYSIS_FEATURES is ``pixels``."""
    return pixel_features if os.environ.get(FEATURES_ENV, "") == "pixels" else backbone_features


def default_vectors(names: list[str]) -> np.ndarray:
    """GloVe vectors [N, 50] of class names (``analysis.words``)."""
    return np.asarray(word_vectors(list(names)), np.float64)


def dataset_images(
    meta: dict[str, Any], config: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The seen images uint8 [N, H, W, 3], labels [N] and training class names of the trial's
    dataset (its config's data fields, else the npz meta's dataset) at its canvas size."""
    names = {f.name for f in fields(DataConfig)}
    cfg = {k: v for k, v in config.items() if k in names} or {"dataset": meta["dataset"]}
    size = int(config.get("canvas_size", meta.get("canvas_size", 128)))
    ds = load_dataset(DataConfig(**cfg), size=size)
    return (
        np.asarray(ds.seen.images),
        np.asarray(ds.seen.labels),
        [str(c) for c in ds.train_classes],
    )


# ---------------------------------------------------------------- per trial


@dataclass
class Sketches:
    """Features of one trial's final canvases of the seen games at one evaluation point."""

    trial: str
    setting: str
    seed: int
    gamma: float
    iteration: int
    features: np.ndarray  # [N, D]
    labels: np.ndarray  # [N] training-class index
    class_names: list[str]
    meta: dict[str, Any]


def sketch_trials(results: Results) -> list[str]:
    """Trials with metrics or a sketches folder."""
    return sorted(set(results.trials) | set(results.sketch_trials()))


def sketch_features(
    results: Results, at: int | None = None, features_fn: FeaturesFn | None = None
) -> list[Sketches]:
    """Per trial: features of its canvases at ``at`` (trials without sketches there are left
    out) or at its last readable sketch point."""
    features_fn = features_fn or default_features_fn()
    out = []
    for trial in sketch_trials(results):
        points = results.sketch_points(trial)[::-1]  # last first: fall back if being written
        if at is not None:
            points = [at] if at in points else []
        for it in points:
            try:
                z = results.canvases(trial, it)
            except NoData as e:
                warnings.warn(str(e), stacklevel=2)
                continue
            try:
                keys = results.trial_keys(trial)
            except NoData:
                keys = {k: z["meta"][k] for k in ("setting", "seed", "gamma")}
            feats = np.asarray(features_fn(z["canvases"], z["meta"].get("backbone", "")))
            out.append(
                Sketches(
                    trial,
                    keys["setting"],
                    int(keys["seed"]),
                    float(keys["gamma"]),
                    it,
                    feats,
                    np.asarray(z["labels"]),
                    z["class_names"],
                    z["meta"],
                )
            )
            break
    return out


def _vectors(vectors_fn: VectorsFn, names: Sequence[str], cache: dict) -> np.ndarray | None:
    key = tuple(names)
    if key not in cache:
        try:
            cache[key] = np.asarray(vectors_fn(list(names)), np.float64)
        except Exception as e:
            warnings.warn(
                f"semanticity skipped: no word vectors ({type(e).__name__}: {e})", stacklevel=3
            )
            cache[key] = None
    return cache[key]


def _measures(feats, labels, names, seed, vectors_fn, cache, measure) -> dict[str, float]:
    """Both values of ``measure`` (a key of MEASURES), NaN (with a warning) where one cannot be
    taken."""
    sym_fn, sem_fn = MEASURES[measure]
    vec = _vectors(vectors_fn, names, cache)
    out = {"symbolicity": math.nan, "semanticity": math.nan}
    takes = {"symbolicity": lambda: sym_fn(feats, labels, seed=seed)}
    if vec is not None:
        takes["semanticity"] = lambda: sem_fn(feats, labels, vec)
    for name, take in takes.items():
        try:
            out[name] = take()
        except NoData as e:
            warnings.warn(str(e), stacklevel=3)
    return out


def check_measures(measures: Sequence[str]) -> tuple[str, ...]:
    """``measures`` as a tuple of MEASURES keys; UserError naming the choices otherwise."""
    bad = [m for m in measures if m not in MEASURES]
    if bad or not measures:
        raise UserError(
            f"unknown convention measure {', '.join(bad) or '(none)'}: use "
            + ", ".join(MEASURES)
            + " or both"
        )
    return tuple(dict.fromkeys(measures))


def convention_per_trial(
    results: Results,
    at: int | None = None,
    features_fn: FeaturesFn | None = None,
    vectors_fn: VectorsFn | None = None,
    images_fn: ImagesFn | None = None,
    sketches: list[Sketches] | None = None,
    images: Sketches | None | str = "auto",
    measures: Sequence[str] = ("ours",),
) -> pd.DataFrame:
    """A row per trial and measure (measure, trial, setting, seed, gamma, iteration,
    symbolicity, semanticity), plus reference rows of setting ``images``: the dataset's seen
    images through the same features, once per trial seed (the seed sets the classifier's
    split). The split seed of a trial is its seed. ``sketches`` and ``images`` (None: no
    reference rows) skip recomputing features. ``measures``: keys of MEASURES."""
    measures = check_measures(measures)
    features_fn = features_fn or default_features_fn()
    vectors_fn = vectors_fn or default_vectors
    images_fn = images_fn or dataset_images
    if sketches is None:
        sketches = sketch_features(results, at=at, features_fn=features_fn)
    if isinstance(images, str) and sketches:
        images = reference_images(results, sketches, features_fn, images_fn)
    played = [(s, s.seed, s.trial, s.setting, s.gamma, s.iteration) for s in sketches]
    if isinstance(images, Sketches):
        played += [
            (images, seed, f"images_s{seed}", "images", math.nan, -1)
            for seed in sorted({s.seed for s in sketches}) or [0]
        ]
    cache: dict = {}
    rows = [
        {
            "measure": measure,
            "trial": trial,
            "setting": setting,
            "seed": seed,
            "gamma": gamma,
            "iteration": iteration,
            **_measures(z.features, z.labels, z.class_names, seed, vectors_fn, cache, measure),
        }
        for measure in measures
        for z, seed, trial, setting, gamma, iteration in played
    ]
    return pd.DataFrame(rows, columns=PER_TRIAL_COLUMNS)


PER_TRIAL_COLUMNS = [
    "measure",
    "trial",
    "setting",
    "seed",
    "gamma",
    "iteration",
    "symbolicity",
    "semanticity",
]


def reference_images(
    results: Results,
    sketches: list[Sketches],
    features_fn: FeaturesFn | None = None,
    images_fn: ImagesFn | None = None,
) -> Sketches | None:
    """Features of the dataset's seen images (the dataset and backbone of the first trial in
    ``sketches``) as a Sketches of setting ``images``; None, with a warning, if unavailable."""
    if not sketches:
        return None
    features_fn = features_fn or default_features_fn()
    images_fn = images_fn or dataset_images
    first = sketches[0]
    try:
        images, labels, names = images_fn(first.meta, results.configs.get(first.trial, {}))
        feats = np.asarray(features_fn(images, first.meta.get("backbone", "")))
    except Exception as e:
        warnings.warn(f"images reference skipped: {type(e).__name__}: {e}", stacklevel=2)
        return None
    return Sketches(
        "images", "images", 0, math.nan, -1, feats, np.asarray(labels), list(names), first.meta
    )


def convention_metrics(per_trial: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(symbolicity, semanticity) of ``convention_per_trial``'s rows: per measure and (setting,
    gamma) ``label``, ``mean``, ``sd``, the 95 % bootstrap interval of the mean over seeds
    (``ci_low``, ``ci_high``: stats.bootstrap_ci, NaN below 3 seeds), ``n_seeds`` and the
    evaluation ``iteration`` range; within a measure ``images`` first (its gamma NaN). The
    measures keep the order they have in ``per_trial``."""
    return _aggregate(per_trial, "symbolicity"), _aggregate(per_trial, "semanticity")


AGGREGATE_COLUMNS = [
    "measure",
    "setting",
    "gamma",
    "label",
    "mean",
    "sd",
    "ci_low",
    "ci_high",
    "n_seeds",
    "iteration_min",
    "iteration_max",
]


def _aggregate(per_trial: pd.DataFrame, value: str) -> pd.DataFrame:
    if "measure" not in per_trial:  # rows made by hand, of one measure: ours
        per_trial = per_trial.assign(measure="ours")
    parts = [
        _aggregate_one(d, value).assign(measure=measure)
        for measure, d in per_trial.dropna(subset=[value]).groupby("measure", sort=False)
    ]
    if not parts:
        return pd.DataFrame(columns=AGGREGATE_COLUMNS)
    return pd.concat(parts, ignore_index=True)[AGGREGATE_COLUMNS]


def _aggregate_one(d: pd.DataFrame, value: str) -> pd.DataFrame:
    """One measure's rows ``d`` (none NaN in ``value``) aggregated over seeds."""
    out = over_seeds(d, value, by=("setting", "gamma"))
    g = d.groupby(["setting", "gamma"], dropna=False)
    its = g["iteration"].agg(["min", "max"]).reset_index()
    ci = g[value].apply(lambda x: stats.bootstrap_ci(x.to_numpy()))  # Table 1's, over seeds
    its["ci_low"] = [lo for lo, _ in ci]  # the same groups, in the same order as its
    its["ci_high"] = [hi for _, hi in ci]
    out = out.merge(
        its.rename(columns={"min": "iteration_min", "max": "iteration_max"}),
        on=["setting", "gamma"],
        how="left",
    )
    out["label"] = [label(s, g) for s, g in zip(out["setting"], out["gamma"])]
    out = sort_settings(out)
    images = out["setting"] == "images"
    return pd.concat([out[images], out[~images]], ignore_index=True)
