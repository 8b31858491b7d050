"""Ray casts that see through alpha-transparent surfaces (glTF alphaMode MASK and BLEND).

Without alpha in the scene these are the Embree casts of ``accel.Accelerator`` unchanged. With
it, a hit on a transparent part is skipped by casting again from just behind it (at most
MAX_ALPHA_SKIPS times per ray); BLEND is stochastic: a ray passes with probability 1 - coverage,
unbiased on average, drawing one uniform per candidate hit from the batch's generator.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import dot, take
from pathtracer.scene.materials import ALPHA_MASK
from pathtracer.scene.textures import slot_values, vertex_color

MAX_ALPHA_SKIPS = 64  # transparent (alpha) surfaces a ray may pass through before it stops
F32_0 = np.float32(0.0)
F32_1 = np.float32(1.0)


class Visibility:
    """accel : the scene's Accelerator; triangles : the (13, n) table [v0 | e1 | e2 | normal | err]
    of the integrator; offsets : accel.RayOffsets."""

    def __init__(self, scene, accel, triangles: np.ndarray, offsets) -> None:
        self.scene, self.accel, self.triangles, self.offsets = scene, accel, triangles, offsets
        self.has_alpha = bool(np.any(scene.materials.alpha_mode[np.unique(scene.material)] > 0))

    def transparent(self, prim, bu, bv, rng) -> np.ndarray:
        """(m,) bool: hits a ray passes through. MASK: coverage < alphaCutoff; BLEND: transparent
        with probability 1 - coverage; coverage = baseColorFactor alpha x base texture alpha x
        vertex colour alpha (glTF COLOR_0) x alpha_tex (MTL map_d)."""
        materials = self.scene.materials
        out = np.zeros(len(prim), dtype=bool)
        mat = self.scene.material[prim]
        cand = np.flatnonzero(materials.alpha_mode[mat] > 0)
        if not len(cand):
            return out
        mc = mat[cand]
        coverage = materials.alpha[mc]
        tex = slot_values(self.scene, "base_tex", mc, prim[cand], bu[cand], bv[cand], channels=(3,))
        if tex is not None:
            coverage = coverage * tex[3]
        cut = slot_values(self.scene, "alpha_tex", mc, prim[cand], bu[cand], bv[cand], channels=(0,))
        if cut is not None:
            coverage = coverage * cut[0]
        if self.scene.color is not None:
            coverage = coverage * vertex_color(self.scene, prim[cand], bu[cand], bv[cand], slice(3, 4))[0]
        mode = materials.alpha_mode[mc]
        u = rng.random(len(cand), dtype=np.float32)
        out[cand] = np.where(mode == ALPHA_MASK, coverage < materials.alpha_cutoff[mc], u >= coverage)
        return out

    def intersect(self, origin, direction, rng, t_max=None):
        """Closest hits that are not transparent: (t, prim, bu, bv) as Accelerator.intersect, t the
        total distance from the original origin."""
        t, prim, bu, bv = self.accel.intersect(origin, direction, t_max)
        if not self.has_alpha:
            return t, prim, bu, bv
        t = t.copy()
        lanes = np.arange(len(prim))
        for _ in range(MAX_ALPHA_SKIPS):
            lanes = lanes[prim[lanes] >= 0]
            if not len(lanes):
                break
            lanes = lanes[self.transparent(prim[lanes], bu[lanes], bv[lanes], rng)]
            if not len(lanes):
                break
            tri = take(self.triangles, prim[lanes])
            p = tri[0:3] + bu[lanes] * tri[3:6] + bv[lanes] * tri[6:9]
            d = take(direction, lanes)
            # restart on the far side of the surface the ray passes through
            through = np.copysign(F32_1, dot(d, tri[9:12]))
            o = p + (self.offsets.at(p, tri[12]) * through) * tri[9:12]
            remaining = None if t_max is None else np.maximum(t_max[lanes] - t[lanes], F32_0)
            t2, prim2, bu2, bv2 = self.accel.intersect(o, d, remaining)
            t[lanes] = t[lanes] + np.where(prim2 >= 0, t2, np.float32(1e30))
            prim[lanes], bu[lanes], bv[lanes] = prim2, bu2, bv2
        return t, prim, bu, bv

    def occluded(self, start, direction, length, rng) -> np.ndarray:
        """(k,) bool: the segment is blocked by an opaque (or, for BLEND, sampled opaque) surface."""
        if not self.has_alpha:
            return self.accel.occluded(start, direction, length)
        _, prim, _, _ = self.intersect(start, direction, rng, t_max=length)
        return prim >= 0
