"""Numeric limits: the rule for light values (finite, below sqrt(float32 max)) and the limits on
what a scene may read (file bytes, image pixels).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pathtracer.core.errors import SceneError

DEFAULT_MAX_FILE_BYTES = 4 << 30       # 4 GiB: larger than any scene file met in practice
DEFAULT_MAX_IMAGE_PIXELS = 1 << 26     # 8192 x 8192: 256 MiB as RGBA8 codes


@dataclass(frozen=True)
class InputLimits:
    """What the loaders may read: files outside the scene's folder or not, and size caps."""

    allow_outside: bool = False
    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES
    max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS


def parse_size(text: str) -> int:
    """'4096', '64K', '512M', '4G' (powers of 1024) -> bytes; ValueError otherwise."""
    text = str(text).strip()
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}.get(text[-1:].upper(), 1)
    number = text[:-1] if scale > 1 else text
    if not number.isdigit():
        raise ValueError(f"expected a size such as 4096, 512M or 4G, got {text!r}")
    return int(number) * scale


# The numeric rule for lights (docs/usage.md, "Bad input"): radiance, intensities and powers must stay below
# sqrt(float32 max) ~ 1.8e19, so that pixel values *and their squares* (the variance estimate)
# are finite in float32.
POWER_LIMIT = float(np.sqrt(np.finfo(np.float32).max))


def check_power(values, what: str) -> None:
    """The rule for lights (docs/usage.md, "Bad input"), in one place: every value (a radiance, or a power: pi area Le
    per emissive material, 4 pi I per punctual light, 4 pi L for environment radiance) must be
    finite, non-negative and below POWER_LIMIT. `what` names it, e.g. "x.obj: material 'lamp':
    power (pi area Le)"."""
    values = np.asarray(values, dtype=np.float64)
    bad = ~(np.isfinite(values) & (values >= 0) & (values < POWER_LIMIT))  # NaN is bad too
    if not bad.any():
        return
    worst = values[bad].reshape(-1)[0]
    raise SceneError(f"{what} {worst:.4g} must be finite, non-negative and below {POWER_LIMIT:.3g}, so that "
                     "pixel values and their squares fit in float32")
