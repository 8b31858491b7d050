"""Image error metrics: the project's one place for them (``pathtracer compare``, the benchmarks).

Images are (H, W, 3) linear RGB arrays, I the test image and R its reference; every figure is
computed in float64 (the inputs are converted first), except FLIP, which runs in flip-evaluator's
own float32. Pixels: ``nonfinite_count`` counts the test image's pixels with a NaN or infinite
channel; ``image_metrics`` computes every other metric over the pixels finite (all three channels)
in both images. ``mse`` and ``relmse`` themselves take every value they are given (a NaN gives NaN),
so that ``relmse`` stays the benchmarks' figure bit for bit; ``mean_ratio`` and
``worst_block_bias`` leave out the pixels not finite in both themselves.

- ``mse`` = mean((I - R)^2) over pixels and channels.
- ``relmse`` = mean((I - R)^2 / (R^2 + 0.01)) over pixels and channels (the 0.01 keeps dark pixels
  from dominating).
- ``mean_ratio`` = sum(I) / sum(R) over pixels and channels: the ratio of the images' means,
  1 when the test image is as bright as the reference overall.
- ``worst_block_bias`` = max over blocks b of |mean_b(I) - mean_b(R)| / mean_b(R), mean_b over a
  block's pixels and channels: a bias localised to a region that noise of zero mean does not have.
- ``flip_error``: the mean of NVIDIA's HDR-FLIP error map (Andersson et al. 2021), through the
  optional flip-evaluator package (the ``flip`` extra).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.errors import PathtracerError
from pathtracer.io.files import atomic_write

RELMSE_EPSILON = 1e-2  # relMSE's denominator R^2 + 0.01
BLOCK = 16  # worst_block_bias's block side, in pixels
FLIP_INSTALL_HINT = "pip install 'pathtracer[flip]'"

# the error map's scale: per-pixel relative error |I - R| / (|R| + 0.01), the mean of the three
# channels, on a log10 scale from ERROR_MAP_RANGE[0] (and below, the darkest colour) to
# ERROR_MAP_RANGE[1] (and above, the brightest) through VIRIDIS
ERROR_MAP_RANGE = (1e-3, 10.0)
# matplotlib's viridis (perceptually uniform) at 0, 1/9, ..., 1, sRGB 8 bits; linearly interpolated
VIRIDIS = np.array([(0x44, 0x01, 0x54), (0x48, 0x28, 0x78), (0x3E, 0x4A, 0x89), (0x31, 0x68, 0x8E),
                    (0x26, 0x82, 0x8E), (0x1F, 0x9E, 0x89), (0x35, 0xB7, 0x79), (0x6D, 0xCD, 0x59),
                    (0xB4, 0xDE, 0x2C), (0xFD, 0xE7, 0x25)], dtype=np.float64)
NONFINITE_COLOUR = (255, 0, 255)  # magenta, outside viridis: a pixel not finite in either image


def mse(image, reference) -> float:
    """mean((I - R)^2) over every value given, in float64."""
    return float(np.mean((np.asarray(image, dtype=np.float64) - np.asarray(reference, dtype=np.float64)) ** 2))


def relmse(image, reference) -> float:
    """mean((I - R)^2 / (R^2 + 0.01)) of an image against its reference, over every value given.

    The benchmarks' figure (pdf_conventions, lights, vs_mitsuba, guiding), bit for bit: the image
    in float64; the reference as given (every benchmark passes a float64 one)."""
    return float(np.mean((image.astype(np.float64) - reference) ** 2 / (reference ** 2 + RELMSE_EPSILON)))


def finite_pixels(image, reference) -> np.ndarray:
    """(H, W) bool: the pixels whose three channels are finite in both images."""
    return np.isfinite(image).all(axis=-1) & np.isfinite(reference).all(axis=-1)


def nonfinite_count(image) -> int:
    """The pixels of an image with at least one NaN or infinite channel."""
    return int(np.count_nonzero(~np.isfinite(image).all(axis=-1)))


def mean_ratio(image, reference) -> float:
    """sum(I) / sum(R) over the pixels finite in both and their three channels, in float64: the
    ratio of the two images' mean brightness (NaN when that sum of R is 0)."""
    finite = finite_pixels(image, reference)
    total_test = np.sum(np.asarray(image, dtype=np.float64)[finite])
    total_reference = np.sum(np.asarray(reference, dtype=np.float64)[finite])
    return float(total_test / total_reference) if total_reference != 0 else float("nan")


def block_means(image, block=BLOCK):
    """(H // block, W // block, 3): the mean of each whole block x block tile of an (H, W, 3) image,
    tiles from the top-left corner; the rows and columns past the last whole tile are left out
    (benchmarks/vs_mitsuba.py's agreement check)."""
    h, w = image.shape[:2]
    return image[:h - h % block, :w - w % block].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))


def _block_sums(values: np.ndarray, block: int) -> np.ndarray:
    """(ceil(H / block), ceil(W / block)): the sum of an (H, W) array over each block x block tile
    from the top-left corner, the tiles of the last row and column as far as the image goes."""
    h, w = values.shape
    rows, cols = -(-h // block), -(-w // block)
    padded = np.zeros((rows * block, cols * block))
    padded[:h, :w] = values
    return padded.reshape(rows, block, cols, block).sum(axis=(1, 3))


def block_biases(image, reference, block=BLOCK) -> np.ndarray:
    """(ceil(H / block), ceil(W / block)): each block's relative bias
    |mean_b(I) - mean_b(R)| / mean_b(R), mean_b over the block's pixels finite in both images and
    their three channels, in float64. Blocks tile the image from its top-left corner; those of
    the last row and column hold what is left (fewer pixels), so every pixel is in one block.
    NaN for a block without a finite pixel or whose reference mean is not positive (0 for a
    black region: a relative bias is undefined there; mse and relmse still see it)."""
    finite = finite_pixels(image, reference)
    test_sums = _block_sums(np.where(finite, np.asarray(image, dtype=np.float64).sum(axis=-1), 0.0), block)
    reference_sums = _block_sums(np.where(finite, np.asarray(reference, dtype=np.float64).sum(axis=-1), 0.0), block)
    values = 3.0 * _block_sums(finite.astype(np.float64), block)  # values (pixels x 3 channels) per block
    with np.errstate(divide="ignore", invalid="ignore"):
        test_means, reference_means = test_sums / values, reference_sums / values
        bias = np.abs(test_means - reference_means) / reference_means
    return np.where((values > 0) & (reference_means > 0), bias, np.nan)


def _worst(biases: np.ndarray) -> tuple:
    """(the largest block bias, (row, column) of that block), or (NaN, None) when none is defined."""
    if np.all(np.isnan(biases)):
        return float("nan"), None
    where = np.unravel_index(int(np.nanargmax(biases)), biases.shape)
    return float(biases[where]), (int(where[0]), int(where[1]))


def worst_block_bias(image, reference, block=BLOCK) -> float:
    """max over blocks of block_biases(image, reference, block): the worst block's relative bias
    (NaN when no block has a finite pixel and a positive reference mean)."""
    return _worst(block_biases(image, reference, block))[0]


def image_metrics(image, reference, block=BLOCK, with_flip=False) -> dict:
    """Every metric of one test image against its reference, the keys of ``pathtracer compare
    --json``: mse, relmse, mean_ratio, worst_block_bias over the pixels finite in both;
    worst_block [y, x], the top-left pixel of the worst block (None if none); block, its side;
    nonfinite, the test image's non-finite pixels; compared_pixels, the pixels finite in both;
    flip, the mean HDR-FLIP error when with_flip (see flip_error), else None. NaN where a figure is
    undefined (no pixel compared, a black reference)."""
    if image.shape != reference.shape:
        raise ValueError(f"the images differ in shape: {image.shape} and {reference.shape}")
    finite = finite_pixels(image, reference)
    test, ref = np.asarray(image, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    compared = int(np.count_nonzero(finite))
    bias, worst = _worst(block_biases(test, ref, block))
    return {"mse": mse(test[finite], ref[finite]) if compared else float("nan"),
            "relmse": relmse(test[finite], ref[finite]) if compared else float("nan"),
            "mean_ratio": mean_ratio(test, ref), "worst_block_bias": bias,
            "worst_block": None if worst is None else [worst[0] * block, worst[1] * block], "block": block,
            "nonfinite": nonfinite_count(image), "compared_pixels": compared,
            "flip": flip_error(image, reference)[0] if with_flip else None}


# ------------------------------------------------------------------------------ FLIP


def flip_version() -> str | None:
    """flip-evaluator's installed version, None if it is not installed."""
    from importlib import metadata
    try:
        return metadata.version("flip-evaluator")
    except metadata.PackageNotFoundError:
        return None


def require_flip():
    """The flip_evaluator module; PathtracerError with the install hint if it cannot be imported."""
    try:
        import flip_evaluator
    except (ImportError, OSError) as exc:  # OSError: its compiled extension did not load
        detail = "" if isinstance(exc, ModuleNotFoundError) else f" ({exc})"
        raise PathtracerError(f"FLIP needs NVIDIA's flip-evaluator package, which cannot be imported{detail}: "
                              f"{FLIP_INSTALL_HINT}") from None
    return flip_evaluator


def _flip_input(image) -> np.ndarray:
    """An image as HDR-FLIP takes it: contiguous (H, W, 3) float32, non-finite values and
    negatives as 0 (FLIP filters the image, so a pixel cannot be left out)."""
    values = np.nan_to_num(np.asarray(image, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    return np.ascontiguousarray(np.maximum(values, 0.0), dtype=np.float32)


def flip_error(image, reference) -> tuple:
    """(mean HDR-FLIP error, FLIP's magma error map (H, W, 3) float32 in [0, 1]) of a linear HDR
    test image against its reference: flip_evaluator.evaluate(reference, test, "HDR") with its
    defaults (67 pixels per degree, ACES tone mapper, exposures chosen from the reference), as
    flip-evaluator's own `flip -r REF.exr -t TEST.exr` computes it."""
    flip_evaluator = require_flip()
    error_map, mean, _parameters = flip_evaluator.evaluate(_flip_input(reference), _flip_input(image), "HDR")
    return float(mean), np.asarray(error_map, dtype=np.float32)


# ------------------------------------------------------------------------------ error map


def relative_error(image, reference) -> np.ndarray:
    """(H, W) per-pixel relative error: the mean over the three channels of |I - R| / (|R| + 0.01),
    in float64; NaN where either image has a non-finite channel."""
    test, ref = np.asarray(image, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        error = np.mean(np.abs(test - ref) / (np.abs(ref) + RELMSE_EPSILON), axis=-1)
    return np.where(finite_pixels(image, reference), error, np.nan)


def error_picture(image, reference) -> np.ndarray:
    """(H, W, 3) uint8 false colour of relative_error: t = (log10 e - log10 1e-3) / (log10 10 -
    log10 1e-3), e clipped to ERROR_MAP_RANGE, so t = 0 at 1e-3 and below and t = 1 at 10 and
    above, each decade a quarter of the scale, through VIRIDIS; NONFINITE_COLOUR where e is NaN."""
    error = relative_error(image, reference)
    low, high = np.log10(ERROR_MAP_RANGE[0]), np.log10(ERROR_MAP_RANGE[1])
    t = (np.log10(np.clip(np.nan_to_num(error, nan=ERROR_MAP_RANGE[0]), *ERROR_MAP_RANGE)) - low) / (high - low)
    anchors = np.linspace(0.0, 1.0, len(VIRIDIS))
    colour = np.stack([np.interp(t, anchors, VIRIDIS[:, c]) for c in range(3)], axis=-1)
    colour[np.isnan(error)] = NONFINITE_COLOUR
    return np.round(colour).astype(np.uint8)


def flip_picture(flip_map) -> np.ndarray:
    """FLIP's magma error map (values in [0, 1]) as (H, W, 3) uint8: round(255 x value)."""
    return np.round(np.clip(np.asarray(flip_map, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)


def write_error_map(path: str, image, reference, flip_map=None) -> None:
    """Write the error map of a test image against its reference to path as a PNG, atomically:
    flip_picture(flip_map) when a FLIP map is given, else error_picture(image, reference)."""
    from PIL import Image
    if not str(path).lower().endswith(".png"):
        raise ValueError(f"{path!r}: an error map is a PNG (.png)")
    pixels = flip_picture(flip_map) if flip_map is not None else error_picture(image, reference)
    picture = Image.fromarray(np.ascontiguousarray(pixels))  # (H, W, 3) uint8: RGB
    atomic_write(str(path), lambda tmp: picture.save(tmp, format="PNG"))
