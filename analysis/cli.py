"""``sketchsweep analyze EXPERIMENT_DIR``: every figure and table of an experiment, with a report."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from trainables.errors import CommandParser, exit_code


def _configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument(
        "experiment",
        metavar="EXPERIMENT_DIR",
        help="a sweep's or a trial's results folder, or its URI (s3://bucket/prefix/NAME)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="local output folder (default EXPERIMENT_DIR/analysis; ./NAME-analysis for a URI)",
    )
    p.add_argument(
        "--setting",
        default=None,
        help="setting of the k-step plot (default complete if present, else the first)",
    )
    p.add_argument(
        "--at",
        type=int,
        default=None,
        metavar="ITERATION",
        help="evaluation point of Table 1 and the conventions (default each trial's last)",
    )
    p.add_argument(
        "--evaluations",
        default=None,
        metavar="DIR",
        help="where `sketchsweep evaluate` wrote (default EXPERIMENT_DIR-evaluate and "
        "EXPERIMENT_DIR itself)",
    )
    p.add_argument(
        "--conventions",
        choices=("ours", "reference", "both"),
        default="ours",
        help="the symbolicity and semanticity measure: ours, the reference's, or both "
        "(docs/fidelity.md says how they differ)",
    )
    return p


def run(args: argparse.Namespace, **hooks: Any) -> int:
    """Write the analysis; raises UserError for a bad folder or setting (the CLI exits 2)."""
    from analysis.report import write_report  # lazy: matplotlib, kept off --help

    measures = ("ours", "reference") if args.conventions == "both" else (args.conventions,)
    path = write_report(
        args.experiment,
        out=args.out,
        setting=args.setting,
        at=args.at,
        measures=measures,
        evaluations=args.evaluations,
        **hooks,
    )
    page = path.with_name("report.html")
    print(f"wrote {path}" + (f" and {page}" if page.exists() else ""))
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``analyze`` on a ``parser.add_subparsers()`` object; sets ``func=run``."""
    p = subparsers.add_parser(
        "analyze", help="figures, tables and a report.md of an experiment", description=__doc__
    )
    _configure(p).set_defaults(func=run)
    return p


def main(argv: Sequence[str] | None = None, **hooks: Any) -> int:
    """Standalone entry (``python -m analysis EXPERIMENT_DIR ...``; a leading ``analyze`` is
    accepted), ending as ``sketchsweep analyze`` does (``trainables.errors.exit_code``).
    ``hooks``: features_fn, vectors_fn, images_fn of ``write_report`` (tests)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["analyze"]:
        argv = argv[1:]
    parser = _configure(CommandParser(prog="sketchsweep analyze", description=__doc__))
    return exit_code(lambda: run(parser.parse_args(argv), **hooks))
