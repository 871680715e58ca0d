"""Cross-play (``sketchsweep evaluate --cross``): how private each pair's convention is.

For the trials of one (setting, gamma), the sender of seed i plays with the receiver of seed j
on the seen test games. The diagonal is each pair itself; off it, a receiver reads a sender it
never played with. A convention shared by the seeds keeps the off-diagonal accuracy near the
diagonal's; a private one drops it towards chance (1/M). Across settings (``--cross all``),
the matrix of settings gives, for complete's sender with sender-fixed's receiver and the like,
the mean over every pair of trials of the two (a trial never with itself). From a notebook::

    from analysis import crossplay, evaluated
    cross = evaluated.load_evaluated("results/quick").cross
    crossplay.summary(cross)                   # a row per (setting, gamma)
    acc, steps = crossplay.matrices(cross)[("complete", 0.85)]
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analysis.aggregate import label, setting_rank  # noqa: E402
from analysis.curves import save_figure  # noqa: E402

SUMMARY_COLUMNS = [
    "setting", "gamma", "label", "n_seeds", "iteration", "self_acc", "other_acc", "gap",
    "self_steps", "other_steps", "n_other",
]  # fmt: skip


def at_point(cross: pd.DataFrame, at: int | None = None) -> pd.DataFrame:
    """The rows of one point per (sender, receiver): at the sender's iteration ``at``, or
    each pair's newest."""
    if cross.empty:
        return cross
    if at is not None:
        return cross[cross["sender_iteration"] == at]
    keys = ["sender_trial", "receiver_trial", "split"]
    newest = cross.groupby(keys)["sender_iteration"].transform("max")
    return cross[cross["sender_iteration"] == newest]


def _within(cross: pd.DataFrame) -> pd.DataFrame:
    same = (cross["sender_setting"] == cross["receiver_setting"]) & np.isclose(
        cross["sender_gamma"], cross["receiver_gamma"]
    )
    return cross[same & (cross["split"] == "seen")]


def _keys(d: pd.DataFrame) -> list[tuple[str, float]]:
    pairs = d[["sender_setting", "sender_gamma"]].drop_duplicates().itertuples(index=False)
    return sorted(((s, float(g)) for s, g in pairs), key=lambda k: (setting_rank(k[0]), k[1]))


def matrices(
    cross: pd.DataFrame, at: int | None = None
) -> dict[tuple[str, float], tuple[pd.DataFrame, pd.DataFrame]]:
    """Per (setting, gamma): (accuracy, steps), each a DataFrame of sender seed (rows) by
    receiver seed (columns), NaN where a pair was not played."""
    d = _within(at_point(cross, at))
    out = {}
    for s, g in _keys(d):
        part = d[(d["sender_setting"] == s) & np.isclose(d["sender_gamma"], g)]
        seeds = sorted(set(part["sender_seed"]) | set(part["receiver_seed"]))
        mats = [
            part.pivot_table(index="sender_seed", columns="receiver_seed", values=v)
            .reindex(index=seeds, columns=seeds)
            .rename_axis(index="sender seed", columns="receiver seed")
            for v in ("acc", "steps")
        ]
        out[(s, g)] = (mats[0], mats[1])
    return out


def summary(cross: pd.DataFrame, at: int | None = None) -> pd.DataFrame:
    """A row per (setting, gamma): seeds, the iteration(s), the mean accuracy and steps on the
    diagonal (``self_``) and off it (``other_``, over ``n_other`` pairs), ``gap`` = self -
    other (accuracies as fractions)."""
    d = _within(at_point(cross, at))
    rows = []
    for (s, g), (acc, steps) in matrices(cross, at).items():
        diag = np.eye(len(acc), dtype=bool)
        a, st = acc.to_numpy(), steps.to_numpy()
        its = d[(d["sender_setting"] == s) & np.isclose(d["sender_gamma"], g)]["sender_iteration"]
        lo, hi = int(its.min()), int(its.max())
        self_acc, other_acc = np.nanmean(a[diag]), _mean(a[~diag])
        rows.append({
            "setting": s, "gamma": g, "label": label(s, g), "n_seeds": len(acc),
            "iteration": str(hi) if lo == hi else f"{lo}–{hi}", "self_acc": self_acc,
            "other_acc": other_acc, "gap": self_acc - other_acc,
            "self_steps": np.nanmean(st[diag]), "other_steps": _mean(st[~diag]),
            "n_other": int(np.isfinite(a[~diag]).sum()),
        })  # fmt: skip
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def _mean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else float("nan")


def settings_matrix(cross: pd.DataFrame, at: int | None = None) -> pd.DataFrame:
    """Sender's (setting, gamma) label (rows) by receiver's (columns): the mean seen accuracy
    over every pair of two different trials (so a setting with itself is its off-diagonal
    mean); empty unless some pair crosses settings."""
    d = at_point(cross, at)
    d = d[(d["split"] == "seen") & (d["sender_trial"] != d["receiver_trial"])]
    if len(_within(d)) == len(d):  # no pair crosses settings (or none at all)
        return pd.DataFrame()
    sides = {
        side: list(zip(d[f"{side}_setting"], d[f"{side}_gamma"].astype(float)))
        for side in ("sender", "receiver")
    }
    d = d.assign(**{side: [label(s, g) for s, g in keys] for side, keys in sides.items()})
    both = sorted(set(sides["sender"]) | set(sides["receiver"]),
                  key=lambda k: (setting_rank(k[0]), k[1]))  # fmt: skip
    order = list(dict.fromkeys(label(s, g) for s, g in both))
    m = d.pivot_table(index="sender", columns="receiver", values="acc")
    m = m.reindex(index=[o for o in order if o in m.index],
                  columns=[o for o in order if o in m.columns])  # fmt: skip
    return m.rename_axis(index="sender's setting", columns="receiver's setting")


def heatmap(
    acc: pd.DataFrame, path: str | Path, title: str, steps: pd.DataFrame | None = None
) -> Path:
    """``acc`` (rows x columns, fractions) as a heat map from 0 to 1, each cell written as a
    percentage (and its mean steps under it where ``steps`` is given)."""
    a = acc.to_numpy(dtype=float)
    fig, ax = plt.subplots(figsize=(1.2 + 0.9 * a.shape[1], 1.0 + 0.8 * a.shape[0]))
    im = ax.imshow(a, vmin=0, vmax=1, cmap="viridis")
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not np.isfinite(a[i, j]):
                continue
            text = f"{100 * a[i, j]:.0f}%"
            if steps is not None and np.isfinite(steps.iat[i, j]):
                text += f"\n{steps.iat[i, j]:.1f} st"
            ax.text(j, i, text, ha="center", va="center", fontsize=8,
                    color="white" if a[i, j] < 0.6 else "black")  # fmt: skip
    names = [str(c) for c in acc.columns]
    turn = max(map(len, names), default=0) > 3  # setting names, not seeds
    ax.set_xticks(
        range(a.shape[1]), names, rotation=30 if turn else 0, ha="right" if turn else "center"
    )
    ax.set_yticks(range(a.shape[0]), [str(r) for r in acc.index])
    ax.set_xlabel(str(acc.columns.name or "receiver"))
    ax.set_ylabel(str(acc.index.name or "sender"))
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046, label="seen accuracy")
    return save_figure(fig, path)


HEAD = (
    "Each seed's sender with each seed's receiver of the same setting and gamma, on the seen "
    "test games, greedy: the diagonal is each pair itself, off it a receiver reads a sender it "
    "never played with. Accuracy in %, mean sender steps in parentheses."
)


def to_markdown(summ: pd.DataFrame) -> str:
    """The summary as a table: diagonal and off-diagonal accuracy and steps side by side."""
    if summ.empty:
        return "_(no cross-play of two seeds of one setting)_\n"
    lines = [f"_{HEAD}_", "",
             "| setting | seeds | iteration | the pair itself | another seed's pair | gap |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in summ.itertuples():
        other = "–" if np.isnan(r.other_acc) else f"{100 * r.other_acc:.2f} ({r.other_steps:.2f})"
        gap = "–" if np.isnan(r.gap) else f"{100 * r.gap:+.2f} pp".replace("-", "−")
        lines.append(
            f"| {r.label} | {r.n_seeds} | {r.iteration} | {100 * r.self_acc:.2f} "
            f"({r.self_steps:.2f}) | {other} | {gap} |"
        )
    return "\n".join(lines) + "\n"


def matrix_markdown(m: pd.DataFrame) -> str:
    """The matrix of settings as a table: sender's setting (rows) by receiver's, in %."""
    head = ["sender \\ receiver", *map(str, m.columns)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, row in m.iterrows():
        cells = ["–" if np.isnan(v) else f"{100 * v:.2f}" for v in row]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
