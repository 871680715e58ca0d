"""``sketchsweep bench``: the command line of the bench; what it measures and how is
``trainables.bench`` (docs/benchmarks.md).

torch is imported inside the functions: ``sketchsweep --help`` registers this parser and must
stay fast.
"""

from __future__ import annotations

import argparse
import json

from sketchsweep.cliargs import int_list, merge_sets, parse_sets, trial_config
from trainables.bench import SCALE_BATCHES, SCALE_CANVASES, bench, format_report
from trainables.bench.measure import read_state, state_config
from trainables.errors import UserError


def add_parser(subparsers) -> None:
    q = subparsers.add_parser(
        "bench", help="time a training iteration, its split, and a straightforward version"
    )
    q.add_argument(
        "--device",
        choices=("auto", "cpu", "cuda"),
        default="auto",
        help="device (default: cuda if present)",
    )
    q.add_argument("--preset", default="quick", help="config preset (default quick)")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.add_argument("--repeats", type=int, help="timed repeats (default 3 on CPU, 10 on CUDA)")
    q.add_argument("--threads", type=int, help="torch CPU threads (default 1)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="any config field")
    q.add_argument(
        "--state",
        metavar="DIR_OR_FILE",
        help="time the iteration of this checkpoint (a state_*.pt, a trial's checkpoint folder "
        "or a one-trial experiment) beside the fresh pair; its config replaces --preset's",
    )
    q.add_argument(
        "--scale-batches",
        default=SCALE_BATCHES,
        help=f"batch sizes of the scaling table (default {SCALE_BATCHES}; '' = none)",
    )
    q.add_argument(
        "--scale-canvases",
        default=SCALE_CANVASES,
        help=f"canvas sizes of the scaling table (default {SCALE_CANVASES})",
    )
    q.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch  # lazy: torch, kept off --help

    sets = merge_sets(parse_sets(args.set), threads=args.threads)
    sets.setdefault("threads", 1)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device is visible here; use --device cpu")
    sets.setdefault(
        "device",
        "cuda"
        if args.device == "auto" and torch.cuda.is_available()
        else ("cpu" if args.device == "auto" else args.device),
    )
    state = None
    if args.state:
        state = read_state(args.state)
        cfg = state_config(state, **{k: sets[k] for k in ("threads", "device")})
        if set(sets) - {"threads", "device"}:
            raise UserError("--state takes its config from the checkpoint: drop --set")
    else:
        cfg = trial_config(args.preset, sets)
    repeats = args.repeats or (10 if cfg.device == "cuda" else 3)
    if repeats < 1:
        raise UserError(f"--repeats {repeats}: use at least 1")
    batches = int_list(args.scale_batches, "--scale-batches")
    canvases = int_list(args.scale_canvases, "--scale-canvases")
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        result = bench(cfg, args.preset, repeats, batches, canvases, state=state)
    finally:
        torch.set_num_threads(threads)  # main() runs in-process (tests)
    print(json.dumps(result) if args.json else format_report(result), flush=True)
    return 0
