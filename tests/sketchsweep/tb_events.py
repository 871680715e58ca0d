"""TensorBoard event files read back record by record (TFRecord framing, CRCs checked), with
tensorboardX's own protobuf classes: no tensorboard package needed."""

from __future__ import annotations

import struct
from pathlib import Path

from tensorboardX.crc32c import crc32c
from tensorboardX.proto import event_pb2


def _masked(data: bytes) -> int:
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def read_events(folder: Path) -> list[event_pb2.Event]:
    """Every event of the event files under ``folder`` (TFRecord framing, CRCs checked)."""
    events = []
    for file in sorted(folder.rglob("events.out.tfevents.*")):
        data, pos = file.read_bytes(), 0
        while pos < len(data):
            (n,) = struct.unpack("<Q", data[pos : pos + 8])
            (crc,) = struct.unpack("<I", data[pos + 8 : pos + 12])
            assert crc == _masked(data[pos : pos + 8]), file
            body = data[pos + 12 : pos + 12 + n]
            (crc,) = struct.unpack("<I", data[pos + 12 + n : pos + 16 + n])
            assert crc == _masked(body), file
            events.append(event_pb2.Event.FromString(body))
            pos += 16 + n
    return events


def scalars(events: list[event_pb2.Event]) -> dict[str, dict[int, float]]:
    out: dict[str, dict[int, float]] = {}
    for e in events:
        for v in e.summary.value:
            if v.HasField("simple_value"):
                out.setdefault(v.tag, {})[e.step] = v.simple_value
    return out
