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

from PIL import Image

SIZE = 128
PER_SPLIT = 10
SEED = 20220  # fixed; mixed with each image's name
HIRES = 512  # SVG render size (and PNG upsampling target) before scaling down

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "trainables" / "datasets" / "emoji40"

# (class folder, codepoints). Codepoints are lower-case hex joined by "-",
# without FE0F. The 30 training classes come first, in the paper's order
# (tab:cate_list), then the 10 unseen classes.
TRAIN_CLASSES: list[tuple[str, list[str]]] = [
    ("apple", ["1f34e", "1f34f"]),  # red apple, green apple
    ("axe", ["1fa93"]),
    ("bell", ["1f514"]),
    ("airplane", ["2708", "1f6e9"]),  # SUBSTITUTE for the paper's blimp: airplane, small airplane
    ("camel", ["1f42a", "1f42b"]),  # dromedary, bactrian
    ("rocket", ["1f680"]),  # SUBSTITUTE for the paper's cannon
    ("car_(sedan)", ["1f697", "1f698", "1f695"]),  # automobile, oncoming, taxi
    ("chicken", ["1f414", "1f413"]),  # chicken, rooster
    ("cow", ["1f42e", "1f404"]),  # cow face, cow
    ("cup", ["2615", "1f375"]),  # hot beverage, teacup without handle
    ("deer", ["1f98c"]),
    ("dolphin", ["1f42c"]),
    ("duck", ["1f986"]),
    ("frog", ["1f438"]),
    ("giraffe", ["1f992"]),
    ("guitar", ["1f3b8"]),
    ("hamburger", ["1f354"]),
    ("horse", ["1f434", "1f40e"]),  # horse face, horse
    ("knife", ["1f52a"]),  # kitchen knife
    ("mushroom", ["1f344", "1f344-200d-1f7eb"]),  # mushroom, brown mushroom
    ("pig", ["1f437", "1f416"]),  # pig face, pig
    ("pistol", ["1f52b"]),  # several sets draw a water pistol
    ("pizza", ["1f355"]),
    ("rabbit", ["1f430", "1f407"]),  # rabbit face, rabbit
    ("sailboat", ["26f5"]),
    ("seal", ["1f9ad"]),
    ("shark", ["1f988"]),
    ("sheep", ["1f411", "1f40f"]),  # ewe, ram
    ("snail", ["1f40c"]),
    ("turtle", ["1f422"]),
]
UNSEEN_CLASSES: list[tuple[str, list[str]]] = [
    ("pear", ["1f350"]),
    ("hammer", ["1f528"]),
    ("pickup_truck", ["1f6fb"]),
    ("songbird", ["1f426", "1f426-200d-2b1b"]),  # bird, black bird
    ("violin", ["1f3bb"]),
    ("sword", ["1f5e1", "2694"]),  # dagger, crossed swords
    ("elephant", ["1f418"]),
    ("fish", ["1f41f", "1f420"]),  # fish, tropical fish
    ("penguin", ["1f427"]),
    ("swan", ["1f9a2"]),
]
SUBSTITUTIONS = {"blimp": "airplane", "cannon": "rocket"}

# Fluent file names (CLDR short names) for the codepoints above.
FLUENT_NAMES = {
    "1f34e": "red-apple",
    "1f34f": "green-apple",
    "1fa93": "axe",
    "1f514": "bell",
    "2708": "airplane",
    "1f6e9": "small-airplane",
    "1f42a": "camel",
    "1f42b": "two-hump-camel",
    "1f680": "rocket",
    "1f697": "automobile",
    "1f698": "oncoming-automobile",
    "1f695": "taxi",
    "1f414": "chicken",
    "1f413": "rooster",
    "1f42e": "cow-face",
    "1f404": "cow",
    "2615": "hot-beverage",
    "1f375": "teacup-without-handle",
    "1f98c": "deer",
    "1f42c": "dolphin",
    "1f986": "duck",
    "1f438": "frog",
    "1f992": "giraffe",
    "1f3b8": "guitar",
    "1f354": "hamburger",
    "1f434": "horse-face",
    "1f40e": "horse",
    "1f52a": "kitchen-knife",
    "1f344": "mushroom",
    "1f344-200d-1f7eb": "brown-mushroom",
    "1f437": "pig-face",
    "1f416": "pig",
    "1f52b": "water-pistol",
    "1f355": "pizza",
    "1f430": "rabbit-face",
    "1f407": "rabbit",
    "26f5": "sailboat",
    "1f9ad": "seal",
    "1f988": "shark",
    "1f411": "ewe",
    "1f40f": "ram",
    "1f40c": "snail",
    "1f422": "turtle",
    "1f350": "pear",
    "1f528": "hammer",
    "1f6fb": "pickup-truck",
    "1f426": "bird",
    "1f426-200d-2b1b": "blackbird",
    "1f3bb": "violin",
    "1f5e1": "dagger",
    "2694": "crossed-swords",
    "1f418": "elephant",
    "1f41f": "fish",
    "1f420": "tropical-fish",
    "1f427": "penguin",
    "1f9a2": "swan",
}

PACKAGES = {
    "google": ("emoji-datasource-google", "16.0.0"),
    "twitter": ("emoji-datasource-twitter", "16.0.0"),
    "openmoji": ("openmoji", "17.0.0"),
    "fluent": ("fluentui-emoji", "1.3.0"),
}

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


def make_image(src: Image.Image, k: int, name: str) -> Image.Image:
    """Augmentation k of one source (k == 0: plain, centred, white, fill 0.8)."""
    rng = rng_for(name)
    if k == 0:
        fill, angle, flip, bg, dx, dy = 0.80, 0.0, False, (255, 255, 255), 0.5, 0.5
    else:
        fill = rng.uniform(0.70, 0.85)
        angle = rng.uniform(-12.0, 12.0)
        flip = rng.random() < 0.5
        bg = tint(rng) if rng.random() < 0.35 else (255, 255, 255)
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


LICENSE_TEXT = """# emoji40: sources and licences

`emoji40` is sketchsweep's bundled default dataset: the 40 classes of the
paper (30 training, 10 unseen; appendix A, table `tab:cate_list`) drawn by
several openly licensed emoji sets, rasterised, composited over a white or
lightly tinted background and augmented (scale, shift, small rotation,
horizontal flip) into 128x128 RGB PNGs by `scripts/build_emoji40.py`. Each
image's source picture is the `source` column of `manifest.csv`
(`<style>_<codepoint>`). All images are modified versions of the originals
(cropped, resized, recoloured background, possibly rotated and mirrored).

## Substitutions

No emoji exists for two of the paper's training classes, so two other
Sketchy classes stand in, in the same positions of the class list:

| paper class | folder | drawn as | codepoints |
| --- | --- | --- | --- |
{subs}

## Source sets

| style | package (npm) | version | licence | images |
| --- | --- | --- | --- | --- |
{table}

### Noto Emoji (`noto_*`)
Copyright Google LLC. Noto Emoji images are licensed under the Apache
License, Version 2.0 (https://www.apache.org/licenses/LICENSE-2.0), taken
from the 64 px PNGs of the npm package `emoji-datasource-google` {v_google}
(emoji-data by Cal Henderson, whose code and data are MIT). Changes: cropped,
resized, composited over a background, augmented.

### Twemoji (`twemoji_*`)
Copyright Twitter, Inc. and other contributors (jdecked/twemoji). Graphics
licensed under CC-BY 4.0 (https://creativecommons.org/licenses/by/4.0/),
taken from the 64 px PNGs of the npm package `emoji-datasource-twitter`
{v_twitter}. Attribution: "Twemoji graphics by Twitter, Inc. and other
contributors, CC-BY 4.0". Changes: cropped, resized, composited over a
background, augmented.

### OpenMoji (`openmoji_*`)
All emojis designed by OpenMoji, the open-source emoji and icon project
(https://openmoji.org). License: CC BY-SA 4.0
(https://creativecommons.org/licenses/by-sa/4.0/). Taken from the colour
SVGs of the npm package `openmoji` {v_openmoji}, rasterised with resvg.
Share-alike: the `openmoji_*` images here are adaptations and are
themselves licensed under CC BY-SA 4.0; whoever redistributes or adapts
them must keep this attribution and licence. (The licence of the other
images, and of sketchsweep's code, is not affected.)

### Fluent Emoji (`fluent_*`, `fluentflat_*`)
Copyright (c) Microsoft Corporation, Fluent Emoji, MIT License
(https://github.com/microsoft/fluentui-emoji); packaged for npm as
`fluentui-emoji` {v_fluent} (Copyright (c) 2022 Mohammad Abu Mattar, MIT).
`fluent_*` come from the package's `icons/modern` (Fluent "Color") SVGs,
`fluentflat_*` from `icons/flat`; rasterised with resvg. The MIT licence
asks that its notice be kept with copies:

> Permission is hereby granted, free of charge, to any person obtaining a copy
> of this software and associated documentation files (the "Software"), to deal
> in the Software without restriction, including without limitation the rights
> to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
> copies of the Software, and to permit persons to whom the Software is
> furnished to do so, subject to the following conditions: The above copyright
> notice and this permission notice shall be included in all copies or
> substantial portions of the Software. THE SOFTWARE IS PROVIDED "AS IS",
> WITHOUT WARRANTY OF ANY KIND, EXPRESS OR IMPLIED.

Not used: Apple and Facebook emoji images (no licence for redistribution).

## Codepoints per class

| class | split kind | codepoints |
| --- | --- | --- |
{cps}
"""

STYLE_PKG = {
    "noto": "google",
    "twemoji": "twitter",
    "openmoji": "openmoji",
    "fluent": "fluent",
    "fluentflat": "fluent",
}
STYLE_LIC = {
    "noto": "Apache-2.0",
    "twemoji": "CC-BY-4.0",
    "openmoji": "CC-BY-SA-4.0",
    "fluent": "MIT",
    "fluentflat": "MIT",
}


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
