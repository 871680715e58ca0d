"""Figures of the conventions: symbolicity bars, t-SNE of features (Fig. 4), evolution grids (Fig. 5)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.aggregate import seeds  # noqa: E402
from analysis.curves import save_figure  # noqa: E402
from analysis.load import NoData, Results  # noqa: E402


def one_thread():
    """BLAS/OpenMP on one thread: these problems are tiny, and on a few cores the threads'
    spinning makes the probe and t-SNE ~10x slower."""
    from threadpoolctl import threadpool_limits  # lazy: scikit-learn's dependency, not ours

    return threadpool_limits(limits=1)


def symbolicity_figure(df: pd.DataFrame, chance: float | None = None):
    """The figure of ``plot_symbolicity``: a bar per row of ``df`` (``label``, ``mean``, ``sd``,
    ``n_seeds``), an SD bar only where more than one seed, each tick naming its seeds."""
    if df.empty:
        raise NoData("no symbolicity measured")
    fig, ax = plt.subplots(figsize=(max(4, 0.9 * len(df) + 1), 3.5))
    x = np.arange(len(df))
    mean, sd = df["mean"].to_numpy(float), df["sd"].to_numpy(float)
    ax.bar(x, mean, color="tab:blue", alpha=0.8)
    many = (df["n_seeds"].to_numpy() > 1) & ~np.isnan(sd)
    if many.any():
        ax.errorbar(x[many], mean[many], yerr=sd[many], fmt="none", ecolor="black", capsize=3)
    ax.set_xticks(
        x,
        [
            lab if setting == "images" else f"{lab}\n{seeds(n)}"
            for lab, setting, n in zip(df["label"], df.get("setting", df["label"]), df["n_seeds"])
        ],
        rotation=30,
        ha="right",
        fontsize=8,
    )
    if chance:
        ax.axhline(chance, color="grey", ls="--", lw=1, label="chance")
        ax.legend(fontsize=8)
    ax.set(
        ylabel="linear-probe test accuracy",
        ylim=(0, 1),
        title="symbolicity (mean ± SD over seeds)" if many.any() else "symbolicity",
    )
    ax.grid(axis="y", alpha=0.3)
    return fig


def plot_symbolicity(df: pd.DataFrame, out_png: str | Path, chance: float | None = None) -> Path:
    """Bars of symbolicity (mean ± SD over seeds) per setting, as in Fig. 4 of the paper."""
    return save_figure(symbolicity_figure(df, chance), out_png)


def tsne_plot(
    features: np.ndarray,
    labels: np.ndarray,
    class_names: Sequence[str],
    out_png: str | Path,
    title: str,
    seed: int = 0,
) -> Path:
    """2-D t-SNE of ``features`` [N, D] coloured by class, class names at class medians (Fig. 4)."""
    from sklearn.decomposition import PCA  # lazy: scikit-learn is slow to import
    from sklearn.manifold import TSNE

    n = len(features)
    if n < 5:
        raise NoData(f"t-SNE needs at least 5 points, got {n}")
    x = np.asarray(features, np.float64)
    perplexity = float(min(30, max(2, (n - 1) // 3)))
    with one_thread():
        if x.shape[1] > 50 and n > 50:
            x = PCA(n_components=50, random_state=seed).fit_transform(x)
        xy = TSNE(
            n_components=2, perplexity=perplexity, init="pca", random_state=seed
        ).fit_transform(x)
    colours = [*plt.cm.tab20.colors, *plt.cm.tab20b.colors]
    fig, ax = plt.subplots(figsize=(6, 6))
    for i, c in enumerate(np.unique(labels)):
        p = xy[labels == c]
        col = colours[i % len(colours)]
        ax.scatter(p[:, 0], p[:, 1], s=10, color=col)
        name = class_names[c] if c < len(class_names) else str(c)
        ax.annotate(name, np.median(p, axis=0), fontsize=7, color=col, ha="center")
    ax.set(title=title, xticks=[], yticks=[])
    return save_figure(fig, out_png)


def _columns(points: list[int], most: int) -> list[int]:
    """At most ``most`` points, evenly spread, first and last kept."""
    if len(points) <= most:
        return points
    idx = np.unique(np.round(np.linspace(0, len(points) - 1, most)).astype(int))
    return [points[i] for i in idx]


def evolution_grid(
    results: Results,
    trial: str,
    out_png: str | Path,
    instances: Sequence[int] | None = None,
    n_classes: int = 6,
    max_columns: int = 10,
) -> Path:
    """Final canvases (drawn black on white) of fixed seen instances (rows, by ``sender`` index;
    default the first image of each of the first ``n_classes`` classes) over the evaluation
    points of ``trial`` (columns, at most ``max_columns`` evenly spread), as in Fig. 5."""
    arrays: dict[int, dict[str, Any]] = {}
    for it in results.sketch_points(trial):
        try:
            arrays[it] = results.canvases(trial, it)
        except NoData as e:
            warnings.warn(str(e), stacklevel=2)
    if not arrays:
        raise NoData(f"no sketches of {trial} yet")
    points = _columns(sorted(arrays), max_columns)
    first = arrays[points[0]]
    if instances is None:
        labels, sender = first["labels"], first["sender"]
        instances = [int(sender[labels == c].min()) for c in np.unique(labels)[:n_classes]]
    names = first["class_names"]
    name_of = {int(s): names[int(c)] for s, c in zip(first["sender"], first["labels"])}
    fig, axes = plt.subplots(
        len(instances),
        len(points),
        squeeze=False,
        figsize=(1.1 * len(points) + 0.8, 1.1 * len(instances) + 0.4),
    )
    for c, it in enumerate(points):
        z = arrays[it]
        row_of = {int(s): i for i, s in enumerate(z["sender"])}
        for r, inst in enumerate(instances):
            ax = axes[r, c]
            ax.set_xticks([])
            ax.set_yticks([])
            if inst in row_of:
                ax.imshow(255 - z["canvases"][row_of[inst]], cmap="gray", vmin=0, vmax=255)
            if c == 0:
                ax.set_ylabel(name_of.get(inst, str(inst)), fontsize=7)
            if r == 0:
                ax.set_title(str(it), fontsize=7)
    fig.suptitle(f"{trial}: final canvases over iterations", fontsize=9)
    return save_figure(fig, out_png)
