"""Every figure and table of an experiment into one folder, with a report.md that shows them.

Works on a sweep that is still running: whatever an output needs and does not find yet (evals,
sketches, word vectors, a backbone's weights) skips that output with a note in report.md.
"""

from __future__ import annotations

import math
import re
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis import conventions, curves, evaluated, html, stats, status, tables
from analysis.aggregate import count, label, setting_rank
from analysis.load import Results, exists, load
from trainables.errors import UserError
from trainables.results.files import is_uri

FIXED_OUTPUTS = [
    "curves.png", "steps.png", "kstep.png", "kstep_ref.png", "table1.csv", "table1.md",
    "comparisons.csv", "symbolicity.csv", "symbolicity.png", "semanticity.csv", "report.md",
    "report.html",
]  # fmt: skip


@dataclass
class _Log:
    """What was made (name -> path) and what was skipped (notes), in order."""

    made: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @contextmanager
    def step(self, what: str) -> Iterator[None]:
        """Run one output; an exception or a warning becomes a note, never a crash."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                yield
            except UserError as e:
                self.notes.append(f"{what}: skipped: {e}")
            except Exception as e:
                self.notes.append(f"{what}: skipped: {type(e).__name__}: {e}")
        self.notes += [f"{what}: {w.message}" for w in caught if worth_noting(w)]


def worth_noting(w: warnings.WarningMessage) -> bool:
    """A warning about the analysis, not a deprecation nor a ResourceWarning (an object of the
    caller's, such as a subprocess, collected while the step ran)."""
    return not issubclass(w.category, (DeprecationWarning, FutureWarning, ResourceWarning))


def slug(setting: str, gamma: float) -> str:
    """File-name form of a label: ``complete``, ``complete_g0.95``."""
    name = label(setting, gamma)
    if name != setting:
        name = f"{setting}_g{gamma:g}"
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name)


def default_out(exp_dir: str) -> Path:
    """``<exp_dir>/analysis`` for a local folder; ``./<NAME>-analysis`` here for a URI."""
    if is_uri(exp_dir):
        return Path(exp_dir.rstrip("/").rsplit("/", 1)[-1] + "-analysis")
    return Path(exp_dir) / "analysis"


def _clear(out: Path) -> None:
    """Remove this module's outputs of an earlier run, so none is shown stale."""
    stale = [out / n for n in FIXED_OUTPUTS] + [
        *out.glob("tsne_*.png"),
        *out.glob("evolution_*.png"),
    ]
    for p in stale:
        p.unlink(missing_ok=True)


def header(results: Results, trials: pd.DataFrame, left_out: list[str]) -> list[str]:
    """What the report covers: trials, settings, seeds, iterations, where the trials stand
    (``trials``: ``status.trial_status``) and the trials tested only at iteration 0 that
    Table 1 and the conventions leave out (``left_out``)."""
    m = results.metrics
    last = m.groupby("trial")["iteration"].max()
    keys = sorted(
        m[["setting", "gamma"]].drop_duplicates().itertuples(index=False),
        key=lambda k: (setting_rank(k[0]), k[1]),
    )
    planned = sorted({int(p) for p in trials["iterations"].dropna()})
    lines = [
        f"- experiment: `{results.path}`",
        f"- {count(len(last), 'trial')} with metrics: {len(keys)} (setting, gamma) "
        f"({', '.join(label(s, g) for s, g in keys)}), "
        f"{'seed' if m['seed'].nunique() == 1 else 'seeds'} "
        f"{', '.join(str(s) for s in sorted(m['seed'].unique()))}",
        f"- iterations reached per trial: {int(last.min())}–{int(last.max())}"
        + (f" (configured: {', '.join(map(str, planned))})" if planned else ""),
        f"- evaluation points: {results.evals['iteration'].nunique()}, "
        f"evaluation rows: {len(results.evals)}",
        *status_lines(trials),
    ]
    if left_out:
        lines.append(
            f"- Table 1, the comparisons and the conventions leave out "
            f"{count(len(left_out), 'trial')} tested only at iteration 0, before any training: "
            + ", ".join(left_out)
        )
    return lines


def status_lines(trials: pd.DataFrame) -> list[str]:
    """How many trials stand where, and what "not finished" means; never that a trial runs,
    as no file says whether a process still writes."""
    if trials.empty:
        return ["- where each trial stands: unknown (see the notes)"]
    n = trials["status"].value_counts()
    if n.get(status.FINISHED, 0) == len(trials):
        return ["- all trials reached their configured iterations"]
    said = ", ".join(f"{n[s]} {s}" for s in status.STATUSES if n.get(s, 0))
    lines = [
        f"- trials: {said} (each under Trials below); numbers will change if they go on "
        "(a relaunch resumes them)"
    ]
    if n.get(status.NOT_FINISHED, 0):
        lines.append(
            f"- **not finished** ({count(n[status.NOT_FINISHED], 'trial')}): short of the "
            "iterations asked for, with no word from a launch that it stopped; whether a "
            "process still trains it, a results folder cannot tell"
        )
    if n.get(status.UNKNOWN, 0):
        lines.append(
            f"- {count(n[status.UNKNOWN], 'trial')} without a config: cannot tell whether "
            "they finished"
        )
    return lines


def trials_md(trials: pd.DataFrame) -> list[str]:
    """The Trials section: a row per trial with its status, iteration and last write."""
    now = time.strftime("%Y-%m-%d %H:%M")
    rows = [
        "## Trials",
        "",
        f"_Where each trial stands by its files at {now}, when this report was made; "
        "last written: when it last wrote its metrics._",
        "",
        "| trial | status | iteration | last written |",
        "|---|---|---|---|",
    ]
    for r in trials.itertuples():
        its = "?" if r.iterations is None or pd.isna(r.iterations) else int(r.iterations)
        when = (
            "–"
            if math.isnan(r.written)
            else time.strftime("%Y-%m-%d %H:%M", time.localtime(r.written))
        )
        cause = r.error.replace("|", "/").replace("`", "'")
        state = f"{r.status}: `{cause}`" if cause else r.status
        rows.append(f"| {r.trial} | {state} | {r.iteration} of {its} | {when} |")
    return [*rows, ""]


def _table_md(df: pd.DataFrame, value_name: str) -> str:
    rows = ["| setting | " + value_name + " | seeds | iteration |", "|---|---|---|---|"]
    for r in df.itertuples():
        sd = "–" if math.isnan(r.sd) else f"{r.sd:.2f}"
        its = (
            "–"
            if r.iteration_max < 0
            else (
                str(r.iteration_max)
                if r.iteration_min == r.iteration_max
                else f"{r.iteration_min}–{r.iteration_max}"
            )
        )
        ci = "" if math.isnan(r.ci_low) else f" [{r.ci_low:.2f}, {r.ci_high:.2f}]"
        rows.append(f"| {r.label} | {r.mean:.2f} ± {sd}{ci} | {r.n_seeds} | {its} |")
    return "\n".join(rows) + "\n"


CONVENTION_CI = (
    "_Mean ± SD over seeds; in square brackets the 95 % bootstrap interval of the mean where "
    "there are 3 seeds or more, as in Table 1._"
)


def write_report(
    exp_dir: str | Path,
    out: str | Path | None = None,
    setting: str | None = None,
    at: int | None = None,
    features_fn: conventions.FeaturesFn | None = None,
    vectors_fn: conventions.VectorsFn | None = None,
    images_fn: conventions.ImagesFn | None = None,
    measures: Sequence[str] = ("ours",),
    evaluations: str | None = None,
) -> Path:
    """Write every output of ``exp_dir`` (a folder or a URI) into ``out`` (default
    ``default_out(exp_dir)``) and return the path of its report.md (report.html beside it: the
    same, and the game viewer). ``at``: the iteration of Table 1 and the conventions
    (default each trial's last evaluation) and of the comparisons between settings;
    ``setting``: the k-step plots' setting (kstep.png our probe val_acc_k, kstep_ref.png the
    reference's val_ref_acc_k); ``measures``: the convention measures (``conventions.MEASURES``:
    ours, the reference's, or both); ``evaluations``: where ``sketchsweep evaluate`` wrote
    (default ``<EXP>-evaluate`` and EXP itself: analysis.evaluated.places). An evaluation set
    of evaluate's (no metrics: it trained nothing) gets its own short report."""
    measures = conventions.check_measures(measures)
    exp_dir = str(exp_dir)
    log = _Log()
    if not exists(exp_dir):
        raise UserError(
            f"experiment folder {exp_dir} does not exist: pass a sweep's or trial's folder"
        )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = load(exp_dir)
    log.notes += [f"loading: {w.message}" for w in caught if worth_noting(w)]
    if results.metrics.empty and evaluated.set_record(exp_dir):
        out = Path(out) if out is not None else default_out(exp_dir)
        out.mkdir(parents=True, exist_ok=True)
        return evaluated.write_set_report(results, out, log)
    if results.metrics.empty:
        raise UserError(f"{exp_dir} has no metrics yet: wait for the first flush or check the path")
    settings = sorted(results.metrics["setting"].unique(), key=setting_rank)
    if setting is not None and setting not in settings:
        raise UserError(
            f"setting {setting!r} is not in {exp_dir}: use one of {', '.join(settings)}"
        )
    kstep_setting = setting or ("complete" if "complete" in settings else settings[0])
    out = Path(out) if out is not None else default_out(exp_dir)
    out.mkdir(parents=True, exist_ok=True)
    _clear(out)

    m = results.metrics
    with log.step("curves.png"):
        log.made["curves.png"] = curves.plot_curves(m, out / "curves.png")
    with log.step("steps.png"):
        log.made["steps.png"] = curves.plot_steps(m, out / "steps.png")
    with log.step("kstep.png"):
        log.made["kstep.png"] = curves.plot_kstep(m, kstep_setting, out / "kstep.png")
    with log.step("kstep_ref.png"):
        log.made["kstep_ref.png"] = curves.plot_kstep(
            m, kstep_setting, out / "kstep_ref.png", probe="val_ref_acc"
        )

    trials = pd.DataFrame(columns=status.STATUS_COLUMNS)
    with log.step("trials"):
        trials = status.trial_status(results)
    left_out = status.untrained(results) if at is None else []
    where = f" at iteration {at}" if at is not None else " after iteration 0" if left_out else ""
    if (trials["status"] != status.FINISHED).any() or trials.empty:
        where += " yet"  # else it is no matter of waiting
    evals = results.evals[~results.evals["trial"].isin(left_out)]
    table = tables.table1(evals, at=at)
    with log.step("table1"):
        log.made["table1.csv"] = tables.write_csv(table, out / "table1.csv")
        md = tables.to_markdown(table)
        (out / "table1.md").write_text(md)
        log.made["table1.md"] = out / "table1.md"
        if table.empty:
            log.notes.append(f"table1: no evaluations{where}")
    comp = pd.DataFrame(columns=stats.COMPARISON_COLUMNS)
    with log.step("comparisons"):
        comp = stats.compare_settings(evals, split=None, at=at)
        comp.to_csv(out / "comparisons.csv", index=False)
        log.made["comparisons.csv"] = out / "comparisons.csv"

    sym = sem = pd.DataFrame()
    sketches: list[conventions.Sketches] = []
    with log.step("conventions"):
        sketches = conventions.sketch_features(results, at=at, features_fn=features_fn)
        sketches = [s for s in sketches if at is not None or s.iteration > 0]
        if not sketches:
            log.notes.append(f"conventions: no sketches{where}")
        images = conventions.reference_images(results, sketches, features_fn, images_fn)
        per_trial = conventions.convention_per_trial(
            results,
            at,
            features_fn,
            vectors_fn,
            images_fn,
            sketches=sketches,
            images=images,
            measures=measures,
        )
        sym, sem = conventions.convention_metrics(per_trial)
        for name, df in (("symbolicity.csv", sym), ("semanticity.csv", sem)):
            df.to_csv(out / name, index=False)
            log.made[name] = out / name
        if images is not None:
            sketches = [images, *sketches]
    if not sym.empty:
        with log.step("symbolicity.png"):
            chance = 1 / len(sketches[0].class_names) if sketches else None
            first = sym[sym["measure"] == sym["measure"].iloc[0]]
            log.made["symbolicity.png"] = conventions.plot_symbolicity(
                first, out / "symbolicity.png", chance
            )
    _per_setting(results, sketches, out, log)
    extra: list[str] = []
    with log.step("evaluate's outputs"):
        evaluated.clear(out)
        ev = evaluated.load_evaluated(exp_dir, evaluations)
        extra = evaluated.sections(ev, out, log.made, at)
    parts = (results, trials, left_out, out, log, table, comp, sym, sem, kstep_setting, extra)
    md = _write_md(*parts)
    notes = len(log.notes)
    with log.step("report.html"):
        log.made["report.html"] = html.write_html(md, results, out / "report.html")
    if len(log.notes) > notes:  # report.md says why report.html is missing or partial
        md = _write_md(*parts)
    return md


def _per_setting(
    results: Results, sketches: list[conventions.Sketches], out: Path, log: _Log
) -> None:
    """t-SNE (lowest seed at the chosen point) and evolution grid (lowest seed) per (setting, gamma)."""
    chosen: dict[tuple[str, float], conventions.Sketches] = {}
    for s in sorted(sketches, key=lambda s: s.seed):
        chosen.setdefault((s.setting, 0.0 if s.setting == "images" else s.gamma), s)

    def order(key: tuple[str, float]) -> tuple:
        return (key[0] != "images", setting_rank(key[0]), key[1])

    for (setting, gamma), s in sorted(chosen.items(), key=lambda kv: order(kv[0])):
        name = "images" if setting == "images" else slug(setting, gamma)
        what = f"tsne_{name}.png"
        title = (
            "seen images"
            if setting == "images"
            else f"{label(setting, gamma)}, seed {s.seed}, iteration {s.iteration}"
        )
        with log.step(what):
            log.made[what] = conventions.tsne_plot(
                s.features, s.labels, s.class_names, out / what, title
            )
        if setting != "images":
            what = f"evolution_{name}.png"
            with log.step(what):
                log.made[what] = conventions.evolution_grid(results, s.trial, out / what)


MEASURE_TITLES = {
    "ours": "ours: logistic regression on a stratified 70/30 split; class pairs i < j",
    "reference": "the reference's: a softmax layer by Adam on 7 canvases a class, its best test "
    "accuracy; every ordered class pair, i = j included",
}


def _measure_tables(df: pd.DataFrame, value_name: str) -> list[str]:
    """One table per measure in ``df``, each under the measure's title when there are two."""
    if df.empty:
        return ["_not measured (see notes)_", ""]
    parts = list(df.groupby("measure", sort=False))
    lines: list[str] = []
    for measure, d in parts:
        if len(parts) > 1:
            lines += [f"**{MEASURE_TITLES[measure]}**", ""]
        lines += [_table_md(d, value_name), ""]
    return lines


def _write_md(
    results, trials, left_out, out, log, table, comp, sym, sem, kstep_setting, extra=()
) -> Path:
    def img(name: str, caption: str) -> list[str]:
        return (
            [f"![{caption}]({name})", ""]
            if name in log.made
            else [f"_{caption}: not drawn (see notes)_", ""]
        )

    lines = ["# sketchsweep analysis", "", *header(results, trials, left_out), ""]
    if (trials["status"] != status.FINISHED).any():
        lines += trials_md(trials)
    lines += ["## Curves (Fig. 3)", ""]
    lines += img("curves.png", "validation accuracy") + img("steps.png", "average steps")
    lines += img(
        "kstep.png",
        f"k-step prediction accuracy ({kstep_setting}), our probe: the receiver's argmax among "
        "the images after k steps",
    )
    lines += img(
        "kstep_ref.png",
        f"k-step prediction accuracy ({kstep_setting}), the reference's probe: argmax over all "
        "actions, a wait counting as a failure",
    )
    lines += ["## Table 1: test games", "", tables.to_markdown(table), ""]
    lines += ["## Settings compared: permutation tests over seeds", ""]
    lines += [stats.to_markdown(comp), ""]
    lines += ["## Symbolicity (linear probe on frozen features)", ""]
    lines += _measure_tables(sym, "accuracy")
    lines += img("symbolicity.png", "symbolicity")
    lines += ["## Semanticity (Table 2: Pearson r, feature vs word-vector class similarities)", ""]
    lines += _measure_tables(sem, "correlation")
    lines += [CONVENTION_CI, ""] if not (sym.empty and sem.empty) else []
    tsne = [n for n in log.made if n.startswith("tsne_")]
    evol = [n for n in log.made if n.startswith("evolution_")]
    lines += ["## t-SNE of the features (Fig. 4)", ""]
    lines += [ln for n in tsne for ln in img(n, n[5:-4])] or ["_none drawn (see notes)_", ""]
    lines += ["## Evolution of the final canvases (Fig. 5)", ""]
    lines += [ln for n in evol for ln in img(n, n[10:-4])] or ["_none drawn (see notes)_", ""]
    lines += extra  # what sketchsweep evaluate wrote: cross-play, newcomers, other data
    if log.notes:
        lines += ["## Notes", "", *(f"- {n}" for n in dict.fromkeys(log.notes)), ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
