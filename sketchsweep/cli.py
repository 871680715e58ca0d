"""The ``sketchsweep`` command, its one parser and its one exit path: launch a sweep, run one
trial, pretrain a sender, the ceiling probe, and the commands of their own modules (data,
analyze, compare, bench, evaluate), each registered by its module's ``add_parser``. What
they parse alike is ``cliargs``. ``main(argv)`` runs in-process (tests) and ends every
command alike (``trainables.errors.exit_code``): a UserError, a bad argument included, prints
``error: <one line>`` on stderr and exits 2.

Heavy modules (torch, ray) are imported inside the commands so that ``--help`` is fast.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from typing import Any

from analysis import cli as analyze
from analysis import compare
from sketchsweep import benchcmd, datacmd, evalcmd
from sketchsweep.checks import check_storage
from sketchsweep.cliargs import budgets, describe, merge_sets, parse_sets, trial_config
from sketchsweep.grid import check_batch
from sketchsweep.heartbeat import Heartbeat, PrintingSink, say
from sketchsweep.runner import check_stored_config, run_stored
from trainables.data import load_dataset
from trainables.errors import CommandParser, exit_code, one_line
from trainables.results.files import write_atomic
from trainables.results.storage import ParquetSink


def cmd_launch(args: argparse.Namespace) -> int:
    with Heartbeat() as hb:  # importing Ray Tune alone can take longer than the heartbeat
        hb.doing("loading Ray Tune", tell=False)
        from sketchsweep.launch import launch  # lazy: ray, kept off --help

    return launch(args.grid, address=args.address, storage=args.storage, dry_run=args.dry_run)


def cmd_trial(args: argparse.Namespace) -> int:
    with Heartbeat() as hb:  # before torch is imported: a line every heartbeat from the start
        hb.doing("checking the config, the dataset and --out", tell=False)
        over = merge_sets(
            parse_sets(args.set),
            setting=args.setting,
            seed=args.seed,
            gamma=args.gamma,
            iterations=args.iterations,
            dataset=args.dataset,
        )
        return _run_one(trial_config(args.preset, over), args.out, hb)


def run_one(cfg: Any, out: str) -> int:
    """Run (or resume from ``out``'s newest checkpoint) one trial without Ray, saying where it
    is at least every heartbeat (``sketchsweep.heartbeat``)."""
    with Heartbeat() as hb:
        return _run_one(cfg, out, hb)


def _run_one(cfg: Any, out: str, hb: Heartbeat) -> int:
    import torch  # lazy: torch, kept off --help

    from trainables.loop import run_trial  # lazy: torch
    from trainables.pretrain import pretrained_sender  # lazy: torch

    name = cfg.name
    check_batch(cfg)
    check_storage(out)
    check_stored_config(out, cfg)  # before pretraining: a wrong --out costs nothing
    torch.set_num_threads(cfg.threads)
    hb.doing(f"loading the dataset and the pretrained sender of {name}", tell=False)
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)  # once, for the sender and the trial
    sender = pretrained_sender(cfg, progress=True, dataset=ds, log=say)
    sinks = [ParquetSink(out, name), PrintingSink(name, cfg.optim.iterations, hb)]
    hb.doing(f"setting up {name}: its agents and test games", tell=False)
    with_data = functools.partial(run_trial, dataset=ds)
    try:
        summary = run_stored(cfg, out, sinks, sender_init=sender, run_trial=with_data, log=say)
    except RuntimeError as e:  # TrainingDiverged and friends: the results so far are kept
        hb.stop()
        print(f"error: {name} failed: {one_line(e)}", file=sys.stderr)
        return 1
    hb.stop()
    keys = [k for k in (summary or {}) if k in ("val_acc", "val_steps") or k.startswith("test_")]
    shown = ", ".join(f"{k} {summary[k]:.3f}" for k in keys)
    print(f"{name}: done{': ' + shown if shown else ''}", flush=True)
    return 0


def cmd_pretrain(args: argparse.Namespace) -> int:
    from trainables.pretrain import pretrained_sender  # lazy: torch, kept off --help

    over = merge_sets(parse_sets(args.set), dataset=args.dataset, canvas_size=args.canvas)
    cfg = trial_config(args.preset, over)

    t0 = time.time()
    data = pretrained_sender(cfg, progress=True)
    msg = f"sender ready: {len(data) / 1e6:.1f} MB in {time.time() - t0:.0f} s"
    if args.out:
        write_atomic(args.out, data)
        msg += f", written to {args.out}"
    print(msg)
    return 0


def cmd_ceiling(args: argparse.Namespace) -> int:
    from trainables.ceiling import ceiling, format_table  # lazy: torch, kept off --help

    updates = budgets(args.updates)
    cfg = trial_config(args.preset, merge_sets(parse_sets(args.set), dataset=args.dataset))
    result = ceiling(cfg, updates, log=lambda line: print(line, file=sys.stderr, flush=True))
    print(json.dumps(result) if args.json else format_table(result))
    return 0


DESCRIPTION = (
    "Reproduce and sweep the visual communication game of 'Emergent Graphical Conventions in "
    "a Visual Communication Game' (NeurIPS 2022): launch a grid of trials on Ray Tune, run "
    "one trial, inspect a dataset, and analyse the results."
)


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="sketchsweep", description=DESCRIPTION)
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

    # The commands of their own modules, each registering its parser and its handler.
    datacmd.add_parsers(sub)
    analyze.add_parser(sub)
    compare.add_parser(sub)
    benchcmd.add_parser(sub)
    evalcmd.add_parser(sub)
    describe(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default sys.argv) and run its command; returns the exit code, 2 on a
    UserError (bad arguments too), printed as ``error: <one line>``."""
    return exit_code(lambda: _dispatch(build_parser().parse_args(argv)))


def _dispatch(args: argparse.Namespace) -> int | None:
    return args.func(args)
