"""``sketchsweep compare DIR [DIR ...]``: single trials side by side, a line per folder.

Each DIR is a results folder (``sketchsweep trial --out DIR``, or a sweep's folder, whose
trials each get their own line). For a probe or a handful of runs that differ in one field,
where ``analyze``'s mean ± SD over seeds would mix what should stay apart. It writes one
figure per value (validation accuracy, steps, the first step's pi_R(wait)) and a markdown
table: the test games at each trial's last evaluation point, its best validation accuracy
and where, the mean of its last five, and its last pi_R(wait) at step 1. A search's trials
are named by their point and seed and listed point by point; one its scheduler stopped early
says so.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.aggregate import split_title
from analysis.load import NoData, load
from trainables.errors import UserError
from trainables.results.columns import SPLITS

VALUES = ("val_acc", "val_steps", "val_wait_first")
LAST = 5
"""Validation points averaged at the end of each trial."""


def runs(folders: Sequence[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(metrics, evals) of every trial in ``folders``; ``run`` names a line: the folder's name,
    and the trial's where a folder holds several."""
    metrics, evals = [], []
    for folder in folders:
        r = load(folder)
        if r.metrics.empty:
            raise UserError(f"{folder} has no metrics yet: pass a folder a trial has written to")
        several = r.metrics["trial"].nunique() > 1
        name = Path(str(folder).rstrip("/")).name
        stopped_at = {t: mark.get("iteration") for t, mark in r.stopped.items()}
        for frame, out in ((r.metrics, metrics), (r.evals, evals)):
            trial = frame["trial"]
            if r.points:  # load folded the point into the setting
                trial = frame["setting"] + " s" + frame["seed"].astype(str)
            run = name + ("/" + trial if several else "")
            stopped = frame["trial"].map(stopped_at)
            out.append(frame.assign(run=run, stopped=stopped).sort_values("run", kind="stable"))
    return pd.concat(metrics, ignore_index=True), pd.concat(evals, ignore_index=True)


def summary(metrics: pd.DataFrame, evals: pd.DataFrame) -> pd.DataFrame:
    """A row per run: its last iteration, the three test splits at its last evaluation point
    (accuracy and steps), the best validation accuracy and its iteration, the mean of the last
    LAST validation points, and the last validation pi_R(wait) at step 1."""
    rows = []
    for label, m in metrics.groupby("run", sort=False):
        v = m.dropna(subset=["val_acc"]).sort_values("iteration")
        row: dict[str, Any] = {"run": label, "iteration": int(m["iteration"].max())}
        row["stopped"] = m["stopped"].notna().any() if "stopped" in m else False
        e = evals[evals["run"] == label]
        at = int(e["iteration"].max()) if not e.empty else math.nan
        row["tested_at"] = at
        for split in SPLITS:
            hit = e[(e["iteration"] == at) & (e["split"] == split)]
            row[f"{split}_acc"] = float(hit["acc"].iloc[0]) if len(hit) else math.nan
            row[f"{split}_steps"] = float(hit["steps"].iloc[0]) if len(hit) else math.nan
        if not v.empty:
            best = v.loc[v["val_acc"].idxmax()]
            row.update(best_val=float(best["val_acc"]), best_at=int(best["iteration"]),
                       last_val=float(v["val_acc"].tail(LAST).mean()),
                       last_wait_first=float(v["val_wait_first"].iloc[-1]))
        rows.append(row)
    return pd.DataFrame(rows)


def to_markdown(table: pd.DataFrame) -> str:
    """The summary as a markdown table, accuracies in percent, steps in brackets."""
    head = ["run", "iteration", *(f"{split_title(s)} (tested at)" for s in SPLITS), "best val (at)",
            f"last {LAST} val", "pi_R(wait) step 1"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.itertuples():
        cells = [r.run, f"{r.iteration}{' (stopped early)' if r.stopped else ''}"]
        for s in SPLITS:
            acc, steps = getattr(r, f"{s}_acc"), getattr(r, f"{s}_steps")
            cells.append("–" if math.isnan(acc) else f"{100 * acc:.2f} ({steps:.2f}) @{r.tested_at}")
        best = getattr(r, "best_val", math.nan)
        cells.append("–" if math.isnan(best) else f"{best:.3f} ({r.best_at})")
        cells.append(_num(getattr(r, "last_val", math.nan)))
        cells.append(_num(getattr(r, "last_wait_first", math.nan)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    return "–" if math.isnan(x) else f"{x:.3f}"


def plot(metrics: pd.DataFrame, value: str, out_png: Path) -> Path:
    """``value`` over iterations, a line per run."""
    from analysis.curves import YLABELS, plt, save_figure  # lazy: matplotlib, kept off --help

    d = metrics.dropna(subset=[value])
    if d.empty:
        raise NoData(f"no {value} measured yet")
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, m in d.groupby("run", sort=False):
        m = m.sort_values("iteration")
        ax.plot(m["iteration"], m[value], label=label, lw=1.3)
    name = YLABELS.get(value, value)
    ax.set(xlabel="iteration", ylabel=name, title=f"{name}, a line per trial")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, out_png)


def run(args: argparse.Namespace) -> int:
    metrics, evals = runs(args.folders)
    table = summary(metrics, evals)
    prefix = Path(args.out)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    text = to_markdown(table)
    Path(f"{prefix}.md").write_text(text)
    print(text, end="")
    for value in VALUES:
        try:
            print(f"wrote {plot(metrics, value, Path(f'{prefix}_{value}.png'))}")
        except NoData as e:
            print(f"no {value} figure: {e}")
    print(f"wrote {prefix}.md")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``compare`` on a ``parser.add_subparsers()`` object; sets ``func=run``."""
    p = subparsers.add_parser(
        "compare", help="single trials side by side: a line per folder, a summary table",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("folders", nargs="+", metavar="DIR", help="trial or sweep results folders")
    p.add_argument("--out", required=True, metavar="PREFIX",
                   help="writes PREFIX.md and PREFIX_<value>.png (val_acc, val_steps, "
                        "val_wait_first)")
    p.set_defaults(func=run)
    return p
