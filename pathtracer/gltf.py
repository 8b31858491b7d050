"""glTF 2.0 (.gltf / .glb) reader: the only module that imports trimesh.

The file is read once; its JSON is validated by gltf_schema (everything below reads only the
validated dict, whose optional fields hold the specification's defaults), its buffers and images
are read by gltf_data.GltfData through the scene's files.SceneFiles (regular files under the
scene's folder only, size-capped), and trimesh, given the same bytes and a resolver that reads
through GltfData, decodes the triangle lists and strips into faces; its log is silenced (what
matters is reported here, as warnings). Decoded index buffers are range-checked against their
vertices before use. Triangle fans, which trimesh skips, are triangulated here. Geometry
compressed by EXT_meshopt_compression or KHR_draco_mesh_compression (where the file requires the
extension, or has no uncompressed fallback) is decoded first by gltf_compressed (the optional extra
`compressed`), and trimesh is given the decoded geometry instead of the file.

Everything whose precision or meaning matters is read from the JSON here, because trimesh drops
it or gets it wrong:
- vertex attributes (POSITION, NORMAL, TANGENT, TEXCOORD_n, COLOR_0) through GltfData.accessor,
  which applies sparse substitution and `normalized` (KHR_mesh_quantization: integer positions
  scaled by their node, normalized integer normals; normalized integer colours); trimesh ignores
  both. NORMAL, TANGENT, COLOR_0 and the TEXCOORD sets read must hold finite values: NaN or
  infinity there is an error naming the accessor. COLOR_0 is linear RGBA (RGB: alpha 1), per
  corner in CornerData.colors (white for primitives without it);
- materials (_material_row): trimesh keeps baseColorFactor as 8-bit colour and drops every
  extension; here the core factors and KHR_materials_emissive_strength, _ior, _specular,
  _transmission, _diffuse_transmission, _volume (absorption sigma_a), _clearcoat, _sheen,
  _anisotropy, _unlit and the archived _pbrSpecularGlossiness become
  material columns, kinds and texture slots; images (EXT_texture_webp's WebP in preference to the
  fallback) are decoded once each, and only for the materials that a triangle primitive of the
  scene uses;
- cameras: trimesh derives the horizontal field of view incorrectly, and keeps
  only one camera; here every perspective camera node is kept, with its
  vertical field of view ``yfov`` and its ``aspectRatio``;
- the static pose: morph targets blended by the node's (else the mesh's) default weights, and
  skins applied by linear blend skinning (per-vertex matrices sum_k w_k world(joint_k)
  inverseBind_k, the skinned node's own transform not used, as the specification requires);
  animations are not played;
- EXT_mesh_gpu_instancing: a node's mesh once per instance, world @ T R S of the instance;
- node transforms (matrix or TRS) are composed here, and a mirroring transform
  (negative determinant) reverses the winding, as the specification requires; normals
  transform by the cofactor matrix, defined for singular transforms too (a node scaled to 0).
  A camera, a spot or a directional light whose node frame is degenerate (no finite, non-zero
  direction; a node scaled to 0 is valid glTF) is skipped with a warning; a point light needs a
  finite position only.
"""
from __future__ import annotations

import copy
import io
import json
import logging
import math
import posixpath
import warnings

import numpy as np
from trimesh.resolvers import Resolver

from .errors import SceneError
from .files import SceneFiles, read_regular
from .gltf_compressed import decompress
from .gltf_data import GLB_MAGIC, GltfData, split_glb
from .gltf_schema import DEFAULT_SAMPLER, FLOAT, LINES, MATERIAL_EXTENSIONS, NEAREST, POINTS, TARGET_ATTRIBUTES, \
    TRIANGLE_FAN, TRIANGLE_STRIP, TRIANGLES, avif_supported, invalid, validate
from .scene import ALPHA_BLEND, ALPHA_MASK, Camera, CornerData, KIND_GLTF, KIND_GLTF_LAYERED, KIND_GLTF_TRANSMISSION, \
    KIND_UNLIT, TEXTURE_SLOTS, Materials, build_scene

# Primitive modes for which trimesh creates a geometry entry (points, lines, triangles, strips).
_TRIMESH_MODES = (POINTS, LINES, TRIANGLES, TRIANGLE_STRIP)
_TRIANGLE_MODES = (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN)


def _parse(data: bytes, path: str) -> tuple:
    """(JSON as written, BIN chunk or None, is a GLB, bytes of the file that are glTF) of a .gltf
    or .glb file's bytes (a .glb may have bytes after its declared length: ignored)."""
    glb = data[:4] == GLB_MAGIC
    text, bin_chunk, length = split_glb(data, path) if glb else (data, None, len(data))
    try:
        return json.loads(text.decode("utf-8-sig")), bin_chunk, glb, length
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # ValueError: json's errors and its digit limit
        raise SceneError(f"{path}: not a valid glTF file ({exc})") from None


def _listed(items: list) -> str:
    return ", ".join(items[:4]) + (f" and {len(items) - 4} more" if len(items) > 4 else "")


class _GltfResolver(Resolver):
    """trimesh's access to the files a glTF names: through GltfData.uri, hence SceneFiles (no
    FIFO, nothing outside the scene's folder, percent-decoded, each URI read once)."""

    def __init__(self, data: GltfData, namespace: str = "") -> None:
        self.data, self.namespace = data, namespace

    def get(self, name: str) -> bytes:
        return self.data.uri(posixpath.join(self.namespace, name), "buffer", "buffers")

    def namespaced(self, namespace: str) -> "_GltfResolver":
        return _GltfResolver(self.data, posixpath.join(self.namespace, namespace))

    def keys(self):
        return iter(self.data.by_uri)

    def write(self, name: str, data) -> None:
        raise NotImplementedError("a glTF is only read")


class _DecodedResolver(Resolver):
    """trimesh's access to the buffers of a decompressed file (gltf_compressed.geometry_document
    names buffer i 'buffer{i}.bin'): GltfData's buffers, decoded ones included."""

    def __init__(self, data: GltfData) -> None:
        self.data = data

    def get(self, name: str) -> bytes:
        buffer = self.data.buffers[int(name[len("buffer"):-len(".bin")])]
        return b"" if buffer is None else bytes(buffer)  # None: a fallback buffer, read by no view

    def namespaced(self, namespace: str) -> "_DecodedResolver":
        return self

    def keys(self):
        return iter(f"buffer{i}.bin" for i in range(len(self.data.buffers)))

    def write(self, name: str, data) -> None:
        raise NotImplementedError("a glTF is only read")


def _node_matrix(node: dict) -> np.ndarray:
    """Local 4x4 transform of a node (float64): its matrix, or T * R * S."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    return _trs_matrices(np.array([node["translation"]], dtype=np.float64), np.array([node["rotation"]], dtype=np.float64),
                         np.array([node["scale"]], dtype=np.float64))[0]


def _trs_matrices(t: np.ndarray, q: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(n, 4, 4) float64 T * R * S from translations t (n, 3), unit quaternions q (n, 4) (x, y, z, w)
    and scales s (n, 3)."""
    x, y, z, w = q.T
    rotation = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)
    matrix = np.repeat(np.eye(4)[None], len(t), axis=0)
    matrix[:, :3, :3] = rotation * s[:, None, :]
    matrix[:, :3, 3] = t
    return matrix


def _instance_matrices(data: GltfData, attributes: dict) -> np.ndarray:
    """(n, 4, 4) EXT_mesh_gpu_instancing transforms T * R * S of the n instances (a missing attribute:
    identity; rotations normalised, a zero one the identity); one identity without any of them."""
    read = {name: data.accessor(attributes[name]) for name in ("TRANSLATION", "ROTATION", "SCALE") if name in attributes}
    n = len(next(iter(read.values()))) if read else 1
    t = read.get("TRANSLATION", np.zeros((n, 3)))
    s = read.get("SCALE", np.ones((n, 3)))
    q = read.get("ROTATION", np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    length = np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(length > 1e-6, q / np.where(length > 0, length, 1.0), [0.0, 0.0, 0.0, 1.0])
    return _trs_matrices(t, q, s)


def _normal_matrix(linear: np.ndarray) -> tuple:
    """(C, det) of a 3x3 linear part M: normals (rows n) transform as n C^T with C the cofactor
    matrix times sign(det), rows r1 x r2, r2 x r0, r0 x r1. C = |det| M^-T, so it gives the
    inverse transpose's directions (normalised later) and is defined for singular M too: a node
    scaled to 0 in one axis flattens its mesh, whose normals become the plane's; det = r0 . (r1 x r2)."""
    normal_matrix, det = _normal_matrices(linear[None])
    return normal_matrix[0], float(det[0])


def _normal_matrices(linear: np.ndarray) -> tuple:
    """_normal_matrix of k linear parts (k, 3, 3) at once: ((k, 3, 3) C, (k,) det)."""
    r0, r1, r2 = linear[:, 0], linear[:, 1], linear[:, 2]
    cofactor = np.stack([np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)], axis=1)
    det = np.einsum("ki,ki->k", r0, cofactor[:, 0])
    return cofactor * np.where(det < 0, -1.0, 1.0)[:, None, None], det


def _world_matrices(header: dict) -> list:
    """The world 4x4 (float64) of every node, parent @ local down each tree (the walk's order of
    products): a skin's joints need theirs even outside the scene rendered."""
    nodes = header["nodes"]
    parent = {child: i for i, node in enumerate(nodes) for child in node["children"]}
    worlds: list = [None] * len(nodes)
    for start in range(len(nodes)):
        chain, i = [], start
        while i is not None and worlds[i] is None:
            chain.append(i)
            i = parent.get(i)
        world = np.eye(4) if i is None else worlds[i]
        for i in reversed(chain):
            world = world @ _node_matrix(nodes[i])
            worlds[i] = world
    return worlds


class _Rigid:
    """One node's transform for every vertex: points by world, normals by its cofactor matrix
    (_normal_matrix), tangents by its linear part, faces reversed where it mirrors."""

    def __init__(self, world: np.ndarray) -> None:
        self.world = world
        self.normal_matrix, self.det = _normal_matrix(world[:3, :3])

    def points(self, v: np.ndarray) -> np.ndarray:
        return v @ self.world[:3, :3].T + self.world[:3, 3]

    def normals(self, n: np.ndarray) -> np.ndarray:
        return n @ self.normal_matrix.T

    def tangents(self, t: np.ndarray) -> np.ndarray:
        """xyz by the linear part; w (handedness) flipped by a mirror, 0 where singular."""
        return np.concatenate([t[:, :3] @ self.world[:3, :3].T, t[:, 3:4] * np.sign(self.det)], axis=1)

    def faces(self, f: np.ndarray, vertices: int) -> np.ndarray:
        """The faces over the placed points (`vertices` of the primitive), reversed where it mirrors."""
        return f[:, ::-1] if self.det < 0 else f


class _Skinned(_Rigid):
    """A matrix per vertex (v, 4, 4), linear blend skinning's: the same rules vertex by vertex (the
    cofactor rows r1 x r2, r2 x r0, r0 x r1 times sign(det)); a face is reversed where its corners'
    determinants sum below 0."""

    def __init__(self, blend: np.ndarray) -> None:
        self.linear, self.offset = blend[:, :3, :3], blend[:, :3, 3]
        self.normal_matrix, self.det = _normal_matrices(self.linear)

    def points(self, v: np.ndarray) -> np.ndarray:
        return np.einsum("vij,vj->vi", self.linear, v) + self.offset

    def normals(self, n: np.ndarray) -> np.ndarray:
        return np.einsum("vij,vj->vi", self.normal_matrix, n)

    def tangents(self, t: np.ndarray) -> np.ndarray:
        return np.concatenate([np.einsum("vij,vj->vi", self.linear, t[:, :3]),
                               t[:, 3:4] * np.sign(self.det)[:, None]], axis=1)

    def faces(self, f: np.ndarray, vertices: int) -> np.ndarray:
        flip = self.det[f].sum(axis=1) < 0
        if not flip.any():
            return f
        f = f.copy()
        f[flip] = f[flip, ::-1]
        return f


class _Instances(_Rigid):
    """EXT_mesh_gpu_instancing: the rigid rules for n transforms (n, 4, 4) at once, instances that
    flatten the mesh (a zero cofactor matrix) left out. Points, normals and tangents are (n v, k),
    instance after instance; faces (n f, 3) index them (instance i's from i v), reversed in the
    instances that mirror."""

    def __init__(self, worlds: np.ndarray) -> None:
        normal_matrix, det = _normal_matrices(worlds[:, :3, :3])
        keep = normal_matrix.reshape(len(worlds), -1).any(axis=1)
        self.worlds, self.det, self.normal_matrix = worlds[keep], det[keep], normal_matrix[keep]

    def points(self, v: np.ndarray) -> np.ndarray:
        return (np.einsum("nij,vj->nvi", self.worlds[:, :3, :3], v) + self.worlds[:, None, :3, 3]).reshape(-1, 3)

    def normals(self, n: np.ndarray) -> np.ndarray:
        return np.einsum("nij,vj->nvi", self.normal_matrix, n).reshape(-1, 3)

    def tangents(self, t: np.ndarray) -> np.ndarray:
        xyz = np.einsum("nij,vj->nvi", self.worlds[:, :3, :3], t[:, :3])
        w = t[None, :, 3:4] * np.sign(self.det)[:, None, None]
        return np.concatenate([xyz, np.broadcast_to(w, xyz.shape[:2] + (1,))], axis=2).reshape(-1, 4)

    def faces(self, f: np.ndarray, vertices: int) -> np.ndarray:
        out = f[None] + (np.arange(len(self.worlds)) * vertices)[:, None, None]
        out[self.det < 0] = out[self.det < 0][:, :, ::-1]
        return out.reshape(-1, 3)


# Texture slots of a glTF material: (slot, where its textureInfo's owner is in the material,
# the textureInfo's key, sRGB colour?). Extension owners are always there (gltf_schema's defaults).
_PBR, _EXT = ("pbrMetallicRoughness",), "extensions"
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
        ignored.add("occlusionTexture (ambient occlusion is not light transport)")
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
    lobe with KHR_materials_specular: c_diff = diffuse (1 - max3(specular)) (shading.params applies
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
    from .textures import Texture, decode_image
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


def _decode_geometry(data: bytes, glb: bool, resolver: _GltfResolver, path: str) -> dict:
    """trimesh's decoded geometry: {name: {'vertices', 'faces', ...}} in file order. trimesh's log
    is silenced meanwhile (it reports, without our 'warning:' prefix, extensions it could not
    decode: the fallback data is read, or the file was refused for requiring them), and so are
    numpy's floating-point warnings."""
    from trimesh.exchange.gltf import load_glb, load_gltf
    loader = load_glb if glb else load_gltf
    if not glb and data[:3] == b"\xef\xbb\xbf":  # a byte-order mark (allowed to readers): trimesh trips on it
        data = data[3:]
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        # numpy's warnings too: trimesh also converts what this module reads itself (cameras from
        # an aspectRatio of 3e38 overflow its float32 casts), and those are not the file's errors
        with np.errstate(all="ignore"):
            kwargs = loader(io.BytesIO(data), resolver=resolver, skip_materials=True)
    except (SceneError, MemoryError):  # SceneError: from the resolver, already one line
        raise
    except Exception as exc:  # trimesh raises many kinds for files it cannot decode
        detail = " ".join(str(exc).split())[:200]
        raise SceneError(f"{path}: cannot decode glTF geometry ({type(exc).__name__}: {detail})") from None
    finally:
        log.setLevel(level)
    return kwargs.get("geometry", {})


def _finite_attribute(data: GltfData, index: int, path: str, at: str) -> np.ndarray:
    """GltfData.accessor(index), whose values must be finite: NaN or infinity in a NORMAL, TANGENT
    or TEXCOORD accessor is data the file got wrong (and would give a wrong image silently)."""
    values = data.accessor(index)
    if data.header["accessors"][index]["componentType"] == FLOAT:  # integers are always finite
        bad = ~np.isfinite(values).all(axis=1)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise invalid(path, f"accessor {index} holds non-finite values (element {row} is {values[row].tolist()}; "
                                f"{int(bad.sum())} elements in all)", at)
    return values


def _holds_data(accessor: dict) -> bool:
    """Whether an accessor has values other than zeros: a buffer view or sparse substitutions."""
    return "bufferView" in accessor or "sparse" in accessor


def _fan_faces(primitive: dict, data: GltfData, count: int) -> np.ndarray:
    """(f, 3) int64 triangles of a triangle fan: (v0, v(i+1), v(i+2)), the specification's
    (v(i+1), v(i+2), v0) with the same winding."""
    order = data.accessor(primitive["indices"])[:, 0].astype(np.int64) if "indices" in primitive \
        else np.arange(count, dtype=np.int64)
    return np.stack([np.full(len(order) - 2, order[0]), order[1:-1], order[2:]], axis=1)


def _checked_primitive(geom: dict | None, primitive: dict, header: dict, data: GltfData, path: str,
                       at: str) -> tuple:
    """(vertices (v, 3) float64, faces (f, 3) int64, vertex normals (v, 3) or None) of a triangle
    primitive: attributes read through GltfData.accessor (normalized and sparse applied), faces
    decoded by trimesh (lists, strips; `geom`, None for a fan) or here (fans), every index below
    the POSITION accessor's count."""
    attributes = primitive["attributes"]
    accessors = header["accessors"]
    count = accessors[attributes["POSITION"]]["count"]
    if geom is not None and len(geom["vertices"]) != count:
        raise invalid(path, f"decoded {len(geom['vertices'])} vertices, but the accessor has {count}",
                      f"{at}.attributes.POSITION")
    vertices = data.accessor(attributes["POSITION"])
    if geom is None:
        faces = _fan_faces(primitive, data, count)
    else:
        faces = np.asarray(geom["faces"], dtype=np.int64)
        if faces.size % 3:
            raise invalid(path, f"decoded {faces.size} indices, not whole triangles", f"{at}.indices")
        faces = faces.reshape(-1, 3)
    if len(faces) and (faces.min() < 0 or faces.max() >= count):
        bad = faces.max() if faces.max() >= count else faces.min()
        raise invalid(path, f"vertex index {bad} is out of range for {count} vertices", f"{at}.indices")
    normals = None
    if "NORMAL" in attributes:
        normals = _finite_attribute(data, attributes["NORMAL"], path, f"{at}.attributes.NORMAL")
    return vertices, faces, normals


def _primitives(header: dict, geometry: dict, data: GltfData, path: str) -> dict:
    """mesh index -> [(vertices, faces, normals, primitive, its JSON path)] of its triangle primitives.

    trimesh creates one geometry per primitive, meshes and primitives in file order, skipping
    modes it does not read: they are paired with the JSON here. A primitive whose POSITION or
    indices accessor holds no data (every vertex at the origin, or every index 0) has only
    degenerate triangles: it is skipped with a warning, before any per-vertex work."""
    names = iter(geometry.keys())
    primitives: dict = {}
    empty: list = []
    accessors = header["accessors"]
    for mesh_index, mesh in enumerate(header["meshes"]):
        for p, primitive in enumerate(mesh["primitives"]):
            mode = primitive["mode"]
            name = next(names, None) if mode in _TRIMESH_MODES else ""
            if name is None:
                raise SceneError(f"{path}: glTF primitives and decoded geometry do not match")
            if mode not in _TRIANGLE_MODES:
                continue
            at = f"meshes[{mesh_index}].primitives[{p}]"
            read = [primitive["attributes"]["POSITION"]] + ([primitive["indices"]] if "indices" in primitive else [])
            if not all(_holds_data(accessors[a]) for a in read):
                empty.append(at)
                continue
            geom = geometry[name] if mode in _TRIMESH_MODES else None
            primitives.setdefault(mesh_index, []).append(
                (*_checked_primitive(geom, primitive, header, data, path, at), primitive, at))
    if empty:
        warnings.warn(f"{path}: primitives whose POSITION or indices accessor holds no data (no bufferView or "
                      f"sparse values: only degenerate triangles) are skipped: {_listed(empty)}", stacklevel=3)
    return primitives


def _scene_roots(header: dict) -> list:
    """The root nodes to render: those of the default scene (`scene`, else the first), or, in a
    file without scenes, every node that is nobody's child."""
    if header["scenes"]:
        return header["scenes"][header["scene"] if "scene" in header else 0]["nodes"]
    children = {c for node in header["nodes"] for c in node["children"]}
    return [i for i in range(len(header["nodes"])) if i not in children]


def _corner_data(parts: list, counts: list, width: int):
    """(n, 3, width) per-corner data of every instance, NaN where an instance has none (parts[i]
    None), or None if no instance has finite data: the NaN filler is made only when needed."""
    if not any(part is not None and np.isfinite(part).any() for part in parts):
        return None
    return np.concatenate([part if part is not None else np.full((n, 3, width), np.nan)
                           for part, n in zip(parts, counts)])


def load_gltf(path: str, files: SceneFiles | None = None):
    """A glTF 2.0 file as a Scene with its cameras and punctual lights.

    files : how the files the scene names are read (default SceneFiles(path): regular files
        under the scene's folder, with the default size limits)."""
    files = files or SceneFiles(path)
    raw_bytes = read_regular(path, path, files.limits)
    raw, bin_chunk, glb, length = _parse(raw_bytes, path)
    if length < len(raw_bytes):
        raw_bytes = raw_bytes[:length]  # trimesh reads trailing bytes as chunks
    header = validate(raw, path, files.limits)
    del raw
    data = GltfData(path, header, files, bin_chunk, glb)
    decoded = decompress(header, data, path)  # None: nothing compressed
    if decoded is None:
        geometry = _decode_geometry(raw_bytes, glb, _GltfResolver(data), path)
    else:  # trimesh reads the decoded geometry, not the file's compressed views
        geometry = _decode_geometry(json.dumps(decoded).encode(), False, _DecodedResolver(data), path)
    del raw_bytes
    primitives = _primitives(header, geometry, data, path)
    roots = _scene_roots(header)
    rows = _material_rows(header)
    textures = _resolve_textures(header, data, rows, _used_materials(header, roots), path,
                                 files.limits.max_image_pixels)
    walk = _SceneWalk(header, data, rows, primitives, path)
    # depth-first, in file order; gltf_schema made the nodes a forest, so each is visited once
    stack = [(index, np.eye(4)) for index in reversed(roots)]
    with np.errstate(over="ignore", invalid="ignore"):  # transforms overflowing to inf: build_scene drops them
        while stack:
            index, parent = stack.pop()
            world = parent @ _node_matrix(header["nodes"][index])
            for child in reversed(header["nodes"][index]["children"]):
                stack.append((child, world))
            walk.node(index, world)
    return walk.scene(textures)


class _SceneWalk:
    """What the nodes of the scene place, accumulated in node order: per mesh instance its
    triangles' corners, materials, vertex normals, tangents and uv sets; cameras; punctual lights."""

    def __init__(self, header: dict, data: GltfData, rows: list, primitives: dict, path: str) -> None:
        self.header, self.data, self.rows, self.primitives, self.path = header, data, rows, primitives, path
        self.sets_read = [{r[slot][1] for slot in TEXTURE_SLOTS if slot in r} for r in rows]  # uv sets per material
        self.uvs = {k: [] for k in sorted(set().union(*self.sets_read))}
        self.attributes_read: dict = {}  # accessor index -> its values (TEXCOORD_n, TANGENT), read once
        self.missing_uv: list = []  # "meshes[m].primitives[p] TEXCOORD_k" read by a material, absent in the mesh
        self.skipped: list = []  # nodes whose camera or light has no usable frame
        self.default_slot = None
        self.corners, self.face_material, self.normals, self.tangents, self.counts = [], [], [], [], []
        self.colors: list = []  # per instance: (f, 3, 4) COLOR_0 corners, or None
        self.cameras: list = []
        self.worlds = None  # every node's world matrix, for the joints of skins (_world_matrices)
        self.joint_matrices: dict = {}  # skin index -> (joints, 4, 4) world(joint) @ inverseBindMatrix
        self.lights = {"kind": [], "position": [], "direction": [], "intensity": [], "cos_inner": [],
                       "cos_outer": [], "light_range": [], "names": []}

    def _attribute(self, index: int, at: str) -> np.ndarray:
        if index not in self.attributes_read:
            self.attributes_read[index] = _finite_attribute(self.data, index, self.path, at)
        return self.attributes_read[index]

    def _vertex_colors(self, attributes: dict, faces: np.ndarray, at: str) -> np.ndarray | None:
        """(f, 3, 4) linear RGBA corners of a primitive's COLOR_0 (VEC3: alpha 1; normalized
        integers mapped to [0, 1] by GltfData.accessor), or None without one. glTF vertex colours
        are linear (no sRGB decoding); other COLOR_n sets are not read."""
        if "COLOR_0" not in attributes:
            return None
        rgba = self._attribute(attributes["COLOR_0"], f"{at}.attributes.COLOR_0")
        if rgba.shape[1] == 3:
            rgba = np.concatenate([rgba, np.ones((len(rgba), 1))], axis=1)
        return rgba[faces]

    def node(self, index: int, world: np.ndarray) -> None:
        """Node `index` placed by `world` (4x4 float64): its mesh instance, light and camera."""
        node = self.header["nodes"][index]
        instancing = node["extensions"].get("EXT_mesh_gpu_instancing")
        if "mesh" in node and instancing is None:
            self._mesh(node, world)
        elif "mesh" in node:  # EXT_mesh_gpu_instancing: the mesh once per instance, world @ instance
            self._mesh(node, world @ _instance_matrices(self.data, instancing["attributes"]))
        label = f"nodes[{index}]" + (f" {node['name']!r}" if "name" in node else "")
        if "KHR_lights_punctual" in node["extensions"]:
            if not _punctual_light(self.header, node["extensions"]["KHR_lights_punctual"]["light"], world, self.lights):
                self.skipped.append(f"{label} (light)")
        if "camera" in node:
            camera = _camera(self.header, node["camera"], world)
            if camera is None:
                self.skipped.append(f"{label} (camera)")
            else:
                self.cameras.append(camera)

    def _mesh(self, node: dict, world: np.ndarray) -> None:
        """The node's mesh instance in its static pose: morph targets blended by the node's weights
        (else the mesh's), then, with a skin, each vertex moved by its joints (the node's own
        transform is then not used, as the specification requires), else by `world` (4, 4), or by
        each of the worlds (n, 4, 4) of EXT_mesh_gpu_instancing, all at once (_Instances)."""
        mesh = self.header["meshes"][node["mesh"]]
        weights = node.get("weights", mesh.get("weights", []))
        rigid = _Rigid(world) if world.ndim == 2 else _Instances(world)
        for vertices, faces, vn, primitive, at in self.primitives.get(node["mesh"], []):
            if not len(faces):
                continue
            morph = self._morph(primitive, weights, at) if any(weights) else {}
            if morph.get("POSITION") is not None:
                vertices = vertices + morph["POSITION"]
            if vn is not None and morph.get("NORMAL") is not None:
                vn = vn + morph["NORMAL"]  # normalised by build_scene
            pose = rigid
            if "skin" in node and "JOINTS_0" in primitive["attributes"]:
                pose = _Skinned(self._skin_blend(node["skin"], primitive, at))
            # a zero cofactor matrix means rank <= 1: every triangle becomes a segment or a point (a
            # node scaled to 0, a valid way to hide a part), so the instance is left out
            if pose is not rigid or rigid.normal_matrix.any():
                self._instance(pose, vertices, faces, vn, primitive, at, morph.get("TANGENT"))

    def _morph(self, primitive: dict, weights: list, at: str) -> dict:
        """semantic -> the blended displacement sum_t w_t target_t (v, 3), or None, for POSITION,
        NORMAL and TANGENT (xyz; its handedness w is not morphed)."""
        out = {}
        for semantic in TARGET_ATTRIBUTES:
            total = None
            for t, (w, target) in enumerate(zip(weights, primitive["targets"])):
                if w != 0 and semantic in target:
                    d = w * self._attribute(target[semantic], f"{at}.targets[{t}].{semantic}")
                    total = d if total is None else total + d
            out[semantic] = total
        return out

    def _skin_blend(self, skin_index: int, primitive: dict, at: str) -> np.ndarray:
        """(v, 4, 4) per-vertex matrices sum_k w_k J_(j_k) of linear blend skinning, J = world(joint)
        inverseBindMatrix, over every JOINTS_n / WEIGHTS_n pair. Weights are normalised to sum 1
        (exporters round); a vertex whose weights sum to 0 follows its first joint."""
        joint_matrices = self._joint_matrices(skin_index)
        attributes = primitive["attributes"]
        sets = sorted(int(name[7:]) for name in attributes if name.startswith("JOINTS_") and name[7:].isdigit())
        joints = np.concatenate([self.data.accessor(attributes[f"JOINTS_{k}"]) for k in sets], axis=1).astype(np.int64)
        weights = np.concatenate([self.data.accessor(attributes[f"WEIGHTS_{k}"]) for k in sets], axis=1)
        if joints.max() >= len(joint_matrices):
            k = sets[int(np.argmax(joints.max(axis=0))) // 4]
            raise invalid(self.path, f"joint {joints.max()} is out of range for the {len(joint_matrices)} joints of "
                                     f"skins[{skin_index}]", f"{at}.attributes.JOINTS_{k}")
        if not np.isfinite(weights).all():
            raise invalid(self.path, "skin weights must be finite numbers", f"{at}.attributes.WEIGHTS_{sets[0]}")
        total = weights.sum(axis=1)
        none = total <= 0
        weights[none] = 0.0
        weights[none, 0], total[none] = 1.0, 1.0
        weights /= total[:, None]
        blend = np.zeros((len(weights), 4, 4))
        for c in range(weights.shape[1]):
            if weights[:, c].any():
                blend += weights[:, c, None, None] * joint_matrices[joints[:, c]]
        return blend

    def _joint_matrices(self, skin_index: int) -> np.ndarray:
        """(joints, 4, 4) world(joint) @ inverseBindMatrix (identity without the accessor), once a skin."""
        if skin_index not in self.joint_matrices:
            if self.worlds is None:
                self.worlds = _world_matrices(self.header)
            skin = self.header["skins"][skin_index]
            matrices = np.stack([self.worlds[j] for j in skin["joints"]])
            if "inverseBindMatrices" in skin:  # column-major MAT4 elements
                inverse_bind = self.data.accessor(skin["inverseBindMatrices"])[:len(matrices)]
                matrices = matrices @ inverse_bind.reshape(-1, 4, 4).transpose(0, 2, 1)
            self.joint_matrices[skin_index] = matrices
        return self.joint_matrices[skin_index]

    def _instance(self, pose, vertices, faces, vn, primitive, at, tangent_delta) -> None:
        """One placed primitive: pose (_Rigid or _Skinned) moves its vertices, normals and tangents."""
        faces = pose.faces(faces, len(vertices))  # mirrored: counter-clockwise front faces kept
        self.corners.append(pose.points(vertices)[faces])
        placed = faces
        if isinstance(pose, _Instances):  # placed arrays hold n copies; the file's attributes one
            faces = faces % len(vertices)
        self.counts.append(len(faces))
        material_index = primitive["material"] if "material" in primitive else None
        attributes = primitive["attributes"]
        mapped = material_index is not None and ("normal_tex" in self.rows[material_index]
                                                 or "coat_normal_tex" in self.rows[material_index])
        if mapped and "TANGENT" in attributes:
            tan = self._attribute(attributes["TANGENT"], f"{at}.attributes.TANGENT")
            if tangent_delta is not None:
                tan = np.concatenate([tan[:, :3] + tangent_delta, tan[:, 3:4]], axis=1)
            self.tangents.append(pose.tangents(tan)[placed])
        else:
            self.tangents.append(None)
        for k, parts in self.uvs.items():
            accessor = attributes.get(f"TEXCOORD_{k}")
            if accessor is None and material_index is not None and k in self.sets_read[material_index] \
                    and f"{at} TEXCOORD_{k}" not in self.missing_uv:
                self.missing_uv.append(f"{at} TEXCOORD_{k}")
            parts.append(self._attribute(accessor, f"{at}.attributes.TEXCOORD_{k}")[faces] if accessor is not None
                         else np.full((len(faces), 3, 2), np.nan))
        self.normals.append(pose.normals(vn)[placed] if vn is not None else None)  # normalised by build_scene
        self.colors.append(self._vertex_colors(attributes, faces, at))
        if material_index is None:
            if self.default_slot is None:  # the specification's default material
                self.default_slot = len(self.rows)
                self.rows.append({"name": "default", "kind": KIND_GLTF, "albedo": (1.0, 1.0, 1.0),
                                  "metallic": 1.0, "roughness": 1.0})
            material_index = self.default_slot
        self.face_material.append(np.full(len(faces), material_index, dtype=np.int32))

    def scene(self, textures: list):
        """The Scene of everything placed (warnings for what was skipped or is missing)."""
        path = self.path
        if self.missing_uv:
            warnings.warn(f"{path}: textures read texture coordinates that their primitives lack (looked up at uv "
                          f"(0, 0)): {_listed(self.missing_uv)}", stacklevel=3)
        if self.skipped:
            warnings.warn(f"{path}: cameras and lights whose node gives them no usable frame (a zero or non-finite "
                          "direction, e.g. a node scaled to 0, or a non-finite position) are skipped: "
                          f"{_listed(self.skipped)}", stacklevel=3)
        if not self.corners:
            raise SceneError(f"{path}: the glTF scene has no triangles")
        return build_scene(np.concatenate(self.corners), np.concatenate(self.face_material),
                           Materials.from_rows(self.rows), self.cameras, source=path, lights=self.lights,
                           textures=textures,
                           corner_data=CornerData(normals=_corner_data(self.normals, self.counts, 3),
                                                  uvs={k: np.concatenate(v) for k, v in self.uvs.items()},
                                                  tangents=_corner_data(self.tangents, self.counts, 4),
                                                  colors=_corner_data(self.colors, self.counts, 4)))


def _direction(v: np.ndarray) -> bool:
    """Whether v (3,) float64 is a usable direction: finite, with a finite, non-zero length."""
    length = np.linalg.norm(v)
    return bool(np.all(np.isfinite(v)) and np.isfinite(length) and length > 0)


def _punctual_light(header: dict, index: int, world: np.ndarray, lights: dict) -> bool:
    """Append a KHR_lights_punctual light placed by a node (it shines down the node's -z); False
    (nothing appended) if the node gives it no finite position (point, spot) or no direction
    (spot, directional)."""
    from .lights import DIRECTIONAL, POINT, SPOT
    light = header["extensions"]["KHR_lights_punctual"]["lights"][index]
    kind = {"point": POINT, "spot": SPOT, "directional": DIRECTIONAL}[light["type"]]
    position, direction = world[:3, 3].copy(), -world[:3, 2]
    if (kind != DIRECTIONAL and not np.all(np.isfinite(position))) or (kind != POINT and not _direction(direction)):
        return False
    spot = light["spot"]
    lights["kind"].append(kind)
    lights["position"].append(position)
    lights["direction"].append(direction)
    lights["intensity"].append(np.array(light["color"], float) * light["intensity"])
    lights["cos_inner"].append(np.cos(spot["innerConeAngle"]))
    lights["cos_outer"].append(np.cos(spot["outerConeAngle"]))
    lights["light_range"].append(light["range"] if "range" in light else np.inf)
    lights["names"].append(light["name"] if "name" in light else f"light{index}")
    return True


def _camera(header: dict, index: int, world: np.ndarray) -> Camera | None:
    """A perspective or orthographic camera node (glTF cameras look down their local -z, +y up),
    or None if the node gives it no frame to render in: a non-finite position, a zero or
    non-finite view or up direction, or the two parallel (the test camera.RayGenerator makes)."""
    camera = header["cameras"][index]
    name = camera["name"] if "name" in camera else f"camera{index}"
    position, forward, up = world[:3, 3].copy(), -world[:3, 2], world[:3, 1].copy()
    right = np.cross(forward, up)
    if not (np.all(np.isfinite(position)) and _direction(forward) and _direction(up) and _direction(right)
            and np.linalg.norm(right) > 1e-12 * np.linalg.norm(forward) * np.linalg.norm(up)):
        return None
    if camera["type"] == "orthographic":
        ortho = camera["orthographic"]
        return Camera(position=position, forward=forward, up=up, fov_y=0.0,
                      aspect=ortho["xmag"] / ortho["ymag"], name=name, ortho_height=ortho["ymag"])
    perspective = camera["perspective"]
    return Camera(
        position=position,
        forward=forward,
        up=up,
        fov_y=float(np.degrees(perspective["yfov"])),
        aspect=perspective["aspectRatio"] if "aspectRatio" in perspective else None,
        name=name,
    )
