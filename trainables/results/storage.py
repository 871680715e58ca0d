"""Where a trial's results go: Parquet parts, npz sketches and checkpoints (docs/layout.md).

One code path for a local folder and a URI (``s3://``, ``gs://``): every file goes through a
``pyarrow.fs`` filesystem. Every file is written whole under a temporary name and then moved into
place, so a reader (or a resumed writer) sees a finished file or none. What a crash can still
leave (a truncated file on a filesystem without atomic rename, a damaged checkpoint) is detected
on reading and skipped with a warning.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from trainables.results import columns
from trainables.results.files import is_uri, write_atomic
from trainables.results.sink import Sink

_ARROW = {
    "str": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_(),
    "bytes": pa.binary(), "list<bytes>": pa.list_(pa.binary()), "list<str>": pa.list_(pa.string()),
    "list<list<float64>>": pa.list_(pa.list_(pa.float64())),
}  # fmt: skip
assert set(_ARROW) == set(columns.TYPES)


def _schema(types: dict[str, str]) -> pa.Schema:
    return pa.schema([(name, _ARROW[t]) for name, t in types.items()])


def with_point(schema: pa.Schema, point: dict[str, Any]) -> pa.Schema:
    """``schema`` with a column per searched field of ``point`` after the key columns, typed
    as its value (``columns.FIELD_TYPES``: a config's values have their field's type)."""
    at = len(columns.KEY_TYPES)
    for i, (name, value) in enumerate(point.items()):
        kind = _ARROW[columns.FIELD_TYPES[type(value)]]
        schema = schema.insert(at + i, pa.field(name, kind))
    return schema


METRICS_SCHEMA = _schema(columns.METRIC_TYPES)
EVALS_SCHEMA = _schema(columns.EVAL_TYPES)
GAMES_SCHEMA = _schema(columns.GAME_TYPES)
CROSS_SCHEMA = _schema(columns.CROSS_TYPES)
NEWCOMER_SCHEMA = _schema(columns.NEWCOMER_TYPES)
SCHEMAS = {"metrics": METRICS_SCHEMA, "evals": EVALS_SCHEMA, "games": GAMES_SCHEMA,
           "crossplay": CROSS_SCHEMA, "newcomer": NEWCOMER_SCHEMA}  # fmt: skip
"""The schema of each folder of Parquet parts (docs/layout.md)."""
KEEP_CHECKPOINTS = 2



class StorageWarning(UserWarning):
    """A file of results that cannot be read and is skipped."""


def resolve(uri: str) -> tuple[pafs.FileSystem, str]:
    """The filesystem and path of a local folder or a ``scheme://`` URI."""
    if is_uri(uri):
        return pafs.FileSystem.from_uri(uri)
    return pafs.LocalFileSystem(), os.path.abspath(os.path.expanduser(uri))


def join(base: str, *parts: str) -> str:
    """``base/part/...`` for a local path or a URI (never os.sep on a URI)."""
    return "/".join([base.rstrip("/"), *parts])


def _list(fs: pafs.FileSystem, folder: str) -> list[str]:
    """Base names of the files in ``folder`` ([] if it does not exist)."""
    infos = fs.get_file_info(pafs.FileSelector(folder, allow_not_found=True))
    return sorted(i.base_name for i in infos if i.type == pafs.FileType.File)


def _delete(fs: pafs.FileSystem, path: str) -> None:
    try:
        fs.delete_file(path)
    except FileNotFoundError:
        pass


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _table(rows: list[dict[str, Any]], schema: pa.Schema, keys: dict[str, Any]) -> pa.Table:
    """Rows as a table of exactly ``schema``: missing floats are NaN, ``keys`` fill key columns."""
    cols = {}
    for f in schema:
        vals = [r.get(f.name, keys.get(f.name)) for r in rows]
        if pa.types.is_floating(f.type):
            vals = [math.nan if v is None else float(v) for v in vals]
        elif pa.types.is_integer(f.type):
            vals = [int(v) for v in vals]
        elif pa.types.is_boolean(f.type):
            vals = [bool(v) for v in vals]
        else:
            vals = [str(v) for v in vals]
        cols[f.name] = pa.array(vals, type=f.type)
    return pa.Table.from_pydict(cols, schema=schema)


def _parquet_bytes(table: pa.Table) -> bytes:
    buf = pa.BufferOutputStream()
    pq.write_table(table, buf)
    return buf.getvalue().to_pybytes()


def _read_table(fs: pafs.FileSystem, path: str) -> pa.Table | None:
    """The table at ``path``, or None (with a warning) if it cannot be read."""
    try:
        with fs.open_input_file(path) as f:
            return pq.read_table(f)
    except FileNotFoundError:
        return None
    except Exception as e:  # truncated or damaged part
        warnings.warn(f"skipping unreadable part {path}: {e}", StorageWarning, stacklevel=3)
        return None


class ParquetSink(Sink):
    """The sink that stores one trial's results under ``exp_dir`` (docs/layout.md)."""

    def __init__(self, exp_dir: str, trial: str) -> None:
        self.exp_dir = exp_dir
        self.trial = trial
        self.fs, self.root = resolve(exp_dir)
        self.keys: dict[str, Any] = {"trial": trial}
        self.schemas = {"metrics": METRICS_SCHEMA, "evals": EVALS_SCHEMA, "games": GAMES_SCHEMA}
        self._warned: set[str] = set()
        self._kept: Callable[[int], bool] = lambda iteration: False  # checkpoints never pruned

    def _path(self, *parts: str) -> str:
        return join(self.root, *parts)

    def start(self, iteration: int, config: dict[str, Any]) -> None:
        """Drop this trial's results after ``iteration`` (a crash after the last checkpoint) and
        write its config, so every (trial, iteration) row stays unique after a resume."""
        point = {k: config[k] for k in columns.searched(config)}
        self.keys = {
            "trial": self.trial,
            "setting": config.get("setting"),
            "seed": config.get("seed"),
            "gamma": config.get("gamma"),
            **point,
        }
        self.schemas = {
            "metrics": with_point(METRICS_SCHEMA, point),
            "evals": with_point(EVALS_SCHEMA, point),
            "games": with_point(GAMES_SCHEMA, point),
        }
        if config.get("keep_eval_checkpoints"):
            every, last = int(config["test_every"]), int(config["iterations"])
            self._kept = lambda it: columns.is_eval_point(it, every, last)
        self._truncate_metrics(iteration)
        for folder in ("evals", "games"):
            for name in _list(self.fs, self._path(folder)):
                m = columns.POINT_PART.match(name)
                if m and m["trial"] == self.trial and int(m["it"]) > iteration:
                    _delete(self.fs, self._path(folder, name))
        for name in _list(self.fs, self._path("sketches", self.trial)):
            m = columns.SKETCH_FILE.match(name)
            if m and int(m["it"]) > iteration:
                _delete(self.fs, self._path("sketches", self.trial, name))
        self._clean_temporaries()
        data = json.dumps(config, indent=1, sort_keys=True).encode()
        write_atomic(self._path("configs", f"{self.trial}.json"), data, fs=self.fs)

    def _truncate_metrics(self, iteration: int) -> None:
        for name in _list(self.fs, self._path("metrics")):
            m = columns.METRICS_PART.match(name)
            if not m or m["trial"] != self.trial or int(m["last"]) <= iteration:
                continue
            path = self._path("metrics", name)
            first = int(m["first"])
            table = _read_table(self.fs, path) if first <= iteration else None
            if table is not None:  # a part straddling the resume point: keep its head
                mask = pc.less_equal(table["iteration"], iteration)
                self._write_metrics(table.filter(mask))
            _delete(self.fs, path)

    def _clean_temporaries(self) -> None:
        prefix = f".{self.trial}__"
        for folder in ("metrics", "evals", "games", "configs"):
            for name in _list(self.fs, self._path(folder)):
                if name.startswith(prefix) or name.startswith(f".{self.trial}.json.tmp-"):
                    _delete(self.fs, self._path(folder, name))
        for folder in (("sketches", self.trial), ("checkpoints", self.trial)):
            for name in _list(self.fs, self._path(*folder)):
                if name.startswith(".") and ".tmp-" in name:
                    _delete(self.fs, self._path(*folder, name))

    def _check_columns(self, rows: list[dict[str, Any]], schema: pa.Schema) -> None:
        extra = sorted({k for r in rows for k in r} - set(schema.names) - self._warned)
        if extra:
            self._warned.update(extra)
            warnings.warn(
                f"{self.trial}: columns not in docs/layout.md dropped: {', '.join(extra)}",
                StorageWarning,
                stacklevel=3,
            )

    def _write_metrics(self, table: pa.Table) -> None:
        if table.num_rows == 0:
            return
        its = table["iteration"].to_pylist()
        name = columns.metrics_part(self.trial, min(its), max(its))
        write_atomic(self._path("metrics", name), _parquet_bytes(table), fs=self.fs)

    def metrics(self, rows: list[dict[str, Any]]) -> None:
        """One part ``metrics/<trial>__<first>-<last>.parquet`` for these consecutive iterations."""
        if rows:
            schema = self.schemas["metrics"]
            self._check_columns(rows, schema)
            self._write_metrics(_table(rows, schema, self.keys))

    def evals(self, rows: list[dict[str, Any]]) -> None:
        """One part ``evals/<trial>__<iteration>.parquet`` per evaluation point in ``rows``."""
        schema = self.schemas["evals"]
        self._check_columns(rows, schema)
        for it in sorted({int(r["iteration"]) for r in rows}):
            part = [r for r in rows if int(r["iteration"]) == it]
            data = _parquet_bytes(_table(part, schema, self.keys))
            write_atomic(self._path("evals", columns.point_part(self.trial, it)), data, fs=self.fs)

    def canvases(self, iteration: int, arrays: dict[str, np.ndarray]) -> None:
        """``sketches/<trial>/iter_<iteration>.npz`` (compressed)."""
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        path = self._path("sketches", self.trial, columns.sketch_file(iteration))
        write_atomic(path, buf.getvalue(), fs=self.fs)

    def games(self, iteration: int, rows: list[dict[str, Any]]) -> None:
        """``games/<trial>__<iteration>.parquet``: the recorded games of that evaluation point."""
        if not rows:
            return
        schema = self.schemas["games"]
        self._check_columns(rows, schema)
        table = pa.Table.from_pylist([{**self.keys, **r} for r in rows], schema=schema)
        path = self._path("games", columns.point_part(self.trial, iteration))
        write_atomic(path, _parquet_bytes(table), fs=self.fs)

    def checkpoint(self, state: bytes, iteration: int, last: dict[str, Any]) -> None:
        """``checkpoints/<trial>/state_<iteration>_<sha256[:16]>.pt``; the newest two are kept,
        and with ``keep_eval_checkpoints`` every evaluation point's."""
        folder = self._path("checkpoints", self.trial)
        new = columns.checkpoint_file(iteration, _sha(state))
        write_atomic(f"{folder}/{new}", state, fs=self.fs)
        names = _list(self.fs, folder)
        found = [(int(m["it"]), n) for n in names if (m := columns.CHECKPOINT_FILE.match(n))]
        # Anything at or after this iteration is from an abandoned future (or a damaged twin).
        stale = [n for it, n in found if it >= iteration and n != new]
        older = sorted((it, n) for it, n in found if it < iteration)
        stale += [
            n for it, n in older[: max(0, len(older) - (KEEP_CHECKPOINTS - 1))] if not self._kept(it)
        ]
        for name in stale:
            _delete(self.fs, f"{folder}/{name}")


def _checkpoints(exp_dir: str, trial: str) -> tuple[pafs.FileSystem, str, list[tuple]]:
    """The filesystem, ``trial``'s checkpoint folder and its (iteration, name, sha) files."""
    fs, root = resolve(exp_dir)
    folder = join(root, "checkpoints", trial)
    found = [
        (int(m["it"]), n, m["sha"])
        for n in _list(fs, folder)
        if (m := columns.CHECKPOINT_FILE.match(n))
    ]
    return fs, folder, sorted(found)


def _intact(fs: pafs.FileSystem, folder: str, name: str, sha: str) -> bytes | None:
    """The checkpoint's bytes if they match the sha256 in its name; None with a warning."""
    try:
        with fs.open_input_stream(f"{folder}/{name}") as f:
            data = f.read()
    except OSError as e:
        warnings.warn(
            f"skipping unreadable checkpoint {folder}/{name}: {e}", StorageWarning, stacklevel=3
        )
        return None
    if _sha(data) == sha:
        return data
    warnings.warn(
        f"skipping damaged checkpoint {folder}/{name} (checksum mismatch)",
        StorageWarning,
        stacklevel=3,
    )
    return None


def latest_checkpoint(exp_dir: str, trial: str, before: int | None = None) -> bytes | None:
    """The state bytes of ``trial``'s newest intact checkpoint under ``exp_dir`` (before
    iteration ``before`` if given), or None.

    A checkpoint whose content does not match the sha256 in its name (truncated, damaged) is
    skipped with a warning and the one before it is used."""
    fs, folder, found = _checkpoints(exp_dir, trial)
    for it, name, sha in reversed(found):
        if before is not None and it >= before:
            continue
        data = _intact(fs, folder, name, sha)
        if data is not None:
            return data
    return None


def checkpoint_iterations(exp_dir: str, trial: str) -> list[int]:
    """The iterations of ``trial``'s kept checkpoints under ``exp_dir``, ascending (not read:
    a damaged one is found by ``checkpoint_at``)."""
    return sorted({it for it, _, _ in _checkpoints(exp_dir, trial)[2]})


def checkpoint_at(exp_dir: str, trial: str, iteration: int) -> bytes | None:
    """The state bytes of ``trial``'s intact checkpoint at ``iteration``, or None."""
    fs, folder, found = _checkpoints(exp_dir, trial)
    for it, name, sha in reversed(found):
        if it == iteration and (data := _intact(fs, folder, name, sha)) is not None:
            return data
    return None


def first_unreadable(exp_dir: str, trial: str) -> int | None:
    """The first iteration of ``trial``'s earliest metrics part that cannot be read (with a
    warning), or None: a resume must start before it to write those rows again."""
    fs, root = resolve(exp_dir)
    parts = [
        (int(m["first"]), n)
        for n in _list(fs, join(root, "metrics"))
        if (m := columns.METRICS_PART.match(n)) and m["trial"] == trial
    ]
    for first, name in sorted(parts):
        path = join(root, "metrics", name)
        try:
            with fs.open_input_file(path) as f:
                pq.read_metadata(f)
        except FileNotFoundError:
            continue
        except Exception as e:  # truncated or damaged part
            warnings.warn(
                f"unreadable part {path} ({e}): resuming before iteration {first}",
                StorageWarning,
                stacklevel=2,
            )
            return first
    return None


def write_part(exp_dir: str, kind: str, name: str, rows: list[dict[str, Any]]) -> str:
    """``<exp_dir>/<kind>/<name>``: ``rows`` as one Parquet part of ``SCHEMAS[kind]`` (missing
    floats NaN), written whole; returns its path."""
    fs, root = resolve(exp_dir)
    path = join(root, kind, name)
    write_atomic(path, _parquet_bytes(_table(rows, SCHEMAS[kind], {})), fs=fs)
    return path


def read_parts(exp_dir: str, kind: str = "metrics", trial: str | None = None) -> pa.Table:
    """All readable ``kind`` (a folder of ``SCHEMAS``: 'metrics', 'evals', 'games',
    'crossplay', 'newcomer') parts under ``exp_dir`` (a folder or a URI) as one table of the
    layout's schema, then a search's columns of searched fields (``with_point``); unreadable
    parts are skipped with a warning, parts that vanish between
    listing and reading silently, and columns a part lacks are null.

    Every finished ``*.parquet`` is read (temporaries start with a dot); with ``trial``, only
    that trial's (``<trial>__...``; in crossplay/, the sender's)."""
    schema = SCHEMAS[kind]
    fs, root = resolve(exp_dir)
    tables = []
    for name in _list(fs, join(root, kind)):
        if name.startswith(".") or not name.endswith(".parquet"):
            continue
        if trial is not None and name.split("__")[0] != trial:
            continue
        table = _read_table(fs, join(root, kind, name))
        if table is not None:
            tables.append(_conform(table, schema))
    if not tables:
        return schema.empty_table()
    return pa.concat_tables(tables, promote_options="default")


def _conform(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """``table`` with ``schema``'s columns (missing ones null) and, after the key columns as
    ``with_point`` puts them, the searched fields' columns it has beyond them."""
    point = [f for f in table.schema if f.name not in schema.names]
    at = len(columns.KEY_TYPES)
    target = pa.schema([*list(schema)[:at], *point, *list(schema)[at:]])
    cols = [
        table[f.name].cast(f.type) if f.name in table.column_names else pa.nulls(len(table), f.type)
        for f in target
    ]
    return pa.Table.from_arrays(cols, schema=target)


def part_names(exp_dir: str, kind: str = "metrics") -> list[str]:
    """Base names of the finished part files of ``kind`` under ``exp_dir``."""
    fs, root = resolve(exp_dir)
    return [n for n in _list(fs, join(root, kind)) if not n.startswith(".")]


def list_dirs(fs: pafs.FileSystem, folder: str) -> list[str]:
    """Base names of the sub-folders of ``folder`` ([] if it does not exist)."""
    infos = fs.get_file_info(pafs.FileSelector(folder, allow_not_found=True))
    return sorted(i.base_name for i in infos if i.type == pafs.FileType.Directory)


def list_files(fs: pafs.FileSystem, folder: str) -> list[str]:
    """Base names of the finished files in ``folder`` ([] if it does not exist)."""
    return [n for n in _list(fs, folder) if not n.startswith(".")]


def read_bytes(fs: pafs.FileSystem, path: str) -> bytes:
    """The whole file at ``path`` (FileNotFoundError if there is none)."""
    with fs.open_input_stream(path) as f:
        return f.read()
