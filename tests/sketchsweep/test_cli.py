"""The command line: help, argument errors, and the Ray-free ``trial`` command end to end."""

from __future__ import annotations

import argparse
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from sketchsweep_fakes import TINY, eta_fits

from analysis import cli as analysis_cli
from sketchsweep.cli import main
from sketchsweep.cliargs import parse_sets
from trainables.config import SETTINGS, unknown_fields
from trainables.errors import UserError
from trainables.results.storage import read_parts

ROOT = Path(__file__).parents[2]


def test_help_lists_every_command_and_is_fast():
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "sketchsweep", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    for cmd in ("launch", "trial", "pretrain-sender", "data", "analyze", "bench"):
        assert f"    {cmd}" in out.stdout
    imported = out.stderr
    assert " ray" not in imported and " torch" not in imported  # heavy imports stay lazy


def test_every_help_has_its_whole_description():
    """The description under each ``--help``'s usage is whole: sentences that end, not the
    first line of a docstring cut mid-sentence."""
    from sketchsweep.cli import build_parser

    def parsers(p, name="sketchsweep"):
        yield name, p
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub_name, sub in action.choices.items():
                    yield from parsers(sub, f"{name} {sub_name}")

    seen = dict(parsers(build_parser()))
    assert {"sketchsweep launch", "sketchsweep trial", "sketchsweep data sheet"} <= set(seen)
    for name, p in seen.items():
        text = " ".join((p.description or "").split())
        assert text and text[-1] in ".)", (name, text)
        assert " ".join(p.format_help().split()).count(text[-40:]) == 1, name  # shown whole
    top = " ".join(seen["sketchsweep"].format_help().split())
    assert "and analyse the results." in top


def test_parse_sets():
    assert parse_sets(["a=1", "b = x=y"]) == {"a": "1", "b": "x=y"}
    with pytest.raises(UserError, match="use key=value"):
        parse_sets(["batch_size"])
    with pytest.raises(UserError, match="given twice"):
        parse_sets(["a=1", "a=2"])


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--setting", "compleat"], "setting: 'compleat' is not allowed: use one of complete,"),
        (["--set", "batchsize=3"], "unknown config field 'batchsize' (did you mean 'batch_size'?)"),
        (["--set", "batch_size=lots"], "batch_size: 'lots' is not an integer"),
        (["--set", "seed=3"], "--set seed=... and --seed both given"),
        (["--gamma", "1.5"], "gamma: 1.5 is outside its domain: a number in (0, 1]"),
        (["--iterations", "0"], "iterations: 0 is outside its domain: an integer >= 1"),
        (["--dataset", "/no/such/folder"], "dataset /no/such/folder does not exist"),
        (["--dataset", "nosuch://b/ds"], "dataset nosuch://b/ds is not readable: Unrecognized"),
        (["--dataset", "FILE"], "is a file, not a folder: set dataset to the folder"),
        (["--seed", "-3"], "seed: -3 is outside its domain: an integer >= 0"),
        (
            ["--seed", "x"],
            "sketchsweep trial: argument --seed: invalid int value: 'x': see "
            "sketchsweep trial --help",
        ),
        (["--set", "dataset="], "dataset is empty: set it to a folder, a URI or emoji40"),
    ],
)
def test_trial_argument_errors(tmp_path, capsys, argv, message):
    base = {"--setting": "complete", "--seed": "0", "--gamma": "0.85"}
    args = ["trial", "--out", str(tmp_path / "out")]
    if "FILE" in argv:  # a dataset path that is a file
        (tmp_path / "images.zip").write_bytes(b"")
        argv = [str(tmp_path / "images.zip") if a == "FILE" else a for a in argv]
    for k, v in base.items():
        if k not in argv:
            args += [k, v]
    assert main(args + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()


TRIAL = ["trial", "--setting", "complete", "--seed", "0", "--gamma", "0.85"]


def _same_line_commands(tmp_path: Path, kind: str) -> tuple[list[list[str]], str]:
    """Every command that takes the bad value of ``kind``, each given it its own way (an
    option, ``--set``, a grid's key), and the one line they all refuse it with."""
    out = ["--out", str(tmp_path / "out")]

    def grid(**keys) -> list[list[str]]:  # a launch and its dry run
        path = tmp_path / "grid.yaml"
        path.write_text(yaml.safe_dump({"name": "g", "storage": str(tmp_path / "r"),
                                        "settings": ["complete"], "seeds": [0], **keys}))  # fmt: skip
        return [["launch", str(path)], ["launch", str(path), "--dry-run"]]

    def sets(value: str) -> list[list[str]]:  # the commands whose --set takes any field
        return [[*TRIAL, "--set", value, *out], ["pretrain-sender", "--set", value],
                ["ceiling", "--set", value], ["bench", "--set", value]]  # fmt: skip

    if kind == "negative seed":
        trial = [*TRIAL[:3], "--seed", "-3", "--gamma", "0.85", *out]
        commands = [trial, *sets("seed=-3")[1:], *grid(seeds=[-3])]
        return commands, "seed: -3 is outside its domain: an integer >= 0"
    if kind == "gamma outside (0, 1]":
        trial = [*TRIAL[:5], "--gamma", "1.5", *out]
        commands = [trial, *sets("gamma=1.5")[1:], *grid(gammas=[1.5])]
        return commands, "gamma: 1.5 is outside its domain: a number in (0, 1]"
    if kind == "unknown setting":
        trial = ["trial", "--setting", "compleat", *TRIAL[3:], *out]
        commands = [trial, *sets("setting=compleat")[1:], *grid(settings=["compleat"])]
        return commands, "setting: 'compleat' is not allowed: use one of " + ", ".join(SETTINGS)
    if kind == "unknown key with a did-you-mean":
        data = ["--set", "train_clases=5"]
        commands = [*sets("train_clases=5"), ["data", "info", *data],
                    ["data", "sheet", *data, "--out", str(tmp_path / "s.png")],
                    ["evaluate", str(tmp_path / "nowhere"), "--dataset", "emoji40", *data],
                    *grid(overrides={"train_clases": 5})]  # fmt: skip
        return commands, unknown_fields(["train_clases"])
    assert kind == "dataset that is a file"
    bad = tmp_path / "images.zip"
    bad.write_bytes(b"")
    data = ["--dataset", str(bad)]
    commands = [[*TRIAL, *data, *out], ["pretrain-sender", *data], ["ceiling", *data],
                ["bench", "--set", f"dataset={bad}"], ["data", "info", *data],
                ["data", "sheet", *data, "--out", str(tmp_path / "s.png")],
                ["evaluate", str(tmp_path / "nowhere"), *data], *grid(dataset=str(bad))]  # fmt: skip
    return commands, (
        f"dataset {bad} is a file, not a folder: set dataset to the folder that holds the "
        "images (or emoji40, the bundled one)"
    )


@pytest.mark.parametrize(
    "kind",
    [
        "negative seed",
        "gamma outside (0, 1]",
        "unknown setting",
        "unknown key with a did-you-mean",
        "dataset that is a file",
    ],
)
def test_every_command_refuses_a_bad_value_with_the_same_line(tmp_path, capsys, kind):
    """trial, pretrain-sender, ceiling, bench, data, evaluate and launch (its dry run too)
    refuse the same bad value with the same line, naming the fix, and exit 2; a grid's line
    names the grid first (and ``overrides:`` for a key there), as every grid error does."""
    commands, line = _same_line_commands(tmp_path, kind)
    grid = tmp_path / "grid.yaml"
    for argv in commands:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        said = err.removeprefix("error: ").removeprefix(f"{grid}: ").removeprefix("overrides: ")
        assert said == line + "\n", (argv, err)
    assert not (tmp_path / "out").exists() and not (tmp_path / "r").exists()


def test_analyze_ends_as_every_command(tmp_path, capsys):
    """``python -m analysis`` (analysis.cli.main) and ``sketchsweep analyze`` print the same
    one line, a bad argument included, and exit 2."""
    for argv in ([str(tmp_path / "missing")], [str(tmp_path), "--at", "last"]):
        assert analysis_cli.main(argv) == 2
        alone = capsys.readouterr().err
        assert main(["analyze", *argv]) == 2
        assert capsys.readouterr().err == alone and alone.startswith("error: "), alone
        assert alone.count("\n") == 1, alone


def test_data_info_of_an_empty_dataset_uri_and_a_wrong_field_is_one_line(tmp_path, capsys):
    """(A dataset on S3 read through its mirror: tests/sketchsweep/test_s3.py.)"""
    (tmp_path / "empty").mkdir()
    for argv, says in (
        (["--dataset", f"file://{tmp_path / 'empty'}"], "holds no files: upload the dataset"),
        (["--set", "batch_size=3"], "--set batch_size: not a data field: use one of sketch,"),
    ):
        assert main(["data", "info", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and says in err, err


def tiny_args(dataset: Path, **over) -> list[str]:
    sets = {**TINY, **over}
    out = ["--dataset", str(dataset)]
    for k, v in sets.items():
        out += ["--set", f"{k}={v}"]
    return out


def test_pretrain_sender_writes_loadable_bytes(tmp_path, toy_dataset, capsys):
    out = tmp_path / "sender.pt"
    assert main(["pretrain-sender", "--out", str(out), *tiny_args(toy_dataset)]) == 0
    state = torch.load(io.BytesIO(out.read_bytes()), weights_only=True)
    assert state and all(isinstance(v, torch.Tensor) for v in state.values())
    assert "written to" in capsys.readouterr().out


@pytest.mark.slow
def test_trial_runs_resumes_and_refuses_another_config(tmp_path, toy_dataset, capsys):
    out = tmp_path / "exp"
    argv = [
        "trial",
        "--setting",
        "one-step",
        "--seed",
        "1",
        "--gamma",
        "0.9",
        "--out",
        str(out),
        *tiny_args(toy_dataset),
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "one-step_s1_g0.9 2/6" in printed and "one-step_s1_g0.9 6/6" in printed
    m = re.search(r"one-step_s1_g0\.9 2/6 .*\(([\d.]+) it/s, ETA (?:(\d+)m)?(\d+)s\)", printed)
    eta = 60 * int(m[2] or 0) + int(m[3])
    assert eta_fits(eta, 4, m[1]), printed  # 4 iterations left
    assert re.search(r"one-step_s1_g0\.9 6/6 .*, ETA 0s\)", printed), printed
    m = read_parts(str(out)).to_pandas()
    assert m["iteration"].tolist() == [1, 2, 3, 4, 5, 6]
    assert m["val_acc"].notna().tolist() == [False, True, False, True, False, True]
    ev = read_parts(str(out), "evals").to_pandas()
    assert sorted(set(ev["iteration"])) == [0, 3, 6] and len(ev) == 9
    assert sorted(os.listdir(out / "sketches" / "one-step_s1_g0.9")) == [
        "iter_0.npz",
        "iter_3.npz",
        "iter_6.npz",
    ]

    # Finished: a rerun resumes at 6 and writes no part.
    parts = sorted(os.listdir(out / "metrics"))
    assert main(argv) == 0
    assert "resuming" in capsys.readouterr().out
    assert sorted(os.listdir(out / "metrics")) == parts

    # The newest checkpoint damaged: resume from iteration 4, redo 5..6, rows stay unique.
    ckpts = sorted((out / "checkpoints" / "one-step_s1_g0.9").iterdir())
    ckpts[-1].write_bytes(ckpts[-1].read_bytes()[:100])
    with pytest.warns(UserWarning, match="damaged checkpoint"):
        assert main(argv) == 0
    assert "one-step_s1_g0.9 6/6" in capsys.readouterr().out
    m = read_parts(str(out)).to_pandas()
    assert m["iteration"].tolist() == [1, 2, 3, 4, 5, 6]

    bad = [*argv, "--set", "lr=0.1"]
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert "with another config (lr: 0.0003 -> 0.1)" in err, err
