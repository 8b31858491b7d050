"""Wavefront path tracer: a batch of paths advances one bounce at a time, in named stages.

The depth loop of ``PathIntegrator.trace``, in pbrt-v4's order:

    intersect -> escaped rays (background, environment) -> emission at hits -> depth limit ->
    surface interaction (hit point, frames, material parameters) -> light sampling (NEE) ->
    BSDF sampling -> Russian roulette -> compaction

Every stage reads and writes struct-of-arrays data, vectors and colours component-major (3, m)
(see core/vector.py): ``PathState`` for the paths still alive, ``Interaction`` for their hits, and
integrator.lights.LightSample for next-event estimation.

Light through surfaces: for smooth lobes that transmit (rough glTF transmission), next-event
estimation samples lights on both sides of the surface and MIS-weights them against the BSDF's
transmitted samples as for reflection (issue 14). Refracting volumes may absorb (KHR_materials_volume,
Beer-Lambert): each path carries the absorption coefficient sigma_a of the medium it travels in, set
when a refracted ray enters a volume material and cleared when one leaves it, and every segment and
shadow ray inside is attenuated by exp(-sigma_a length). One medium at a time: media nested in
media, and cameras inside a medium, are not modelled (leaving any volume returns to vacuum).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import (
    Convention,
    Reported,
    density_in,
    light_density_in,
    light_estimator_weight,
    power_heuristic,
    sample_in,
)
from pathtracer.core.vector import (
    add_columns,
    dot,
    max3,
    orthonormal_basis,
    stack3,
    take,
)
from pathtracer.integrator.accel import Accelerator, RayOffsets
from pathtracer.integrator.guided import GuidedLanes, mix
from pathtracer.integrator.kinds import KindQueues
from pathtracer.integrator.lights import LightSampler, emission
from pathtracer.integrator.state import Interaction, Lanes, PathState, Vectors
from pathtracer.integrator.visibility import Visibility
from pathtracer.materials.base import Surface
from pathtracer.materials.frames import ShadingFrames
from pathtracer.materials.registry import LOBES

F32_1 = np.float32(1.0)
RR_MAX = np.float32(0.95)
RR_WINDOW = np.float32(3.0)  # guided roulette: q = 3 x expected / pixel (ADRRS's window of width 5: (1 + 5) / 2)
LD_BOUNCES = 1  # bounces whose light and BSDF samples come from the low-discrepancy sampler (more: +4-18% time, -1-6% relMSE)
# the rows of a bounce's u (3, m) that a sampler triple's (0,2)-net pair fills, and the row its third
# (1-D stratified) number fills: the point on the light, the BSDF direction; the light and lobe choice
NEE_LD_ROWS, BSDF_LD_ROWS = ((1, 2), 0), ((0, 1), 2)
# rows of the (AOV_ROWS, n) array trace() fills when asked for AOVs
AOV_LAYOUT = {"albedo": slice(0, 3), "normal": slice(3, 6), "depth": slice(6, 7), "position": slice(7, 10)}
AOV_ROWS = 10
# next-event estimation through smooth transmitting lobes (issue 14); False: lights on the wo side
# only and transmitted BSDF samples weighted 1, as before (benchmarks/transmission_nee.py compares)
NEE_THROUGH_TRANSMISSION = True


def transmittance(sigma: Vectors, length: Lanes) -> Vectors:
    """Beer-Lambert exp(-sigma length) per channel, (3, k) float32; exactly 1 where sigma = 0,
    also for infinite lengths (0 x inf would be NaN)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.where(sigma > 0, np.exp(-sigma * length), F32_1).astype(np.float32)


class PathIntegrator:
    """The wavefront path tracer of one scene and one render's settings: `settings` is the render's
    (render/settings.py RenderSettings; read here: max_depth, rr_depth (Mitsuba 3 semantics: 1 =
    emitters seen directly, 2 = direct lighting, -1 = unlimited, with Russian roulette from rr_depth
    on), pdf_convention, background_radiance), `environment` its environment map as the set-up
    loaded it (scene/environment.py EnvironmentMap) or None."""

    def __init__(self, scene, settings, environment=None, accel: Accelerator | None = None) -> None:
        self.scene, self.settings = scene, settings
        self.convention = settings.pdf_convention
        self.measures = Reported(LOBES, self.convention)  # the measure each lobe's densities are in
        self.accel = accel if accel is not None else Accelerator(scene.corners())
        self.offsets = RayOffsets(scene)
        # One gather per hit instead of five: rows [v0 | e1 | e2 | normal | err] of a component-major
        # (13, n) float32 table, err the hit point's error bound (accel.RayOffsets).
        self.triangles = np.ascontiguousarray(np.concatenate(
            [scene.v0, scene.e1, scene.e2, scene.normal, self.offsets.err[:, None]], axis=1).T, dtype=np.float32)
        self.visibility = Visibility(scene, self.accel, self.triangles, self.offsets)
        self.frames = ShadingFrames(scene, self.triangles[9:12])
        self.lights = LightSampler(scene, environment, self.offsets)
        self.background = np.asarray(settings.background_radiance, dtype=np.float32)
        self.has_background = bool(np.any(self.background > 0))
        self._lobe_flags(scene)

    def _lobe_flags(self, scene) -> None:
        """What the kinds present need: the lobes' wo, NEE (smooth lobes), refraction, measures."""
        self.queues = KindQueues(scene)  # the lanes grouped by kind, smooth kinds first
        lobes = self.queues.lobes
        self.needs_wo = any(lobe.needs_wo for lobe in lobes)
        self.eval_needs_wo = any(lobe.needs_wo for lobe in lobes if lobe.smooth)  # NEE evaluates smooth lobes only
        self.any_smooth = any(lobe.smooth for lobe in lobes)
        self.all_smooth = all(lobe.smooth for lobe in lobes)
        self.transmits = any(lobe.transmits for lobe in lobes)
        self._media_flags(scene)

    def _media_flags(self, scene) -> None:
        """Per material (indexed by material), as each material's lobe states it (base.Lobe):
        through_material, NEE on both sides (lights_below), and with `through` some used material
        has it; volume_material, a refraction enters or leaves a volume (refracts_into_volume);
        sigma_material (3, n), the volumes' absorption (None: no used one absorbs)."""
        materials, used = scene.materials, np.unique(scene.material)
        n = len(materials)
        through, volume, sigma = np.zeros(n, bool), np.zeros(n, bool), np.zeros((n, 3), np.float32)
        for code in np.unique(materials.kind):
            lobe = LOBES.get(int(code))
            if lobe is not None:
                rows = materials.kind == code
                through[rows] = lobe.lights_below(materials)[rows]
                volume[rows] = lobe.refracts_into_volume(materials)[rows]
                sigma[rows] = lobe.absorption(materials)[rows]
        self.through_material = through & NEE_THROUGH_TRANSMISSION
        self.through = bool(self.through_material[used].any())
        self.volume_material = volume
        self.sigma_material = np.ascontiguousarray(sigma.T) if np.any(sigma[used] > 0) else None

    # --------------------------------------------------------------------- trace
    def trace(self, origin: np.ndarray, direction: np.ndarray, rng: np.random.Generator,
              sampler=None, aov: np.ndarray | None = None, guiding=None, rays: np.ndarray | None = None) -> np.ndarray:
        """Radiance along each primary ray: (3, n) float32, component-major.

        origin, direction : (3, n) float32 in scene coordinates, unit directions.
        sampler : a sobol.SobolSampler for the n lanes (pair 0 is the camera's), or None. It gives
        every number of the light sample and of the BSDF sample of the first LD_BOUNCES bounces
        (triples 2d - 1 and 2d at depth d), where stratification pays; the others come from rng.
        aov : (AOV_ROWS, n) float32 zeros to fill with the AOVs (AOV_LAYOUT), or None: no AOV work.
        guiding : (guide, recorder, estimate) or None: guide an integrator/guiding.py SDTree that BSDF
        samples of smooth lobes mix in, or None; recorder a guided.Recorder that keeps every smooth
        vertex's record, or None; estimate (n,) float32 each lane's pixel mean so far (with a guide:
        its Russian roulette), or None.
        rays : (n,) int32 zeros to count each lane's intersection rays in (its path's length), or None.
        """
        result = np.zeros((3, direction.shape[1]), dtype=np.float32)
        state = PathState.start(origin, direction, self.measures.per_lane, self.transmits, aov is not None)
        if self.sigma_material is not None:  # the camera is in vacuum
            state.sigma_a = np.zeros((3, direction.shape[1]), dtype=np.float32)
        if self.lights.needs_prev:  # the camera ray's emission has full weight: never read
            state.prev_p = state.prev_n = np.zeros((3, direction.shape[1]), dtype=np.float32)
        max_depth, depth = self.settings.max_depth, 1
        guide, recorder, estimate = guiding or (None, None, None)
        while len(state.lane):
            if rays is not None:
                rays[state.lane] += 1
            hits = self.visibility.intersect(state.origin, state.direction, rng)
            if state.sigma_a is not None:
                self._absorb(state, hits)
            state, hits = self._escaped(state, hits, result)
            if not len(state.lane):
                break
            it = self._hit_points(state, hits)
            self._emission(state, it, result)
            last = 0 <= max_depth <= depth
            if last and aov is None:
                break
            self._surface(state, it)
            if guide is not None:
                it.guided = GuidedLanes(guide, it.p, it.shade, self._reflects_only(it))
            if aov is not None:
                self._record_aovs(state, it, aov, depth)
                if last:
                    break
            ld = sampler if sampler is not None and depth <= LD_BOUNCES else None
            if self.lights.has_lights and self.any_smooth:
                u = self._uniforms(rng, ld, 2 * depth - 1, state.lane, NEE_LD_ROWS)
                self._next_event(state, it, u, ld is not None, rng, result)
            p_sa = self._sample_bsdf(state, it, self._uniforms(rng, ld, 2 * depth, state.lane, BSDF_LD_ROWS), rng,
                                     recorder is not None)
            if recorder is not None:
                recorder.add(state.lane, it.p, state.direction, p_sa, state.beta, result,
                             None if it.guided is None else it.guided.leaf)
            depth += 1
            state = self._roulette(state, rng, depth, self._expected(state, it, estimate))
        return result

    @staticmethod
    def _uniforms(rng, ld, pair: int, lane: np.ndarray, rows: tuple) -> np.ndarray:
        """A bounce's u (3, m) float32 for one use (NEE or the BSDF): all from rng, or, with rows =
        ((a, b), c), the low-discrepancy sampler's triple `pair`: its (0,2)-net pair in rows a and b,
        its third number in row c."""
        m = len(lane)
        if ld is None:
            return rng.random((3, m), dtype=np.float32)
        (a, b), c = rows
        u = np.empty((3, m), dtype=np.float32)
        u[a], u[b], u[c] = ld.triple(pair, lane)
        return u

    # ------------------------------------------------------------------- absorption
    @staticmethod
    def _absorb(state: PathState, hits) -> None:
        """Beer-Lambert along the segments just traced: beta *= exp(-sigma_a t) on the lanes in an
        absorbing medium (a ray that escapes from one travels infinitely far: 0 where sigma_a > 0)."""
        t, prim = hits[0], hits[1]
        inside = np.flatnonzero(max3(state.sigma_a) > 0)
        if not len(inside):
            return
        length = np.where(prim[inside] >= 0, t[inside], np.float32(np.inf))
        state.beta[:, inside] *= transmittance(state.sigma_a[:, inside], length)

    def _medium_across(self, sigma: Vectors, it: Interaction, lanes: np.ndarray) -> Vectors:
        """(3, k) absorption coefficient on the far side of the surface at `lanes` for rays in the
        medium `sigma` (3, k): a volume material's own entering it, 0 (vacuum) leaving it, the same
        medium through thin walls and non-transmitting materials (no nesting)."""
        mat = it.mat[lanes]
        entered = np.where(it.entering[lanes], take(self.sigma_material, mat), np.float32(0.0))
        return np.where(self.volume_material[mat], entered, sigma).astype(np.float32)

    # ----------------------------------------------------------------- escaped rays
    def _escaped(self, state: PathState, hits, result):
        """Reads state (beta, direction, and for MIS density, density_sa, cos, no_mis) and hits; adds
        the background and the MIS-weighted environment to `result` for the rays that hit nothing;
        returns the state and the hits of the others (the traced origin is dropped)."""
        t, prim, bu, bv = hits
        state.origin = None
        hit = np.flatnonzero(prim >= 0)
        if len(hit) == len(state.lane):  # closed scenes: a compaction for the kind order alone
            order = self.queues.order(prim)
            return (state, hits) if order is None else (state.compact(order), tuple(h[order] for h in hits))
        miss = np.flatnonzero(prim < 0)
        if self.has_background:
            add_columns(result, state.lane[miss], take(state.beta, miss) * self.background[:, None])
        if self.lights.environment is not None:
            d = take(state.direction, miss)
            weight = np.ones(len(miss), dtype=np.float32)
            ns = np.flatnonzero(~state.no_mis[miss])
            if len(ns):  # MIS against NEE's sampling of the map
                mn, ones = miss[ns], np.ones(len(ns), np.float32)
                pdf_env = self.lights.environment_pdf_sa(take(d, ns))
                density_env = light_density_in(pdf_env, ones, state.cos[mn], ones, self.convention,
                                               None if state.density_sa is None else state.density_sa[mn])
                weight[ns] = power_heuristic(state.density[mn], density_env, self.convention)
            add_columns(result, state.lane[miss], take(state.beta, miss) * self.lights.environment.lookup(d) * weight)
        hit = self.queues.sorted(hit, prim)  # the compaction also sorts by kind: groups become slices
        return state.compact(hit), (t[hit], prim[hit], bu[hit], bv[hit])

    # ------------------------------------------------------------ hits and emission
    def _hit_points(self, state: PathState, hits) -> Interaction:
        """The hit point, geometric normal and material of every lane (state: direction)."""
        t, prim, bu, bv = hits
        tri = take(self.triangles, prim)
        p = tri[3:6] * bu  # v0 + bu e1 + bv e2, summed in that order
        p += tri[0:3]
        p += bv * tri[6:9]
        cos_o = -dot(state.direction, tri[9:12])  # > 0 when the ray hits the front face
        return Interaction(t=t, prim=prim, bu=bu, bv=bv, tri=tri, p=p, cos_o=cos_o, mat=take(self.scene.material, prim))

    def _emission(self, state: PathState, it: Interaction, result) -> None:
        """Emitters hit on their front face add beta Le, MIS-weighted against NEE unless no_mis
        (reads state: beta, density, density_sa, cos, no_mis; it: t, prim, bu, bv, cos_o, mat)."""
        if not self.lights.emitters.count:
            return
        pdf_area = self.lights.area_pdf(it.prim)
        e = np.flatnonzero((pdf_area > 0) & (it.cos_o > 0))
        if not len(e):
            return
        weight = np.ones(len(e), dtype=np.float32)
        ns = ~state.no_mis[e]
        if ns.any():
            en = e[ns]
            t2, pdf_en = it.t[en] * it.t[en], pdf_area[en]
            if state.prev_p is not None:  # NEE may sample these triangles by solid angle from the last vertex
                pdf_en = self.lights.hit_pdf_area(it.prim[en], take(state.prev_p, en), take(state.prev_n, en),
                                                  take(it.p, en), pdf_en, t2, it.cos_o[en])
            density_light = light_density_in(pdf_en, t2, state.cos[en], it.cos_o[en],
                                             self.convention, None if state.density_sa is None else state.density_sa[en])
            weight[ns] = power_heuristic(state.density[en], density_light, self.convention)
        le = emission(self.scene, it.mat[e], it.prim[e], it.bu[e], it.bv[e])
        add_columns(result, state.lane[e], take(state.beta, e) * le * weight)

    # ----------------------------------------------------------- surface interaction
    def _surface(self, state: PathState, it: Interaction) -> None:
        """Fills it: normals facing wo, the shading frame, wo in it, the offset origin, and the
        material parameters per kind (textures applied)."""
        side = np.copysign(F32_1, it.cos_o)
        it.normal = it.tri[9:12] * side  # two-sided: the geometric normal on the incoming side
        it.entering = side > 0
        it.shade = it.normal if not self.frames.enabled else \
            self.frames.normal(it.prim, it.bu, it.bv, side, it.normal, state.direction, it.mat)
        it.tangent, it.bitangent = orthonormal_basis(it.shade)
        if self.needs_wo:
            d = state.direction
            it.wo_local = stack3(-dot(d, it.tangent), -dot(d, it.bitangent), -dot(d, it.shade))
        it.eps = self.offsets.at(it.p, it.tri[12])  # tri[12]: the error bound of p = v0 + u e1 + v e2
        it.origin = it.eps * it.normal  # p + eps n: leaves on the wo side (reflection and shadow rays)
        it.origin += it.p
        if self.transmits:
            it.below = it.p - it.eps * it.normal  # refracted rays (and shadow rays below) leave from the other side
        self._group_by_kind(it, state.direction)

    def _group_by_kind(self, it: Interaction, direction: Vectors) -> None:
        """it.groups: (lobe, lanes, parameters) per material kind present, the lanes a slice of the
        kind order the escape stage leaves them in (queues.slices; it.rank, it.smooth_end: the end
        of the smooth kinds' lanes), the parameters as the lobe makes them (base.Lobe.parameters)."""
        it.rank, slices, it.smooth_end = self.queues.slices(it.prim)
        it.groups = [(lobe, idx, lobe.parameters(self.scene, self.frames, self.queues.columns[lobe],
                                                 self._surface_of(it, direction, idx))) for lobe, idx in slices]

    @staticmethod
    def _reflects_only(it: Interaction) -> np.ndarray:
        """(m,) bool: the lane's lobe samples no direction below the surface (guided.GuidedLanes folds)."""
        fold = np.ones(len(it.mat), dtype=bool)
        for lobe, idx, _ in it.groups:
            if lobe.transmits:
                fold[idx] = False
        return fold

    @staticmethod
    def _surface_of(it: Interaction, direction: Vectors, idx: slice) -> Surface:
        """The lanes idx of the interaction as a lobe's parameters read them (views)."""
        return Surface(it.mat[idx], it.prim[idx], it.bu[idx], it.bv[idx], it.shade[:, idx], it.tangent[:, idx],
                       it.bitangent[:, idx], it.normal[:, idx], it.cos_o[idx], direction[:, idx],
                       None if it.wo_local is None else it.wo_local[:, idx])

    def _record_aovs(self, state: PathState, it: Interaction, aov: np.ndarray, depth: int) -> None:
        """AOVs of the lanes' columns (reads it: t, p, shade, groups; state: beta, aov_pending):
        depth (distance along the camera ray) and world position of the first hit; albedo (the
        lobe's reflectance colour times the throughput of the delta bounces before it) and the
        shading normal (world space, facing the camera side) of the first non-delta hit."""
        if depth == 1:
            aov[AOV_LAYOUT["depth"].start, state.lane] = it.t
            aov[AOV_LAYOUT["position"], state.lane] = it.p + self.scene.center.astype(np.float32)[:, None]
        for lobe, idx, P in it.groups:
            if not lobe.smooth:
                continue
            lanes = np.arange(len(state.lane))[idx]
            now = np.flatnonzero(state.aov_pending[lanes])  # positions within the group
            if not len(now):
                continue
            rows = lanes[now]
            aov[AOV_LAYOUT["albedo"], state.lane[rows]] = take(lobe.albedo(P), now) * take(state.beta, rows)
            aov[AOV_LAYOUT["normal"], state.lane[rows]] = take(it.shade, rows)
            state.aov_pending[rows] = False

    # ------------------------------------------------------ next-event estimation
    def _next_event(self, state: PathState, it: Interaction, u, stratified: bool, rng, result) -> None:
        """One light sample per lane (integrator.lights.LightSampler), the BSDF evaluated for it, MIS against
        BSDF sampling for area lights and the environment; unoccluded contributions beta f |cos| Le /
        p (weighted) are added to `result`. Delta lobes receive nothing. On lanes of through_material
        lights below the surface count too (the BSDF evaluated for wi below, which transmits)."""
        n = slice(None) if it.smooth_end is None else slice(0, it.smooth_end)  # the smooth lanes first
        through = None
        if self.through and (lanes_through := self.through_material[it.mat[n]]).any():
            through = (lanes_through, it.below[:, n])
        ls = self.lights.sample(u[:, n], it.p[:, n], it.shade[:, n], it.normal[:, n], it.origin[:, n], it.eps[n],
                                stratified, through)
        if not len(ls.lane):  # no lane has a light above its surface (or below it, through it)
            return
        f, density_bsdf = self._eval_lobes(it, ls)
        contrib = np.empty_like(f) if ls.n_mis < len(ls.lane) else None
        if ls.n_mis:
            k = slice(0, ls.n_mis)
            sa = self.measures.lanes(lambda: self.scene.materials.kind[it.mat[ls.lane[k]]])
            density_light = light_density_in(ls.pdf_area, ls.dist2, ls.cos_x[k], ls.cos_y, self.convention, sa)
            mis = light_estimator_weight(f[:, k], ls.cos_x[k], density_light, self.convention, sa) * \
                power_heuristic(density_light, density_bsdf[k], self.convention)
            if contrib is None:
                contrib = mis
            else:
                contrib[:, k] = mis
        if ls.n_mis < len(ls.lane):  # delta lights: f |cos| E / P, no MIS (BSDFs cannot hit them)
            cos = ls.cos_x[ls.n_mis:]
            contrib[:, ls.n_mis:] = f[:, ls.n_mis:] * (cos if through is None else np.abs(cos))
        contrib *= take(state.beta, ls.lane)
        contrib *= ls.value
        self._shadow_rays(state, it, ls, contrib, rng, result)

    def _shadow_rays(self, state: PathState, it: Interaction, ls, contrib: Vectors, rng, result) -> None:
        """Adds the contributions (3, k) of the light samples `ls` whose shadow rays are free to
        `result`: rays from it.origin, or it.below for lights below the surface (cos_x < 0), through
        the medium on their side, exp(-sigma_a length)."""
        below = ls.cos_x < 0 if self.through else None
        if state.sigma_a is not None:
            sigma = take(state.sigma_a, ls.lane)
            if below is not None and below.any():
                sigma = np.where(below, self._medium_across(sigma, it, ls.lane), sigma)
            contrib *= transmittance(sigma, ls.length)
        live = np.flatnonzero(max3(contrib) > 0)
        lanes = ls.lane[live]
        start = take(it.origin, lanes)
        if below is not None:
            rows = np.flatnonzero(below[live])
            start[:, rows] = take(it.below, lanes[rows])
        free = np.flatnonzero(~self.visibility.occluded(start, take(ls.wi, live), ls.length[live], rng))
        add_columns(result, state.lane[lanes[free]], take(contrib, live[free]))

    def _eval_lobes(self, it: Interaction, ls):
        """f (3, k) and the BSDF density (k,) of the light sample directions, per kind."""
        k = len(ls.lane)
        wi_local = None  # no smooth lobe but diffuse, which reads only z = cos_x (and no wo)
        if self.eval_needs_wo:
            wi_local = stack3(dot(ls.wi, take(it.tangent, ls.lane)), dot(ls.wi, take(it.bitangent, ls.lane)), ls.cos_x)
        sub_rank = take(it.rank, ls.lane) if it.rank is not None else None
        parts = []  # (rows, f, density) per kind
        for lobe, idx, P_group in it.groups:
            if not lobe.smooth:
                continue
            rows = slice(None) if sub_rank is None else np.flatnonzero(sub_rank == self.queues.rank_of[lobe])
            lanes = ls.lane[rows]
            if not len(lanes):
                continue
            # the group's parameters at these lanes: P_group holds the kind's lanes in order
            at = lanes - (idx.start or 0)
            P = P_group.take(at)
            wo = take(it.wo_local, lanes) if wi_local is not None else None
            wi = wi_local[:, rows] if wi_local is not None else np.broadcast_to(ls.cos_x[rows], (3, len(lanes)))
            lobe_density = lobe.density(P, wo, wi, it.entering[lanes])
            if it.guided is not None:  # the density of the mixture the BSDF sample is drawn from
                lobe_density = it.guided.density(lobe_density, lanes, ls.wi[:, rows])
            parts.append((rows, lobe.eval(P, wo, wi, it.entering[lanes]),
                          density_in(lobe_density, wi[2], self.measures.of(lobe))))
        if len(parts) == 1 and len(parts[0][2]) == k:  # one kind at every sample: its arrays are the result
            return parts[0][1], parts[0][2]
        f, density = np.zeros((3, k), dtype=np.float32), np.zeros(k, dtype=np.float32)
        for rows, f_kind, density_kind in parts:
            f[:, rows], density[rows] = f_kind, density_kind
        return f, density

    # ---------------------------------------------------------------- BSDF sampling
    def _sample_bsdf(self, state: PathState, it: Interaction, u, rng, record: bool = False):
        """Samples every lane's lobe (mixed with the guide where it.guided says): the next ray
        (origin, direction), beta *= weight, and the sample's density, cos, no_mis, measure and eta
        scale for the next hit. Returns, with `record`, each sample's p_sa (m,) (0: not recorded,
        delta lobes), else None."""
        wi_local, weight, density, delta, eta2, p_sa = self._sample_lobes(state, it, u, rng, record)
        # unit to float32 rounding: the local direction is unit and the frame orthonormal
        direction = it.tangent * wi_local[0]
        direction += it.bitangent * wi_local[1]
        direction += it.shade * wi_local[2]
        if it.shade is not it.normal:  # no leaks: wi must be on the side of the actual surface it claims
            weight[:, (dot(direction, it.normal) > 0) != (wi_local[2] > 0)] = 0
        state.direction, state.beta, state.origin = direction, state.beta * weight, it.origin
        state.density, state.cos, state.no_mis = density, np.abs(wi_local[2]), delta
        if state.prev_p is not None:
            state.prev_p, state.prev_n = it.p, it.shade
        if eta2 is not None:
            state.eta_scale = state.eta_scale * eta2
        state.density_sa = self.measures.lanes(lambda: self.scene.materials.kind[it.mat])
        if self.transmits:  # refracted rays leave from the other side
            # where NEE samples lights on the wo side only, light reached through a surface is
            # counted by BSDF sampling alone: full MIS weight, like a delta sample
            down = wi_local[2] < 0
            state.no_mis = delta | (down & ~self.through_material[it.mat] if self.through else down)
            below = np.flatnonzero(down)
            state.origin = it.origin.copy()  # it.origin stays the wo-side point
            state.origin[:, below] = it.below[:, below]
            if state.sigma_a is not None and len(below):  # entering or leaving a volume
                state.sigma_a[:, below] = self._medium_across(state.sigma_a[:, below], it, below)
        return p_sa

    def _sample_lobes(self, state: PathState, it: Interaction, u, rng, record: bool) -> tuple:
        """Each kind's lobe sampled at its lanes, stated in the convention: (wi_local (3, m),
        weight (3, m), density (m,), delta (m,), eta2 (m,) the (eta_t/eta_i)^2 of the samples or
        None when nothing refracts, p_sa (m,) with `record` else None); one kind's arrays are used
        as they are."""
        m = len(state.lane)
        parts = []
        for lobe, idx, P in it.groups:
            wo = None if it.wo_local is None else it.wo_local[:, idx]  # a slice: views
            entering = it.entering[idx]
            sample = lobe.sample(P, wo, u[:, idx], entering)
            wi, (weight, density) = sample.wi, sample_in(sample, lobe.natural, self.convention,
                                                         lambda: lobe.eval(P, wo, sample.wi, entering))
            p_sa = None
            if record:
                p_sa = (density_in(sample.density, wi[2], Convention.SOLID_ANGLE) if lobe.smooth
                        else np.zeros(len(sample.delta), np.float32))
            if it.guided is not None and lobe.smooth:
                wi, weight, density, p_sa = self._guide_lobe((lobe, P, wo, entering), sample, it, idx, rng,
                                                            (wi, weight, density, p_sa))
            eta2 = lobe.eta_squared(P, wi, entering)  # None: the lobe refracts nothing
            parts.append((idx, wi, weight, density, sample.delta, eta2, p_sa))
        if len(parts) == 1:  # one kind at every lane
            _, wi, weight, density, delta, eta2, p_sa = parts[0]
            return wi, weight, density, delta, eta2 if state.eta_scale is not None else None, p_sa
        wi_local, weight = np.empty((3, m), dtype=np.float32), np.empty((3, m), dtype=np.float32)
        density, delta = np.empty(m, dtype=np.float32), np.empty(m, dtype=bool)
        eta2 = np.ones(m, dtype=np.float32) if state.eta_scale is not None else None
        p_sa = np.zeros(m, dtype=np.float32) if record else None
        for idx, wi_k, weight_k, density_k, delta_k, eta2_k, p_sa_k in parts:
            wi_local[:, idx], weight[:, idx], density[idx], delta[idx] = wi_k, weight_k, density_k, delta_k
            if eta2 is not None and eta2_k is not None:
                eta2[idx] = eta2_k
            if p_sa is not None:
                p_sa[idx] = p_sa_k
        return wi_local, weight, density, delta, eta2, p_sa

    def _guide_lobe(self, kind: tuple, sample, it: Interaction, idx: slice, rng, plain: tuple) -> tuple:
        """One kind's (wi, weight, density, p_sa) with its guided lanes' samples from the mixture of
        the guide and the lobe (kind: lobe, P, wo, entering; integrator/guided.py mix); `plain` the
        lobe's own, kept elsewhere."""
        lanes = np.arange(len(it.mat))[idx]
        frame = (it.tangent[:, idx], it.bitangent[:, idx], it.shade[:, idx])
        rows, wi_g, weight_g, density_g, p_sa_g = mix(kind, sample, frame, lanes, it.guided, rng, self.measures.of(kind[0]))
        if isinstance(rows, slice):  # every lane guided: the mixture's arrays are the kind's
            return wi_g, weight_g, density_g, None if plain[3] is None else p_sa_g
        if not len(rows):
            return plain
        wi, weight, density, p_sa = (None if a is None else a.copy() for a in plain)
        wi[:, rows], weight[:, rows], density[rows] = wi_g, weight_g, density_g
        if p_sa is not None:
            p_sa[rows] = p_sa_g
        return wi, weight, density, p_sa

    # ------------------------------------------------------- roulette and compaction
    @staticmethod
    def _expected(state: PathState, it: Interaction, estimate):
        """(m,) float32 each path's expected contribution relative to its pixel's mean, beta x (the
        mean radiance the guide's leaf found arriving along sampled directions) / (the pixel's mean),
        for the guide's Russian roulette; NaN where either is unknown (0); None without a guide."""
        if it.guided is None or estimate is None:
            return None
        radiance, pixel = it.guided.guide.radiance[it.guided.leaf], estimate[state.lane]
        known = (radiance > 0) & (pixel > 0)
        return np.where(known, max3(state.beta) * radiance / np.where(known, pixel, F32_1), np.float32(np.nan))

    def _roulette(self, state: PathState, rng, depth: int, expected=None) -> PathState:
        """Past rr_depth a path survives with probability q = min(max(beta) eta_scale, RR_MAX) and
        is divided by q (unbiased; eta_scale as in Mitsuba and pbrt, so that radiance scaled by
        1/eta^2 inside glass is not killed more often than its energy warrants); with the guide's
        `expected` contribution relative to the pixel (where known), q = min(RR_WINDOW x expected
        x eta_scale, RR_MAX) instead (Vorba and Krivanek 2016's adjoint-driven roulette, without
        splitting: a path that can still matter to its pixel is kept, however small its beta); paths
        with zero throughput end. Returns the compacted state."""
        beta_max = max3(state.beta)
        if depth > self.settings.rr_depth:
            q = beta_max if expected is None else np.where(np.isnan(expected), beta_max, RR_WINDOW * expected)
            q = np.minimum(q if state.eta_scale is None else q * state.eta_scale, RR_MAX)
            survive = rng.random(len(state.lane), dtype=np.float32) < q
            state.beta /= np.where(survive, q, F32_1)
            alive = np.flatnonzero(survive & (beta_max > 0))
        else:
            alive = np.flatnonzero(beta_max > 0)
        return state if len(alive) == len(state.lane) else state.compact(alive)
