"""Which checkpoints a trial keeps: the newest two, and with ``keep_eval_checkpoints`` every
evaluation point's; and a config stored before a field existed still resumes."""

from __future__ import annotations

import json

import pytest

from sketchsweep.runner import check_stored_config
from trainables.config import make_config
from trainables.errors import UserError
from trainables.results.columns import is_eval_point
from trainables.results.storage import ParquetSink, checkpoint_at, checkpoint_iterations

T = "complete_s1_g0.85"


def _sink(root, keep: bool) -> ParquetSink:
    sink = ParquetSink(str(root), T)
    config = {"setting": "complete", "seed": 1, "gamma": 0.85, "iterations": 8,
              "test_every": 3, "keep_eval_checkpoints": keep}  # fmt: skip
    sink.start(0, config)
    return sink


@pytest.mark.parametrize("keep,kept", [(False, [6, 8]), (True, [0, 3, 6, 8])])
def test_the_newest_two_and_with_keep_every_evaluation_point(tmp_path, keep, kept):
    sink = _sink(tmp_path, keep)
    for it in (0, 2, 3, 4, 6, 8):  # 0, 3, 6 and 8 (the last) are evaluation points
        sink.checkpoint(f"state{it}".encode(), it, {})
    assert checkpoint_iterations(str(tmp_path), T) == kept
    assert checkpoint_at(str(tmp_path), T, kept[0]) == f"state{kept[0]}".encode()
    assert checkpoint_at(str(tmp_path), T, 4) is None
    assert checkpoint_iterations(str(tmp_path), "other") == []


def test_a_resume_drops_kept_checkpoints_of_an_abandoned_future(tmp_path):
    sink = _sink(tmp_path, True)
    for it in (0, 3, 4, 6):
        sink.checkpoint(f"state{it}".encode(), it, {})
    sink.checkpoint(b"again", 3, {})  # resumed from 3: 4 and 6 are from a lost future
    assert checkpoint_iterations(str(tmp_path), T) == [0, 3]


def test_is_eval_point():
    assert [i for i in range(11) if is_eval_point(i, 4, 10)] == [0, 4, 8, 10]
    cfg = make_config("quick", test_every=500, iterations=1200)
    assert [i for i in (0, 1, 500, 999, 1000, 1200) if cfg.evaluates_at(i)] == [0, 500, 1000, 1200]


def test_a_config_stored_before_a_field_existed_resumes(tmp_path):
    cfg = make_config("quick")
    old = cfg.to_flat()
    del old["keep_eval_checkpoints"]  # written before the field was added
    old["fast"] = old.pop("backbone_bf16")  # and with an old name
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / f"{cfg.name}.json").write_text(json.dumps(old))
    check_stored_config(str(tmp_path), cfg)  # no error: it ran with the defaults
    with pytest.raises(UserError, match="keep_eval_checkpoints: false -> true"):
        check_stored_config(str(tmp_path), make_config("quick", keep_eval_checkpoints=True))
