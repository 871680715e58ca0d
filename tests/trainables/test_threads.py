"""Gradients do not depend on the torch thread count.

oneDNN's channels_last BatchNorm backward on CPU sums in an order that depends on the thread
count: the same loss through a training-mode BatchNorm sender gave gradients 1e-2 apart
between 1 and 2 threads. Every trained module runs NCHW; these tests hold it there.
"""

from __future__ import annotations

import copy

import pytest
import torch
from toydata import toy_overrides

from trainables.config import make_config
from trainables.sender import Sender
from trainables.trial import Trial

TOL = 1e-5


def _worst(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> tuple[float, str]:
    """Largest per-parameter relative gradient difference, max|a - b| / max|a|."""
    return max(
        (((a[n] - b[n]).abs().max() / a[n].abs().max().clamp_min(1e-30)).item(), n) for n in a
    )


def _at_threads(n: int, fn):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        return fn()
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("norm", ["batch", "group"])
@pytest.mark.parametrize("frozen", [False, True], ids=["training", "frozen"])
def test_sender_gradients_do_not_depend_on_threads(norm, frozen):
    """Training mode is pretraining's (BatchNorm learns); frozen is the game's."""
    torch.manual_seed(0)
    sender = Sender(1, 16, norm)
    if frozen:
        sender.freeze_norm()
    sender.train()
    planes = torch.rand(64, 5, 64, 64, generator=torch.Generator().manual_seed(1))

    def grads():
        m = copy.deepcopy(sender)
        out = m(planes)
        (out * torch.linspace(-1, 1, out.numel()).view_as(out)).sum().backward()
        return {n: p.grad.clone() for n, p in m.named_parameters()}

    one, two = _at_threads(1, grads), _at_threads(2, grads)
    worst, name = _worst(one, two)
    assert worst < TOL, f"{name}: {worst:.2e}"


@pytest.mark.parametrize("norm", ["batch", "group"])
def test_training_step_gradients_do_not_depend_on_threads(toy_dataset, norm):
    """One training step of complete, from one state, at 1 and at 2 threads: every gradient
    of the sender, receiver and value net agrees to 1e-5 relative."""
    cfg = make_config("quick", **toy_overrides(
        toy_dataset, sender_norm=norm, canvas_size=64, sender_width=16, batch_size=16, warmup=0))
    trial = Trial(cfg)
    trial.train_step()
    state = trial.state_bytes()

    def grads():
        trial.load_bytes(state)
        trial.train_step()
        return {
            f"{part}.{n}": p.grad.clone()
            for part in ("sender", "receiver", "value")
            for n, p in getattr(trial.agents, part).named_parameters()
            if p.grad is not None
        }

    one, two = _at_threads(1, grads), _at_threads(2, grads)
    assert any(k.startswith("sender.") for k in one)
    worst, name = _worst(one, two)
    assert worst < TOL, f"{name}: {worst:.2e}"
