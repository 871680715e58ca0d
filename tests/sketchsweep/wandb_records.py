"""A W&B offline run file (``run-<id>.wandb``) read back record by record: LevelDB log framing
in 32 KiB blocks, CRCs checked, each record W&B's own ``Record`` protobuf."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

from wandb.proto import wandb_internal_pb2 as pb

BLOCK = 32768
HEADER = 7  # crc32 (4), length (2), type (1); and the file's own header: ":W&B", magic, version
FULL, FIRST, MIDDLE, LAST = 1, 2, 3, 4


def records(path: Path) -> list[pb.Record]:
    """Every record of one run file, in the order written."""
    data = path.read_bytes()
    ident, magic, _ = struct.unpack("<4sHB", data[:HEADER])
    assert (ident, magic) == (b":W&B", 0xBEE1), path
    out, pos, parts = [], HEADER, b""
    while pos + HEADER <= len(data):
        left = BLOCK - pos % BLOCK
        if left < HEADER:  # a block's tail too short for a header is padding
            pos += left
            continue
        crc, n, kind = struct.unpack("<IHB", data[pos : pos + HEADER])
        if (crc, n, kind) == (0, 0, 0):  # zero padding to the end of the block
            pos += left
            continue
        body = data[pos + HEADER : pos + HEADER + n]
        assert crc == zlib.crc32(body, zlib.crc32(bytes([kind]))), (path, pos)
        pos += HEADER + n
        parts += body
        if kind in (FULL, LAST):
            out.append(pb.Record.FromString(parts))
            parts = b""
    return out


def history(run_dir: Path) -> list[dict]:
    """The rows ``wandb.log`` wrote in an offline run folder, each as {key: value}."""
    (file,) = run_dir.glob("run-*.wandb")
    rows = []
    for r in records(file):
        if r.WhichOneof("record_type") == "history":
            rows.append(
                {i.key or "/".join(i.nested_key): json.loads(i.value_json) for i in r.history.item}
            )
    return rows


def run_name(run_dir: Path) -> str:
    """The run's display name (Tune's trial name)."""
    (file,) = run_dir.glob("run-*.wandb")
    return next(r.run.display_name for r in records(file) if r.WhichOneof("record_type") == "run")
