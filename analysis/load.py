"""Read an experiment folder (docs/layout.md) into DataFrames, tolerating a sweep that is still writing.

The folder is a local path or a URI (``s3://bucket/prefix/NAME``, ``gs://...``): every file is
read through trainables.results.storage's pyarrow filesystem, the one reader and writer of
results. A part file that cannot be read (truncated, being written) is skipped with a warning
naming it; one that vanishes between listing and reading is skipped silently. Nothing is
deduplicated: ``check_rows`` reports duplicate and missing iterations so that a writer's bug stays visible.

A search's rows carry its sampled fields as columns (docs/layout.md); ``load`` folds them into
``setting`` (``complete [lr=0.0003, batch_size=32]``), so that every table and figure groups
a point's seeds as it groups a setting's.
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.fs as pafs

from trainables.errors import UserError
from trainables.results import columns
from trainables.results.storage import join, list_dirs, list_files, read_bytes, read_parts, resolve
from trainables.results.storage_error import storage_error

_PANDAS = {"str": "str", "int64": "int64", "float64": "float64", "bool": "bool"}  # else object


def _dtypes(types: dict[str, str]) -> dict[str, str]:
    return {name: _PANDAS.get(t, "object") for name, t in types.items()}


METRICS_COLUMNS = _dtypes(columns.METRIC_TYPES)
EVALS_COLUMNS = _dtypes(columns.EVAL_TYPES)
GAMES_COLUMNS = _dtypes(columns.GAME_TYPES)


class NoData(ValueError):
    """What an output needs is not there (yet): the report notes it and goes on."""


@dataclass
class Results:
    """One experiment folder: ``metrics`` (a row per trial and iteration), ``evals`` (a row per
    trial, evaluation point and split), ``configs`` (trial -> flat config) and its sketches."""

    path: str
    """The folder as given: a local path or a URI."""
    metrics: pd.DataFrame
    evals: pd.DataFrame
    configs: dict[str, dict[str, Any]] = field(default_factory=dict)
    points: list[str] = field(default_factory=list)
    """A search's sampled fields (columns of its rows), folded into ``setting``; [] else."""
    stopped: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Trials a search's scheduler stopped early -> their mark (``stopped/<trial>.json``:
    ``iteration``, their last rows, and the metric then)."""
    fs: pafs.FileSystem = field(default_factory=pafs.LocalFileSystem, repr=False)
    """The filesystem of ``root``."""
    root: str = ""
    """``path`` on ``fs`` (an absolute local path, or ``bucket/prefix/NAME``)."""

    @property
    def name(self) -> str:
        """The experiment's name: the folder's last component."""
        return self.path.rstrip("/").rsplit("/", 1)[-1]

    def sketch_trials(self) -> list[str]:
        """Trials with a sketches folder."""
        return list_dirs(self.fs, join(self.root, "sketches"))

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
        names = list_files(self.fs, join(self.root, "sketches", trial))
        return sorted(int(m["it"]) for n in names if (m := columns.SKETCH_FILE.match(n)))

    def games(self, trial: str | None = None) -> pd.DataFrame:
        """The recorded games (docs/layout.md, games columns) of ``trial`` (default every
        trial), sorted by trial, iteration, split and game; empty if none were recorded."""
        df = _frame(read_parts(self.path, "games", trial=trial), GAMES_COLUMNS)
        if df.empty:
            return df
        return df.sort_values(["trial", "iteration", "split", "game"], ignore_index=True)

    def canvases(self, trial: str, iteration: int) -> dict[str, Any]:
        """The npz of ``trial`` at ``iteration`` as a dict of arrays, ``meta`` parsed from JSON.

        canvases uint8 [N, H, W], labels int64 [N], sender int64 [N], steps int64 [N],
        correct bool [N], class_names str [C], meta dict."""
        file = join(self.root, "sketches", trial, columns.sketch_file(iteration))
        try:
            data = read_bytes(self.fs, file)
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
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


def _frame(table: Any, columns: dict[str, str]) -> pd.DataFrame:
    """A parts table (trainables.results.storage.read_parts) as a DataFrame of the layout's dtypes,
    sorted by trial and iteration."""
    if table.num_rows == 0:
        return empty(columns)
    df = table.to_pandas()
    df = df.astype({c: d for c, d in columns.items() if c in df})
    return df.sort_values(["trial", "iteration"], kind="stable", ignore_index=True)


def empty(columns: dict[str, str]) -> pd.DataFrame:
    """An empty DataFrame with ``columns`` and their dtypes."""
    return pd.DataFrame({c: pd.Series(dtype=d) for c, d in columns.items()})


def _read_configs(fs: pafs.FileSystem, folder: str) -> dict[str, dict[str, Any]]:
    out = {}
    for name in list_files(fs, folder):
        if not name.endswith(".json"):
            continue
        try:
            out[name[: -len(".json")]] = json.loads(read_bytes(fs, join(folder, name)))
        except FileNotFoundError:
            continue
        except Exception as e:
            warnings.warn(f"skipping unreadable config {join(folder, name)}: {e}", stacklevel=3)
    return out


def exists(path: str | Path) -> bool:
    """Whether ``path`` (a local folder or a URI) is a folder (on object storage: a prefix
    holding objects). A storage that cannot be reached is a UserError."""
    try:
        fs, root = resolve(str(path))
        return fs.get_file_info(root).type == pafs.FileType.Directory
    except Exception as e:
        raise UserError(storage_error(str(path), e, write=False)) from None


def load(path: str | Path) -> Results:
    """Read ``path``'s metrics, evals and configs. No metrics yet gives an empty ``metrics``."""
    path = str(path)
    if not exists(path):
        raise UserError(
            f"experiment folder {path} does not exist: pass a sweep's or trial's --out folder"
        )
    fs, root = resolve(path)
    metrics = _frame(read_parts(path, "metrics"), METRICS_COLUMNS)
    evals = _frame(read_parts(path, "evals"), EVALS_COLUMNS)
    name = path.rstrip("/").rsplit("/", 1)[-1]
    bad = check_rows(metrics)
    bad = bad[(bad["duplicates"].map(len) > 0) | (bad["missing"].map(len) > 0)]
    for r in bad.itertuples():
        warnings.warn(
            f"{name}: trial {r.trial} has {len(r.duplicates)} duplicated and "
            f"{len(r.missing)} missing iterations (first missing: {r.missing[:3]})",
            stacklevel=2,
        )
    configs = _read_configs(fs, join(root, "configs"))
    points = [c for c in metrics.columns if c not in METRICS_COLUMNS]
    return Results(
        path=path,
        metrics=fold_points(metrics, points),
        evals=fold_points(evals, points),
        configs=configs,
        points=points,
        stopped=_read_configs(fs, join(root, "stopped")),
        fs=fs,
        root=root,
    )


def fold_points(df: pd.DataFrame, points: list[str]) -> pd.DataFrame:
    """``df`` with each row's searched ``points`` columns in its setting:
    ``complete [lr=0.0003, batch_size=32]`` (floats to 3 significant digits)."""
    points = [p for p in points if p in df]
    if not points or df.empty:
        return df

    def show(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    values = zip(*(df[p] for p in points))
    label = [", ".join(f"{p}={show(v)}" for p, v in zip(points, vs)) for vs in values]
    return df.assign(setting=[f"{s} [{x}]" for s, x in zip(df["setting"], label)])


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
