"""Statistics over seeds: bootstrap intervals of a mean, and permutation tests between settings.

Both are over seeds, a trial's accuracy at its evaluation point one value, and reproducible: the
resampling RNG has a fixed seed, so a report reads the same each time it is written. From a
notebook::

    from analysis import stats
    stats.compare_settings(results.evals, split="seen")   # a row per pair of settings
    stats.bootstrap_ci([0.54, 0.56, 0.58])                # (low, high) of the mean
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import pandas as pd

from analysis.aggregate import at_point, label, setting_rank, split_title
from trainables.results.columns import SPLITS

LEVEL = 0.95
RESAMPLES = 10_000
"""Bootstrap resamples, and the relabellings a Monte Carlo permutation test draws."""
SEED = 0
"""Seed of the resampling RNG (numpy's default_rng)."""
MIN_SEEDS = 3
"""Fewest seeds on a side for an interval or a p-value."""
EXACT_LIMIT = 20_000
"""A permutation test enumerates every relabelling when there are at most this many."""
TOO_FEW = "n too small to tell"

COMPARISON_COLUMNS = [
    "setting_a", "gamma_a", "label_a", "setting_b", "gamma_b", "label_b", "split", "n_a", "n_b",
    "mean_a", "mean_b", "diff", "p", "p_min", "method",
]  # fmt: skip


def _values(values: Sequence[float]) -> np.ndarray:
    x = np.asarray(values, np.float64).ravel()
    return x[~np.isnan(x)]


def bootstrap_ci(
    values: Sequence[float],
    level: float = LEVEL,
    resamples: int = RESAMPLES,
    seed: int = SEED,
    min_n: int = MIN_SEEDS,
) -> tuple[float, float]:
    """(low, high): the percentile bootstrap interval of the mean of ``values`` (NaNs dropped),
    ``resamples`` resamples with replacement from a ``default_rng(seed)``; (NaN, NaN) with fewer
    than ``min_n`` values. The values are sorted first, so their order does not matter.

    With n values each extreme is resampled n times with probability n**-n: at n = 3 that is
    1/27 > 2.5 %, so the 95 % interval is exactly the range of the three; it narrows from 4 up."""
    x = np.sort(_values(values))
    if len(x) < max(min_n, 1):
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(resamples, len(x)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(np.clip(lo, x[0], x[-1])), float(np.clip(hi, x[0], x[-1]))


def smallest_p(n_a: int, n_b: int) -> Fraction:
    """The smallest two-sided p an exact permutation test of n_a vs n_b distinct values can
    give: the observed split and, for equal sizes, its mirror, out of C(n_a + n_b, n_a)
    relabellings (2 vs 2: 1/3; 3 vs 3: 1/10)."""
    if n_a < 1 or n_b < 1:
        return Fraction(1)
    return min(Fraction(2 if n_a == n_b else 1, math.comb(n_a + n_b, n_a)), Fraction(1))


def permutation_test(
    a: Sequence[float],
    b: Sequence[float],
    exact_limit: int = EXACT_LIMIT,
    resamples: int = RESAMPLES,
    seed: int = SEED,
) -> tuple[float, str]:
    """(p, method): the two-sided permutation test of mean(a) - mean(b) (NaNs dropped).

    p is the share of relabellings of the pooled values into groups of len(a) and len(b) whose
    |difference of means| is at least the observed one. ``exact``: every relabelling, when
    there are at most ``exact_limit``; else ``monte carlo``: ``resamples`` random ones from a
    ``default_rng(seed)``, p = (hits + 1) / (resamples + 1) (the observed labelling counted)."""
    a, b = _values(a), _values(b)
    if len(a) == 0 or len(b) == 0:
        return math.nan, "no values"
    pooled = np.concatenate([a, b])
    n, na = len(pooled), len(a)
    total, whole = math.comb(n, na), pooled.sum()
    observed = abs(a.mean() - b.mean())
    tol = 1e-9 * max(1.0, float(np.abs(pooled).max()))  # the same split, summed in another order

    def stats(idx: np.ndarray) -> np.ndarray:
        s = pooled[idx].sum(axis=1)
        return np.abs(s / na - (whole - s) / (n - na))

    if total <= exact_limit:
        idx = np.fromiter(
            itertools.chain.from_iterable(itertools.combinations(range(n), na)),
            np.int64,
            count=total * na,
        ).reshape(total, na)
        return float((stats(idx) >= observed - tol).mean()), "exact"
    rng = np.random.default_rng(seed)
    idx = rng.permuted(np.tile(np.arange(n), (resamples, 1)), axis=1)[:, :na]
    hits = int((stats(idx) >= observed - tol).sum())
    return (hits + 1) / (resamples + 1), "monte carlo"


def compare_settings(
    evals: pd.DataFrame,
    split: str | None = "seen",
    at: int | None = None,
    min_n: int = MIN_SEEDS,
) -> pd.DataFrame:
    """A row per pair of (setting, gamma) that share their gamma or their setting, and per test
    split (``split``; None: all three): the mean accuracy over seeds of each (as fractions),
    ``diff`` = mean_a - mean_b, and the permutation test's ``p`` (``permutation_test``) with its
    ``method``; p NaN and method TOO_FEW where either side has fewer than ``min_n`` seeds.
    ``p_min``: the smallest p an exact test of those sizes can give. Settings in the paper's
    order (a before b). Which evaluation point: Table 1's rule (``at``, else each trial's last).
    """
    d = at_point(evals, at)
    if split is not None and not d.empty:
        d = d[d["split"] == split]
    if d.empty:
        return pd.DataFrame(columns=COMPARISON_COLUMNS)
    keys = sorted(
        d[["setting", "gamma"]].drop_duplicates().itertuples(index=False),
        key=lambda k: (setting_rank(k[0]), k[1]),
    )
    splits = [s for s in SPLITS if s in set(d["split"])] + sorted(set(d["split"]) - set(SPLITS))
    acc = {k: g["acc"].to_numpy() for k, g in d.groupby(["setting", "gamma", "split"])}
    rows = []
    for (sa, ga), (sb, gb) in itertools.combinations(keys, 2):
        if sa != sb and not math.isclose(ga, gb):
            continue
        for s in splits:
            a, b = acc.get((sa, ga, s)), acc.get((sb, gb, s))
            if a is None or b is None:
                continue
            na, nb = len(a), len(b)
            if min(na, nb) < min_n:
                p, method = math.nan, TOO_FEW
            else:
                p, method = permutation_test(a, b)
            rows.append({
                "setting_a": sa, "gamma_a": ga, "label_a": label(sa, ga),
                "setting_b": sb, "gamma_b": gb, "label_b": label(sb, gb), "split": s,
                "n_a": na, "n_b": nb, "mean_a": float(a.mean()), "mean_b": float(b.mean()),
                "diff": float(a.mean() - b.mean()), "p": p,
                "p_min": float(smallest_p(na, nb)), "method": method,
            })  # fmt: skip
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def _fraction(f: Fraction) -> str:
    return str(f) if f.denominator <= 1000 else f"{float(f):.2g}"


COMPARISON_HEAD = (
    "Difference in mean test accuracy over seeds, A − B in percentage points (positive: A "
    "higher), at Table 1's evaluation points, for each pair of settings at the same gamma and "
    "each setting between its gammas, with the two-sided permutation-test p-value over seeds."
)


def comparison_note(min_n: int = MIN_SEEDS) -> str:
    """The method, as the note under the comparisons table says it."""
    small = ", ".join(f"{n} vs {n}: {_fraction(smallest_p(n, n))}" for n in range(min_n, min_n + 3))
    return (
        "p: the share of relabellings of the seeds between A and B whose difference of means is "
        f"at least as large, every relabelling when there are at most {EXACT_LIMIT:,} (p =), "
        f"else {RESAMPLES:,} random ones (p ≈, RNG seed {SEED}, p = (hits + 1) / "
        f'{RESAMPLES + 1:,}). "{TOO_FEW}" where a side has fewer than {min_n} seeds: with 2 vs '
        f"2 seeds the smallest p a relabelling test can give is {_fraction(smallest_p(2, 2))}, "
        f"whatever the accuracies (then {small}). The p-values are not corrected for the "
        "number of pairs."
    )


def to_markdown(comp: pd.DataFrame, min_n: int = MIN_SEEDS) -> str:
    """The comparisons as a table: a row per pair, a column per split (in words): the
    difference in percentage points and its p (or TOO_FEW), then the seeds on each side; the
    method in a note under it."""
    lines = [f"_{COMPARISON_HEAD}_", ""]
    if comp.empty:
        lines.append("_(nothing to compare: fewer than two settings (or gammas) with evaluations)_")
        return "\n".join(lines) + "\n"
    splits = list(dict.fromkeys(comp["split"]))
    head = ["setting A", "setting B", *(f"{split_title(s)}: A − B, p" for s in splits)]
    head.append("seeds (A vs B)")
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, rows in comp.groupby(["label_a", "label_b"], sort=False):
        by = {r.split: r for r in rows.itertuples()}
        cells = []
        for s in splits:
            if s not in by:
                cells.append("–")
                continue
            r = by[s]
            diff = f"{100 * r.diff:+.2f} pp".replace("-", "−")
            if r.method == TOO_FEW:
                cells.append(f"{diff}, {TOO_FEW}")
            else:
                cells.append(f"{diff}, p {'=' if r.method == 'exact' else '≈'} {r.p:.3g}")
        n = list(dict.fromkeys(f"{r.n_a} vs {r.n_b}" for r in by.values()))
        first = next(iter(by.values()))
        lines.append(
            f"| {first.label_a} | {first.label_b} | " + " | ".join(cells) + f" | {'/'.join(n)} |"
        )
    return "\n".join([*lines, "", f"_{comparison_note(min_n)}_"]) + "\n"
