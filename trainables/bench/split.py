"""Where an iteration's time goes: data, sender, renderer, f_R, heads, optimiser (forward by
timers, backward by autograd markers), and the renderer alone."""

from __future__ import annotations

import contextlib
import copy
import functools
import time
from collections import defaultdict

from trainables.bench.timing import median_time, sync, timed

COMPONENTS = ("data", "sender", "renderer", "backbone", "heads", "optimiser", "other")
"""Parts of the iteration split; 'backbone' = f_R on canvases, 'heads' = receiver and value."""
_MISSING = object()


def snapshot(trial) -> dict:
    """A copy of ``Trial.state``: weights, optimiser states, random streams and iteration, in
    memory on any device."""
    return copy.deepcopy(trial.state())


def restore(trial, snap: dict) -> None:
    """Put ``trial`` back to ``snap``; a copy, since Adam updates its loaded state in place."""
    trial.load_state(copy.deepcopy(snap))


@contextlib.contextmanager
def count_sender_calls(trial):
    """Counts sender forwards (= steps drawn) while inside; yields a one-item list."""
    n = [0]
    h = trial.agents.sender.register_forward_hook(lambda *_: n.__setitem__(0, n[0] + 1))
    try:
        yield n
    finally:
        h.remove()


# ----------------------------------------------------------------------------- split


@functools.cache
def _mark_function():
    import torch

    class Mark(torch.autograd.Function):
        """Identity whose backward records when the gradient reached this point."""

        @staticmethod
        def forward(ctx, x, split, name):
            ctx.split, ctx.name = split, name
            return x.view_as(x)

        @staticmethod
        def backward(ctx, grad):
            ctx.split.events.append((ctx.split.now(), ctx.name))
            return grad, None, None

    return Mark


class _Split:
    """Forward timers around the components, autograd markers on their outputs for backward.

    Backward: autograd runs nodes roughly in reverse creation order, so the time from the
    gradient reaching a component's output to the next marker is that component's backward.
    Approximate by nature; 'other' is the iteration minus everything attributed.
    """

    def __init__(self, device):
        self.device = device
        self.secs: dict[str, float] = defaultdict(float)
        self.events: list[tuple[float, str]] = []
        self.backward_end: float | None = None

    def now(self) -> float:
        sync(self.device)
        return time.perf_counter()

    def mark(self, name: str, out):
        if getattr(out, "requires_grad", False):
            return _mark_function().apply(out, self, name)
        return out

    def wrap(self, name: str, fn, mark: bool = True, end_backward: bool = False):
        def timed(*args, **kwargs):
            if end_backward and self.backward_end is None:
                self.backward_end = self.now()
            t0 = self.now()
            out = fn(*args, **kwargs)
            self.secs[name] += self.now() - t0
            return self.mark(name, out) if mark else out

        return timed

    def hook(self, name: str, module) -> list:
        start: list[float] = []

        def pre(_mod, _args):
            start.append(self.now())

        def post(_mod, _args, out):
            self.secs[name] += self.now() - start.pop()
            return self.mark(name, out)

        return [module.register_forward_pre_hook(pre), module.register_forward_hook(post)]

    def close_backward(self) -> None:
        ev = self.events + [(self.backward_end or self.now(), "")]
        for (t, name), (t_next, _) in zip(ev, ev[1:]):
            self.secs[name] += t_next - t
        self.events, self.backward_end = [], None


def measure_split(trial, iterations: int) -> dict[str, dict[str, float]]:
    """Seconds per iteration and % of it for each of COMPONENTS, over ``iterations``."""
    a, sp = trial.agents, _Split(trial.device)
    patched = [
        (a, "renderer"),
        (a, "embed"),
        (a.receiver, "logits"),
        (a.receiver, "context_keys"),
        (trial, "random_batch"),
        (trial, "check_grads"),
    ]
    opts = (trial.opt_sender, trial.opt_receiver, trial.opt_value)
    patched += [(opt, "step") for opt in opts]
    saved = [(obj, name, vars(obj).get(name, _MISSING)) for obj, name in patched]
    a.renderer = sp.wrap("renderer", a.renderer)
    a.embed = sp.wrap("backbone", a.embed)
    a.receiver.logits = sp.wrap("heads", a.receiver.logits)
    a.receiver.context_keys = sp.wrap("heads", a.receiver.context_keys)
    trial.random_batch = sp.wrap("data", trial.random_batch, mark=False)
    trial.check_grads = sp.wrap("other", trial.check_grads, mark=False, end_backward=True)
    for opt in opts:
        opt.step = sp.wrap("optimiser", opt.step, mark=False, end_backward=True)
    hooks = sp.hook("sender", a.sender) + sp.hook("heads", a.value)
    total = 0.0
    try:
        for _ in range(iterations):
            dt, _ = timed(trial.train_step, trial.device)
            sp.close_backward()
            total += dt
    finally:
        for h in hooks:
            h.remove()
        for obj, name, value in saved:
            if value is _MISSING:
                delattr(obj, name)  # the instance attribute shadowed a method
            else:
                setattr(obj, name, value)
    secs = {k: sp.secs.get(k, 0.0) for k in COMPONENTS if k != "other"}
    secs["other"] = max(0.0, total - sum(secs.values()))
    return {k: {"s": v / iterations, "pct": 100 * v / total} for k, v in secs.items()}


# ----------------------------------------------------------------------------- the renderer


def bench_renderer(trial, repeats: int) -> dict[str, float]:
    """Our Renderer vs the all-pairs composite of the same strokes (render.allpairs_stroke_maps),
    forward + backward, and forward alone."""
    import torch

    from trainables.render import allpairs_stroke_maps, composite  # torch: as in baseline

    r, dev, cfg = trial.agents.renderer, trial.device, trial.cfg
    g = torch.Generator(dev).manual_seed(0)
    strokes = torch.rand(
        cfg.optim.batch_size, cfg.game.strokes_per_step, 6, generator=g, device=dev
    )
    canvas = torch.zeros(strokes.shape[0], 1, r.size, r.size, device=dev)
    draws = {
        "ours": lambda c, x: r(c, x),
        "allpairs": lambda c, x: composite(c, x, r.size, r.sigma, r.samples, allpairs_stroke_maps),
    }

    def run(draw):
        x = strokes.clone().requires_grad_(True)
        out = draw(canvas, x)
        out.sum().backward()
        return out.detach()

    def fwd(draw):
        with torch.no_grad():
            return draw(canvas, strokes)

    t = {k: median_time(lambda f=f: run(f), dev, repeats) for k, f in draws.items()}
    t_fwd = {k: median_time(lambda f=f: fwd(f), dev, repeats) for k, f in draws.items()}
    out = {k: run(f) for k, f in draws.items()}
    return {
        "ours_s": t["ours"],
        "allpairs_s": t["allpairs"],
        "ratio": t["allpairs"] / t["ours"],
        "ratio_forward": t_fwd["allpairs"] / t_fwd["ours"],
        "max_abs_diff_allpairs": (out["ours"] - out["allpairs"]).abs().max().item(),
    }
