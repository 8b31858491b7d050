"""OpenEXR output: the only module that imports OpenEXR.

Images are linear RGB float32, ZIP-compressed, with the render settings as
``pathtracer.*`` header attributes. Files are written to a temporary file in
the target directory and renamed over the target, so an interrupted or failed
write never leaves a truncated EXR.
"""
from __future__ import annotations

import contextlib
import io
import os
import sys

import numpy as np
import OpenEXR

from .errors import PathtracerError
from .files import InputLimits, atomic_write, read_regular

HEADER_PREFIX = "pathtracer."


# the channel letters of each named layer (conventional names: Cycles, pbrt's gbuffer, OIDN's
# tools): colours R G B, vectors X Y Z, depth Z; any other layer is RGB
LAYER_CHANNELS = {"albedo": "RGB", "normal": "XYZ", "depth": "Z", "position": "XYZ", "variance": "RGB", "noisy": "RGB"}


def write_exr(path: str, image: np.ndarray, attributes: dict | None = None, layers: dict | None = None) -> None:
    """image : (H, W, 3) float32 linear RGB (the R, G, B channels); layers : {name: (H, W, k)}
    extra layers, channels name.X for the letters X of LAYER_CHANNELS (k of them)."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for key, value in (attributes or {}).items():
        header[HEADER_PREFIX + key] = str(value)
    channels = {"RGB": image}
    for name, layer in (layers or {}).items():
        layer = np.asarray(layer, dtype=np.float32).reshape(image.shape[0], image.shape[1], -1)
        letters = LAYER_CHANNELS.get(name, "RGB")
        if layer.shape[2] != len(letters):
            raise ValueError(f"layer {name!r} has {layer.shape[2]} channels, {letters} expected")
        for c, letter in enumerate(letters):
            channels[f"{name}.{letter}"] = np.ascontiguousarray(layer[:, :, c])
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


@contextlib.contextmanager
def _quiet_stderr():
    """OpenEXR's C library reports corrupt chunks on file descriptor 2 itself, before the Python
    exception that read_exr turns into one error line: silence the descriptor meanwhile."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no real descriptor 2 (embedded interpreters)
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def read_exr(path: str, limits: InputLimits | None = None):
    """(image (H, W, 3) float32, {attribute: str} of the pathtracer.* header entries).

    Reads RGB or RGBA images (alpha dropped) and single-channel ones (as grey). The file must be
    a regular file within limits.max_file_bytes, its data window within limits.max_image_pixels
    (read from the header before the pixels are decoded)."""
    limits = limits or InputLimits()
    data = read_regular(path, path, limits)
    try:
        with _quiet_stderr():
            header = OpenEXR.File(io.BytesIO(data), header_only=True).header()
            lo, hi = (np.asarray(corner, dtype=np.int64) for corner in header["dataWindow"])
            width, height = (hi - lo + 1).tolist()
            if width <= 0 or height <= 0:
                raise PathtracerError(f"{path}: the EXR's data window is empty ({width}x{height})")
            if width * height > limits.max_image_pixels:
                raise PathtracerError(f"{path}: EXR image of {width}x{height} pixels is larger than the limit of "
                                      f"{limits.max_image_pixels:,} pixels (--max-image-pixels)")
            exr = OpenEXR.File(io.BytesIO(data))
            channels = exr.channels()
            if "RGB" in channels or "RGBA" in channels:
                image = np.asarray(channels.get("RGB", channels.get("RGBA")).pixels, dtype=np.float32)[..., :3]
            elif len(channels) == 1:
                grey = np.asarray(next(iter(channels.values())).pixels, dtype=np.float32)
                image = np.repeat(grey.reshape(grey.shape[0], grey.shape[1], 1), 3, axis=2)
            else:
                raise PathtracerError(f"{path}: expected an RGB EXR, found channels {', '.join(channels) or 'none'}")
            header = exr.header()
    except PathtracerError:
        raise
    except MemoryError:
        raise PathtracerError(f"{path}: out of memory reading the EXR") from None
    except Exception as exc:  # OpenEXR raises RuntimeError (and others) with its own message
        raise PathtracerError(f"{path}: cannot read EXR ({exc})") from None
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] * image.shape[1] == 0:
        raise PathtracerError(f"{path}: expected an RGB EXR image, got an array of shape {image.shape}")
    attributes = {k[len(HEADER_PREFIX):]: v for k, v in header.items() if k.startswith(HEADER_PREFIX)}
    return image, attributes
