"""Image textures: decoding (Pillow), sRGB to linear, wrap modes and bilinear lookups.

Texture coordinates follow glTF: (0, 0) is the top-left of the image, u to the right, v down.
Texel centres sit at ((i + 0.5) / W, (j + 0.5) / H); a lookup at (u, v) blends the four nearest
texels (bilinear), each index wrapped by the sampler's mode: REPEAT (10497), CLAMP_TO_EDGE
(33071) or MIRRORED_REPEAT (33648).
"""
from __future__ import annotations

import io
import warnings

import numpy as np

from .errors import SceneError
from .files import DEFAULT_MAX_IMAGE_PIXELS

REPEAT, CLAMP, MIRROR = 10497, 33071, 33648
TEXEL_BOUND = 2.0 ** 52


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding of values in [0, 1]."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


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


def _wrap(i: np.ndarray, n: int, mode: int) -> np.ndarray:
    """Texel indices i (int64) wrapped into [0, n) by the sampler mode. For a power-of-two n the
    modulo is i & (n - 1) (two's complement: right for negative i too), 14x faster than np.mod."""
    if mode == CLAMP:
        return np.clip(i, 0, n - 1)
    pow2 = n & (n - 1) == 0
    if mode == MIRROR:
        period = i & (2 * n - 1) if pow2 else np.mod(i, 2 * n)
        return np.where(period < n, period, 2 * n - 1 - period)
    return i & (n - 1) if pow2 else np.mod(i, n)


class Texture:
    """texels : (H, W, C) float32 linear values, or uint8 codes decoded at lookup through a
    per-channel table (sRGB for the colour channels when srgb, code / 255 otherwise);
    wrap_s, wrap_t : sampler modes. Bilinear blending happens on the decoded, linear values."""

    def __init__(self, texels: np.ndarray, wrap_s: int = REPEAT, wrap_t: int = REPEAT, name: str = "",
                 srgb: bool = False, nearest: bool = False):
        texels = np.asarray(texels)
        if texels.dtype == np.uint8:
            self.texels = np.ascontiguousarray(texels)
            codes = np.arange(256) / 255.0
            channels = self.texels.shape[2]
            self.lut = np.stack([srgb_to_linear(codes) if srgb and c < 3 else codes for c in range(channels)]).astype(np.float32)
        else:
            texels = np.ascontiguousarray(texels, dtype=np.float32)
            if srgb:
                texels = texels.copy()
                texels[..., :3] = srgb_to_linear(texels[..., :3])
            self.texels, self.lut = texels, None
        self.height, self.width = self.texels.shape[:2]
        self.wrap_s, self.wrap_t = wrap_s, wrap_t
        self.name = name
        self.nearest = nearest  # glTF magFilter NEAREST: the texel the point falls in, no blending

    def lookup(self, uv: np.ndarray) -> np.ndarray:
        """Bilinear lookup: uv (m, 2) float32 -> (m, C) float32."""
        return self.lookup_cm(uv).T

    def lookup_cm(self, uv: np.ndarray, channels=None) -> np.ndarray:
        """Bilinear lookup, component-major: uv (m, 2) float32 -> (C, m) float32, or only the
        rows of `channels` (a sequence of channel indices). The four texels of every lane are
        gathered at once (RGBA codes as single 4-byte items) and decoded per channel, 2x faster
        than four (m, C) gathers."""
        # texel coordinates, bounded to +-2^52 (exact in int64; beyond it float32 uv carry no texel;
        # fmax/fmin also send NaN, from an overflowing uv transform, to the bound)
        x = np.fmin(np.fmax(uv[:, 0].astype(np.float64) * self.width - 0.5, -TEXEL_BOUND), TEXEL_BOUND)
        y = np.fmin(np.fmax(uv[:, 1].astype(np.float64) * self.height - 0.5, -TEXEL_BOUND), TEXEL_BOUND)
        if self.nearest:
            return self._nearest(x, y, channels)
        # float32 uv cannot hit a texel centre exactly: within 1e-4 texel, snap to it so that
        # centres return their texel's value, not a 1e-7 blend with the neighbour
        for a in (x, y):
            r = np.round(a)
            np.copyto(a, r, where=np.abs(a - r) < 1e-4)
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
        x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
        xa, xb = _wrap(x0, self.width, self.wrap_s), _wrap(x0 + 1, self.width, self.wrap_s)
        ya = _wrap(y0, self.height, self.wrap_t) * self.width
        yb = _wrap(y0 + 1, self.height, self.wrap_t) * self.width
        m = len(x)
        index = np.concatenate([ya + xa, ya + xb, yb + xa, yb + xb])
        n_channels = self.texels.shape[2]
        if self.lut is not None and n_channels == 4:
            codes = np.take(self.texels.reshape(-1).view(np.uint32), index).view(np.uint8).reshape(-1, 4)
        else:
            codes = np.take(self.texels.reshape(-1, n_channels), index, axis=0)
        wanted = range(n_channels) if channels is None else channels
        t = self._decode(codes, wanted).reshape(len(wanted), 4, m)
        gx = 1 - fx
        top = t[:, 0] * gx + t[:, 1] * fx
        bottom = t[:, 2] * gx + t[:, 3] * fx
        return top * (1 - fy) + bottom * fy

    def _nearest(self, x: np.ndarray, y: np.ndarray, channels) -> np.ndarray:
        """(C, m) the decoded texel containing each point: texel floor(x + 1/2), x = u W - 1/2 (its
        centre at x + 1/2 = i + 1/2), wrapped by the sampler's modes."""
        i = _wrap(np.floor(x + 0.5).astype(np.int64), self.width, self.wrap_s)
        j = _wrap(np.floor(y + 0.5).astype(np.int64), self.height, self.wrap_t)
        codes = np.take(self.texels.reshape(-1, self.texels.shape[2]), j * self.width + i, axis=0)
        return self._decode(codes, range(self.texels.shape[2]) if channels is None else channels)

    def _decode(self, codes: np.ndarray, wanted) -> np.ndarray:
        """(len(wanted), k) float32 linear values of channels `wanted` of texel codes (k, C): uint8
        codes through the per-channel table, float texels as they are."""
        out = np.empty((len(wanted), len(codes)), dtype=np.float32)
        for row, c in enumerate(wanted):
            out[row] = codes[:, c] if self.lut is None else np.take(self.lut[c], codes[:, c])
        return out
