"""Files on disk or in object storage: whether a path is a URI, and the one way a file is
written.

Every file sketchsweep writes (a Parquet part, a checkpoint, a cached sender, the fixed test
games, a downloaded backbone, a mirrored dataset) goes through ``atomic_output``: it is written
under a temporary name beside its place and then moved there, so a reader, or a second writer
racing it, sees a finished file or none.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pyarrow.fs as pafs


def is_uri(path: str) -> bool:
    """Whether ``path`` is a URI (``s3://...``, ``gs://...``) rather than a local path."""
    return "://" in path


@contextmanager
def atomic_output(path: str | Path, fs: pafs.FileSystem | None = None) -> Iterator:
    """A writable stream whose bytes appear at ``path`` only when the block ends without an
    error; ``fs`` is a pyarrow filesystem (local when None, then ``path`` may be relative)."""
    if fs is None:
        fs, path = pafs.LocalFileSystem(), os.path.abspath(os.fspath(path))
    parent, name = str(path).rsplit("/", 1)
    fs.create_dir(parent, recursive=True)
    tmp = f"{parent}/.{name}.tmp-{uuid.uuid4().hex[:8]}"
    try:
        with fs.open_output_stream(tmp) as out:
            yield out
        fs.move(tmp, str(path))
    except BaseException:
        try:
            fs.delete_file(tmp)
        except (FileNotFoundError, OSError):
            pass
        raise


def write_atomic(path: str | Path, data: bytes, fs: pafs.FileSystem | None = None) -> None:
    """Write ``data`` to ``path`` whole or not at all (see ``atomic_output``)."""
    with atomic_output(path, fs) as out:
        out.write(data)
