"""docs/layout.md and the code's results contract (trainables/columns.py) say the same."""

from __future__ import annotations

import re
from pathlib import Path

from sketchsweep import storage
from trainables import columns

LAYOUT = (Path(__file__).resolve().parents[1] / "docs" / "layout.md").read_text()


def _section(title: str) -> set[str]:
    body = LAYOUT.split(f"## {title}", 1)[1].split("\n## ", 1)[0]
    return set(re.findall(r"`([a-z_0-9]+)`", body))


def test_layout_lists_every_metric_column_and_no_other():
    named = _section("metrics columns")
    keys = {"trial", "setting", "seed", "gamma", "iteration"}
    assert set(columns.METRIC_COLUMNS) <= named
    assert {f.name for f in storage.METRICS_SCHEMA} == keys | set(columns.METRIC_COLUMNS)


def test_layout_lists_every_game_column():
    assert set(columns.GAME_COLUMNS) <= _section("games columns")
    assert set(columns.GAME_COLUMNS) <= {f.name for f in storage.GAMES_SCHEMA}


def test_one_trial_name_everywhere():
    from sketchsweep.grid import trial_name as grid_name
    from sketchsweep.progress import flat_trial_name
    from trainables.config import make_config
    from trainables.trainable import trial_name

    cfg = make_config("quick", setting="one-step", seed=3, gamma=0.95)
    flat = cfg.to_flat()
    assert trial_name(cfg) == grid_name(cfg) == flat_trial_name(flat) == "one-step_s3_g0.95"
    assert f"`{columns.trial_name('complete', 0, 0.85)}`" in LAYOUT
