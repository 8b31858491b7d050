"""Adaptive sampling: the samples per pixel allocated by each pixel's estimated error, unbiased.

Every sample belongs to one of two halves by its number: A the even, B the odd (with the Sobol
sampler, two independently scrambled sequences per pixel). The render starts with a pilot of
PILOT_FRACTION of the samples (at least PILOT_MIN per pixel) spread evenly; then the rest are
allocated once, half to A and half to B: the extra samples of half A in pixel i are in proportion to
sqrt(relative variance / cost of a sample in half B's pilot), both box-filtered over BLOCK x BLOCK
pixels (a firefly in one pixel raises its neighbourhood a little instead of one pixel a lot), the
cost being the rays a sample traced there, and the other way round (n_i proportional to sigma_i /
(mu_i sqrt(c_i)) minimises the summed relative variance sum sigma_i^2 / (mu_i^2 n_i) for a fixed
time sum c_i n_i; without the cost, samples went to the pixels of long paths: on the Cornell box
relMSE fell 1.30x for 23% more rays).

The pixel's value is (mean of A + mean of B) / 2. Why it is unbiased: A's count in a pixel depends
on B's pilot alone, which is independent of every A sample, so given B's pilot A's samples are
still independent draws and their mean has expectation the pixel's value, whatever the count; the
same for B; a fixed-weight average of the two keeps that expectation (tests/render/test_adaptive.py
checks it against an unbiased uniform render). A plain mean of all samples, each pixel's count
chosen from its own samples, would not be: pixels whose first samples came out noisy would get
more samples, and so less weight on those first ones.
"""
from __future__ import annotations

import numpy as np

from pathtracer.render.film import Film

PILOT_FRACTION = 0.25  # of the samples per pixel, spread evenly before any is allocated
PILOT_MIN = 8          # samples per pixel in the pilot at least (4 per half: a variance of each)
BLOCK = 5              # the box filter of the relative variance, pixels


def pilot_spp(spp: int) -> int:
    """The pilot's samples per pixel: an even number, PILOT_FRACTION of spp, at least PILOT_MIN."""
    return min(spp, max(PILOT_MIN, int(spp * PILOT_FRACTION) // 2 * 2))


class AdaptiveFilm(Film):
    """The film of an adaptive render: per half h (0: even sample numbers, A; 1: odd, B) the sums
    sum_h, sum_sq_h (2, 3, n) float64 and the counts (2, n) int64 of each pixel, each batch's
    samples of a pixel and half summed in sample order before they are added.
    `samples` is the samples per pixel on average."""

    def __init__(self, width: int, height: int) -> None:
        super().__init__(width, height)
        n = width * height
        self.sum_h = np.zeros((2, 3, n))
        self.sum_sq_h = np.zeros((2, 3, n))
        self.count_h = np.zeros((2, n), np.int64)
        self.rays_h = np.zeros((2, n), np.int64)  # intersection rays of each half's samples
        self.total = 0

    def add_lanes(self, lo: int, hi: int, count: int, value: np.ndarray, first: int = 0, rays=None) -> None:
        lanes = np.arange(lo, hi, dtype=np.int64)
        self.add_samples(lanes // count, first + lanes % count, value, rays)

    def add_samples(self, pixel: np.ndarray, sample: np.ndarray, value: np.ndarray, rays=None) -> None:
        """Samples number `sample` of pixels `pixel` (k,), radiance value (3, k) float32, and the
        rays each traced (k,) or None: each (pixel, half)'s samples summed in sample order
        (np.add.reduceat over the lanes sorted so), then added to the film."""
        half = (sample % 2).astype(np.int64)
        key = pixel.astype(np.int64) * 2 + half
        order = None
        if np.any(key[1:] < key[:-1]) or np.any((key[1:] == key[:-1]) & (sample[1:] < sample[:-1])):
            order = np.lexsort((sample, key))  # lanes_of's batches come in this order already
            key, value, rays = key[order], value[:, order], None if rays is None else rays[order]
        v = value.astype(np.float64)
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        if len(starts) < len(key):  # several samples of a (pixel, half): their sums first
            v2, v = np.add.reduceat(v * v, starts, axis=1), np.add.reduceat(v, starts, axis=1)
            counts = np.diff(np.r_[starts, len(key)])
            rays = None if rays is None else np.add.reduceat(rays.astype(np.int64), starts)
        else:
            v2, counts = v * v, 1
        flat = (key[starts] % 2) * self.sum_h.shape[2] + key[starts] // 2  # (half, pixel), each once
        n = self.sum_h.shape[2]
        for c in range(3):  # views of the contiguous arrays: (half, c, pixel) at (half * 3 + c) n + pixel
            at = flat + (flat // n) * 2 * n + c * n
            self.sum_h.reshape(-1)[at] += v[c]
            self.sum_sq_h.reshape(-1)[at] += v2[c]
        self.count_h.reshape(-1)[flat] += counts
        if rays is not None:
            self.rays_h.reshape(-1)[flat] += rays
        self.total += len(pixel)

    def _means(self) -> np.ndarray:
        """(2, 3, n) each half's mean (0 where a half has no sample)."""
        return self.sum_h / np.maximum(self.count_h, 1)[:, None, :]

    def image(self) -> np.ndarray:
        return self._image(self._means().mean(axis=0))

    def _half_variances(self) -> np.ndarray:
        """(2, 3, n) each half's unbiased sample variance per pixel (inf with fewer than 2 samples)."""
        k = self.count_h[:, None, :].astype(np.float64)
        mean = self._means()
        with np.errstate(divide="ignore", invalid="ignore"):
            var = np.maximum(self.sum_sq_h / np.maximum(k, 1) - mean * mean, 0.0) * (k / (k - 1))
        return np.where(k >= 2, var, np.inf)

    def variance_of_mean(self) -> np.ndarray:
        """(H, W, 3) the variance of (mean A + mean B) / 2: (var_A / n_A + var_B / n_B) / 4."""
        k = np.maximum(self.count_h[:, None, :], 1)
        return self._image(0.25 * (self._half_variances() / k).sum(axis=0))

    def paired_error_variance(self) -> np.ndarray:
        """(H, W, 3) ((m_A - m_B) / 2)^2: the spread of the two halves' means."""
        d = self._means()
        return self._image(0.25 * (d[0] - d[1]) ** 2)

    def allocation(self, extra_per_pixel: int) -> np.ndarray:
        """(2, n) int64 the extra samples of each half in each pixel: extra_per_pixel x n / 2 in
        all per half, half A's by half B's pilot and B's by A's (see the module)."""
        n = self.count_h.shape[1]
        budget = extra_per_pixel * n // 2
        return np.stack([_share(_weights(self, 1, (self.height, self.width)), budget),
                         _share(_weights(self, 0, (self.height, self.width)), budget)])


def _weights(film: AdaptiveFilm, half: int, shape: tuple) -> np.ndarray:
    """(n,) sqrt(relative variance of a sample / its cost) of half `half`'s pilot, both box-filtered
    over BLOCK x BLOCK, the cost its rays per sample (1 where not counted)."""
    mean = film._means()[half].mean(axis=0)
    var = film._half_variances()[half].mean(axis=0)
    rel = np.maximum(_box((np.where(np.isfinite(var), var, 0.0) / (mean * mean + 1e-2)).reshape(shape), BLOCK), 0.0)
    rays = film.rays_h[half] / np.maximum(film.count_h[half], 1)
    cost = _box(np.where(rays > 0, rays, 1.0).reshape(shape), BLOCK)
    return np.sqrt(rel / cost).ravel()


def _box(a: np.ndarray, size: int) -> np.ndarray:
    """The mean of a over size x size pixels around each (edges: the pixels inside the image)."""
    r = size // 2
    padded = np.pad(a, r, mode="constant")
    ones = np.pad(np.ones_like(a), r, mode="constant")
    c = np.cumsum(np.cumsum(np.pad(padded, ((1, 0), (1, 0))), axis=0), axis=1)
    w = np.cumsum(np.cumsum(np.pad(ones, ((1, 0), (1, 0))), axis=0), axis=1)
    h, wd = a.shape

    def window(t):
        return t[size:size + h, size:size + wd] - t[:h, size:size + wd] - t[size:size + h, :wd] + t[:h, :wd]
    return window(c) / window(w)


def _share(weight: np.ndarray, budget: int) -> np.ndarray:
    """(n,) int64 whole shares of `budget` in proportion to weight (uniform where all are 0): the
    floors, then one more to the largest remainders (ties: the lower pixel), summing to budget."""
    total = weight.sum()
    exact = np.full(len(weight), budget / len(weight)) if total <= 0 else weight * (budget / total)
    share = np.floor(exact).astype(np.int64)
    left = budget - int(share.sum())
    if left > 0:
        share[np.argsort(-(exact - share), kind="stable")[:left]] += 1
    return share


def lanes_of(allocation: np.ndarray, first: int) -> tuple:
    """(pixel, sample number) (k,) int64 of the allocated samples by pixel, then half, then number:
    half h's j-th extra sample of a pixel is number first + 2 j + h."""
    pixels, samples = [], []
    for half in (0, 1):
        counts = allocation[half]
        pixel = np.repeat(np.arange(len(counts)), counts)
        j = np.arange(len(pixel)) - np.repeat(np.cumsum(counts) - counts, counts)
        pixels.append(pixel)
        samples.append(first + 2 * j + half)
    pixel, sample = np.concatenate(pixels), np.concatenate(samples)
    order = np.lexsort((sample, sample % 2, pixel))  # by pixel, then half, then number (AdaptiveFilm's order)
    return pixel[order], sample[order]
