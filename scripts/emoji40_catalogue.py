"""What the bundled emoji40 dataset is made of: its classes and their codepoints, the npm
packages and versions it is drawn from, and its licence text (scripts/build_emoji40.py)."""

from __future__ import annotations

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
