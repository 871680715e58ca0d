"""Typed, frozen configuration of one trial, one dataclass per concern.

A grid's ``overrides`` and ``sketchsweep trial --set key=value`` address fields by
their flat name (``batch_size``, ``canvas_size``...): every field name is unique
across the four dataclasses, and an unknown name is an error.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any

from trainables.errors import UserError

SETTINGS = ("complete", "max-step", "sender-fixed", "one-step", "retrieve", "cumulative")


class ConfigError(UserError):
    """A configuration value or key that cannot be used; the message names the fix."""


@dataclass(frozen=True)
class GameConfig:
    setting: str = "complete"
    """One of SETTINGS (SPEC section 4)."""
    gamma: float = 0.85
    """Reward discount per sender step, in (0, 1]."""
    max_steps: int = 7
    """T, the most sender steps of a game (one-step forces 1)."""
    num_choices: int = 3
    """M, images in the receiver's context."""
    strokes_per_step: int = 5
    """Strokes the sender emits at every step."""
    lam: float = 0.95
    """Lambda of the lambda-returns [ref]."""
    timeout_reward: float = -1.0
    """Reward of waiting through the last step: a failed game (ours; see README)."""
    bootstrap_last: bool = False
    """Value waiting at the last step T - 1 by gamma v_phi(X_T), drawing one more step for
    X_T, as SPEC section 3 and the reference do, instead of by ``timeout_reward`` (which stays
    the reward the returns see). The reference: true with timeout_reward 0."""


@dataclass(frozen=True)
class DataConfig:
    dataset: str = "emoji40"
    """'emoji40' (bundled) or a path to a Sketchy, reference-layout or class-folder tree."""
    sketch: str = "auto"
    """Sender's f_S: 'auto' (dataset sketch if shipped, else xdog), 'dataset', 'xdog' or 'canny'."""
    train_classes: int = 30
    """Training classes (seen and unseen-instance games)."""
    unseen_classes: int = 10
    """Held-out classes (unseen-class games)."""
    seen_per_class: int = 10
    """Training images per training class."""
    unseen_per_class: int = 10
    """Unseen-instance images per training class."""
    unseen_class_per_class: int = 10
    """Images per held-out class."""
    split_seed: int = 0
    """Seed of the class/instance split and of the fixed test games (not the trial seed)."""


@dataclass(frozen=True)
class AgentConfig:
    canvas_size: int = 128
    """Canvas and image side in pixels."""
    backbone: str = "vgg16"
    """Receiver's frozen f_R: 'efficientnet_lite0' or 'vgg16'."""
    backbone_weights: str = ""
    """File with the backbone's weights ('' = the backbone's default place)."""
    embed_dim: int = 100
    """Width of the bias-free K/Q projections and of the value-net projections [ref]."""
    wait_bias: float = 0.0
    """Constant added to the receiver's wait logit (ours; 0 = SPEC and [ref]). Below 0 the
    untrained receiver prefers to choose; see docs/results.md for what that does under
    ``bootstrap_last``."""
    sender_width: int = 64
    """Channels of the sender's first ResNet-18 stage (64 = ResNet-18)."""
    sender_noise: float = 0.05
    """Std of the sender's Gaussian exploration in training [ref]; 0 at test."""
    line_width: float = 1.0
    """Stroke half-width in pixels of a 128 px canvas (scaled with the canvas)."""
    curve_samples: int = 16
    """Points sampled along each Bezier stroke by the renderer."""
    pretrain_iterations: int = 3000
    """Sender pretraining iterations (to draw the line drawing stroke by stroke)."""
    pretrain_batch: int = 32
    """Sender pretraining batch size."""
    pretrain_weights: str = "mean"
    """How pretraining weights the canvas distances d_1..d_T of the T steps: ``mean`` (ours:
    every step's canvas alike) or ``discounted`` (Learning to Paint's return of the per-step
    improvements, discount 0.95, which puts 0.74 of the weight on the final canvas)."""


@dataclass(frozen=True)
class OptimConfig:
    iterations: int = 30000
    """Training iterations (paper 30k; [ref] 50k)."""
    batch_size: int = 64
    """Games per iteration."""
    lr: float = 1e-4
    """Adam learning rate of the receiver and the value net."""
    sender_lr: float = 1e-4
    """Adam learning rate the sender warms up to."""
    warmup: int = 2000
    """Sender lr warms up linearly from 0 over this many iterations (not in sender-fixed)."""
    decay_every: int = 1000
    """After warmup, lr *= decay ** ((i - warmup) / decay_every)."""
    sender_decay: float = 0.99
    """Sender lr decay base [ref]."""
    receiver_decay: float = 0.95
    """Receiver lr decay base [ref]; the paper says 0.99."""
    receiver_lr_floor: float = 5e-6
    """Receiver lr decays only while above this [ref]."""


@dataclass(frozen=True)
class TrialConfig:
    game: GameConfig = field(default_factory=GameConfig)
    data: DataConfig = field(default_factory=DataConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    seed: int = 0
    """Trial seed: initial weights, batches, exploration."""
    val_every: int = 100
    """Validate (10 random batches, and the k-step probe) every this many iterations."""
    val_batches: int = 10
    """Random batches per validation."""
    test_every: int = 1000
    """Play the three fixed test sets every this many iterations (and at the end)."""
    flush_every: int = 100
    """Write the buffered metrics and a checkpoint every this many iterations."""
    device: str = "auto"
    """'auto' (cuda if present), 'cpu' or 'cuda'."""
    threads: int = 1
    """Torch CPU threads of this trial."""
    fast: bool = True
    """bf16 autocast of f_R on CUDA (float32 on CPU regardless; channels_last always)."""

    @property
    def steps(self) -> int:
        """Sender steps a game may take in this setting."""
        return 1 if self.game.setting == "one-step" else self.game.max_steps

    def to_flat(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                out.update(dataclasses.asdict(v))
            else:
                out[f.name] = v
        return out


_SECTIONS = {"game": GameConfig, "data": DataConfig, "agent": AgentConfig, "optim": OptimConfig}
_TOP = [f.name for f in fields(TrialConfig) if f.name not in _SECTIONS]


def field_names() -> list[str]:
    """Every flat field name a preset override may set."""
    names = list(_TOP)
    for cls in _SECTIONS.values():
        names += [f.name for f in fields(cls)]
    return names


def _field_type(name: str) -> type:
    for cls in [TrialConfig, *_SECTIONS.values()]:
        for f in fields(cls):
            if f.name == name:
                return {"int": int, "float": float, "str": str, "bool": bool}[str(f.type)]
    raise KeyError(name)


def coerce(name: str, value: Any) -> Any:
    """``value`` as the type of field ``name`` (strings from the command line too)."""
    typ = _field_type(name)
    if typ is bool:
        if isinstance(value, str):
            if value.lower() in ("1", "true", "yes"):
                return True
            if value.lower() in ("0", "false", "no"):
                return False
            raise ConfigError(f"{name}: {value!r} is not a boolean (use true or false)")
        return bool(value)
    if typ is int:
        bad_float = isinstance(value, float) and not value.is_integer()
        bad_str = isinstance(value, str) and not value.strip().lstrip("-").isdigit()
        if isinstance(value, bool) or bad_float or bad_str:
            raise ConfigError(f"{name}: {value!r} is not an integer")
    if typ is float and isinstance(value, bool):
        raise ConfigError(f"{name}: {value!r} is not a number")
    try:
        return typ(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: {value!r} is not a {typ.__name__}") from None


PRESETS: dict[str, dict[str, Any]] = {
    # SPEC section 3 numbers, 128 px, VGG16 as in the paper.
    "paper": {},
    # Ours, to run a whole trial in minutes on 2 CPU cores on emoji40: a 64 px canvas,
    # a quarter-width sender, EfficientNet-Lite0, and the schedules scaled to the budget.
    "quick": {
        "canvas_size": 64,
        "backbone": "efficientnet_lite0",
        "sender_width": 16,
        "curve_samples": 32,
        "pretrain_iterations": 300,
        "pretrain_batch": 32,
        "iterations": 600,
        "batch_size": 32,
        "lr": 3e-4,
        "sender_lr": 3e-5,
        "warmup": 300,
        "decay_every": 500,
        "val_every": 50,
        "val_batches": 4,
        "test_every": 500,
        "flush_every": 50,
    },
}


def make_config(preset: str = "quick", **overrides: Any) -> TrialConfig:
    """The preset with ``overrides`` (flat field names) applied and checked."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}: use one of {', '.join(PRESETS)}")
    flat = {**PRESETS[preset], **overrides}
    known = set(field_names())
    unknown = sorted(set(flat) - known)
    if unknown:
        raise ConfigError(
            f"unknown config field(s) {', '.join(unknown)}: valid fields are {', '.join(sorted(known))}"
        )
    flat = {k: coerce(k, v) for k, v in flat.items()}
    parts = {}
    for sec, cls in _SECTIONS.items():
        names = {f.name for f in fields(cls)}
        parts[sec] = cls(**{k: v for k, v in flat.items() if k in names})
    cfg = TrialConfig(**parts, **{k: v for k, v in flat.items() if k in _TOP})
    validate(cfg)
    return cfg


def from_flat(flat: dict[str, Any]) -> TrialConfig:
    """Inverse of ``TrialConfig.to_flat`` (no preset applied)."""
    return make_config("paper", **{k: v for k, v in flat.items()})


def validate(cfg: TrialConfig) -> None:
    g, o = cfg.game, cfg.optim
    if g.setting not in SETTINGS:
        raise ConfigError(f"unknown setting {g.setting!r}: use one of {', '.join(SETTINGS)}")
    if not (isinstance(g.gamma, float) and math.isfinite(g.gamma) and 0 < g.gamma <= 1):
        raise ConfigError(f"gamma {g.gamma!r} is outside (0, 1]")
    for name in (
        "iterations",
        "batch_size",
        "max_steps",
        "num_choices",
        "strokes_per_step",
        "val_every",
        "val_batches",
        "test_every",
        "flush_every",
        "threads",
    ):
        v = cfg.to_flat()[name]
        if v <= 0:
            raise ConfigError(f"{name} must be a positive integer, got {v}")
    if o.warmup < 0:
        raise ConfigError(f"warmup must be >= 0, got {o.warmup}")
    if cfg.agent.pretrain_weights not in ("mean", "discounted"):
        raise ConfigError(
            f"pretrain_weights {cfg.agent.pretrain_weights!r}: use mean or discounted")
    if cfg.agent.canvas_size < 16:
        raise ConfigError(f"canvas_size must be at least 16, got {cfg.agent.canvas_size}")
    if cfg.data.sketch not in ("auto", "dataset", "xdog", "canny"):
        raise ConfigError(f"sketch {cfg.data.sketch!r}: use auto, dataset, xdog or canny")
    if cfg.device not in ("auto", "cpu", "cuda"):
        raise ConfigError(f"device {cfg.device!r}: use auto, cpu or cuda")
