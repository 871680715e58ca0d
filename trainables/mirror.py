"""A dataset in object storage (``s3://``, ``gs://``): a local mirror that every loader reads.

The images are read many times by the loader and pretraining, so they are fetched once per
node into ``<cache>/datasets/<name>-<hash of the URI>/`` and fetched again only where the
source changed (its size or modification time), which is what ``aws s3 sync`` does. Every
layout ``trainables.data`` knows works the same from the mirror. Credentials and the endpoint
come from the usual environment (``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID``, ...), as for
results storage.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pyarrow.fs as pafs

from trainables.cache import cache_dir
from trainables.errors import DataError
from trainables.results.files import atomic_output, write_atomic

INDEX = ".sketchsweep-mirror.json"
"""The mirror's record of each file's source size and modification time."""
CHUNK = 1 << 20


def mirror_path(uri: str) -> Path:
    """Where the mirror of ``uri`` lives on this node."""
    name = uri.rstrip("/").rsplit("/", 1)[-1] or "dataset"
    digest = hashlib.sha256(uri.rstrip("/").encode()).hexdigest()[:8]
    return cache_dir() / "datasets" / f"{name}-{digest}"


def mirror(uri: str) -> Path:
    """Bring the folder at ``uri`` up to date in its local mirror and return the mirror's path.

    Raises pyarrow's OSError when the store cannot be read (the caller words it) and DataError
    when the URI holds no files.
    """
    from filelock import FileLock

    fs, root = pafs.FileSystem.from_uri(uri.rstrip("/"))
    files = [
        i
        for i in fs.get_file_info(pafs.FileSelector(root, recursive=True, allow_not_found=True))
        if i.type == pafs.FileType.File
    ]
    if not files:
        raise DataError(f"dataset {uri} holds no files: upload the dataset folder there first")
    local = mirror_path(uri)
    local.mkdir(parents=True, exist_ok=True)
    with FileLock(str(local) + ".lock"):
        old = _read_index(local)
        new = {}
        for info in files:
            rel = info.path[len(root) :].lstrip("/")
            stamp = [info.size, info.mtime_ns]
            dest = local / rel
            if old.get(rel) != stamp or not dest.is_file() or dest.stat().st_size != info.size:
                _copy(fs, info.path, dest)
            new[rel] = stamp
        for rel in set(old) - set(new):  # gone from the source
            (local / rel).unlink(missing_ok=True)
        write_atomic(local / INDEX, json.dumps(new, sort_keys=True).encode())
    return local


def _read_index(local: Path) -> dict[str, list[int]]:
    try:
        return json.loads((local / INDEX).read_text())
    except (OSError, ValueError):
        return {}


def _copy(fs: pafs.FileSystem, src: str, dest: Path) -> None:
    with fs.open_input_stream(src) as f, atomic_output(dest) as out:
        while chunk := f.read(CHUNK):
            out.write(chunk)
