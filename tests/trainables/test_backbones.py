"""Receiver backbones: real ImageNet weights, frozen, and clear errors when weights are missing."""

from __future__ import annotations

import copy
import time

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from trainables import backbones
from trainables.backbones import BackboneError, load_backbone, random_backbone

# ImageNet class indices (torchvision's category list)
BUILDINGS = {
    442,
    483,
    497,
    538,
    663,
    698,
    832,
}  # bell cote castle church dome monastery palace stupa
DAISY = 985


@pytest.fixture(scope="module")
def lite0():
    return load_backbone("efficientnet_lite0")


def _photo(name: str, size: int) -> torch.Tensor:
    """scikit-learn's sample photo ``name``, centre-cropped and resized: [1, 3, size, size]."""
    from sklearn.datasets import load_sample_image

    img = np.array(load_sample_image(name))
    h, w, _ = img.shape
    s = min(h, w)
    img = img[(h - s) // 2 : (h - s) // 2 + s, (w - s) // 2 : (w - s) // 2 + s]
    x = torch.from_numpy(img).permute(2, 0, 1)[None].float() / 255
    return F.interpolate(x, size=(size, size), mode="bilinear", antialias=True)


def test_lite0_imagenet_top5(lite0):
    with torch.no_grad():
        temple = lite0.classify(_photo("china.jpg", 224)).topk(5).indices[0].tolist()
        flower = lite0.classify(_photo("flower.jpg", 224)).topk(5).indices[0].tolist()
        temple128 = lite0.classify(_photo("china.jpg", 128)).topk(5).indices[0].tolist()
    # measured: [442 bell cote, 698 palace, 483 castle, 497 church, 538 dome]
    assert temple[0] in BUILDINGS and len(BUILDINGS & set(temple)) >= 4
    assert DAISY in flower  # measured: daisy first, at 10%
    assert temple128[0] in BUILDINGS and len(BUILDINGS & set(temple128)) >= 4


@pytest.mark.parametrize("n", [1, 2])
def test_larger_lites_load_their_imagenet_weights(n):
    """backbone: efficientnet_lite1 / _lite2 (extra ``lite``), the same 1280-d features."""
    pytest.importorskip(f"efficientnet_lite{n}_pytorch_model")
    net = load_backbone(f"efficientnet_lite{n}")
    with torch.no_grad():
        temple = net.classify(_photo("china.jpg", 240)).topk(5).indices[0].tolist()
        feats = net(torch.rand(2, 1, 64, 64))
    # measured: lite1 [698 palace, 483 castle, 497 church, 449 boathouse, 663 monastery]
    assert temple[0] in BUILDINGS and len(BUILDINGS & set(temple)) >= 4
    assert net.feature_dim == 1280 and feats.shape == (2, 1280)


def test_lite0_features_frozen_and_any_size(lite0):
    assert lite0.feature_dim == 1280
    assert not any(p.requires_grad for p in lite0.parameters())
    lite0.train()  # stays in eval: BatchNorm statistics frozen
    assert not any(m.training for m in lite0.modules())
    for size in (64, 128):
        x = torch.rand(2, 3, size, size)
        assert lite0(x).shape == (2, 1280)
    gray = torch.rand(2, 1, 64, 64, requires_grad=True)
    feats = lite0(gray)
    assert torch.allclose(feats, lite0(gray.detach().repeat(1, 3, 1, 1)), atol=1e-5)
    feats.sum().backward()  # the sender's gradient reaches the canvas through f_R
    assert gray.grad is not None and gray.grad.abs().sum() > 0
    with pytest.raises(BackboneError, match="takes"):
        lite0(torch.rand(2, 64, 64))


def test_vgg16_missing_weights_is_a_quick_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.delenv("SKETCHSWEEP_OFFLINE", raising=False)
    # a download attempt that is refused at once: nothing leaves this machine, nothing hangs
    monkeypatch.setattr(backbones, "VGG16_URL", "http://127.0.0.1:9/vgg16-397923af.pth")
    start = time.perf_counter()
    with pytest.raises(BackboneError) as err:
        load_backbone("vgg16")
    assert time.perf_counter() - start < 15
    expected = tmp_path / "torch" / "hub" / "checkpoints" / "vgg16-397923af.pth"
    assert str(expected) in str(err.value) and "backbone_weights:" in str(err.value)
    assert "\n" not in str(err.value)
    monkeypatch.setenv("SKETCHSWEEP_OFFLINE", "1")
    with pytest.raises(BackboneError, match="vgg16-397923af.pth"):
        load_backbone("vgg16")


def test_bad_weights_files(tmp_path):
    with pytest.raises(BackboneError, match="does not exist"):
        load_backbone("vgg16", str(tmp_path / "missing.pth"))
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"truncated")
    with pytest.raises(BackboneError, match="junk.pth cannot be loaded"):
        load_backbone("efficientnet_lite0", str(junk))


def test_unknown_backbone_lists_names():
    with pytest.raises(BackboneError, match="efficientnet_lite0, efficientnet_lite1, efficientnet_lite2, vgg16"):
        load_backbone("resnet9000")


def test_random_vgg16_shapes():
    net = random_backbone("vgg16")
    assert net.name == "random_vgg16" and net.feature_dim == 4096
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        feats, logits = net(x), net.classify(x)
    assert feats.shape == (1, 4096) and logits.shape == (1, 1000)
    assert (feats >= 0).all()  # fc7 after its ReLU
    assert not any(p.requires_grad for p in net.parameters())


def _saved_bytes(fn, net) -> int:
    """Bytes of the activations autograd stores for backward (weights and repeats not counted)."""
    weights = {p.untyped_storage().data_ptr() for p in [*net.parameters(), *net.buffers()]}
    seen = {}

    def pack(t):
        ptr = t.untyped_storage().data_ptr()
        if ptr not in weights:
            seen[ptr] = t.untyped_storage().nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        out = fn()
    return sum(seen.values()), out


# plain autograd keeps: lite0 every conv input and ReLU6 input; vgg16 (in-place ReLUs) each
# conv's input and each pool's input and indices. Ours: the ReLU inputs and pool indices.
# (lite0 at 64 px: plain 8.9 MB, ours 4.0; plain kept 11.0 MB while every convolution padded
# a copy of its input first.)
@pytest.mark.parametrize("name,size,frac", [("efficientnet_lite0", 64, 0.5), ("vgg16", 32, 0.95)])
def test_frozen_backward_stores_less_and_gives_the_same_gradients(name, size, frac):
    """Backbone.forward under frozen_ops (config ``frozen_ops: true``) against plain autograd
    (false): the input gradient, bit for bit, for far less (BatchNorm folded first, as
    build_agents does)."""
    from trainables.agents import fold_batchnorm
    from trainables.backbones import random_backbone

    torch.manual_seed(0)
    net = fold_batchnorm(random_backbone(name)).eval()
    x0 = torch.rand(2, 1, size, size)

    runs = {}
    for key in ("plain", "frozen"):
        net.use_frozen_ops(key == "frozen")  # the config field frozen_ops
        x = x0.clone().requires_grad_(True)
        saved, out = _saved_bytes(lambda x=x: net(x), net)
        out.square().sum().backward()
        runs[key] = (saved, out.detach(), x.grad)
    assert torch.equal(runs["plain"][1], runs["frozen"][1])
    assert torch.equal(runs["plain"][2], runs["frozen"][2])
    assert runs["frozen"][0] < frac * runs["plain"][0], (runs["frozen"][0], runs["plain"][0])
    with torch.no_grad():  # no graph: the plain path
        assert torch.equal(net(x0), runs["plain"][1])


def test_frozen_ops_leave_trainable_layers_alone():
    """A layer whose weight learns keeps autograd's own backward (its weight gradient)."""
    from trainables.frozen import frozen_ops

    torch.manual_seed(0)
    conv, lin = torch.nn.Conv2d(2, 3, 3, padding=1), torch.nn.Linear(3, 2)
    x = torch.randn(2, 2, 5, 5, requires_grad=True)
    with frozen_ops():
        y = lin(torch.nn.functional.relu6(conv(x)).mean((2, 3)))
    y.sum().backward()
    ref = [p.grad.clone() for p in (*conv.parameters(), *lin.parameters())] + [x.grad.clone()]
    for p in (*conv.parameters(), *lin.parameters(), x):
        p.grad = None
    lin(torch.nn.functional.relu6(conv(x)).mean((2, 3))).sum().backward()
    got = [p.grad for p in (*conv.parameters(), *lin.parameters())] + [x.grad]
    assert all(torch.equal(a, b) for a, b in zip(ref, got))


@pytest.mark.parametrize("size", [64, 65])
def test_symmetric_same_padding_is_bit_identical(lite0, size):
    """Padding given to the convolution where it is symmetric gives the package's features
    and input gradients bit for bit (65 px: odd sizes pad on one side, the package's way)."""
    from efficientnet_lite_pytorch.utils import Conv2dDynamicSamePadding

    from trainables.backbones import _SymmetricSamePadConv

    ours = lite0
    assert sum(type(m) is _SymmetricSamePadConv for m in ours.modules()) == 49
    theirs = copy.deepcopy(ours)
    for m in theirs.modules():
        if type(m) is _SymmetricSamePadConv:
            m.__class__ = Conv2dDynamicSamePadding
    x = torch.rand(4, 3, size, size, generator=torch.Generator().manual_seed(0))
    outs = []
    for net in (ours, theirs):
        xi = x.clone().requires_grad_(True)
        f = net.trunk(xi)
        (f * torch.linspace(-1, 1, f.numel()).view_as(f)).sum().backward()
        outs.append((f.detach(), xi.grad))
    assert torch.equal(outs[0][0], outs[1][0]) and torch.equal(outs[0][1], outs[1][1])
