"""The recorded games of the viewer: which games, and that they are the test's own games."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from test_game import MemorySink, _cfg

from trainables.data import SPLITS, test_games
from trainables.loop import run_trial
from trainables.record import chosen_games, record_games
from trainables.trial import Trial


def decode(data: bytes, flags=cv2.IMREAD_UNCHANGED) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    assert img is not None
    return img


def test_chosen_games_are_the_first_of_each_class():
    labels = np.array([2, 2, 0, 1, 1, 0])
    sender = np.array([3, 0, 5, 4, 1, 2])  # classes 1, 2, 0, 1, 2, 0
    assert chosen_games(labels, sender).tolist() == [2, 0, 1]


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    """One torch thread: on a busy 2-core machine two threads' syncs made this 50x slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def trial(toy_dataset):
    return Trial(_cfg(toy_dataset, setting="complete"))


def test_recorded_games_replay_the_test(trial):
    games = {s: test_games(trial.ds, s) for s in SPLITS}
    rows = record_games(trial, games, {"trial": "t", "iteration": 0})
    _, seen = trial.test(games)
    side, m = trial.cfg.renderer.canvas_size, trial.cfg.game.num_choices
    for split in SPLITS:
        got = [r for r in rows if r["split"] == split]
        labels = trial.ds.split(split).labels
        assert [r["label"] for r in got] == sorted(set(labels.tolist()))  # one per class
        for r in got:
            g = games[split]
            assert labels[g["sender"][r["game"]]] == r["label"]
            assert r["target"] == g["target"][r["game"]] and len(r["context"]) == m
            assert len(r["canvases"]) == r["choice_step"] == len(r["probs"])
            assert 1 <= r["choice_step"] <= trial.cfg.steps
            assert np.allclose(np.sum(r["probs"], 1), 1, atol=1e-5)
            assert all(len(p) == m + 1 for p in r["probs"])
            assert r["correct"] == (r["choice"] == r["target"])
            assert decode(r["canvases"][0]).shape == (side, side)
            assert decode(r["sender_image"]).shape == (side, side, 3)
            ctx = trial.ds.split(split).images[g["context"][r["game"]][r["target"]]]
            assert np.array_equal(decode(r["context"][r["target"]])[..., ::-1], ctx)
            if split == "seen":  # the test's own final canvas, step count and outcome
                last = decode(r["canvases"][-1])
                assert np.array_equal(last, seen["canvases"][r["game"]])
                assert r["choice_step"] == seen["steps"][r["game"]]
                assert r["correct"] == bool(seen["correct"][r["game"]])
    # canvases accumulate strokes: each step's canvas differs from the one before
    long = [r for r in rows if r["choice_step"] > 1]
    for r in long:
        a, b = decode(r["canvases"][0]), decode(r["canvases"][1])
        assert not np.array_equal(a, b)


def test_run_trial_records_games_at_every_evaluation_point(toy_dataset, trial):
    sink = MemorySink()
    run_trial(_cfg(toy_dataset, setting="one-step", seed=1), [sink])
    assert sorted(sink.game_rows) == sorted(sink.sketches) == [0, 3, 6]
    games = {s: test_games(trial.ds, s) for s in SPLITS}
    other = record_games(trial, games, {"iteration": 0})  # complete, seed 0: the same games
    picks = [(r["split"], r["game"]) for r in sink.game_rows[6]]
    assert picks == [(r["split"], r["game"]) for r in other] and len(picks) == 5 + 5 + 3
    assert all(r["iteration"] == 6 and r["trial"] == "one-step_s1_g0.85" for r in sink.game_rows[6])
    assert all(r["choice_step"] == 1 for r in sink.game_rows[3])  # one-step: one step
    assert all(r["sketch"] and len(r["context"]) == 3 for r in sink.game_rows[0])
    assert not any(r["sketch"] or r["context"] for r in sink.game_rows[6])  # iteration 0 only
