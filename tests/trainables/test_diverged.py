"""A loss or a gradient that becomes NaN/inf stops the trial at once: TrainingDiverged names
the iteration and the tensor, and the rows before it reach the sink."""

from __future__ import annotations

import math

import pytest
import torch
from toydata import toy_overrides

from trainables import trial as tr
from trainables.config import make_config
from trainables.loop import run_trial
from trainables.results.sink import Sink


class RecordingSink(Sink):
    def __init__(self) -> None:
        self.rows: list[dict] = []
        self.checkpoints: list[int] = []

    def metrics(self, rows):
        self.rows += rows

    def checkpoint(self, state, iteration, last):
        self.checkpoints.append(iteration)


@pytest.fixture
def cfg(toy_dataset):
    return make_config(
        "quick",
        **toy_overrides(
            toy_dataset, iterations=6, flush_every=3, pretrain_iterations=2, pretrain_batch=4
        ),
    )


def test_nan_loss_names_iteration_and_tensor_and_keeps_the_rows(cfg, monkeypatch):
    losses = tr.Trial.losses

    def nan_at_5(self, ro):
        actor, value = losses(self, ro)
        return actor, value * math.nan if self.iteration + 1 == 5 else value

    monkeypatch.setattr(tr.Trial, "losses", nan_at_5)
    sink = RecordingSink()
    with pytest.raises(
        tr.TrainingDiverged,
        match=r"^value_loss is nan at iteration 5 "
        r"\(complete_s0_g0\.85\): lower lr",
    ):
        run_trial(cfg, [sink])
    assert [r["iteration"] for r in sink.rows] == [1, 2, 3, 4]  # 4: flushed on the way out
    assert sink.checkpoints == [3]
    assert all(math.isfinite(r["value_loss"]) for r in sink.rows)


def test_infinite_gradient_names_the_parameter(cfg):
    trial = tr.Trial(cfg)
    trial.train_step()
    name, p = next(iter(trial.agents.receiver.named_parameters()))
    p.register_hook(lambda g: torch.full_like(g, math.inf))
    with pytest.raises(
        tr.TrainingDiverged, match=rf"^gradient of receiver\.{name} is not finite at iteration 2 "
    ):
        trial.train_step()
    assert trial.iteration == 1  # no optimiser step was taken with it


def test_huge_lr_diverges_at_once_with_a_named_tensor(cfg):
    """lr 1e30: the first Adam steps blow the weights up; whatever breaks first is named
    (a loss, a gradient, or the receiver's probabilities), with its iteration."""
    cfg = make_config("quick", **{**cfg.to_flat(), "lr": 1e30, "warmup": 0})
    sink = RecordingSink()
    with pytest.raises(tr.TrainingDiverged) as info:
        run_trial(cfg, [sink])
    msg = str(info.value)
    named = ("actor_loss is ", "value_loss is ", "gradient of ", "receiver probabilities ")
    assert msg.startswith(named), msg
    it = int(msg.split("at iteration ")[1].split()[0])
    assert "(complete_s0_g0.85): lower lr" in msg and it <= 3, msg
    assert [r["iteration"] for r in sink.rows] == list(range(1, it))
