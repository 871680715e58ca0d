"""What every command of the CLI parses the same way: ``--set key=value``, the options that
also set a config field, lists of integers, a command's config and dataset, and the help
descriptions. The command modules (``cli.py``, ``datacmd.py``, ``benchcmd.py``, ``evalcmd.py``)
import this one, and it imports none of them; errors are UserErrors, which the one ``main``
(``cli.main``, through ``trainables.errors.exit_code``) prints as ``error: <one line>``.
"""

from __future__ import annotations

import argparse
from typing import Any

from sketchsweep.checks import check_dataset
from sketchsweep.grid import dataset_path
from trainables.config import TrialConfig, make_config
from trainables.errors import UserError


def parse_sets(items: list[str] | None) -> dict[str, str]:
    """``key=value`` strings as a dict (values stay strings: make_config coerces them)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UserError(f"--set {item!r}: use key=value, e.g. --set batch_size=16")
        if key in out:
            raise UserError(f"--set {key} is given twice: give it once")
        out[key] = value.strip()
    return out


def merge_sets(sets: dict[str, Any], **options: Any) -> dict[str, Any]:
    """``sets`` with the config fields a command's own options set (``--seed``: seed); an
    option not given (None) is left out, one also in ``sets`` is refused."""
    for key, value in options.items():
        if value is None:
            continue
        if key in sets:
            raise UserError(f"--set {key}=... and --{key.replace('_', '-')} both given: use one")
        sets[key] = value
    return sets


def trial_config(preset: str, over: dict[str, Any]) -> TrialConfig:
    """The config of ``preset`` with the flat fields ``over``, its dataset checked
    (``checks.check_dataset``) and, for a folder, an absolute path (``grid.dataset_path``)."""
    if "dataset" in over:
        over = {**over, "dataset": dataset_path(over["dataset"])}
    cfg = make_config(preset, **over)
    check_dataset(cfg.data.dataset)
    return cfg


def int_list(text: str, flag: str) -> list[int]:
    """Comma-separated integers (``--scale-batches 16,32``), in their order; '' gives []."""
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"{flag} {text!r}: use comma-separated integers, e.g. 16,32") from None


def budgets(text: str, flag: str = "--updates") -> list[int]:
    """Positive integers (``--updates 30,100,300``), sorted, each once; at least one."""
    try:
        out = sorted(set(int_list(text, flag)))
    except UserError:
        out = []
    if not out or out[0] <= 0:
        raise UserError(f"{flag} {text!r}: use positive integers, e.g. 30,100,300")
    return out


def describe(parser: argparse.ArgumentParser) -> None:
    """Every command's ``--help`` opens with a whole description: its one-line help, as a
    sentence, where it has no description of its own (its commands' too)."""
    for action in parser._actions:
        if not isinstance(action, argparse._SubParsersAction):
            continue
        helps = {a.dest: a.help for a in action._choices_actions}
        for name, sub in action.choices.items():
            if not sub.description and helps.get(name):
                sub.description = helps[name][0].upper() + helps[name][1:] + "."
            describe(sub)
