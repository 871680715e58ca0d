"""The agents of a trial (sender, receiver, value net, beside the renderer and the frozen f_R),
and how they are built from its config."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from trainables.backbones import load_backbone
from trainables.config import RendererConfig, SenderSpec, TrialConfig
from trainables.receiver import Receiver
from trainables.render import Renderer
from trainables.sender import Sender
from trainables.value import ValueNet


class Agents(nn.Module):
    """Sender, receiver and value net, with the frozen f_R and the renderer beside them."""

    def __init__(
        self,
        sender: Sender,
        receiver: Receiver,
        value: ValueNet,
        renderer: Renderer,
        embed: Callable[[torch.Tensor], torch.Tensor],
    ):
        super().__init__()
        self.sender, self.receiver, self.value = sender, receiver, value
        self.renderer = renderer
        self.embed = embed  # canvas [B, 1, H, W] -> f_R trunk features [B, D] (frozen)

    def view(self, feats: torch.Tensor) -> torch.Tensor:
        """f_R's tail on trunk features: fresh dropout at every call in training [ref]."""
        tail = getattr(self.embed, "tail", None)
        return feats if tail is None else tail(feats, train=self.training)

    @property
    def fresh_views(self) -> bool:
        """Each use of a feature draws its own dropout mask (so nothing can be reused)."""
        tail = getattr(self.embed, "tail", None)
        return self.training and tail is not None and (tail.p > 0 or tail.fc is not None)


def to_tensor_images(images: np.ndarray, device: torch.device | str = "cpu") -> torch.Tensor:
    """uint8 [N, H, W, 3] -> float [N, 3, H, W] in [0, 1]."""
    return (
        torch.from_numpy(np.ascontiguousarray(images))
        .permute(0, 3, 1, 2)
        .float()
        .div(255)
        .to(device)
    )


@torch.no_grad()
def features(embed, images: torch.Tensor, chunk: int = 128) -> torch.Tensor:
    """f_R of dataset images, once per trial: [N, C, H, W] -> [N, D]."""
    return torch.cat([embed(images[i : i + chunk]) for i in range(0, len(images), chunk)])


class Embed:
    """f_R's trunk on canvases: [B, 1, H, W] -> [B, D] float32, channels_last (faster on CPU
    and GPU). ``tail(feats, train)`` finishes the features at each use (Backbone.tail).

    ``autocast``: run the backbone under bf16 autocast on the input's device (what
    ``build_agents`` sets on CUDA when ``cfg.backbone_bf16``); tests run the same path on CPU."""

    def __init__(self, backbone: torch.nn.Module, autocast: bool):
        self.backbone = backbone
        self.autocast = autocast
        self.tail = backbone.tail

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] == 1:
            x = x.expand(-1, 3, -1, -1)
        x = x.contiguous(memory_format=torch.channels_last)
        if self.autocast:
            with torch.autocast(x.device.type, dtype=torch.bfloat16):
                return self.backbone.trunk(x).float()
        return self.backbone.trunk(x)


_CONV_BN = (("_conv_stem", "_bn0"), ("_expand_conv", "_bn0"), ("_depthwise_conv", "_bn1"),
            ("_project_conv", "_bn2"), ("_conv_head", "_bn1"))


@torch.no_grad()
def fold_batchnorm(backbone: torch.nn.Module) -> torch.nn.Module:
    """Fold each frozen BatchNorm into the convolution before it (EfficientNet's pairs).

    Exact up to float rounding, and it removes a third of the backbone's backward time on CPU.
    """
    for mod in backbone.modules():
        for conv_name, bn_name in _CONV_BN:
            conv, bn = getattr(mod, conv_name, None), getattr(mod, bn_name, None)
            if not isinstance(conv, torch.nn.Conv2d) or not isinstance(bn, torch.nn.BatchNorm2d):
                continue
            scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
            bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
            conv.weight.mul_(scale.view(-1, 1, 1, 1))
            conv.bias = torch.nn.Parameter((bias - bn.running_mean) * scale + bn.bias, requires_grad=False)
            setattr(mod, bn_name, torch.nn.Identity())
    return backbone


def make_renderer(r: RendererConfig) -> Renderer:
    return Renderer(r.canvas_size, r.line_width, r.curve_samples)


def make_sender(spec: SenderSpec) -> Sender:
    """A fresh sender of the shape ``spec`` pretrains (a trial's: ``cfg.sender_spec``)."""
    return Sender(spec.strokes_per_step, spec.sender.sender_width, spec.sender.sender_norm)


def build_agents(
    cfg: TrialConfig,
    device: torch.device,
    backbone: torch.nn.Module | None = None,
) -> Agents:
    """The four agents on ``device``. f_R runs under bf16 autocast when ``cfg.backbone_bf16``
    on CUDA, never on CPU, where bf16 is slower (tests switch ``Embed.autocast`` on)."""

    r = cfg.receiver
    if backbone is None:
        backbone = load_backbone(r.backbone, r.backbone_weights, r.feature_dropout, r.backbone_input)
    backbone = fold_batchnorm(backbone).to(device).eval().use_frozen_ops(r.frozen_ops)
    autocast = cfg.backbone_bf16 and device.type == "cuda"
    backbone = backbone.to(memory_format=torch.channels_last)
    dim = backbone.feature_dim
    value = ValueNet(dim, r.embed_dim)
    if r.value_init == "zero":
        with torch.no_grad():
            value.mlp[-1].weight.zero_()
            value.mlp[-1].bias.zero_()
    agents = Agents(
        make_sender(cfg.sender_spec),
        Receiver(dim, r.embed_dim, r.wait_bias, r.scale_logits),
        value,
        make_renderer(cfg.renderer),
        Embed(backbone, autocast),
    )
    agents.backbone = backbone  # registered as a submodule only to move with .to()
    return agents.to(device)
