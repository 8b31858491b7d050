"""glTF 2.0 (.gltf / .glb) reader: the only module that imports trimesh.

The file is read once; its JSON is validated by gltf_schema (everything below reads only the
validated dict, whose optional fields hold the specification's defaults), its buffers and images
are read by gltf_data.GltfData through the scene's files.SceneFiles (regular files under the
scene's folder only, size-capped), and trimesh, given the same bytes and a resolver that reads
through GltfData, decodes geometry (data URIs, external .bin files, compressed geometry
extensions). Decoded index buffers are range-checked against their vertices before use.

Everything whose precision or meaning matters is read from the JSON here, because trimesh drops
it or gets it wrong:
- materials: trimesh keeps baseColorFactor as 8-bit colour and drops
  KHR_materials_emissive_strength;
- cameras: trimesh derives the horizontal field of view incorrectly, and keeps
  only one camera; here every perspective camera node is kept, with its
  vertical field of view ``yfov`` and its ``aspectRatio``;
- node transforms (matrix or TRS) are composed here, and a mirroring transform
  (negative determinant) reverses the winding, as the specification requires; normals
  transform by the cofactor matrix, defined for singular transforms too (a node scaled to 0);
- sparse POSITION and NORMAL accessors (trimesh reads only their base values).
"""
from __future__ import annotations

import io
import json
import posixpath
import warnings

import numpy as np
from trimesh.resolvers import Resolver

from .errors import SceneError
from .files import InputLimits, SceneFiles, read_regular
from .gltf_data import GLB_MAGIC, GltfData, split_glb
from .gltf_schema import invalid, validate
from .scene import ALPHA_BLEND, ALPHA_MASK, Camera, KIND_GLTF, KIND_GLTF_TRANSMISSION, TEXTURE_SLOTS, Materials, \
    build_scene

_GL_TRIANGLES, _GL_STRIP = 4, 5
# Primitive modes for which trimesh creates a geometry entry (points, lines, triangles, strips).
_TRIMESH_MODES = (0, 1, _GL_TRIANGLES, _GL_STRIP)
_READ_EXTENSIONS = ("KHR_materials_emissive_strength", "KHR_materials_ior", "KHR_materials_transmission",
                    "KHR_materials_volume", "KHR_materials_specular")


def _parse(data: bytes, path: str) -> tuple:
    """(JSON as written, BIN chunk or None, is a GLB) of a .gltf or .glb file's bytes."""
    glb = data[:4] == GLB_MAGIC
    text, bin_chunk = split_glb(data, path) if glb else (data, None)
    try:
        return json.loads(text.decode("utf-8-sig")), bin_chunk, glb
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:  # ValueError: json's errors and its digit limit
        raise SceneError(f"{path}: not a valid glTF file ({exc})") from None


def read_header(path: str, limits: InputLimits | None = None) -> dict:
    """The JSON of a .gltf file or of a .glb's JSON chunk, as written (not validated)."""
    return _parse(read_regular(path, path, limits or InputLimits()), path)[0]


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


def _node_matrix(node: dict) -> np.ndarray:
    """Local 4x4 transform of a node (float64): its matrix, or T * R * S."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    t = np.array(node["translation"], dtype=np.float64)
    x, y, z, w = np.array(node["rotation"], dtype=np.float64)
    s = np.array(node["scale"], dtype=np.float64)
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * s[None, :]
    matrix[:3, 3] = t
    return matrix


def _normal_matrix(linear: np.ndarray) -> tuple:
    """(C, det) of a 3x3 linear part M: normals (rows n) transform as n C^T with C the cofactor
    matrix times sign(det), rows r1 x r2, r2 x r0, r0 x r1. C = |det| M^-T, so it gives the
    inverse transpose's directions (normalised later) and is defined for singular M too: a node
    scaled to 0 in one axis flattens its mesh, whose normals become the plane's; det = r0 . (r1 x r2)."""
    r0, r1, r2 = linear
    cofactor = np.array([np.cross(r1, r2), np.cross(r2, r0), np.cross(r0, r1)])
    det = float(r0 @ cofactor[0])
    return (-cofactor if det < 0 else cofactor), det


def _material_rows(header: dict) -> list:
    """Every glTF material as a renderer row, exact floats from the JSON.

    metallic-roughness (core): baseColorFactor, metallicFactor, roughnessFactor (defaults 1, 1, 1),
    KHR_materials_ior (default 1.5); emissiveFactor x KHR_materials_emissive_strength.
    KHR_materials_transmission: the same BRDF with its diffuse part replaced, in proportion to the
    transmission factor, by GGX transmission tinted by baseColor: thin-walled (the reflection
    lobe mirrored through the surface) unless KHR_materials_volume gives a thickness, then
    refracting with index ior. Volume attenuation is not modelled.
    """
    rows = []
    ignored = set()
    for index, material in enumerate(header["materials"]):
        pbr = material["pbrMetallicRoughness"]
        base = pbr["baseColorFactor"]
        extensions = material["extensions"]
        strength = extensions["KHR_materials_emissive_strength"]["emissiveStrength"]
        ior = extensions["KHR_materials_ior"]["ior"]
        transmission_info = extensions["KHR_materials_transmission"]
        volume = extensions["KHR_materials_volume"]
        specular = extensions["KHR_materials_specular"]
        if "occlusionTexture" in material:
            ignored.add("occlusionTexture (ambient occlusion is not light transport)")
        ignored.update(key for key in extensions if key not in _READ_EXTENSIONS)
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
        for slot, owner, key, srgb in (("base_tex", pbr, "baseColorTexture", True),
                                       ("mr_tex", pbr, "metallicRoughnessTexture", False),
                                       ("emissive_tex", material, "emissiveTexture", True),
                                       ("normal_tex", material, "normalTexture", False),
                                       ("transmission_tex", transmission_info, "transmissionTexture", False),
                                       ("specular_tex", specular, "specularTexture", False),
                                       ("specular_color_tex", specular, "specularColorTexture", True)):
            if key in owner:
                row[slot] = _texture_ref(owner[key], srgb)
        if material["alphaMode"] in ("MASK", "BLEND"):
            row["alpha"] = base[3]
            row["alpha_mode"] = ALPHA_MASK if material["alphaMode"] == "MASK" else ALPHA_BLEND
            row["alpha_cutoff"] = material["alphaCutoff"]
        transmission = transmission_info["transmissionFactor"]
        if transmission > 0:
            row.update(kind=KIND_GLTF_TRANSMISSION, transmission=transmission,
                       thin=0.0 if volume["thicknessFactor"] > 0 else 1.0)
            if volume["attenuationDistance"] < np.inf and volume["attenuationColor"] != [1.0, 1.0, 1.0]:
                ignored.add("KHR_materials_volume attenuation")
        rows.append(row)
    if ignored:
        warnings.warn(f"glTF material features not rendered yet: {', '.join(sorted(ignored))}", stacklevel=3)
    return rows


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


def _resolve_textures(header: dict, data: GltfData, rows: list, path: str, max_pixels: int) -> list:
    """Decode the images the material rows use; rewrite their refs to (index, uv set, transform)."""
    from .textures import REPEAT, Texture, decode_image
    textures, cache = [], {}
    for row in rows:
        for slot in TEXTURE_SLOTS:
            ref = row.get(slot)
            if ref is None:
                continue
            tex_index, srgb, uv_set, matrix = ref
            key = (tex_index, srgb)
            if key not in cache:
                tex = header["textures"][tex_index]
                if "source" not in tex:  # its image comes from an extension (KTX2, WebP...) not read here
                    warnings.warn(f"{path}: texture {tex_index} has no image; ignored", stacklevel=3)
                    cache[key] = None
                else:
                    wrap = header["samplers"][tex["sampler"]] if "sampler" in tex else {"wrapS": REPEAT, "wrapT": REPEAT}
                    encoded = data.image_bytes(tex["source"])
                    try:
                        rgba = decode_image(encoded, path, max_pixels)
                    except SceneError as exc:
                        raise SceneError(f"{exc} (at images[{tex['source']}])") from None
                    cache[key] = len(textures)
                    textures.append(Texture(rgba, wrap["wrapS"], wrap["wrapT"], name=f"texture{tex_index}", srgb=srgb))
            if cache[key] is None:
                row.pop(slot)
            else:
                row[slot] = (cache[key], uv_set, matrix)
    return textures


def _decode_geometry(data: bytes, glb: bool, resolver: _GltfResolver, path: str) -> dict:
    """trimesh's decoded geometry: {name: {'vertices', 'faces', ...}} in file order."""
    from trimesh.exchange.gltf import load_glb, load_gltf
    loader = load_glb if glb else load_gltf
    if not glb and data[:3] == b"\xef\xbb\xbf":  # a byte-order mark (allowed to readers): trimesh trips on it
        data = data[3:]
    try:
        kwargs = loader(io.BytesIO(data), resolver=resolver, skip_materials=True)
    except (SceneError, MemoryError):  # SceneError: from the resolver, already one line
        raise
    except Exception as exc:  # trimesh raises many kinds for files it cannot decode
        detail = " ".join(str(exc).split())[:200]
        raise SceneError(f"{path}: cannot decode glTF geometry ({type(exc).__name__}: {detail})") from None
    return kwargs.get("geometry", {})


def _checked_primitive(geom: dict, primitive: dict, header: dict, data: GltfData, path: str, at: str) -> tuple:
    """(vertices (v, 3) float64, faces (f, 3) int64, vertex normals (v, 3) or None) of a decoded
    triangle primitive: as many vertices as its POSITION accessor has, every index below that."""
    attributes = primitive["attributes"]
    accessors = header["accessors"]
    count = accessors[attributes["POSITION"]]["count"]
    vertices = np.asarray(geom["vertices"], dtype=np.float64)
    if "sparse" in accessors[attributes["POSITION"]]:
        vertices = data.accessor(attributes["POSITION"])
    if vertices.shape != (count, 3):
        raise invalid(path, f"decoded {len(vertices)} vertices, but the accessor has {count}", f"{at}.attributes.POSITION")
    faces = np.asarray(geom["faces"], dtype=np.int64)
    if faces.size % 3:
        raise invalid(path, f"decoded {faces.size} indices, not whole triangles", f"{at}.indices")
    faces = faces.reshape(-1, 3)
    if len(faces) and (faces.min() < 0 or faces.max() >= count):
        bad = faces.max() if faces.max() >= count else faces.min()
        raise invalid(path, f"vertex index {bad} is out of range for {count} vertices", f"{at}.indices")
    normals = geom.get("vertex_normals")
    if "NORMAL" in attributes and "sparse" in accessors[attributes["NORMAL"]]:
        normals = data.accessor(attributes["NORMAL"])
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != (count, 3):
            normals = None
    return vertices, faces, normals


def _primitives(header: dict, geometry: dict, data: GltfData, path: str) -> dict:
    """mesh index -> [(vertices, faces, normals, primitive, its JSON path)] of its triangle primitives.

    trimesh creates one geometry per primitive, meshes and primitives in file order, skipping
    modes it does not read: they are paired with the JSON here."""
    names = iter(geometry.keys())
    primitives: dict = {}
    for mesh_index, mesh in enumerate(header["meshes"]):
        for p, primitive in enumerate(mesh["primitives"]):
            mode = primitive["mode"]
            if mode not in _TRIMESH_MODES:
                continue
            name = next(names, None)
            if name is None:
                raise SceneError(f"{path}: glTF primitives and decoded geometry do not match")
            if mode in (_GL_TRIANGLES, _GL_STRIP):
                at = f"meshes[{mesh_index}].primitives[{p}]"
                primitives.setdefault(mesh_index, []).append(
                    (*_checked_primitive(geometry[name], primitive, header, data, path, at), primitive, at))
    return primitives


def _scene_roots(header: dict) -> list:
    """The root nodes to render: those of the default scene (`scene`, else the first), or, in a
    file without scenes, every node that is nobody's child."""
    if header["scenes"]:
        return header["scenes"][header["scene"] if "scene" in header else 0]["nodes"]
    children = {c for node in header["nodes"] for c in node["children"]}
    return [i for i in range(len(header["nodes"])) if i not in children]


def load_gltf(path: str, files: SceneFiles | None = None):
    """A glTF 2.0 file as a Scene with its cameras and punctual lights.

    files : how the files the scene names are read (default SceneFiles(path): regular files
        under the scene's folder, with the default size limits)."""
    files = files or SceneFiles(path)
    raw_bytes = read_regular(path, path, files.limits)
    raw, bin_chunk, glb = _parse(raw_bytes, path)
    header = validate(raw, path)
    data = GltfData(path, header, files, bin_chunk, glb)
    primitives = _primitives(header, _decode_geometry(raw_bytes, glb, _GltfResolver(data), path), data, path)
    del raw_bytes, raw

    rows = _material_rows(header)
    textures = _resolve_textures(header, data, rows, path, files.limits.max_image_pixels)
    sets_read = [{r[slot][1] for slot in TEXTURE_SLOTS if slot in r} for r in rows]  # uv sets per material
    uv_sets = sorted(set().union(*sets_read))
    uvs = {k: [] for k in uv_sets}
    missing_uv: list = []  # "meshes[m].primitives[p] TEXCOORD_k" read by a material, absent in the mesh
    default_slot = None
    corners, face_material, cameras, normals, tangents = [], [], [], [], []
    lights = {"kind": [], "position": [], "direction": [], "intensity": [], "cos_inner": [],
              "cos_outer": [], "light_range": [], "names": []}
    nodes = header["nodes"]

    # depth-first, in file order; gltf_schema made the nodes a forest, so each is visited once
    stack = [(index, np.eye(4)) for index in reversed(_scene_roots(header))]
    with np.errstate(over="ignore", invalid="ignore"):  # transforms overflowing to inf: build_scene drops them
        while stack:
            index, parent = stack.pop()
            node = nodes[index]
            world = parent @ _node_matrix(node)
            for child in reversed(node["children"]):
                stack.append((child, world))
            linear = world[:3, :3]
            normal_matrix, det = _normal_matrix(linear)
            # a zero cofactor matrix means rank <= 1: every triangle becomes a segment or a point (a
            # node scaled to 0, a valid way to hide a part), so the instance is left out
            instances = primitives.get(node["mesh"], []) if "mesh" in node and normal_matrix.any() else []
            for vertices, faces, vn, primitive, at in instances:
                if len(faces) == 0:
                    continue
                placed = vertices @ linear.T + world[:3, 3]
                if det < 0:
                    faces = faces[:, ::-1]  # mirrored: keep counter-clockwise front faces
                corners.append(placed[faces])
                material_index = primitive["material"] if "material" in primitive else None
                attributes = primitive["attributes"]
                if material_index is not None and "normal_tex" in rows[material_index] and "TANGENT" in attributes:
                    tan = data.accessor(attributes["TANGENT"])
                    xyz = tan[:, :3] @ linear.T
                    w = tan[:, 3:4] * np.sign(det)  # a mirror flips handedness; 0 (singular): no tangent
                    tangents.append(np.concatenate([xyz, w], axis=1)[faces])
                else:
                    tangents.append(np.full((len(faces), 3, 4), np.nan))
                for k in uv_sets:
                    accessor = attributes.get(f"TEXCOORD_{k}")
                    if accessor is None and material_index is not None and k in sets_read[material_index] \
                            and f"{at} TEXCOORD_{k}" not in missing_uv:
                        missing_uv.append(f"{at} TEXCOORD_{k}")
                    uvs[k].append(data.accessor(accessor)[faces] if accessor is not None
                                  else np.full((len(faces), 3, 2), np.nan))
                if vn is not None:
                    normals.append((vn @ normal_matrix.T)[faces])  # normalised by build_scene
                else:
                    normals.append(np.full((len(faces), 3, 3), np.nan))
                if material_index is None:
                    if default_slot is None:  # the specification's default material
                        default_slot = len(rows)
                        rows.append({"name": "default", "kind": KIND_GLTF, "albedo": (1.0, 1.0, 1.0),
                                     "metallic": 1.0, "roughness": 1.0})
                    material_index = default_slot
                face_material.append(np.full(len(faces), material_index, dtype=np.int32))
            if "KHR_lights_punctual" in node["extensions"]:
                _punctual_light(header, node["extensions"]["KHR_lights_punctual"]["light"], world, lights)
            if "camera" in node:
                cameras.append(_camera(header, node["camera"], world))

    if missing_uv:
        shown = ", ".join(missing_uv[:4]) + (f" and {len(missing_uv) - 4} more" if len(missing_uv) > 4 else "")
        warnings.warn(f"{path}: textures read texture coordinates that their primitives lack (looked up at uv "
                      f"(0, 0)): {shown}", stacklevel=2)
    if not corners:
        raise SceneError(f"{path}: the glTF scene has no triangles")
    shading = np.concatenate(normals) if any(np.isfinite(n).any() for n in normals) else None
    return build_scene(np.concatenate(corners), np.concatenate(face_material),
                       Materials.from_rows(rows), cameras, source=path, normals=shading, lights=lights,
                       uvs={k: np.concatenate(v) for k, v in uvs.items()}, textures=textures,
                       tangents=np.concatenate(tangents) if any(np.isfinite(t).any() for t in tangents) else None)


def _punctual_light(header: dict, index: int, world: np.ndarray, lights: dict) -> None:
    """Append a KHR_lights_punctual light placed by a node (it shines down the node's -z)."""
    from .lights import DIRECTIONAL, POINT, SPOT
    light = header["extensions"]["KHR_lights_punctual"]["lights"][index]
    spot = light["spot"]
    lights["kind"].append({"point": POINT, "spot": SPOT, "directional": DIRECTIONAL}[light["type"]])
    lights["position"].append(world[:3, 3].copy())
    lights["direction"].append(-world[:3, 2])
    lights["intensity"].append(np.array(light["color"], float) * light["intensity"])
    lights["cos_inner"].append(np.cos(spot["innerConeAngle"]))
    lights["cos_outer"].append(np.cos(spot["outerConeAngle"]))
    lights["light_range"].append(light["range"] if "range" in light else np.inf)
    lights["names"].append(light["name"] if "name" in light else f"light{index}")


def _camera(header: dict, index: int, world: np.ndarray) -> Camera:
    """A perspective or orthographic camera node; glTF cameras look down their local -z, +y up."""
    camera = header["cameras"][index]
    name = camera["name"] if "name" in camera else f"camera{index}"
    if camera["type"] == "orthographic":
        ortho = camera["orthographic"]
        return Camera(position=world[:3, 3].copy(), forward=-world[:3, 2], up=world[:3, 1].copy(), fov_y=0.0,
                      aspect=ortho["xmag"] / ortho["ymag"], name=name, ortho_height=ortho["ymag"])
    perspective = camera["perspective"]
    return Camera(
        position=world[:3, 3].copy(),
        forward=-world[:3, 2],
        up=world[:3, 1].copy(),
        fov_y=float(np.degrees(perspective["yfov"])),
        aspect=perspective["aspectRatio"] if "aspectRatio" in perspective else None,
        name=name,
    )
