"""The columns a trial reports (docs/layout.md): per iteration, and per recorded game; no torch
import."""

SPLITS = ("seen", "unseen_instance", "unseen_class")
"""The three test sets (SPEC section 5), in this order everywhere."""
KSTEPS = (1, 3, 5, 7)
"""The k of the k-step probes (val_acc_k, val_ref_acc_k)."""


def trial_name(setting: str, seed: int, gamma: float) -> str:
    """A trial's name in every path and row: ``f"{setting}_s{seed}_g{gamma:g}"``."""
    return f"{setting}_s{int(seed)}_g{float(gamma):g}"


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

# games/: one row per (trial, iteration, split, game), after the key columns (trainables/record.py)
GAME_COLUMNS = (
    "split",
    "game",
    "label",
    "class_name",
    "target",
    "choice",
    "choice_step",
    "correct",
    "canvases",
    "probs",
    "sketch",
    "sender_image",
    "context",
    "context_classes",
)
