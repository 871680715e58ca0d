"""ParquetSink: layout names, one schema, atomic writes, resume cleanup, damaged files."""

from __future__ import annotations

import math
import os

import numpy as np
import pyarrow.parquet as pq
import pytest

from trainables.results import storage
from trainables.results.storage import (
    METRICS_SCHEMA,
    ParquetSink,
    StorageWarning,
    latest_checkpoint,
    read_parts,
)

CONFIG = {"setting": "complete", "seed": 1, "gamma": 0.85, "iterations": 10}
T = "complete_s1_g0.85"


def rows(first: int, last: int, **extra) -> list[dict]:
    return [{"iteration": i, "train_acc": i / 10, **extra} for i in range(first, last + 1)]


def files(root, folder: str) -> list[str]:
    d = root / folder
    return sorted(n for n in os.listdir(d) if not n.startswith(".")) if d.is_dir() else []


def sink_at(root, iteration: int = 0) -> ParquetSink:
    sink = ParquetSink(str(root), T)
    sink.start(iteration, CONFIG)
    return sink


def test_metrics_parts_follow_the_layout_and_one_schema(tmp_path):
    sink = sink_at(tmp_path)
    sink.metrics(rows(1, 2))
    sink.metrics(rows(3, 4, val_acc=0.5))
    assert files(tmp_path, "metrics") == [
        f"{T}__0000001-0000002.parquet",
        f"{T}__0000003-0000004.parquet",
    ]
    for name in files(tmp_path, "metrics"):
        assert pq.read_schema(tmp_path / "metrics" / name) == METRICS_SCHEMA
    table = read_parts(str(tmp_path)).to_pandas()
    assert table["iteration"].tolist() == [1, 2, 3, 4]
    assert (
        set(table["trial"]) == {T} and set(table["seed"]) == {1} and set(table["gamma"]) == {0.85}
    )
    assert math.isnan(table["val_acc"][0]) and table["val_acc"][3] == 0.5
    assert table["seed"].dtype == "int64" and table["lr_sender"].dtype == "float64"
    assert (tmp_path / "configs" / f"{T}.json").is_file()


def test_unknown_columns_are_dropped_with_one_warning(tmp_path):
    sink = sink_at(tmp_path)
    with pytest.warns(StorageWarning, match="not_a_column"):
        sink.metrics(rows(1, 1, not_a_column=1.0))
    assert "not_a_column" not in read_parts(str(tmp_path)).column_names


def test_evals_and_sketches(tmp_path):
    sink = sink_at(tmp_path)
    sink.evals(
        [
            {"iteration": 3, "split": s, "acc": 0.5, "steps": 2.0, "games": 300}
            for s in ("seen", "unseen_instance", "unseen_class")
        ]
    )
    sink.canvases(3, {"canvases": np.ones((2, 4, 4), np.uint8), "meta": np.asarray("{}")})
    ev = read_parts(str(tmp_path), "evals").to_pandas()
    assert ev["split"].tolist() == ["seen", "unseen_instance", "unseen_class"]
    assert ev["games"].dtype == "int64" and set(ev["trial"]) == {T}
    with np.load(tmp_path / "sketches" / T / "iter_3.npz") as z:
        assert z["canvases"].shape == (2, 4, 4)


def test_an_interrupted_write_leaves_no_part(tmp_path):
    sink = sink_at(tmp_path)
    real = sink.fs

    class FailsToRename:  # an error between writing and renaming: the temporary goes
        def __getattr__(self, name):
            return getattr(real, name)

        def move(self, src, dst):
            raise OSError("no rename")

    class KilledBeforeRename(FailsToRename):  # the process dies there: nothing is cleaned
        def delete_file(self, path):
            raise OSError("killed")

    sink.fs = FailsToRename()
    with pytest.raises(OSError, match="no rename"):
        sink.metrics(rows(1, 2))
    assert os.listdir(tmp_path / "metrics") == []
    sink.fs = KilledBeforeRename()
    with pytest.raises(OSError, match="no rename"):
        sink.metrics(rows(1, 2))
    assert files(tmp_path, "metrics") == []  # only a hidden temporary
    assert len(os.listdir(tmp_path / "metrics")) == 1
    sink_at(tmp_path)  # a resume clears the temporaries of this trial
    assert os.listdir(tmp_path / "metrics") == []


def test_start_drops_results_after_the_resume_point(tmp_path):
    sink = sink_at(tmp_path)
    sink.metrics(rows(1, 4))
    sink.metrics(rows(5, 6))
    other = ParquetSink(str(tmp_path), "complete_s2_g0.85")
    other.start(0, {**CONFIG, "seed": 2})
    other.metrics(rows(1, 6))
    for it in (3, 6):
        sink.evals([{"iteration": it, "split": "seen", "acc": 1.0, "steps": 1.0, "games": 1}])
        sink.canvases(it, {"canvases": np.zeros((1, 2, 2), np.uint8)})
        sink.games(it, [game_row(it)])
    sink_at(tmp_path, 3)  # the checkpoint was at 3: rows 4..6 are from a lost future
    names = files(tmp_path, "metrics")
    assert f"{T}__0000001-0000003.parquet" in names
    assert not any(
        n.startswith(f"{T}__0000005") or n.startswith(f"{T}__0000001-0000004") for n in names
    )
    assert "complete_s2_g0.85__0000001-0000006.parquet" in names  # other trials untouched
    assert read_parts(str(tmp_path), trial=T)["iteration"].to_pylist() == [1, 2, 3]
    assert files(tmp_path, "evals") == ["complete_s1_g0.85__0000003.parquet"]
    assert files(tmp_path, f"sketches/{T}") == ["iter_3.npz"]
    assert files(tmp_path, "games") == ["complete_s1_g0.85__0000003.parquet"]


def game_row(it: int) -> dict:
    return {
        "iteration": it, "split": "seen", "game": 4, "label": 2, "class_name": "c2",
        "target": 1, "choice": 1, "choice_step": 2, "correct": True,
        "canvases": [b"png1", b"png2"], "probs": [[0.1, 0.2, 0.3, 0.4], [0.0, 1.0, 0.0, 0.0]],
        "sketch": b"s", "sender_image": b"i", "context": [b"a", b"b", b"c"],
        "context_classes": ["c0", "c2", "c1"],
    }  # fmt: skip


def test_games_part_holds_lists_of_images_and_probabilities(tmp_path):
    sink = sink_at(tmp_path)
    sink.games(0, [game_row(0), {**game_row(0), "game": 5, "correct": False}])
    sink.games(0, [])  # nothing recorded: no part
    t = read_parts(str(tmp_path), "games")
    assert t.schema == storage.GAMES_SCHEMA and t.num_rows == 2
    r = t.to_pylist()[0]
    assert r["trial"] == T and r["seed"] == 1 and r["gamma"] == 0.85 and r["iteration"] == 0
    assert r["canvases"] == [b"png1", b"png2"] and r["probs"][1] == [0.0, 1.0, 0.0, 0.0]
    assert t["correct"].to_pylist() == [True, False]


def test_truncated_part_is_skipped_with_a_warning(tmp_path):
    sink = sink_at(tmp_path)
    sink.metrics(rows(1, 2))
    sink.metrics(rows(3, 4))
    part = tmp_path / "metrics" / f"{T}__0000003-0000004.parquet"
    part.write_bytes(part.read_bytes()[:50])
    with pytest.warns(StorageWarning, match="unreadable part"):
        table = read_parts(str(tmp_path))
    assert table["iteration"].to_pylist() == [1, 2]
    sink_at(tmp_path, 2)  # beyond the resume point: deleted without reading
    assert files(tmp_path, "metrics") == [f"{T}__0000001-0000002.parquet"]


def test_checkpoints_keep_two_and_fall_back_past_a_damaged_one(tmp_path):
    sink = sink_at(tmp_path)
    assert latest_checkpoint(str(tmp_path), T) is None
    for it in (2, 4, 6):
        sink.checkpoint(f"state{it}".encode(), it, {})
    names = files(tmp_path, f"checkpoints/{T}")
    assert [n[:13] for n in names] == ["state_0000004", "state_0000006"]
    assert latest_checkpoint(str(tmp_path), T) == b"state6"
    newest = tmp_path / "checkpoints" / T / names[-1]
    newest.write_bytes(b"stat")  # truncated by a crash
    with pytest.warns(StorageWarning, match="damaged checkpoint"):
        assert latest_checkpoint(str(tmp_path), T) == b"state4"
    sink.checkpoint(b"state6 again", 6, {})  # the damaged twin goes
    assert latest_checkpoint(str(tmp_path), T) == b"state6 again"
    assert len(files(tmp_path, f"checkpoints/{T}")) == 2
    # A damaged metrics part from iteration 5 on: resume from a checkpoint before it.
    assert latest_checkpoint(str(tmp_path), T, before=5) == b"state4"
    assert latest_checkpoint(str(tmp_path), T, before=4) is None  # from the start


def test_uri_paths_use_the_same_code(tmp_path):
    sink = ParquetSink(f"file://{tmp_path}/exp", T)
    sink.start(0, CONFIG)
    sink.metrics(rows(1, 3))
    assert read_parts(f"file://{tmp_path}/exp").num_rows == 3
    assert storage.join("s3://bucket/x/", "metrics", "a") == "s3://bucket/x/metrics/a"


def test_the_analysis_loader_reads_what_the_sink_writes(tmp_path):
    load = pytest.importorskip("analysis.load")
    sink = sink_at(tmp_path)
    sink.metrics(rows(1, 2, val_acc=0.25))
    sink.evals([{"iteration": 2, "split": "seen", "acc": 0.5, "steps": 2.0, "games": 3}])
    res = load.load(tmp_path)
    assert res.metrics["iteration"].tolist() == [1, 2]
    assert res.evals["acc"].tolist() == [0.5]
    assert T in res.configs
