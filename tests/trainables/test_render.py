import pytest
import torch

from trainables.render import (
    Renderer,
    allpairs_stroke_maps,
    bezier_points,
    composite,
    min_samples,
    stroke_maps,
)


def test_straight_stroke_draws_its_line():
    # a horizontal stroke across the middle of a 32 px canvas
    strokes = torch.tensor([[0.1, 0.5, 0.5, 0.5, 0.9, 0.5]])
    m = stroke_maps(strokes, 32, sigma=1.0, samples=32)[0]
    row = round(0.5 * 31)
    assert m[row, 8:24].min() > 0.9  # on the line: white
    assert m[row + 4].max() < 0.01  # 4 px away: black
    assert m[row, 0] < 0.01  # 3 px beyond its start


def test_matches_the_allpairs_renderer():
    """The separable matmul with cut tails is the all-pairs sum of Gaussians up to rounding."""
    strokes = torch.rand(7, 6, generator=torch.Generator().manual_seed(0))
    fast = stroke_maps(strokes, 24, 1.5, 10)
    slow = allpairs_stroke_maps(strokes, 24, 1.5, 10)
    assert slow.shape == (7, 24, 24)
    assert torch.allclose(fast, slow, atol=1e-5)


def test_compositing_white_on_black():
    r = Renderer(32, 1.5, 24)
    canvas = torch.zeros(2, 1, 32, 32)
    strokes = torch.rand(2, 5, 6)
    out = r(canvas, strokes)
    assert out.shape == (2, 1, 32, 32)
    assert out.min() >= 0 and out.max() <= 1
    # drawing the same strokes again never darkens a pixel: C(1 - s) + s >= C
    again = r(out, strokes)
    assert (again >= out - 1e-6).all()


def test_gradient_finite_differences():
    torch.manual_seed(1)
    strokes = torch.rand(2, 6, dtype=torch.float64).mul(0.6).add(0.2).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda s: stroke_maps(s, 12, 1.0, 10), (strokes,), atol=1e-5)


def test_closed_form_equals_stroke_by_stroke_compositing():
    """Renderer's exp(-3 sum D) composite is the loop C <- C (1 - s) + s, values and grads."""
    torch.manual_seed(2)
    r = Renderer(24, 1.5, 12)
    canvas = torch.rand(3, 1, 24, 24, dtype=torch.float64)
    strokes = torch.rand(3, 5, 6, dtype=torch.float64, requires_grad=True)
    fast = r(canvas, strokes)
    loop = composite(canvas, strokes, r.size, r.sigma, r.samples)
    assert torch.allclose(fast, loop, atol=1e-12)
    w = torch.rand_like(fast)
    g_fast, = torch.autograd.grad((fast * w).sum(), strokes)
    g_loop, = torch.autograd.grad((loop * w).sum(), strokes)
    assert torch.allclose(g_fast, g_loop, atol=1e-10)


def test_renderer_gradient_finite_differences():
    torch.manual_seed(3)
    r = Renderer(12, 1.5, 8)
    canvas = torch.rand(1, 1, 12, 12, dtype=torch.float64)
    strokes = torch.rand(1, 3, 6, dtype=torch.float64).mul(0.6).add(0.2).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda s: r(canvas, s), (strokes,), atol=1e-5)


def _centre_line(size: int, stroke: list[float], samples: int = 16) -> torch.Tensor:
    """The rendered canvas read (bilinearly) along the stroke's centre line, away from its
    ends, where a Gaussian line fades out."""
    r = Renderer(size, 1.0, samples)
    canvas = r(torch.zeros(1, 1, size, size), torch.tensor([[stroke]]))[0, 0]
    pts = bezier_points(torch.tensor(stroke), 4000) * (size - 1)
    grid = (pts / (size - 1) * 2 - 1)[None, None]
    line = torch.nn.functional.grid_sample(canvas[None, None], grid, align_corners=True)
    return line[0, 0, 0, 200:-200]


@pytest.mark.parametrize("size", [64, 128, 256])
@pytest.mark.parametrize("stroke", [
    [0.02, 0.02, 0.5, 0.5, 0.98, 0.98],  # the canvas diagonal
    [0.1, 0.5, 0.5, 0.0, 0.9, 0.5],  # an arc
    [0.0, 0.0, 1.0, 1.0, 1.0, 0.0],  # a hook longer than the diagonal, fast at its bend
], ids=["diagonal", "arc", "hook"])
def test_no_stroke_has_gaps(size, stroke):
    """The centre line of a long stroke stays above 0.8 everywhere and within 15 % of its own
    peak (a centre line's density is ~1: 0.95 after the saturation). Without the floor, at 16
    samples, the diagonal at 128 px falls to 0.00 between samples (the next test)."""
    line = _centre_line(size, stroke)
    assert line.min() > 0.8 and line.min() > 0.85 * line.max(), (line.min(), line.max())


def test_sixteen_samples_are_dotted():
    """What the floor guards against: the same diagonal with 16 samples forced."""
    r = Renderer(128, 1.0, 16)
    r.samples = 16
    canvas = r(torch.zeros(1, 1, 128, 128), torch.tensor([[[0.02, 0.02, 0.5, 0.5, 0.98, 0.98]]]))
    diag = canvas[0, 0].diagonal()[10:-10]
    assert diag.min() < 0.1 and min_samples(128, r.sigma) == 121 and min_samples(64, 1.0) == 61
