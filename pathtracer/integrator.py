"""Wavefront path tracer: a batch of paths advances one bounce at a time.

Stages per bounce, in order: intersect; escaped paths pick up the background;
emission of hit emitters (MIS-weighted against next-event estimation); stop at
the maximum depth; next-event estimation with shadow rays; BSDF sampling per
material kind; Russian roulette; compaction of the paths still alive.

All per-path state is struct-of-arrays, vectors and colours component-major (see sampling.py):
    lane          (m,) int64    which column of the batch result the path adds to
    origin, dir   (3, m) float32 the ray to trace next (dir unit length)
    beta          (3, m) float32 path throughput: product of estimator weights
    prev_density  (m,) float32  density of the last BSDF sample, in the convention
    prev_cos      (m,) float32  cos theta of that sample at its vertex (for p_area -> p_proj)
    prev_specular (m,) bool     True for the camera ray (emission seen with weight 1)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .accel import Accelerator
from . import shading
from .bsdf import LOBES
from .lights import EmitterTable
from .measures import Convention, estimator_weight, flagged_estimator_weight, flagged_light_density, light_density, \
    power_heuristic, solid_angle_density
from .sampling import add_columns, dot, max3, orthonormal_basis, stack3, take
from .scene import ALPHA_MASK

# Ray origins move off the surface along the geometric normal n by
#   |n| . ERR_REL (|v0| + |e1| + |e2|)       the float32 error bound of p = v0 + u e1 + v e2 (8 ulps
#                                            of each term for any u, v <= 1, projected on the normal:
#                                            0 for a plane through exact coordinates, whatever its size)
# + EPS_REL max|p|                           16 ulps of the point itself, for Embree's hit test
# + EPS_ABS x scene diagonal                 a floor for points at the origin.
ERR_REL = np.float32(2.0 ** -21)
EPS_REL = np.float32(2.0 ** -19)
EPS_ABS = 1e-9

F32_0 = np.float32(0.0)
SHADE_MIN_COS = np.float32(0.01)  # smallest wo . n_s kept when bending shading normals
MAX_ALPHA_SKIPS = 64  # transparent (alpha) surfaces a ray may pass through before it stops
F32_1 = np.float32(1.0)
RR_MAX = np.float32(0.95)
LD_BOUNCES = 1  # bounces whose light point and BSDF direction come from the low-discrepancy sampler


def uv_tangents(scene, uv_set: int) -> np.ndarray:
    """(6, n) float32 per-triangle T = dP/du and B = -dP/dv of a uv set (zero where the mapping
    is degenerate), from e1 = du1 T' + dv1 B', e2 = du2 T' + dv2 B' solved for T', B'."""
    uv = scene.uv[uv_set].astype(np.float64)
    du1, dv1 = uv[:, 2] - uv[:, 0], uv[:, 3] - uv[:, 1]
    du2, dv2 = uv[:, 4] - uv[:, 0], uv[:, 5] - uv[:, 1]
    det = du1 * dv2 - du2 * dv1
    good = np.abs(det) > 1e-20
    r = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)[:, None]
    e1, e2 = scene.e1.astype(np.float64), scene.e2.astype(np.float64)
    t = (e1 * dv2[:, None] - e2 * dv1[:, None]) * r
    b = -(e2 * du1[:, None] - e1 * du2[:, None]) * r
    return np.ascontiguousarray(np.concatenate([t, b], axis=1).T, dtype=np.float32)


@dataclass
class TraceSettings:
    """max_depth: Mitsuba 3 semantics (1 = emitters seen directly, 2 = direct lighting,
    -1 = unlimited, with Russian roulette); rr_depth: first depth with roulette."""

    max_depth: int = 8
    convention: Convention = Convention.PROJECTED
    background: tuple = (0.0, 0.0, 0.0)
    rr_depth: int = 5
    environment: object = None  # environment.EnvironmentMap or None


class PathIntegrator:
    def __init__(self, scene, settings: TraceSettings, accel: Accelerator | None = None) -> None:
        self.scene = scene
        self.settings = settings
        self.accel = accel if accel is not None else Accelerator(scene.corners())
        self.kinds = scene.kinds_present()
        lobes = [LOBES[k] for k in self.kinds]
        self.needs_wo = any(lobe.needs_wo for lobe in lobes)
        self.any_smooth = any(lobe.smooth for lobe in lobes)
        self.all_smooth = all(lobe.smooth for lobe in lobes)
        self.transmits = any(getattr(lobe, "transmits", False) for lobe in lobes)
        self.smooth_kind = np.zeros(max(LOBES) + 1, dtype=bool)
        self.kind_solid_angle = np.zeros(max(LOBES) + 1, dtype=bool)  # FLAGGED: lobe reports p_sa
        for kind, lobe in LOBES.items():
            self.smooth_kind[kind] = lobe.smooth
            self.kind_solid_angle[kind] = lobe.natural is Convention.SOLID_ANGLE
        self.flagged = settings.convention is Convention.FLAGGED
        self.eps_abs = np.float32(EPS_ABS * max(scene.extent, 1e-30))
        # NEE chooses a light source by power: the area emitters (one entry, then a triangle by
        # power), the environment map (one entry) and each punctual light
        lum = np.array([0.2126, 0.7152, 0.0722])
        radius = 0.5 * scene.extent
        self.environment = settings.environment
        self.emitters = EmitterTable(scene, self.eps_abs, EPS_REL, offset_err=ERR_REL)
        area_power = self.emitters.total_power @ lum
        env_power = np.pi ** 2 * radius ** 2 * self.environment.mean_luminance if self.environment else 0.0
        punctual_power = scene.lights.power(radius) if scene.lights is not None else np.zeros(0)
        power = np.concatenate([[area_power, env_power], punctual_power])
        self.has_lights = bool(power.sum() > 0)
        prob = power / power.sum() if self.has_lights else np.zeros_like(power)
        self.source_cdf = np.cumsum(prob).astype(np.float32)
        if self.has_lights:
            self.source_cdf[np.flatnonzero(prob > 0)[-1]:] = 1.0
        self.source_prob = prob.astype(np.float32)  # [area, environment, punctual...]
        self.emitters.rescale(float(prob[0]))  # the area emitters' share of NEE samples
        self.background = np.asarray(settings.background, dtype=np.float32)
        self.has_background = bool(np.any(self.background > 0))
        # Normal maps need per-triangle tangents dP/du, -dP/dv for the uv sets they use.
        self.normal_maps = "normal_tex" in scene.materials.slots
        self.tangents = {k: uv_tangents(scene, k) for k in scene.uv} if self.normal_maps else {}
        self.shading = scene.shading_normal is not None or self.normal_maps
        self.has_alpha = bool(np.any(scene.materials.alpha_mode[np.unique(scene.material)] > 0))
        # One gather per hit instead of five: rows [v0 | e1 | e2 | normal | err] of a component-major
        # (13, n) float32 table, err = ERR_REL |n| . (|v0| + |e1| + |e2|), the hit-point error
        # bound for any u, v <= 1.
        err = ERR_REL * np.sum(np.abs(scene.normal) * (np.abs(scene.v0) + np.abs(scene.e1) + np.abs(scene.e2)), axis=1)
        self.triangles = np.ascontiguousarray(np.concatenate(
            [scene.v0, scene.e1, scene.e2, scene.normal, err[:, None]], axis=1).T, dtype=np.float32)
        # per-corner shading normals (9, n) and glTF tangents (12, n), component-major
        self.corner_normals = None if scene.shading_normal is None else \
            np.ascontiguousarray(scene.shading_normal.T, dtype=np.float32)
        self.corner_tangents = None if scene.tangent is None else np.ascontiguousarray(scene.tangent.T, dtype=np.float32)

    # ------------------------------------------------------------------ helpers
    def offset(self, p: np.ndarray, tri: np.ndarray) -> np.ndarray:
        """(m,) float32 distance to move origins at p (3, m) off their triangle (tri: its gathered
        columns of self.triangles, whose last row bounds the error of p = v0 + u e1 + v e2)."""
        return tri[12] + EPS_REL * max3(np.abs(p)) + self.eps_abs

    def _next_event(self, u, p, shade, normal, origin, tangent, bitangent, wo_local, entering, mat,
                    kind_of_lane, groups, position_in_group, beta, eps, stratified=False):
        """One light sample per lane, by power among the area emitters (one entry) and the
        punctual lights, from u (3, m) float32: u[0] picks the source (and the triangle), u[1], u[2]
        the point on it; when `stratified` ((u[1], u[2]) a low-discrepancy pair), u[1] picks the
        triangle and its remainder places the point, keeping the pair stratified over the light. Returns the lanes that receive light if unoccluded, their contributions
        (3, k), and the shadow rays (start (3, k), unit direction (3, k), length (k,)).

        Area emitters: contrib = beta * estimator_weight(f, cos_x, p_light) * w_mis * Le, the
        light density in the convention's measure and MIS against the BSDF.
        Delta lights: contrib = beta * f * cos_x * E / P(light), no MIS (BSDFs cannot hit them).
        """
        conv, materials = self.settings.convention, self.scene.materials
        m = p.shape[1]
        if self.source_prob[0] == 1:  # only area emitters: no choice of source to make
            area, env, punct = None, np.zeros(0, np.int64), np.zeros(0, np.int64)
            u_area, u1, u2 = u[0], u[1], u[2]
        else:
            source = np.minimum(np.searchsorted(self.source_cdf, u[0], side="right"), len(self.source_cdf) - 1)
            area, env = np.flatnonzero(source == 0), np.flatnonzero(source == 1)
            punct = np.flatnonzero(source >= 2)
            light_index = source[punct] - 2
            u_area = np.minimum(u[0][area] / self.source_cdf[0], np.float32(1.0 - 2 ** -24))  # reused inside the area entry
            u1, u2 = u[1][area], u[2][area]
        if stratified:  # (u1, u2) stratified: u1 picks the triangle and, reused, the point on it
            u_area, u1, reuse = u1, None, u_area
        else:
            reuse = None

        def lanes_of(index):  # the per-lane arrays restricted to a source's lanes (None: all)
            return (lambda a: a) if index is None else (lambda a: take(a, index))

        lanes, wi_parts, cos_parts, scale_parts, density_parts, length_parts = [], [], [], [], [], []
        if area is None or len(area):
            sub = lanes_of(area)
            y, ny, pdf_area_y, le, ny_eps, (lprim, b1, b2) = self.emitters.sample(u_area, u1, u2, reuse)
            to_light = y - sub(p)
            dist2 = dot(to_light, to_light)
            inv_dist = F32_1 / np.sqrt(np.where(dist2 > 0, dist2, F32_1))
            wi = to_light * inv_dist
            cos_x, cos_y = dot(wi, sub(shade)), -dot(wi, ny)
            ok = (cos_x > 0) & (cos_y > 0) & (dist2 > 0)
            if shade is not normal:  # the light must also be above the actual surface
                ok &= dot(wi, sub(normal)) > 0
            k = np.flatnonzero(ok)
            lanes.append(k if area is None else area[k]); cos_parts.append(cos_x[k])
            if self.emitters.textured:  # the texture only where the sample can light the point
                lk = lprim[k]
                scale_parts.append(shading.emission(self.scene, self.scene.material[lk], lk, b1[k], b2[k]))
            else:
                scale_parts.append(take(le, k))
            density_parts.append((pdf_area_y[k], dist2[k], cos_x[k], cos_y[k]) if self.flagged else
                                 light_density(pdf_area_y[k], dist2[k], cos_x[k], cos_y[k], conv))
            seg = take(y, k)
            seg += take(ny_eps, k)
            seg -= take(origin, lanes[-1])
            length = np.sqrt(dot(seg, seg))
            seg /= length  # aim the shadow ray between the offset end points
            wi_parts.append(seg)
            length_parts.append(length)
        if len(env):
            wi, radiance, pdf_sa = self.environment.sample(u[1][env], u[2][env])
            cos_x = dot(wi, take(shade, env))
            ok = (cos_x > 0) & (pdf_sa > 0)
            if shade is not normal:
                ok &= dot(wi, take(normal, env)) > 0
            k = np.flatnonzero(ok)
            lanes.append(env[k]); wi_parts.append(take(wi, k)); cos_parts.append(cos_x[k])
            scale_parts.append(take(radiance, k))
            # as an "area" density with d^2 / cos_y = 1: p_sa directly
            density_parts.append((pdf_sa[k] * self.source_prob[1], np.ones(len(k), np.float32), cos_x[k],
                                  np.ones(len(k), np.float32)) if self.flagged else
                                 solid_angle_density(pdf_sa[k] * self.source_prob[1], cos_x[k], conv))
            length_parts.append(np.full(len(k), 1e30, dtype=np.float32))
        n_area = sum(len(part) for part in lanes)  # lanes with a light density (MIS), before punctual
        if len(punct):
            wi, dist, incident = self.scene.lights.illuminate(light_index, take(p, punct))
            cos_x = dot(wi, take(shade, punct))
            ok = (cos_x > 0) & (max3(incident) > 0)
            if shade is not normal:
                ok &= dot(wi, take(normal, punct)) > 0
            k = np.flatnonzero(ok)
            lanes.append(punct[k]); wi_parts.append(take(wi, k)); cos_parts.append(cos_x[k])
            scale_parts.append(take(incident, k) / self.source_prob[2 + light_index[k]])
            # a point light sits in free space: the segment ends at it; directional: far away
            length_parts.append(np.where(np.isfinite(dist[k]), dist[k] - eps[punct[k]],
                                         np.float32(1e30)).astype(np.float32))
        if not lanes:
            return np.zeros(0, dtype=np.int64), None, None, None, None

        def join(parts, axis=-1):
            return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=axis)
        ok, wi_world, cos_x, scale, length = (join(lanes), join(wi_parts), join(cos_parts), join(scale_parts),
                                              join(length_parts))
        if self.flagged and density_parts:  # in each lane's BSDF measure: p_sa or p_proj
            pdf_a, d2, cx, cy = (join([part[j] for part in density_parts]) for j in range(4))
            lane_sa = self.kind_solid_angle[materials.kind[mat[ok[:n_area]]]]
            density_all = flagged_light_density(pdf_a, d2, cx, cy, lane_sa)
        else:
            density_all = join(density_parts) if density_parts else None
        if not self.all_smooth:  # delta lobes receive nothing from NEE
            keep = np.flatnonzero(self.smooth_kind[materials.kind[mat[ok]]])
            ok, wi_world, cos_x, scale, length = ok[keep], take(wi_world, keep), cos_x[keep], take(scale, keep), length[keep]
            n_mis = int(np.count_nonzero(keep < n_area))  # keep is increasing: MIS lanes come first
            density_light = density_all[keep[:n_mis]] if density_parts else None
        else:
            n_mis = n_area
            density_light = density_all
        if not len(ok):  # no lane has a light above its surface
            return ok, None, None, None, None

        if self.needs_wo:
            wi_local = stack3(dot(wi_world, take(tangent, ok)), dot(wi_world, take(bitangent, ok)), cos_x)
        else:
            wi_local = np.broadcast_to(cos_x, (3, len(ok)))  # diffuse reads only z
        f = np.zeros((3, len(ok)), dtype=np.float32)
        density_bsdf = np.zeros(len(ok), dtype=np.float32)
        sub_kind = kind_of_lane[ok] if kind_of_lane is not None else None
        for lobe, idx, P_group in groups:
            if not lobe.smooth:
                continue
            rows = slice(None) if sub_kind is None else np.flatnonzero(sub_kind == lobe.kind)
            lanes_k = ok[rows]
            if not len(lanes_k):
                continue
            # the group's parameters (textures already applied) at these lanes: P_group holds
            # the lanes idx of the kind in order, so lane l sits at position_in_group[l]
            at = lanes_k if isinstance(idx, slice) else position_in_group[lanes_k]
            P = {name: take(v, at) for name, v in P_group.items()}
            wo_k = take(wo_local, lanes_k) if wo_local is not None else None
            wi_k = wi_local[:, rows]
            f[:, rows] = lobe.eval(P, wo_k, wi_k, entering[lanes_k])
            density_bsdf[rows] = lobe.density(P, wo_k, wi_k, self._conv(lobe), entering[lanes_k])

        if n_mis == len(ok):  # area lights and the environment only: every lane is MIS-weighted
            contrib = self._mis_contribution(f, cos_x, density_light, density_bsdf, mat[ok])
        else:  # the MIS lanes first, then the punctual ones
            contrib = np.empty_like(f)
            if n_mis:
                contrib[:, :n_mis] = self._mis_contribution(f[:, :n_mis], cos_x[:n_mis], density_light,
                                                            density_bsdf[:n_mis], mat[ok[:n_mis]])
            contrib[:, n_mis:] = f[:, n_mis:] * cos_x[n_mis:]
        contrib *= take(beta, ok)
        contrib *= scale
        live = np.flatnonzero(max3(contrib) > 0)
        return ok[live], take(contrib, live), take(origin, ok[live]), take(wi_world, live), length[live]

    def _mis_contribution(self, f, cos_x, density_light, density_bsdf, mat):
        """estimator_weight(f, cos_x, p_light) times the power-heuristic weight against the BSDF."""
        conv = self.settings.convention
        w = power_heuristic(density_light, density_bsdf, conv)
        if self.flagged:
            lane_sa = self.kind_solid_angle[self.scene.materials.kind[mat]]
            return flagged_estimator_weight(f, cos_x, density_light, lane_sa) * w
        return estimator_weight(f, cos_x, density_light, conv) * w

    def _transparent(self, prim, bu, bv, rng) -> np.ndarray:
        """(m,) bool: hits a ray passes through. glTF alphaMode MASK: coverage < alphaCutoff;
        BLEND: transparent with probability 1 - coverage (stochastic, unbiased on average).
        coverage = baseColorFactor alpha x base texture alpha."""
        materials = self.scene.materials
        out = np.zeros(len(prim), dtype=bool)
        mat = self.scene.material[prim]
        cand = np.flatnonzero(materials.alpha_mode[mat] > 0)
        if not len(cand):
            return out
        mc = mat[cand]
        coverage = materials.alpha[mc]
        tex = shading.slot_values(self.scene, "base_tex", mc, prim[cand], bu[cand], bv[cand], channels=(3,))
        if tex is not None:
            coverage = coverage * tex[3]
        mode = materials.alpha_mode[mc]
        u = rng.random(len(cand), dtype=np.float32)
        out[cand] = np.where(mode == ALPHA_MASK, coverage < materials.alpha_cutoff[mc], u >= coverage)
        return out

    def _intersect(self, origin, direction, rng, t_max=None):
        """Closest hits that are not transparent (alpha): hits the ray passes through are skipped
        by re-casting from just behind them, at most MAX_ALPHA_SKIPS times. t is the total
        distance from the original origin."""
        t, prim, bu, bv = self.accel.intersect(origin, direction, t_max)
        if not self.has_alpha:
            return t, prim, bu, bv
        t = t.copy()
        lanes = np.arange(len(prim))
        for _ in range(MAX_ALPHA_SKIPS):
            hit = np.flatnonzero(prim[lanes] >= 0)
            lanes = lanes[hit]
            if not len(lanes):
                break
            skip = self._transparent(prim[lanes], bu[lanes], bv[lanes], rng)
            lanes = lanes[skip]
            if not len(lanes):
                break
            tri = take(self.triangles, prim[lanes])
            p = tri[0:3] + bu[lanes] * tri[3:6] + bv[lanes] * tri[6:9]
            d = take(direction, lanes)
            # restart on the far side of the surface the ray passes through
            through = np.copysign(F32_1, dot(d, tri[9:12]))
            o = p + (self.offset(p, tri) * through) * tri[9:12]
            remaining = None if t_max is None else np.maximum(t_max[lanes] - t[lanes], F32_0)
            t2, prim2, bu2, bv2 = self.accel.intersect(o, d, remaining)
            t[lanes] = t[lanes] + np.where(prim2 >= 0, t2, np.float32(1e30))
            prim[lanes], bu[lanes], bv[lanes] = prim2, bu2, bv2
        return t, prim, bu, bv

    def _occluded(self, start, direction, length, rng) -> np.ndarray:
        """(k,) bool: the segment is blocked by an opaque (or, for BLEND, sampled opaque) surface."""
        if not self.has_alpha:
            return self.accel.occluded(start, direction, length)
        _, prim, _, _ = self._intersect(start, direction, rng, t_max=length)
        return prim >= 0

    def _shading_normal(self, prim, bu, bv, side, normal, direction, mat) -> np.ndarray:
        """Interpolated vertex normal (the geometric one where there are none), tilted by the
        material's normal map, turned to the side of `normal` (the geometric normal facing wo)
        and bent towards `normal` where wo would be below its horizon (wo . n_s >= SHADE_MIN_COS):
        a shading normal facing away from the viewer would otherwise give black pixels."""
        if self.corner_normals is not None:
            corners = take(self.corner_normals, prim)
            n = (F32_1 - bu - bv) * corners[0:3] + bu * corners[3:6] + bv * corners[6:9]
            n /= np.sqrt(dot(n, n))
        else:
            n = take(self.triangles[9:12], prim)
        if self.normal_maps:
            n = self._apply_normal_map(n, mat, prim, bu, bv)
        n *= side
        wo_n, wo_g = -dot(direction, n), -dot(direction, normal)
        low = np.flatnonzero(wo_n < SHADE_MIN_COS)
        if len(low):  # n + t g with wo.(n + t g) = SHADE_MIN_COS, then normalised
            t = (SHADE_MIN_COS - wo_n[low]) / np.maximum(wo_g[low], np.float32(1e-6))
            bent = n[:, low] + t * normal[:, low]
            n[:, low] = bent / np.sqrt(dot(bent, bent))
        return n

    def _apply_normal_map(self, n, mat, prim, bu, bv):
        """n' = normalize(x T + y B + z n), (x, y, z) = (2 texel - 1) with x, y times normalTexture.scale;
        T, B: the file's TANGENT (B = w n x T) where it has one, else the triangle's dP/du and
        -dP/dv (glTF's v runs down; normal maps are +Y up), made orthonormal to n, B keeping the
        handedness."""
        values = shading.slot_values(self.scene, "normal_tex", mat, prim, bu, bv, channels=(0, 1, 2))
        if values is None:
            return n
        slot = self.scene.materials.slots["normal_tex"]
        lanes = np.flatnonzero(slot.index[mat] >= 0)
        uv_set = slot.uv_set[mat[lanes]]
        tb = np.zeros((6, len(lanes)), dtype=np.float32)
        for k in np.unique(uv_set):
            rows = np.flatnonzero(uv_set == k)
            table = self.tangents.get(int(k))
            if table is not None:
                tb[:, rows] = take(table, prim[lanes[rows]])
        nl = n[:, lanes]
        if self.corner_tangents is not None:  # the file's tangents (glTF TANGENT) where it has them
            corners = take(self.corner_tangents, prim[lanes])
            has = np.flatnonzero(corners[3] != 0)
            if len(has):
                c = corners[:, has]
                a, b = bu[lanes[has]], bv[lanes[has]]
                t_file = (F32_1 - a - b) * c[0:3] + a * c[4:7] + b * c[8:11]
                tb[0:3, has] = t_file
                tb[3:6, has] = np.cross(nl[:, has], t_file, axis=0) * np.copysign(F32_1, c[3])  # B = w (n x T)
        t = tb[0:3] - dot(tb[0:3], nl) * nl
        t_len = np.sqrt(dot(t, t))
        ok = t_len > 0
        t = t / np.where(ok, t_len, F32_1)
        n_x_t = np.cross(nl, t, axis=0)
        b = n_x_t * np.copysign(F32_1, dot(n_x_t, tb[3:6]))
        xyz = np.float32(2.0) * values[:3, lanes] - F32_1
        scale = self.scene.materials.normal_scale[mat[lanes]]
        bent = (xyz[0] * scale) * t + (xyz[1] * scale) * b + xyz[2] * nl
        length = np.sqrt(dot(bent, bent))
        good = ok & (length > 0)
        out = n.copy()
        out[:, lanes[good]] = bent[:, good] / length[good]
        return out

    def _conv(self, lobe) -> Convention:
        """The measure a lobe reports in: the run's convention, or the lobe's own when FLAGGED."""
        return lobe.natural if self.flagged else self.settings.convention

    def _params(self, lobe, hit, idx) -> dict:
        """The material parameters a lobe reads, textures applied, for the lanes idx (a slice: all)."""
        mat, prim, bu, bv = hit if isinstance(idx, slice) else (a[idx] for a in hit)
        return shading.params(self.scene, lobe.columns, mat, prim, bu, bv)

    def _by_kind(self, kind_of_lane):
        """Yield (lobe, lane indices) for each material kind present; all lanes if one kind."""
        if kind_of_lane is None:
            yield LOBES[self.kinds[0]], slice(None)
            return
        for kind in self.kinds:
            idx = np.flatnonzero(kind_of_lane == kind)
            if len(idx):
                yield LOBES[kind], idx

    # --------------------------------------------------------------------- trace
    def trace(self, origin: np.ndarray, direction: np.ndarray, rng: np.random.Generator,
              sampler=None) -> np.ndarray:
        """Radiance along each primary ray: (3, n) float32, component-major.

        origin, direction : (3, n) float32 in scene coordinates, unit directions.
        sampler : a sampler.SobolSampler for the n lanes (pair 0 is the camera's), or None. It gives
        the point on the light and the BSDF direction of the first LD_BOUNCES bounces (pairs
        2d - 1 and 2d at depth d), where stratification pays; every other number comes from rng.
        """
        scene, emitters, conv = self.scene, self.emitters, self.settings.convention
        max_depth, rr_depth = self.settings.max_depth, self.settings.rr_depth
        materials = scene.materials
        n = direction.shape[1]
        result = np.zeros((3, n), dtype=np.float32)

        lane = np.arange(n)
        origin = np.asarray(origin, dtype=np.float32)
        direction = np.ascontiguousarray(direction, dtype=np.float32)
        beta = np.ones((3, n), dtype=np.float32)
        prev_density = np.zeros(n, dtype=np.float32)
        prev_cos = np.ones(n, dtype=np.float32)
        prev_specular = np.ones(n, dtype=bool)
        prev_sa = np.zeros(n, dtype=bool)  # FLAGGED: prev_density is p_sa (else p_proj)

        depth = 1
        while len(lane):
            # ---- intersect ------------------------------------------------------
            t, prim, bu, bv = self._intersect(origin, direction, rng)
            hit = np.flatnonzero(prim >= 0)

            # ---- escaped paths: constant environment ------------------------------
            if len(hit) < len(lane):
                if self.has_background:
                    miss = np.flatnonzero(prim < 0)
                    add_columns(result, lane[miss], take(beta, miss) * self.background[:, None])
                if self.environment is not None:
                    miss = np.flatnonzero(prim < 0)
                    d = take(direction, miss)
                    weight = np.ones(len(miss), dtype=np.float32)
                    ns = np.flatnonzero(~prev_specular[miss])
                    if len(ns):  # MIS against NEE's sampling of the map
                        mn = miss[ns]
                        pdf_env = self.environment.pdf_sa(take(d, ns)) * self.source_prob[1]
                        if self.flagged:
                            density_env = np.where(prev_sa[mn], pdf_env, solid_angle_density(pdf_env, prev_cos[mn], Convention.PROJECTED))
                        else:
                            density_env = solid_angle_density(pdf_env, prev_cos[mn], conv)
                        weight[ns] = power_heuristic(prev_density[mn], density_env, conv)
                    add_columns(result, lane[miss], take(beta, miss) * self.environment.lookup(d) * weight)
                lane, direction, beta = lane[hit], take(direction, hit), take(beta, hit)
                t, prim, bu, bv = t[hit], prim[hit], bu[hit], bv[hit]
                prev_density, prev_cos, prev_specular = prev_density[hit], prev_cos[hit], prev_specular[hit]
                prev_sa = prev_sa[hit]
            m = len(lane)
            if not m:
                break

            tri = take(self.triangles, prim)
            ng = tri[9:12]
            p = tri[3:6] * bu  # v0 + bu e1 + bv e2, summed in that order
            p += tri[0:3]
            p += bv * tri[6:9]
            cos_o = -dot(direction, ng)  # > 0 when the ray hits the front face
            mat = scene.material[prim]

            # ---- emitters hit by the ray (front face only) -----------------------
            if emitters.count:
                pdf_area = emitters.pdf_area_of_triangle[prim]
                e = np.flatnonzero((pdf_area > 0) & (cos_o > 0))
                if len(e):
                    weight = np.ones(len(e), dtype=np.float32)
                    ns = ~prev_specular[e]
                    if ns.any():
                        en = e[ns]
                        if self.flagged:
                            density_light = flagged_light_density(pdf_area[en], t[en] * t[en], prev_cos[en], cos_o[en], prev_sa[en])
                        else:
                            density_light = light_density(pdf_area[en], t[en] * t[en], prev_cos[en], cos_o[en], conv)
                        weight[ns] = power_heuristic(prev_density[en], density_light, conv)
                    add_columns(result, lane[e], take(beta, e) * shading.emission(scene, mat[e], prim[e], bu[e], bv[e]) * weight)

            if 0 <= max_depth <= depth:
                break

            # shading frame: geometric normal turned towards the incoming side (two-sided)
            side = np.copysign(F32_1, cos_o)
            normal = ng * side
            entering = side > 0  # wo on the front face: outside a dielectric
            shade = normal if not self.shading else self._shading_normal(prim, bu, bv, side, normal, direction, mat)
            tangent, bitangent = orthonormal_basis(shade)
            kind_of_lane = materials.kind[mat] if len(self.kinds) > 1 else None
            hit_info = (mat, prim, bu, bv)
            groups = [(lobe, idx, self._params(lobe, hit_info, idx)) for lobe, idx in self._by_kind(kind_of_lane)]
            position_in_group = None
            if kind_of_lane is not None:  # each lane's index within its kind's group
                position_in_group = np.empty(m, dtype=np.intp)
                for _, idx, _ in groups:
                    position_in_group[idx] = np.arange(len(idx))
            wo_local = None
            if self.needs_wo:
                wo_local = stack3(-dot(direction, tangent), -dot(direction, bitangent), -dot(direction, shade))
            eps = self.offset(p, tri)
            origin = eps * normal  # p + eps n: leaves on the wo side (reflection and shadow rays)
            origin += p

            # ---- next-event estimation (smooth lobes only) ---------------------------
            low_discrepancy = sampler is not None and depth <= LD_BOUNCES
            if self.has_lights and self.any_smooth:
                if low_discrepancy:
                    u = np.empty((3, m), dtype=np.float32)
                    u[0] = rng.random(m, dtype=np.float32)
                    u[1], u[2] = sampler.pair(2 * depth - 1, lane)
                else:
                    u = rng.random((3, m), dtype=np.float32)
                ok, contrib, start, wi, length = self._next_event(
                    u, p, shade, normal, origin, tangent, bitangent, wo_local, entering, mat,
                    kind_of_lane, groups, position_in_group, beta, eps, low_discrepancy)
                if len(ok):
                    free = np.flatnonzero(~self._occluded(start, wi, length, rng))
                    add_columns(result, lane[ok[free]], take(contrib, free))

            # ---- BSDF sampling, per material kind -------------------------------
            if low_discrepancy:
                u = np.empty((3, m), dtype=np.float32)
                u[0], u[1] = sampler.pair(2 * depth, lane)
                u[2] = rng.random(m, dtype=np.float32)
            else:
                u = rng.random((3, m), dtype=np.float32)
            if kind_of_lane is None:
                lobe, _, P = groups[0]
                wi_local, weight, density, delta = lobe.sample(P, wo_local, u, self._conv(lobe), entering)
            else:
                wi_local = np.empty((3, m), dtype=np.float32)
                weight = np.empty((3, m), dtype=np.float32)
                density = np.empty(m, dtype=np.float32)
                delta = np.empty(m, dtype=bool)
                for lobe, idx, P in groups:
                    wo_k = wo_local[:, idx] if wo_local is not None else None
                    wi_local[:, idx], weight[:, idx], density[idx], delta[idx] = lobe.sample(
                        P, wo_k, u[:, idx], self._conv(lobe), entering[idx])
            # unit to float32 rounding: the local direction is unit and the frame orthonormal
            direction = tangent * wi_local[0]
            direction += bitangent * wi_local[1]
            direction += shade * wi_local[2]
            if shade is not normal:  # no leaks: wi must be on the side of the actual surface it claims
                leak = (dot(direction, normal) > 0) != (wi_local[2] > 0)
                weight[:, leak] = 0
            beta = beta * weight
            prev_density, prev_cos, prev_specular = density, np.abs(wi_local[2]), delta
            if self.flagged:
                prev_sa = self.kind_solid_angle[materials.kind[mat]]
            if self.transmits:  # refracted rays leave from the other side
                # NEE samples lights on the wo side only, so light reached through a surface is
                # counted by BSDF sampling alone: full MIS weight, like a delta sample
                prev_specular = delta | (wi_local[2] < 0)
                below = np.flatnonzero(wi_local[2] < 0)
                origin[:, below] = p[:, below] - eps[below] * normal[:, below]
            depth += 1

            # ---- Russian roulette (unbiased: survivors are divided by q) ------------
            beta_max = max3(beta)
            if depth > rr_depth:
                q = np.minimum(beta_max, RR_MAX)
                survive = rng.random(m, dtype=np.float32) < q
                beta /= np.where(survive, q, F32_1)
                alive = np.flatnonzero(survive & (beta_max > 0))
            else:
                alive = np.flatnonzero(beta_max > 0)

            # ---- compaction ------------------------------------------------------
            if len(alive) < m:
                lane, origin, direction, beta = lane[alive], take(origin, alive), take(direction, alive), take(beta, alive)
                prev_density, prev_cos, prev_specular = prev_density[alive], prev_cos[alive], prev_specular[alive]
                prev_sa = prev_sa[alive]
        return result
