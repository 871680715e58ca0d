"""sketchsweep's caches on this node (pretrained senders, the fixed test games, downloaded
backbones, mirrored datasets): their root, and how often a process waiting on a cached file's
lock says so."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """Root of sketchsweep's caches: ``$SKETCHSWEEP_CACHE`` or ``~/.cache/sketchsweep``."""
    env = os.environ.get("SKETCHSWEEP_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "sketchsweep"


LOCK_NEWS_S = 30.0
"""How often a process waiting for another's pretraining of the same sender (the cached
sender's file lock) says so; the launcher's and ``trial``'s longest silence too
(``$SKETCHSWEEP_HEARTBEAT_S`` overrides both)."""


def lock_news_s() -> float:
    return float(os.environ.get("SKETCHSWEEP_HEARTBEAT_S", LOCK_NEWS_S))
