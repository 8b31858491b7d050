"""glTF 2.0 (.gltf / .glb) reader: the only module that imports trimesh.

trimesh decodes buffers and accessors (data URIs, external .bin files,
compressed geometry extensions); everything whose precision or meaning
matters is read from the file's JSON here, because trimesh drops it or gets it
wrong:
- materials: trimesh keeps baseColorFactor as 8-bit colour and drops
  KHR_materials_emissive_strength;
- cameras: trimesh derives the horizontal field of view incorrectly, and keeps
  only one camera; here every perspective camera node is kept, with its
  vertical field of view ``yfov`` and its ``aspectRatio``;
- node transforms (matrix or TRS) are composed here, and a mirroring transform
  (negative determinant) reverses the winding, as the specification requires.
"""
from __future__ import annotations

import json
import os
import struct
import warnings

import numpy as np

from .errors import SceneError
from .gltf_data import GltfData
from .scene import ALPHA_BLEND, ALPHA_MASK, Camera, KIND_GLTF, KIND_GLTF_TRANSMISSION, TEXTURE_SLOTS, Materials, \
    build_scene

_GL_TRIANGLES, _GL_STRIP = 4, 5
# Primitive modes for which trimesh creates a geometry entry (points, lines, triangles, strips).
_TRIMESH_MODES = (0, 1, _GL_TRIANGLES, _GL_STRIP)


def read_header(path: str) -> dict:
    """The JSON of a .gltf file or of a .glb's first chunk."""
    with open(path, "rb") as handle:
        data = handle.read()
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise SceneError(f"{path}: truncated GLB file")
        length, chunk_type = struct.unpack_from("<I4s", data, 12)
        if chunk_type != b"JSON":
            raise SceneError(f"{path}: GLB file without a JSON chunk")
        text = data[20:20 + length]
    else:
        text = data
    try:
        return json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SceneError(f"{path}: not a valid glTF file ({exc})") from None


def _node_matrix(node: dict) -> np.ndarray:
    """Local 4x4 transform of a node (float64): its matrix, or T * R * S."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    t = np.array(node.get("translation", (0, 0, 0)), dtype=np.float64)
    x, y, z, w = np.array(node.get("rotation", (0, 0, 0, 1)), dtype=np.float64)
    s = np.array(node.get("scale", (1, 1, 1)), dtype=np.float64)
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * s[None, :]
    matrix[:3, 3] = t
    return matrix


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
    for index, material in enumerate(header.get("materials", [])):
        pbr = material.get("pbrMetallicRoughness", {})
        base = pbr.get("baseColorFactor", (1.0, 1.0, 1.0, 1.0))
        emissive = np.array(material.get("emissiveFactor", (0.0, 0.0, 0.0)), dtype=np.float64)
        extensions = material.get("extensions", {})
        strength = extensions.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
        ior = float(extensions.get("KHR_materials_ior", {}).get("ior", 1.5))
        transmission = float(extensions.get("KHR_materials_transmission", {}).get("transmissionFactor", 0.0))
        if "occlusionTexture" in material:
            ignored.add("occlusionTexture (ambient occlusion is not light transport)")
        for key in extensions:
            if key not in ("KHR_materials_emissive_strength", "KHR_materials_ior", "KHR_materials_transmission",
                           "KHR_materials_volume", "KHR_materials_specular"):
                ignored.add(key)
        specular = extensions.get("KHR_materials_specular", {})
        row = {
            "name": material.get("name", f"material{index}"),
            "kind": KIND_GLTF,
            "albedo": tuple(float(c) for c in base[:3]),
            "metallic": float(pbr.get("metallicFactor", 1.0)),
            "roughness": float(pbr.get("roughnessFactor", 1.0)),
            "ior": ior if ior >= 1.0 else 1.5,
            "spec_weight": float(specular.get("specularFactor", 1.0)),
            "spec_color": tuple(float(c) for c in specular.get("specularColorFactor", (1.0, 1.0, 1.0))),
            "emission": tuple(float(c) for c in emissive * float(strength)),
        }
        for slot, info, srgb in (("base_tex", pbr.get("baseColorTexture"), True),
                                 ("mr_tex", pbr.get("metallicRoughnessTexture"), False),
                                 ("emissive_tex", material.get("emissiveTexture"), True),
                                 ("normal_tex", material.get("normalTexture"), False)):
            if info is not None and "index" in info:
                row[slot] = _texture_ref(info, srgb)
        transmission_info = extensions.get("KHR_materials_transmission", {})
        for slot, info, srgb in (("transmission_tex", transmission_info.get("transmissionTexture"), False),
                                 ("specular_tex", specular.get("specularTexture"), False),
                                 ("specular_color_tex", specular.get("specularColorTexture"), True)):
            if info is not None and "index" in info:
                row[slot] = _texture_ref(info, srgb)
        row["normal_scale"] = float(material.get("normalTexture", {}).get("scale", 1.0))
        mode = material.get("alphaMode", "OPAQUE")
        if mode in ("MASK", "BLEND"):
            row["alpha"] = float(base[3]) if len(base) > 3 else 1.0
            row["alpha_mode"] = ALPHA_MASK if mode == "MASK" else ALPHA_BLEND
            row["alpha_cutoff"] = float(material.get("alphaCutoff", 0.5))
        if transmission > 0:
            volume = extensions.get("KHR_materials_volume", {})
            row.update(kind=KIND_GLTF_TRANSMISSION, transmission=min(transmission, 1.0),
                       thin=0.0 if float(volume.get("thicknessFactor", 0.0)) > 0 else 1.0)
            if "attenuationDistance" in volume or "attenuationColor" in volume:
                ignored.add("KHR_materials_volume attenuation")
        rows.append(row)
    if ignored:
        warnings.warn(f"glTF material features not rendered yet: {', '.join(sorted(ignored))}", stacklevel=3)
    return rows


def _texture_ref(info: dict, srgb: bool) -> tuple:
    """(glTF texture index, sRGB?, uv set, 2x3 transform) of a textureInfo, KHR_texture_transform
    applied as uv' = T(offset) R(rotation) S(scale) uv, the extension's matrix order."""
    transform = info.get("extensions", {}).get("KHR_texture_transform", {})
    ox, oy = transform.get("offset", (0.0, 0.0))
    sx, sy = transform.get("scale", (1.0, 1.0))
    r = float(transform.get("rotation", 0.0))
    c, s = np.cos(r), np.sin(r)
    matrix = (c * sx, s * sy, ox, -s * sx, c * sy, oy)
    return int(info["index"]), srgb, int(transform.get("texCoord", info.get("texCoord", 0))), matrix


def _resolve_textures(header: dict, data, rows: list, path: str) -> list:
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
                gl_textures = header.get("textures", [])
                if not 0 <= tex_index < len(gl_textures) or "source" not in gl_textures[tex_index]:
                    warnings.warn(f"{path}: texture {tex_index} has no image; ignored", stacklevel=3)
                    cache[key] = None
                else:
                    tex = gl_textures[tex_index]
                    sampler = header.get("samplers", [])[tex["sampler"]] if "sampler" in tex else {}
                    rgba = decode_image(data.image_bytes(tex["source"]), f"{path}: image {tex['source']}")
                    cache[key] = len(textures)
                    textures.append(Texture(rgba, sampler.get("wrapS", REPEAT), sampler.get("wrapT", REPEAT),
                                            name=f"texture{tex_index}", srgb=srgb))
            if cache[key] is None:
                row.pop(slot)
            else:
                row[slot] = (cache[key], uv_set, matrix)
    return textures


def _decode_geometry(path: str):
    """trimesh's decoded geometry: {name: {'vertices', 'faces', ...}} in file order."""
    from trimesh.exchange.gltf import load_glb, load_gltf
    from trimesh.resolvers import FilePathResolver

    resolver = FilePathResolver(os.path.abspath(path))
    with open(path, "rb") as handle:
        loader = load_glb if handle.read(4) == b"glTF" else load_gltf
        handle.seek(0)
        try:
            kwargs = loader(handle, resolver=resolver, skip_materials=True)
        except Exception as exc:  # trimesh raises many kinds for broken files
            raise SceneError(f"{path}: cannot decode glTF geometry ({type(exc).__name__}: {exc})") from None
    return kwargs.get("geometry", {})


def load_gltf(path: str):
    """A glTF 2.0 file as a Scene with its perspective cameras."""
    header = read_header(path)
    version = str(header.get("asset", {}).get("version", ""))
    if not version.startswith("2"):
        raise SceneError(f"{path}: glTF version {version or 'unknown'} is not supported (2.0 only)")
    geometry = _decode_geometry(path)

    # trimesh creates one geometry per primitive, meshes and primitives in file
    # order, skipping modes it does not read: pair them with the JSON here.
    names = iter(geometry.keys())
    primitives: dict = {}  # mesh index -> [(geometry dict, material index or None)]
    for mesh_index, mesh in enumerate(header.get("meshes", [])):
        for primitive in mesh.get("primitives", []):
            mode = primitive.get("mode", _GL_TRIANGLES)
            if mode not in _TRIMESH_MODES:
                continue
            name = next(names, None)
            if name is None:
                raise SceneError(f"{path}: glTF primitives and decoded geometry do not match")
            if mode in (_GL_TRIANGLES, _GL_STRIP):
                primitives.setdefault(mesh_index, []).append((geometry[name], primitive))

    rows = _material_rows(header)
    data = GltfData(path, header)
    textures = _resolve_textures(header, data, rows, path)
    uv_sets = sorted({r[slot][1] for r in rows for slot in TEXTURE_SLOTS
                      if slot in r})
    uvs = {k: [] for k in uv_sets}
    default_slot = None
    corners, face_material, cameras, normals, tangents = [], [], [], [], []
    lights = {"kind": [], "position": [], "direction": [], "intensity": [], "cos_inner": [],
              "cos_outer": [], "light_range": [], "names": []}
    nodes = header.get("nodes", [])
    scenes = header.get("scenes", [])
    if scenes:
        roots = scenes[header.get("scene", 0)].get("nodes", [])
    else:  # no scene: every node that is nobody's child is a root
        children = {c for node in nodes for c in node.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]

    stack = [(index, np.eye(4)) for index in reversed(roots)]  # depth-first, in file order
    visited = 0
    while stack:
        index, parent = stack.pop()
        visited += 1
        if visited > 10 * len(nodes) + 10:
            raise SceneError(f"{path}: the node hierarchy has a cycle")
        node = nodes[index]
        world = parent @ _node_matrix(node)
        for child in reversed(node.get("children", [])):
            stack.append((child, world))
        for geom, primitive in primitives.get(node.get("mesh", -1), []):
            material_index = primitive.get("material")
            vertices = np.asarray(geom["vertices"], dtype=np.float64)
            faces = np.asarray(geom["faces"], dtype=np.int64).reshape(-1, 3)
            if len(faces) == 0:
                continue
            placed = vertices @ world[:3, :3].T + world[:3, 3]
            if np.linalg.det(world[:3, :3]) < 0:
                faces = faces[:, ::-1]  # mirrored: keep counter-clockwise front faces
            corners.append(placed[faces])
            if "normal_tex" in (rows[material_index] if material_index is not None and 0 <= material_index < len(rows) else {}):
                accessor = primitive.get("attributes", {}).get("TANGENT")
                tan = data.accessor(accessor) if accessor is not None else None
                if tan is not None and len(tan) == len(vertices) and tan.shape[1] == 4:
                    linear = world[:3, :3]
                    xyz = tan[:, :3] @ linear.T
                    w = tan[:, 3:4] * np.sign(np.linalg.det(linear))  # a mirror flips handedness
                    tangents.append(np.concatenate([xyz, w], axis=1)[faces])
                else:
                    tangents.append(np.full((len(faces), 3, 4), np.nan))
            else:
                tangents.append(np.full((len(faces), 3, 4), np.nan))
            for k in uv_sets:
                accessor = primitive.get("attributes", {}).get(f"TEXCOORD_{k}")
                uv = data.accessor(accessor)[:, :2] if accessor is not None else None
                uvs[k].append(uv[faces] if uv is not None and len(uv) == len(vertices)
                              else np.full((len(faces), 3, 2), np.nan))
            vn = geom.get("vertex_normals")
            if vn is not None and len(vn) == len(vertices):
                # normals transform by the inverse transpose of the linear part
                placed_n = np.asarray(vn, dtype=np.float64) @ np.linalg.inv(world[:3, :3])
                normals.append(placed_n[faces])
            else:
                normals.append(np.full((len(faces), 3, 3), np.nan))
            if material_index is None or not 0 <= material_index < len(rows):
                if default_slot is None:  # the specification's default material
                    default_slot = len(rows)
                    rows.append({"name": "default", "kind": KIND_GLTF, "albedo": (1.0, 1.0, 1.0),
                                 "metallic": 1.0, "roughness": 1.0})
                material_index = default_slot
            face_material.append(np.full(len(faces), material_index, dtype=np.int32))
        light_ref = node.get("extensions", {}).get("KHR_lights_punctual", {}).get("light")
        if light_ref is not None:
            _punctual_light(header, light_ref, world, lights, path)
        if "camera" in node:
            camera = _camera(header, node["camera"], world, path)
            if camera is not None:
                cameras.append(camera)

    if not corners:
        raise SceneError(f"{path}: the glTF scene has no triangles")
    shading = np.concatenate(normals) if any(np.isfinite(n).any() for n in normals) else None
    return build_scene(np.concatenate(corners), np.concatenate(face_material),
                       Materials.from_rows(rows), cameras, source=path, normals=shading, lights=lights,
                       uvs={k: np.concatenate(v) for k, v in uvs.items()}, textures=textures,
                       tangents=np.concatenate(tangents) if any(np.isfinite(t).any() for t in tangents) else None)


def _punctual_light(header: dict, index: int, world: np.ndarray, lights: dict, path: str) -> None:
    """Append a KHR_lights_punctual light placed by a node (it shines down the node's -z)."""
    from .lights import DIRECTIONAL, POINT, SPOT
    table = header.get("extensions", {}).get("KHR_lights_punctual", {}).get("lights", [])
    if not 0 <= index < len(table):
        raise SceneError(f"{path}: a node refers to light {index}, which does not exist")
    light = table[index]
    kind = {"point": POINT, "spot": SPOT, "directional": DIRECTIONAL}.get(light.get("type"))
    if kind is None:
        warnings.warn(f"{path}: light {index} of unknown type {light.get('type')!r} skipped", stacklevel=3)
        return
    spot = light.get("spot", {})
    inner, outer = float(spot.get("innerConeAngle", 0.0)), float(spot.get("outerConeAngle", np.pi / 4))
    lights["kind"].append(kind)
    lights["position"].append(world[:3, 3].copy())
    lights["direction"].append(-world[:3, 2])
    lights["intensity"].append(np.array(light.get("color", (1.0, 1.0, 1.0)), float) * float(light.get("intensity", 1.0)))
    lights["cos_inner"].append(np.cos(inner))
    lights["cos_outer"].append(np.cos(outer))
    lights["light_range"].append(float(light["range"]) if light.get("range") else np.inf)
    lights["names"].append(light.get("name", f"light{index}"))


def _camera(header: dict, index: int, world: np.ndarray, path: str):
    """A perspective or orthographic camera node; glTF cameras look down their local -z, +y up."""
    cameras = header.get("cameras", [])
    if not 0 <= index < len(cameras):
        raise SceneError(f"{path}: a node refers to camera {index}, which does not exist")
    camera = cameras[index]
    if camera.get("type") == "orthographic":
        ortho = camera.get("orthographic", {})
        xmag, ymag = float(ortho.get("xmag", 1.0)), float(ortho.get("ymag", 1.0))
        if not (xmag > 0 and ymag > 0):
            raise SceneError(f"{path}: orthographic camera {index} has a non-positive xmag/ymag")
        return Camera(position=world[:3, 3].copy(), forward=-world[:3, 2], up=world[:3, 1].copy(), fov_y=0.0,
                      aspect=xmag / ymag, name=camera.get("name", f"camera{index}"), ortho_height=ymag)
    if camera.get("type") != "perspective":
        warnings.warn(f"{path}: {camera.get('type')} camera {index} skipped (unknown type)", stacklevel=3)
        return None
    perspective = camera.get("perspective", {})
    aspect = perspective.get("aspectRatio")
    return Camera(
        position=world[:3, 3].copy(),
        forward=-world[:3, 2],
        up=world[:3, 1].copy(),
        fov_y=float(np.degrees(perspective["yfov"])),
        aspect=float(aspect) if aspect else None,
        name=camera.get("name", f"camera{index}"),
    )
