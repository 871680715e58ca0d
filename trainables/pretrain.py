"""Pretraining g_S to draw (SPEC section 2): reproduce the target line drawing stroke by stroke.

Over T steps the sender adds strokes to a blank canvas. The distance d_t between canvas and
line drawing after step t is a soft Dice at full resolution and blurred (the blur gives a
stroke a gradient towards lines it does not yet touch); the loss, back-propagated through the
differentiable renderer, is the mean of d_1..d_T (``pretrain_weights=mean``) or Learning to
Paint's discounted return of the per-step improvements d_(t-1) - d_t (``discounted``).
Pretraining is handed a ``config.SenderSpec``, everything it reads, and pretrained senders are
cached by content: the dataset and every field of that spec; a file lock keeps two writers
apart (its holder's pid beside it, for the one who waits to name).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import io
import json
import os
import socket
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from trainables.agents import make_renderer, make_sender
from trainables.cache import cache_dir, lock_news_s
from trainables.config import SenderSpec, TrialConfig
from trainables.data import load_dataset
from trainables.results.files import write_atomic
from trainables.sender import coord_planes, sender_planes

SENDER_CODE = 3
"""The version of the sender's computation, in its key: a cache written by code that
computes the sender differently is never reused. Raise it when a change to the sender, the
renderer or pretraining changes the weights pretraining makes from the same spec (today's:
the sender runs NCHW, so its gradients do not depend on the thread count,
tests/trainables/test_threads.py; the renderer takes at least render.min_samples points a
stroke, so strokes have no gaps)."""


def sender_key(spec: SenderSpec, ds) -> str:
    """Content key of a pretrained sender: every field of ``spec``, the dataset's files and
    split (its fingerprint), its sketches and SENDER_CODE."""
    content = {
        "dataset": ds.fingerprint,
        "sketch_source": ds.sketch_source,
        "sender_code": SENDER_CODE,
        "spec": dataclasses.asdict(spec),
    }
    blob = json.dumps(content, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    r = int(3 * sigma)
    g = torch.exp(-(torch.arange(-r, r + 1, dtype=x.dtype, device=x.device) ** 2) / (2 * sigma**2))
    g = g / g.sum()
    x = F.conv2d(F.pad(x, (r, r, 0, 0), mode="replicate"), g.view(1, 1, 1, -1))
    return F.conv2d(F.pad(x, (0, 0, r, r), mode="replicate"), g.view(1, 1, -1, 1))


def _dice(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """1 - soft Dice overlap per image, averaged: 0 for equal maps, 1 for an empty canvas."""
    inter = (a * b).sum((1, 2, 3))
    return (1 - 2 * inter / (a.pow(2).sum((1, 2, 3)) + b.pow(2).sum((1, 2, 3)) + 1e-6)).mean()


def _sigmas(size: int) -> tuple[float, float]:
    s = size / 64
    return 1.5 * s, 4.0 * s


def blurred_targets(target: torch.Tensor) -> list[torch.Tensor]:
    """The line drawing [B, 1, H, W] sharp and at two blurs, computed once per batch."""
    return [target] + [_blur(target, sig) for sig in _sigmas(target.shape[-1])]


def draw_loss(canvas: torch.Tensor, targets: list[torch.Tensor]) -> torch.Tensor:
    """Distance of canvas [B, 1, H, W] to a line drawing (``blurred_targets`` of it).

    Soft Dice at three blurs: it rewards covering the lines as much as staying on them (a
    plain pixel distance to thin lines is smallest for an empty canvas), and the blur lets a
    stroke feel a line a few pixels away.
    """
    views = [canvas] + [_blur(canvas, sig) for sig in _sigmas(canvas.shape[-1])]
    return sum(_dice(v, t) for v, t in zip(views, targets)) / len(views)


L2P_DISCOUNT = 0.95


def step_weights(steps: int, kind: str) -> list[float]:
    """Weights of d_1..d_T in the pretraining loss; they sum to 1.

    ``mean``: 1/T each. ``discounted``: the negated return sum_t g^(t-1) (d_(t-1) - d_t) of
    Learning to Paint (d_0, the empty canvas, is a constant), which weights step t < T by
    (1 - g) g^(t-1) and the final canvas by g^(T-1).
    """
    if kind == "mean":
        return [1 / steps] * steps
    g = L2P_DISCOUNT
    return [(1 - g) * g ** (t - 1) for t in range(1, steps)] + [g ** (steps - 1)]


def draw(
    sender, renderer, sketch: torch.Tensor, steps: int, grad: bool = False
) -> list[torch.Tensor]:
    """Canvases after each of ``steps`` steps, no exploration: list of [B, 1, H, W]."""
    coords = coord_planes(sketch.shape[-1], sketch.device)
    canvas = torch.zeros_like(sketch)
    out = []
    with torch.set_grad_enabled(grad):
        for t in range(steps):
            canvas = renderer(canvas, sender(sender_planes(canvas, sketch, t, steps, coords)))
            out.append(canvas)
    return out


@torch.no_grad()
def reconstruction(
    sender, renderer, sketches: torch.Tensor, steps: int, tol: int = 2
) -> dict[str, float]:
    """How well the final canvas covers held-out line drawings.

    ``l2``: mean squared pixel error (least for a blank canvas: it rises as strokes are drawn
    near, not exactly on, the lines, so it is no measure of the drawing). ``f1``: stroke pixels (> 0.5) within ``tol`` px of a target
    line (precision) and target line pixels within ``tol`` px of a stroke (recall).
    ``recall_by_step``: the recall after each step, how the drawing grows over the T steps.
    """
    was = sender.training
    sender.eval()  # BatchNorm's running statistics, as the game uses them
    canvases = draw(sender, renderer, sketches, steps)
    sender.train(was)
    by_step = [_match(c, sketches, tol) for c in canvases]
    return {
        "l2": F.mse_loss(canvases[-1], sketches).item(),
        **by_step[-1],
        "recall_by_step": [round(m["recall"], 4) for m in by_step],
    }


def _match(canvas: torch.Tensor, sketches: torch.Tensor, tol: int) -> dict[str, float]:
    pred, tgt = canvas > 0.5, sketches > 0.5
    k = 2 * tol + 1
    near = lambda m: F.max_pool2d(m.float(), k, 1, tol) > 0  # noqa: E731
    prec = (pred & near(tgt)).sum() / pred.sum().clamp_min(1)
    rec = (tgt & near(pred)).sum() / tgt.sum().clamp_min(1)
    f1 = 2 * prec * rec / (prec + rec).clamp_min(1e-8)
    return {"precision": prec.item(), "recall": rec.item(), "f1": f1.item()}


def _sketch_tensor(split, device) -> torch.Tensor:
    return torch.from_numpy(split.sketches).float().div(255)[:, None].to(device)


def pretrain(spec: SenderSpec, ds, progress: bool = False, device: str = "cpu"):
    """Train a sender on the seen training images' line drawings of ``ds`` (the dataset at
    ``spec``'s canvas size); returns (sender, report)."""
    p = spec.pretrain
    torch.manual_seed(p.pretrain_seed)
    gen = torch.Generator().manual_seed(p.pretrain_seed)
    sender, renderer = make_sender(spec).to(device), make_renderer(spec.renderer)
    train = _sketch_tensor(ds.seen, device)
    held = _sketch_tensor(ds.unseen_instance, device)
    steps = spec.max_steps
    report = {"untrained": reconstruction(sender, renderer, held, steps)}
    lr = p.pretrain_lr
    opt = torch.optim.Adam(sender.parameters(), lr=lr)
    n_it = p.pretrain_iterations
    weights = step_weights(steps, p.pretrain_weights)
    bar = _bar(n_it, progress)
    for i in range(n_it):
        idx = torch.randint(0, len(train), (p.pretrain_batch,), generator=gen)
        x = train[idx]
        flip = torch.rand(len(idx), generator=gen) < 0.5
        x = torch.where(flip[:, None, None, None], x.flip(-1), x)
        for g in opt.param_groups:
            g["lr"] = lr * 0.5 * (1 + np.cos(np.pi * i / n_it))
        canvases = draw(sender, renderer, x, steps, grad=True)
        targets = blurred_targets(x)
        loss = sum(w * draw_loss(c, targets) for w, c in zip(weights, canvases))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{loss.item():.4f}")
    if bar is not None:
        bar.close()
    report["pretrained"] = reconstruction(sender, renderer, held, steps)
    return sender, report


def _bar(total: int, on: bool):
    if not on:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc="pretrain sender", unit="it", mininterval=2.0)


def _holder(pid_file: Path) -> str:
    """Who holds a sender's lock, from the pid file its holder wrote beside it."""
    try:
        who = json.loads(pid_file.read_text())
        where = "" if who["host"] == socket.gethostname() else f" on {who['host']}"
        since = time.strftime("%H:%M:%S", time.localtime(who["since"]))
        return f"pid {who['pid']}{where} (since {since})"
    except Exception:  # no pid file yet, or an older holder that writes none
        return "another process (pid unknown)"


@contextlib.contextmanager
def sender_lock(path: Path, log=None, every: float | None = None):
    """The file lock ``<path>.lock`` of one cached sender, held while inside; its holder's pid
    in ``<path>.lock.pid`` meanwhile. While another process holds it, ``log`` (if given) gets a
    line at once and then every ``every`` s (``lock_news_s()``) naming the lock and its holder."""
    from filelock import FileLock, Timeout

    lock_path = f"{path}.lock"
    pid_file = Path(f"{lock_path}.pid")
    every = lock_news_s() if every is None else every
    lock = FileLock(lock_path)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        t0 = time.monotonic()
        if log is not None:
            log(f"waiting for {lock_path}: {_holder(pid_file)} is pretraining the same sender")
        while True:
            try:
                lock.acquire(timeout=every)
                break
            except Timeout:
                if log is not None:
                    waited, who = round(time.monotonic() - t0), _holder(pid_file)
                    log(f"still waiting for {lock_path} ({waited} s so far), held by {who}")
    try:
        who = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        write_atomic(pid_file, json.dumps(who).encode())
        yield
    finally:
        pid_file.unlink(missing_ok=True)
        lock.release()


def pretrained_sender(cfg: TrialConfig, progress: bool = False, dataset=None, log=None) -> bytes:
    """The cached pretrained sender's state bytes; pretrains on first use (under a file lock),
    with ``pretrain_threads`` torch threads whoever calls, so the sender is one per key.
    While another process holds the lock, ``log`` (``print`` if ``progress``) says so every
    ``lock_news_s()``."""

    spec = cfg.sender_spec
    size = spec.renderer.canvas_size
    ds = dataset if dataset is not None else load_dataset(cfg.data, size=size)
    key = sender_key(spec, ds)
    folder = cache_dir() / "senders"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{key}.pt"
    if log is None and progress:
        log = functools.partial(print, flush=True)
    with sender_lock(path, log):
        if path.exists():
            try:
                data = path.read_bytes()
                torch.load(io.BytesIO(data), weights_only=True)
                if progress:
                    _print_cached_report(path)
                return data
            except Exception:  # a damaged cache file: train again
                path.unlink(missing_ok=True)
        before = torch.get_num_threads()
        torch.set_num_threads(spec.pretrain.pretrain_threads)
        try:
            sender, report = pretrain(spec, ds, progress=progress)
        finally:
            torch.set_num_threads(before)
        buf = io.BytesIO()
        torch.save(sender.state_dict(), buf)
        write_atomic(path, buf.getvalue())
        write_atomic(
            path.with_suffix(".json"), json.dumps({"key": key, **report}, indent=1).encode()
        )
        if progress:
            print(format_report(report))
        return buf.getvalue()


def _print_cached_report(path: Path) -> None:
    meta = path.with_suffix(".json")
    if meta.exists():
        print(f"pretrained sender from the cache ({path})")
        print(format_report(json.loads(meta.read_text())))


def format_report(report: dict) -> str:
    """The pretraining's report in two lines: f1 (and its precision and recall) before and
    after. The pixel error ``l2`` stays in the report's JSON only: it is least for a blank
    canvas, so it rises as the sender learns to draw strokes near, not on, the thin lines."""
    u, p = report["untrained"], report["pretrained"]
    line = (
        "held-out reconstruction (unseen-instance line drawings): "
        f"untrained f1 {u['f1']:.3f} -> pretrained f1 {p['f1']:.3f} "
        f"(precision {p['precision']:.2f}, recall {p['recall']:.2f})"
    )
    if "recall_by_step" in p:
        line += "\nrecall of the lines after each step: " + " ".join(
            f"{r:.2f}" for r in p["recall_by_step"]
        )
    return line
