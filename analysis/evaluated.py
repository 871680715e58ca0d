"""What ``sketchsweep evaluate`` wrote (docs/layout.md, "What evaluate writes"), read back: its
evaluation sets (the pairs on some dataset's test games, each in the results layout), the
cross-play parts and the newcomer parts; and the sections of report.md they make. ``analyze``
only reads them: it plays nothing. From a notebook::

    from analysis import evaluated
    ev = evaluated.load_evaluated("results/quick")       # or "s3://bucket/prefix/quick"
    ev.cross, ev.newcomer                                 # DataFrames, docs/layout.md
    evaluated.load_set(ev.sets["on_sketchy"]).evals       # an evaluation set, as analysis.load
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import crossplay, html, newcomer, stats, tables
from analysis.aggregate import label
from analysis.load import Results, _dtypes, empty, exists, load
from trainables.results import columns
from trainables.results.storage import join, list_dirs, read_bytes, read_parts, resolve

CROSS_COLUMNS = _dtypes(columns.CROSS_TYPES)
NEWCOMER_COLUMNS = _dtypes(columns.NEWCOMER_TYPES)


@dataclass
class Evaluated:
    """Everything evaluate wrote in ``where`` (folders or URIs, each read if it exists)."""

    where: list[str]
    cross: pd.DataFrame
    newcomer: pd.DataFrame
    sets: dict[str, str] = field(default_factory=dict)
    """Evaluation set name (``on_<dataset>``) -> its folder."""

    @property
    def empty(self) -> bool:
        return self.cross.empty and self.newcomer.empty and not self.sets


def places(exp_dir: str, where: str | None = None) -> list[str]:
    """Where evaluate's outputs of ``exp_dir`` are: ``where`` if given, else ``<EXP>-evaluate``
    beside it and the experiment itself (``evaluate --out EXP``), those that exist."""
    if where is not None:
        return [where]
    return [p for p in (columns.evaluations_dir(str(exp_dir)), str(exp_dir)) if exists(p)]


def _frame(path: str, kind: str, dtypes: dict[str, str]) -> pd.DataFrame:
    table = read_parts(path, kind)
    return empty(dtypes) if table.num_rows == 0 else table.to_pandas().astype(dtypes)


def load_evaluated(exp_dir: str | Path, where: str | None = None) -> Evaluated:
    """Read the cross-play and newcomer parts and list the evaluation sets of ``exp_dir``."""
    found = places(str(exp_dir), where)
    cross = [_frame(p, "crossplay", CROSS_COLUMNS) for p in found]
    comer = [_frame(p, "newcomer", NEWCOMER_COLUMNS) for p in found]
    sets = {}
    for p in found:
        fs, root = resolve(p)
        for name in list_dirs(fs, root):
            if name.startswith(columns.SET_PREFIX):
                sets.setdefault(name, join(p, name))
    return Evaluated(
        found,
        _concat(cross, CROSS_COLUMNS),
        _concat(comer, NEWCOMER_COLUMNS),
        sets,
    )


def _concat(frames: list[pd.DataFrame], dtypes: dict[str, str]) -> pd.DataFrame:
    frames = [f for f in frames if not f.empty]
    return pd.concat(frames, ignore_index=True) if frames else empty(dtypes)


def set_record(path: str) -> dict[str, Any]:
    """An evaluation set's evaluation.json ({} if none): dataset and, per trial, its note."""
    fs, root = resolve(path)
    try:
        return json.loads(read_bytes(fs, join(root, columns.EVALUATION_FILE)))
    except (FileNotFoundError, ValueError):
        return {}


def load_set(path: str) -> Results:
    """An evaluation set as analysis.load reads an experiment (no metrics: it trained nothing)."""
    return load(path)


# ----------------------------------------------------------------------------- report.md


def _img(made: dict[str, Path], name: str, caption: str) -> list[str]:
    return [f"![{caption}]({name})", ""] if name in made else [f"_{caption}: not drawn_", ""]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def clear(out: Path) -> None:
    """Remove the figures an earlier report drew from evaluate's outputs."""
    for p in out.glob("crossplay_*.png"):
        p.unlink(missing_ok=True)


def sections(ev: Evaluated, out: Path, made: dict[str, Path], at: int | None = None) -> list[str]:
    """report.md's sections of ``ev``: cross-play (a table, a heat map per setting and one of
    settings), the newcomer tables, and each evaluation set's Table 1; figures into ``out``,
    each recorded in ``made``."""
    hint = "`python -m sketchsweep evaluate EXPERIMENT_DIR"
    lines = ["## Cross-play: how private is each pair's convention", ""]
    if ev.cross.empty:
        lines += [f"_not played: {hint} --cross` writes it (analyze plays nothing)_", ""]
    else:
        lines += [crossplay.to_markdown(crossplay.summary(ev.cross, at)), ""]
        for (s, g), (acc, steps) in crossplay.matrices(ev.cross, at).items():
            name = f"crossplay_{_slug(f'{s}_g{g:g}')}.png"
            title = f"{label(s, g)}: sender seed x receiver seed, seen games"
            made[name] = crossplay.heatmap(acc, out / name, title, steps)
            lines += _img(made, name, f"cross-play of {label(s, g)}")
        m = crossplay.settings_matrix(ev.cross, at)
        if not m.empty:
            made["crossplay_settings.png"] = crossplay.heatmap(
                m, out / "crossplay_settings.png", "sender's setting x receiver's setting, "
                "mean over pairs of two trials")  # fmt: skip
            lines += _img(made, "crossplay_settings.png", "cross-play between settings")
            lines += [crossplay.matrix_markdown(m), ""]
    lines += ["## A new participant: how fast a fresh receiver learns the convention", ""]
    if ev.newcomer.empty:
        lines += [f"_not trained: {hint} --newcomer` writes it (analyze trains nothing)_", ""]
    else:
        lines += [newcomer.to_markdown(newcomer.table(ev.newcomer, at)), ""]
    for name, path in sorted(ev.sets.items()):
        lines += set_section(name, path)
    return lines


def set_section(name: str, path: str) -> list[str]:
    """One evaluation set: what it played and its Table 1 (each trial's newest point there)."""
    rec = set_record(path)
    notes = sorted({t["note"] for t in rec.get("trials", {}).values() if "note" in t})
    data = rec.get("dataset", "?")
    data = "their own datasets" if data == columns.OWN_DATA else f"`{data}`"
    lines = [f"## Evaluation set `{name}`: the pairs on {data}", ""]
    lines += [f"- `{path}`", *(f"- {n}" for n in notes), ""]
    evals = load_set(path).evals
    lines += [tables.to_markdown(tables.table1(evals)), ""]
    return lines


def write_set_report(results: Results, out: Path, log: Any) -> Path:
    """report.md and report.html of an evaluation set (``analyze <EXP>-evaluate/on_x``): what
    it played, Table 1, the comparisons, and the viewer of its recorded games."""
    md = out / "report.md"
    rec = set_record(results.path)
    table = tables.table1(results.evals)
    lines = ["# sketchsweep evaluation", "", f"- evaluation set: `{results.path}`",
             f"- experiment: `{rec.get('experiment', '?')}`, dataset: {rec.get('dataset', '?')}"]  # fmt: skip
    lines += [f"- {t} at iteration {v['iteration']}: {v['note']}"
              for t, v in sorted(rec.get("trials", {}).items())]  # fmt: skip
    lines += ["", "## Table 1: test games", "", tables.to_markdown(table), ""]
    comp = stats.compare_settings(results.evals, split=None)
    lines += ["## Settings compared: permutation tests over seeds", "", stats.to_markdown(comp)]
    md.write_text("\n".join(lines) + "\n")
    log.made["report.md"] = md
    with log.step("report.html"):
        log.made["report.html"] = html.write_html(md, results, out / "report.html")
    return md
