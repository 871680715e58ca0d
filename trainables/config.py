"""Typed, frozen configuration of one trial, one dataclass per concern: the game, the data,
the receiver, the sender, the renderer, the sender's pretraining, the optimisation, and the
trial itself holding them.

A grid's ``overrides`` and ``sketchsweep trial --set key=value`` address fields by
their flat name (``batch_size``, ``canvas_size``...): every field name is unique
across the parts, and an unknown name is an error. Every field declares its domain where it
is declared: a number's range beside it (``_num``), a choice's values in its ``Literal``
type, any string or true / false by its type; ``validate`` refuses a value outside it in one
line, whoever builds the config.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Collection
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from trainables.errors import UserError, unknown_names
from trainables.results.columns import is_eval_point, searched, trial_name


@dataclass(frozen=True)
class Setting:
    """What a setting means (SPEC section 4): code asks this table, never the name."""

    sender_trained: bool
    """The sender learns (its gradient flows through the canvases)."""
    early_decision: bool
    """The receiver may choose before the last step."""
    one_step: bool
    """The game has one sender step instead of T."""
    objective: str
    """'surrogate' (eq. 3 with a learned value), 'reinforce_final' or 'reinforce_cumulative'."""

    @property
    def learns_value(self) -> bool:
        return self.objective == "surrogate"


SETTING_TABLE: dict[str, Setting] = {
    "complete": Setting(True, True, False, "surrogate"),
    "max-step": Setting(True, False, False, "surrogate"),
    "sender-fixed": Setting(False, True, False, "surrogate"),
    "one-step": Setting(True, True, True, "surrogate"),
    "retrieve": Setting(False, False, False, "reinforce_final"),
    "cumulative": Setting(True, True, False, "reinforce_cumulative"),
}
SETTINGS = tuple(SETTING_TABLE)
"""The settings as shipped, in order; validation asks SETTING_TABLE itself, so a row added to
the table is a setting like the others (tests/trainables/test_game.py adds one)."""


BackboneName = Literal["efficientnet_lite0", "efficientnet_lite1", "efficientnet_lite2", "vgg16"]
"""The receiver backbones f_R; trainables.backbones.BACKBONES builds each of them."""
BackboneInput = Literal["raw_bgr", "imagenet"]
"""How f_R sees its input (trainables.backbones.INPUTS)."""
SenderNorm = Literal["batch", "group"]
"""The sender's normalisations: BatchNorm [ref] or GroupNorm (trainables.sender)."""
SketchMethod = Literal["auto", "dataset", "xdog", "canny"]
"""The sender's line drawings f_S (trainables.data)."""
PretrainWeights = Literal["mean", "discounted"]
ValueInit = Literal["default", "zero"]
Device = Literal["auto", "cpu", "cuda"]


class ConfigError(UserError):
    """A configuration value or key that cannot be used; the message names the fix."""


@dataclass(frozen=True)
class Range:
    """The numbers a numeric field takes: ``lo`` to ``hi`` (None: unbounded), an open end
    excluded; never NaN or inf, and only integers (not bools) where ``integer``."""

    integer: bool
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def admits(self, value: Any) -> bool:
        kinds = int if self.integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return self.hi is None or (value < self.hi if self.hi_open else value <= self.hi)

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a finite number"
        lo, hi = _show(self.lo), _show(self.hi)
        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"{'an integer' if self.integer else 'a number'} in {left}{lo}, {hi}{right}"
        if self.lo is not None:
            return f"{kind} {'>' if self.lo_open else '>='} {lo}"
        if self.hi is not None:
            return f"{kind} {'<' if self.hi_open else '<='} {hi}"
        return kind

    def refusal(self, name: str, value: Any) -> str:
        return f"{name}: {value!r} is outside its domain: {self.describe()}"


@dataclass(frozen=True, eq=False)
class OneOf:
    """The strings a choice field takes; ``options`` is read at every check, so a live
    mapping (SETTING_TABLE) admits the rows added to it."""

    options: Collection[str]

    def admits(self, value: Any) -> bool:
        return isinstance(value, str) and value in self.options

    def describe(self) -> str:
        return f"one of {', '.join(self.options)}"

    def refusal(self, name: str, value: Any) -> str:
        return f"{name}: {value!r} is not allowed: use {self.describe()}"


@dataclass(frozen=True)
class Kind:
    """Every value of one type: any string (a name or path), or true / false."""

    type: type

    def admits(self, value: Any) -> bool:
        return isinstance(value, self.type)

    def describe(self) -> str:
        return "true or false" if self.type is bool else "a string"

    def refusal(self, name: str, value: Any) -> str:
        return f"{name}: {value!r} is outside its domain: {self.describe()}"


Domain = Range | OneOf | Kind


def _show(bound: float | None) -> str:
    return "" if bound is None else f"{bound:g}"


def _num(
    default: float,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Any:
    """A numeric field of ``default``'s type (int or float) taking ``Range(lo, hi)``."""
    domain = Range(type(default) is int, lo, hi, lo_open, hi_open)
    return field(default=default, metadata={"domain": domain})


def _one_of(default: str, options: Collection[str]) -> Any:
    """A choice field taking the strings in ``options`` as they are at each check (a live
    mapping: SETTING_TABLE); a fixed choice is a ``Literal`` type instead."""
    return field(default=default, metadata={"domain": OneOf(options)})


@dataclass(frozen=True)
class GameConfig:
    """The rules of a game and how a training game is played."""

    setting: str = _one_of("complete", SETTING_TABLE)
    """One of SETTINGS (SPEC section 4)."""
    gamma: float = _num(0.85, 0, 1, lo_open=True)
    """Reward discount per sender step, in (0, 1]."""
    max_steps: int = _num(7, 1)
    """T, the most sender steps of a game (one-step forces 1)."""
    num_choices: int = _num(3, 2)
    """M, images in the receiver's context."""
    strokes_per_step: int = _num(5, 1)
    """Strokes the sender emits at every step."""
    sender_noise: float = _num(0.0, 0)
    """Std of the sender's Gaussian exploration in training games (ours, an experiment);
    [ref]'s noise flag defaults to off and its commands never set it. Always 0 at test."""
    lam: float = _num(0.95, 0, 1)
    """Lambda of the lambda-returns [ref]."""
    timeout_reward: float = _num(0.0)
    """Reward of waiting through the last step T - 1, a failed game: [ref] 0 (``-step_cost``);
    -1 prices it as a wrong guess (ours, an experiment; docs/fidelity.md, row "waiting")."""
    bootstrap_last: bool = True
    """Value waiting at the last step T - 1 by gamma v_phi(X_T), drawing one more step for
    X_T [ref], instead of by ``timeout_reward`` (which stays the reward the returns see)."""
    mask_ended: bool = False
    """Leave the steps after a game ended out of the actor's and value's means (ours, an
    experiment). [ref] averages over every (game, step) recorded, an ended game's wait valued
    gamma v_phi at that step."""
    must_choose_last: bool = False
    """max-step and retrieve: the receiver must choose at the last step (ours, an experiment).
    [ref] samples its real M + 1 probabilities there, so it may still wait: a failed game."""
    sender_image_distinct: bool = False
    """The sender's image is never the context's target image (ours, an experiment; SPEC
    section 1). [ref] draws both from the class's images apart: the same one time in n."""


@dataclass(frozen=True)
class DataConfig:
    """The dataset, its line drawings and its split into the training and test sets."""

    dataset: str = "emoji40"
    """'emoji40' (bundled) or a path to a Sketchy, reference-layout or class-folder tree."""
    sketch: SketchMethod = "auto"
    """Sender's f_S: 'auto' (dataset sketch if shipped, else xdog), 'dataset', 'xdog' or 'canny'."""
    train_classes: int = _num(30, 2)
    """Training classes (seen and unseen-instance games)."""
    unseen_classes: int = _num(10, 2)
    """Held-out classes (unseen-class games)."""
    seen_per_class: int = _num(10, 1)
    """Training images per training class."""
    unseen_per_class: int = _num(10, 1)
    """Unseen-instance images per training class."""
    unseen_class_per_class: int = _num(10, 1)
    """Images per held-out class."""
    split_seed: int = _num(0, 0)
    """Seed of the class/instance split and of the fixed test games (not the trial seed)."""


@dataclass(frozen=True)
class ReceiverConfig:
    """The receiver (the frozen f_R and the K/Q projections) and the value net v_phi beside
    it (trainables.agents.build_agents)."""

    backbone: BackboneName = "vgg16"
    """Receiver's frozen f_R: 'vgg16' [ref], 'efficientnet_lite0', or the larger
    'efficientnet_lite1' / 'efficientnet_lite2' (extra ``lite``; ours, an experiment)."""
    backbone_weights: str = ""
    """File with the backbone's weights ('' = the backbone's default place)."""
    embed_dim: int = _num(100, 1)
    """Width of the bias-free K/Q projections and of the value-net projections [ref]."""
    backbone_input: BackboneInput = "raw_bgr"
    """How f_R sees images and canvases: 'raw_bgr' [ref] (BGR, [0, 1], no mean/std) or
    'imagenet' (RGB with ImageNet mean/std, what the backbone was trained on; ours)."""
    feature_dropout: float = _num(0.5, 0, 1, hi_open=True)
    """Dropout p on f_R's features in every training forward, fresh at each use [ref: VGG16's
    fc6 and fc7 dropout, on because the agents train in train mode]; off at evaluation. On
    EfficientNet it drops the pooled features, which [ref] has no counterpart of."""
    scale_logits: bool = False
    """Multiply the receiver's logits by 1/sqrt(embed_dim) (ours, an experiment); [ref]: the
    raw dot product."""
    wait_bias: float = _num(0.0)
    """Constant added to the receiver's wait logit (ours, an experiment; 0 = SPEC and [ref]).
    Below 0 the untrained receiver prefers to choose; docs/experiments/waiting-rule.md says
    what that does under ``bootstrap_last``."""
    frozen_ops: bool = True
    """Back-propagate through f_R without storing its layers' inputs (trainables/frozen.py):
    the same gradients bit for bit, a third of the memory (engineering, not science; false
    only to measure what it saves: ``docs/experiments/scripts/ab_frozen_ops.py``)."""
    value_init: ValueInit = "default"
    """v_phi's output layer at init: 'default' [ref] (PyTorch's) or 'zero' (ours, an
    experiment: v_phi = 0 at the start for every seed; docs/experiments/waiting-rule.md)."""


@dataclass(frozen=True)
class SenderConfig:
    """The sender network g_S (trainables.sender); the strokes it emits a step are the
    game's ``strokes_per_step``."""

    sender_width: int = _num(64, 1)
    """Channels of the sender's first ResNet-18 stage (64 = ResNet-18)."""
    sender_norm: SenderNorm = "batch"
    """The sender's normalisation: 'batch' [ref] (BatchNorm, trained in pretraining, frozen in
    the game) or 'group' (GroupNorm; ours)."""


@dataclass(frozen=True)
class RendererConfig:
    """The canvas and the differentiable renderer of the strokes (trainables.render)."""

    canvas_size: int = _num(128, 16)
    """Canvas and image side in pixels."""
    line_width: float = _num(1.0, 0, lo_open=True)
    """Stroke half-width in pixels of a 128 px canvas (scaled with the canvas)."""
    curve_samples: int = _num(16, 2)
    """At least this many points sampled along each Bezier stroke; the renderer takes more
    where the canvas needs them to keep strokes unbroken (render.min_samples: 61 at 64 px,
    121 at 128 px)."""


@dataclass(frozen=True)
class PretrainConfig:
    """The sender's pretraining to draw the line drawings (trainables.pretrain)."""

    pretrain_iterations: int = _num(3000, 1)
    """Sender pretraining iterations (to draw the line drawing stroke by stroke)."""
    pretrain_batch: int = _num(32, 1)
    """Sender pretraining batch size."""
    pretrain_weights: PretrainWeights = "mean"
    """How pretraining weights the canvas distances d_1..d_T of the T steps: ``mean`` (ours:
    every step's canvas alike) or ``discounted`` (Learning to Paint's return of the per-step
    improvements, discount 0.95, which puts 0.74 of the weight on the final canvas)."""
    pretrain_lr: float = _num(1e-3, 0, lo_open=True)
    """Peak Adam lr of the sender's pretraining, on a cosine schedule to 0 over its iterations."""
    pretrain_seed: int = _num(1234, 0)
    """Seed of the sender's pretraining (its init, batches and flips; not the trial seed: one
    sender serves every seed of a sweep)."""
    pretrain_threads: int = _num(1, 1)
    """Torch CPU threads of the sender's pretraining, whoever starts it. The pretrained
    weights depend on the thread count (float sums in another order, then 300 Adam steps
    apart), so one fixed count makes ``trial``, ``launch`` and ``pretrain-sender`` agree
    on one machine."""


@dataclass(frozen=True)
class SenderSpec:
    """Everything pretraining reads of a trial (``TrialConfig.sender_spec``; trainables.pretrain
    is handed this, never the trial's config): the sender it builds, the renderer it draws
    with, its own schedule, the strokes of a step, the T steps it draws over (``max_steps``:
    one-step shares complete's sender) and the line drawings it copies. Every field of it,
    with the dataset's identity, is hashed into the cached sender's key (``pretrain.sender_key``),
    so a field added to any of its parts keys the sender by itself."""

    sender: SenderConfig
    renderer: RendererConfig
    pretrain: PretrainConfig
    strokes_per_step: int
    max_steps: int
    sketch: SketchMethod


@dataclass(frozen=True)
class OptimConfig:
    """The game's optimisers and their lr schedules."""

    iterations: int = _num(30000, 1)
    """Training iterations (paper 30k; [ref] 50k)."""
    batch_size: int = _num(64, 1)
    """Games per iteration."""
    lr: float = _num(1e-4, 0, lo_open=True)
    """Adam learning rate of the receiver and the value net."""
    sender_lr: float = _num(1e-4, 0, lo_open=True)
    """Adam learning rate the sender warms up to."""
    warmup: int = _num(2000, 0)
    """Sender lr warms up linearly from 0 over this many iterations (not in sender-fixed)."""
    decay_every: int = _num(1000, 1)
    """After warmup, lr *= decay ** ((i - warmup) / decay_every)."""
    sender_decay: float = _num(0.99, 0, 1, lo_open=True)
    """Sender lr decay base [ref]."""
    receiver_decay: float = _num(0.95, 0, 1, lo_open=True)
    """Receiver lr decay base [ref]; the paper says 0.99."""
    receiver_lr_floor: float = _num(5e-6, 0, lo_open=True)
    """Receiver lr decays only while above this [ref]."""


@dataclass(frozen=True)
class TrialConfig:
    """One trial: its parts, and what is the trial's own (seed, schedule of evaluations,
    where it runs)."""

    game: GameConfig = field(default_factory=GameConfig)
    data: DataConfig = field(default_factory=DataConfig)
    receiver: ReceiverConfig = field(default_factory=ReceiverConfig)
    sender: SenderConfig = field(default_factory=SenderConfig)
    renderer: RendererConfig = field(default_factory=RendererConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    seed: int = _num(0, 0)
    """Trial seed: initial weights, batches, exploration."""
    val_every: int = _num(100, 1)
    """Validate (10 random batches, and the k-step probe) every this many iterations."""
    val_batches: int = _num(10, 1)
    """Random batches per validation."""
    test_every: int = _num(1000, 1)
    """Play the three fixed test sets every this many iterations (and at the end)."""
    flush_every: int = _num(100, 1)
    """Write the buffered metrics and a checkpoint every this many iterations."""
    keep_eval_checkpoints: bool = False
    """Also checkpoint at every evaluation point (iteration 0, every ``test_every``, the end)
    and keep those checkpoints, not only the newest two, so ``sketchsweep evaluate --at`` can
    play the pair at any of them (ours; their size: docs/layout.md)."""
    device: Device = "auto"
    """'auto' (cuda if present), 'cpu' or 'cuda'."""
    threads: int = _num(1, 1)
    """Torch CPU threads of this trial."""
    backbone_bf16: bool = False
    """Run f_R's frozen trunk under bf16 autocast on CUDA (ours, engineering: faster, with
    bf16's rounding in the features and in the sender's gradient through them); [ref] and
    the default: float32. Float32 on CPU regardless."""
    searched: str = ""
    """The fields a search sampled for this trial, comma-separated ('' outside a search;
    sketchsweep.search): their values name the trial (trainables.results.columns.trial_name) and are
    columns of its metrics, evals and games rows."""

    @property
    def sender_spec(self) -> SenderSpec:
        """What this trial's pretrained sender is made from (SenderSpec)."""
        g = self.game
        return SenderSpec(self.sender, self.renderer, self.pretrain, g.strokes_per_step,
                          g.max_steps, self.data.sketch)  # fmt: skip

    @property
    def rules(self) -> Setting:
        """The setting's row of SETTING_TABLE."""
        return SETTING_TABLE[self.game.setting]

    @property
    def name(self) -> str:
        """The trial's name in every path and row (trainables.results.columns.trial_name)."""
        return trial_name(self.game.setting, self.seed, self.game.gamma, self.point)

    @property
    def point(self) -> dict[str, Any]:
        """The searched fields and their values ({} outside a search)."""
        flat = self.to_flat()
        return {k: flat[k] for k in searched(flat)}

    def evaluates_at(self, iteration: int) -> bool:
        """Whether the trial plays its fixed test games at ``iteration`` (is_eval_point)."""
        return is_eval_point(iteration, self.test_every, self.optim.iterations)

    @property
    def steps(self) -> int:
        """Sender steps a game may take in this setting."""
        return 1 if self.rules.one_step else self.game.max_steps

    def to_flat(self) -> dict[str, Any]:
        return flatten(self)


def flatten(obj: Any) -> dict[str, Any]:
    """A config dataclass as {flat field name: value}, each part's fields in its place."""
    out: dict[str, Any] = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        out.update(flatten(v) if dataclasses.is_dataclass(v) else {f.name: v})
    return out


_hints = functools.cache(typing.get_type_hints)  # the annotations, strings here, as types


@functools.cache
def _declared(cls: type) -> dict[str, tuple[Any, dataclasses.Field]]:
    """The flat fields of config dataclass ``cls``: name -> (type, field), each part's fields
    in its place."""
    out = {}
    for f in fields(cls):
        typ = _hints(cls)[f.name]
        out.update(_declared(typ) if dataclasses.is_dataclass(typ) else {f.name: (typ, f)})
    return out


def flat_names(cls: type) -> tuple[str, ...]:
    """The flat field names of config dataclass ``cls``, in ``flatten``'s order."""
    return tuple(_declared(cls))


def field_names() -> list[str]:
    """Every flat field name a preset override may set."""
    return list(flat_names(TrialConfig))


def field_type(name: str) -> type:
    """The type (int, float, str or bool) of flat field ``name``; a choice's is str."""
    typ = _declared(TrialConfig)[name][0]
    if typing.get_origin(typ) is Literal:
        return type(typing.get_args(typ)[0])
    return typ


def coerce(name: str, value: Any) -> Any:
    """``value`` as the type of field ``name`` (strings from the command line too)."""
    typ = field_type(name)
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
    # Ours: the paper's contrast on emoji40 on 2 CPU cores, one trial a core (the main job's
    # time: docs/results.md). Every row where it departs from `paper` is in docs/fidelity.md
    # with the number behind it. Engineering: a 64 px canvas, a quarter-width sender,
    # EfficientNet-Lite0, the schedules scaled down (decay_every 15: the reference's 48 lr
    # decays compressed into 720 iterations, so 60 in the 900 after warm-up). Science: one
    # stroke per step at batch 64, the GroupNorm sender, ImageNet-normalised input, scaled
    # logits, sender lr 1e-5, the receiver's lr decay at the paper's 0.99, no dropout on
    # Lite0's pooled features.
    "quick": {
        "feature_dropout": 0.0,
        "canvas_size": 64,
        "backbone": "efficientnet_lite0",
        "backbone_input": "imagenet",
        "scale_logits": True,
        "sender_width": 16,
        "sender_norm": "group",
        "strokes_per_step": 1,
        "pretrain_iterations": 300,
        "pretrain_batch": 32,
        "iterations": 1200,
        "batch_size": 64,
        "lr": 3e-4,
        "sender_lr": 1e-5,
        "warmup": 300,
        "decay_every": 15,
        "receiver_decay": 0.99,
        "val_every": 50,
        "val_batches": 4,
        "test_every": 500,
        "flush_every": 50,
    },
}


def unknown_fields(names: list[str], known: list[str] | None = None) -> str:
    """The one-line refusal of unknown field ``names``: a did-you-mean for each close one
    (difflib), then every valid field."""
    return unknown_names("config field", names, sorted(field_names() if known is None else known))


def make_config(preset: str = "quick", **overrides: Any) -> TrialConfig:
    """The preset with ``overrides`` (flat field names) applied and checked."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}: use one of {', '.join(PRESETS)}")
    flat = {**PRESETS[preset], **overrides}
    unknown = sorted(set(flat) - set(field_names()))
    if unknown:
        raise ConfigError(unknown_fields(unknown))
    flat = {k: coerce(k, v) for k, v in flat.items()}
    cfg = _build(TrialConfig, flat)
    validate(cfg)
    return cfg


def _build(cls: type, flat: dict[str, Any]) -> Any:
    """Config dataclass ``cls`` from the flat fields in ``flat`` (the others at their
    defaults), its parts built the same way."""
    kw = {}
    for f in fields(cls):
        typ = _hints(cls)[f.name]
        if dataclasses.is_dataclass(typ):
            kw[f.name] = _build(typ, flat)
        elif f.name in flat:
            kw[f.name] = flat[f.name]
    return cls(**kw)


RENAMED = {"fast": "backbone_bf16"}
"""Fields under their old names, as configs written before the rename hold them."""


def from_flat(flat: dict[str, Any]) -> TrialConfig:
    """Inverse of ``TrialConfig.to_flat`` (no preset applied); old field names are read
    under their new ones."""
    return make_config("paper", **{RENAMED.get(k, k): v for k, v in flat.items()})


def domain(name: str) -> Domain:
    """The domain declared with flat field ``name``: a number's range or the setting's live
    choices beside it, else by its type: a ``Literal``'s values, any string, true / false."""
    typ, f = _declared(TrialConfig)[name]
    if "domain" in f.metadata:
        return f.metadata["domain"]
    if typing.get_origin(typ) is Literal:
        return OneOf(typing.get_args(typ))
    if typ in (str, bool):
        return Kind(typ)
    raise KeyError(name)


def check(name: str, value: Any) -> None:
    """ConfigError (one line: the field, the value, what is allowed) unless ``value`` lies in
    the domain of flat field ``name``."""
    d = domain(name)
    if not d.admits(value):
        raise ConfigError(d.refusal(name, value))


def validate(cfg: TrialConfig) -> None:
    """ConfigError naming the first field of ``cfg`` outside its domain, or a ``searched``
    name that is no field."""
    flat = cfg.to_flat()
    for name, value in flat.items():
        check(name, value)
    unknown = [n for n in searched(flat) if n not in flat or n == "searched"]
    if unknown:
        raise ConfigError(f"searched: {unknown_fields(unknown)}")


SENDER_SPEC_FIELDS = flat_names(SenderSpec)
"""The flat fields that decide a pretrained sender (SenderSpec's): a search pretrains one
sender per combination of theirs it draws (sketchsweep.grid)."""
