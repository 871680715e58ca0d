"""Grid files: what a valid one becomes, and the one-line error of every bad input."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml
from sketchsweep_fakes import TINY

from sketchsweep.cli import main
from sketchsweep.grid import ALLOWED, diff, load, parse, sender_name
from trainables.config import SETTINGS, make_config


def test_valid_grid_becomes_trials(write_grid, tmp_path):
    path = write_grid(
        settings=["complete", "one-step"],
        seeds=[0, 1],
        gammas=[0.85, 0.95],
        resources={"cpu": 2, "gpu": 0.5},
    )
    grid = load(str(path))
    trials = grid.trials()
    assert len(trials) == 2 * 2 * 2
    names = [f"{c.game.setting}_s{c.seed}_g{c.game.gamma:g}" for c in trials]
    assert names[:3] == ["complete_s0_g0.85", "complete_s0_g0.95", "complete_s1_g0.85"]
    assert {c.optim.iterations for c in trials} == {6}
    assert {c.threads for c in trials} == {2}  # threads follow resources.cpu
    assert grid.resources == {"cpu": 2.0, "gpu": 0.5}
    assert grid.max_failures == 1
    assert (grid.name, grid.settings, grid.seeds) == ("g", ("complete", "one-step"), (0, 1))


def test_defaults_and_dataset_path(tmp_path, toy_dataset, monkeypatch):
    monkeypatch.chdir(toy_dataset.parent)
    grid = parse(
        {"name": "n", "settings": ["retrieve"], "seeds": [3], "dataset": toy_dataset.name}, "x.yaml"
    )
    (cfg,) = grid.trials()
    assert (grid.storage, grid.preset, grid.gammas) == ("results", "quick", (0.85,))
    assert cfg.data.dataset == str(toy_dataset)  # relative to the working directory, made absolute
    assert grid.normalised()["dataset"] == toy_dataset.name  # stored as given


def test_normalised_and_diff():
    a = parse({"name": "n", "settings": ["complete"], "seeds": [0, 1], "overrides": {"lr": 3e-4}})
    b = parse(
        {
            "name": "n",
            "settings": ["complete"],
            "seeds": [0, 1, 2],
            "overrides": {"lr": "0.0003", "batch_size": 8},
        }
    )
    assert (
        a.normalised()
        == parse(
            {"name": "n", "settings": ["complete"], "seeds": [0, 1], "overrides": {"lr": "3e-4"}}
        ).normalised()
    )
    assert diff(a.normalised(), b.normalised()) == [
        "overrides.batch_size: (unset) -> 8",
        "seeds: [0, 1] -> [0, 1, 2]",
    ]


def test_examples_are_valid():
    root = Path(__file__).parents[2] / "examples"
    quick, paper, gamma, table1 = (
        load(str(root / f"{n}.yaml")) for n in ("quick", "paper", "gamma", "table1"))
    assert list(quick.settings) == ["complete", "one-step"] and len(quick.trials()) == 2
    # the quick start runs the preset's first 1000 iterations of its schedule
    assert all(c.optim.iterations == 1000 for c in quick.trials())
    assert {k: v for k, v in quick.trials()[0].to_flat().items() if k != "iterations"} == {
        k: v for k, v in make_config("quick").to_flat().items() if k != "iterations"}
    assert table1.settings == SETTINGS and len(table1.trials()) == 6 * 3
    assert len(paper.trials()) == 5 * 5 and paper.resources == {"cpu": 4.0, "gpu": 0.25}
    assert {(c.game.setting, c.game.gamma) for c in gamma.trials()} == {
        ("complete", 0.85),
        ("complete", 0.95),
        ("cumulative", 0.85),
        ("cumulative", 0.95),
    }
    contrast = load(str(root / "contrast.yaml"))
    assert list(contrast.settings) == ["complete", "one-step", "retrieve", "sender-fixed"]
    assert list(contrast.seeds) == [0, 1, 2, 3, 4] and len(contrast.trials()) == 20
    # the contrast runs the quick preset as it is
    want = make_config("quick").to_flat()
    for cfg in contrast.trials():
        assert {k: v for k, v in cfg.to_flat().items() if k not in ("setting", "seed")} == {
            k: v for k, v in want.items() if k not in ("setting", "seed")}


BAD = [
    ({"seedz": [0]}, "unknown key 'seedz' (did you mean 'seeds'?): valid keys are "
     + ", ".join(ALLOWED)),
    ({"name": None}, "missing key(s) name"),
    ({"name": "a/b"}, "name 'a/b' must be a word"),
    ({"settings": ["compleat"]}, "setting: 'compleat' is not allowed: use one of complete,"),
    ({"settings": "complete"}, "settings must be a non-empty list"),
    ({"seeds": []}, "seeds must be a non-empty list, got []"),
    ({"seeds": [0, 1, 0]}, "seeds: 0 is listed twice"),
    ({"seeds": [-1]}, "seed: -1 is outside its domain: an integer >= 0"),
    ({"seeds": ["1"]}, "seed: '1' is outside its domain: an integer >= 0"),
    ({"gammas": ["high"]}, "gamma: 'high' is outside its domain: a number in (0, 1]"),
    ({"gammas": [1.5]}, "gamma: 1.5 is outside its domain: a number in (0, 1]"),
    ({"gammas": [0]}, "gamma: 0 is outside its domain: a number in (0, 1]"),
    ({"gammas": [0.85, 0.8500001]}, "trial names collide"),
    ({"preset": "huge"}, "unknown preset 'huge'"),
    ({"overrides": {"batchsize": 8}},
     "overrides: unknown config field 'batchsize' (did you mean 'batch_size'?): valid fields"),
    ({"overrides": {"batch_size": "big"}}, "overrides: batch_size: 'big' is not an integer"),
    ({"overrides": {"seed": 3}}, "overrides: seed is set by the grid key 'seeds'"),
    ({"overrides": {"iterations": 0}}, "overrides: iterations: 0 is outside its domain"),
    ({"overrides": {"sketch": "pencil"}}, "overrides: sketch: 'pencil' is not allowed: use one of"),
    ({"resources": {"cpu": -1}}, "resources: cpu -1 is negative"),
    ({"resources": {"gpu": "lots"}}, "resources: gpu 'lots' is not a number"),
    ({"resources": {"tpu": 1}}, "resources: unknown key 'tpu': valid keys are cpu, gpu"),
    ({"max_failures": "many"}, "max_failures must be an integer"),
]


SPACE = {"num_samples": 2, "scheduler": "asha", "metric": "val_acc"}
SEARCH_BAD = [
    ({"space": {"lr": {"gaussian": [0, 1]}}},
     "search: space: lr: unknown distribution 'gaussian': use one of choice, uniform, "
     "loguniform, randint, quniform"),
    ({"space": {"sender_lrr": {"uniform": [0.1, 0.2]}}},
     "search: space: unknown config field 'sender_lrr' (did you mean 'sender_lr'?)"),
    ({"space": {"seed": {"choice": [1, 2]}}},
     "search: space: seed is set by the grid key 'seeds' (crossed with every point)"),
    ({"space": {"wait_bias": {"uniform": [0, -4]}}},
     "search: space: wait_bias uniform: bounds in the wrong order (0 >= -4)"),
    ({"space": {"lr": {"loguniform": [0, "1e-3"]}}},
     "search: space: lr loguniform: bounds must be > 0, got 0"),
    ({"space": {"sender_decay": {"loguniform": [0.5, 5]}}},
     "search: space: sender_decay {loguniform: [0.5, 5]} can draw 5: sender_decay: 5.0 is "
     "outside its domain: a number in (0, 1]"),
    ({"space": {"batch_size": {"choice": [4, 16]}}},
     "search: space: batch_size {choice: [4, 16]} can draw 16: batch_size 16 is larger than "
     "the seen split"),
    ({"space": {"batch_size": {"uniform": [2, 6]}}},
     "search: space: batch_size is an integer: use randint, quniform or choice"),
    ({"space": {"strokes_per_step": {"quniform": [1, 3, 1]}}},
     "search: space: strokes_per_step decides the pretrained sender, pretrained before the "
     "trials: draw it with choice or randint"),
    ({"space": {"train_classes": {"choice": [2, 3]}}},
     "search: space: train_classes is a data field, one for the whole grid: set it in overrides"),
    ({"space": {"lr": {"uniform": [0.1, 0.2]}}, "metric": None},
     "search: scheduler asha needs a metric to rank trials by, e.g. metric: val_acc"),
    ({"space": {"lr": {"uniform": [0.1, 0.2]}}, "metric": "val_accuracy"},
     "search: metric 'val_accuracy' is not a metrics column: use one of train_acc"),
    ({"space": {"lr": {"uniform": [0.1, 0.2]}}, "scheduler": "hyperband"},
     "search: unknown scheduler 'hyperband': use one of asha, median, none"),
    ({"space": {"lr": {"uniform": [0.1, 0.2]}}, "algorithm": "bayesopt"},
     "search: unknown algorithm 'bayesopt': use one of random, optuna, hyperopt"),
    ({"space": {"scale_logits": {"choice": [True, False]}}, "num_samples": 3},
     "search: num_samples 3 is more than the 2 points of its space"),
    ({"space": {"lr": {"uniform": [0.1, 0.2]}}, "samples": 3},
     "search: unknown key 'samples' (did you mean 'num_samples'?): valid keys are space,"),
]


@pytest.mark.parametrize("search,message", SEARCH_BAD, ids=[m[8:40] for _, m in SEARCH_BAD])
def test_bad_search_is_one_line_exit_2_and_writes_nothing(
    write_grid, tmp_path, capsys, search, message
):
    over = {k: v for k, v in TINY.items() if k not in search["space"]}
    path = write_grid(overrides=over, search={**SPACE, **search})
    assert main(["launch", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and err.count("\n") == 1, err
    assert message in err, err
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("algorithm", ["optuna", "hyperopt"])
def test_an_algorithm_whose_package_is_missing_names_the_extra(
    write_grid, capsys, monkeypatch, algorithm
):
    monkeypatch.setitem(sys.modules, algorithm, None)  # import fails
    path = write_grid(search={**SPACE, "space": {"lr": {"uniform": [0.1, 0.2]}},
                              "algorithm": algorithm})
    assert main(["launch", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"error: {path}: search: algorithm {algorithm} needs the {algorithm} package: "
        f'pip install -e ".[{algorithm}]" (or pip install {algorithm})\n'
    )


def test_a_space_over_an_override_or_the_search_field_is_refused(write_grid, capsys):
    for keys, message in [
        (dict(overrides={**TINY, "lr": 0.001}, search={**SPACE, "space": {"lr": {"uniform": [0.1, 0.2]}}}),
         "search: space: lr is also in overrides: keep one"),
        (dict(overrides={**TINY, "searched": "lr"}),
         "overrides: searched is set by the grid key 'search', not here"),
    ]:
        assert main(["launch", str(write_grid(**keys)), "--dry-run"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err


def test_a_search_becomes_its_block_and_is_part_of_the_grid():
    grid = parse({"name": "n", "settings": ["complete"], "seeds": [0, 1], "search": {
        "space": {"lr": {"loguniform": ["1e-4", "1e-3"]}, "batch_size": {"quniform": [32, 64, 32]},
                  "scale_logits": {"choice": [True, False]}, "feature_dropout": {"uniform": [0, 1]}},
        "num_samples": 3, "algorithm": "random", "metric": "escape"}})
    s = grid.search
    assert s.searched == "lr,batch_size,scale_logits,feature_dropout"
    assert [d.values() for d in s.space.values()] == [[1e-4, 1e-3], [32, 64], [True, False], [0, 1]]
    assert (s.scheduler, s.mode, s.reduction_factor, s.grace_period) == ("none", "max", 3, None)
    assert grid.normalised()["search"]["space"]["lr"] == {"loguniform": [1e-4, 1e-3]}
    assert len(grid.trials()) == 2  # the crosses: setting x seed x gamma
    without = parse({"name": "n", "settings": ["complete"], "seeds": [0, 1]})
    assert diff(without.normalised(), grid.normalised())[0].startswith("search: (unset) -> ")


def test_a_search_pretrains_one_sender_per_drawn_sender_field():
    """The sender fields of a space (those of config.SenderSpec) give the senders pretrained
    before the trials; a trial gets the one of its drawn sender fields' values."""
    grid = parse({"name": "n", "settings": ["complete"], "seeds": [0], "search": {
        "space": {"lr": {"loguniform": [1e-4, 1e-3]}, "sender_width": {"choice": [8, 16]},
                  "pretrain_seed": {"choice": [1, 2]}}, "num_samples": 2}})
    senders = grid.sender_trials()
    assert sorted((c.sender.sender_width, c.pretrain.pretrain_seed) for c in senders) == [
        (8, 1), (8, 2), (16, 1), (16, 2)]
    assert {c.searched for c in senders} == {"sender_width,pretrain_seed"}
    drawn = make_config("quick", sender_width=16, pretrain_seed=2, lr=3e-4,
                        searched="lr,sender_width,pretrain_seed")
    assert sender_name(drawn) in {c.name for c in senders}


@pytest.mark.parametrize("keys,message", BAD, ids=[m[:30] for _, m in BAD])
def test_bad_grid_is_one_line_exit_2_and_writes_nothing(
    write_grid, tmp_path, capsys, keys, message
):
    path = write_grid(**keys)
    assert main(["launch", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and err.count("\n") == 1, err
    assert message in err
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize(
    "text,message",
    [
        ("name: g\nsettings: [complete\nseeds: [0]\n", ":3: YAML syntax error"),
        ("- complete\n- one-step\n", "a grid file must be a mapping"),
    ],
)
def test_bad_yaml(write_grid, capsys, text, message):
    path = write_grid(text)
    assert main(["launch", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and str(path) in err, err


def test_missing_grid_file(tmp_path, capsys):
    assert main(["launch", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml: no such grid file" in capsys.readouterr().err


def test_grid_yaml_round_trip(write_grid):
    raw = yaml.safe_load(write_grid().read_text())
    assert parse(raw).normalised() == load(str(write_grid())).normalised()


def test_trial_names_are_distinct_and_follow_the_contract():
    from trainables.results.columns import trial_name

    grid = parse({"name": "n", "settings": list(SETTINGS), "seeds": [0, 12], "gammas": [1, 0.95]})
    names = [cfg.name for cfg in grid.trials()]
    assert len(set(names)) == len(names) == len(SETTINGS) * 4
    for cfg in grid.trials():
        assert cfg.name == trial_name(cfg.game.setting, cfg.seed, cfg.game.gamma)
