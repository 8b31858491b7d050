"""Per-hit material parameters: the columns a lobe reads, the material's factors times its
textures at the hit's uv (the shading frame they are used in: materials/frames.py).

Hits are given as (mat, prim, bu, bv) arrays of one batch of lanes: material index, triangle,
and the barycentrics of the hit point p = v0 + bu e1 + bv e2. Slots absent from the scene cost
nothing: ``params`` then only gathers the material columns.
"""
from __future__ import annotations

import numpy as np

from pathtracer.scene.textures import slot_values, vertex_color

F32_1 = np.float32(1.0)


# column <- texture slot, the channels read (one channel: a scalar factor; three: RGB)
SLOT_FACTORS = (("transmission", "transmission_tex", (0,)), ("spec_weight", "specular_tex", (3,)),
                ("spec_color", "specular_color_tex", (0, 1, 2)), ("clearcoat", "clearcoat_tex", (0,)),
                ("clearcoat_roughness", "clearcoat_roughness_tex", (1,)), ("sheen_color", "sheen_color_tex", (0, 1, 2)),
                ("sheen_roughness", "sheen_roughness_tex", (3,)), ("anisotropy", "anisotropy_tex", (2,)),
                ("specular", "ks_tex", (0, 1, 2)), ("exponent", "exponent_tex", (0,)),
                ("roughness", "roughness_tex", (0,)), ("metallic", "metallic_tex", (0,)),
                ("diffuse_transmission", "dt_tex", (3,)), ("dt_color", "dt_color_tex", (0, 1, 2)))


def params(scene, columns, mat, prim, bu, bv) -> dict:
    """The columns a lobe reads, as per-lane arrays ((m,) or (3, m)), textures applied:
    albedo x base_tex.rgb x vertex colour, roughness x mr_tex.g, metallic x mr_tex.b (glTF channel
    layout), and the factors of SLOT_FACTORS."""
    materials = scene.materials
    P = {name: materials.gather(name, mat) for name in columns}
    if "albedo" in P and scene.color is not None:
        P["albedo"] = P["albedo"] * vertex_color(scene, prim, bu, bv)
    cache = {}
    if materials.slots:
        _textured(scene, P, (mat, prim, bu, bv), cache)
    if materials.specgloss is not None and "albedo" in P and materials.specgloss.any():
        _specular_glossiness(scene, P, (mat, prim, bu, bv), cache)
    return P


def _textured(scene, P: dict, hit: tuple, cache: dict) -> None:
    """params' texture factors, in place: base_tex, mr_tex (glTF channels) and SLOT_FACTORS."""
    materials = scene.materials
    mat, prim, bu, bv = hit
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
    for column, slot, channels in SLOT_FACTORS:
        if column in P and slot in materials.slots:
            values = slot_values(scene, slot, mat, prim, bu, bv, cache, channels)
            if values is not None:
                P[column] = P[column] * (values[channels[0]] if len(channels) == 1 else values[:3])


def _specular_glossiness(scene, P: dict, hit: tuple, cache: dict) -> None:
    """KHR_materials_pbrSpecularGlossiness lanes (gltf.materials._specular_glossiness): roughness = 1 -
    glossiness x gloss_tex.A where a texture gives it, and c_diff = diffuse (1 - max3(specular)),
    specular = 0.04 spec_color (textured by now); other lanes unchanged."""
    mat = hit[0]
    lanes = np.flatnonzero(scene.materials.specgloss[mat] > 0)
    if not len(lanes):
        return
    if "roughness" in P and "gloss_tex" in scene.materials.slots:
        gloss = slot_values(scene, "gloss_tex", *hit, cache, (3,))
        if gloss is not None:
            textured = lanes[scene.materials.slots["gloss_tex"].index[mat[lanes]] >= 0]
            P["roughness"] = P["roughness"].copy()
            P["roughness"][textured] = F32_1 - scene.materials.gather("glossiness", mat[textured]) * gloss[3, textured]
    if "spec_color" in P:
        specular = np.float32(0.04) * P["spec_color"][:, lanes]
        albedo = P["albedo"].copy()
        albedo[:, lanes] *= F32_1 - np.maximum(np.maximum(specular[0], specular[1]), specular[2])
        P["albedo"] = albedo
