"""Differentiable analytic renderer G of quadratic Bezier strokes (SPEC section 2).

Each stroke (x0, y0, x1, y1, x2, y2) in (0, 1) is sampled at K points along the curve. A
pixel's stroke intensity is an arc-length-weighted sum of Gaussians around those points,
normalised so a long straight stroke peaks at ~1 on its centre line. A 2-D isotropic Gaussian
is the product of two 1-D ones, so the sum over samples is one batched matrix product:

    I[h, w] = sum_k  wgt_k * gy_k(h) * gx_k(w)  =  (Gy * wgt) @ Gx^T      [H, K] @ [K, W]

Cost: pixels x strokes x samples, nothing else. Strokes are composited in order, white on a
black canvas: C <- C * (1 - s) + s. With s = 1 - exp(-3 D) (D a stroke's density), that is
1 - C <- (1 - C) exp(-3 D): compositing S strokes in order multiplies 1 - C by
exp(-3 sum_i D_i), and the sum of the S densities is a single matrix product over all
S x K samples. So one call renders a whole batch's strokes with one bmm and one exp per pixel,
the same numbers as the stroke-by-stroke loop up to rounding (tests check it).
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


def arc_weights(points: torch.Tensor) -> torch.Tensor:
    """points: [..., K, 2] in pixels -> trapezoid arc-length weight of each sample [..., K]."""
    seg = (points[..., 1:, :] - points[..., :-1, :]).pow(2).sum(-1).add(1e-8).sqrt()  # [..., K-1]
    pad = torch.zeros_like(seg[..., :1])
    return 0.5 * (torch.cat([seg, pad], -1) + torch.cat([pad, seg], -1))


# Soft saturation: a centre line (density ~1) is ~0.95 white, overlaps stay below 1.
SATURATION = 3.0


def density(strokes: torch.Tensor, size: int, sigma: float, samples: int) -> torch.Tensor:
    """strokes: [N, M, 6] -> summed density of each row's M strokes, [N, size, size]."""
    n, m, _ = strokes.shape
    pts = bezier_points(strokes, samples) * (size - 1)  # [N, M, K, 2] pixels
    wgt = arc_weights(pts) / (sigma * math.sqrt(2 * math.pi))  # [N, M, K]
    pts, wgt = pts.reshape(n, m * samples, 2), wgt.reshape(n, 1, m * samples)
    grid = torch.arange(size, device=strokes.device, dtype=strokes.dtype)[None, :, None]
    gx = _gauss(grid - pts[:, None, :, 0], sigma)  # [N, W, MK]
    gy = _gauss(grid - pts[:, None, :, 1], sigma)  # [N, H, MK]
    return torch.bmm(gy * wgt, gx.transpose(1, 2))  # [N, H, W]


# Beyond 6.3 sigma (exp(-20) = 2e-9) the 1-D profile is set to 0: the products of far tails
# would otherwise be subnormal floats, which x86 CPUs handle many times slower (forward +
# backward of 32 x 5 strokes at 64 px on one thread: ~5x; docs/benchmarks.md).
TAIL = 20.0


def _gauss(d: torch.Tensor, sigma: float) -> torch.Tensor:
    q = d.square() / (2 * sigma**2)
    # clamped first: exp of a large negative number is itself slow where it underflows
    return torch.exp(-q.clamp_max(TAIL)).masked_fill(q > TAIL, 0.0)


def stroke_maps(strokes: torch.Tensor, size: int, sigma: float, samples: int) -> torch.Tensor:
    """strokes: [N, 6] -> intensity maps [N, size, size] in [0, 1), one per stroke."""
    return 1.0 - torch.exp(-SATURATION * density(strokes[:, None], size, sigma, samples))


def stroke_sigma(canvas_size: int, line_width: float) -> float:
    """Gaussian std in pixels: line_width is given for a 128 px canvas, at least 1 px."""
    return max(1.0, line_width * canvas_size / 128.0)


MAX_GAP = 3.0
"""Most distance between neighbouring samples of a stroke, in sigmas. A sum of Gaussians
sigma apart by d ripples by about 2 exp(-2 pi^2 sigma^2 / d^2) of its density: 22 % at
3 sigma, which the saturation flattens to a centre line above 0.85 (peak 0.95); at 7.7
sigma (16 samples on a 115 px stroke) it falls to 0.01 between samples, a dotted line."""


def min_samples(size: int, sigma: float) -> int:
    """Samples per stroke that keep every stroke's neighbouring samples MAX_GAP sigmas apart.

    A quadratic Bezier's speed |B'(s)| = 2 |(1 - s)(p1 - p0) + s (p2 - p1)| is at most twice
    the canvas diagonal, so K samples at even s are at most 2 diag / (K - 1) pixels apart,
    whatever the stroke's length or bend."""
    diag = math.sqrt(2.0) * (size - 1)
    return math.ceil(2.0 * diag / (MAX_GAP * sigma)) + 1


class Renderer:
    """C_{t+1} = G(C_t, a_t) for a batch: canvas [B, 1, H, W], strokes [B, S, 6].

    ``samples`` is a floor: the renderer takes at least ``min_samples`` of its canvas, so
    no stroke has gaps at any canvas size (tests/trainables/test_render.py)."""

    def __init__(self, size: int, line_width: float = 1.5, samples: int = 48):
        self.size = size
        self.sigma = stroke_sigma(size, line_width)
        self.samples = max(samples, min_samples(size, self.sigma))

    def __call__(self, canvas: torch.Tensor, strokes: torch.Tensor) -> torch.Tensor:
        dens = density(strokes, self.size, self.sigma, self.samples)  # [B, H, W]
        return 1.0 - (1.0 - canvas) * torch.exp(-SATURATION * dens)[:, None]


def composite(canvas, strokes, size: int, sigma: float, samples: int, maps_fn=stroke_maps):
    """The composite stroke by stroke, C <- C (1 - s) + s in drawing order, with the stroke
    maps of ``maps_fn``: canvas [B, 1, H, W], strokes [B, S, 6].
    What ``Renderer`` computes in closed form; tests and the benchmark compare the two."""
    b, n, _ = strokes.shape
    maps = maps_fn(strokes.reshape(b * n, STROKE_PARAMS), size, sigma, samples)
    maps = maps.view(b, n, size, size)
    out = canvas[:, 0]
    for i in range(n):
        out = out * (1 - maps[:, i]) + maps[:, i]
    return out[:, None]


def allpairs_stroke_maps(
    strokes: torch.Tensor, size: int, sigma: float, samples: int
) -> torch.Tensor:
    """``stroke_maps`` the straightforward way, the reference for tests and the bench.

    strokes [N, 6] -> [N, size, size]: the same arc-length weights and saturation, but every
    pixel against every sample point (an [N, P, K] tensor of Gaussians), no separable matmul
    and no cut tails.
    """
    pts = bezier_points(strokes, samples) * (size - 1)  # [N, K, 2]
    wgt = arc_weights(pts) / (sigma * math.sqrt(2 * math.pi))  # [N, K]
    grid = torch.arange(size, device=strokes.device, dtype=strokes.dtype)
    yy, xx = torch.meshgrid(grid, grid, indexing="ij")
    pix = torch.stack([xx, yy], -1).view(1, -1, 1, 2)  # [1, P, 1, 2]
    d2 = (pix - pts[:, None]).pow(2).sum(-1)  # [N, P, K]
    dens = (torch.exp(-d2 / (2 * sigma**2)) * wgt[:, None]).sum(-1)  # [N, P]
    return (1.0 - torch.exp(-SATURATION * dens)).view(-1, size, size)
