"""analysis.stats: bootstrap intervals and permutation tests over seeds, against numbers worked
out by hand, and the comparisons table of report.md."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest

from analysis import stats
from trainables.results.columns import EVAL_TYPES, SPLITS, trial_name


def test_bootstrap_interval_collapses_when_seeds_agree():
    assert stats.bootstrap_ci([0.7, 0.7, 0.7]) == (0.7, 0.7)
    assert stats.bootstrap_ci([0.25] * 6) == (0.25, 0.25)


def test_bootstrap_interval_of_three_is_their_range():
    # {0, 1, 1}: a resample's mean is k/3, k ~ Binomial(3, 2/3). P(k = 0) = 1/27 = 3.7 % and
    # P(k = 3) = 8/27 = 30 %, both above 2.5 %: the 2.5th percentile is 0, the 97.5th is 1.
    assert stats.bootstrap_ci([0, 1, 1]) == pytest.approx((0.0, 1.0), abs=1e-12)
    # any three values: each extreme repeated three times has probability 1/27 > 2.5 %
    assert stats.bootstrap_ci([0.52, 0.61, 0.55]) == pytest.approx((0.52, 0.61), abs=1e-12)


def test_bootstrap_interval_of_four_narrows():
    # {0, 1, 1, 1}: mean k/4, k ~ Binomial(4, 3/4). P(k = 0) = 1/256 = 0.4 % < 2.5 % but
    # P(k <= 1) = 13/256 = 5.1 % > 2.5 %: the 2.5th percentile is 0.25; P(k = 4) = 81/256: 1.
    assert stats.bootstrap_ci([0, 1, 1, 1]) == pytest.approx((0.25, 1.0), abs=1e-12)


def test_bootstrap_interval_near_the_normal_one_for_many_seeds():
    x = np.random.default_rng(5).normal(0.6, 0.05, size=30)
    lo, hi = stats.bootstrap_ci(x)
    half = 1.96 * x.std(ddof=0) / math.sqrt(len(x))  # the bootstrap's SE is the plug-in one
    assert lo == pytest.approx(x.mean() - half, abs=0.2 * half)
    assert hi == pytest.approx(x.mean() + half, abs=0.2 * half)


def test_bootstrap_interval_needs_three_seeds_and_is_reproducible():
    assert all(math.isnan(v) for v in stats.bootstrap_ci([0.5, 0.6]))
    assert all(math.isnan(v) for v in stats.bootstrap_ci([0.5, np.nan, 0.6]))
    assert all(math.isnan(v) for v in stats.bootstrap_ci([]))
    x = [0.3, 0.9, 0.5, 0.4, 0.45]
    assert stats.bootstrap_ci(x) == stats.bootstrap_ci(x[::-1]) == stats.bootstrap_ci(x)
    assert stats.bootstrap_ci(x, seed=1) != stats.bootstrap_ci(x)


def test_permutation_p_exact_by_hand():
    # 20 ways to pick 3 of 6 for A; |mean difference| 3 only for {1,2,3} and {4,5,6}: 2/20
    assert stats.permutation_test([1, 2, 3], [4, 5, 6]) == (pytest.approx(0.1), "exact")
    assert stats.permutation_test([4, 5, 6], [1, 2, 3])[0] == pytest.approx(0.1)
    # A = {1,2,4}: |2 sum_A - 21| / 3 >= 7/3 for sum_A <= 7 ({1,2,3}, {1,2,4}) or >= 14
    # ({4,5,6}, {3,5,6}): 4/20
    assert stats.permutation_test([1, 2, 4], [3, 5, 6])[0] == pytest.approx(0.2)
    # 2 vs 2: 6 relabellings, the observed and its mirror the most extreme: p >= 1/3
    assert stats.permutation_test([1, 2], [3, 4])[0] == pytest.approx(1 / 3)
    assert stats.permutation_test([0.5, 0.6, 0.7], [0.5, 0.6, 0.7])[0] == 1.0
    # unequal sizes, 1 vs 3: 4 relabellings, only the observed one as extreme
    assert stats.permutation_test([10], [1, 2, 3])[0] == pytest.approx(1 / 4)


def test_permutation_p_monte_carlo_when_too_many_relabellings():
    a, b = np.arange(12) / 100, 0.5 + np.arange(12) / 100  # C(24, 12) = 2,704,156 relabellings
    p, method = stats.permutation_test(a, b)
    assert method == "monte carlo" and p == pytest.approx(1 / 10_001)  # (0 hits + 1) / (R + 1)
    assert stats.permutation_test(a, a.copy()) == (1.0, "monte carlo")
    p, method = stats.permutation_test([1, 2, 4], [3, 5, 6], exact_limit=1)
    assert method == "monte carlo" and p == pytest.approx(0.2, abs=0.02)
    assert stats.permutation_test(a, b, exact_limit=1) == stats.permutation_test(a, b)


def test_smallest_p():
    assert stats.smallest_p(2, 2) == Fraction(1, 3)
    assert stats.smallest_p(3, 3) == Fraction(1, 10)
    assert stats.smallest_p(1, 1) == 1
    assert stats.smallest_p(2, 3) == Fraction(1, 10)


def evals_of(accs: dict[tuple[str, float], list[float]], iteration: int = 100) -> pd.DataFrame:
    """Evals rows: seed i of (setting, gamma) at ``iteration`` has accs[i] on seen, and 0.1
    less on unseen instance, 0.2 less on unseen class."""
    rows = []
    for (setting, gamma), values in accs.items():
        for seed, acc in enumerate(values):
            for i, split in enumerate(SPLITS):
                rows.append({
                    "trial": trial_name(setting, seed, gamma), "setting": setting,
                    "seed": seed, "gamma": gamma, "iteration": iteration, "split": split,
                    "acc": acc - 0.1 * i, "steps": 1.0, "games": 300,
                })  # fmt: skip
    return pd.DataFrame(rows, columns=list(EVAL_TYPES))


ACCS = {
    ("complete", 0.85): [0.5, 0.6, 0.7],
    ("complete", 0.95): [0.5, 0.6, 0.7],
    ("max-step", 0.85): [0.8, 0.9, 1.0],
    ("one-step", 0.85): [0.1, 0.2],
}


def test_compare_settings():
    old = evals_of({k: [0.0] * len(v) for k, v in ACCS.items()}, iteration=50)
    ev = pd.concat([old, evals_of(ACCS)], ignore_index=True)
    c = stats.compare_settings(ev)  # seen, each trial's last point (100, not 50)
    pairs = list(zip(c["label_a"], c["label_b"]))
    assert pairs == [
        ("complete", "complete (γ=0.95)"),  # same setting, another gamma
        ("complete", "max-step"),
        ("complete", "one-step"),
        ("max-step", "one-step"),
    ]  # complete (γ=0.95) vs max-step or one-step: both differ, no row
    assert set(c["split"]) == {"seen"}
    r = c.set_index(["label_a", "label_b"])
    cm = r.loc[("complete", "max-step")]
    assert cm["diff"] == pytest.approx(-0.3) and cm["p"] == pytest.approx(0.1)
    assert (cm["n_a"], cm["n_b"], cm["method"]) == (3, 3, "exact")
    assert r.loc[("complete", "complete (γ=0.95)"), "p"] == 1.0
    co = r.loc[("complete", "one-step")]
    assert co["method"] == stats.TOO_FEW and math.isnan(co["p"]) and co["n_b"] == 2
    assert co["diff"] == pytest.approx(0.6 - 0.15) and co["p_min"] == pytest.approx(0.1)

    everything = stats.compare_settings(ev, split=None)
    assert len(everything) == 4 * 3 and list(everything["split"][:3]) == list(SPLITS)
    at50 = stats.compare_settings(ev, split="unseen_class", at=50)
    assert at50["diff"].tolist() == pytest.approx([0.0] * 4, abs=1e-12)
    assert stats.compare_settings(ev, at=7).empty


def test_comparisons_markdown():
    md = stats.to_markdown(stats.compare_settings(evals_of(ACCS), split=None))
    assert (
        "| setting A | setting B | seen: A − B, p | unseen instance: A − B, p "
        "| unseen class: A − B, p | seeds (A vs B) |" in md
    )
    assert "unseen_" not in md
    assert (
        "| complete | max-step | −30.00 pp, p = 0.1 | −30.00 pp, p = 0.1 | −30.00 pp, p = 0.1 "
        "| 3 vs 3 |" in md
    )
    assert "| complete | one-step | +45.00 pp, n too small to tell |" in md
    assert "2 vs 2 seeds the smallest p a relabelling test can give is 1/3" in md
    assert "20,000" in md and "not corrected" in md
    assert "nothing to compare" in stats.to_markdown(stats.compare_settings(evals_of({})))
