"""Emitter sampling: pick an emissive triangle by power, then a uniform point on it.

Densities are per unit area (``pdf_area``); the integrator converts them to its
convention with measures.light_density. Emission is one-sided: a triangle emits
from its counter-clockwise front face only.
"""
from __future__ import annotations

import numpy as np

from .errors import SceneError
from .sampling import square_to_uniform_triangle


class EmitterTable:
    """Discrete distribution over emissive triangles, proportional to area * mean(Le).

    index : (k,) int64, emissive triangle ids; cdf : (k,) float64
    pdf_area_of_triangle : (n,) float32, for every triangle the density per unit
        area with which NEE picks a point on it (0 for non-emitters); it is what
        MIS needs when a BSDF-sampled ray hits an emitter.
    total_power : (3,) float64, pi * sum(area * Le) (one-sided Lambertian emitters)
    """

    def __init__(self, scene, offset_abs: float = 0.0, offset_rel: float = 0.0) -> None:
        self.index = scene.emissive_triangles()
        self.count = len(self.index)
        self.pdf_area_of_triangle = np.zeros(scene.n_triangles, dtype=np.float32)
        self.total_power = np.zeros(3)
        if self.count == 0:
            self.cdf = np.zeros(0)
            return
        le = scene.materials.emission[scene.material[self.index]].astype(np.float64)
        area = scene.area[self.index].astype(np.float64)
        weight = area * le.mean(axis=1)
        total = weight.sum()
        if not total > 0:
            raise SceneError(f"{scene.source}: the emitters have zero area")
        self.total_power = np.pi * (area[:, None] * le).sum(axis=0)
        self.cdf = np.cumsum(weight) / total
        self.cdf[-1] = 1.0
        # P(triangle) / area = (area * mean Le / total) / area = mean Le / total
        self.pdf_area_of_triangle[self.index] = (le.mean(axis=1) / total).astype(np.float32)
        # Per-emitter rows [v0 | e1 | e2 | normal | Le | pdf_area | eps * normal], (k, 19)
        # float32: sampling gathers from this small table, not from the whole scene. The last
        # columns push shadow-ray end points off the emitter, by the integrator's offset rule
        # evaluated at the triangle's farthest corner.
        v0, e1, e2 = scene.v0[self.index], scene.e1[self.index], scene.e2[self.index]
        corner_max = np.max(np.abs(np.stack([v0, v0 + e1, v0 + e2])), axis=(0, 2))
        eps = offset_abs + offset_rel * corner_max
        self.table = np.ascontiguousarray(np.concatenate([
            v0, e1, e2, scene.normal[self.index], le.astype(np.float32),
            self.pdf_area_of_triangle[self.index][:, None], eps[:, None] * scene.normal[self.index]],
            axis=1), dtype=np.float32)
        self.cdf32 = self.cdf.astype(np.float32)

    def sample(self, u_select: np.ndarray, u1: np.ndarray, u2: np.ndarray):
        """Points on emitters.

        Returns (point (n, 3) float32, normal (n, 3) float32, pdf_area (n,) float32,
        emitted radiance Le (n, 3) float32, offset (n, 3) float32 along the normal).
        """
        slot = np.searchsorted(self.cdf32, u_select, side="right")
        np.minimum(slot, self.count - 1, out=slot)
        row = np.take(self.table, slot, axis=0)
        b1, b2 = square_to_uniform_triangle(u1, u2)
        point = row[:, 0:3] + b1[:, None] * row[:, 3:6] + b2[:, None] * row[:, 6:9]
        return point, row[:, 9:12], row[:, 15], row[:, 12:15], row[:, 16:19]

    def sample_prim(self, u_select: np.ndarray) -> np.ndarray:
        """The triangle ids that sample() picks for u_select (for tests)."""
        slot = np.minimum(np.searchsorted(self.cdf32, u_select, side="right"), self.count - 1)
        return self.index[slot]
