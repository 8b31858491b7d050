"""The glTF scene walk: nodes to triangles (with their pose), cameras and punctual lights.
"""
from __future__ import annotations

import warnings

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.io.gltf.data import GltfData, _listed
from pathtracer.io.gltf.geometry import _finite_attribute
from pathtracer.io.gltf.pose import (
    _instance_matrices,
    _Instances,
    _Rigid,
    _Skinned,
    _world_matrices,
)
from pathtracer.io.gltf.schema import TARGET_ATTRIBUTES, invalid
from pathtracer.materials.registry import KIND_GLTF
from pathtracer.scene.camera import Camera
from pathtracer.scene.materials import TEXTURE_SLOTS, Materials
from pathtracer.scene.scene import CornerData, build_scene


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
    from pathtracer.scene.lights import DIRECTIONAL, POINT, SPOT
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
