"""The sender's sketching module g_S (SPEC section 2): a ResNet-18 style actor.

Input planes: the canvas C_t, the target line drawing I^_S (f_S of the image), the step t/T,
and x-y coordinate planes: [B, 5, H, W] at our 1-channel canvases (the reference's 3-channel
canvases give 9). Output: strokes [B, S, 6] through a sigmoid.
"""

from __future__ import annotations

import torch
from torch import nn

IN_PLANES = 5


def _norm(ch: int, kind: str) -> nn.Module:
    # batch [ref]: Learning to Paint's BatchNorm, trained in pretraining and frozen (eval) in
    # the game, so a game's strokes never depend on the rest of its batch. group (ours):
    # GroupNorm, batch-independent in pretraining too.
    if kind == "batch":
        return nn.BatchNorm2d(ch)
    return nn.GroupNorm(min(8, ch // 4) or 1, ch)


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int, norm: str):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.n1 = _norm(cout, norm)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.n2 = _norm(cout, norm)
        self.skip = (
            nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), _norm(cout, norm))
            if stride != 1 or cin != cout
            else nn.Identity()
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.n1(self.conv1(x)))
        return torch.relu(self.n2(self.conv2(y)) + self.skip(x))


class Sender(nn.Module):
    """g_S: planes [B, 5, H, W] -> stroke means mu [B, S, 6] in (0, 1)."""

    def __init__(self, strokes: int = 5, width: int = 64, norm: str = "batch"):
        super().__init__()
        self.strokes = strokes
        self.norm_frozen = False
        w = width
        self.stem = nn.Sequential(
            nn.Conv2d(IN_PLANES, w, 3, 2, 1, bias=False), _norm(w, norm), nn.ReLU(),
            nn.MaxPool2d(3, 2, 1),
        )
        layers, cin = [], w
        for cout, stride in ((w, 1), (2 * w, 2), (4 * w, 2), (8 * w, 2)):
            layers += [BasicBlock(cin, cout, stride, norm), BasicBlock(cout, cout, 1, norm)]
            cin = cout
        self.layers = nn.Sequential(*layers)
        self.head = nn.Linear(cin, strokes * 6)

    def freeze_norm(self) -> Sender:
        """BatchNorm in eval from now on, whatever ``.train()`` says (the game [ref])."""
        self.norm_frozen = True
        return self.train(self.training)

    def train(self, mode: bool = True) -> Sender:
        super().train(mode)
        if self.norm_frozen:
            for m in self.modules():
                if isinstance(m, nn.BatchNorm2d):
                    m.eval()
        return self

    def forward(self, planes: torch.Tensor) -> torch.Tensor:
        # NCHW, not channels_last: on CPU, oneDNN's channels_last BatchNorm backward sums in
        # an order that depends on the thread count (gradients 1e-2 apart between 1 and 2
        # threads in training mode, 3e-5 frozen; NCHW 5e-6; docs/benchmarks.md).
        h = self.layers(self.stem(planes.contiguous())).mean((2, 3))
        return torch.sigmoid(self.head(h)).view(-1, self.strokes, 6)


def coord_planes(size: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """x and y coordinate planes in [0, 1]: [1, 2, size, size]."""
    g = torch.linspace(0, 1, size, device=device)
    yy, xx = torch.meshgrid(g, g, indexing="ij")
    return torch.stack([xx, yy])[None]


def sender_planes(
    canvas: torch.Tensor, sketch: torch.Tensor, step: int, steps: int, coords: torch.Tensor
) -> torch.Tensor:
    """canvas, sketch: [B, 1, H, W]; coords: [1, 2, H, W] -> planes [B, 5, H, W]."""
    b = canvas.shape[0]
    t = canvas.new_full((b, 1, *canvas.shape[2:]), step / steps)
    return torch.cat([canvas, sketch, t, coords.expand(b, -1, -1, -1)], 1)


def explore(mu: torch.Tensor, noise: float, generator: torch.Generator | None) -> torch.Tensor:
    """a ~ N(mu, noise^2 I) by reparametrisation, kept inside (0, 1); noise 0 at test."""
    if noise <= 0:
        return mu
    eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
    return (mu + noise * eps).clamp(1e-3, 1 - 1e-3)
