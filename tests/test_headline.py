"""analysis.headline's page tables: a trial at gamma 0.95 is named by its gamma, and the
contrast's targets count only the trials at the paper's gamma 0.85."""

from __future__ import annotations

import pandas as pd

from analysis.headline import targets, to_markdown


def _row(setting: str, seed: int, gamma: float, seen: float) -> dict:
    return {
        "trial": f"{setting}_s{seed}_g{gamma}", "setting": setting, "seed": seed, "gamma": gamma,
        "iteration": 1200, "seen": seen, "unseen_instance": 0.5, "unseen_class": 0.25,
        "steps": 2.5, "steps_first": 2.0, "steps_peak": 4.0, "steps_last": 2.5,
        "rise_and_fall": True,
    }  # fmt: skip


TABLE = pd.DataFrame([
    _row("complete", 0, 0.85, 0.877),
    _row("complete", 0, 0.95, 0.500),
    _row("complete", 1, 0.95, 0.900),
    _row("one-step", 0, 0.85, 0.060),
])  # fmt: skip


def test_a_trial_at_another_gamma_is_named_by_it():
    lines = to_markdown(TABLE).splitlines()[2:]
    assert [line.split(" | ")[0] for line in lines] == [
        "| complete", "| complete (γ=0.95)", "| complete (γ=0.95)", "| one-step",
    ]  # fmt: skip
    assert lines[1] == (
        "| complete (γ=0.95) | 0 | 1200 | 50.0 | 50.0 | 25.0 | 2.50 | 2.00 / 4.00 / 2.50 | yes |"
    )


def test_targets_count_only_the_papers_gamma():
    assert targets(TABLE) == (
        "Targets: complete >= 80 % seen on 1 of 1 seeds run (met: 0); "
        "one-step <= 45 % seen on 1 of 1 seeds run (met: 0)."
    )
    assert targets(TABLE[TABLE["gamma"] == 0.95]) == ""
    assert targets(TABLE.iloc[:0]) == ""
