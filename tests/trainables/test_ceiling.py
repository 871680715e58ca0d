import json

import pytest
from toydata import toy_overrides

from sketchsweep.cli import main
from trainables.ceiling import ceiling, format_table
from trainables.config import make_config
from trainables.data import load_dataset, test_games


def test_ceiling_gives_every_k_and_budget_as_fractions_of_the_test_games(toy_dataset):
    cfg = make_config("quick", **toy_overrides(toy_dataset, max_steps=3, batch_size=8))
    lines = []
    out = ceiling(cfg, [2, 6], log=lines.append)
    assert out["k"] == [1, 2, 3] and out["updates"] == [2, 6]
    # never silent: a line once the canvases are drawn, then one per k with its last number
    assert len(lines) == 4 and "over 3 steps" in lines[0]
    assert [line.split(":")[0] for line in lines[1:]] == ["k = 1 of 3", "k = 2 of 3", "k = 3 of 3"]
    assert all(f"seen {out['acc']['seen'][i][-1]:.3f} after 6 updates" in lines[i + 1]
               for i in range(3))  # fmt: skip
    ds = load_dataset(cfg.data, size=cfg.renderer.canvas_size)
    for split in ("seen", "unseen_instance"):
        n = len(test_games(ds, split)["target"])
        rows = out["acc"][split]
        assert len(rows) == 3 and all(len(r) == 2 for r in rows)
        for r in rows:
            for v in r:
                assert 0 <= v <= 1 and abs(v * n - round(v * n)) < 1e-6  # hits / games
    table = format_table(out)
    assert table.count("\n| ") == 3 and "seen @6" in table


def test_ceiling_command_refuses_bad_budgets(capsys):
    assert main(["ceiling", "--updates", "a,b"]) == 2
    assert "--updates" in capsys.readouterr().err
    assert main(["ceiling", "--updates", "0"]) == 2


@pytest.mark.slow
def test_ceiling_command_prints_json(toy_dataset, capsys):
    sets = [a for k, v in toy_overrides(toy_dataset, max_steps=2, batch_size=8).items()
            for a in ("--set", f"{k}={v}")]
    assert main(["ceiling", "--updates", "3", "--json", *sets]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)  # stdout holds the JSON alone; the progress goes to stderr
    assert out["k"] == [1, 2] and "k = 2 of 2" in cap.err
