"""OpenEXR output: the only module that imports OpenEXR.

Images are linear RGB float32, ZIP-compressed, with the render settings as
``pathtracer.*`` header attributes. Files are written to a temporary file in
the target directory and renamed over the target, so an interrupted or failed
write never leaves a truncated EXR.
"""
from __future__ import annotations

import contextlib
import io
import numbers
import os
import sys

import numpy as np
import OpenEXR

from pathtracer.core.errors import PathtracerError
from pathtracer.core.limits import InputLimits
from pathtracer.io.files import atomic_write, read_regular

HEADER_PREFIX = "pathtracer."
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1  # an EXR int attribute is 32 bits


# the channel letters of each named layer (conventional names: Cycles, pbrt's gbuffer, OIDN's
# tools): colours R G B, vectors X Y Z, depth Z; any other layer is RGB
LAYER_CHANNELS = {"albedo": "RGB", "normal": "XYZ", "depth": "Z", "position": "XYZ", "variance": "RGB", "noisy": "RGB"}


def write_exr(path: str, image: np.ndarray, attributes: dict | None = None, layers: dict | None = None) -> None:
    """image : (H, W, 3) float32 linear RGB (the R, G, B channels); layers : {name: (H, W, k)}
    extra layers, channels name.X for the letters X of LAYER_CHANNELS (k of them)."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for key, value in (attributes or {}).items():
        header[HEADER_PREFIX + key] = header_value(value)
    channels = {"RGB": image}
    for name, layer in (layers or {}).items():
        layer = np.asarray(layer, dtype=np.float32).reshape(image.shape[0], image.shape[1], -1)
        letters = LAYER_CHANNELS.get(name, "RGB")
        if layer.shape[2] != len(letters):
            raise ValueError(f"layer {name!r} has {layer.shape[2]} channels, {letters} expected")
        for c, letter in enumerate(letters):
            channels[f"{name}.{letter}"] = np.ascontiguousarray(layer[:, :, c])
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


def header_value(value):
    """An attribute's value as the EXR header stores it, in its natural type: an int (EXR's are 32
    bits: a larger one, such as a 63-bit seed, as its decimal string), a float (32 bits), three
    numbers as a v3f (read back as a tuple of floats), a bool as "true" or "false", anything
    else as its str()."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return int(value) if INT32_MIN <= value <= INT32_MAX else str(int(value))
    if isinstance(value, numbers.Real):
        return float(value)
    if (isinstance(value, (tuple, list, np.ndarray)) and len(value) == 3
            and all(isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) for v in value)):
        return tuple(float(v) for v in value)
    return str(value)


def _typed(value):
    """A header value as read_exr returns it: int and str as stored, a float (32 bits in the file)
    as the shortest decimal that rounds to it (0.1 stays 0.1), a v3f as a tuple of such floats."""
    if isinstance(value, (float, np.floating)):
        return float(str(np.float32(value)))
    if isinstance(value, np.ndarray):
        return tuple(_typed(v) if value.dtype.kind == "f" else v.item() for v in value.ravel())
    return value.item() if isinstance(value, np.generic) else value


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
    """(image (H, W, 3) float32, {attribute: value} of the pathtracer.* header entries, typed as
    write_exr stored them: int, float, str or a tuple of three floats, see _typed).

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
    attributes = {k[len(HEADER_PREFIX):]: _typed(v) for k, v in header.items() if k.startswith(HEADER_PREFIX)}
    return image, attributes


def channel_names(path: str, limits: InputLimits | None = None) -> tuple:
    """The EXR's channel names, sorted ("B", "G", "R", "albedo.B", ...), from its header alone."""
    data = read_regular(path, path, limits or InputLimits())
    try:
        with _quiet_stderr():
            header = OpenEXR.File(io.BytesIO(data), header_only=True).header()
        return tuple(sorted(channel.name for channel in header.get("channels", ())))
    except MemoryError:
        raise PathtracerError(f"{path}: out of memory reading the EXR") from None
    except Exception as exc:  # OpenEXR's own errors
        raise PathtracerError(f"{path}: cannot read EXR ({exc})") from None
