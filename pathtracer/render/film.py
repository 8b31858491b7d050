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


class Film:
    """sum, sum_sq : (3, H*W) float64, component-major; samples : int, per pixel (every pixel gets
    the same); aov_sum : (k, H*W) float64 sums of per-sample AOV rows, or None."""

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

    def add_aov_lanes(self, lo: int, hi: int, count: int, aov: np.ndarray) -> None:
        """Add lanes [lo, hi) of per-sample AOV rows aov (k, hi - lo) (as add_lanes adds radiance)."""
        p0, p1, lanes = _pixel_lanes(lo, hi, count, aov)
        if count > 1:  # in sample order, as add_lanes: the sums do not depend on the batch size
            lanes = lanes.reshape(len(aov), p1 - p0, count).transpose(0, 2, 1).copy().sum(axis=1)
        self.aov_sum[:, p0:p1] += lanes

    def aov_image(self, rows: slice) -> np.ndarray:
        """(H, W, k) float32 per-pixel mean of AOV rows `rows`."""
        mean = self.aov_sum[rows] / max(self.samples, 1)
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

    def _image(self, a: np.ndarray) -> np.ndarray:
        """(3, H*W) -> (H, W, 3) float32."""
        return np.ascontiguousarray(a.T, dtype=np.float32).reshape(self.height, self.width, 3)

    def image(self) -> np.ndarray:
        """(H, W, 3) float32 mean radiance."""
        return self._image(self.sum / max(self.samples, 1))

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
        k = self.samples
        if k < 2:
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
