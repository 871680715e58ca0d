"""Every config field has a domain beside its declaration, and one validator refuses a value
outside it in one line, naming the field: make_config, a grid's overrides, ``trial --set``
and ``launch --dry-run`` alike, before anything is written."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any, get_args

import pytest
import yaml

from sketchsweep.cli import main
from trainables import config
from trainables.config import ConfigError, Kind, OneOf, Range, field_names, make_config

ROOT = Path(__file__).parents[2]
FLAT = field_names()


def outside(name: str) -> list[Any]:
    """Values just outside the domain of ``name`` (none for a free string)."""
    d = config.domain(name)
    if isinstance(d, OneOf):
        return [f"not-a-{name}", ""]
    if isinstance(d, Kind):
        return ["maybe"] if d.type is bool else []
    out: list[Any] = [] if d.integer else [math.nan, math.inf, -math.inf]
    for bound, is_open, away in ((d.lo, d.lo_open, -1), (d.hi, d.hi_open, 1)):
        if bound is None:
            continue
        if d.integer:
            out.append(int(bound) + away)
        else:
            out.append(float(bound) if is_open else math.nextafter(bound, away * math.inf))
    return out


def inside(name: str) -> list[Any]:
    """The values at the very ends of the domain of ``name`` (its bounds, or the nearest)."""
    d = config.domain(name)
    if not isinstance(d, Range):
        return []
    out = []
    for bound, is_open, into in ((d.lo, d.lo_open, 1), (d.hi, d.hi_open, -1)):
        if bound is None:
            continue
        if d.integer:
            out.append(int(bound) + (into if is_open else 0))
        else:
            out.append(math.nextafter(bound, into * math.inf) if is_open else float(bound))
    return out


OUTSIDE = [(n, v) for n in FLAT for v in outside(n)]
INSIDE = [(n, v) for n in FLAT for v in inside(n)]


def test_every_flat_field_declares_its_domain():
    missing = []
    for name in FLAT:
        try:
            config.domain(name)
        except KeyError:
            missing.append(name)
    assert not missing, f"fields without a domain: {missing}"


@pytest.mark.parametrize("name", FLAT)
def test_the_domain_fits_the_field_type(name):
    typ, d = config.field_type(name), config.domain(name)
    if isinstance(d, Range):
        assert typ in (int, float) and d.integer == (typ is int), (name, d)
    elif isinstance(d, OneOf):
        assert typ is str and list(d.options), (name, d)
    else:
        assert d.type is typ, (name, d)
    defaults = make_config("paper").to_flat()
    assert d.admits(defaults[name]), (name, defaults[name])


@pytest.mark.parametrize("name,value", OUTSIDE, ids=[f"{n}={v!r}" for n, v in OUTSIDE])
def test_a_value_just_outside_the_domain_is_refused_in_one_line(name, value):
    with pytest.raises(ConfigError) as err:
        make_config("quick", **{name: value})
    message = str(err.value)
    assert message.startswith(f"{name}: ") and "\n" not in message, message


@pytest.mark.parametrize("name,value", INSIDE, ids=[f"{n}={v!r}" for n, v in INSIDE])
def test_the_ends_of_the_domain_are_accepted(name, value):
    assert make_config("quick", **{name: value}).to_flat()[name] == value


@pytest.mark.parametrize(
    "over,message",
    [
        ({"decay_every": 0}, "decay_every: 0 is outside its domain: an integer >= 1"),
        ({"receiver_decay": "0"}, "receiver_decay: 0.0 is outside its domain: a number in (0, 1]"),
        ({"gamma": 1.5}, "gamma: 1.5 is outside its domain: a number in (0, 1]"),
        ({"lr": "nan"}, "lr: nan is outside its domain: a finite number > 0"),
        ({"wait_bias": "inf"}, "wait_bias: inf is outside its domain: a finite number"),
        ({"feature_dropout": 1}, "feature_dropout: 1.0 is outside its domain: a number in [0, 1)"),
        (
            {"backbone": "vgg61"},
            "backbone: 'vgg61' is not allowed: use one of efficientnet_lite0, "
            "efficientnet_lite1, efficientnet_lite2, vgg16",
        ),
        ({"sender_norm": "layer"}, "sender_norm: 'layer' is not allowed: use one of batch, group"),
    ],
)
def test_the_message_names_the_field_the_value_and_the_domain(over, message):
    with pytest.raises(ConfigError) as err:
        make_config("quick", **over)
    assert str(err.value) == message


def test_validate_refuses_what_bypasses_make_config():
    cfg = make_config("quick")
    for bad, name in (
        (replace(cfg, data=replace(cfg.data, dataset=3)), "dataset"),
        (replace(cfg, backbone_bf16=1), "backbone_bf16"),
        (replace(cfg, optim=replace(cfg.optim, iterations=10.0)), "iterations"),
        (replace(cfg, optim=replace(cfg.optim, batch_size=True)), "batch_size"),
    ):
        with pytest.raises(ConfigError, match=f"^{name}: "):
            config.validate(bad)


def test_a_row_added_to_the_setting_table_is_a_setting(monkeypatch):
    monkeypatch.setitem(config.SETTING_TABLE, "new-setting", config.SETTING_TABLE["complete"])
    assert make_config("quick", setting="new-setting").game.setting == "new-setting"


def test_a_choice_is_its_literal_type():
    """A choice field's values are its annotation's, and the code that builds each reads them
    from there: a backbone, an input mode, a sketch method."""
    from trainables import backbones

    assert config.domain("backbone").options == get_args(config.BackboneName)
    assert tuple(backbones.BACKBONES) == get_args(config.BackboneName)
    assert backbones.INPUTS == get_args(config.BackboneInput)
    assert config.domain("sketch").options == get_args(config.SketchMethod)
    assert config.field_type("device") is str
    assert config.coerce("sender_norm", "group") == "group"


# ------------------------------------------------------------------ the command line


TRIAL = ["trial", "--setting", "complete", "--seed", "0", "--gamma", "0.85"]


@pytest.mark.parametrize(
    "item,message",
    [
        ("decay_every=0", "decay_every: 0 is outside its domain: an integer >= 1"),
        ("receiver_decay=0.0", "receiver_decay: 0.0 is outside its domain: a number in (0, 1]"),
        ("sender_decay=1.5", "sender_decay: 1.5 is outside its domain: a number in (0, 1]"),
        ("pretrain_lr=inf", "pretrain_lr: inf is outside its domain: a finite number > 0"),
        ("device=tpu", "device: 'tpu' is not allowed: use one of auto, cpu, cuda"),
    ],
)
def test_trial_set_outside_the_domain_exits_2_in_one_line(tmp_path, capsys, item, message):
    out = tmp_path / "out"
    assert main([*TRIAL, "--out", str(out), "--set", item]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {message}\n", err
    assert not out.exists()


def write_grid(tmp_path: Path, overrides: dict[str, Any]) -> Path:
    path = tmp_path / "grid.yaml"
    grid = {
        "name": "g",
        "storage": str(tmp_path / "results"),
        "settings": ["complete"],
        "seeds": [0],
        "overrides": overrides,
    }
    path.write_text(yaml.safe_dump(grid))
    return path


@pytest.mark.parametrize("dry_run", [["--dry-run"], []])
def test_launch_refuses_a_grid_override_outside_the_domain(tmp_path, capsys, dry_run):
    path = write_grid(tmp_path, {"receiver_decay": 0.0})
    assert main(["launch", str(path), *dry_run]) == 2
    err = capsys.readouterr().err
    want = "overrides: receiver_decay: 0.0 is outside its domain: a number in (0, 1]"
    assert err == f"error: {path}: {want}\n", err
    assert not (tmp_path / "results").exists()


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sketchsweep", *argv], cwd=ROOT, capture_output=True, text=True
    )


def test_the_command_exits_2_with_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    trial = run_cli(*TRIAL, "--out", str(out), "--set", "decay_every=0")
    assert trial.returncode == 2, trial.stderr
    assert trial.stderr == "error: decay_every: 0 is outside its domain: an integer >= 1\n"
    assert not out.exists()

    path = write_grid(tmp_path, {"receiver_decay": 0.0})
    launch = run_cli("launch", str(path), "--dry-run")
    assert launch.returncode == 2, launch.stderr
    assert launch.stderr.count("\n") == 1 and "receiver_decay: 0.0" in launch.stderr
    assert launch.stdout == "" and not (tmp_path / "results").exists()
