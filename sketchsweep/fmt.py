"""How a progress line shows a time. Ray-free, for the commands that run without Ray."""

from __future__ import annotations

import math


def duration(s: float | None) -> str:
    """``45s``, ``12m05s``, ``3h07m``; ``-`` for an unknown time."""
    if s is None or not math.isfinite(s):
        return "-"
    s = max(0, round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"
