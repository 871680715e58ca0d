#!/usr/bin/env python
"""Build the bundled ``emoji40`` dataset from openly licensed emoji sets.

The built PNGs are committed under ``trainables/datasets/emoji40/``; installing
or running sketchsweep never needs npm or this script. It is kept so that the
data can be rebuilt and audited.

Rebuild (npm is only needed here, outside the repository)::

    mkdir -p /tmp/emoji_npm && cd /tmp/emoji_npm
    npm pack emoji-datasource-google@16.0.0 emoji-datasource-twitter@16.0.0 \
             openmoji@17.0.0 fluentui-emoji@1.3.0
    for f in *.tgz; do mkdir -p "${f%.tgz}" && tar xzf "$f" -C "${f%.tgz}"; done
    cd -                                   # back to the repository root
    pip install resvg-py==0.5.0            # build-time only SVG rasteriser
    python scripts/build_emoji40.py /tmp/emoji_npm

The folder argument may hold the unpacked packages as ``<name>-<version>/package``
(as above), ``<name>/package``, ``<name>`` or ``node_modules/<name>``.

Output (everything under ``trainables/datasets/emoji40/``, nothing else is
written; ``images/``, ``manifest.csv`` and ``LICENSES.md`` are rewritten):

* ``images/<class>/<style>_<codepointhex>_<k>.png``: RGB 128x128, the emoji
  composited over a white (sometimes lightly tinted) background, filling
  70-85 % of the frame. ``k`` is the augmentation index; ``k == 0`` is the
  plain, centred, unrotated picture.
* ``manifest.csv``: ``path,class,source,split`` with split in ``seen``,
  ``unseen_instance``, ``unseen_class``.
* ``LICENSES.md``: licences, attributions, versions and substitutions.

Splits: each of the 30 training classes gets exactly 10 ``seen`` and 10
``unseen_instance`` images, made from disjoint sets of source pictures (a
source is one style's drawing of one codepoint; the Fluent "color" and "flat"
drawings of a codepoint are near-duplicates and always go to the same split).
Each of the 10 unseen classes gets 10 ``unseen_class`` images. Augmentation
(scale, shift, small rotation, horizontal flip, light background tint) is
seeded from the image's name, so two runs give byte-identical files (with the
same Pillow and resvg-py versions).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import random
import shutil
import sys
from pathlib import Path

from emoji40_catalogue import (  # scripts/: what emoji40 is made of
    FLUENT_NAMES,
    LICENSE_TEXT,
    PACKAGES,
    STYLE_LIC,
    STYLE_PKG,
    SUBSTITUTIONS,
    TRAIN_CLASSES,
    UNSEEN_CLASSES,
)
from PIL import Image

SIZE = 128
PER_SPLIT = 10
SEED = 20220  # fixed; mixed with each image's name
HIRES = 512  # SVG render size (and PNG upsampling target) before scaling down

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "trainables" / "datasets" / "emoji40"


# Split units: one unit per (style group, codepoint). The Fluent "color"
# (package folder icons/modern) and "flat" drawings form one unit.
UNIT_STYLES = [("noto",), ("twemoji",), ("openmoji",), ("fluent", "fluentflat")]
# Which two of the four units of a codepoint go to "seen"; p and p ^ 1 are
# complements, so a class's consecutive codepoints put each style in both splits.
SEEN_PAIRS = [(0, 1), (2, 3), (0, 2), (1, 3), (0, 3), (1, 2)]


def find_package(root: Path, name: str) -> Path:
    cands = [root / "node_modules" / name, root / name / "package", root / name]
    cands += sorted(root.glob(f"{name}-[0-9]*/package"))
    for c in cands:
        if (c / "package.json").is_file():
            return c
    raise SystemExit(f"package {name} not found under {root} (see the top of this script)")


class Sources:
    def __init__(self, root: Path):
        self.dirs = {}
        self.versions = {}
        for key, (name, want) in PACKAGES.items():
            d = find_package(root, name)
            ver = json.loads((d / "package.json").read_text())["version"]
            if ver != want:
                print(
                    f"warning: {name} {ver} found, this dataset was built from {want}",
                    file=sys.stderr,
                )
            self.dirs[key] = d
            self.versions[key] = (name, ver)
        emoji = json.loads((self.dirs["google"] / "emoji.json").read_text())
        self.datasource = {}
        for e in emoji:
            for k in ("unified", "non_qualified"):
                if e.get(k):
                    self.datasource[strip_fe0f(e[k])] = e

    def load(self, style: str, cp: str) -> Image.Image:
        """The source picture as RGBA at HIRES on its longer side."""
        if style in ("noto", "twemoji"):
            key, folder = ("google", "google") if style == "noto" else ("twitter", "twitter")
            e = self.datasource[cp]
            if not e[f"has_img_{folder}"]:
                raise SystemExit(f"{style} has no picture for {cp}")
            im = Image.open(self.dirs[key] / "img" / folder / "64" / e["image"])
            im = im.convert("RGBA")
            return resize_rgba(im, (HIRES, HIRES))
        if style == "openmoji":
            path = self.dirs["openmoji"] / "color" / "svg" / f"{cp.upper()}.svg"
        elif style in ("fluent", "fluentflat"):
            sub = "modern" if style == "fluent" else "flat"
            path = self.dirs["fluent"] / "icons" / sub / f"{FLUENT_NAMES[cp]}.svg"
        else:
            raise ValueError(style)
        return render_svg(path)


def strip_fe0f(code: str) -> str:
    return "-".join(p for p in code.lower().split("-") if p != "fe0f")


def render_svg(path: Path) -> Image.Image:
    import resvg_py  # build-time only dependency

    svg = path.read_text(encoding="utf-8")
    png = resvg_py.svg_to_bytes(svg_string=svg, width=HIRES, height=HIRES)
    return Image.open(io.BytesIO(bytes(png))).convert("RGBA")


def resize_rgba(im: Image.Image, size: tuple[int, int]) -> Image.Image:
    # Premultiplied alpha, so transparent pixels' colours do not bleed in.
    return im.convert("RGBa").resize(size, Image.Resampling.LANCZOS).convert("RGBA")


def crop_alpha(im: Image.Image) -> Image.Image:
    bbox = im.getchannel("A").point(lambda a: 255 if a > 8 else 0).getbbox()
    if bbox is None:
        raise SystemExit("blank source picture")
    return im.crop(bbox)


def rng_for(name: str) -> random.Random:
    h = hashlib.sha256(f"{SEED}:{name}".encode()).digest()
    return random.Random(int.from_bytes(h[:8], "big"))


def tint(rng: random.Random) -> tuple[int, int, int]:
    import colorsys

    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.05, 0.12), 1.0)
    return (round(r * 255), round(g * 255), round(b * 255))


def make_image(src: Image.Image, k: int, name: str, tinted: bool = True) -> Image.Image:
    """Augmentation k of one source (k == 0: plain, centred, white, fill 0.8). ``tinted``
    False keeps the background white but takes the tint's seeded draws all the same, so the
    pose drawn after them is the image's (build_outlines.py draws an outline in its pose)."""
    rng = rng_for(name)
    if k == 0:
        fill, angle, flip, bg, dx, dy = 0.80, 0.0, False, (255, 255, 255), 0.5, 0.5
    else:
        fill = rng.uniform(0.70, 0.85)
        angle = rng.uniform(-12.0, 12.0)
        flip = rng.random() < 0.5
        bg = tint(rng) if rng.random() < 0.35 else (255, 255, 255)
        bg = bg if tinted else (255, 255, 255)
        dx, dy = rng.random(), rng.random()
    im = crop_alpha(src)
    if flip:
        im = im.transpose(Image.Transpose.FLIP_LEFT_RIGHT)
    if angle:
        im = im.convert("RGBa").rotate(angle, Image.Resampling.BICUBIC, expand=True)
        im = crop_alpha(im.convert("RGBA"))
    w, h = im.size
    scale = fill * SIZE / max(w, h)
    tw, th = max(1, round(w * scale)), max(1, round(h * scale))
    im = resize_rgba(im, (tw, th))
    x = round((SIZE - tw) * dx)
    y = round((SIZE - th) * dy)
    canvas = Image.new("RGBA", (SIZE, SIZE), bg + (255,))
    canvas.alpha_composite(im, (x, y))
    return canvas.convert("RGB")


def units_for(ci: int, cps: list[str]) -> tuple[list[list[str]], list[list[str]]]:
    """Source units (lists of source ids) for seen and unseen_instance."""
    seen, unseen = [], []
    for i, cp in enumerate(cps):
        pair = SEEN_PAIRS[(ci % len(SEEN_PAIRS)) ^ (i % 2)]
        for j, styles in enumerate(UNIT_STYLES):
            unit = [f"{s}_{cp}" for s in styles]
            (seen if j in pair else unseen).append(unit)
    return seen, unseen


def plan_split(units: list[list[str]]) -> list[tuple[str, int]]:
    """PER_SPLIT (source, k) pairs, round-robin over units then their sources."""
    out = []
    for slot in range(PER_SPLIT):
        unit = units[slot % len(units)]
        r = slot // len(units)
        out.append((unit[r % len(unit)], r // len(unit)))
    return out


def plan() -> list[tuple[str, str, str, int]]:
    rows = []  # (class, split, source, k)
    for ci, (cls, cps) in enumerate(TRAIN_CLASSES):
        seen, unseen = units_for(ci, cps)
        s_src = {s for u in seen for s in u}
        u_src = {s for u in unseen for s in u}
        assert not s_src & u_src, cls
        rows += [(cls, "seen", s, k) for s, k in plan_split(seen)]
        rows += [(cls, "unseen_instance", s, k) for s, k in plan_split(unseen)]
    for cls, cps in UNSEEN_CLASSES:
        units = [[f"{s}_{cp}" for s in styles] for cp in cps for styles in UNIT_STYLES]
        # interleave codepoints: all codepoints' first style before the second
        units = [
            units[i * len(UNIT_STYLES) + j]
            for j in range(len(UNIT_STYLES))
            for i in range(len(cps))
        ]
        rows += [(cls, "unseen_class", s, k) for s, k in plan_split(units)]
    return rows


def write_licenses(src: Sources, rows: list[tuple[str, str, str, int]]) -> None:
    counts: dict[str, int] = {}
    for _, _, s, _ in rows:
        st = s.split("_")[0]
        counts[st] = counts.get(st, 0) + 1
    table = "\n".join(
        f"| {st} | `{src.versions[STYLE_PKG[st]][0]}` | {src.versions[STYLE_PKG[st]][1]} "
        f"| {STYLE_LIC[st]} | {counts.get(st, 0)} |"
        for st in ["noto", "twemoji", "openmoji", "fluent", "fluentflat"]
    )
    cpmap = dict(TRAIN_CLASSES + UNSEEN_CLASSES)
    subs = "\n".join(
        f"| {c} | `{d}` | {d} | {', '.join('U+' + p.upper() for p in cpmap[d])} |"
        for c, d in SUBSTITUTIONS.items()
    )

    def fmt(cp: str) -> str:
        return " ".join("U+" + p.upper() for p in cp.split("-"))

    cps = "\n".join(
        f"| {c} | {kind} | {', '.join(fmt(p) for p in cp)} |"
        for group, kind in ((TRAIN_CLASSES, "training"), (UNSEEN_CLASSES, "unseen"))
        for c, cp in group
    )
    v = {k: ver for k, (_, ver) in src.versions.items()}
    text = LICENSE_TEXT.format(
        table=table,
        subs=subs,
        cps=cps,
        v_google=v["google"],
        v_twitter=v["twitter"],
        v_openmoji=v["openmoji"],
        v_fluent=v["fluent"],
    )
    (OUT / "LICENSES.md").write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("npm_dir", type=Path, help="folder holding the unpacked npm packages")
    args = ap.parse_args(argv)
    src = Sources(args.npm_dir.resolve())
    rows = plan()
    images = OUT / "images"
    if images.exists():
        shutil.rmtree(images)
    images.mkdir(parents=True)
    cache: dict[str, Image.Image] = {}
    manifest = []
    for cls, split, source, k in rows:
        style, cp = source.split("_", 1)
        if source not in cache:
            cache[source] = src.load(style, cp)
        rel = f"images/{cls}/{source}_{k}.png"
        im = make_image(cache[source], k, f"{cls}/{source}_{k}")
        (OUT / rel).parent.mkdir(parents=True, exist_ok=True)
        im.save(OUT / rel, format="PNG", optimize=True)
        manifest.append((rel, cls, source, split))
    with open(OUT / "manifest.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["path", "class", "source", "split"])
        w.writerows(manifest)
    write_licenses(src, rows)
    print(f"wrote {len(manifest)} images, {len(cache)} sources to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
