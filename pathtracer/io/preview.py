"""8-bit sRGB previews of linear HDR images (PNG or JPEG through Pillow): exposure, a tone curve,
the sRGB transfer function.

    display = srgb(curve(2^EV x linear))

Curves (TONEMAPS), applied per channel to linear Rec.709 radiance:

- ``clip``: min(x, 1), values above 1 saturate (what a plain conversion does);
- ``aces``: K. Narkowicz's fit of the ACES reference rendering and output transforms, "ACES
  Filmic Tone Mapping Curve" (2016): f(x) = x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14) on
  0.6 x (the fit's exposure, so that EV 0 matches the film's mid grey), clipped to [0, 1]: a toe,
  a shoulder that rolls highlights off instead of clipping them, f(0) = 0.

Non-finite and negative radiance (neither occurs in a render) map to black, +inf to white.
"""
from __future__ import annotations

import os

import numpy as np

from pathtracer.io.files import atomic_write

TONEMAPS = ("clip", "aces")
FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}  # suffix -> Pillow format
JPEG_QUALITY = 95
ACES_EXPOSURE = 0.6  # Narkowicz's fit expects its input scaled by 0.6


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 transfer function on values clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def aces_fitted(x: np.ndarray) -> np.ndarray:
    """Narkowicz 2016: x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14), clipped to [0, 1]."""
    x = ACES_EXPOSURE * x
    with np.errstate(invalid="ignore"):  # inf / inf at +inf: white
        y = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)
    return np.where(np.isnan(y), 1.0, np.clip(y, 0.0, 1.0))


def display(image: np.ndarray, exposure: float = 0.0, tonemap: str = "clip") -> np.ndarray:
    """(H, W, 3) linear RGB -> (H, W, 3) uint8 sRGB: srgb(curve(2^exposure x image))."""
    if tonemap not in TONEMAPS:
        raise ValueError(f"tonemap must be one of {', '.join(TONEMAPS)} (got {tonemap!r})")
    x = np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0, posinf=np.inf, neginf=0.0)
    x = np.maximum(x, 0.0) * 2.0 ** float(exposure)
    mapped = aces_fitted(x) if tonemap == "aces" else np.minimum(x, 1.0)
    return np.round(linear_to_srgb(mapped) * 255.0).astype(np.uint8)


def preview_format(path: str) -> str:
    """The Pillow format a preview path's suffix asks for; ValueError for other suffixes."""
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path!r}: a preview must end in {', '.join(FORMATS)}")
    return FORMATS[suffix]


def write_preview(path: str, image: np.ndarray, exposure: float = 0.0, tonemap: str = "clip") -> None:
    """Writes display(image, exposure, tonemap) to path atomically, in the format of its suffix."""
    from PIL import Image
    fmt = preview_format(path)
    picture = Image.fromarray(display(image, exposure, tonemap), mode="RGB")
    options = {"quality": JPEG_QUALITY, "subsampling": 0} if fmt == "JPEG" else {}  # 4:4:4 chroma
    atomic_write(path, lambda tmp: picture.save(tmp, format=fmt, **options))


def png_bytes(image: np.ndarray, exposure: float = 0.0, tonemap: str = "clip") -> bytes:
    """display(image, exposure, tonemap) encoded as PNG, in memory (a notebook's picture)."""
    import io

    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(display(image, exposure, tonemap), mode="RGB").save(buffer, format="PNG")
    return buffer.getvalue()


class Picture:
    """A linear HDR image that shows itself in Jupyter and IPython (_repr_png_: the preview's
    tone mapping, exposure and tonemap as write_preview's); pathtracer.show() makes one."""

    def __init__(self, image: np.ndarray, exposure: float = 0.0, tonemap: str = "clip", name: str = "") -> None:
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"a picture is an (H, W, 3) image (got shape {image.shape})")
        if tonemap not in TONEMAPS:
            raise ValueError(f"tonemap must be one of {', '.join(TONEMAPS)} (got {tonemap!r})")
        self.image, self.exposure, self.tonemap, self.name = image, float(exposure), tonemap, name

    def _repr_png_(self) -> bytes:
        return png_bytes(self.image, self.exposure, self.tonemap)

    def __repr__(self) -> str:
        height, width = self.image.shape[:2]
        return f"<Picture {self.name + ' ' if self.name else ''}{width}x{height}, exposure {self.exposure:g} EV, {self.tonemap}>"
