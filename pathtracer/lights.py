"""Emitter sampling: pick an emissive triangle by power, then a uniform point on it.

Densities are per unit area (``pdf_area``); the integrator converts them to its
convention with measures.light_density. Emission is one-sided: a triangle emits
from its counter-clockwise front face only.
"""
from __future__ import annotations

import numpy as np

from .errors import SceneError
from .scene import check_power
from .sampling import dot, square_to_uniform_triangle, take


SMALL_TABLE = 8  # emitters picked by comparisons rather than a binary search
REUSE_MIN_P = 2.0 ** -8  # below this emitter probability a reused remainder keeps < 16 bits
GUIDE_STEPS = 6  # steps from a guide-table cell before a binary search finishes the lanes left


def _check_emitter_power(scene, index: np.ndarray, area: np.ndarray, le: np.ndarray) -> None:
    """scene.check_power for the power of the emitters, pi sum(area Le) per material (float64),
    and their total; the error names the material."""
    material = scene.material[index]
    power = np.zeros((len(scene.materials), 3))
    np.add.at(power, material, np.pi * area[:, None] * le)
    for m in np.unique(material):
        check_power(power[m], f"{scene.source}: emitter material {scene.materials.names[m]!r}: power (pi area Le)")
    check_power(power.sum(axis=0), f"{scene.source}: the emitters' total power")


class EmitterTable:
    """Discrete distribution over emissive triangles, proportional to area * mean(Le).

    index : (k,) int64, emissive triangle ids; cdf : (k,) float64
    pdf_area_of_triangle : (n,) float32, for every triangle the density per unit
        area with which NEE picks a point on it (0 for non-emitters); it is what
        MIS needs when a BSDF-sampled ray hits an emitter.
    total_power : (3,) float64, pi * sum(area * Le) (one-sided Lambertian emitters)
    """

    def __init__(self, scene, offset_abs: float = 0.0, offset_rel: float = 0.0, scale: float = 1.0,
                 offset_err: float = 0.0) -> None:
        """scale: the probability with which NEE chooses the area emitters at all (punctual lights
        take the rest); it multiplies every pdf_area."""
        self.index = scene.emissive_triangles()
        self.count = len(self.index)
        self.pdf_area_of_triangle = np.zeros(scene.n_triangles, dtype=np.float32)
        self.total_power = np.zeros(3)
        if self.count == 0:
            self.cdf = np.zeros(0)
            return
        self.textured = "emissive_tex" in scene.materials.slots
        le = self._mean_emission(scene).astype(np.float64)
        area = scene.area[self.index].astype(np.float64)
        weight = area * le.mean(axis=1)
        total = weight.sum()
        _check_emitter_power(scene, self.index, area, le)
        if not total > 0:
            if self.textured:  # emissive factors whose textures are black everywhere
                self.count = 0
                self.cdf = np.zeros(0)
                return
            raise SceneError(f"{scene.source}: the emitters have zero area")
        self.total_power = np.pi * (area[:, None] * le).sum(axis=0)
        self.cdf = np.cumsum(weight) / total
        self.cdf[-1] = 1.0
        # P(triangle) / area = (area * mean Le / total) / area = mean Le / total
        self._pdf_area64 = le.mean(axis=1) / total
        self.pdf_area_of_triangle[self.index] = (scale * self._pdf_area64).astype(np.float32)
        # Per-emitter tables (k rows): sampling gathers from these, not from the whole scene.
        # normal_eps pushes shadow-ray end points off the emitter by the integrator's offset
        # rule bounded over the triangle (error of v0 + b1 e1 + b2 e2 with b1, b2 <= 1, and the
        # farthest corner).
        v0, e1, e2 = scene.v0[self.index], scene.e1[self.index], scene.e2[self.index]
        corner_max = np.max(np.abs(np.stack([v0, v0 + e1, v0 + e2])), axis=(0, 2))
        err = np.sum((np.abs(v0) + np.abs(e1) + np.abs(e2)) * np.abs(scene.normal[self.index]), axis=1)
        eps = offset_err * err + offset_abs + offset_rel * corner_max
        # component-major (3, k) tables: gathers give (3, m) per-lane arrays directly
        cm = lambda a: np.ascontiguousarray(np.asarray(a, dtype=np.float32).T)  # noqa: E731
        self.v0, self.e1, self.e2 = cm(v0), cm(e1), cm(e2)
        self.normal = cm(scene.normal[self.index])
        self.le = cm(le)
        self.pdf_area = np.ascontiguousarray(self.pdf_area_of_triangle[self.index])
        self._scale = scale
        self.normal_eps = cm(eps[:, None] * scene.normal[self.index])
        self.cdf32 = self.cdf.astype(np.float32)
        self._guide = None

    def rescale(self, scale: float) -> None:
        """Set the probability of choosing the area emitters at all (it multiplies every pdf_area),
        once the other light sources' powers are known; exactly as if built with this scale."""
        if self.count == 0 or scale == self._scale:
            return
        self.pdf_area_of_triangle[self.index] = (scale * self._pdf_area64).astype(np.float32)
        self.pdf_area = np.ascontiguousarray(self.pdf_area_of_triangle[self.index])
        self._scale = scale

    def _mean_emission(self, scene) -> np.ndarray:
        """(k, 3) mean emitted radiance of each emissive triangle: the factor, times the mean of
        its emissive texture over 25 stratified points when it has one (for choosing by power)."""
        le = scene.materials.emission[scene.material[self.index]]
        if not self.textured:
            return le
        from .shading import emission
        g = (np.arange(5) + 0.5) / 5
        s, t = np.meshgrid(g, g)
        b1, b2 = square_to_uniform_triangle(s.ravel().astype(np.float32), t.ravel().astype(np.float32))
        k, q = len(self.index), len(b1)
        prim = np.repeat(self.index, q)
        values = emission(scene, scene.material[prim], prim, np.tile(b1, k), np.tile(b2, k))  # (3, k q)
        return values.reshape(3, k, q).mean(axis=2).T

    def sample(self, u_select: np.ndarray, u1: np.ndarray, u2: np.ndarray, reuse: np.ndarray | None = None):
        """Points on emitters. With `reuse` (a fallback u1), u1 is replaced by the remainder of
        u_select inside the chosen row's cdf interval, (u - cdf_lo) / p, so that stratified
        (u_select, u2) pairs stay stratified over the whole emitter set; where p < REUSE_MIN_P
        (fewer than 16 bits would remain) the fallback is used instead.

        Returns (point (3, n) float32, normal (3, n) float32, pdf_area (n,) float32,
        emitted radiance Le (3, n) float32, offset (3, n) float32 along the normal,
        (prim (n,), b1 (n,), b2 (n,)): the triangle and barycentrics of the point).
        For textured emitters the Le column holds the triangle's mean; callers evaluate the
        texture at (prim, b1, b2).
        """
        slot = self._slot(u_select)
        if reuse is not None:
            lo = np.where(slot > 0, self.cdf[np.maximum(slot - 1, 0)], 0.0)
            p = self.cdf[slot] - lo
            rest = np.minimum((u_select - lo) / np.where(p > 0, p, 1.0), 1.0 - 2.0 ** -24)
            u1 = np.where(p >= REUSE_MIN_P, np.maximum(rest, 0.0), reuse).astype(np.float32)
        b1, b2 = square_to_uniform_triangle(u1, u2)
        point = take(self.e1, slot)
        point *= b1
        point += take(self.v0, slot)
        point += b2 * take(self.e2, slot)
        return (point, take(self.normal, slot), self.pdf_area[slot], take(self.le, slot),
                take(self.normal_eps, slot), (self.index[slot], b1, b2))

    def _slot(self, u_select: np.ndarray) -> np.ndarray:
        """Table rows picked by u_select: the number of cdf entries <= u (the last entry is 1 > u),
        exactly what np.searchsorted(cdf, u, "right") gives, but faster: up to SMALL_TABLE
        emitters by comparisons (3-7x), else from a guide table, the first row of each of G
        equal cells of [0, 1), stepped forward at most GUIDE_STEPS times (a binary search of 32k
        random lanes in 1000 rows costs ~2 ms, cache misses)."""
        cdf = self.cdf32
        if self.count <= SMALL_TABLE:
            slot = np.zeros(len(u_select), dtype=np.intp)
            for c in cdf[:-1]:
                slot += u_select >= c
            return slot
        if self._guide is None:  # G a power of two: u G and g / G are exact in float64
            g = 1 << int(np.ceil(np.log2(2 * self.count)))
            self._guide = np.searchsorted(cdf, np.arange(g) / g, side="right").astype(np.intp)
        g = len(self._guide)
        slot = self._guide[(u_select.astype(np.float64) * g).astype(np.intp)]
        lanes = np.arange(len(slot))
        for _ in range(GUIDE_STEPS):
            lanes = lanes[cdf[slot[lanes]] <= u_select[lanes]]
            if not len(lanes):
                return slot
            slot[lanes] += 1
        slot[lanes] = np.searchsorted(cdf, u_select[lanes], side="right")
        return np.minimum(slot, self.count - 1, out=slot)

    def sample_prim(self, u_select: np.ndarray) -> np.ndarray:
        """The triangle ids that sample() picks for u_select (for tests)."""
        return self.index[self._slot(u_select)]


POINT, SPOT, DIRECTIONAL = 0, 1, 2
PUNCTUAL_NAMES = {POINT: "point", SPOT: "spot", DIRECTIONAL: "directional"}


class PunctualLights:
    """KHR_lights_punctual lights as delta lights, struct of arrays (k lights):

    kind : (k,) int8 POINT / SPOT / DIRECTIONAL
    position : (k, 3) float32 scene coordinates (unused for directional lights)
    direction : (k, 3) float32 unit, the way the light travels (the node's -z axis)
    intensity : (k, 3) float32 colour x intensity: radiant intensity I [W/sr] for point and spot
        lights (glTF candela 1:1), irradiance E [W/m^2] for directional lights (glTF lux 1:1)
    cos_inner, cos_outer : (k,) float32 spot cone; range : (k,) float32 (inf: none)
    """

    def __init__(self, kind, position, direction, intensity, cos_inner, cos_outer, light_range, names=()):
        self.kind = np.asarray(kind, dtype=np.int8)
        self.position = np.asarray(position, dtype=np.float32).reshape(-1, 3)
        d = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
        d[self.kind == POINT] = (0.0, 0.0, -1.0)  # a point light has no direction (its node may be scaled to 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.direction = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        self.intensity = np.asarray(intensity, dtype=np.float32).reshape(-1, 3)
        self.cos_inner = np.asarray(cos_inner, dtype=np.float32)
        self.cos_outer = np.asarray(cos_outer, dtype=np.float32)
        self.range = np.asarray(light_range, dtype=np.float32)
        self.names = list(names) or [f"light{i}" for i in range(len(self.kind))]
        for i, value in enumerate(np.asarray(intensity, dtype=np.float64).reshape(-1, 3)):
            check_power(4 * np.pi * value, f"light {self.names[i]!r}: power (4 pi x intensity)")
        bad = ~np.all(np.isfinite(self.position), axis=1) | ~np.all(np.isfinite(self.direction), axis=1)
        if bad.any():
            raise SceneError(f"light {self.names[int(np.flatnonzero(bad)[0])]!r}: its node's transform gives no "
                             "finite position or direction")

    def __len__(self) -> int:
        return len(self.kind)

    def power(self, scene_radius: float) -> np.ndarray:
        """(k,) float64 luminance of the emitted power, for choosing among lights:
        point 4 pi I, spot 2 pi (1 - cos_outer) I, directional pi R^2 E over the scene's disc."""
        lum = self.intensity.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])
        solid = np.where(self.kind == POINT, 4 * np.pi, 2 * np.pi * (1 - self.cos_outer.astype(np.float64)))
        return np.where(self.kind == DIRECTIONAL, np.pi * scene_radius ** 2, solid) * lum

    def illuminate(self, index: np.ndarray, p: np.ndarray):
        """Light `index` (m,) seen from points p (3, m).

        Returns (wi (3, m) unit towards the light, dist (m,) float32 (inf for directional lights),
        incident (3, m) float32: the irradiance on a surface facing the light, I att / d^2 or E).
        Spot attenuation and the range window follow the KHR_lights_punctual specification:
        att = clamp((cos - cos_outer) / (cos_inner - cos_outer), 0, 1)^2, window = clamp(1 - (d/range)^4, 0, 1).
        """
        kind = self.kind[index]
        to_light = take(np.ascontiguousarray(self.position.T), index) - p
        dist2 = dot(to_light, to_light)
        dist = np.sqrt(dist2)
        with np.errstate(divide="ignore", invalid="ignore"):
            wi = to_light / dist
        intensity = take(np.ascontiguousarray(self.intensity.T), index)
        direction = take(np.ascontiguousarray(self.direction.T), index)
        with np.errstate(divide="ignore", invalid="ignore"):
            incident = intensity / dist2
        spot = kind == SPOT
        if spot.any():
            cos = -dot(wi, direction)
            ci, co = self.cos_inner[index], self.cos_outer[index]
            att = np.clip((cos - co) / np.maximum(ci - co, np.float32(1e-3)), 0, 1)
            incident *= np.where(spot, att * att, np.float32(1.0))
        window = np.clip(1 - (dist / self.range[index]) ** 4, 0, 1)
        incident *= np.where(np.isfinite(self.range[index]), window, np.float32(1.0))
        directional = kind == DIRECTIONAL
        if directional.any():
            wi[:, directional] = -direction[:, directional]
            dist[directional] = np.inf
            incident[:, directional] = intensity[:, directional]
        good = np.isfinite(incident).all(axis=0) & (dist > 0)
        incident[:, ~good] = 0
        wi[:, ~good] = 0
        return wi.astype(np.float32), dist.astype(np.float32), incident.astype(np.float32)
