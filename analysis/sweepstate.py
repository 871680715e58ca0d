"""What a sweep's own files say of its trials, read without Ray (``analyze`` runs without it).

- Tune's experiment state (the newest ``experiment_state-<time>.json``): each trial's status as
  the driver last saved it, its config and its last result; ``<trial>/error.txt`` the error of
  a failed one. A driver killed without warning leaves its trials RUNNING there: a status says
  what the driver last knew, never that a process runs now.
- ``grid.json`` (``launch.record_grid``): the settings, seeds and gammas asked for, which name
  the trials Tune had not created yet (it creates a few pending ones at a time).
- the metrics parts' modification times: when each trial last wrote its rows.
"""

from __future__ import annotations

import itertools
import json
import warnings
from dataclasses import dataclass
from typing import Any

import pyarrow.fs as pafs

from trainables.results.columns import flat_trial_name, trial_name
from trainables.results.storage import join, list_files, read_bytes, resolve

STATE_PREFIX = "experiment_state-"


def first_line(error: Any) -> str:
    """The line of a (Ray-wrapped) trial error, or of its error.txt, that names the cause."""
    if error is None:
        return ""
    lines = [ln.strip() for ln in str(error).strip().splitlines() if ln.strip()]
    # Ray appends the original exception as the last line ("ValueError: ..."): prefer it.
    return lines[-1] if lines else type(error).__name__


@dataclass(frozen=True)
class TuneTrial:
    """One trial as Tune's experiment state holds it."""

    name: str
    status: str
    """Tune's: PENDING, RUNNING, PAUSED, TERMINATED or ERROR, as the driver last saved it."""
    iteration: int | None
    """The ``iteration`` of its last result (None before any)."""
    iterations: int | None
    """The iterations its config asks for."""
    error: str = ""
    """The line of its error.txt that names the cause (status ERROR only)."""


def _json(value: Any) -> Any:
    """Tune stores each trial's state and metadata as JSON text inside the JSON."""
    return json.loads(value) if isinstance(value, str) else value


def tune_trials(exp_dir: str) -> dict[str, TuneTrial]:
    """Trial name -> its Tune state, from the newest experiment state in ``exp_dir``; {} if
    there is none (a ``sketchsweep trial`` folder) or it cannot be read (with a warning)."""
    fs, root = resolve(exp_dir)
    states = sorted(n for n in list_files(fs, root) if n.startswith(STATE_PREFIX))
    if not states:
        return {}
    path = join(root, states[-1])
    try:
        data = json.loads(read_bytes(fs, path))
        out = {}
        for state, meta in data["trial_data"]:
            t = _tune_trial(fs, root, _json(state), _json(meta))
            out[t.name] = t
        return out
    except Exception as e:  # being written, or a Tune of another format
        warnings.warn(f"cannot read Tune's state {path}: {type(e).__name__}: {e}", stacklevel=2)
        return {}


def _tune_trial(fs: pafs.FileSystem, root: str, state: dict, meta: dict) -> TuneTrial:
    flat = state["config"]["trial"]
    status = str(state.get("status", ""))
    error = ""
    if status == "ERROR":
        folder = state.get("relative_logdir") or flat_trial_name(flat)
        file = join(root, folder, meta.get("error_filename") or "error.txt")
        try:
            error = first_line(read_bytes(fs, file).decode(errors="replace"))
        except OSError:
            error = f"(no {file})"
    last = meta.get("last_result") or {}
    return TuneTrial(
        name=flat_trial_name(flat),
        status=status,
        iteration=last.get("iteration"),
        iterations=flat.get("iterations"),
        error=error,
    )


def grid_plan(exp_dir: str) -> tuple[list[str], int | None]:
    """The trials ``grid.json`` asks for (setting x seed x gamma, in launch order) and the
    ``iterations`` its overrides set; ([], None) without one."""
    fs, root = resolve(exp_dir)
    path = join(root, "grid.json")
    try:
        grid = json.loads(read_bytes(fs, path))
        axes = [grid.get(k) or [] for k in ("settings", "seeds", "gammas")]
        product = itertools.product(*axes)  # a grid of other axes names none: Tune's state does
        names = [trial_name(s, seed, g) for s, seed, g in product]
        return names, grid.get("overrides", {}).get("iterations")
    except FileNotFoundError:
        return [], None
    except Exception as e:
        warnings.warn(f"cannot read {path}: {type(e).__name__}: {e}", stacklevel=2)
        return [], None


def last_written(exp_dir: str) -> dict[str, float]:
    """Trial -> when (seconds since the epoch) its newest metrics part was written."""
    fs, root = resolve(exp_dir)
    infos = fs.get_file_info(pafs.FileSelector(join(root, "metrics"), allow_not_found=True))
    out: dict[str, float] = {}
    for i in infos:
        if i.type != pafs.FileType.File or i.base_name.startswith(".") or i.mtime is None:
            continue
        trial = i.base_name.split("__")[0]
        out[trial] = max(out.get(trial, 0.0), i.mtime.timestamp())
    return out
