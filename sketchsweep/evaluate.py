"""Play an experiment's trained pairs from their checkpoints (local or a URI), and write what
they did beside it: ``sketchsweep evaluate``, and the same functions from a notebook::

    from sketchsweep import evaluate
    evaluate.evaluate("results/quick", dataset="/data/sketchy")   # -> results/quick-evaluate
    evaluate.cross("results/quick", mode="all")                   # every sender x receiver
    evaluate.newcomers("results/quick", updates=[30, 100, 300])

Three plays (docs/layout.md, "What evaluate writes"): the fixed test games of the trials' own
dataset or of another (an evaluation set, in the results layout), cross-play (one trial's
sender with another's receiver on the seen test games), and a newcomer (a fresh receiver
learning a sender's canvases by cross-entropy, trainables.newcomer). Nothing is written into
the experiment's own folders: a trial's evals stay its own.
"""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from analysis.load import exists
from sketchsweep.checks import check_dataset, check_split_sets
from trainables.config import DataConfig, make_config
from trainables.data import load_dataset
from trainables.errors import UserError, closest
from trainables.results import columns
from trainables.results.files import write_atomic
from trainables.results.storage import (
    ParquetSink,
    checkpoint_at,
    checkpoint_iterations,
    join,
    latest_checkpoint,
    list_dirs,
    list_files,
    read_bytes,
    resolve,
    write_part,
)

Log = Callable[[str], None]
CROSS_MODES = ("within", "all")
"""``--cross within``: the seeds of one (setting, gamma) with each other; ``all``: every trial's
sender with every trial's receiver, across settings too."""


def _say(line: str) -> None:
    print(line, flush=True)


# ----------------------------------------------------------------------------- trials


def trials_of(exp_dir: str) -> list[str]:
    """The trials of an experiment: those with a config or a checkpoint folder."""
    fs, root = resolve(exp_dir)
    configs = [
        n[: -len(".json")] for n in list_files(fs, join(root, "configs")) if n.endswith(".json")
    ]
    return sorted(set(configs) | set(list_dirs(fs, join(root, "checkpoints"))))


def choose(exp_dir: str, trials: Sequence[str] | None) -> list[str]:
    """``trials`` (default every trial of ``exp_dir``), each checked to be there."""
    if not exists(exp_dir):
        raise UserError(f"experiment {exp_dir} does not exist: pass a sweep's or trial's folder")
    known = trials_of(exp_dir)
    if not known:
        raise UserError(
            f"{exp_dir} holds no trials (no configs/ or checkpoints/): pass a sweep's folder "
            "(<storage>/<name>) or a trial's --out folder"
        )
    for t in trials or []:
        if t not in known:
            close = closest(t, known)
            hint = f"did you mean {close!r}? " if close else ""
            raise UserError(f"trial {t!r} is not in {exp_dir}: {hint}use one of {', '.join(known)}")
    return list(dict.fromkeys(trials)) if trials else known


def state_of(exp_dir: str, trial: str, at: int | None = None) -> bytes:
    """The checkpoint of ``trial`` at iteration ``at`` (default its newest intact one)."""
    kept = checkpoint_iterations(exp_dir, trial)
    folder = join(exp_dir, "checkpoints", trial)
    if not kept:
        raise UserError(
            f"trial {trial} has no checkpoint in {folder}: it has not reached its first "
            "flush_every yet, or they were deleted; wait, or pick another --trial"
        )
    if at is not None and at not in kept:
        raise UserError(
            f"trial {trial} keeps checkpoints at iterations {', '.join(map(str, kept))}, not "
            f"{at}: use --at one of them (keep_eval_checkpoints: true keeps every evaluation "
            "point's)"
        )
    data = latest_checkpoint(exp_dir, trial) if at is None else checkpoint_at(exp_dir, trial, at)
    if data is None:
        raise UserError(f"trial {trial}'s checkpoint in {folder} is damaged: pick another --at")
    return data


def pair_of(exp_dir: str, trial: str, at: int | None = None):
    """The trained pair of ``trial`` (trainables.pairs.Pair) from its checkpoint."""
    from trainables.pairs import read_pair  # lazy: torch, kept off --help

    try:
        return read_pair(state_of(exp_dir, trial, at))
    except UserError:
        raise
    except Exception as e:  # not a trial's state (a stand-in's, another program's)
        raise UserError(
            f"trial {trial}'s checkpoint in {exp_dir} cannot be read as a trial's state "
            f"({type(e).__name__}): was it written by sketchsweep trial or launch?"
        ) from None


def chosen_pairs(exp_dir: str, trials: Sequence[str] | None, at: int | None) -> dict:
    """Trial -> its trained pair at ``at`` (default its newest checkpoint), for ``trials``
    (default every trial): every error before any play."""
    return {t: pair_of(exp_dir, t, at) for t in choose(exp_dir, trials)}


def trained_classes(exp_dir: str, trial: str) -> list[str] | None:
    """The training classes of ``trial``, from its sketches (an npz's class_names), or None."""
    fs, root = resolve(exp_dir)
    folder = join(root, "sketches", trial)
    for name in list_files(fs, folder):
        try:
            with np.load(io.BytesIO(read_bytes(fs, join(folder, name)))) as z:
                return [str(c) for c in z["class_names"]]
        except Exception:  # being written, or damaged: try the next
            continue
    return None


def check_set(exp_dir: str, set_dir: str) -> None:
    """A UserError if the evaluation set ``set_dir`` is where a trial's own results are: the
    experiment itself, or any folder of training metrics (evaluate never writes over them)."""
    fs, root = resolve(set_dir)
    if root.rstrip("/") == resolve(exp_dir)[1].rstrip("/") or list_files(fs, join(root, "metrics")):
        raise UserError(
            f"--out would write evals into {set_dir}, which holds a trial's own results: "
            "choose another --out (default: beside the experiment)"
        )


# ----------------------------------------------------------------------------- the plays


def evaluate(
    exp_dir: str,
    dataset: str | None = None,
    sets: dict[str, Any] | None = None,
    *,
    trials: Sequence[str] | None = None,
    at: int | None = None,
    out: str | None = None,
    log: Log = _say,
) -> str:
    """Play each trial's pair greedy on the fixed test games of ``dataset`` (default its own)
    and write an evaluation set ``<out>/on_<dataset>/`` (default ``out``: ``<EXP>-evaluate``
    beside the experiment): evals/, games/ (with their images, for the viewer), sketches/ of
    the seen games, configs/ and evaluation.json. ``sets``: data fields for ``dataset``'s
    split (e.g. train_classes). Returns the set's path."""
    from trainables.loop import evaluate as play_and_record  # lazy: torch, kept off --help
    from trainables.pairs import evaluation_data, fixed_games, restore  # lazy: torch

    data_of = _data_configs(dataset, sets)  # every error before any play
    out = out or columns.evaluations_dir(exp_dir)
    names = choose(exp_dir, trials)
    set_dir = join(out, columns.set_name(dataset))
    check_set(exp_dir, set_dir)
    pairs = {t: pair_of(exp_dir, t, at) for t in names}
    cache: dict[str, Any] = {}
    record = {"experiment": exp_dir, "dataset": dataset or columns.OWN_DATA, "trials": {}}
    for t, pair in pairs.items():
        data = data_of(pair.cfg)
        trained = trained_classes(exp_dir, t) if data is not None else None
        key = json.dumps([None if data is None else dataclasses.asdict(data),
                          dataclasses.asdict(pair.cfg.data), pair.cfg.renderer.canvas_size, trained])  # fmt: skip
        if key not in cache:
            cache[key] = evaluation_data(pair.cfg, data, trained)
            log(f"{columns.set_name(dataset)}: {cache[key].note}")
        ev = cache[key]
        cfg = pair.cfg if data is None else dataclasses.replace(pair.cfg, data=data)
        trial = restore(pair, ev.ds, cfg=cfg)
        ident = {"trial": t, "setting": cfg.game.setting, "seed": cfg.seed, "gamma": cfg.game.gamma}
        games = fixed_games(ev, cfg.game.num_choices)
        acc = play_and_record(trial, games, ParquetSink(set_dir, t), ident, images=True)
        _write_json(join(set_dir, "configs", f"{t}.json"), cfg.to_flat())
        record["trials"][t] = {
            "iteration": pair.iteration,
            "splits": list(ev.splits),
            "note": ev.note,
        }
        shown = ", ".join(f"{k[5:-4]} {v:.3f}" for k, v in acc.items())
        log(f"{t} at iteration {pair.iteration}: {shown}")
    _write_json(join(set_dir, columns.EVALUATION_FILE), record, merge="trials")
    log(f"wrote {set_dir}")
    return set_dir


def cross(
    exp_dir: str,
    mode: str = "within",
    *,
    trials: Sequence[str] | None = None,
    at: int | None = None,
    out: str | None = None,
    log: Log = _say,
) -> str:
    """Cross-play: each chosen trial's sender with each chosen trial's receiver (``mode``
    'within': of the same setting and gamma; 'all': any) on the seen test games, under the
    receiver's rules; one part ``<out>/crossplay/<sender>__<receiver>__<iteration>.parquet``
    each. Returns the crossplay folder."""
    from trainables.pairs import cross_play  # lazy: torch, kept off --help

    if mode not in CROSS_MODES:
        raise UserError(f"--cross {mode!r}: use one of {', '.join(CROSS_MODES)}")
    out = out or columns.evaluations_dir(exp_dir)
    pairs = chosen_pairs(exp_dir, trials, at)
    names = list(pairs)

    def group(t: str) -> tuple:
        return (pairs[t].cfg.game.setting, pairs[t].cfg.game.gamma)

    matches = [(s, r) for s in names for r in names if mode == "all" or group(s) == group(r)]
    log(f"cross-play: {len(matches)} pairs of {len(names)} trials ({mode})")
    rows, notes = cross_play(pairs, matches, log=log)
    for n in notes:
        log(n)
    for row in rows:
        name = columns.cross_part(
            row["sender_trial"], row["receiver_trial"], row["sender_iteration"]
        )
        write_part(out, "crossplay", name, [row])
    folder = join(out, "crossplay")
    log(f"wrote {len(rows)} pairs to {folder}")
    return folder


def newcomers(
    exp_dir: str,
    updates: Sequence[int] | None = None,
    *,
    trials: Sequence[str] | None = None,
    at: int | None = None,
    out: str | None = None,
    log: Log = _say,
) -> str:
    """A newcomer to each chosen trial's sender, before the game and at its checkpoint
    (trainables.newcomer), after each budget of ``updates`` (default ceiling.BUDGETS); one part
    ``<out>/newcomer/<trial>__<iteration>.parquet`` each. Returns the newcomer folder."""
    from trainables.ceiling import BUDGETS  # lazy: torch, kept off --help
    from trainables.newcomer import newcomer  # lazy: torch

    out = out or columns.evaluations_dir(exp_dir)
    pairs = chosen_pairs(exp_dir, trials, at)
    budgets = sorted(set(updates or BUDGETS))
    for t, pair in pairs.items():
        ds = load_dataset(pair.cfg.data, size=pair.cfg.renderer.canvas_size)
        rows = newcomer(pair, _pretrained(exp_dir, pair, ds, log), budgets, dataset=ds, log=log)
        write_part(out, "newcomer", columns.point_part(t, pair.iteration), rows)
        top = [r["acc"] for r in rows if r["updates"] == budgets[-1] and r["split"] == "seen"
               and r["k"] == pair.cfg.steps]  # fmt: skip
        log(
            f"{t}: a newcomer after {budgets[-1]} updates reads the pretrained sender at "
            f"{top[0]:.3f}, the sender at iteration {pair.iteration} at {top[1]:.3f} (seen)"
        )
    folder = join(out, "newcomer")
    log(f"wrote {len(pairs)} trials to {folder}")
    return folder


def _pretrained(exp_dir: str, pair, ds, log: Log) -> dict:
    """The sender's weights before the game: its own where the setting never trains it, its
    checkpoint at iteration 0 where kept, else the pretrained sender (this machine's cache,
    pretrained again if it is not there)."""
    from trainables.pairs import read_pair  # lazy: torch, kept off --help
    from trainables.pretrain import pretrained_sender  # lazy: torch

    if not pair.cfg.rules.sender_trained:
        return pair.sender
    if 0 in checkpoint_iterations(exp_dir, pair.name):
        return read_pair(state_of(exp_dir, pair.name, 0)).sender
    log(f"{pair.name}: the sender before the game from the pretrained-sender cache "
        "(pretrained now if this machine has none)")  # fmt: skip
    return pretrained_sender(pair.cfg, dataset=ds, log=log)


# ----------------------------------------------------------------------------- helpers


def _data_configs(dataset: str | None, sets: dict[str, Any] | None):
    """cfg -> the data config ``dataset`` is read with for a trial of ``cfg`` (its own split
    fields, with ``sets``), or None for the trial's own data."""
    check_split_sets(sets or {})
    if dataset is None:
        if sets:
            raise UserError("--set changes the split of --dataset: give --dataset too")
        return lambda cfg: None
    check_dataset(dataset)

    def data(cfg) -> DataConfig:
        own = dataclasses.asdict(cfg.data)
        return make_config("paper", **{**own, **(sets or {}), "dataset": dataset}).data

    return data


def _write_json(path: str, value: dict, merge: str | None = None) -> None:
    """``value`` as JSON at ``path`` (a local path or URI); ``merge``: a key whose dict is
    merged into the one already there (evaluation.json gathers every run's trials)."""
    fs, p = resolve(path)
    if merge is not None:
        try:
            old = json.loads(read_bytes(fs, p))
            value = {**value, merge: {**old.get(merge, {}), **value[merge]}}
        except (FileNotFoundError, ValueError):
            pass
    write_atomic(p, json.dumps(value, indent=1, sort_keys=True).encode(), fs=fs)
