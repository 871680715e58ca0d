"""Table 1: test accuracy (mean ± SD over seeds) and average steps per setting and split."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from analysis.aggregate import label, sort_settings
from trainables.columns import SPLITS

TABLE1_COLUMNS = [
    "setting", "gamma", "label", "split", "acc_mean", "acc_sd", "steps_mean", "steps_sd",
    "n_seeds", "iteration_min", "iteration_max",
]  # fmt: skip
SPLIT_TITLES = {
    "seen": "seen",
    "unseen_instance": "unseen instance",
    "unseen_class": "unseen class",
}
NOTE = (
    "Accuracy in % as mean ± SD over seeds (SD in percentage points too; the paper writes its SD "
    "as a fraction: 0.01 there is 1.00 here), average sender steps in brackets."
)


def table1(evals: pd.DataFrame, at: int | None = None) -> pd.DataFrame:
    """One row per (setting, gamma, split), accuracies as fractions.

    Each trial contributes its evaluation at ``at``; a trial that has none there is left out (its
    absence shows in ``n_seeds``). Without ``at``, each trial contributes its last evaluation
    point (``iteration_min``/``iteration_max`` show whether trials stand at different points)."""
    if evals.empty:
        return pd.DataFrame(columns=TABLE1_COLUMNS)
    if at is None:
        last = evals.groupby("trial")["iteration"].transform("max")
        d = evals[evals["iteration"] == last]
    else:
        d = evals[evals["iteration"] == at]
    if d.empty:
        return pd.DataFrame(columns=TABLE1_COLUMNS)
    g = d.groupby(["setting", "gamma", "split"], sort=False)
    out = g.agg(
        acc_mean=("acc", "mean"),
        acc_sd=("acc", "std"),
        steps_mean=("steps", "mean"),
        steps_sd=("steps", "std"),
        n_seeds=("trial", "nunique"),
        iteration_min=("iteration", "min"),
        iteration_max=("iteration", "max"),
    ).reset_index()
    out["label"] = [label(s, g) for s, g in zip(out["setting"], out["gamma"])]
    out["_split"] = out["split"].map({s: i for i, s in enumerate(SPLITS)}).fillna(len(SPLITS))
    out = sort_settings(out.sort_values("_split", kind="stable")).drop(columns="_split")
    return out[TABLE1_COLUMNS]


def cell(acc_mean: float, acc_sd: float, steps_mean: float) -> str:
    """``98.07 ± 1.00 (1.03)``: accuracy and SD in %, steps; ``–`` for an SD of one seed."""
    sd = "–" if acc_sd is None or math.isnan(acc_sd) else f"{100 * acc_sd:.2f}"
    return f"{100 * acc_mean:.2f} ± {sd} ({steps_mean:.2f})"


def to_markdown(table: pd.DataFrame) -> str:
    """The paper's layout: a row per setting, columns seen / unseen instance / unseen class, then
    the seeds behind each cell and the evaluation iteration(s)."""
    head = ["setting", *SPLIT_TITLES.values(), "seeds", "iteration"]
    lines = [f"_{NOTE}_", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    if table.empty:
        return "\n".join([*lines, "| (no evaluations yet) |" + " |" * (len(head) - 1)]) + "\n"
    for name, rows in table.groupby("label", sort=False):
        by = {r.split: r for r in rows.itertuples()}
        cells = [
            cell(by[s].acc_mean, by[s].acc_sd, by[s].steps_mean) if s in by else "–"
            for s in SPLIT_TITLES
        ]
        seeds = sorted({int(r.n_seeds) for r in by.values()})
        lo, hi = int(rows["iteration_min"].min()), int(rows["iteration_max"].max())
        its = str(hi) if lo == hi else f"{lo}–{hi}"
        n = "/".join(str(int(by[s].n_seeds)) if s in by else "0" for s in SPLIT_TITLES)
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {seeds[0] if len(seeds) == 1 else n} | {its} |"
        )
    return "\n".join(lines) + "\n"


def write_csv(table: pd.DataFrame, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    return path
