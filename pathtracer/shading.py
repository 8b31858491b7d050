"""Per-hit material parameters: the material's factors times its textures at the hit's uv.

Hits are given as (mat, prim, bu, bv) arrays of one batch of lanes: material index, triangle,
and the barycentrics of the hit point p = v0 + bu e1 + bv e2. Slots absent from the scene cost
nothing: ``params`` then only gathers the material columns.
"""
from __future__ import annotations

import numpy as np

F32_1 = np.float32(1.0)


def _uv(scene, uv_set: int, prim, bu, bv) -> np.ndarray:
    """(m, 2) float32 texture coordinates of uv set `uv_set` at the hits (0 where the meshes have
    no such set): (1 - bu - bv) uv0 + bu uv1 + bv uv2."""
    corners = scene.uv.get(int(uv_set))
    if corners is None:  # the file names a uv set its meshes do not have
        return np.zeros((len(prim), 2), dtype=np.float32)
    c = np.take(corners, prim, axis=0)
    a, b = bu[:, None], bv[:, None]
    return (F32_1 - a - b) * c[:, 0:2] + a * c[:, 2:4] + b * c[:, 4:6]


def slot_values(scene, name: str, mat, prim, bu, bv, uv_cache: dict | None = None, channels=(0, 1, 2, 3)):
    """Texture values of slot `name` at the hits: ((4, m) float32 with 1 where a material has no
    such texture, or None when no lane has one). Only the rows of `channels` are looked up (the
    others stay 1). uv_cache (uv set -> coordinates of all m lanes) lets several slots of one
    batch of hits share the interpolation."""
    slot = scene.materials.slots.get(name)
    if slot is None:
        return None
    tex = slot.index[mat]
    has = np.flatnonzero(tex >= 0)
    if not len(has):
        return None
    out = np.ones((4, len(mat)), dtype=np.float32)
    uv = np.empty((len(has), 2), dtype=np.float32)
    sets = slot.uv_set[mat[has]]
    for uv_set in np.unique(sets):
        rows = np.flatnonzero(sets == uv_set)
        lanes = has[rows]
        if uv_cache is None:
            uv[rows] = _uv(scene, uv_set, prim[lanes], bu[lanes], bv[lanes])
        else:
            if int(uv_set) not in uv_cache:
                uv_cache[int(uv_set)] = _uv(scene, uv_set, prim, bu, bv)
            uv[rows] = uv_cache[int(uv_set)][lanes]
    xf = np.take(slot.transform, mat[has], axis=0)
    uv = np.stack([xf[:, 0] * uv[:, 0] + xf[:, 1] * uv[:, 1] + xf[:, 2],
                   xf[:, 3] * uv[:, 0] + xf[:, 4] * uv[:, 1] + xf[:, 5]], axis=1)
    ids = tex[has]
    for t in np.unique(ids):
        rows = np.flatnonzero(ids == t)
        texture = scene.textures[int(t)]
        wanted = [c for c in channels if c < texture.texels.shape[2]]
        out[np.ix_(wanted, has[rows])] = texture.lookup_cm(uv[rows], wanted)
    return out


def params(scene, columns, mat, prim, bu, bv) -> dict:
    """The columns a lobe reads, as per-lane arrays ((m,) or (3, m)), textures applied:
    albedo x base_tex.rgb, roughness x mr_tex.g, metallic x mr_tex.b (glTF channel layout)."""
    materials = scene.materials
    P = {name: materials.gather(name, mat) for name in columns}
    if not materials.slots:
        return P
    cache = {}
    if "albedo" in P:
        base = slot_values(scene, "base_tex", mat, prim, bu, bv, cache, (0, 1, 2))
        if base is not None:
            P["albedo"] = P["albedo"] * base[:3]
    if "roughness" in P or "metallic" in P:
        mr = slot_values(scene, "mr_tex", mat, prim, bu, bv, cache, (1, 2))
        if mr is not None:
            if "roughness" in P:
                P["roughness"] = P["roughness"] * mr[1]
            if "metallic" in P:
                P["metallic"] = P["metallic"] * mr[2]
    # extension textures: transmission x R, specular weight x A, specular colour x RGB
    for column, slot, channels in (("transmission", "transmission_tex", (0,)), ("spec_weight", "specular_tex", (3,)),
                                   ("spec_color", "specular_color_tex", (0, 1, 2))):
        if column in P and slot in materials.slots:
            values = slot_values(scene, slot, mat, prim, bu, bv, cache, channels)
            if values is not None:
                P[column] = P[column] * (values[channels[0]] if len(channels) == 1 else values[:3])
    return P


def emission(scene, mat, prim, bu, bv) -> np.ndarray:
    """(3, m) emitted radiance at the hits: emission factor x emissive_tex.rgb."""
    le = scene.materials.gather("emission", mat)
    tex = slot_values(scene, "emissive_tex", mat, prim, bu, bv, channels=(0, 1, 2))
    return le if tex is None else le * tex[:3]
