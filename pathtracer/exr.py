"""OpenEXR output: the only module that imports OpenEXR.

Images are linear RGB float32, ZIP-compressed, with the render settings as
``pathtracer.*`` header attributes. Files are written to a temporary file in
the target directory and renamed over the target, so an interrupted or failed
write never leaves a truncated EXR.
"""
from __future__ import annotations

import numpy as np
import OpenEXR

from .files import atomic_write

HEADER_PREFIX = "pathtracer."


def write_exr(path: str, image: np.ndarray, attributes: dict | None = None, layers: dict | None = None) -> None:
    """image : (H, W, 3) float32 linear RGB; layers : {name: (H, W, 3)} extra RGB layers."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for key, value in (attributes or {}).items():
        header[HEADER_PREFIX + key] = str(value)
    channels = {"RGB": image}
    for name, layer in (layers or {}).items():
        layer = np.ascontiguousarray(layer, dtype=np.float32)
        for c, letter in enumerate("RGB"):
            channels[f"{name}.{letter}"] = np.ascontiguousarray(layer[:, :, c])
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


def read_exr(path: str):
    """(image (H, W, 3) float32, {attribute: str} of the pathtracer.* header entries)."""
    exr = OpenEXR.File(path)
    image = np.asarray(exr.channels()["RGB"].pixels, dtype=np.float32)
    attributes = {k[len(HEADER_PREFIX):]: v for k, v in exr.header().items() if k.startswith(HEADER_PREFIX)}
    return image, attributes
