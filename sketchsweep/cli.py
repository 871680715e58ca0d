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

from trainables.errors import UserError
from trainables.files import write_atomic
from trainables.mirror import is_uri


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
    from trainables.layouts import folder_problem

    problem = None if dataset in BUNDLED_DATASETS else folder_problem(dataset)
    if problem:
        raise UserError(f"dataset {dataset!r} {problem} (or emoji40, the bundled one)")


def cmd_launch(args: argparse.Namespace) -> int:
    from sketchsweep.launch import launch

    return launch(args.grid, address=args.address, storage=args.storage, dry_run=args.dry_run)


def cmd_trial(args: argparse.Namespace) -> int:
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
            os.path.abspath(over["dataset"]) if os.path.isdir(over["dataset"]) else over["dataset"]
        )
    cfg = make_config(args.preset, **over)
    _check_dataset(cfg.data.dataset)
    return run_one(cfg, args.out)


def run_one(cfg: Any, out: str) -> int:
    """Run (or resume from ``out``'s newest checkpoint) one trial without Ray."""
    import torch

    from sketchsweep.checks import check_storage
    from sketchsweep.grid import check_batch
    from sketchsweep.runner import check_stored_config, run_stored
    from trainables.pretrain import pretrained_sender

    name = cfg.name
    check_batch(cfg)
    check_storage(out)
    check_stored_config(out, cfg)  # before pretraining: a wrong --out costs nothing
    torch.set_num_threads(cfg.threads)
    sender = pretrained_sender(cfg, progress=True)
    sink = _PrintingSink(out, name, cfg.optim.iterations)
    try:
        summary = run_stored(cfg, out, sink, sender_init=sender, log=lambda m: print(m, flush=True))
    except RuntimeError as e:  # TrainingDiverged and friends: the results so far are kept
        print(f"error: {name} failed: {' '.join(str(e).split())}", file=sys.stderr)
        return 1
    keys = [k for k in (summary or {}) if k in ("val_acc", "val_steps") or k.startswith("test_")]
    shown = ", ".join(f"{k} {summary[k]:.3f}" for k in keys)
    print(f"{name}: done{': ' + shown if shown else ''}", flush=True)
    return 0


def _PrintingSink(out: str, name: str, total: int) -> Any:
    """A ParquetSink that prints a progress line at every checkpoint (every flush)."""
    from sketchsweep.fmt import duration
    from sketchsweep.storage import ParquetSink

    class PrintingSink(ParquetSink):
        t0 = time.time()
        it0: int | None = None

        def start(self, iteration: int, config: dict) -> None:
            super().start(iteration, config)
            self.it0, self.t0 = iteration, time.time()

        def checkpoint(self, state: bytes, iteration: int, last: dict) -> None:
            super().checkpoint(state, iteration, last)
            rate = (iteration - (self.it0 or 0)) / max(time.time() - self.t0, 1e-9)
            vals = " ".join(
                f"{k} {last[k]:.3f}"
                for k in ("train_acc", "val_acc", "val_steps")
                if isinstance(last.get(k), (int, float))
            )
            eta = duration((total - iteration) / rate if rate > 0 else None)
            print(
                f"{time.strftime('%H:%M:%S')} {name} {iteration}/{total} {vals} "
                f"({rate:.2f} it/s, ETA {eta})",
                flush=True,
            )

    return PrintingSink(out, name)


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sketchsweep", description=__doc__.splitlines()[0])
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
    return p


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
