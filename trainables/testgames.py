"""The fixed test games of a split (SPEC 5): every image is the sender once, with a context of
the target, another instance of its class and M - 1 images of other classes; made once and
cached by the dataset's fingerprint."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from trainables.cache import cache_dir
from trainables.errors import DataError
from trainables.results.files import write_atomic
from trainables.splits import seeded_rng

if TYPE_CHECKING:
    from trainables.data import Dataset

NUM_CHOICES = 3


def test_games_path(ds: Dataset, split: str, seed: int = 0, num_choices: int = NUM_CHOICES) -> Path:
    """Cache file of the fixed test games of ``split``."""
    tail = (f"_s{seed}" if seed else "") + (
        f"_m{num_choices}" if num_choices != NUM_CHOICES else ""
    )
    return cache_dir() / "testgames" / f"{ds.fingerprint}_{split}{tail}.npz"


def test_games(
    ds: Dataset, split: str, seed: int = 0, num_choices: int = NUM_CHOICES
) -> dict[str, np.ndarray]:
    """Fixed test games of ``split``: every image is the sender once (SPEC 5).

    Returns ``sender`` int64 [N] and ``target`` int64 [N] (position of the target in its
    context) and ``context`` int64 [N, M] (indices into the split: the target, another
    instance of the sender's class, and M-1 images of M-1 other distinct classes). Written
    once to ``test_games_path`` and read back afterwards.
    """
    path = test_games_path(ds, split, seed, num_choices)
    key = f"{ds.fingerprint}/{split}/{seed}/{num_choices}"
    cached = _read_games(path, key, len(ds.split(split)))
    if cached is not None:
        return cached
    labels = ds.split(split).labels
    _check_games_possible(ds, split, labels, num_choices)
    games = _make_games(labels, seeded_rng("games", key), num_choices)
    _write_npz(path, {**games, "key": np.array(key)})
    return games


test_games.__test__ = False  # type: ignore[attr-defined]  # not a pytest test when imported
test_games_path.__test__ = False  # type: ignore[attr-defined]


# ----------------------------------------------------------------------------- test games


def _check_games_possible(ds: Dataset, split: str, labels: np.ndarray, m: int) -> None:
    counts = np.bincount(labels)
    counts = counts[counts > 0]
    if len(counts) < m or counts.min() < 2:
        raise DataError(
            f"split {split} of {ds.name} has {len(counts)} classes, the smallest of "
            f"{counts.min(initial=0)} images; test games need {m} classes of 2 or more images: "
            "raise that split's class count or images per class"
        )


def _make_games(labels: np.ndarray, rng: np.random.Generator, m: int) -> dict[str, np.ndarray]:
    n = len(labels)
    classes = np.unique(labels)
    members = {c: np.flatnonzero(labels == c) for c in classes}
    target = rng.integers(0, m, size=n)  # [N] position of the target in its context
    context = np.empty((n, m), np.int64)  # [N, M]
    for i in range(n):
        c = labels[i]
        same = members[c][members[c] != i]
        others = rng.choice(classes[classes != c], size=m - 1, replace=False)
        row = [int(rng.choice(members[o])) for o in others]
        row.insert(int(target[i]), int(rng.choice(same)))
        context[i] = row
    return {
        "sender": np.arange(n, dtype=np.int64),
        "context": context,
        "target": target.astype(np.int64),
    }


def _read_games(path: Path, key: str, n: int) -> dict[str, np.ndarray] | None:
    """The cached games at ``path`` if they are the ones for ``key``; None otherwise."""
    try:
        with np.load(path) as z:
            if str(z["key"]) != key or len(z["sender"]) != n:
                return None
            return {k: z[k] for k in ("sender", "context", "target")}
    except (OSError, KeyError, ValueError, EOFError):
        return None


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(path, buf.getvalue())
