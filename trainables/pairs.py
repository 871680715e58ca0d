"""Trained pairs from their checkpoints: restored to play greedy on the fixed test games of
their own dataset or of another one, and one trial's sender played with another's receiver
(cross-play). Nothing here knows of files: a checkpoint arrives as bytes.

A dataset whose training classes are not the pair's gives unseen-class games only: every image
of its classes that are not among the pair's training classes, pooled into one unseen-class
split (``unseen_only``), since a game of a class the pair never trained on is an unseen-class
game whichever split that dataset put it in.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from trainables.config import (
    DataConfig,
    RendererConfig,
    SenderConfig,
    TrialConfig,
    flat_names,
    from_flat,
)
from trainables.data import Dataset, Split, load_dataset, test_games
from trainables.errors import DataError
from trainables.layouts import plan_of
from trainables.results.columns import SPLITS
from trainables.splits import norm
from trainables.trial import Trial


@dataclass
class Pair:
    """What a checkpoint holds of a pair: its config, iteration and the two agents' weights."""

    cfg: TrialConfig
    iteration: int
    sender: dict[str, torch.Tensor]
    receiver: dict[str, torch.Tensor]

    @property
    def name(self) -> str:
        return self.cfg.name


def read_pair(state: bytes) -> Pair:
    """The pair in a checkpoint's bytes (``Trial.state_bytes``)."""
    st = torch.load(io.BytesIO(state), map_location="cpu", weights_only=False)
    return Pair(from_flat(st["config"]), int(st["iteration"]), st["sender"], st["receiver"])


def restore(pair: Pair, dataset: Dataset | None = None, cfg: TrialConfig | None = None) -> Trial:
    """A Trial holding ``pair`` (on ``dataset``, default its own), ready to play; ``cfg``: the
    config it is built with (default the pair's)."""
    trial = Trial(cfg or pair.cfg, sender_init=pair.sender, dataset=dataset)
    trial.agents.receiver.load_state_dict(pair.receiver)
    trial.iteration = pair.iteration  # what its evals and games are keyed by
    return trial


# ----------------------------------------------------------------------------- datasets


@dataclass
class Evaluation:
    """What an evaluation plays: a dataset, the splits of it, and a line that says why."""

    ds: Dataset
    splits: tuple[str, ...]
    note: str


def evaluation_data(
    cfg: TrialConfig, data: DataConfig | None, trained: list[str] | None = None
) -> Evaluation:
    """The data a pair of ``cfg`` is evaluated on: its own (``data`` None) or ``data``'s.

    ``trained``: the pair's training classes (default: read from its own dataset's plan). A
    dataset with the same training classes (by name, loosely: ``splits.norm``) plays all three
    splits; any other plays ``unseen_only``."""
    size = cfg.renderer.canvas_size
    if data is None:
        ds = load_dataset(cfg.data, size=size)
        return Evaluation(ds, SPLITS, f"{ds.name}, the trial's own dataset: all three splits")
    if trained is None:

        trained = plan_of(cfg.data).train
    ds = load_dataset(data, size=size)
    mine = {norm(c) for c in trained}
    if {norm(c) for c in ds.train_classes} == mine:
        return Evaluation(
            ds, SPLITS,
            f"{ds.name}: the trial's {len(mine)} training classes, in this dataset's images: "
            "all three splits (its seen games are of trained classes, not of the images the "
            "pair trained on unless the dataset is the same)",
        )  # fmt: skip
    pooled, left_out = unseen_only(ds, mine)
    return Evaluation(
        pooled, ("unseen_class",),
        f"{ds.name}: its classes differ from the trial's training set: unseen-class games only, "
        f"every image of its {len(pooled.unseen_classes)} classes the pair never trained on"
        + (f" ({left_out} training class{'es' * (left_out > 1)} left out)" if left_out else ""),
    )  # fmt: skip


def unseen_only(ds: Dataset, trained: set[str]) -> tuple[Dataset, int]:
    """(``ds`` as one unseen-class split of every image whose class, by ``norm``, is not in
    ``trained``, under all three split names; how many of its classes were left out)."""
    trained = {norm(c) for c in trained}
    groups = [
        (ds.train_classes, (ds.seen, ds.unseen_instance)),
        (ds.unseen_classes, (ds.unseen_class,)),
    ]
    names: list[str] = []
    keep: list[tuple[Split, np.ndarray, np.ndarray]] = []  # split, rows, new labels
    for classes, splits in groups:
        other = [i for i, c in enumerate(classes) if norm(c) not in trained]
        new = {i: len(names) + j for j, i in enumerate(other)}  # old label -> pooled label
        names += [classes[i] for i in other]
        for sp in splits:
            rows = np.flatnonzero(np.isin(sp.labels, list(new)))
            keep.append((sp, rows, np.asarray([new[int(x)] for x in sp.labels[rows]], np.int64)))
    if not names:
        raise DataError(
            f"dataset {ds.name} has no class the pair did not train on: evaluate on it "
            "without --dataset's other classes, or give a dataset of other classes"
        )
    pool = Split(
        images=np.concatenate([sp.images[r] for sp, r, _ in keep]),
        sketches=np.concatenate([sp.sketches[r] for sp, r, _ in keep]),
        labels=np.concatenate([lab for _, _, lab in keep]),
        sources=[sp.sources[i] for sp, r, _ in keep for i in r],
        paths=[sp.paths[i] for sp, r, _ in keep for i in r],
    )
    key = json.dumps([ds.fingerprint, "unseen only", names])
    fp = hashlib.sha256(key.encode()).hexdigest()[:16]
    left_out = len(ds.train_classes) + len(ds.unseen_classes) - len(names)
    pooled = dataclasses.replace(
        ds, train_classes=names, unseen_classes=names, seen=pool, unseen_instance=pool,
        unseen_class=pool, fingerprint=fp,
    )  # fmt: skip
    return pooled, left_out


def fixed_games(ev: Evaluation, num_choices: int) -> dict[str, dict[str, np.ndarray]]:
    """The fixed test games of each split ``ev`` plays."""
    return {s: test_games(ev.ds, s, num_choices=num_choices) for s in ev.splits}


# ----------------------------------------------------------------------------- cross-play

SENDER_FIELDS = ("strokes_per_step", *flat_names(SenderConfig), *flat_names(RendererConfig))
"""What a receiver's trial must share with a sender's for the two to play: the sender's shape
and the renderer it learned to draw with, and (DataConfig's fields) the dataset."""


def mismatch(sender: TrialConfig, receiver: TrialConfig) -> str | None:
    """The first field that keeps ``sender``'s sender from playing with ``receiver``'s
    receiver ('canvas_size 32 vs 64'), or None."""
    a, b = sender.to_flat(), receiver.to_flat()
    for name in (*SENDER_FIELDS, *flat_names(DataConfig)):
        if a[name] != b[name]:
            return f"{name} {a[name]} vs {b[name]}"
    return None


def _family(cfg: TrialConfig) -> str:
    """Trials that can share one restored Trial (dataset, f_R, the agents' shapes)."""
    parts = (cfg.data, cfg.receiver, cfg.sender, cfg.renderer)
    return json.dumps([*map(dataclasses.asdict, parts), cfg.game.strokes_per_step, cfg.device,
                       cfg.backbone_bf16])  # fmt: skip


def _side(prefix: str, pair: Pair) -> dict:
    c = pair.cfg
    return {f"{prefix}_trial": pair.name, f"{prefix}_setting": c.game.setting,
            f"{prefix}_seed": c.seed, f"{prefix}_gamma": c.game.gamma,
            f"{prefix}_iteration": pair.iteration}  # fmt: skip


def cross_play(
    pairs: dict[str, Pair],
    matches: list[tuple[str, str]],
    log: Callable[[str], None] | None = None,
) -> tuple[list[dict], list[str]]:
    """Each (sender trial, receiver trial) of ``matches``: the first's sender with the second's
    receiver on the seen test games, greedy, under the receiver's rules (its setting's early
    decision and steps). Returns (rows of crossplay/, docs/layout.md; a note per match that
    cannot be played, ``mismatch``)."""
    trials: dict[str, Trial] = {}
    rows, notes = [], []
    for s, r in matches:
        sp, rp = pairs[s], pairs[r]
        why = mismatch(sp.cfg, rp.cfg)
        if why:
            notes.append(f"{s}'s sender with {r}'s receiver: not played ({why})")
            continue
        key = _family(rp.cfg)
        if key not in trials:
            trials[key] = restore(rp)
        trial = trials[key]
        trial.agents.sender.load_state_dict(sp.sender)
        trial.agents.receiver.load_state_dict(rp.receiver)
        games = test_games(trial.ds, "seen", num_choices=rp.cfg.game.num_choices)
        correct, steps, _ = trial.play_fixed("seen", games, rules=rp.cfg)
        rows.append({
            **_side("sender", sp), **_side("receiver", rp), "split": "seen",
            "acc": correct.float().mean().item(), "steps": steps.float().mean().item(),
            "games": len(correct),
        })  # fmt: skip
        if log is not None:
            log(f"{s}'s sender with {r}'s receiver: seen acc {rows[-1]['acc']:.3f}, "
                f"steps {rows[-1]['steps']:.2f}")  # fmt: skip
    return rows, notes
