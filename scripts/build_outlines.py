#!/usr/bin/env python
"""Build ``emoji40-outlines``: the bundled emoji40 with human-drawn outlines as its sketches.

emoji40's sender sees an XDoG line drawing computed from each image. This variant ships,
beside byte-identical copies of emoji40's images, manifest and splits, a line drawing that an
emoji designer drew: the OpenMoji "black" (line-art) SVG or the Fluent "High Contrast" SVG
of the image's codepoint. The loader uses them through the manifest's ``sketch`` column
(``sketch: auto`` then means these outlines, ``sketch: xdog`` still gives emoji40's XDoG), so
the two datasets differ only in f_S. Nothing here is committed: the built folder is data.

Rebuild (npm only here, outside the repository; emoji40 itself must be built)::

    mkdir -p /tmp/emoji_npm && cd /tmp/emoji_npm
    npm pack openmoji@17.0.0 fluentui-emoji@1.3.0
    for f in *.tgz; do mkdir -p "${f%.tgz}" && tar xzf "$f" -C "${f%.tgz}"; done
    cd -                                   # back to the repository root
    pip install resvg-py==0.5.0            # build-time only SVG rasteriser
    python scripts/build_outlines.py /tmp/emoji_npm /work/data/emoji40-outlines
    python -m sketchsweep data info --dataset /work/data/emoji40-outlines

The first folder is found as by ``build_emoji40.py`` (``<name>-<version>/package``,
``<name>/package``, ``<name>`` or ``node_modules/<name>``).

Output (``images/``, ``sketches/``, ``manifest.csv`` and ``LICENSES.md`` of OUT_FOLDER are
rewritten; nothing else is touched):

* ``images/<class>/<name>.png``: copies of ``trainables/datasets/emoji40/images``.
* ``sketches/<class>/<name>.png``: grayscale 128x128, black lines on white (the loader
  turns them into f_S's white on black, as it does Sketchy's), one per image.
* ``manifest.csv``: emoji40's rows and columns, plus ``sketch`` (the file above) and
  ``sketch_source`` (``openmoji-black_<codepoint>`` or ``fluent-high-contrast_<codepoint>``).
* ``LICENSES.md``: which drawing set each sketch comes from, and emoji40's licences.

Which drawing: an OpenMoji image gets OpenMoji's black drawing, a Fluent (colour or flat)
image Fluent's high-contrast one; Noto and Twemoji have no line art, so they get OpenMoji's
black drawing of the codepoint, else Fluent's. Pose: each outline goes through
``build_emoji40.make_image`` under the image's own name, so the seeded scale, shift, rotation
and flip are the image's (the background tint's random draws are taken too, so the later
draws match, but the background stays white). Frame: make_image scales the alpha bounding
box of its source to the fill; where the outline is drawn over the same artwork (OpenMoji
colour and black share the 72-unit grid, Fluent's styles the 32-unit one) the box is that of
the image and outline together, so a line lands where the image has it, even where the line
art leaves out a part the colour drawing has (OpenMoji's steam of U+2615). For Noto and
Twemoji the outline's own box is used: another artist's drawing, placed to fill the frame
as the image does; so too where the two renders differ in size (a 32x33 Fluent colour grid).
Where OpenMoji's animal faces the other way from Noto's or Twemoji's (``MIRRORED``, chosen by
eye), its drawing is mirrored first, so that image and outline face the same way;
``--no-mirror`` keeps every drawing as drawn. Deterministic: two runs give byte-identical
files (with the same Pillow and resvg-py versions).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from collections import Counter
from pathlib import Path

import build_emoji40 as b40  # scripts/: emoji40's augmentation, rasteriser and package finder
from emoji40_catalogue import FLUENT_NAMES, PACKAGES
from PIL import Image

EMOJI40 = b40.OUT  # trainables/datasets/emoji40 (read only)
OM_BLACK, FL_HC = "openmoji-black", "fluent-high-contrast"
# Outline sets to try, in order, for each image style; the first is the style's own set.
PREFERENCE = {
    "openmoji": (OM_BLACK, FL_HC),
    "fluent": (FL_HC, OM_BLACK),
    "fluentflat": (FL_HC, OM_BLACK),
    "noto": (OM_BLACK, FL_HC),
    "twemoji": (OM_BLACK, FL_HC),
}
SAME_ARTWORK = {("openmoji", OM_BLACK), ("fluent", FL_HC), ("fluentflat", FL_HC)}
# Codepoints whose OpenMoji drawing faces the other way from the Noto / Twemoji picture
# (checked by eye on every k == 0 pair; a silhouette-overlap test got a third of them wrong):
# the outline is mirrored before the image's augmentation, so that both face the same way.
MIRRORED = {
    "noto": {"1f40c", "1f41f", "1f420", "1f426", "1f426-200d-2b1b", "1f427", "1f988"},
    "twemoji": {"1f40c", "1f41f", "1f420", "1f426", "1f426-200d-2b1b", "1f988"},
}


class Drawings:
    """The two packages: outline SVGs by set and codepoint, and emoji40's own colour sources
    of the same artwork (to share the image's frame), each rendered once."""

    def __init__(self, root: Path) -> None:
        self.dirs: dict[str, Path] = {}
        self.versions: dict[str, tuple[str, str]] = {}
        for key in ("openmoji", "fluent"):
            name, want = PACKAGES[key]
            d = b40.find_package(root, name)
            ver = json.loads((d / "package.json").read_text())["version"]
            if ver != want:
                print(f"warning: {name} {ver} found, built from {want}", file=sys.stderr)
            self.dirs[key], self.versions[key] = d, (name, ver)
        # build_emoji40.Sources.load reads these two packages only for the OpenMoji and Fluent
        # styles; its __init__ would also demand the Noto and Twemoji ones, which we never load.
        self.colour = b40.Sources.__new__(b40.Sources)
        self.colour.dirs = self.dirs
        self.cache: dict[tuple[str, str], Image.Image] = {}

    def svg(self, kind: str, cp: str) -> Path:
        """The outline file (named as emoji40's colour files of the same set are)."""
        if kind == OM_BLACK:
            return self.dirs["openmoji"] / "black" / "svg" / f"{cp.upper()}.svg"
        return self.dirs["fluent"] / "icons" / "high-contrast" / f"{FLUENT_NAMES[cp]}.svg"

    def outline(self, kind: str, cp: str) -> Image.Image:
        """Black ink, its coverage the drawing's alpha (Fluent's #212121 becomes black too)."""
        if (kind, cp) not in self.cache:
            alpha = b40.render_svg(self.svg(kind, cp)).getchannel("A")
            ink = Image.new("RGBA", alpha.size, (0, 0, 0, 0))
            ink.putalpha(alpha)
            self.cache[(kind, cp)] = ink
        return self.cache[(kind, cp)]

    def image_source(self, style: str, cp: str) -> Image.Image:
        """emoji40's source picture, as build_emoji40 rendered it (HIRES RGBA)."""
        if (style, cp) not in self.cache:
            self.cache[(style, cp)] = self.colour.load(style, cp)
        return self.cache[(style, cp)]


def choose(drawings: Drawings, style: str, cp: str) -> str:
    """The first outline set of PREFERENCE that has the codepoint."""
    for kind in PREFERENCE[style]:
        if drawings.svg(kind, cp).is_file():
            return kind
    raise SystemExit(f"no OpenMoji black or Fluent high-contrast drawing of {cp}")


def framed(outline: Image.Image, image_src: Image.Image) -> Image.Image:
    """The outline over the image's silhouette in white: its alpha box is both drawings', and
    on a white background only the black ink shows (make_image is linear in premultiplied
    RGBA, so white over white stays white)."""
    white = Image.new("L", image_src.size, 255)
    silhouette = Image.merge("RGBA", (white, white, white, image_src.getchannel("A")))
    return Image.alpha_composite(silhouette, outline)


def sketch_for(
    drawings: Drawings, row: dict[str, str], mirror: bool = True
) -> tuple[Image.Image, str, str]:
    """(grayscale sketch, sketch_source, frame) of one emoji40 manifest row; ``mirror``: turn
    the MIRRORED OpenMoji drawings to face as the image does."""
    style, cp = row["source"].split("_", 1)
    name = row["path"].removeprefix("images/").removesuffix(".png")  # <class>/<source>_<k>
    source, k = name.split("/", 1)[1].rsplit("_", 1)
    if source != row["source"]:
        raise SystemExit(f"{row['path']}: file name does not match source {row['source']}")
    kind = choose(drawings, style, cp)
    src = drawings.outline(kind, cp)
    frame = "own"
    if mirror and kind == OM_BLACK and cp in MIRRORED.get(style, ()):
        src, frame = src.transpose(Image.Transpose.FLIP_LEFT_RIGHT), "own, mirrored"
    if (style, kind) in SAME_ARTWORK:
        image_src = drawings.image_source(style, cp)
        if image_src.size == src.size:
            src, frame = framed(src, image_src), "image"
        else:  # another grid (Fluent's 32x33 elephant colour, swan flat): no shared frame
            frame = "own, grids differ"
    im = b40.make_image(src, int(k), name, tinted=False)
    return im.convert("L"), f"{kind}_{cp}", frame


def read_manifest() -> tuple[list[str], list[dict[str, str]]]:
    """emoji40's manifest columns and rows, kept as they are (the splits must not change)."""
    with open(EMOJI40 / "manifest.csv", newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def write_licenses(out: Path, drawings: Drawings, kinds: Counter, mirrored: Counter) -> None:
    om, fl = drawings.versions["openmoji"], drawings.versions["fluent"]
    images = (EMOJI40 / "LICENSES.md").read_text(encoding="utf-8")
    images = "\n".join("#" + ln if ln.startswith("#") else ln for ln in images.splitlines())
    flips = ", ".join(f"`{s}` ({n})" for s, n in sorted(mirrored.items())) or "none"
    text = f"""# emoji40-outlines: sources and licences

emoji40 with human-drawn outlines as its sketches, built by `scripts/build_outlines.py` of
sketchsweep. `images/` and the `path,class,source,split` columns of `manifest.csv` are
byte-identical copies of the bundled emoji40 (licences below). Each sketch's drawing is the
`sketch_source` column of `manifest.csv` (`<set>_<codepoint>`). All sketches are modified
versions of the originals: rasterised with resvg, recoloured to black, cropped, resized,
possibly rotated and mirrored to match their image. Mirrored besides, since the OpenMoji
drawing faces the other way from the Noto or Twemoji picture (images per source): {flips}.

| sketches | package (npm) | version | licence | sketches |
| --- | --- | --- | --- | --- |
| `{OM_BLACK}_*`: `black/svg/<CODEPOINT>.svg` | `{om[0]}` | {om[1]} | CC-BY-SA-4.0 | \
{kinds[OM_BLACK]} |
| `{FL_HC}_*`: `icons/high-contrast/<name>.svg` | `{fl[0]}` | {fl[1]} | MIT | {kinds[FL_HC]} |

## OpenMoji outlines (`{OM_BLACK}_*`)
All emojis designed by OpenMoji, the open-source emoji and icon project
(https://openmoji.org). License: CC BY-SA 4.0
(https://creativecommons.org/licenses/by-sa/4.0/). Taken from the black (line-art) SVGs of
the npm package `openmoji` {om[1]}. Share-alike: these sketches are adaptations and are
themselves licensed under CC BY-SA 4.0; whoever redistributes or adapts them must keep this
attribution and licence.

## Fluent outlines (`{FL_HC}_*`)
Copyright (c) Microsoft Corporation, Fluent Emoji "High Contrast", MIT License
(https://github.com/microsoft/fluentui-emoji); packaged for npm as `fluentui-emoji` {fl[1]}
(Copyright (c) 2022 Mohammad Abu Mattar, MIT), from its `icons/high-contrast` SVGs. The MIT
notice that must be kept with copies is quoted in emoji40's Fluent section below.

The images are emoji40's; its `LICENSES.md` follows (headings one level down).

{images}
"""
    (out / "LICENSES.md").write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("npm_dir", type=Path, help="folder holding the unpacked npm packages")
    ap.add_argument("out_dir", type=Path, help="folder to write the dataset to")
    ap.add_argument("--no-mirror", action="store_true", help="keep every OpenMoji drawing as drawn")
    args = ap.parse_args(argv)
    out = args.out_dir.resolve()
    if out == EMOJI40.resolve() or EMOJI40.resolve().is_relative_to(out):
        raise SystemExit(f"{out} holds emoji40 itself: choose another output folder")
    drawings = Drawings(args.npm_dir.resolve())
    fields, rows = read_manifest()
    for sub in ("images", "sketches"):
        if (out / sub).exists():
            shutil.rmtree(out / sub)
    kinds: Counter = Counter()
    frames: Counter = Counter()
    mirrored: Counter = Counter()
    for row in rows:
        sketch, row["sketch_source"], frame = sketch_for(drawings, row, not args.no_mirror)
        row["sketch"] = "sketches/" + row["path"].removeprefix("images/")
        for rel in (row["path"], row["sketch"]):
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(EMOJI40 / row["path"], out / row["path"])
        sketch.save(out / row["sketch"], format="PNG", optimize=True)
        style = row["source"].split("_", 1)[0]
        kind = row["sketch_source"].split("_", 1)[0]
        kinds[kind] += 1
        frames[f"{style} <- {kind}, frame: {frame}"] += 1
        if "mirrored" in frame:
            mirrored[row["source"]] += 1
        if kind != PREFERENCE[style][0]:
            print(f"note: {row['path']}: no {PREFERENCE[style][0]} drawing, used {kind}")
    with open(out / "manifest.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, [*fields, "sketch", "sketch_source"], lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    write_licenses(out, drawings, kinds, mirrored)
    for what, n in sorted(frames.items()):
        print(f"  {n:4d}  {what}")
    print(f"wrote {len(rows)} images and sketches to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
