"""glTF materials as rows of the material table: metallic-roughness, its extensions, and the
textures they reference.
"""
from __future__ import annotations

import copy
import math
import warnings

import numpy as np

from pathtracer.core.errors import NoMeaningHere, SceneError
from pathtracer.io.gltf.data import GltfData, _listed
from pathtracer.io.gltf.geometry import _TRIANGLE_MODES
from pathtracer.io.gltf.schema import (
    DEFAULT_SAMPLER,
    MATERIAL_EXTENSIONS,
    NEAREST,
    avif_supported,
)
from pathtracer.materials.registry import (
    KIND_GLTF,
    KIND_GLTF_LAYERED,
    KIND_GLTF_TRANSMISSION,
    KIND_UNLIT,
)
from pathtracer.scene.materials import ALPHA_BLEND, ALPHA_MASK, TEXTURE_SLOTS

# Texture slots of a glTF material: (slot, where its textureInfo's owner is in the material,
# the textureInfo's key, sRGB colour?). Extension owners are always there (gltf_schema's defaults).
_PBR, _EXT = ("pbrMetallicRoughness",), "extensions"
OCCLUSION = "occlusionTexture"  # baked ambient occlusion: read and left out (Scene.notes)
_TEXTURE_INFOS = (
    ("base_tex", _PBR, "baseColorTexture", True),
    ("mr_tex", _PBR, "metallicRoughnessTexture", False),
    ("emissive_tex", (), "emissiveTexture", True),
    ("normal_tex", (), "normalTexture", False),
    ("transmission_tex", (_EXT, "KHR_materials_transmission"), "transmissionTexture", False),
    ("specular_tex", (_EXT, "KHR_materials_specular"), "specularTexture", False),
    ("specular_color_tex", (_EXT, "KHR_materials_specular"), "specularColorTexture", True),
    ("clearcoat_tex", (_EXT, "KHR_materials_clearcoat"), "clearcoatTexture", False),
    ("clearcoat_roughness_tex", (_EXT, "KHR_materials_clearcoat"), "clearcoatRoughnessTexture", False),
    ("coat_normal_tex", (_EXT, "KHR_materials_clearcoat"), "clearcoatNormalTexture", False),
    ("sheen_color_tex", (_EXT, "KHR_materials_sheen"), "sheenColorTexture", True),
    ("sheen_roughness_tex", (_EXT, "KHR_materials_sheen"), "sheenRoughnessTexture", False),
    ("anisotropy_tex", (_EXT, "KHR_materials_anisotropy"), "anisotropyTexture", False),
    ("dt_tex", (_EXT, "KHR_materials_diffuse_transmission"), "diffuseTransmissionTexture", False),
    ("dt_color_tex", (_EXT, "KHR_materials_diffuse_transmission"), "diffuseTransmissionColorTexture", True),
)
# -ln(attenuationColor) for a colour of 0 (no light left at any distance): -ln(1e-30) = 69.08, a
# large finite absorption (e^-69 = 1e-30 of the light is left after one attenuationDistance)
_ZERO_COLOUR = 1e-30


def _material_rows(header: dict) -> list:
    """Every glTF material as a renderer row (_material_row), with one warning naming the
    features that are not rendered."""
    ignored = set()
    rows = [_material_row(index, material, ignored) for index, material in enumerate(header["materials"])]
    if OCCLUSION in ignored:  # Scene.notes, not a warning (core/errors.py NoMeaningHere)
        ignored.discard(OCCLUSION)
        warnings.warn(NoMeaningHere("occlusionTexture (baked ambient occlusion): no meaning in a path tracer, "
                                    "which computes occlusion itself"))
    if ignored:
        warnings.warn(f"glTF material features not rendered yet: {', '.join(sorted(ignored))}", stacklevel=3)
    return rows


def _material_row(index: int, material: dict, ignored: set) -> dict:
    """One glTF material as a renderer row, exact floats from the JSON (`ignored` collects what
    is not rendered).

    metallic-roughness (core): baseColorFactor, metallicFactor, roughnessFactor (defaults 1, 1, 1),
    KHR_materials_ior (default 1.5), KHR_materials_specular; emissiveFactor x
    KHR_materials_emissive_strength; the texture slots of _TEXTURE_INFOS.
    KHR_materials_transmission: the diffuse part replaced, in proportion to the transmission
    factor, by GGX transmission tinted by baseColor: thin-walled unless KHR_materials_volume gives
    a thickness, then refracting with index ior and absorbing (_volume_absorption).
    KHR_materials_diffuse_transmission: a Lambertian transmission taking that share of the diffuse
    part, tinted by its colour (GltfTransmission; transmission 0 unless KHR_materials_transmission,
    which takes its share first, as the extension says).
    KHR_materials_clearcoat, _sheen, _anisotropy: their columns (_layers); a material with a
    clearcoat, a sheen colour or an anisotropy strength > 0 is KIND_GLTF_LAYERED.
    KHR_materials_unlit: KIND_UNLIT, emitting its base colour (_unlit).
    """
    pbr = material["pbrMetallicRoughness"]
    base = pbr["baseColorFactor"]
    extensions = material["extensions"]
    strength = extensions["KHR_materials_emissive_strength"]["emissiveStrength"]
    ior = extensions["KHR_materials_ior"]["ior"]
    specular = extensions["KHR_materials_specular"]
    if "occlusionTexture" in material:
        ignored.add(OCCLUSION)
    ignored.update(key for key in extensions if key not in MATERIAL_EXTENSIONS)
    row = {
        "name": material["name"] if "name" in material else f"material{index}",
        "kind": KIND_GLTF,
        "albedo": tuple(base[:3]),
        "metallic": pbr["metallicFactor"],
        "roughness": pbr["roughnessFactor"],
        "ior": ior if ior >= 1.0 else 1.5,  # ior 0 (allowed by KHR_materials_ior): the default
        "spec_weight": specular["specularFactor"],
        "spec_color": tuple(specular["specularColorFactor"]),
        "emission": tuple(float(c) for c in np.array(material["emissiveFactor"]) * strength),
        "normal_scale": material["normalTexture"]["scale"] if "normalTexture" in material else 1.0,
    }
    for slot, where, key, srgb in _TEXTURE_INFOS:
        owner = material
        for step in where:
            owner = owner[step]
        if key in owner:
            row[slot] = _texture_ref(owner[key], srgb)
    if "KHR_materials_pbrSpecularGlossiness" in extensions:
        base = _specular_glossiness(extensions["KHR_materials_pbrSpecularGlossiness"], row)
    if material["alphaMode"] in ("MASK", "BLEND"):
        row["alpha"] = base[3]
        row["alpha_mode"] = ALPHA_MASK if material["alphaMode"] == "MASK" else ALPHA_BLEND
        row["alpha_cutoff"] = material["alphaCutoff"]
    _transmission(extensions, row)
    if _layers(extensions, row):
        row["kind"] = KIND_GLTF_LAYERED
    if "KHR_materials_unlit" in extensions:
        _unlit(row, base)
    return row


def _transmission(extensions: dict, row: dict) -> None:
    """KHR_materials_transmission and _diffuse_transmission: a factor > 0 makes the row
    KIND_GLTF_TRANSMISSION, thin-walled unless KHR_materials_volume gives a thickness (then a
    volume, absorbing: _volume_absorption)."""
    transmission = extensions["KHR_materials_transmission"]["transmissionFactor"]
    diffuse = extensions["KHR_materials_diffuse_transmission"]
    if transmission > 0 or diffuse["diffuseTransmissionFactor"] > 0:
        thin = 0.0 if extensions["KHR_materials_volume"]["thicknessFactor"] > 0 else 1.0
        row.update(kind=KIND_GLTF_TRANSMISSION, transmission=transmission, thin=thin)
        if diffuse["diffuseTransmissionFactor"] > 0:
            row.update(diffuse_transmission=diffuse["diffuseTransmissionFactor"],
                       dt_color=tuple(diffuse["diffuseTransmissionColorFactor"]))
        if thin == 0.0:
            row["sigma_a"] = _volume_absorption(extensions["KHR_materials_volume"])


def _volume_absorption(volume: dict) -> tuple:
    """KHR_materials_volume's absorption coefficient per channel (Beer-Lambert: light left after
    a distance d is attenuationColor^(d / attenuationDistance)): sigma_a = -ln(attenuationColor) /
    attenuationDistance, per unit length of the scene. The extension gives attenuationDistance in
    world space (unlike thicknessFactor, in the mesh's space), and the scene's units are the
    world's (build_scene only recentres), so no node scale applies. An infinite distance (the
    default) absorbs nothing; a colour channel of 0 absorbs -ln(_ZERO_COLOUR) per distance."""
    distance = volume["attenuationDistance"]
    if distance == math.inf:
        return (0.0, 0.0, 0.0)
    # float64 here: -ln(c) / d is then rounded to float32 once, by Materials.from_rows
    return tuple(-math.log(max(c, _ZERO_COLOUR)) / distance for c in volume["attenuationColor"])


def _layers(extensions: dict, row: dict) -> bool:
    """The KHR_materials_clearcoat, _sheen and _anisotropy columns of a row (their texture slots
    are set with the others); whether any layer is on: a clearcoat, a sheen colour or an
    anisotropy strength > 0 (each texture multiplies its factor, so one with a factor of 0 is off)."""
    coat = extensions["KHR_materials_clearcoat"]
    sheen = extensions["KHR_materials_sheen"]
    anisotropy = extensions["KHR_materials_anisotropy"]
    row.update(clearcoat=coat["clearcoatFactor"], clearcoat_roughness=coat["clearcoatRoughnessFactor"],
               coat_normal_scale=coat["clearcoatNormalTexture"]["scale"] if "clearcoatNormalTexture" in coat else 1.0,
               sheen_color=tuple(sheen["sheenColorFactor"]), sheen_roughness=sheen["sheenRoughnessFactor"],
               anisotropy=anisotropy["anisotropyStrength"], anisotropy_rotation=anisotropy["anisotropyRotation"])
    return coat["clearcoatFactor"] > 0 or max(sheen["sheenColorFactor"]) > 0 or anisotropy["anisotropyStrength"] > 0


def _specular_glossiness(sg: dict, row: dict) -> list:
    """KHR_materials_pbrSpecularGlossiness (archived; still in files) as the metallic-roughness
    lobe with KHR_materials_specular: c_diff = diffuse (1 - max3(specular)) (params.params applies
    the factor, per texel with a texture), F0 = specular = 0.04 spec_color at ior 1.5 (weight 1),
    alpha = (1 - glossiness)^2, metallic 0; diffuseTexture is the base colour texture,
    specularGlossinessTexture's RGB (sRGB) the specular colour's and its A (linear) the glossiness'.
    The metallic-roughness fields are not used, as the extension says. Returns diffuseFactor (RGBA)."""
    row.update(albedo=tuple(sg["diffuseFactor"][:3]), metallic=0.0, roughness=1.0 - sg["glossinessFactor"],
               ior=1.5, spec_weight=1.0, spec_color=tuple(c / 0.04 for c in sg["specularFactor"]),
               specgloss=1.0, glossiness=sg["glossinessFactor"])
    for slot in ("base_tex", "mr_tex", "specular_tex", "specular_color_tex"):
        row.pop(slot, None)
    if "diffuseTexture" in sg:
        row["base_tex"] = _texture_ref(sg["diffuseTexture"], True)
    if "specularGlossinessTexture" in sg:
        row["specular_color_tex"] = row["gloss_tex"] = _texture_ref(sg["specularGlossinessTexture"], True)
    return sg["diffuseFactor"]


def _unlit(row: dict, base: list) -> None:
    """KHR_materials_unlit: the row emits its base colour (emission = baseColorFactor rgb, the
    emissive texture = the base colour texture, so that emission is base colour x texture, as the
    extension shows it) and reflects nothing; emissiveFactor and the other lobes are not used."""
    row.update(kind=KIND_UNLIT, emission=tuple(base[:3]), albedo=tuple(base[:3]))
    row.pop("emissive_tex", None)
    if "base_tex" in row:
        row["emissive_tex"] = row["base_tex"]


def _texture_ref(info: dict, srgb: bool) -> tuple:
    """(glTF texture index, sRGB?, uv set, 2x3 transform) of a textureInfo, KHR_texture_transform
    applied as uv' = T(offset) R(rotation) S(scale) uv, the extension's matrix order; its texCoord,
    when given, overrides the textureInfo's."""
    transform = info["extensions"]["KHR_texture_transform"]
    ox, oy = transform["offset"]
    sx, sy = transform["scale"]
    r = transform["rotation"]
    c, s = np.cos(r), np.sin(r)
    matrix = (c * sx, s * sy, ox, -s * sx, c * sy, oy)
    return info["index"], srgb, transform["texCoord"] if "texCoord" in transform else info["texCoord"], matrix


def _used_materials(header: dict, roots: list) -> set:
    """Indices of the materials that a triangle primitive of a mesh placed by the scene's nodes
    uses: the only ones whose textures are decoded."""
    meshes, stack = set(), list(roots)
    while stack:
        node = header["nodes"][stack.pop()]
        stack.extend(node["children"])
        if "mesh" in node:
            meshes.add(node["mesh"])
    return {primitive["material"] for m in meshes for primitive in header["meshes"][m]["primitives"]
            if "material" in primitive and primitive["mode"] in _TRIANGLE_MODES}


def _image_of(texture: dict) -> int | None:
    """The image a texture reads: EXT_texture_webp's source when given (Pillow decodes WebP; the
    texture's own `source` is then the fallback for viewers without WebP), else EXT_texture_avif's
    where the installed Pillow decodes AVIF, else its source; None for a texture whose only image
    is another extension's (KTX2 / Basis, DDS, AVIF without a decoder)."""
    for name in ("EXT_texture_webp", "EXT_texture_avif"):
        ext = texture["extensions"].get(name)
        if ext is not None and (name == "EXT_texture_webp" or avif_supported()):
            return ext["source"]
    return texture["source"] if "source" in texture else None


def _resolve_textures(header: dict, data: GltfData, rows: list, used: set, path: str, max_pixels: int) -> list:
    """Decode the images the used material rows read; rewrite their refs to (index, uv set,
    transform), and drop the refs of unused materials.

    Each image is decoded once, and made a Texture once per colour space (sRGB colour, linear
    data); textures that alias it with other wrap modes share its texels (a shallow copy)."""
    from pathtracer.io.images import decode_image
    from pathtracer.scene.textures import Texture
    textures: list = []
    decoded: dict = {}  # image index -> decode_image's texels
    made: dict = {}     # (image, sRGB, wrapS, wrapT) -> index into textures
    no_image: list = []
    for material, row in enumerate(rows):
        for slot in TEXTURE_SLOTS:
            ref = row.get(slot)
            if ref is None:
                continue
            tex_index, srgb, uv_set, matrix = ref
            tex = header["textures"][tex_index]
            image = _image_of(tex)
            if material not in used or image is None:
                if material in used and f"texture {tex_index}" not in no_image:
                    no_image.append(f"texture {tex_index}")
                row.pop(slot)
                continue
            wrap = header["samplers"][tex["sampler"]] if "sampler" in tex else DEFAULT_SAMPLER
            nearest = wrap.get("magFilter") == NEAREST
            key = (image, srgb, wrap["wrapS"], wrap["wrapT"], nearest)
            if key not in made:
                same = next((i for k, i in made.items() if k[:2] == key[:2]), None)
                if same is not None:  # the same texels (and colour space), other wrap modes or filter
                    texture = copy.copy(textures[same])
                    texture.wrap_s, texture.wrap_t, texture.name = wrap["wrapS"], wrap["wrapT"], f"texture{tex_index}"
                    texture.nearest = nearest
                else:
                    if image not in decoded:
                        try:
                            decoded[image] = decode_image(data.image_bytes(image), path, max_pixels)
                        except SceneError as exc:
                            raise SceneError(f"{exc} (at images[{image}])") from None
                    texture = Texture(decoded[image], wrap["wrapS"], wrap["wrapT"], name=f"texture{tex_index}",
                                      srgb=srgb, nearest=nearest)
                made[key] = len(textures)
                textures.append(texture)
            row[slot] = (made[key], uv_set, matrix)
    if no_image:
        warnings.warn(f"{path}: textures without an image that this loader reads are ignored: {_listed(no_image)}",
                      stacklevel=3)
    return textures
