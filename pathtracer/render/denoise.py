"""Denoising with Intel Open Image Denoise (OIDN) on the CPU: the only module that imports pyoidn,
an optional dependency (the `denoise` extra: pip install 'pathtracer[denoise]').

denoise(result) follows OIDN's recommended use for final frames: the albedo and normal AOVs are
first denoised by filters of their own (each "RT" filter with only that image as input), then the
beauty is filtered with those clean auxiliary images (cleanAux, so OIDN trusts them and keeps the
detail they hold) in HDR mode (the image is linear radiance, not limited to [0, 1]). The result
holds the denoised image as its image, the noisy one as the AOV layer "noisy", and records the
denoising in its settings (the EXR header): denoised, oidn_version, denoise_seconds.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from pathtracer.core.errors import PathtracerError

#: the AOV layers denoise() guides OIDN with; render with them (RenderSettings(aovs=NEEDED_AOVS))
NEEDED_AOVS = ("albedo", "normal")
NOISY_LAYER = "noisy"  # the AOV layer (EXR noisy.R/G/B) that keeps the image as rendered
INSTALL_HINT = "pip install 'pathtracer[denoise]'"
QUALITIES = ("high", "balanced", "fast")  # OIDN_QUALITY_*: high is OIDN's choice for final frames


def require_oidn():
    """The pyoidn module, after checking that OIDN can run here: PathtracerError if pyoidn (or
    its OIDN library) cannot be loaded or OIDN does not support this CPU. Cheap (no device), so
    the CLI calls it before it reads the scene, not after minutes of rendering."""
    try:
        import pyoidn
    except (ImportError, OSError) as exc:  # OSError: the bundled OIDN library did not load
        detail = "" if isinstance(exc, ModuleNotFoundError) else f" ({exc})"
        raise PathtracerError(f"denoising (--denoise) needs Intel Open Image Denoise through the pyoidn package, "
                              f"which cannot be imported{detail}: {INSTALL_HINT}") from None
    if not pyoidn.Device.is_cpu_available():
        raise PathtracerError("denoising (--denoise): Open Image Denoise does not support this CPU (it needs x86-64 "
                              "with SSE4.1, or ARM64)")
    return pyoidn


def denoise(result, quality: str = "high"):
    """A copy of the RenderResult `result` (rendered with the albedo and normal AOVs) whose image
    is denoised by OIDN on the CPU; the noisy image becomes the layer "noisy" and the settings
    record denoised, oidn_version and denoise_seconds. The variance layer and relative_error, if
    used, still describe the noisy render (OIDN estimates no error). PathtracerError if pyoidn
    is missing, the AOVs are absent, the result is already denoised, or OIDN fails."""
    missing = [name for name in NEEDED_AOVS if name not in result.aovs]
    if missing:
        raise PathtracerError(f"denoising needs the {' and '.join(missing)} AOV(s): render with "
                              f"aovs={','.join(NEEDED_AOVS)!r}")
    if NOISY_LAYER in result.aovs:
        raise PathtracerError("this render is already denoised (it has a 'noisy' layer)")
    start = time.perf_counter()
    image, version = denoise_image(result.image, result.aovs["albedo"], result.aovs["normal"], quality)
    settings = dict(result.settings, denoised="true", oidn_version=version,
                    denoise_seconds=round(time.perf_counter() - start, 3))
    aovs = dict(result.aovs, **{NOISY_LAYER: result.image})
    return dataclasses.replace(result, image=image, aovs=aovs, settings=settings)


def denoise_image(color, albedo, normal, quality: str = "high") -> tuple:
    """(denoised color (H, W, 3) float32, the OIDN library's version "major.minor.patch"): color
    linear HDR radiance, albedo and normal the (noisy) first-hit AOVs of the same shape, all
    prefiltered as above on a CPU device created (and released) for this call."""
    if quality not in QUALITIES:
        raise ValueError(f"quality must be one of {', '.join(QUALITIES)} (got {quality!r})")
    pyoidn = require_oidn()
    images = [_float3(image, name, np.shape(color)) for image, name in
              ((color, "color"), (albedo, "albedo"), (normal, "normal"))]
    quality_code = getattr(pyoidn, f"OIDN_QUALITY_{quality.upper()}")
    device = pyoidn.Device(pyoidn.OIDN_DEVICE_TYPE_CPU)
    try:
        _check(device, "creating the CPU device")
        device.commit()
        _check(device, "committing the CPU device")
        version = device.get_int("version")  # major * 10000 + minor * 100 + patch
        clean_albedo = _run_filter(pyoidn, device, {"albedo": images[1]}, quality_code)
        clean_normal = _run_filter(pyoidn, device, {"normal": images[2]}, quality_code)
        beauty = {"color": images[0], "albedo": clean_albedo, "normal": clean_normal}
        denoised = _run_filter(pyoidn, device, beauty, quality_code, {"hdr": True, "cleanAux": True})
    finally:
        device.release()
    return denoised, f"{version // 10000}.{version // 100 % 100}.{version % 100}"


def _float3(image, name: str, shape: tuple) -> np.ndarray:
    """image as the C-contiguous (H, W, 3) float32 array OIDN reads in place (FLOAT3 pixels)."""
    array = np.ascontiguousarray(image, dtype=np.float32)
    if array.ndim != 3 or array.shape[2] != 3 or array.shape != tuple(shape):
        raise ValueError(f"{name} must be an (H, W, 3) image like the color {tuple(shape)} (got {array.shape})")
    return array


def _run_filter(pyoidn, device, inputs: dict, quality_code: int, flags: dict | None = None) -> np.ndarray:
    """One "RT" filter run on `device`: inputs {OIDN image name: (H, W, 3) float32}, boolean
    parameters `flags` (hdr, cleanAux); returns its output image (a new array)."""
    output = np.empty_like(next(iter(inputs.values())))
    oidn_filter = pyoidn.Filter(device, pyoidn.OIDN_FILTER_TYPE_RT)
    try:
        _check(device, "creating the RT filter")
        for name, image in inputs.items():
            oidn_filter.set_image(name, image, pyoidn.OIDN_FORMAT_FLOAT3)
        oidn_filter.set_image(pyoidn.OIDN_IMAGE_OUTPUT, output, pyoidn.OIDN_FORMAT_FLOAT3)
        for name, value in (flags or {}).items():
            oidn_filter.set_bool(name, value)
        oidn_filter.set_quality(quality_code)
        oidn_filter.commit()
        _check(device, f"setting up the filter for {', '.join(inputs)}")
        oidn_filter.execute()
        _check(device, f"denoising {', '.join(inputs)}")
    finally:
        oidn_filter.release()
    return output


def _check(device, doing: str) -> None:
    """PathtracerError with OIDN's message if the device reports an error (reading it clears it)."""
    message = device.get_error()
    if message is not None:
        raise PathtracerError(f"Open Image Denoise failed {doing}: {message}")
