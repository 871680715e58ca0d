"""``sketchsweep evaluate``: the command line of sketchsweep.evaluate (play trained pairs from
their checkpoints: on any dataset, with each other, and to a newcomer).

torch is imported inside the functions: ``sketchsweep --help`` registers this parser and must
stay fast.
"""

from __future__ import annotations

import argparse

from sketchsweep import evaluate as ev
from sketchsweep.cliargs import budgets, parse_sets
from sketchsweep.evaluate import CROSS_MODES
from trainables.errors import UserError

HELP = "play trained pairs from their checkpoints: on any dataset, with each other, to a newcomer"
DESCRIPTION = (
    "Play trained pairs again from their checkpoints, greedy: on the fixed test games of their "
    "own dataset or of another (--dataset), one trial's sender with another's receiver "
    "(--cross), or a fresh receiver learning a sender's canvases (--newcomer). It writes beside "
    "the experiment (EXPERIMENT_DIR-evaluate), never into it."
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    q = subparsers.add_parser("evaluate", help=HELP, description=DESCRIPTION)
    q.add_argument(
        "experiment", metavar="EXPERIMENT_DIR", help="a sweep's or trial's folder, or its URI"
    )
    q.add_argument("--trial", action="append", metavar="T", help="this trial only (repeatable)")
    q.add_argument(
        "--at",
        type=int,
        metavar="ITERATION",
        help="the checkpoint at this iteration (default each trial's newest); one that is kept",
    )
    q.add_argument(
        "--dataset",
        metavar="PATH|URI",
        help="play the fixed test games of this dataset, in any layout (default the trials' own)",
    )
    q.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="a data field for --dataset's split, e.g. train_classes=5",
    )
    q.add_argument(
        "--out",
        metavar="DIR",
        help="where to write (default EXPERIMENT_DIR-evaluate, beside it; a folder or a URI)",
    )
    q.add_argument(
        "--cross",
        nargs="?",
        const="within",
        choices=CROSS_MODES,
        help="cross-play instead: each sender with each receiver of the same setting and "
        "gamma (within, the default) or of any trial (all)",
    )
    q.add_argument(
        "--newcomer",
        action="store_true",
        help="a fresh receiver learns each sender's canvases by cross-entropy instead, beside "
        "the pretrained sender's",
    )
    q.add_argument(
        "--updates",
        default=None,
        help="--newcomer's budgets of updates (default 30,100,300,1500)",
    )
    q.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    q.set_defaults(func=run)
    return q


def run(args: argparse.Namespace) -> int:
    import torch  # lazy: torch, kept off --help

    if (args.cross or args.newcomer) and (args.dataset or args.set):
        raise UserError("--cross and --newcomer play on the trials' own data: drop --dataset")
    if args.updates is not None and not args.newcomer:
        raise UserError("--updates is the budgets of --newcomer: give --newcomer too")
    if args.threads < 1:
        raise UserError(f"--threads {args.threads}: use at least 1")
    updates = None if args.updates is None else budgets(args.updates)
    before = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    common = {"trials": args.trial, "at": args.at, "out": args.out}
    try:
        if args.cross:
            ev.cross(args.experiment, mode=args.cross, **common)
        if args.newcomer:
            ev.newcomers(args.experiment, updates=updates, **common)
        if not (args.cross or args.newcomer):
            sets = parse_sets(args.set)
            ev.evaluate(args.experiment, dataset=args.dataset, sets=sets, **common)
    finally:
        torch.set_num_threads(before)  # main() runs in-process (tests)
    return 0
