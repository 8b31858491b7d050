"""Equirectangular environment maps, importance-sampled by luminance x sin(theta).

Direction <-> image: +y is up; for a unit direction d,
    u = 0.5 + atan2(d_x, -d_z) / (2 pi),   v = acos(d_y) / pi      (u, v in [0, 1), v = 0 at the top)
so the image centre is the horizon towards -z (where a glTF camera looks by default).
Row i of the W x H image spans theta in [pi i / H, pi (i + 1) / H]; a pixel covers the solid
angle Omega_i = (2 pi / W)(cos theta_i - cos theta_i+1). Pixels are chosen with probability
P_ij proportional to luminance x Omega_i and directions are uniform in solid angle inside the
pixel, so p_sa = P_ij / Omega_i exactly.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.errors import PathtracerError
from pathtracer.core.limits import check_power
from pathtracer.core.vector import LUMINANCE, stack3, take

INV_2PI = 1.0 / (2.0 * np.pi)


class EnvironmentMap:
    """radiance : (H, W, 3) float32; row_cdf (H,), col_cdf (H, W) float64 of luminance x sin(theta)."""

    def __init__(self, radiance: np.ndarray, name: str = "") -> None:
        radiance = np.asarray(radiance, dtype=np.float32)
        if radiance.ndim != 3 or radiance.shape[2] < 3 or radiance.shape[0] < 1 or radiance.shape[1] < 1:
            raise PathtracerError(f"{name}: an environment map must be an RGB image")
        radiance = radiance[:, :, :3]
        if not np.all(np.isfinite(radiance)) or radiance.min() < 0:
            bad = int(np.count_nonzero(~(np.isfinite(radiance) & (radiance >= 0)).all(axis=2)))
            raise PathtracerError(f"{name}: the environment map has {bad} negative or non-finite pixel(s); "
                                  "environment radiance must be finite and non-negative")
        self.radiance = np.ascontiguousarray(radiance)
        self.radiance_cm = np.ascontiguousarray(radiance.reshape(-1, 3).T)  # (3, H W) for per-lane gathers
        self.name = name
        h, w = radiance.shape[:2]
        self.height, self.width = h, w
        edges = np.cos(np.arange(h + 1) / h * np.pi)
        self.omega = (2 * np.pi / w) * (edges[:-1] - edges[1:])  # (H,) solid angle of a pixel
        self.cos_edges = edges
        lum = radiance.astype(np.float64) @ LUMINANCE
        weight = lum * self.omega[:, None]
        row = weight.sum(axis=1)
        self.total = row.sum()
        if not self.total > 0:
            raise PathtracerError(f"{name}: the environment map is black")
        self.row_cdf = np.cumsum(row) / self.total
        self.row_cdf[-1] = 1.0
        safe = np.where(row > 0, row, 1.0)[:, None]
        self.col_cdf = np.cumsum(weight, axis=1) / safe
        self.col_cdf[:, -1] = 1.0
        self.pixel_prob = (weight / self.total).astype(np.float64)  # P(i, j)
        # mean radiance weighted by solid angle: the power estimate for choosing among lights
        self.mean_luminance = float(self.total / (4 * np.pi))
        check_power(4 * np.pi * radiance.astype(np.float64).max(axis=(0, 1)), f"{name}: 4 pi x environment radiance")

    def lookup(self, d: np.ndarray) -> np.ndarray:
        """Radiance (3, m) arriving from directions d (3, m) (unit), nearest pixel."""
        i, j = self._pixel(d)
        return take(self.radiance_cm, i * self.width + j)

    def _pixel(self, d):
        u = 0.5 + np.arctan2(d[0], -d[2]) * INV_2PI
        v = np.arccos(np.clip(d[1], -1, 1)) / np.pi
        j = np.clip((u * self.width).astype(np.int64), 0, self.width - 1)
        i = np.clip((v * self.height).astype(np.int64), 0, self.height - 1)
        return i, j

    def pdf_sa(self, d: np.ndarray) -> np.ndarray:
        """Density per unit solid angle with which sample() produces direction d."""
        i, j = self._pixel(d)
        return (self.pixel_prob[i, j] / self.omega[i]).astype(np.float32)

    def _column(self, i: np.ndarray, u2: np.ndarray) -> np.ndarray:
        """Per lane, the first column j of row i with col_cdf[i, j] >= u2 (at most W - 1): a
        binary search on each lane's own row, ceil(log2 W) gathers (not an (m, W) comparison)."""
        flat = self.col_cdf.ravel()
        base = i * self.width
        lo = np.zeros(len(i), dtype=np.intp)
        hi = np.full(len(i), self.width - 1, dtype=np.intp)
        for _ in range(int(np.ceil(np.log2(max(self.width, 2))))):
            mid = (lo + hi) >> 1
            below = flat[base + mid] < u2
            lo = np.where(below, mid + 1, lo)
            hi = np.where(below, hi, mid)
        return lo

    def sample(self, u1: np.ndarray, u2: np.ndarray):
        """Directions (3, m) float32, their radiance (3, m) and p_sa (m,) float32."""
        i = np.minimum(np.searchsorted(self.row_cdf, u1, side="right"), self.height - 1)
        lo = np.where(i > 0, self.row_cdf[np.maximum(i - 1, 0)], 0.0)
        width = self.row_cdf[i] - lo
        v_in = np.clip((u1 - lo) / np.where(width > 0, width, 1.0), 0, 1 - 1e-7)  # reuse u1 inside the row
        j = self._column(i, u2)
        flat = self.col_cdf.ravel()
        at = i * self.width + j
        clo = np.where(j > 0, flat[np.maximum(at - 1, 0)], 0.0)
        cw = flat[at] - clo
        u_in = np.clip((u2 - clo) / np.where(cw > 0, cw, 1.0), 0, 1 - 1e-7)
        # uniform in (phi, cos theta) inside the pixel: uniform per solid angle
        phi = ((j + u_in) / self.width - 0.5) * 2 * np.pi
        cos_t = self.cos_edges[i] - v_in * (self.cos_edges[i] - self.cos_edges[i + 1])
        s = np.sqrt(np.maximum(1 - cos_t * cos_t, 0))
        d = stack3(s * np.sin(phi), cos_t, -s * np.cos(phi))
        pdf = (self.pixel_prob[i, j] / self.omega[i]).astype(np.float32)
        return d, take(self.radiance_cm, i * self.width + j), pdf
