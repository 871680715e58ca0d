"""What a progress line shows: times, and the cause of an error. Ray-free, for the commands
that run without Ray."""

from __future__ import annotations

import math
from typing import Any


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


def first_line(error: Any) -> str:
    """The line of a (Ray-wrapped) trial error, or of its error.txt, that names the cause."""
    if error is None:
        return ""
    lines = [ln.strip() for ln in str(error).strip().splitlines() if ln.strip()]
    # Ray appends the original exception as the last line ("ValueError: ..."): prefer it.
    return lines[-1] if lines else type(error).__name__
