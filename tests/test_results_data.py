"""docs/results.md's headline tables are rebuilt from the committed Parquet
(docs/results/data/<experiment>/): each experiment's table, as ``analysis.headline`` makes
it, stands in the page verbatim, and each folder says which command and commit made it."""

from __future__ import annotations

from pathlib import Path

import pytest

from analysis.headline import headline, targets, to_markdown

DOCS = Path(__file__).resolve().parents[1] / "docs"
DATA = DOCS / "results" / "data"
PAGE = (DOCS / "results.md").read_text()
CONTRAST = "receiver-decay"
"""The five-seed contrast under the quick preset as it is: the receiver-decay lever's ten
trials, whose one row (``receiver_decay: 0.99``) the preset took; ``contrast`` holds the
previous preset's (0.95), reported in docs/experiments/receiver-decay.md."""
TABLE1 = "table1"
"""Table 1's other settings (max-step, sender-fixed, retrieve, cumulative, and gamma 0.95) under
the quick preset, run in parts beside the contrast's complete and one-step."""
HEADLINE = {CONTRAST, "quick", TABLE1}
"""The experiments whose tables stand in docs/results.md; any other (a lever's runs) stands in
the docs/experiments/ page that reports it."""
EXPERIMENT_PAGES = {p.name: p.read_text() for p in sorted((DOCS / "experiments").glob("*.md"))}
EXPERIMENTS = sorted(p for p in DATA.iterdir() if (p / "evals").is_dir()) if DATA.is_dir() else []


def test_there_is_committed_data():
    assert EXPERIMENTS, "docs/results/data/ holds no experiment"


@pytest.mark.parametrize("folder", EXPERIMENTS, ids=[p.name for p in EXPERIMENTS])
def test_headline_table_is_rebuilt_from_the_parquet(folder):
    table = headline(folder)
    md, line = to_markdown(table), targets(table)
    if folder.name in HEADLINE:
        pages = {"results.md": PAGE}
    else:
        pages = {n: t for n, t in EXPERIMENT_PAGES.items() if f"data/{folder.name}/" in t}
    where = ", ".join(pages) or f"no page (none of docs/experiments/ links data/{folder.name}/)"
    assert any(md in t for t in pages.values()), f"{where} lacks {folder.name}'s table:\n{md}"
    assert any(line in t for t in pages.values()), f"{where} lacks its targets line:\n{line}"


@pytest.mark.parametrize("folder", EXPERIMENTS, ids=[p.name for p in EXPERIMENTS])
def test_each_run_names_its_command_and_commit(folder):
    runs = (folder / "RUNS.md").read_text()
    for trial in headline(folder)["trial"]:
        line = next((x for x in runs.splitlines() if f"`{trial}`" in x), None)
        assert line and "python -m sketchsweep" in line and "commit" in line, trial


@pytest.mark.parametrize("name", [n for n in (CONTRAST, TABLE1) if (DATA / n).is_dir()])
def test_table1_row_is_rebuilt_from_the_parquet(name):
    """Each setting's "ours" cells of the page's Table 1, from the five-seed contrast and the
    other settings' trials: mean ± SD over seeds in % (– for one seed), steps in brackets,
    seen, unseen instance and unseen class, as ``analysis.tables.table1`` makes them."""
    from analysis.load import load
    from analysis.tables import cell, table1

    t = table1(load(DATA / name).evals)
    for label, rows in t.groupby("label", sort=False):
        by = rows.set_index("split")
        cells = " | ".join(
            cell(by.loc[s, "acc_mean"], by.loc[s, "acc_sd"], by.loc[s, "steps_mean"])
            for s in ("seen", "unseen_instance", "unseen_class")
        )
        assert f"| {cells} |" in PAGE, f"docs/results.md's Table 1 lacks {label}: {cells}"


def test_crossplay_table_is_rebuilt_from_the_parquet():
    """The page's complete cross-play matrix and its two means, from the contrast's crossplay/."""
    import numpy as np
    import pandas as pd

    parts = sorted((DATA / CONTRAST / "crossplay").glob("*.parquet"))
    d = pd.concat([pd.read_parquet(f) for f in parts])
    for setting in ("complete", "one-step"):
        g = d[(d["sender_setting"] == setting) & (d["split"] == "seen")]
        m = g.pivot_table(index="sender_seed", columns="receiver_seed", values="acc")
        a = 100 * m.to_numpy()
        off = a[~np.eye(len(a), dtype=bool)]
        assert f"{np.diag(a).mean():.1f} %" in PAGE and f"{off.mean():.1f} %" in PAGE, setting
        if setting == "complete":
            for seed, row in zip(m.index, a):
                cells = " | ".join(
                    f"**{v:.1f}**" if s == seed else f"{v:.1f}" for s, v in zip(m.columns, row)
                )
                assert f"| seed {seed} | {cells} |" in PAGE, (seed, cells)


def test_newcomer_tables_are_rebuilt_from_the_parquet():
    """The page's new-participant tables (complete's and one-step's), from the contrast's newcomer/
    as ``analysis.newcomer`` writes them into report.md."""
    import pandas as pd

    from analysis import newcomer

    parts = sorted((DATA / CONTRAST / "newcomer").glob("*.parquet"))
    assert len(parts) == 10, "one part per contrast trial"
    md = newcomer.to_markdown(newcomer.table(pd.concat([pd.read_parquet(f) for f in parts])))
    head = f"_{newcomer.HEAD}_\n\n"
    assert md.startswith(head) and md.count("\n**") == 2  # complete's and one-step's
    body = md[len(head):].strip()  # the page says what the table is in its own words
    assert body in PAGE, f"docs/results.md lacks the newcomer tables:\n{body}"


CONVENTIONS = DOCS / "results" / CONTRAST


def test_convention_table_is_rebuilt_from_the_analysis():
    """The page's convention table (our columns) from the symbolicity.csv and semanticity.csv
    that `analyze --conventions both` wrote over the committed Parquet and sketches."""
    import pandas as pd

    from analysis.headline import convention_rows

    rows = convention_rows(*(pd.read_csv(CONVENTIONS / f"{m}.csv")
                             for m in ("symbolicity", "semanticity")))
    assert len(rows) == 3
    for row in rows:
        assert row in PAGE, f"docs/results.md's convention table lacks: {row}"


@pytest.mark.slow
def test_convention_metrics_are_rebuilt_from_the_committed_sketches(monkeypatch):
    """symbolicity.csv and semanticity.csv, recomputed from the final canvases committed in
    the contrast's sketches/ through each trial's frozen backbone: both of our measures and the
    reference's semanticity (about 20 s of CPU). The reference's symbolicity, a softmax layer
    trained for 701 epochs per trial and seed (about 3.5 min of CPU), is left to `analyze`:
    here it gives NaN and is not compared."""
    import math

    import numpy as np
    import pandas as pd

    from analysis import conventions
    from analysis.load import load

    _, semanticity_reference = conventions.MEASURES["reference"]
    monkeypatch.setitem(conventions.MEASURES, "reference",
                        (lambda *a, **k: math.nan, semanticity_reference))
    per_trial = conventions.convention_per_trial(load(DATA / CONTRAST),
                                                 measures=("ours", "reference"))
    made = conventions.convention_metrics(per_trial)
    for table, name in zip(made, ("symbolicity", "semanticity")):
        kept = pd.read_csv(CONVENTIONS / f"{name}.csv")
        if name == "symbolicity":
            table, kept = (t[t["measure"] == "ours"] for t in (table, kept))
        assert list(table["setting"]) == list(kept["setting"]), name
        assert list(table["n_seeds"]) == list(kept["n_seeds"]), name
        np.testing.assert_allclose(table["mean"], kept["mean"], atol=1e-6, err_msg=name)
        np.testing.assert_allclose(table["sd"], kept["sd"], atol=1e-6, err_msg=name)
