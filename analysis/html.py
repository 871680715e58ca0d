"""report.html: report.md as one self-contained page, with a viewer of the recorded games.

Every figure is embedded as a base64 data URI and the viewer's data (games/, docs/layout.md)
as JSON in the page, so it opens with no network: from a laptop, an S3 browser, an email. The
viewer's script and style (viewer.js, viewer.css beside this file) are inlined too.
"""

from __future__ import annotations

import base64
import html
import json
import re
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from analysis.aggregate import SPLIT_TITLES, label
from analysis.load import Results

MAX_POINTS = 12
"""Evaluation points per trial in the viewer (evenly spaced, first and last kept): the page
stays small on a long run."""


def data_uri(data: bytes, mime: str = "image/png") -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode()}"


def _inline(text: str) -> str:
    """The inline markdown report.md uses: `code`, **bold**, _italics_."""
    text = html.escape(text, quote=False)
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    text = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", text)
    return re.sub(r"(?<![\w])_([^_]+)_(?![\w])", r"<em>\1</em>", text)


def markdown_html(md: str, folder: Path) -> str:
    """report.md's markdown (headings, lists, tables, images, paragraphs) as HTML, each image
    read from ``folder`` and embedded."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if m := re.fullmatch(r"(#{1,6}) (.*)", line):
            n = len(m[1])
            out.append(f"<h{n}>{_inline(m[2])}</h{n}>")
        elif m := re.fullmatch(r"!\[([^\]]*)\]\(([^)]+)\)", line):
            src = data_uri((folder / m[2]).read_bytes())
            cap = html.escape(m[1])
            out.append(f'<figure><img class="figure" src="{src}" alt="{cap}">')
            out.append(f"<figcaption>{cap}</figcaption></figure>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            body = [r for r in rows[1:] if not all(set(c) <= set("-: ") for c in r)]
            out.append("<table><thead><tr>")
            out += [f"<th>{_inline(c)}</th>" for c in rows[0]]
            out.append("</tr></thead><tbody>")
            for r in body:
                out.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>")
            out.append("</tbody></table>")
            continue
        elif line.startswith("- "):
            out.append("<ul>")
            while i < len(lines) and lines[i].startswith("- "):
                out.append(f"<li>{_inline(lines[i][2:])}</li>")
                i += 1
            out.append("</ul>")
            continue
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
        i += 1
    return "\n".join(out)


def _points(its: list[int]) -> list[int]:
    """At most MAX_POINTS of the sorted ``its``, evenly spaced, the first and last kept."""
    if len(its) <= MAX_POINTS:
        return its
    pick = np.unique(np.round(np.linspace(0, len(its) - 1, MAX_POINTS)).astype(int))
    return [its[k] for k in pick]


class _Images:
    """Distinct images, each stored once in the page (the same games recur in every trial)."""

    def __init__(self) -> None:
        self.index: dict[bytes, int] = {}

    def __call__(self, data: bytes) -> int:
        return self.index.setdefault(bytes(data), len(self.index))

    def uris(self) -> list[str]:
        return [base64.b64encode(b).decode() for b in self.index]


def _game(r: Any, img: _Images, static: dict) -> dict[str, Any]:
    """One game for the viewer; its fixed images from ``static`` where the row has none (only
    iteration 0's rows hold them)."""
    sketch, image, context = static.get((r.trial, r.split, r.game)) or static.get(
        (r.split, r.game), (None, None, [])
    )
    return {
        "game": int(r.game),
        "cls": str(r.class_name),
        "target": int(r.target),
        "choice": int(r.choice),
        "step": int(r.choice_step),
        "correct": bool(r.correct),
        "canvases": [img(c) for c in r.canvases],
        "probs": [[round(float(p), 4) for p in step] for step in r.probs],
        "sketch": None if sketch is None else img(sketch),
        "image": None if image is None else img(image),
        "context": [img(c) for c in context],
        "context_classes": [str(c) for c in r.context_classes],
    }


def viewer_data(results: Results) -> dict[str, Any]:
    """The viewer's JSON: ``images`` (base64 PNGs) and, per trial, its evaluation points and
    per split and point the recorded games (indices into ``images``); ``split_titles``: the
    splits in words, as the report names them."""
    img = _Images()
    trials: dict[str, Any] = {}
    every = results.games()
    static: dict[tuple, tuple] = {}
    for r in every[every["sketch"].map(len) > 0].itertuples(index=False):
        fixed = (r.sketch, r.sender_image, list(r.context))
        static.setdefault((r.trial, r.split, r.game), fixed)
        static.setdefault((r.split, r.game), fixed)  # the same fixed games in every trial
    for trial, games in every.groupby("trial", sort=True):
        points = _points(sorted(int(i) for i in games["iteration"].unique()))
        keys = results.trial_keys(trial)
        by: dict[str, dict[str, list]] = {}
        for r in games[games["iteration"].isin(points)].itertuples(index=False):
            by.setdefault(str(r.split), {}).setdefault(str(r.iteration), []).append(
                _game(r, img, static)
            )
        name = f"{label(keys['setting'], keys['gamma'])}, seed {keys['seed']}"
        trials[trial] = {"label": name, "points": points, "splits": by}
    return {
        "images": img.uris(),
        "trials": trials,
        "max_points": MAX_POINTS,
        "split_titles": SPLIT_TITLES,
    }


def _asset(name: str) -> str:
    return resources.files("analysis").joinpath("viewer", name).read_text()


def _name(path) -> str:
    """An experiment's name from its folder or URI."""
    return str(path).rstrip("/").rsplit("/", 1)[-1]


def write_html(md_path: Path, results: Results, out: Path) -> Path:
    """``out`` (report.html): report.md at ``md_path`` with its figures, then the viewer."""
    body = markdown_html(md_path.read_text(), md_path.parent)
    data = viewer_data(results)
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    viewer = (
        '<h2 id="games">Games, step by step</h2>'
        + (
            '<p class="note">No recorded games yet (games/ is written at each evaluation '
            "point of a trial).</p>"
            if not data["trials"]
            else ""
        )
        + '<div id="viewer"></div><div id="status">loading</div>'
    )
    page = (
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f"<title>sketchsweep report: {html.escape(_name(results.path))}</title>"
        f"<style>{_asset('viewer.css')}</style></head><body>"
        '<div id="report"><p><a href="#games">Games, step by step</a> (the game viewer, '
        f"at the end)</p>{body}</div>\n{viewer}"
        f'<script type="application/json" id="viewer-data">{payload}</script>'
        f"<script>{_asset('viewer.js')}</script></body></html>"
    )
    out.write_text(page)
    return out
