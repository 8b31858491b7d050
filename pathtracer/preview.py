"""sRGB 8-bit PNG previews, written with zlib alone (no imaging dependency)."""
from __future__ import annotations

import struct
import zlib

import numpy as np

from .files import atomic_write


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 transfer function on values clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def png_bytes(image: np.ndarray, exposure: float = 0.0) -> bytes:
    """image : (H, W, 3) linear RGB -> PNG file contents (8-bit sRGB)."""
    scaled = np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0, posinf=1.0) * 2.0 ** exposure
    rgb = np.round(linear_to_srgb(scaled) * 255.0).astype(np.uint8)
    height, width = rgb.shape[:2]
    raw = np.concatenate([np.zeros((height, 1), np.uint8), rgb.reshape(height, width * 3)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)) + chunk(b"IEND", b""))


def write_png(path: str, image: np.ndarray, exposure: float = 0.0) -> None:
    data = png_bytes(image, exposure)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as handle:
            handle.write(data)

    atomic_write(path, write)
