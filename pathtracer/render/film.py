"""Pixel accumulation in float64.

Sample values are float32 radiance; sums are float64 so that 10^7 samples in
one pixel keep their precision (a float32 sum stops growing once it is 2^24
times a sample). Samples are box-filtered: the pixel value is the mean.

Layout: component-major like the rest of the renderer, (3, H*W) float64 with pixel p = y * W + x;
image(), variance_of_mean() and paired_error_variance() return the (H, W, 3) float32 images that
users and EXR files want.
"""
from __future__ import annotations

import numpy as np

# The image in tiles of this many consecutive pixels (the last one shorter): no batch of a pass
# crosses a tile's edge (render/passes.py), so a tile's sums are the same whether one film adds its
# batches or the tile's own film on a cluster worker does (render/cluster_film.py). 2^18 pixels:
# 12 MiB of float64 sums, ~0.3 s of one thread a sample per pixel, one cluster task's worth
# (cluster.TASK_LANES); a 3840x2160 image is 32 tiles, one of 512x512 or less is one.
TILE_PIXELS = 1 << 18


def tiles(n_pixels: int) -> list:
    """The pixel ranges [t0, t1) of the tiles of an image of n_pixels pixels."""
    return [(t0, min(t0 + TILE_PIXELS, n_pixels)) for t0 in range(0, n_pixels, TILE_PIXELS)]


def relative_error_of(sums: list) -> float:
    """The estimated relative RMS error sqrt(sum var / sum mean^2) from per-tile (sum of the pixel
    means' variances, sum of their squares) in tile order (Film.error_sums): inf where the image is
    black but not its variance."""
    variance, power = 0.0, 0.0
    for v, p in sums:
        variance += v
        power += p
    if power <= 0:
        return float("inf") if variance != 0 else 0.0
    return float(np.sqrt(variance / power))


class Film:
    """sum, sum_sq : (3, H*W) float64, component-major; samples : int, per pixel (every pixel gets
    the same, but for a pass a time limit cut: extra, counts()); aov_sum : (k, H*W) float64 sums of
    per-sample AOV rows, or None."""

    def __init__(self, width: int, height: int, paired: bool = False, aov_rows: int = 0) -> None:
        """paired: also sum the samples with odd sample numbers (for paired_error_variance);
        aov_rows: rows of per-sample AOV values to average (path.AOV_ROWS), 0 for none."""
        self.width, self.height = width, height
        n = width * height
        self.sum = np.zeros((3, n), dtype=np.float64)
        self.sum_sq = np.zeros((3, n), dtype=np.float64)
        self.sum_odd = np.zeros((3, n), dtype=np.float64) if paired else None
        self.aov_sum = np.zeros((aov_rows, n), dtype=np.float64) if aov_rows else None
        self.samples = 0
        self.extra = None  # (H*W,) int64 samples of a pass a time limit cut (render/deadline.py), or None

    def add_extra(self, lo: int, hi: int, count: int) -> None:
        """Counts lanes [lo, hi) of a pass with `count` samples per pixel as samples beyond `samples`
        (a cut pass: its pixels then differ in samples)."""
        if self.extra is None:
            self.extra = np.zeros(self.sum.shape[1], dtype=np.int64)
        p0 = lo // count
        self.extra[p0:(hi - 1) // count + 1] += np.bincount(np.arange(lo, hi) // count - p0)  # lanes a pixel

    def counts(self):
        """Samples per pixel: `samples`, or with a cut pass the (H*W,) int64 count of each pixel."""
        return self.samples if self.extra is None else self.samples + self.extra

    def add_aov_lanes(self, lo: int, hi: int, count: int, aov: np.ndarray) -> None:
        """Add lanes [lo, hi) of per-sample AOV rows aov (k, hi - lo) (as add_lanes adds radiance)."""
        p0, p1, lanes = _pixel_lanes(lo, hi, count, aov)
        if count > 1:  # in sample order, as add_lanes: the sums do not depend on the batch size
            lanes = lanes.reshape(len(aov), p1 - p0, count).transpose(0, 2, 1).copy().sum(axis=1)
        self.aov_sum[:, p0:p1] += lanes

    def aov_image(self, rows: slice) -> np.ndarray:
        """(H, W, k) float32 per-pixel mean of AOV rows `rows`."""
        mean = self.aov_sum[rows] / np.maximum(self.counts(), 1)
        return np.ascontiguousarray(mean.T, dtype=np.float32).reshape(self.height, self.width, -1)

    def add_lanes(self, lo: int, hi: int, count: int, value: np.ndarray, first: int = 0) -> None:
        """Add the samples of lanes [lo, hi) of a pixel-major pass with `count` samples per pixel
        (lane l belongs to pixel l // count and is sample number first + l % count of it):
        value (3, hi - lo) float32, component-major. Touches only those pixels."""
        p0, p1, lanes = _pixel_lanes(lo, hi, count, value)
        if count == 1:
            self.sum[:, p0:p1] += lanes
            self.sum_sq[:, p0:p1] += lanes * lanes
            if self.sum_odd is not None and first % 2:
                self.sum_odd[:, p0:p1] += lanes
            return
        # (3, count, pixels), the sample axis in the middle: NumPy then adds a pixel's samples one
        # after the other in sample order (it would sum a contiguous last axis pairwise, which
        # rounds differently), so a pixel's sum does not depend on the layout or the batch size.
        v = lanes.reshape(3, p1 - p0, count).transpose(0, 2, 1).copy()
        self.sum[:, p0:p1] += v.sum(axis=1)
        self.sum_sq[:, p0:p1] += (v * v).sum(axis=1)
        if self.sum_odd is not None:
            self.sum_odd[:, p0:p1] += v[:, (1 - first % 2)::2].sum(axis=1)

    def tile(self, t0: int, t1: int) -> "Film":
        """Pixels [t0, t1) as a Film of one row whose sums are views of this film's (no copy)."""
        part = Film.__new__(Film)
        part.width, part.height, part.samples = t1 - t0, 1, self.samples
        part.extra = None if self.extra is None else self.extra[t0:t1]
        for name in ("sum", "sum_sq", "sum_odd", "aov_sum"):
            a = getattr(self, name)
            setattr(part, name, None if a is None else a[:, t0:t1])
        return part

    def error_sums(self, paired: bool) -> tuple:
        """(sum of the pixel means' estimated variances, sum of the squared means) over this film's
        pixels and channels, float64 sums of the float32 images (the paired estimate where paired)."""
        variance = self.paired_error_variance() if paired else self.variance_of_mean()
        return float(np.sum(variance.astype(np.float64))), float(np.sum(self.image().astype(np.float64) ** 2))

    def relative_error(self, paired: bool) -> float:
        """The estimated relative RMS error of the image, summed tile by tile (relative_error_of), as
        a cluster's film on its workers sums it, so that both reach the same decisions."""
        return relative_error_of([self.tile(t0, t1).error_sums(paired) for t0, t1 in tiles(self.width * self.height)])

    def _image(self, a: np.ndarray) -> np.ndarray:
        """(3, H*W) -> (H, W, 3) float32."""
        return np.ascontiguousarray(a.T, dtype=np.float32).reshape(self.height, self.width, 3)

    def image(self) -> np.ndarray:
        """(H, W, 3) float32 mean radiance."""
        return self._image(self.sum / np.maximum(self.counts(), 1))

    def paired_error_variance(self) -> np.ndarray:
        """(H, W, 3) float32 ((m_even - m_odd) / 2)^2, m the means of the samples with even and
        with odd sample numbers: an estimate of the variance of each pixel mean that stays valid
        when the samples are not independent (stratified ones), one degree of freedom per pixel,
        so only for sums over many pixels. inf with fewer than 2 samples."""
        k = self.samples
        if k < 2:
            return np.full((self.height, self.width, 3), np.inf, dtype=np.float32)
        odd, even = k // 2, k - k // 2
        d = (self.sum - self.sum_odd) / even - self.sum_odd / odd
        return self._image(0.25 * d * d)

    def variance_of_mean(self) -> np.ndarray:
        """(H, W, 3) float32 unbiased estimate of the variance of each pixel mean."""
        k = self.counts()
        if self.samples < 2:
            return np.full((self.height, self.width, 3), np.inf, dtype=np.float32)
        mean = self.sum / k
        var = np.maximum(self.sum_sq / k - mean * mean, 0.0) * (k / (k - 1))
        return self._image(var / k)


def _pixel_lanes(lo: int, hi: int, count: int, value: np.ndarray) -> tuple:
    """(p0, p1, lanes): the pixels [p0, p1) that lanes [lo, hi) of a pass with `count` samples per
    pixel touch, and value (k, hi - lo) as float64 (k, (p1 - p0) count), zeros outside [lo, hi)."""
    p0, p1 = lo // count, (hi - 1) // count + 1
    lanes = np.zeros((len(value), (p1 - p0) * count), dtype=np.float64)
    lanes[:, lo - p0 * count:hi - p0 * count] = value
    return p0, p1, lanes
