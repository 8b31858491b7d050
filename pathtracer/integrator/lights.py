"""Light sampling for next-event estimation: LightSampler chooses a light by power among the area
emitters (EmitterTable: an emissive triangle by power, then a uniform point on it), the environment
map and the punctual lights (PunctualLights), and returns one LightSample struct whatever the kinds.

Densities are per unit area (``pdf_area``; the environment's per solid angle); the integrator
converts them to its convention with measures.light_density_in. Emission is one-sided: a triangle
emits from its counter-clockwise front face only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import check_power
from pathtracer.core.vector import LUMINANCE, dot, max3, take
from pathtracer.core.warps import square_to_uniform_triangle
from pathtracer.integrator.light_tree import LightTree
from pathtracer.integrator.triangle_lights import Frame, candidates
from pathtracer.materials.registry import EMISSION_TIMES_VERTEX_COLOUR
from pathtracer.scene.textures import slot_values, vertex_color

SMALL_TABLE = 8  # emitters picked by comparisons rather than a binary search
# triangle lights sampled by the solid angle they subtend, warped to the receiver's cosine
# (triangle_lights.py), where it is between SOLID_ANGLE_MIN and SOLID_ANGLE_MAX; False: uniform in area
SOLID_ANGLE_SAMPLING = False
# from this many emissive triangles on, NEE picks one by a light tree (light_tree.py: by its importance
# for the shading point and normal) rather than by power alone (None: never). Measured with
# benchmarks/lights.py (docs/benchmarks.md, light sampling): 1.1x the table's efficiency with 8
# (4 quad lamps), 2.0x with 32; with one quad light (2) the same image at 1.06-1.12x the time
LIGHT_TREE_MIN = 8
# ... and only where the area emitters take at least this share of the light samples (by power, beside
# the environment and punctual lights): the tree changes only that share, while its probability for
# the MIS weight of every emitter hit costs the same. LightsPunctualLamp (../shared/scenes), whose
# 490 emissive triangles take 0.019%: the same error at 1.2-1.3x the time with the tree
LIGHT_TREE_MIN_SHARE = 0.01
REUSE_MIN_P = 2.0 ** -8  # below this emitter probability a reused remainder keeps < 16 bits
GUIDE_STEPS = 6  # steps from a guide-table cell before a binary search finishes the lanes left
F32_1 = np.float32(1.0)


def _check_emitter_power(scene, index: np.ndarray, area: np.ndarray, le: np.ndarray) -> None:
    """limits.check_power for the power of the emitters, pi sum(area Le) per material (float64),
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

    def __init__(self, scene, offsets=None, scale: float = 1.0) -> None:
        """offsets: the scene's accel.RayOffsets (shadow rays end off the emitter by it; None: 0);
        scale: the probability with which NEE chooses the area emitters at all (the environment and
        the punctual lights take the rest); it multiplies every pdf_area."""
        self.index = scene.emissive_triangles()
        self.count = len(self.index)
        self.pdf_area_of_triangle = np.zeros(scene.n_triangles, dtype=np.float32)
        self.total_power = np.zeros(3)
        self._tree, self._tree_args = None, None  # the light tree (see `tree`) and what builds it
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
        self._prob64 = weight / total  # P(triangle), before the scale
        self.row_of_triangle = np.full(scene.n_triangles, -1, dtype=np.int64)
        self.row_of_triangle[self.index] = np.arange(self.count)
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
        eps = offsets.bound(self.index, corner_max) if offsets is not None else np.zeros(self.count, np.float32)
        # component-major (3, k) tables: gathers give (3, m) per-lane arrays directly
        cm = lambda a: np.ascontiguousarray(np.asarray(a, dtype=np.float32).T)  # noqa: E731
        self.v0, self.e1, self.e2 = cm(v0), cm(e1), cm(e2)
        self.area = np.ascontiguousarray(scene.area[self.index], dtype=np.float32)
        self.normal = cm(scene.normal[self.index])
        self.le = cm(le)
        self.pdf_area = np.ascontiguousarray(self.pdf_area_of_triangle[self.index])
        self.choice = scale * self._prob64  # (k,) float64: the probability NEE picks each triangle
        self._scale = scale
        self.normal_eps = cm(eps[:, None] * scene.normal[self.index])
        self.cdf32 = self.cdf.astype(np.float32)
        self._guide = None
        self._tree_inputs(np.stack([v0, v0 + e1, v0 + e2]), weight, scene.normal[self.index])

    def _tree_inputs(self, corners, weight, normal) -> None:
        """What builds the light tree over the triangles of nonzero power (black parts of emissive
        textures are never chosen anyway), from LIGHT_TREE_MIN of them on: tree_rows its lights'
        table rows, tree_light (k,) the inverse (-1: not in it). corners (3, k, 3), weight (k,),
        normal (k, 3)."""
        self.tree_rows = np.flatnonzero(weight > 0)
        if LIGHT_TREE_MIN is None or len(self.tree_rows) < max(LIGHT_TREE_MIN, 2):
            return
        rows = self.tree_rows
        corners = corners[:, rows].astype(np.float64)
        self._tree_args = (corners.min(axis=0), corners.max(axis=0), weight[rows], normal[rows].astype(np.float64),
                           np.ones(len(rows)), np.zeros(len(rows)))
        self.tree_light = np.full(self.count, -1, np.int64)
        self.tree_light[rows] = np.arange(len(rows))

    @property
    def tree(self) -> LightTree | None:
        """The light tree over the emitters of nonzero power, from LIGHT_TREE_MIN of them on and
        where the area emitters' share (the scale) is at least LIGHT_TREE_MIN_SHARE; built on first
        use (not at all where the share is too small)."""
        if self._tree_args is None or self._scale < LIGHT_TREE_MIN_SHARE:
            return None
        if self._tree is None:
            self._tree = LightTree(*self._tree_args)
        return self._tree

    def rescale(self, scale: float) -> None:
        """Set the probability of choosing the area emitters at all (it multiplies every pdf_area),
        once the other light sources' powers are known; exactly as if built with this scale."""
        if self.count == 0 or scale == self._scale:
            return
        self.pdf_area_of_triangle[self.index] = (scale * self._pdf_area64).astype(np.float32)
        self.pdf_area = np.ascontiguousarray(self.pdf_area_of_triangle[self.index])
        self.choice = scale * self._prob64
        self._scale = scale

    def _mean_emission(self, scene) -> np.ndarray:
        """(k, 3) mean emitted radiance of each emissive triangle: the factor, times the mean of
        its emissive texture over 25 stratified points when it has one (for choosing by power)."""
        le = scene.materials.emission[scene.material[self.index]]
        if not self.textured:
            return le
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
        point, normal, slot, where, _, _ = self.sample_points(u_select, u1, u2, reuse)
        return (point, normal, self.pdf_area[slot], take(self.le, slot), take(self.normal_eps, slot), where)

    def sample_points(self, u_select: np.ndarray, u1: np.ndarray, u2: np.ndarray, reuse: np.ndarray | None = None,
                      p: np.ndarray | None = None, n: np.ndarray | None = None):
        """What sample() returns that every lane needs: (point, normal, the table rows `slot` (n,)
        for gathering the rest (pdf_area, le, normal_eps) at the lanes that keep their sample,
        (prim, b1, b2), the (u1, u2) that placed the point, and `choice`: None where the
        probability of the triangle is the table's (pdf_area, choice), else (n,) float32 the
        probability the light tree gave it for the shading points p and normals n (3, n), 0 on
        lanes for which no light matters (their slot is arbitrary: drop them))."""
        if self.tree is not None and p is not None:
            light, prob, rest = self.tree.sample(u_select, p, n)
            choice = prob * np.float32(self._scale)
            slot = self.tree_rows[np.maximum(light, 0)]
            if reuse is not None:
                u1 = np.where(prob >= REUSE_MIN_P, np.minimum(rest, 1.0 - 2.0 ** -24), reuse).astype(np.float32)
        else:
            slot, choice = self._slot(u_select), None
            if reuse is not None:
                lo = np.where(slot > 0, self.cdf[np.maximum(slot - 1, 0)], 0.0)
                q = self.cdf[slot] - lo
                rest = np.minimum((u_select - lo) / np.where(q > 0, q, 1.0), 1.0 - 2.0 ** -24)
                u1 = np.where(q >= REUSE_MIN_P, np.maximum(rest, 0.0), reuse).astype(np.float32)
        b1, b2 = square_to_uniform_triangle(u1, u2)
        point = take(self.e1, slot)
        point *= b1
        point += take(self.v0, slot)
        point += b2 * take(self.e2, slot)
        return point, take(self.normal, slot), slot, (self.index[slot], b1, b2), (u1, u2), choice

    def tree_choice(self, rows: np.ndarray, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(m,) float32 the probability NEE picks table rows `rows` from points p with normals n
        (3, m) by the light tree, times the area emitters' share (as sample_points' choice)."""
        light = self.tree_light[rows]
        prob = np.zeros(len(rows), np.float32)
        some = np.flatnonzero(light >= 0)
        if len(some) == len(rows):
            prob = self.tree.probability(light, p, n)
        elif len(some):
            prob[some] = self.tree.probability(light[some], take(p, some), take(n, some))
        return prob * np.float32(self._scale)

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


@dataclass
class LightSample:
    """One light sample per receiving lane, struct of arrays over k lanes, the MIS-weighted ones
    (area emitters, then the environment) first and the delta (punctual) ones after them:

    lane (k,) int64        which lane of the bounce the sample lights
    wi (3, k) float32      unit direction of the shadow ray (for area emitters aimed between the
                           offset end points), also the direction the BSDF is evaluated for
    cos_x (k,) float32     cos between the shading normal and the direction to the light (< 0 on
                           lanes `through` for a light below the surface: see LightSampler.sample)
    value (3, k) float32   what the estimator multiplies: Le (area, environment) or E / P(light)
    length (k,) float32    shadow-ray length (1e30 for the environment and directional lights)
    pdf_area, dist2, cos_y (n_mis,) float32: the density of the MIS lanes as an area density and
                           its conversion terms (p_sa = pdf_area dist2 / |cos_y|; the environment's
                           p_sa with dist2 = cos_y = 1): measures.light_density_in converts it
    n_mis                  the number of MIS lanes; lanes n_mis.. are delta lights (no MIS)
    """

    lane: np.ndarray
    wi: np.ndarray
    cos_x: np.ndarray
    value: np.ndarray
    length: np.ndarray
    pdf_area: np.ndarray
    dist2: np.ndarray
    cos_y: np.ndarray
    n_mis: int


def _join(parts: list, axis: int = -1) -> np.ndarray:
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=axis)


class LightSampler:
    """Next-event estimation's light choice: by power among the area emitters (one entry, then a
    triangle by power: EmitterTable), the environment map (one entry) and each punctual light;
    sample() returns one LightSample whatever the kinds."""

    def __init__(self, scene, environment, offsets) -> None:
        self.scene, self.environment = scene, environment
        self.emitters = EmitterTable(scene, offsets)
        radius = 0.5 * scene.extent
        area_power = self.emitters.total_power @ LUMINANCE
        env_power = np.pi ** 2 * radius ** 2 * environment.mean_luminance if environment else 0.0
        punctual_power = scene.lights.power(radius) if scene.lights is not None else np.zeros(0)
        power = np.concatenate([[area_power, env_power], punctual_power])
        self.has_lights = bool(power.sum() > 0)
        prob = power / power.sum() if self.has_lights else np.zeros_like(power)
        self.source_cdf = np.cumsum(prob).astype(np.float32)
        if self.has_lights:
            self.source_cdf[np.flatnonzero(prob > 0)[-1]:] = 1.0
        self.source_prob = prob.astype(np.float32)  # [area, environment, punctual...]
        self.emitters.rescale(float(prob[0]))  # the area emitters' share of NEE samples
        self.solid_angle = SOLID_ANGLE_SAMPLING and self.emitters.count > 0
        # NEE's choice depends on the shading point: the MIS weight of an emitter hit needs the last vertex
        self.needs_prev = self.solid_angle or self.emitters.tree is not None

    def _choose(self, u, stratified):
        """(area lanes or None for all, environment lanes, punctual lanes, their light index, the
        area emitters' (u_select, u1, u2, reuse)) from u (3, m); stratified: (u1, u2) is a
        low-discrepancy pair, so u1 picks the triangle and its remainder places the point."""
        if self.source_prob[0] == 1:  # only area emitters: no choice of source to make
            area, env, punct, light = None, np.zeros(0, np.int64), np.zeros(0, np.int64), None
            u_area, u1, u2 = u[0], u[1], u[2]
        else:
            source = np.minimum(np.searchsorted(self.source_cdf, u[0], side="right"), len(self.source_cdf) - 1)
            area, env, punct = np.flatnonzero(source == 0), np.flatnonzero(source == 1), np.flatnonzero(source >= 2)
            light = source[punct] - 2
            u_area = np.minimum(u[0][area] / self.source_cdf[0], np.float32(1.0 - 2 ** -24))  # reused inside the area entry
            u1, u2 = u[1][area], u[2][area]
        if stratified:
            return area, env, punct, light, (u1, None, u2, u_area)
        return area, env, punct, light, (u_area, u1, u2, None)

    def environment_pdf_sa(self, d: np.ndarray) -> np.ndarray:
        """(m,) the density per solid angle with which NEE samples directions d (3, m) of the
        environment map (the map's own density times its probability as a source), for MIS."""
        return self.environment.pdf_sa(d) * self.source_prob[1]

    def area_pdf(self, prim: np.ndarray) -> np.ndarray:
        """(m,) the density per unit area with which NEE samples points on triangles prim (0 for
        non-emitters), for MIS when a BSDF-sampled ray hits an emitter (points sampled by area)."""
        return take(self.emitters.pdf_area_of_triangle, prim)  # take: 2x faster than indexing by int32

    def hit_pdf_area(self, prim, prev_p, prev_n, hit, pdf_area, dist2, cos_y) -> np.ndarray:
        """(k,) pdf_area of emitter hits (triangles prim, points hit (3, k)) reached from the points
        prev_p (shading normals prev_n): P(triangle | prev_p, prev_n) / area with the light tree
        (else the table's pdf_area given), and where NEE samples the triangle by solid angle from
        prev_p, P(triangle) p_sa(w) |cos_y| / dist2 with the caller's conversion terms (so that
        converting back gives P p_sa exactly)."""
        t = self.emitters
        rows = t.row_of_triangle[prim]
        choice = None
        if t.tree is not None:
            choice = t.tree_choice(rows, prev_p, prev_n)
            pdf_area = choice / t.area[rows]
        if not self.solid_angle:
            return pdf_area
        lanes = np.flatnonzero(candidates(prev_p, take(t.v0, rows), take(t.e1, rows), take(t.e2, rows), t.area[rows]))
        if not len(lanes):
            return pdf_area
        r = rows[lanes]
        frame = Frame(take(prev_p, lanes), take(prev_n, lanes), take(t.v0, r), take(t.e1, r), take(t.e2, r))
        w = take(hit, lanes).astype(np.float64) - frame.p
        w /= np.sqrt(np.sum(w * w, axis=0))
        p_triangle = t.choice[r] if choice is None else choice[lanes]
        by_angle = p_triangle * frame.density_sa(w) * np.abs(cos_y[lanes]) / dist2[lanes]
        out = pdf_area.copy()
        out[lanes] = np.where(frame.use, by_angle, pdf_area[lanes])
        return out

    def sample(self, u, p, shade, normal, origin, eps, stratified=False, through=None) -> LightSample:
        """One light sample for each lane whose light lies above its surface, from u (3, m)
        float32: u[0] picks the source (and the triangle), u[1], u[2] the point on it. p (3, m)
        the shading points, shade and normal the shading and geometric normals (facing wo),
        origin the offset points shadow rays start from, eps their offsets. through: None, or
        (lanes (m,) bool, origin_below (3, m)): on those lanes (smooth lobes that transmit) a light
        below the surface (below both normals) counts too, its shadow ray leaving from origin_below
        (p - eps n); the choice of light and point is the same, so the densities are too."""
        area, env, punct, light, area_u = self._choose(u, stratified)
        mis, delta = [], []  # (lanes, wi, cos_x, value, length[, (pdf_area, dist2, cos_y)]) parts
        if area is None or len(area):
            mis.append(self._area(area, area_u, (p, shade, normal, origin), through))
        if len(env):
            mis.append(self._environment(env, u, shade, normal, through))
        if len(punct):
            delta.append(self._punctual(punct, light, (p, shade, normal, eps), through))
        parts = mis + delta  # the MIS lanes first
        if not parts:
            empty = np.zeros(0, np.float32)
            return LightSample(np.zeros(0, np.int64), np.zeros((3, 0), np.float32), empty, np.zeros((3, 0), np.float32),
                               empty, empty, empty, empty, 0)
        return LightSample(*(_join([q[j] for q in parts]) for j in range(5)),
                           *(_join([q[5][j] for q in mis]) if mis else np.zeros(0, np.float32) for j in range(3)),
                           sum(len(q[0]) for q in mis))

    @staticmethod
    def _above(wi, cos_x, shade, normal, lanes_of, through=None):
        """cos_x > 0, and the light above the actual surface too when the shading normal differs;
        on the lanes of `through` (sample()) below both surfaces counts too."""
        ok = cos_x > 0
        cos_g = dot(wi, lanes_of(normal)) if shade is not normal else None
        if cos_g is not None:
            ok &= cos_g > 0
        if through is not None:
            below = (cos_x < 0) & lanes_of(through[0])
            if cos_g is not None:
                below &= cos_g < 0
            ok |= below
        return ok

    def _area(self, area, area_u, surface, through):
        """A point on an emitter, from area_u = (u_select, u1, u2, reuse) (EmitterTable.sample), seen
        from surface = (p, shade, normal, origin) (sample()): (lanes, shadow direction, cos_x, Le,
        length, (pdf_area, d^2, cos_y))."""
        p, shade, normal, origin = surface
        lanes_of = (lambda a: a) if area is None else (lambda a: take(a, area))
        table = self.emitters
        y, ny, slot, (lprim, b1, b2), (u1, u2), choice = table.sample_points(*area_u, lanes_of(p), lanes_of(shade))
        # pdf_area at the lanes kept (below): the table's, or by the tree P / area; every lane's
        # only where some lanes are sampled by solid angle
        pdf_area = None
        if self.solid_angle:
            pdf_area = table.pdf_area[slot] if choice is None else choice / table.area[slot]
            y, b1, b2, pdf_area = self._by_solid_angle(slot, lanes_of(p), lanes_of(shade), (u1, u2), (y, b1, b2),
                                                       pdf_area, choice)
        to_light = y - lanes_of(p)
        dist2 = dot(to_light, to_light)
        inv_dist = F32_1 / np.sqrt(np.where(dist2 > 0, dist2, F32_1))
        wi = to_light * inv_dist
        cos_x, cos_y = dot(wi, lanes_of(shade)), -dot(wi, ny)
        ok = self._above(wi, cos_x, shade, normal, lanes_of, through) & (cos_y > 0) & (dist2 > 0)
        if choice is not None:
            ok &= choice > 0
        k = np.flatnonzero(ok)
        lanes, slot_k = (k if area is None else area[k]), slot[k]  # gather the rest at these lanes only
        if table.textured:  # the texture only where the sample can light the point
            lk = lprim[k]
            value = emission(self.scene, self.scene.material[lk], lk, b1[k], b2[k])
        else:
            value = take(table.le, slot_k)
        seg = take(y, k)
        seg += take(table.normal_eps, slot_k)
        start = take(origin, lanes)
        if through is not None:  # lights below the surface: from p - eps n
            below = np.flatnonzero(cos_x[k] < 0)
            start[:, below] = take(through[1], lanes[below])
        seg -= start
        length = np.sqrt(dot(seg, seg))
        seg /= length  # aim the shadow ray between the offset end points
        if pdf_area is not None:
            pdf_k = pdf_area[k]
        else:
            pdf_k = table.pdf_area[slot_k] if choice is None else choice[k] / table.area[slot_k]
        return lanes, seg, cos_x[k], value, length, (pdf_k, dist2[k], cos_y[k])

    def _by_solid_angle(self, slot, p, shade, u, sample, pdf_area, choice=None):
        """The points (and barycentrics, and pdf_area as hit_pdf_area states it) of the lanes whose
        triangle (table rows slot, chosen with probability `choice` (m,), None: the table's)
        subtends a solid angle in range from p: their direction sampled by triangle_lights.Frame
        from u = (u1, u2), their point where it meets the triangle; the other lanes keep the area
        sample (y, b1, b2) and pdf_area given."""
        t = self.emitters
        v0, e1, e2 = take(t.v0, slot), take(t.e1, slot), take(t.e2, slot)
        lanes = np.flatnonzero(candidates(p, v0, e1, e2, t.area[slot]))
        if not len(lanes):
            return (*sample, pdf_area)
        frame = Frame(take(p, lanes), take(shade, lanes), take(v0, lanes), take(e1, lanes), take(e2, lanes))
        if not frame.use.any():
            return (*sample, pdf_area)
        w, p_sa = frame.sample(u[0][lanes], u[1][lanes])  # on every candidate, kept where frame.use
        point, b1, b2, d2, cos_y = frame.hit(w)
        keep, use = lanes[frame.use], frame.use
        y, b1_all, b2_all = (x.copy() for x in sample)
        pdf_area = pdf_area.copy()
        y[:, keep], b1_all[keep], b2_all[keep] = point[:, use], b1[use], b2[use]
        with np.errstate(invalid="ignore", over="ignore"):
            by_angle = (t.choice[slot[keep]] if choice is None else choice[keep]) * p_sa[use] * cos_y[use] / d2[use]
        pdf_area[keep] = np.nan_to_num(by_angle, nan=0.0, posinf=0.0)
        return y, b1_all, b2_all, pdf_area

    def _environment(self, env, u, shade, normal, through):
        """A direction of the environment map: its p_sa as an area density with d^2 = cos_y = 1."""
        wi, radiance, pdf_sa = self.environment.sample(u[1][env], u[2][env])
        cos_x = dot(wi, take(shade, env))
        ok = self._above(wi, cos_x, shade, normal, lambda a: take(a, env), through) & (pdf_sa > 0)
        k = np.flatnonzero(ok)
        ones = np.ones(len(k), np.float32)
        return (env[k], take(wi, k), cos_x[k], take(radiance, k), np.full(len(k), 1e30, dtype=np.float32),
                (pdf_sa[k] * self.source_prob[1], ones, ones))

    def _punctual(self, punct, light, surface, through):
        """A delta light: the irradiance E it gives a surface facing it, divided by P(light), seen
        from surface = (p, shade, normal, eps)."""
        p, shade, normal, eps = surface
        wi, dist, incident = self.scene.lights.illuminate(light, take(p, punct))
        cos_x = dot(wi, take(shade, punct))
        ok = self._above(wi, cos_x, shade, normal, lambda a: take(a, punct), through) & (max3(incident) > 0)
        k = np.flatnonzero(ok)
        # a point light sits in free space: the segment ends at it; directional: far away
        length = np.where(np.isfinite(dist[k]), dist[k] - eps[punct[k]], np.float32(1e30)).astype(np.float32)
        return punct[k], take(wi, k), cos_x[k], take(incident, k) / self.source_prob[2 + light[k]], length


def emission(scene, mat, prim, bu, bv) -> np.ndarray:
    """(3, m) emitted radiance at the hits: emission factor x emissive_tex.rgb, and for kinds whose
    emission is their base colour (Lobe.emission_times_vertex_colour: unlit) x the vertex colour too."""
    le = scene.materials.gather("emission", mat)
    tex = slot_values(scene, "emissive_tex", mat, prim, bu, bv, channels=(0, 1, 2))
    if tex is not None:
        le = le * tex[:3]
    if scene.color is not None:
        tinted = np.flatnonzero(EMISSION_TIMES_VERTEX_COLOUR[scene.materials.kind[mat]])
        if len(tinted):
            le[:, tinted] *= vertex_color(scene, prim[tinted], bu[tinted], bv[tinted])
    return le
