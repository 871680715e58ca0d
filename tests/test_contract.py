"""docs/layout.md and the code's results contract (trainables/results/columns.py) say the same."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from trainables.results import columns, storage

LAYOUT = (Path(__file__).resolve().parents[1] / "docs" / "layout.md").read_text()


def _section(title: str) -> set[str]:
    body = LAYOUT.split(f"## {title}", 1)[1].split("\n## ", 1)[0]
    return set(re.findall(r"`([a-z_0-9]+)`", body))


@pytest.mark.parametrize(
    "section,types,schema",
    [
        ("metrics columns", columns.METRIC_TYPES, storage.METRICS_SCHEMA),
        ("evals columns", columns.EVAL_TYPES, storage.EVALS_SCHEMA),
        ("games columns", columns.GAME_TYPES, storage.GAMES_SCHEMA),
        ("crossplay columns", columns.CROSS_TYPES, storage.CROSS_SCHEMA),
        ("newcomer columns", columns.NEWCOMER_TYPES, storage.NEWCOMER_SCHEMA),
    ],
)
def test_layout_storage_and_analysis_name_the_same_columns(section, types, schema):
    """One list of columns per table (trainables.results.columns): docs/layout.md names each,
    storage writes exactly them in that order, analysis reads exactly them."""
    from analysis import evaluated, load

    assert set(types) <= _section(section)
    assert schema.names == list(types)
    read = {"metrics columns": load.METRICS_COLUMNS, "evals columns": load.EVALS_COLUMNS,
            "games columns": load.GAMES_COLUMNS, "crossplay columns": evaluated.CROSS_COLUMNS,
            "newcomer columns": evaluated.NEWCOMER_COLUMNS}[section]
    assert list(read) == list(types)
    assert set(types.values()) <= set(columns.TYPES)


def test_layout_documents_the_key_types():
    keys = LAYOUT.split("## metrics columns", 1)[1]
    for name, kind in columns.KEY_TYPES.items():
        assert f"`{name}` ({kind}" in keys


@pytest.mark.parametrize(
    "template,made,pattern,groups",
    [
        ("metrics/<trial>__<first>-<last>.parquet", columns.metrics_part("complete_s0_g0.85", 1, 50),
         columns.METRICS_PART, {"trial": "complete_s0_g0.85", "first": "0000001", "last": "0000050"}),
        ("evals/<trial>__<iteration>.parquet", columns.point_part("one-step_s2_g1", 600),
         columns.POINT_PART, {"trial": "one-step_s2_g1", "it": "0000600"}),
        ("sketches/<trial>/iter_<iteration>.npz", columns.sketch_file(500), columns.SKETCH_FILE,
         {"it": "500"}),
        ("checkpoints/<trial>/state_<iteration>_<sha256[:16]>.pt",
         columns.checkpoint_file(25, "0123456789abcdef"), columns.CHECKPOINT_FILE,
         {"it": "0000025", "sha": "0123456789abcdef"}),
        ("crossplay/<sender>__<receiver>__<iteration>.parquet",
         columns.cross_part("complete_s0_g0.85", "sender-fixed_s1_g0.95", 1200),
         columns.CROSS_PART, {"sender": "complete_s0_g0.85", "receiver": "sender-fixed_s1_g0.95",
                              "it": "0001200"}),
    ],
)  # fmt: skip
def test_each_file_name_is_made_and_matched_by_the_contract(template, made, pattern, groups):
    assert f"`{template}`" in LAYOUT
    m = pattern.match(made)
    assert m and m.groupdict() == groups


def test_one_trial_name_everywhere():
    from trainables.config import make_config

    cfg = make_config("quick", setting="one-step", seed=3, gamma=0.95)
    assert cfg.name == columns.flat_trial_name(cfg.to_flat()) == "one-step_s3_g0.95"
    assert f"`{columns.trial_name('complete', 0, 0.85)}`" in LAYOUT
