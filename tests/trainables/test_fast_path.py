"""The CUDA fast path (bf16 autocast of f_R, channels_last) run on CPU: same numbers to
bf16 precision. No GPU is needed; on CUDA the same Embed code runs under autocast("cuda")."""

import torch
from toydata import toy_overrides

from trainables.agents import Embed
from trainables.backbones import random_backbone
from trainables.config import make_config
from trainables.trial import Trial


def test_bf16_embed_matches_float32():
    torch.manual_seed(0)
    net = random_backbone("efficientnet_lite0").eval().to(memory_format=torch.channels_last)
    x = torch.rand(4, 1, 64, 64)
    with torch.no_grad():
        ref, fast = Embed(net, False)(x), Embed(net, True)(x)
    assert fast.dtype == torch.float32 and fast.shape == ref.shape
    rel = (fast - ref).norm() / ref.norm()
    assert rel < 0.03, rel.item()
    cos = torch.nn.functional.cosine_similarity(fast, ref).min()
    assert cos > 0.999, cos.item()


def test_train_step_under_autocast_matches_float32(toy_dataset):
    cfg = make_config("quick", **toy_overrides(toy_dataset))
    ref, fast = Trial(cfg), Trial(cfg)
    fast.agents.embed.autocast = True
    for _ in range(2):
        a, b = ref.train_step(), fast.train_step()
        assert abs(a["actor_loss"] - b["actor_loss"]) < 0.05, (a, b)
        assert abs(a["value_loss"] - b["value_loss"]) < 0.05, (a, b)
    # and the sender got a finite gradient through the bf16 backbone
    assert all(torch.isfinite(p).all() for p in fast.agents.sender.parameters())


def test_bf16_is_a_named_field_off_by_default():
    """The paper preset runs f_R in float32, as the reference; an old config's ``fast`` is
    read as ``backbone_bf16``."""
    from trainables.config import from_flat, make_config

    assert make_config("paper").backbone_bf16 is False
    assert make_config("quick").backbone_bf16 is False
    flat = make_config("paper").to_flat()
    del flat["backbone_bf16"]
    assert from_flat({**flat, "fast": True}).backbone_bf16 is True
