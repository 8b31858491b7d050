"""Per-hit material parameters: the columns a lobe reads, the material's factors times its
textures at the hit's uv (the shading frame they are used in: materials/frames.py).

Hits are given as (mat, prim, bu, bv) arrays of one batch of lanes: material index, triangle,
and the barycentrics of the hit point p = v0 + bu e1 + bv e2. Slots absent from the scene cost
nothing: ``params`` then only gathers the material columns.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from pathtracer.core.vector import take
from pathtracer.scene.textures import slot_values, vertex_color

F32_1 = np.float32(1.0)
Lanes = np.ndarray | None  # (m,) float32 per lane, or None


@dataclass(slots=True)
class Parameters:
    """The per-lane material parameters of one kind's lanes, the record every lobe reads (a field
    that is not one of these is an error, not a silent miss). Material columns (scene/materials.py
    COLUMNS; (m,) float32 scalars, (3, m) float32 colours, textures applied) are set for the columns
    the kind's lobe reads (Lobe.columns, and an optional group only where a material of the kind has
    it: Lobe.optional), None for the others. Where a lobe's code branches on a field being None,
    the field says it: `transmission` is None for the lobes that do not transmit (GltfPBR), the
    optional `diffuse_transmission` and `dt_color` are None where no material of the kind has
    KHR_materials_diffuse_transmission, and `spec_color` is None once prepare has found it white.
    The fields after the columns are made per interaction, by the lobe's parameters (from the
    shading frame: materials/frames.py) and prepare (what depends on wo alone)."""

    albedo: Lanes = None
    emission: Lanes = None
    specular: Lanes = None
    metallic: Lanes = None
    roughness: Lanes = None
    ior: Lanes = None
    exponent: Lanes = None
    spec_weight: Lanes = None
    spec_color: Lanes = None
    transmission: Lanes = None
    thin: Lanes = None
    alpha: Lanes = None
    alpha_mode: Lanes = None
    alpha_cutoff: Lanes = None
    clearcoat: Lanes = None
    clearcoat_roughness: Lanes = None
    sheen_color: Lanes = None
    sheen_roughness: Lanes = None
    anisotropy: Lanes = None
    anisotropy_rotation: Lanes = None
    sigma_a: Lanes = None
    bump_scale: Lanes = None
    coat_normal_scale: Lanes = None
    diffuse_transmission: Lanes = None
    dt_color: Lanes = None
    specgloss: Lanes = None
    glossiness: Lanes = None
    # the KHR_materials_anisotropy direction in the lobe's local frame, (m,) each (frames.anisotropy_directions)
    aniso_cos: Lanes = None
    aniso_sin: Lanes = None
    # the clearcoat's own normal in the local frame (3, m) (frames.coat_normals), and its frame
    # about that normal (GltfLayered.prepare), None where the coat has the shading normal
    coat_normal: Lanes = None
    coat_tangent: Lanes = None
    coat_bitangent: Lanes = None
    # prepare's caches at the lanes' wo: the GGX layer's A(wo), B(wo), A_avg, B_avg (4, m)
    # (gltf_base.prepare_albedo); the coat's and the sheen's albedos E_c(mu_o), E_sheen(mu_o) (m,)
    albedo_wo: Lanes = None
    coat_albedo_wo: Lanes = None
    sheen_albedo_wo: Lanes = None

    def take(self, index) -> "Parameters":
        """The lanes `index` of every field that is set (the rest stay None)."""
        return self.map(lambda v: take(v, index))

    def map(self, function) -> "Parameters":
        """function(v) for every field v that is set (the rest stay None)."""
        return replace(self, **{f.name: function(v) for f in fields(self) if (v := getattr(self, f.name)) is not None})

    def names(self) -> list:
        """The fields that are set."""
        return [f.name for f in fields(self) if getattr(self, f.name) is not None]


# column <- texture slot, the channels read (one channel: a scalar factor; three: RGB)
SLOT_FACTORS = (("transmission", "transmission_tex", (0,)), ("spec_weight", "specular_tex", (3,)),
                ("spec_color", "specular_color_tex", (0, 1, 2)), ("clearcoat", "clearcoat_tex", (0,)),
                ("clearcoat_roughness", "clearcoat_roughness_tex", (1,)), ("sheen_color", "sheen_color_tex", (0, 1, 2)),
                ("sheen_roughness", "sheen_roughness_tex", (3,)), ("anisotropy", "anisotropy_tex", (2,)),
                ("specular", "ks_tex", (0, 1, 2)), ("exponent", "exponent_tex", (0,)),
                ("roughness", "roughness_tex", (0,)), ("metallic", "metallic_tex", (0,)),
                ("diffuse_transmission", "dt_tex", (3,)), ("dt_color", "dt_color_tex", (0, 1, 2)))


def params(scene, columns, mat, prim, bu, bv) -> Parameters:
    """The columns a lobe reads, as per-lane arrays ((m,) or (3, m)), textures applied:
    albedo x base_tex.rgb x vertex colour, roughness x mr_tex.g, metallic x mr_tex.b (glTF channel
    layout), and the factors of SLOT_FACTORS."""
    materials = scene.materials
    P = Parameters(**{name: materials.gather(name, mat) for name in columns})
    if P.albedo is not None and scene.color is not None:
        P.albedo = P.albedo * vertex_color(scene, prim, bu, bv)
    cache = {}
    if materials.slots:
        _textured(scene, P, (mat, prim, bu, bv), cache)
    if materials.specgloss is not None and P.albedo is not None and materials.specgloss.any():
        _specular_glossiness(scene, P, (mat, prim, bu, bv), cache)
    return P


def _textured(scene, P: Parameters, hit: tuple, cache: dict) -> None:
    """params' texture factors, in place: base_tex, mr_tex (glTF channels) and SLOT_FACTORS."""
    materials = scene.materials
    mat, prim, bu, bv = hit
    if P.albedo is not None:
        base = slot_values(scene, "base_tex", mat, prim, bu, bv, cache, (0, 1, 2))
        if base is not None:
            P.albedo = P.albedo * base[:3]
    if P.roughness is not None or P.metallic is not None:
        mr = slot_values(scene, "mr_tex", mat, prim, bu, bv, cache, (1, 2))
        if mr is not None:
            if P.roughness is not None:
                P.roughness = P.roughness * mr[1]
            if P.metallic is not None:
                P.metallic = P.metallic * mr[2]
    for column, slot, channels in SLOT_FACTORS:
        if getattr(P, column) is not None and slot in materials.slots:
            values = slot_values(scene, slot, mat, prim, bu, bv, cache, channels)
            if values is not None:
                setattr(P, column, getattr(P, column) * (values[channels[0]] if len(channels) == 1 else values[:3]))


def _specular_glossiness(scene, P: Parameters, hit: tuple, cache: dict) -> None:
    """KHR_materials_pbrSpecularGlossiness lanes (gltf.materials._specular_glossiness): roughness = 1 -
    glossiness x gloss_tex.A where a texture gives it, and c_diff = diffuse (1 - max3(specular)),
    specular = 0.04 spec_color (textured by now); other lanes unchanged."""
    mat = hit[0]
    lanes = np.flatnonzero(scene.materials.specgloss[mat] > 0)
    if not len(lanes):
        return
    if P.roughness is not None and "gloss_tex" in scene.materials.slots:
        gloss = slot_values(scene, "gloss_tex", *hit, cache, (3,))
        if gloss is not None:
            textured = lanes[scene.materials.slots["gloss_tex"].index[mat[lanes]] >= 0]
            P.roughness = P.roughness.copy()
            P.roughness[textured] = F32_1 - scene.materials.gather("glossiness", mat[textured]) * gloss[3, textured]
    if P.spec_color is not None:
        specular = np.float32(0.04) * P.spec_color[:, lanes]
        albedo = P.albedo.copy()
        albedo[:, lanes] *= F32_1 - np.maximum(np.maximum(specular[0], specular[1]), specular[2])
        P.albedo = albedo
