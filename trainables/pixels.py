"""Pixels: decoding image files, resizing, and the line extractors (XDoG, Canny) of f_S."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from trainables.errors import DataError

SKETCH_BASE = 128
"""Side at which XDoG/Canny run (their parameters are tuned for it); the result is resized."""
_GAMMA2 = ((np.arange(256, dtype=np.float32) / 255) ** 2).astype(np.float32)


def sketch_of(image_rgb: np.ndarray, method: str) -> np.ndarray:
    """Line drawing of an RGB uint8 [H, W, 3] image: uint8 [H, W], white lines on black."""
    if method == "xdog":
        lines = _xdog(image_rgb)
    elif method == "canny":
        gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY)
        lines = cv2.Canny(cv2.GaussianBlur(gray, (0, 0), 0.7), 50, 150) > 0
    else:
        raise DataError(f"unknown line extractor {method!r}: use 'xdog' or 'canny'")
    min_area = max(2, round(6 * (image_rgb.shape[0] / SKETCH_BASE) ** 2))
    return _drop_specks(lines, min_area)


def decode(path: Path, flags: int) -> np.ndarray:
    try:
        data = np.fromfile(path, np.uint8)
    except OSError:
        raise DataError(
            f"cannot read image {path}: check the file exists and is readable"
        ) from None
    image = cv2.imdecode(data, flags) if data.size else None
    if image is None:
        raise DataError(f"image {path} is corrupt or not an image: replace or delete the file")
    return image


def read_rgb(path: Path) -> np.ndarray:
    """uint8 [H, W, 3] RGB; transparent pixels composited onto white."""
    image = decode(path, cv2.IMREAD_UNCHANGED)
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        alpha = image[..., 3:].astype(np.float32) / 255
        image = (image[..., :3] * alpha + 255 * (1 - alpha)).round().astype(np.uint8)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def fit(image: np.ndarray, size: int) -> np.ndarray:
    """Resize to size x size (squashing, as the reference does); area filter when shrinking."""
    if image.shape[:2] == (size, size):
        return image
    shrink = image.shape[0] > size or image.shape[1] > size
    mode = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return cv2.resize(image, (size, size), interpolation=mode)


def _xdog(
    image_rgb: np.ndarray, sigma: float = 0.8, k: float = 1.6, eps: float = -0.015
) -> np.ndarray:
    """Thresholded difference of Gaussians: bool [H, W], True on the darker side of edges.

    Per colour channel (edges between colours of one brightness count) on gamma-2 intensities
    (pale shapes on white still outline); tuned on 128 px Noto and Twemoji emoji.
    """
    f = _GAMMA2[image_rgb]  # float32 [H, W, 3]
    dog = cv2.GaussianBlur(f, (0, 0), sigma) - cv2.GaussianBlur(f, (0, 0), sigma * k)
    return np.minimum(np.minimum(dog[..., 0], dog[..., 1]), dog[..., 2]) < eps


def _drop_specks(lines: np.ndarray, min_area: int) -> np.ndarray:
    """uint8 [H, W] 0/255 of ``lines`` without connected specks smaller than ``min_area``."""
    _, comp, stats, _ = cv2.connectedComponentsWithStats(lines.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_area
    keep[0] = False  # the background component
    return (keep.astype(np.uint8) * 255)[comp]
