"""The pixel grid a vision-language model sees a frame on (Qwen2.5-VL's `smart_resize`).

Qwen2.5-VL's image processor resizes every image so that both sides are multiples of 28
(14-px patches merged 2×2) with the pixel count inside [min_pixels, max_pixels], aspect
ratio kept (`image_processing_qwen2_vl.py:smart_resize`; Ollama's `model/models/qwen25vl`
applies the same rule with min 56·56 and max 28·28·1280 pixels). Its answers are in the
pixels of that image. The scene backend resizes frames to this grid and maps answers
back; the geometry gate sizes the reprojection budget by `model_pixel_scale`, because one
pixel of error in the model's answer is that many frame pixels.

Pure arithmetic; no image handling here.
"""

from __future__ import annotations

import math

__all__ = ["QWEN_FACTOR", "QWEN_MAX_PIXELS", "QWEN_MIN_PIXELS", "model_pixel_scale", "smart_resize"]

#: Qwen2.5-VL's resize rule as Ollama applies it: sides multiples of 28 (patch 14 ×
#: spatial merge 2), at least 56·56 and at most 28·28·1280 pixels.
QWEN_FACTOR = 28
QWEN_MIN_PIXELS = 56 * 56
QWEN_MAX_PIXELS = 28 * 28 * 1280


def _round_half_up(x: float) -> int:
    # Go's math.Round (Ollama) rounds halves away from zero; Python's round() would not.
    return int(math.floor(x + 0.5))


def smart_resize(width: int, height: int, *, factor: int = QWEN_FACTOR, min_pixels: int = QWEN_MIN_PIXELS,
                 max_pixels: int = QWEN_MAX_PIXELS) -> tuple[int, int]:
    """(width, height) the model's processor turns a width×height image into.

    Both sides multiples of `factor`, pixel count in [min_pixels, max_pixels], aspect
    ratio kept as closely as the grid allows (Qwen2.5-VL `smart_resize`).
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if max(width, height) / min(width, height) > 200:
        raise ValueError(f"aspect ratio of {width}x{height} exceeds 200, which Qwen2.5-VL refuses")
    h = max(factor, _round_half_up(height / factor) * factor)
    w = max(factor, _round_half_up(width / factor) * factor)
    if h * w > max_pixels:
        beta = math.sqrt(height * width / max_pixels)
        h = max(factor, math.floor(height / beta / factor) * factor)
        w = max(factor, math.floor(width / beta / factor) * factor)
    elif h * w < min_pixels:
        beta = math.sqrt(min_pixels / (height * width))
        h = math.ceil(height * beta / factor) * factor
        w = math.ceil(width * beta / factor) * factor
    return w, h


def model_pixel_scale(width: int, height: int, **bounds: int) -> float:
    """Frame pixels per model pixel along the coarser axis: how much a pixel of error in
    the model's answer is worth in the frame (≥ 1 means the model sees a coarser grid)."""
    w, h = smart_resize(width, height, **bounds)
    return max(width / w, height / h)
