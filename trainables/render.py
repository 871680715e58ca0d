"""Differentiable analytic renderer G of quadratic Bezier strokes (SPEC section 2).

Each stroke (x0, y0, x1, y1, x2, y2) in (0, 1) is sampled at K points along the curve. A
pixel's stroke intensity is an arc-length-weighted sum of Gaussians around those points,
normalised so a long straight stroke peaks at ~1 on its centre line. A 2-D isotropic Gaussian
is the product of two 1-D ones, so the sum over samples is one batched matrix product:

    I[h, w] = sum_k  wgt_k * gy_k(h) * gx_k(w)  =  (Gy * wgt) @ Gx^T      [H, K] @ [K, W]

Cost: pixels x strokes x samples, nothing else. Strokes are composited in order, white on a
black canvas: C <- C * (1 - s) + s.
"""

from __future__ import annotations

import math

import torch

STROKE_PARAMS = 6


def bezier_points(strokes: torch.Tensor, samples: int) -> torch.Tensor:
    """strokes: [..., 6] in (0, 1) -> points [..., K, 2] (x, y) along each quadratic curve."""
    s = torch.linspace(0.0, 1.0, samples, device=strokes.device, dtype=strokes.dtype)
    s = s.view(*([1] * (strokes.dim() - 1)), samples, 1)  # [..., K, 1]
    p0, p1, p2 = strokes[..., None, 0:2], strokes[..., None, 2:4], strokes[..., None, 4:6]
    return (1 - s) ** 2 * p0 + 2 * (1 - s) * s * p1 + s**2 * p2


def _arc_weights(points: torch.Tensor) -> torch.Tensor:
    """points: [..., K, 2] in pixels -> trapezoid arc-length weight of each sample [..., K]."""
    seg = (points[..., 1:, :] - points[..., :-1, :]).pow(2).sum(-1).add(1e-8).sqrt()  # [..., K-1]
    pad = torch.zeros_like(seg[..., :1])
    return 0.5 * (torch.cat([seg, pad], -1) + torch.cat([pad, seg], -1))


def stroke_maps(strokes: torch.Tensor, size: int, sigma: float, samples: int) -> torch.Tensor:
    """strokes: [N, 6] -> intensity maps [N, size, size] in [0, 1)."""
    pts = bezier_points(strokes, samples) * (size - 1)  # [N, K, 2] pixels
    wgt = _arc_weights(pts) / (sigma * math.sqrt(2 * math.pi))  # [N, K]
    grid = torch.arange(size, device=strokes.device, dtype=strokes.dtype)  # [P]
    gx = torch.exp(-((grid[None, :, None] - pts[:, None, :, 0]) ** 2) / (2 * sigma**2))  # [N, W, K]
    gy = torch.exp(-((grid[None, :, None] - pts[:, None, :, 1]) ** 2) / (2 * sigma**2))  # [N, H, K]
    dens = torch.bmm(gy * wgt[:, None, :], gx.transpose(1, 2))  # [N, H, W]
    # Soft saturation: a centre line (density ~1) is ~0.95 white, overlaps stay below 1.
    return 1.0 - torch.exp(-3.0 * dens)


def stroke_sigma(canvas_size: int, line_width: float) -> float:
    """Gaussian std in pixels: line_width is given for a 128 px canvas, at least 1 px."""
    return max(1.0, line_width * canvas_size / 128.0)


class Renderer:
    """C_{t+1} = G(C_t, a_t) for a batch: canvas [B, 1, H, W], strokes [B, S, 6]."""

    def __init__(self, size: int, line_width: float = 1.5, samples: int = 48):
        self.size, self.samples = size, samples
        self.sigma = stroke_sigma(size, line_width)

    def __call__(self, canvas: torch.Tensor, strokes: torch.Tensor) -> torch.Tensor:
        b, n, _ = strokes.shape
        maps = stroke_maps(
            strokes.reshape(b * n, STROKE_PARAMS), self.size, self.sigma, self.samples
        )
        maps = maps.view(b, n, self.size, self.size)
        out = canvas[:, 0]
        for i in range(n):  # per-stroke compositing, in drawing order
            s = maps[:, i]
            out = out * (1 - s) + s
        return out[:, None]


def naive_stroke_maps(strokes: torch.Tensor, size: int, sigma: float, samples: int) -> torch.Tensor:
    """All-pairs pixel-to-segment distances of the sampled polyline (the straightforward way).

    Reference for tests and the benchmark: exp(-d^2 / 2 sigma^2) of the distance d from each
    pixel to the nearest polyline segment, [N, size, size].
    """
    pts = bezier_points(strokes, samples) * (size - 1)  # [N, K, 2]
    a, b = pts[:, :-1], pts[:, 1:]  # [N, K-1, 2]
    grid = torch.arange(size, device=strokes.device, dtype=strokes.dtype)
    yy, xx = torch.meshgrid(grid, grid, indexing="ij")
    pix = torch.stack([xx, yy], -1).view(1, -1, 1, 2)  # [1, P, 1, 2]
    ab = (b - a)[:, None]  # [N, 1, K-1, 2]
    t = ((pix - a[:, None]) * ab).sum(-1) / ab.pow(2).sum(-1).clamp_min(1e-8)
    proj = a[:, None] + t.clamp(0, 1)[..., None] * ab  # [N, P, K-1, 2]
    d2 = (pix - proj).pow(2).sum(-1).min(-1).values  # [N, P]
    return torch.exp(-d2 / (2 * sigma**2)).view(-1, size, size)
