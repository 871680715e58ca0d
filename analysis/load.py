"""Read an experiment folder (docs/layout.md) into DataFrames, tolerating a sweep that is still writing.

A part file that cannot be read (truncated, being written) is skipped with a warning naming it; one
that vanishes between listing and reading is skipped silently. Nothing is deduplicated:
``check_rows`` reports duplicate and missing iterations so that a writer's bug stays visible.
"""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from trainables.columns import METRIC_COLUMNS
from trainables.errors import UserError

KEYS = {"trial": "str", "setting": "str", "seed": "int64", "gamma": "float64", "iteration": "int64"}
METRIC_VALUES = list(METRIC_COLUMNS)
METRICS_COLUMNS = {**KEYS, **dict.fromkeys(METRIC_VALUES, "float64")}
EVALS_COLUMNS = {**KEYS, "split": "str", "acc": "float64", "steps": "float64", "games": "int64"}
# lists and bytes: object columns
GAMES_COLUMNS = {
    **KEYS, "split": "str", "game": "int64", "label": "int64", "class_name": "str",
    "target": "int64", "choice": "int64", "choice_step": "int64", "correct": "bool",
    "canvases": "object", "probs": "object", "sketch": "object", "sender_image": "object",
    "context": "object", "context_classes": "object",
}  # fmt: skip
SPLITS = ("seen", "unseen_instance", "unseen_class")
_SKETCH = re.compile(r"^iter_(\d+)\.npz$")


class NoData(ValueError):
    """What an output needs is not there (yet): the report notes it and goes on."""


@dataclass
class Results:
    """One experiment folder: ``metrics`` (a row per trial and iteration), ``evals`` (a row per
    trial, evaluation point and split), ``configs`` (trial -> flat config) and its sketches."""

    path: Path
    metrics: pd.DataFrame
    evals: pd.DataFrame
    configs: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def trials(self) -> list[str]:
        return sorted(self.metrics["trial"].unique())

    def trial_keys(self, trial: str) -> dict[str, Any]:
        """setting, seed and gamma of ``trial`` (from its metrics, else its config)."""
        rows = self.metrics[self.metrics["trial"] == trial]
        if len(rows):
            r = rows.iloc[0]
            return {
                "setting": str(r["setting"]),
                "seed": int(r["seed"]),
                "gamma": float(r["gamma"]),
            }
        cfg = self.configs.get(trial)
        if cfg is None:
            raise NoData(f"no metrics or config for trial {trial!r}")
        return {"setting": cfg["setting"], "seed": int(cfg["seed"]), "gamma": float(cfg["gamma"])}

    def sketch_points(self, trial: str) -> list[int]:
        """Iterations at which ``trial`` saved its final canvases, ascending."""
        folder = self.path / "sketches" / trial
        if not folder.is_dir():
            return []
        points = [int(m.group(1)) for p in folder.iterdir() if (m := _SKETCH.match(p.name))]
        return sorted(points)

    def games(self, trial: str | None = None) -> pd.DataFrame:
        """The recorded games (docs/layout.md, games columns) of ``trial`` (default every
        trial), sorted by trial, iteration, split and game; empty if none were recorded."""
        folder = self.path / "games"
        files = sorted(folder.glob("*.parquet")) if folder.is_dir() else []
        if trial is not None:
            files = [f for f in files if f.name.rsplit("__", 1)[0] == trial]
        df = _read_files(files, GAMES_COLUMNS)
        if df.empty:
            return df
        return df.sort_values(["trial", "iteration", "split", "game"], ignore_index=True)

    def canvases(self, trial: str, iteration: int) -> dict[str, Any]:
        """The npz of ``trial`` at ``iteration`` as a dict of arrays, ``meta`` parsed from JSON.

        canvases uint8 [N, H, W], labels int64 [N], sender int64 [N], steps int64 [N],
        correct bool [N], class_names str [C], meta dict."""
        file = self.path / "sketches" / trial / f"iter_{iteration}.npz"
        try:
            with np.load(file, allow_pickle=False) as z:
                out: dict[str, Any] = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise NoData(f"no sketches of {trial} at iteration {iteration} ({file})") from None
        except Exception as e:  # truncated or being written
            raise NoData(f"unreadable sketches file {file}: {e}") from None
        meta = out.get("meta")
        out["meta"] = json.loads(str(meta[()])) if meta is not None else {}
        if "class_names" in out:
            out["class_names"] = [str(c) for c in out["class_names"]]
        return out


def _read_parts(folder: Path, columns: dict[str, str]) -> pd.DataFrame:
    files = sorted(folder.glob("*.parquet")) if folder.is_dir() else []
    df = _read_files(files, columns)
    return df.sort_values(["trial", "iteration"], kind="stable", ignore_index=True)


def _read_files(files: list[Path], columns: dict[str, str]) -> pd.DataFrame:
    frames = []
    for file in files:
        try:
            frames.append(pq.read_table(file).to_pandas())
        except FileNotFoundError:
            continue  # removed (renamed) by a writer since we listed the folder
        except Exception as e:
            warnings.warn(f"skipping unreadable part {file}: {e}", stacklevel=3)
    frames = [f for f in frames if len(f)]
    if not frames:
        return empty(columns)
    df = pd.concat(frames, ignore_index=True)
    for col, dtype in columns.items():
        if col not in df:
            df[col] = np.nan if dtype == "float64" else pd.Series(dtype=dtype)
    return df.astype({c: d for c, d in columns.items() if c in df})


def empty(columns: dict[str, str]) -> pd.DataFrame:
    """An empty DataFrame with ``columns`` and their dtypes."""
    return pd.DataFrame({c: pd.Series(dtype=d) for c, d in columns.items()})


def _read_configs(folder: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for file in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            out[file.stem] = json.loads(file.read_text())
        except FileNotFoundError:
            continue
        except Exception as e:
            warnings.warn(f"skipping unreadable config {file}: {e}", stacklevel=3)
    return out


def load(path: str | Path) -> Results:
    """Read ``path``'s metrics, evals and configs. No metrics yet gives an empty ``metrics``."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(
            f"experiment folder {path} does not exist: pass a sweep's or trial's --out folder"
        )
    metrics = _read_parts(path / "metrics", METRICS_COLUMNS)
    evals = _read_parts(path / "evals", EVALS_COLUMNS)
    bad = check_rows(metrics)
    bad = bad[(bad["duplicates"].map(len) > 0) | (bad["missing"].map(len) > 0)]
    for r in bad.itertuples():
        warnings.warn(
            f"{path.name}: trial {r.trial} has {len(r.duplicates)} duplicated and "
            f"{len(r.missing)} missing iterations (first missing: {r.missing[:3]})",
            stacklevel=2,
        )
    return Results(path=path, metrics=metrics, evals=evals, configs=_read_configs(path / "configs"))


def check_rows(metrics: pd.DataFrame) -> pd.DataFrame:
    """Per trial: rows, first and last iteration, ``duplicates`` (iterations seen more than once)
    and ``missing`` (iterations absent from 1..last), each a sorted list of ints."""
    rows = []
    for trial, d in metrics.groupby("trial", sort=True):
        its = d["iteration"].to_numpy()
        counts = pd.Series(its).value_counts()
        last = int(its.max())
        rows.append(
            {
                "trial": trial,
                "rows": len(d),
                "first": int(its.min()),
                "last": last,
                "duplicates": sorted(int(i) for i in counts[counts > 1].index),
                "missing": sorted(set(range(1, last + 1)) - {int(i) for i in its}),
            }
        )
    cols = ["trial", "rows", "first", "last", "duplicates", "missing"]
    return pd.DataFrame(rows, columns=cols)
