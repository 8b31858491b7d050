"""Image decoding (Pillow) for textures: PNG, JPEG, WebP, AVIF ... as RGBA codes or floats.
"""
from __future__ import annotations

import io
import warnings

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import DEFAULT_MAX_IMAGE_PIXELS


def decode_image(data: bytes, what: str, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> np.ndarray:
    """(H, W, 4) RGBA from PNG/JPEG/... bytes (alpha 1 when the image has none): uint8 codes for
    8-bit images (kept as codes: 4x less memory than floats, decoded at lookup), float32 in
    [0, 1] for 16-bit ones. Images of more than max_pixels pixels are refused before decoding
    (Pillow reads the size from the header; a small file can hold a huge image)."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow is a dependency
        raise SceneError(f"{what}: textures need Pillow (pip install pillow)") from None
    if Image.MAX_IMAGE_PIXELS is not None and max_pixels > Image.MAX_IMAGE_PIXELS:
        Image.MAX_IMAGE_PIXELS = max_pixels  # Pillow refuses 2x its limit itself: not below ours
    try:
        with warnings.catch_warnings():  # Pillow's own bomb warning: the check below decides
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            image = Image.open(io.BytesIO(data))
    except Image.DecompressionBombError as exc:
        raise SceneError(f"{what}: image too large ({exc}); raise --max-image-pixels to read it") from None
    except Exception as exc:  # Pillow raises many kinds for broken data
        raise SceneError(f"{what}: cannot decode image ({exc})") from None
    with image:
        width, height = image.size
        if width * height > max_pixels:
            raise SceneError(f"{what}: image of {width}x{height} pixels is larger than the limit of "
                             f"{max_pixels:,} pixels (--max-image-pixels)")
        try:
            image.load()
            if image.mode in ("I;16", "I;16B", "I;16L", "I"):  # 16-bit greyscale
                grey = np.asarray(image, dtype=np.float64) / 65535.0
                return np.stack([grey, grey, grey, np.ones_like(grey)], axis=-1).astype(np.float32)
            return np.ascontiguousarray(np.asarray(image.convert("RGBA"), dtype=np.uint8))
        except MemoryError:
            raise SceneError(f"{what}: out of memory decoding a {width}x{height} image") from None
        except Exception as exc:  # Pillow raises many kinds for broken data
            raise SceneError(f"{what}: cannot decode image ({exc})") from None
