"""A new participant (``sketchsweep evaluate --newcomer``, trainables/newcomer.py): how fast a
fresh receiver learns to read a sender's canvases, the pretrained sender's (before the game:
iconic line drawings) beside the trained one's (the evolved sketches). A convention a newcomer
learns faster, or to a higher accuracy, than the line drawings is one the game made easier
to learn; one it learns slower was shaped for the pair alone. From a notebook::

    from analysis import evaluated, newcomer
    t = newcomer.table(evaluated.load_evaluated("results/quick").newcomer)
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.aggregate import label, setting_rank, split_title
from trainables.results.columns import NEWCOMER_SENDERS

TABLE_COLUMNS = [
    "setting", "gamma", "label", "sender", "k", "updates", "split", "acc_mean", "acc_sd",
    "n_seeds", "iteration_min", "iteration_max",
]  # fmt: skip


def at_point(rows: pd.DataFrame, at: int | None = None, k: int | None = None) -> pd.DataFrame:
    """Each trial's rows at its checkpoint iteration ``at`` (default its newest), at ``k``
    sender steps (default each trial's largest: the whole drawing its setting allows)."""
    if rows.empty:
        return rows
    d = rows[rows["iteration"] == at] if at is not None else rows[
        rows["iteration"] == rows.groupby("trial")["iteration"].transform("max")]  # fmt: skip
    if d.empty:
        return d
    want = k if k is not None else d.groupby("trial")["k"].transform("max")
    return d[d["k"] == want]


def table(rows: pd.DataFrame, at: int | None = None, k: int | None = None) -> pd.DataFrame:
    """A row per (setting, gamma, sender, updates, split): the newcomer's mean accuracy over
    seeds (fractions), its SD and the seeds, at ``at_point``'s iteration and k."""
    d = at_point(rows, at, k)
    if d.empty:
        return pd.DataFrame(columns=TABLE_COLUMNS)
    g = d.groupby(["setting", "gamma", "sender", "k", "updates", "split"], sort=False)
    out = g.agg(
        acc_mean=("acc", "mean"), acc_sd=("acc", "std"), n_seeds=("trial", "nunique"),
        iteration_min=("iteration", "min"), iteration_max=("iteration", "max"),
    ).reset_index()  # fmt: skip
    out["label"] = [label(s, gm) for s, gm in zip(out["setting"], out["gamma"])]
    rank = {s: i for i, s in enumerate(NEWCOMER_SENDERS)}
    out = out.assign(
        _r=out["setting"].map(lambda s: setting_rank(s)),
        _s=out["sender"].map(rank),
        _p=out["split"].map({"seen": 0, "unseen_instance": 1}).fillna(2),
    )
    out = out.sort_values(["_r", "gamma", "_s", "_p", "updates"], kind="stable")
    return out[TABLE_COLUMNS].reset_index(drop=True)


HEAD = (
    "A fresh receiver (the ceiling probe's: this setting's receiver kind, logit scale and lr) "
    "trained by cross-entropy on the canvases the sender draws, no game played; its accuracy "
    "in % on the fixed test games after each budget of updates, mean ± SD over seeds. "
    "Pretrained: the sender before the game (the line drawings); trained: the same seeds' "
    "senders at the checkpoint. The receiver starts from the same weights and sees the same "
    "games for both."
)


def _cell(mean: float, sd: float) -> str:
    return f"{100 * mean:.2f}" + ("" if np.isnan(sd) else f" ± {100 * sd:.2f}")


def to_markdown(t: pd.DataFrame) -> str:
    """One table per setting: a row per sender, a column per (split, budget), and a row of
    the trained sender's difference from the pretrained one's."""
    if t.empty:
        return "_(no newcomer results)_\n"
    lines = [f"_{HEAD}_", ""]
    for name, d in t.groupby("label", sort=False):
        cols = list(dict.fromkeys(zip(d["split"], d["updates"])))
        ks = sorted(set(d["k"]))
        steps = "sender step" if ks == [1] else "sender steps"
        lines += [f"**{name}** (canvases after {'/'.join(map(str, ks))} {steps})", ""]
        head = ["sender", *(f"{split_title(s)} @{u}" for s, u in cols), "seeds"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        by = {(r.sender, r.split, r.updates): r for r in d.itertuples()}
        for sender in NEWCOMER_SENDERS:
            rs = [by.get((sender, s, u)) for s, u in cols]
            if all(r is None for r in rs):
                continue
            its = sorted({int(r.iteration_max) for r in rs if r is not None})
            who = "pretrained (iteration 0)" if sender == "pretrained" else (
                f"trained (iteration {'/'.join(map(str, its))})")  # fmt: skip
            cells = ["–" if r is None else _cell(r.acc_mean, r.acc_sd) for r in rs]
            n = max(int(r.n_seeds) for r in rs if r is not None)
            lines.append(f"| {who} | " + " | ".join(cells) + f" | {n} |")
        gain = []
        for s, u in cols:
            a, b = by.get(("trained", s, u)), by.get(("pretrained", s, u))
            gain.append("–" if a is None or b is None else
                        f"{100 * (a.acc_mean - b.acc_mean):+.2f} pp".replace("-", "−"))  # fmt: skip
        lines += ["| trained − pretrained | " + " | ".join(gain) + " | |", ""]
    return "\n".join(lines)
