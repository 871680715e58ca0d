"""A hand-made experiment folder in the results layout (docs/layout.md), with known values."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from analysis.load import EVALS_COLUMNS, METRICS_COLUMNS
from trainables.results.columns import (
    METRIC_COLUMNS,
    SPLITS,
    metrics_part,
    point_part,
    sketch_file,
    trial_name,
)
from trainables.results.storage import GAMES_SCHEMA

N_CLASSES, PER_CLASS, SIDE = 6, 6, 16
CLASS_NAMES = [f"class{i}" for i in range(N_CLASSES)]
OFFSET = {"complete": 0.5, "max-step": 0.3, "retrieve": 0.6}


def metric_value(setting: str, seed: int, gamma: float, it: int) -> float:
    """The val_acc written for one point: known, different per seed, setting and gamma."""
    return OFFSET[setting] + 0.01 * seed + (gamma - 0.85) + it / 1000


def write_parquet(df: pd.DataFrame, columns: dict[str, str], path: Path) -> None:
    types = {"str": pa.string(), "int64": pa.int64(), "float64": pa.float64()}
    schema = pa.schema([(c, types[d]) for c, d in columns.items()])
    pq.write_table(
        pa.Table.from_pandas(df[list(columns)], schema=schema, preserve_index=False), path
    )


def metrics_rows(setting, seed, gamma, iterations, val_every) -> pd.DataFrame:
    its = np.asarray(list(iterations), np.int64)
    df = pd.DataFrame(
        {
            "trial": trial_name(setting, seed, gamma),
            "setting": setting,
            "seed": seed,
            "gamma": gamma,
            "iteration": its,
        }
    )
    for c in METRIC_COLUMNS:
        df[c] = 0.1 * seed + its / 100
    val = its % val_every == 0
    for c in [c for c in METRIC_COLUMNS if c.startswith("val_")]:
        df[c] = np.where(val, [metric_value(setting, seed, gamma, i) for i in its], np.nan)
    df["val_steps"] = np.where(val, 1.0 + seed, np.nan)
    return df


def canvases_for(seed: int, iteration: int, rng: np.random.Generator) -> np.ndarray:
    """uint8 [N, SIDE, SIDE]: class c draws a bright row at 2c, plus noise (separable)."""
    labels = np.repeat(np.arange(N_CLASSES), PER_CLASS)
    c = rng.integers(0, 40, size=(len(labels), SIDE, SIDE), dtype=np.uint8)
    c[np.arange(len(labels)), 2 * labels, :] = 255
    return c


def write_sketches(root: Path, setting, seed, gamma, iteration, rng) -> None:
    trial = trial_name(setting, seed, gamma)
    folder = root / "sketches" / trial
    folder.mkdir(parents=True, exist_ok=True)
    labels = np.repeat(np.arange(N_CLASSES), PER_CLASS).astype(np.int64)
    meta = {
        "dataset": "fake",
        "setting": setting,
        "seed": seed,
        "gamma": gamma,
        "iteration": iteration,
        "canvas_size": SIDE,
        "backbone": "efficientnet_lite0",
    }
    np.savez(
        folder / sketch_file(iteration),
        canvases=canvases_for(seed, iteration, rng),
        labels=labels,
        sender=np.arange(len(labels), dtype=np.int64),
        steps=np.ones(len(labels), np.int64),
        correct=np.ones(len(labels), bool),
        class_names=np.array(CLASS_NAMES),
        meta=np.array(json.dumps(meta)),
    )


def make_experiment(
    root: Path,
    keys=(("complete", 0.85), ("complete", 0.95), ("max-step", 0.85)),
    seeds=(0, 1, 2),
    iterations: int = 40,
    val_every: int = 5,
    test_every: int = 20,
    part: int = 10,
    sketches: bool = True,
    evals: bool = True,
    planned: int | None = None,
    games: bool = False,
) -> Path:
    """Metrics in parts of ``part`` iterations, evals and sketches every ``test_every``, and
    with ``games`` recorded games (GAMES_PER_SPLIT per split) at the same points."""
    rng = np.random.default_rng(0)
    for sub in ("metrics", "evals", "configs"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for setting, gamma in keys:
        for seed in seeds:
            trial = trial_name(setting, seed, gamma)
            cfg = {
                "setting": setting,
                "seed": seed,
                "gamma": gamma,
                "iterations": planned or iterations,
                "dataset": "fake",
                "canvas_size": SIDE,
            }
            (root / "configs" / f"{trial}.json").write_text(json.dumps(cfg))
            for first in range(1, iterations + 1, part):
                last = min(first + part - 1, iterations)
                df = metrics_rows(setting, seed, gamma, range(first, last + 1), val_every)
                write_parquet(
                    df,
                    METRICS_COLUMNS,
                    root / "metrics" / metrics_part(trial, first, last),
                )
            for it in range(test_every, iterations + 1, test_every):
                if evals:
                    df = pd.DataFrame(
                        {
                            "trial": trial,
                            "setting": setting,
                            "seed": seed,
                            "gamma": gamma,
                            "iteration": it,
                            "split": list(SPLITS),
                            "acc": [eval_acc(setting, seed, it, s) for s in SPLITS],
                            "steps": [1.0 + seed + i for i in range(3)],
                            "games": [300, 300, 100],
                        }
                    )
                    write_parquet(df, EVALS_COLUMNS, root / "evals" / point_part(trial, it))
                if sketches:
                    write_sketches(root, setting, seed, gamma, it, rng)
                if games:
                    first = it == test_every
                    rows = game_rows(setting, seed, gamma, it, images=first)
                    (root / "games").mkdir(exist_ok=True)
                    table = pa.Table.from_pylist(rows, schema=GAMES_SCHEMA)
                    pq.write_table(table, root / "games" / point_part(trial, it))
    return root


def eval_acc(setting: str, seed: int, it: int, split: str) -> float:
    return OFFSET[setting] + 0.02 * seed + it / 1000 - 0.1 * SPLITS.index(split)


def fake_vectors(names: list[str]) -> np.ndarray:
    rng = np.random.default_rng(len(names))
    return rng.normal(size=(len(names), 50))


def fake_images(meta, config):
    """Seen 'images' [N, H, W, 3] shaped like the canvases, separable by class."""
    rng = np.random.default_rng(1)
    c = canvases_for(0, 0, rng)
    labels = np.repeat(np.arange(N_CLASSES), PER_CLASS)
    return np.repeat(c[..., None], 3, axis=-1), labels, CLASS_NAMES


GAMES_PER_SPLIT = {"seen": 3, "unseen_instance": 3, "unseen_class": 2}
M = 3


def _png(img: np.ndarray) -> bytes:
    return cv2.imencode(".png", img)[1].tobytes()


def fake_canvas(game: int, iteration: int, step: int) -> bytes:
    """A PNG canvas: one more white stroke per step, placed by the game and iteration."""
    c = np.zeros((SIDE, SIDE), np.uint8)
    for k in range(step + 1):
        y = (game + iteration // 20 + 3 * k) % SIDE
        c[y, : SIDE // 2 + k] = 255
    return _png(c)


def game_rows(setting, seed, gamma, iteration, images: bool) -> list[dict]:
    """Recorded games (docs/layout.md, games) of one evaluation point: game g of a split is
    class g, ends at step 1 + (g + iteration // 20) % 3, right when g is even; the fixed
    images only in the rows of the first point (``images``), as the trainable does."""
    rows = []
    for split, n in GAMES_PER_SPLIT.items():
        for g in range(n):
            steps = 1 + (g + iteration // 20) % 3
            target = g % M
            choice = target if g % 2 == 0 else (target + 1) % M
            probs = [[0.1, 0.1, 0.1, 0.7] for _ in range(steps - 1)]
            last = [0.05] * (M + 1)
            last[choice] = 1 - 0.05 * M
            rgb = np.full((SIDE, SIDE, 3), 40 * g, np.uint8)
            rows.append(
                {
                    "trial": trial_name(setting, seed, gamma), "setting": setting, "seed": seed,
                    "gamma": gamma, "iteration": iteration, "split": split, "game": g,
                    "label": g, "class_name": CLASS_NAMES[g], "target": target,
                    "choice": choice, "choice_step": steps, "correct": choice == target,
                    "canvases": [fake_canvas(g, iteration, k) for k in range(steps)],
                    "probs": probs + [last],
                    "sketch": fake_canvas(g, 0, 2) if images else b"",
                    "sender_image": _png(rgb) if images else b"",
                    "context": [_png(rgb + 10 * j) for j in range(M)] if images else [],
                    "context_classes": [
                        CLASS_NAMES[(g + j - target) % N_CLASSES] for j in range(M)
                    ],
                }
            )  # fmt: skip
    return rows


def write_point_zero(root: Path, setting: str, seed: int, gamma: float, planned: int) -> None:
    """A trial that played its iteration-0 test games and trained no further (no metrics): its
    config, its evaluations and its sketches at iteration 0."""
    trial = trial_name(setting, seed, gamma)
    cfg = {"setting": setting, "seed": seed, "gamma": gamma, "iterations": planned,
           "dataset": "fake", "canvas_size": SIDE}  # fmt: skip
    (root / "configs" / f"{trial}.json").write_text(json.dumps(cfg))
    df = pd.DataFrame({"trial": trial, "setting": setting, "seed": seed, "gamma": gamma,
                       "iteration": 0, "split": list(SPLITS), "acc": [0.01, 0.02, 0.03],
                       "steps": [7.0, 7.0, 7.0], "games": [300, 300, 100]})  # fmt: skip
    write_parquet(df, EVALS_COLUMNS, root / "evals" / point_part(trial, 0))
    write_sketches(root, setting, seed, gamma, 0, np.random.default_rng(seed))


def write_sweep_state(root: Path, trials: dict[str, tuple], grid: dict | None = None) -> None:
    """Tune's experiment state as a driver leaves it (``trial_data``: each trial's state and
    metadata as JSON text), ``trials[name] = (status, last iteration or None, iterations,
    error or None)``, an error.txt per error, and ``grid`` as grid.json."""
    data = []
    for name, (status, last, iterations, error) in trials.items():
        setting, seed, gamma = name.rsplit("_s", 1)[0], *name.rsplit("_s", 1)[1].split("_g")
        flat = {"setting": setting, "seed": int(seed), "gamma": float(gamma),
                "iterations": iterations}  # fmt: skip
        state = {"trial_id": name, "status": status, "config": {"trial": flat},
                 "relative_logdir": name}  # fmt: skip
        meta = {"error_filename": "error.txt",
                "last_result": {} if last is None else {"iteration": last}}  # fmt: skip
        data.append([json.dumps(state), json.dumps(meta)])
        if error:
            (root / name).mkdir(parents=True, exist_ok=True)
            (root / name / "error.txt").write_text(
                "Failure # 1 (occurred at 2026-12-17_20-15-01)\nTraceback (most recent call "
                f'last):\n  File "loop.py", line 80\n{error}\n'
            )
    state = {"trial_data": data, "runner_data": {}, "stats": {"start_time": 0.0}}
    (root / "experiment_state-2026-12-17_20-14-32.json").write_text(json.dumps(state))
    if grid is not None:
        (root / "grid.json").write_text(json.dumps(grid))


def cross_acc(sender_seed: int, receiver_seed: int) -> float:
    """The seen accuracy of a fake cross-played pair: 0.9 for a pair itself, else less."""
    return 0.9 if sender_seed == receiver_seed else 0.3 + 0.1 * sender_seed + 0.05 * receiver_seed


def write_crossplay(root: Path, trials: list[tuple[str, float, int]], iteration: int = 40) -> Path:
    """crossplay/ parts (docs/layout.md) of every sender with every receiver of ``trials``
    ((setting, gamma, seed) each), ``cross_acc`` of their seeds, steps 1 + seed / 10 of the
    sender; a pair across settings plays at 0.2 below."""
    from trainables.results.columns import cross_part
    from trainables.results.storage import write_part

    for s in trials:
        for r in trials:
            side = {}
            for prefix, (setting, gamma, seed) in (("sender", s), ("receiver", r)):
                side |= {f"{prefix}_trial": trial_name(setting, seed, gamma),
                         f"{prefix}_setting": setting, f"{prefix}_seed": seed,
                         f"{prefix}_gamma": gamma, f"{prefix}_iteration": iteration}  # fmt: skip
            acc = cross_acc(s[2], r[2]) - (0.2 if s[:2] != r[:2] else 0.0)
            row = {**side, "split": "seen", "acc": acc, "steps": 1 + s[2] / 10, "games": 36}
            name = cross_part(side["sender_trial"], side["receiver_trial"], iteration)
            write_part(str(root), "crossplay", name, [row])
    return root


def newcomer_acc(sender: str, seed: int, updates: int, split: str) -> float:
    """A fake newcomer's accuracy: the trained sender read 0.1 better, more updates better."""
    return 0.4 + (0.1 if sender == "trained" else 0.0) + 0.01 * seed + updates / 1000 - (
        0.05 if split == "unseen_instance" else 0.0)  # fmt: skip


def write_newcomer(root: Path, setting: str, seeds, iteration: int = 40, k: int = 2) -> Path:
    """newcomer/ parts of ``setting`` (gamma 0.85): k = 1..``k``, budgets 10 and 100, the
    accuracy ``newcomer_acc`` at k = ``k`` and 0 below it."""
    from trainables.results.storage import write_part

    for seed in seeds:
        trial = trial_name(setting, seed, 0.85)
        rows = [
            {"trial": trial, "setting": setting, "seed": seed, "gamma": 0.85,
             "iteration": iteration, "sender": sender, "k": kk, "updates": u, "split": split,
             "sender_iteration": 0 if sender == "pretrained" else iteration, "games": 36,
             "acc": newcomer_acc(sender, seed, u, split) if kk == k else 0.0}
            for sender in ("pretrained", "trained") for kk in range(1, k + 1)
            for u in (10, 100) for split in ("seen", "unseen_instance")
        ]  # fmt: skip
        write_part(str(root), "newcomer", point_part(trial, iteration), rows)
    return root
