"""The ``sketchsweep`` command: launch a sweep, run one trial, pretrain a sender, and the
data / analyze / bench commands of their own modules. ``main(argv)`` runs in-process (tests).

Heavy modules (torch, ray) are imported inside the commands so that ``--help`` is fast. A
UserError prints ``error: <message>`` on one line and exits 2.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from sketchsweep.heartbeat import Heartbeat, PrintingSink, say
from trainables.errors import UserError
from trainables.results.files import is_uri, write_atomic


def parse_sets(items: list[str] | None) -> dict[str, str]:
    """``key=value`` strings as a dict (values stay strings: make_config coerces them)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UserError(f"--set {item!r}: use key=value, e.g. --set batch_size=16")
        if key in out:
            raise UserError(f"--set {key} is given twice")
        out[key] = value.strip()
    return out


def _merge(sets: dict[str, Any], **explicit: Any) -> dict[str, Any]:
    for key, value in explicit.items():
        if value is None:
            continue
        if key in sets:
            raise UserError(f"--set {key}=... and --{key.replace('_', '-')} both given: use one")
        sets[key] = value
    return sets


def _check_dataset(dataset: str) -> None:
    from sketchsweep.checks import check_dataset_uri
    from sketchsweep.grid import BUNDLED_DATASETS

    if is_uri(dataset):
        check_dataset_uri(dataset)
        return
    from trainables.layouts import dataset_problem

    problem = None if dataset in BUNDLED_DATASETS else dataset_problem(dataset)
    if problem:
        raise UserError(problem)


def cmd_launch(args: argparse.Namespace) -> int:
    with Heartbeat() as hb:  # importing Ray Tune alone can take longer than the heartbeat
        hb.doing("loading Ray Tune", tell=False)
        from sketchsweep.launch import launch

    return launch(args.grid, address=args.address, storage=args.storage, dry_run=args.dry_run)


def cmd_trial(args: argparse.Namespace) -> int:
    with Heartbeat() as hb:  # before torch is imported: a line every heartbeat from the start
        hb.doing("checking the config, the dataset and --out", tell=False)
        from trainables.config import make_config

        over = _merge(
            parse_sets(args.set),
            setting=args.setting,
            seed=args.seed,
            gamma=args.gamma,
            iterations=args.iterations,
            dataset=args.dataset,
        )
        if over.get("dataset"):
            over["dataset"] = (
                os.path.abspath(over["dataset"])
                if os.path.isdir(over["dataset"])
                else over["dataset"]
            )
        cfg = make_config(args.preset, **over)
        _check_dataset(cfg.data.dataset)
        return _run_one(cfg, args.out, hb)


def run_one(cfg: Any, out: str) -> int:
    """Run (or resume from ``out``'s newest checkpoint) one trial without Ray, saying where it
    is at least every heartbeat (``sketchsweep.heartbeat``)."""
    with Heartbeat() as hb:
        return _run_one(cfg, out, hb)


def _run_one(cfg: Any, out: str, hb: Heartbeat) -> int:
    import torch

    from sketchsweep.checks import check_storage
    from sketchsweep.grid import check_batch
    from sketchsweep.runner import check_stored_config, run_stored
    from trainables.pretrain import pretrained_sender
    from trainables.results.storage import ParquetSink

    name = cfg.name
    check_batch(cfg)
    check_storage(out)
    check_stored_config(out, cfg)  # before pretraining: a wrong --out costs nothing
    torch.set_num_threads(cfg.threads)
    hb.doing(f"loading the dataset and the pretrained sender of {name}", tell=False)
    sender = pretrained_sender(cfg, progress=True, log=say)
    sinks = [ParquetSink(out, name), PrintingSink(name, cfg.optim.iterations, hb)]
    hb.doing(f"setting up {name}: its agents and test games", tell=False)
    try:
        summary = run_stored(cfg, out, sinks, sender_init=sender, log=say)
    except RuntimeError as e:  # TrainingDiverged and friends: the results so far are kept
        hb.stop()
        print(f"error: {name} failed: {' '.join(str(e).split())}", file=sys.stderr)
        return 1
    hb.stop()
    keys = [k for k in (summary or {}) if k in ("val_acc", "val_steps") or k.startswith("test_")]
    shown = ", ".join(f"{k} {summary[k]:.3f}" for k in keys)
    print(f"{name}: done{': ' + shown if shown else ''}", flush=True)
    return 0


def cmd_pretrain(args: argparse.Namespace) -> int:
    from trainables.config import make_config

    over = _merge(parse_sets(args.set), dataset=args.dataset, canvas_size=args.canvas)
    cfg = make_config(args.preset, **over)
    _check_dataset(cfg.data.dataset)
    from trainables.pretrain import pretrained_sender

    t0 = time.time()
    data = pretrained_sender(cfg, progress=True)
    msg = f"sender ready: {len(data) / 1e6:.1f} MB in {time.time() - t0:.0f} s"
    if args.out:
        write_atomic(args.out, data)
        msg += f", written to {args.out}"
    print(msg)
    return 0


def cmd_ceiling(args: argparse.Namespace) -> int:
    import json

    from trainables.ceiling import ceiling, format_table
    from trainables.config import make_config

    try:
        updates = sorted({int(u) for u in args.updates.split(",") if u.strip()})
    except ValueError:
        raise UserError(f"--updates {args.updates!r}: use integers, e.g. 30,100,300") from None
    if not updates or updates[0] <= 0:
        raise UserError(f"--updates {args.updates!r}: use positive integers, e.g. 30,100,300")
    over = _merge(parse_sets(args.set), dataset=args.dataset)
    if over.get("dataset") and os.path.isdir(over["dataset"]):
        over["dataset"] = os.path.abspath(over["dataset"])
    cfg = make_config(args.preset, **over)
    _check_dataset(cfg.data.dataset)
    result = ceiling(cfg, updates)
    print(json.dumps(result) if args.json else format_table(result))
    return 0


DESCRIPTION = (
    "Reproduce and sweep the visual communication game of 'Emergent Graphical Conventions in "
    "a Visual Communication Game' (NeurIPS 2022): launch a grid of trials on Ray Tune, run "
    "one trial, inspect a dataset, and analyse the results."
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sketchsweep", description=DESCRIPTION)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    q = sub.add_parser("launch", help="run or resume a grid of trials on Ray Tune")
    q.add_argument("grid", help="grid YAML file (see examples/)")
    q.add_argument(
        "--address",
        help="Ray cluster to join: 'auto', HOST:PORT or ray://HOST:PORT "
        "(default: a local Ray instance on this machine's cores)",
    )
    q.add_argument("--storage", help="results folder or s3:// / gs:// URI (overrides the grid's)")
    q.add_argument("--dry-run", action="store_true", help="list the trials and exit")
    q.set_defaults(func=cmd_launch)

    q = sub.add_parser("trial", help="run one trial without Ray (resumes from DIR)")
    q.add_argument("--setting", required=True, help="complete, max-step, sender-fixed, ...")
    q.add_argument("--seed", type=int, required=True)
    q.add_argument("--gamma", type=float, required=True)
    q.add_argument("--preset", default="quick", help="config preset (default quick)")
    q.add_argument("--iterations", type=int, help="training iterations (default: the preset's)")
    q.add_argument("--dataset", help="emoji40 or a dataset folder (default emoji40)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="any config field")
    q.add_argument("--out", required=True, metavar="DIR", help="experiment folder")
    q.set_defaults(func=cmd_trial)

    q = sub.add_parser("pretrain-sender", help="pretrain (or find in the cache) a sender")
    q.add_argument("--dataset", help="emoji40 or a dataset folder (default emoji40)")
    q.add_argument("--canvas", type=int, help="canvas size in pixels (default: the preset's)")
    q.add_argument("--preset", default="quick", help="config preset (default quick)")
    q.add_argument("--out", metavar="FILE", help="also copy the sender's state bytes here")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="any config field")
    q.set_defaults(func=cmd_pretrain)

    q = sub.add_parser(
        "ceiling", help="how well a receiver could read the pretrained sender's k-step canvases"
    )
    q.add_argument("--preset", default="quick", help="config preset (default quick)")
    q.add_argument("--dataset", help="emoji40 or a dataset folder (default emoji40)")
    q.add_argument("--updates", default="30,100,300,1500", help="budgets (default 30,100,300,1500)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="any config field")
    q.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    q.set_defaults(func=cmd_ceiling)

    # The commands of their own modules: an import error there is an error, not a hidden one.
    from analysis.cli import add_parser as add_analyze
    from analysis.compare import add_parser as add_compare
    from sketchsweep.benchcmd import add_parser as add_bench
    from sketchsweep.datacmd import add_parsers as add_data
    from sketchsweep.evalcmd import add_parser as add_evaluate

    add_data(sub)
    add_analyze(sub)
    add_compare(sub)
    add_bench(sub)
    add_evaluate(sub)
    describe(p)
    return p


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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except UserError as e:
        print(f"error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)
