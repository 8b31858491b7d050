"""The material table: one row per material, one float32 column per entry of COLUMNS, a
TextureSlot per texture slot. Kinds are codes (int8) of materials.registry's table.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DEFAULT_ALBEDO = (0.5, 0.5, 0.5)
DEFAULT_KIND = 0  # materials/registry.py's "diffuse" (tests/materials/test_registry.py checks)

# Material columns: name -> (default value, components). Every kind reads the ones it needs.
COLUMNS = {
    "albedo": (DEFAULT_ALBEDO, 3),          # diffuse reflectance / glTF baseColor, in [0, 1]
    "emission": ((0.0, 0.0, 0.0), 3),       # emitted radiance, front face only
    "specular": ((1.0, 1.0, 1.0), 3),       # MTL Ks / mirror and glass tint
    "metallic": (0.0, 1),
    "roughness": (1.0, 1),                  # glTF perceptual roughness; alpha = roughness^2
    "ior": (1.5, 1),
    "exponent": (0.0, 1),                   # Phong exponent Ns
    "spec_weight": (1.0, 1),                # KHR_materials_specular specularFactor
    "spec_color": ((1.0, 1.0, 1.0), 3),     # KHR_materials_specular specularColorFactor
    "transmission": (0.0, 1),               # KHR_materials_transmission factor
    "thin": (1.0, 1),                       # 1: thin-walled (no KHR_materials_volume), 0: refracting volume
    "alpha": (1.0, 1),                      # coverage: glTF baseColorFactor alpha (times texture alpha)
    "alpha_mode": (0.0, 1),                 # ALPHA_OPAQUE / ALPHA_MASK / ALPHA_BLEND
    "alpha_cutoff": (0.5, 1),
    "clearcoat": (0.0, 1),                  # KHR_materials_clearcoat clearcoatFactor / MTL Pc
    "clearcoat_roughness": (0.0, 1),        # clearcoatRoughnessFactor / MTL Pcr (perceptual)
    "sheen_color": ((0.0, 0.0, 0.0), 3),    # KHR_materials_sheen sheenColorFactor / MTL Ps
    "sheen_roughness": (0.0, 1),            # sheenRoughnessFactor (perceptual)
    "anisotropy": (0.0, 1),                 # KHR_materials_anisotropy anisotropyStrength / MTL aniso
    "anisotropy_rotation": (0.0, 1),        # radians, counter-clockwise from the tangent / MTL anisor x 2 pi
    "sigma_a": ((0.0, 0.0, 0.0), 3),        # absorption per unit length inside a refracting volume:
                                            # -ln(attenuationColor) / attenuationDistance (Beer-Lambert)
    "bump_scale": (1.0, 1),                 # MTL bump -bm: height texel x bump_scale, in uv units
    "coat_normal_scale": (1.0, 1),          # clearcoatNormalTexture.scale (x, y of the coat's normal map)
    "diffuse_transmission": (0.0, 1),       # KHR_materials_diffuse_transmission diffuseTransmissionFactor
    "dt_color": ((1.0, 1.0, 1.0), 3),       # diffuseTransmissionColorFactor
    "specgloss": (0.0, 1),                  # 1: KHR_materials_pbrSpecularGlossiness (params.params darkens
                                            # the diffuse colour by 1 - max3(specular), the texel's)
    "glossiness": (1.0, 1),                 # its glossinessFactor (roughness = 1 - glossiness x gloss_tex.A)
}
SIGNED_COLUMNS = ("anisotropy_rotation", "bump_scale", "coat_normal_scale")  # finite, but may be negative
ALPHA_OPAQUE, ALPHA_MASK, ALPHA_BLEND = 0, 1, 2


# Texture slots: a material row may carry slot -> (texture index, uv set, 2x3 uv transform).
#   base_tex     RGBA, multiplies albedo (glTF baseColorTexture, MTL map_Kd)
#   mr_tex       glTF metallicRoughnessTexture: G multiplies roughness, B metallic
#   emissive_tex RGB, multiplies emission
#   normal_tex   tangent-space normal map (glTF normalTexture), strength `normal_scale`
#   transmission_tex      R multiplies transmission (KHR_materials_transmission)
#   specular_tex          A multiplies spec_weight (KHR_materials_specular specularTexture)
#   specular_color_tex    RGB multiplies spec_color (specularColorTexture, sRGB)
#   clearcoat_tex         R multiplies clearcoat (clearcoatTexture)
#   clearcoat_roughness_tex  G multiplies clearcoat_roughness (clearcoatRoughnessTexture)
#   coat_normal_tex       tangent-space normal map of the coat (clearcoatNormalTexture), strength
#                         coat_normal_scale; without it the coat has the interpolated vertex normal
#   sheen_color_tex       RGB multiplies sheen_color (sheenColorTexture, sRGB)
#   sheen_roughness_tex   A multiplies sheen_roughness (sheenRoughnessTexture)
#   anisotropy_tex        RG: direction in tangent space (2 texel - 1), B multiplies anisotropy
#   alpha_tex             channel 0 multiplies coverage `alpha` (MTL map_d; a one-channel texture)
#   bump_tex              channel 0: height field, times bump_scale (MTL bump / map_bump)
#   ks_tex                RGB multiplies specular (MTL map_Ks)
#   exponent_tex          channel 0 multiplies exponent (MTL map_Ns)
#   roughness_tex         channel 0 multiplies roughness (MTL map_Pr)
#   gloss_tex             A: glossiness, roughness = 1 - glossiness x A (specularGlossinessTexture)
#   metallic_tex          channel 0 multiplies metallic (MTL map_Pm)
TEXTURE_SLOTS = ("base_tex", "mr_tex", "emissive_tex", "normal_tex", "transmission_tex", "specular_tex",
                 "specular_color_tex", "clearcoat_tex", "clearcoat_roughness_tex", "sheen_color_tex",
                 "sheen_roughness_tex", "anisotropy_tex", "alpha_tex", "bump_tex", "ks_tex", "exponent_tex",
                 "roughness_tex", "metallic_tex", "coat_normal_tex", "dt_tex", "dt_color_tex", "gloss_tex")
IDENTITY_UV = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


@dataclass
class TextureSlot:
    """index (m,) int32 into Scene.textures (-1: none), uv_set (m,) int8, transform (m, 6) float32
    rows (a, b, c, d, e, f): uv' = (a u + b v + c, d u + e v + f)."""

    index: np.ndarray
    uv_set: np.ndarray
    transform: np.ndarray

    @property
    def identity(self) -> bool:
        """No material transforms this slot's uv (every row IDENTITY_UV), cached."""
        cached = self.__dict__.get("_identity")
        if cached is None:
            cached = self.__dict__["_identity"] = bool(np.all(self.transform == np.float32(IDENTITY_UV)))
        return cached


@dataclass
class Materials:
    """One row per material: ``names`` (list of str), ``kind`` (m,) int8, one float32 array
    per entry of COLUMNS, (m, 3) for colours and (m,) for scalars, and a TextureSlot per
    entry of TEXTURE_SLOTS."""

    names: list
    kind: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    specular: np.ndarray
    metallic: np.ndarray
    roughness: np.ndarray
    ior: np.ndarray
    exponent: np.ndarray
    spec_weight: np.ndarray = None
    spec_color: np.ndarray = None
    transmission: np.ndarray = None
    thin: np.ndarray = None
    alpha: np.ndarray = None
    alpha_mode: np.ndarray = None
    alpha_cutoff: np.ndarray = None
    clearcoat: np.ndarray = None
    clearcoat_roughness: np.ndarray = None
    sheen_color: np.ndarray = None
    sheen_roughness: np.ndarray = None
    anisotropy: np.ndarray = None
    anisotropy_rotation: np.ndarray = None
    sigma_a: np.ndarray = None
    bump_scale: np.ndarray = None
    coat_normal_scale: np.ndarray = None
    diffuse_transmission: np.ndarray = None
    dt_color: np.ndarray = None
    specgloss: np.ndarray = None
    glossiness: np.ndarray = None
    normal_scale: np.ndarray = None
    slots: dict = field(default_factory=dict)

    @staticmethod
    def from_rows(rows: list[dict]) -> "Materials":
        """rows: dicts with 'name', optional 'kind', any COLUMNS entry and any texture slot."""
        if not rows:
            rows = [default_material_row()]
        columns = {}
        for key, (default, width) in COLUMNS.items():
            values = np.array([r.get(key, default) for r in rows], dtype=np.float32)
            columns[key] = values.reshape(-1, 3) if width == 3 else values.reshape(-1)
        slots = {}
        for slot in TEXTURE_SLOTS:
            refs = [r.get(slot) for r in rows]
            if any(ref is not None for ref in refs):
                slots[slot] = TextureSlot(
                    index=np.array([-1 if ref is None else ref[0] for ref in refs], dtype=np.int32),
                    uv_set=np.array([0 if ref is None else ref[1] for ref in refs], dtype=np.int8),
                    transform=np.array([IDENTITY_UV if ref is None else ref[2] for ref in refs], dtype=np.float32))
        return Materials(names=[r["name"] for r in rows],
                         kind=np.array([r.get("kind", DEFAULT_KIND) for r in rows], dtype=np.int8),
                         normal_scale=np.array([r.get("normal_scale", 1.0) for r in rows], dtype=np.float32),
                         slots=slots, **columns)

    def __len__(self) -> int:
        return len(self.names)

    def gather(self, name: str, mat: np.ndarray) -> np.ndarray:
        """Column `name` for per-lane material indices: (m,) for scalars, (3, m) component-major
        for colours (from a transposed copy made on first use)."""
        cache = self.__dict__.setdefault("_component_major", {})
        table = cache.get(name)
        if table is None:
            table = cache[name] = np.ascontiguousarray(getattr(self, name).T)
        return np.take(table, mat, axis=-1)


def default_material_row(name: str = "default") -> dict:
    """The grey diffuse used where a file names no (or an unknown) material."""
    return {"name": name, "kind": DEFAULT_KIND, "albedo": DEFAULT_ALBEDO, "emission": (0.0, 0.0, 0.0)}
