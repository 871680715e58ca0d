"""The one way a trial runs against an experiment folder (local or a URI): check the config
stored there, resume from the newest intact checkpoint there, run. ``sketchsweep trial`` and
the Tune trainable (``launch.train_trial``) both call ``run_stored``; Tune only reports.

The trial's state lives in one format, in one place: ``checkpoints/<trial>/`` of the
experiment (``storage.ParquetSink.checkpoint``, the newest ``storage.KEEP_CHECKPOINTS`` kept).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any

from sketchsweep.grid import diff
from trainables.config import from_flat
from trainables.errors import UserError
from trainables.results.sink import Sink
from trainables.results.storage import first_unreadable, latest_checkpoint, resolve


def check_stored_config(exp_dir: str, cfg: Any) -> None:
    """A UserError naming the changes if ``exp_dir`` holds this trial with another config."""
    name = cfg.name
    fs, root = resolve(exp_dir)
    try:
        with fs.open_input_stream(f"{root}/configs/{name}.json") as f:
            old = json.loads(f.read())
    except FileNotFoundError:
        return
    old = _as_now(old)
    if old != cfg.to_flat():
        changes = "; ".join(diff(old, cfg.to_flat()))
        raise UserError(
            f"{exp_dir} holds trial {name} with another config ({changes}): "
            "use another --out or the same options"
        )


def _as_now(flat: dict[str, Any]) -> dict[str, Any]:
    """A stored flat config as this code reads it: a field added since it was written takes
    its default, as that trial ran with, and an old name its new one (config.from_flat)."""
    try:
        return from_flat(flat).to_flat()
    except UserError:  # not a config this code can read: compared as written
        return flat


def resume_state(exp_dir: str, name: str) -> bytes | None:
    """The state of the newest intact checkpoint of ``name`` before its first unreadable
    metrics part (whose rows are then computed again), or None: start from iteration 0."""
    return latest_checkpoint(exp_dir, name, before=first_unreadable(exp_dir, name))


def run_stored(
    cfg: Any,
    exp_dir: str,
    sinks: Sequence[Sink],
    sender_init: bytes | None = None,
    run_trial: Callable | None = None,
    log: Callable[[str], None] | None = None,
) -> dict | None:
    """Run ``cfg`` into ``exp_dir`` through ``sinks``, resumed from its stored checkpoint;
    returns the trial's summary. ``log`` gets one line saying whether it starts or resumes."""
    if run_trial is None:
        from trainables.loop import run_trial  # lazy: torch, kept off --help (cli imports this)
    check_stored_config(exp_dir, cfg)
    name = cfg.name
    state = resume_state(exp_dir, name)
    if log is not None:
        how = "resuming" if state else "starting"
        log(f"{name}: {how}, {cfg.optim.iterations} iterations into {exp_dir}")
    return run_trial(cfg, sinks, state=state, sender_init=sender_init)
