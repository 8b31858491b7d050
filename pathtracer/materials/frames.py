"""Shading frames: interpolated vertex normals tilted by normal and bump maps, the clearcoat's
own normal and the anisotropy direction, kept facing the viewer.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import cross, dot, stack3, take
from pathtracer.materials.params import Parameters
from pathtracer.scene.textures import slot_uv, slot_values

F32_1 = np.float32(1.0)


SHADE_MIN_COS = np.float32(0.01)  # smallest wo . n_s kept when bending shading normals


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


def _through_uv_transform(tb, xf) -> None:
    """T = dP/du, B = -dP/dv (6, k) restated, in place, for the texture's coordinates u' = a u + b v + c,
    v' = d u + e v + f (rows of xf (k, 6)): [dP/du', dP/dv'] = [dP/du, dP/dv] M^-1, so T' = (e T + d B) / det,
    B' = (b T + a B) / det, det = a e - b d (an MTL map's v flip turns B; identity rows are left as they are)."""
    a, b, d, e = xf[:, 0], xf[:, 1], xf[:, 3], xf[:, 4]
    lanes = np.flatnonzero((a != 1) | (b != 0) | (d != 0) | (e != 1))
    if not len(lanes):
        return
    a, b, d, e = a[lanes], b[lanes], d[lanes], e[lanes]
    det = a * e - b * d
    inv = np.where(det != 0, F32_1 / np.where(det != 0, det, F32_1), np.float32(0.0))
    t, bt = tb[0:3, lanes], tb[3:6, lanes]
    tb[0:3, lanes] = (e * t + d * bt) * inv
    tb[3:6, lanes] = (b * t + a * bt) * inv


class ShadingFrames:
    """Shading normals of a scene: interpolated vertex normals (OBJ vn, glTF NORMAL), tilted by
    normal maps, kept facing the viewer. Tables component-major: corner normals (9, n), glTF
    TANGENT corners (12, n), per uv set the triangles' (T, B) (6, n); geometric normals (3, n)."""

    def __init__(self, scene, geometric: np.ndarray) -> None:
        self.scene, self.geometric = scene, geometric
        slots = scene.materials.slots
        self.normal_maps = "normal_tex" in slots
        self.bump_maps = "bump_tex" in slots
        # the coat's own normal differs from the base's where either has a map (KHR_materials_clearcoat:
        # without clearcoatNormalTexture the coat has no normal mapping, even where the base has)
        self.coat_differs = "coat_normal_tex" in slots or self.normal_maps or self.bump_maps
        strength = scene.materials.anisotropy
        anisotropic = "anisotropy_tex" in slots or (strength is not None and bool(np.any(strength[np.unique(scene.material)] > 0)))
        needs_tangents = self.normal_maps or self.bump_maps or anisotropic or "coat_normal_tex" in slots
        self.tangents = {k: uv_tangents(scene, k) for k in scene.uv} if needs_tangents else {}
        self.corner_normals = None if scene.shading_normal is None else \
            np.ascontiguousarray(scene.shading_normal.T, dtype=np.float32)
        self.corner_tangents = None if scene.tangent is None else np.ascontiguousarray(scene.tangent.T, dtype=np.float32)
        self.enabled = scene.shading_normal is not None or self.normal_maps or self.bump_maps  # else n_s = n_g

    def normal(self, prim, bu, bv, side, normal, direction, mat) -> np.ndarray:
        """Interpolated vertex normal (the geometric one where there are none), tilted by the
        material's normal map, turned to the side of `normal` (the geometric normal facing wo)
        and bent towards `normal` where wo would be below its horizon (wo . n_s >= SHADE_MIN_COS):
        a shading normal facing away from the viewer would otherwise give black pixels."""
        n = self._interpolated(prim, bu, bv)
        if self.normal_maps:
            n = self._apply_normal_map(n, mat, prim, bu, bv)
        if self.bump_maps:
            n = self._apply_bump_map(n, mat, prim, bu, bv)
        return self._facing(n, side, normal, direction)

    def _interpolated(self, prim, bu, bv) -> np.ndarray:
        """The unit interpolated vertex normal (3, m), the geometric one where there are none."""
        if self.corner_normals is None:
            return take(self.geometric, prim)
        corners = take(self.corner_normals, prim)
        n = (F32_1 - bu - bv) * corners[0:3] + bu * corners[3:6] + bv * corners[6:9]
        n /= np.sqrt(dot(n, n))
        return n

    @staticmethod
    def _facing(n, side, normal, direction) -> np.ndarray:
        """n (3, m) turned to `side`, bent towards `normal` where wo . n < SHADE_MIN_COS (in place)."""
        n *= side
        wo_n, wo_g = -dot(direction, n), -dot(direction, normal)
        low = np.flatnonzero(wo_n < SHADE_MIN_COS)
        if len(low):  # n + t g with wo.(n + t g) = SHADE_MIN_COS, then normalised
            t = (SHADE_MIN_COS - wo_n[low]) / np.maximum(wo_g[low], np.float32(1e-6))
            bent = n[:, low] + t * normal[:, low]
            n[:, low] = bent / np.sqrt(dot(bent, bent))
        return n

    def _tangent_frames(self, nl, lanes, mat, prim, bu, bv, slot_name: str = "normal_tex") -> np.ndarray:
        """(6, k) T and B of the lanes with a texture in slot_name (none: uv set 0): the file's
        TANGENT (B = w n x T) where it has one, else the triangle's dP/du and -dP/dv (glTF's v runs
        down; normal maps are +Y up); 0 where neither exists."""
        slot = self.scene.materials.slots.get(slot_name)
        uv_set = np.zeros(len(lanes), np.int8) if slot is None else slot.uv_set[mat[lanes]]
        tb = np.zeros((6, len(lanes)), dtype=np.float32)
        for k in np.unique(uv_set):
            rows = np.flatnonzero(uv_set == k)
            table = self.tangents.get(int(k))
            if table is not None:
                tb[:, rows] = take(table, prim[lanes[rows]])
        if slot is not None:
            _through_uv_transform(tb, np.take(slot.transform, mat[lanes], axis=0))
        if self.corner_tangents is not None:  # the file's tangents (glTF TANGENT) where it has them
            corners = take(self.corner_tangents, prim[lanes])
            has = np.flatnonzero(corners[3] != 0)
            if len(has):
                c = corners[:, has]
                a, b = bu[lanes[has]], bv[lanes[has]]
                t_file = (F32_1 - a - b) * c[0:3] + a * c[4:7] + b * c[8:11]
                tb[0:3, has] = t_file
                tb[3:6, has] = cross(nl[:, has], t_file) * np.copysign(F32_1, c[3])  # B = w (n x T)
        return tb

    def coat_normals(self, P: Parameters, hit: tuple, side, normal, direction, frame) -> None:
        """P.coat_normal (3, m): the clearcoat's normal in the lobe's local frame (frame = shade,
        tangent, bitangent (3, m) each): the interpolated vertex normal tilted by the coat's own
        normal map (clearcoatNormalTexture, strength coat_normal_scale), facing wo as shading
        normals do; left out where it would equal the shading normal (no map on either)."""
        if not self.coat_differs:
            return
        slots = self.scene.materials.slots
        mapped = np.zeros(len(hit[0]), bool)  # lanes whose coat or base has a map: elsewhere n_c = n_s
        for name in ("normal_tex", "bump_tex", "coat_normal_tex"):
            if name in slots:
                mapped |= slots[name].index[hit[0]] >= 0
        lanes = np.flatnonzero(mapped)
        if not len(lanes):
            return
        mat, prim, bu, bv = (a[lanes] for a in hit)
        n = self._interpolated(prim, bu, bv)
        if "coat_normal_tex" in slots:
            n = self._apply_normal_map(n, mat, prim, bu, bv, "coat_normal_tex", self.scene.materials.coat_normal_scale)
        n = self._facing(n, side[lanes], normal[:, lanes], direction[:, lanes])
        shade, tangent, bitangent = (v[:, lanes] for v in frame)
        local = np.zeros((3, len(mapped)), np.float32)
        local[2] = F32_1
        local[:, lanes] = stack3(dot(n, tangent), dot(n, bitangent), dot(n, shade))
        P.coat_normal = local

    def _apply_normal_map(self, n, mat, prim, bu, bv, slot_name: str = "normal_tex", scales=None):
        """n' = normalize(x T + y B + z n), (x, y, z) = (2 texel - 1) with x, y times the map's scale
        (normalTexture.scale: materials.normal_scale, unless `scales` per material is given), T, B
        from _tangent_frames made orthonormal to n, B keeping the handedness."""
        values = slot_values(self.scene, slot_name, mat, prim, bu, bv, channels=(0, 1, 2))
        if values is None:
            return n
        slot = self.scene.materials.slots[slot_name]
        lanes = np.flatnonzero(slot.index[mat] >= 0)
        nl = n[:, lanes]
        tb = self._tangent_frames(nl, lanes, mat, prim, bu, bv, slot_name)
        t = tb[0:3] - dot(tb[0:3], nl) * nl
        t_len = np.sqrt(dot(t, t))
        ok = t_len > 0
        t = t / np.where(ok, t_len, F32_1)
        n_x_t = cross(nl, t)
        b = n_x_t * np.copysign(F32_1, dot(n_x_t, tb[3:6]))
        xyz = np.float32(2.0) * values[:3, lanes] - F32_1
        scale = (self.scene.materials.normal_scale if scales is None else scales)[mat[lanes]]
        bent = (xyz[0] * scale) * t + (xyz[1] * scale) * b + xyz[2] * nl
        length = np.sqrt(dot(bent, bent))
        good = ok & (length > 0)
        out = n.copy()
        out[:, lanes[good]] = bent[:, good] / length[good]
        return out

    def _apply_bump_map(self, n, mat, prim, bu, bv):
        """Bump mapping (MTL bump / map_bump): the surface displaced by d = s h(u, v) along n,
        s = bump_scale x sqrt(|dP/du x dP/dv|) (the height is in units of the uv mapping's scale, so
        a bump looks the same at any scene scale), n' = normalize((T + s h_u n) x (dP/dv + s h_v n))
        on n's side, h_u, h_v forward differences one texel apart."""
        slot = self.scene.materials.slots["bump_tex"]
        lanes = np.flatnonzero(slot.index[mat] >= 0)
        if not len(lanes):
            return n
        ml, pl, bul, bvl = mat[lanes], prim[lanes], bu[lanes], bv[lanes]
        h_u, h_v = self._height_gradient(slot, ml, pl, bul, bvl)
        nl = n[:, lanes]
        tb = self._tangent_frames(nl, lanes, mat, prim, bu, bv, "bump_tex")
        dp_du, dp_dv = tb[0:3], -tb[3:6]
        cross = np.cross(dp_du, dp_dv, axis=0)
        length_scale = np.sqrt(np.sqrt(dot(cross, cross)))  # sqrt |dP/du x dP/dv|
        s = self.scene.materials.bump_scale[ml] * length_scale
        bent = np.cross(dp_du + (s * h_u) * nl, dp_dv + (s * h_v) * nl, axis=0)
        bent *= np.copysign(F32_1, dot(bent, nl))
        length = np.sqrt(dot(bent, bent))
        good = np.isfinite(length) & (length > 0) & (length_scale > 0)
        out = n.copy()
        out[:, lanes[good]] = bent[:, good] / length[good]
        return out

    def _height_gradient(self, slot, mat, prim, bu, bv) -> tuple:
        """(dh/du, dh/dv) (k,) float32 of the bump texture at the lanes' uv, forward differences
        of one texel (uv transform applied)."""
        scene = self.scene
        tex_ids, h_u, h_v = slot.index[mat], np.zeros(len(mat), np.float32), np.zeros(len(mat), np.float32)
        uv = slot_uv(scene, slot, np.arange(len(mat)), mat, prim, bu, bv)
        for t in np.unique(tex_ids):
            rows = np.flatnonzero(tex_ids == t)
            texture = scene.textures[int(t)]
            du, dv = np.float32(1.0 / texture.width), np.float32(1.0 / texture.height)
            at = uv[rows]
            h0 = texture.lookup_cm(at, (0,))[0]
            h_u[rows] = (texture.lookup_cm(at + np.float32([du, 0]), (0,))[0] - h0) / du
            h_v[rows] = (texture.lookup_cm(at + np.float32([0, dv]), (0,))[0] - h0) / dv
        return h_u, h_v

    def anisotropy_directions(self, P: Parameters, mat, prim, bu, bv, shade, tangent, bitangent) -> None:
        """P.aniso_cos, P.aniso_sin (m,) float32: the KHR_materials_anisotropy direction in the
        lobe's local frame (tangent, bitangent, shade): the tangent-space direction (anisotropyTexture
        RG x 2 - 1, else (1, 0)) rotated by anisotropy_rotation, mapped by the mesh's (T, B), projected
        onto the shading plane; where the mesh has no tangent frame, the rotated direction is taken
        in the local frame itself."""
        m = len(mat)
        d = np.zeros((2, m), np.float32)
        d[0] = F32_1
        tex = slot_values(self.scene, "anisotropy_tex", mat, prim, bu, bv, channels=(0, 1))
        if tex is not None:
            d = np.float32(2.0) * tex[0:2] - F32_1
        rotation = self.scene.materials.anisotropy_rotation[mat]
        c, s = np.cos(rotation).astype(np.float32), np.sin(rotation).astype(np.float32)
        dx, dy = c * d[0] - s * d[1], s * d[0] + c * d[1]
        lanes = np.arange(m)
        tb = self._tangent_frames(shade, lanes, mat, prim, bu, bv, "anisotropy_tex")
        world = dx * tb[0:3] + dy * tb[3:6]
        x, y = dot(world, tangent), dot(world, bitangent)
        none = ~(x * x + y * y > np.float32(1e-24))  # no frame (or a degenerate one): the local frame
        x, y = np.where(none, dx, x), np.where(none, dy, y)
        length = np.sqrt(x * x + y * y)
        ok = length > 0
        P.aniso_cos = np.where(ok, x / np.where(ok, length, F32_1), F32_1).astype(np.float32)
        P.aniso_sin = np.where(ok, y / np.where(ok, length, F32_1), np.float32(0.0)).astype(np.float32)
