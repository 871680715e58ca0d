"""The results contract (docs/layout.md, checked by tests/test_contract.py): the test splits,
the k of the probes, the trial name, every column and its type, and every file name of an
experiment. trainables.results.storage writes through it and analysis.load reads through it;
no torch or pyarrow import."""

import hashlib
import json
import re

SPLITS = ("seen", "unseen_instance", "unseen_class")
"""The three test sets (SPEC section 5), in this order everywhere."""
KSTEPS = (1, 3, 5, 7)
"""The k of the k-step probes (val_acc_k, val_ref_acc_k)."""


def trial_name(setting: str, seed: int, gamma: float, point: dict | None = None) -> str:
    """A trial's name in every path and row: ``f"{setting}_s{seed}_g{gamma:g}"``, and for a
    searched trial ``_p`` and the short hash of its ``point`` (``point_hash``)."""
    name = f"{setting}_s{int(seed)}_g{float(gamma):g}"
    return f"{name}_p{point_hash(point)}" if point else name


def point_hash(point: dict) -> str:
    """Six hex digits of the sha256 of a searched point ({field: value}) as sorted JSON."""
    blob = json.dumps(point, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:6]


def searched(flat: dict) -> tuple[str, ...]:
    """The fields a search sampled in a flat config (its ``searched`` field), in order."""
    return tuple(n for n in flat.get("searched", "").split(",") if n)


def flat_trial_name(flat: dict) -> str:
    """The trial name of a flat config (``TrialConfig.to_flat()``, or Tune's copy of it)."""
    point = {k: flat[k] for k in searched(flat)}
    return trial_name(flat["setting"], flat["seed"], flat["gamma"], point)


def is_eval_point(iteration: int, test_every: int, iterations: int) -> bool:
    """A trial plays its fixed test games (its evals/ and games/ parts) at iteration 0, every
    ``test_every`` and its last."""
    return iteration == 0 or iteration % test_every == 0 or iteration == iterations


METRIC_COLUMNS = (
    "train_acc",
    "train_steps",
    "val_acc",
    "val_steps",
    "val_acc_1",
    "val_acc_3",
    "val_acc_5",
    "val_acc_7",
    "val_ref_acc_1",
    "val_ref_acc_3",
    "val_ref_acc_5",
    "val_ref_acc_7",
    "train_wait_first",
    "val_wait_first",
    "actor_loss",
    "value_loss",
    "lr_sender",
    "lr_receiver",
    "iter_time_s",
)

KEY_TYPES = {"trial": "str", "setting": "str", "seed": "int64", "gamma": "float64",
             "iteration": "int64"}
"""The key columns that open every row of metrics/, evals/ and games/, with their types."""

METRIC_TYPES = {**KEY_TYPES, **dict.fromkeys(METRIC_COLUMNS, "float64")}
"""metrics/: one row per (trial, iteration)."""

EVAL_TYPES = {**KEY_TYPES, "split": "str", "acc": "float64", "steps": "float64", "games": "int64"}
"""evals/: one row per (trial, evaluation point, split): the fixed test games."""

GAME_TYPES = {
    **KEY_TYPES, "split": "str", "game": "int64", "label": "int64", "class_name": "str",
    "target": "int64", "choice": "int64", "choice_step": "int64", "correct": "bool",
    "canvases": "list<bytes>", "probs": "list<list<float64>>", "sketch": "bytes",
    "sender_image": "bytes", "context": "list<bytes>", "context_classes": "list<str>",
}  # fmt: skip
"""games/: one row per (trial, evaluation point, split, recorded game) (trainables/record.py);
the images are PNG bytes."""

PAIR_SIDE_TYPES = {"trial": "str", "setting": "str", "seed": "int64", "gamma": "float64",
                   "iteration": "int64"}
"""One side of a cross-played pair: its trial's keys and the iteration of its checkpoint."""

CROSS_TYPES = {
    **{f"sender_{k}": t for k, t in PAIR_SIDE_TYPES.items()},
    **{f"receiver_{k}": t for k, t in PAIR_SIDE_TYPES.items()},
    "split": "str", "acc": "float64", "steps": "float64", "games": "int64",
}  # fmt: skip
"""crossplay/: one row per (sender, receiver) of two trials' checkpoints and split played
(``sketchsweep evaluate --cross``; the diagonal, sender and receiver of one trial, too)."""

NEWCOMER_TYPES = {
    **KEY_TYPES, "sender": "str", "sender_iteration": "int64", "k": "int64", "updates": "int64",
    "split": "str", "acc": "float64", "games": "int64",
}  # fmt: skip
"""newcomer/: one row per (trial, checkpoint iteration, sender, k, budget, split): a fresh
receiver's accuracy after ``updates`` cross-entropy updates on the canvases after k steps of
the ``pretrained`` sender (``sender_iteration`` 0) or the ``trained`` one (the checkpoint's)
(``sketchsweep evaluate --newcomer``; ``trainables.newcomer``)."""

NEWCOMER_SENDERS = ("pretrained", "trained")
"""The senders a newcomer learns from: before the game and at the checkpoint."""

FIELD_TYPES = {int: "int64", float: "float64", str: "str", bool: "bool"}
"""The column type of a searched config field (by the field's type): in a search, every row
of metrics/, evals/ and games/ has a column per searched field after the key columns."""

TYPES = ("str", "int64", "float64", "bool", "bytes", "list<bytes>", "list<str>",
         "list<list<float64>>")
"""Every type named above: storage maps each to an Arrow type, analysis to a pandas dtype."""


# ----------------------------------------------------------------------------- file names
# Each writer names its files with these functions and each reader matches them with the
# patterns beside them (docs/layout.md).

METRICS_PART = re.compile(r"^(?P<trial>.+)__(?P<first>\d+)-(?P<last>\d+)\.parquet$")
POINT_PART = re.compile(r"^(?P<trial>.+)__(?P<it>\d+)\.parquet$")
SKETCH_FILE = re.compile(r"^iter_(?P<it>\d+)\.npz$")
CHECKPOINT_FILE = re.compile(r"^state_(?P<it>\d+)_(?P<sha>[0-9a-f]{16})\.pt$")
CROSS_PART = re.compile(r"^(?P<sender>.+?)__(?P<receiver>.+)__(?P<it>\d+)\.parquet$")


def metrics_part(trial: str, first: int, last: int) -> str:
    """``metrics/<trial>__<first>-<last>.parquet``: consecutive iterations (METRICS_PART)."""
    return f"{trial}__{first:07d}-{last:07d}.parquet"


def point_part(trial: str, iteration: int) -> str:
    """``evals/`` and ``games/``: ``<trial>__<iteration>.parquet`` (POINT_PART)."""
    return f"{trial}__{iteration:07d}.parquet"


def sketch_file(iteration: int) -> str:
    """``sketches/<trial>/iter_<iteration>.npz`` (SKETCH_FILE)."""
    return f"iter_{iteration}.npz"


def checkpoint_file(iteration: int, sha: str) -> str:
    """``checkpoints/<trial>/state_<iteration>_<sha256[:16]>.pt`` (CHECKPOINT_FILE)."""
    return f"state_{iteration:07d}_{sha}.pt"


def cross_part(sender: str, receiver: str, iteration: int) -> str:
    """``crossplay/<sender>__<receiver>__<iteration>.parquet`` (CROSS_PART): the pair of
    ``sender``'s sender with ``receiver``'s receiver, at the sender's checkpoint ``iteration``."""
    return f"{sender}__{receiver}__{iteration:07d}.parquet"


# ----------------------------------------------------------------------------- evaluate's folder
# ``sketchsweep evaluate EXP`` writes beside EXP (docs/layout.md, "What evaluate writes"): one
# evaluation set per dataset, in this layout (evals/, games/, sketches/, configs/), and the
# crossplay/ and newcomer/ parts.

EVALUATE_SUFFIX = "-evaluate"
SET_PREFIX = "on_"
OWN_DATA = "own"
EVALUATION_FILE = "evaluation.json"
"""In an evaluation set: the dataset it played and, per trial, the line saying which splits."""


def evaluations_dir(exp_dir: str) -> str:
    """Where ``sketchsweep evaluate`` writes by default: ``<EXP>-evaluate`` beside ``EXP`` (a
    folder or a URI)."""
    return exp_dir.rstrip("/") + EVALUATE_SUFFIX


def set_name(dataset: str | None) -> str:
    """The folder of an evaluation set: ``on_own`` (the trials' own datasets) or ``on_<name>``,
    the dataset folder's or URI's last component."""
    name = OWN_DATA if dataset is None else dataset.rstrip("/").rsplit("/", 1)[-1]
    return SET_PREFIX + re.sub(r"[^A-Za-z0-9._-]+", "_", name)
