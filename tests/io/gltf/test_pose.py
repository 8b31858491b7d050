"""glTF meshes in their static pose: morph targets blended by the default weights (node, else
mesh), skins applied by linear blend skinning (the skinned node's own transform not used),
EXT_mesh_gpu_instancing's instances, and the files that get these wrong refused with the JSON path."""
from __future__ import annotations

import base64
import json
import math
import re
import warnings

import numpy as np
import pytest

import pathtracer
from pathtracer.core.errors import SceneError

TRIANGLE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
FLOAT, UBYTE, USHORT = 5126, 5121, 5123


class Doc:
    """A glTF document under construction: add() packs an array into the one buffer as an accessor."""

    def __init__(self) -> None:
        self.blob = b""
        self.doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [],
                    "meshes": [], "materials": [{"pbrMetallicRoughness": {"metallicFactor": 0.0}}],
                    "accessors": [], "bufferViews": []}

    def add(self, values, component=FLOAT, kind="VEC3", normalized=False) -> int:
        data = np.ascontiguousarray(values, dtype={FLOAT: np.float32, UBYTE: np.uint8, USHORT: np.uint16}[component])
        raw = data.tobytes()
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(raw)})
        self.blob += raw + b"\0" * (-len(raw) % 4)
        accessor = {"bufferView": len(self.doc["bufferViews"]) - 1, "componentType": component,
                    "count": len(data), "type": kind}
        if normalized:
            accessor["normalized"] = True
        self.doc["accessors"].append(accessor)
        return len(self.doc["accessors"]) - 1

    def triangle_mesh(self, attributes=None, targets=None, weights=None) -> int:
        primitive = {"attributes": {"POSITION": self.add(TRIANGLE), **(attributes or {})}, "material": 0}
        if targets:
            primitive["targets"] = targets
        mesh = {"primitives": [primitive]}
        if weights is not None:
            mesh["weights"] = weights
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def write(self, tmp_path, name="pose.gltf") -> str:
        self.doc["buffers"] = [{"byteLength": len(self.blob),
                                "uri": "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()}]
        path = tmp_path / name
        path.write_text(json.dumps(self.doc))
        return str(path)


def _corners(path) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = pathtracer.load_scene(path)
    return scene.corners()[0].astype(np.float64) + scene.center, scene


# --- Morph targets ---------------------------------------------------------------------------

def _morph_doc(mesh_weights, node_weights=None) -> Doc:
    d = Doc()
    up, right = d.add(np.tile([0, 0, 1], (3, 1))), d.add(np.tile([1, 0, 0], (3, 1)))
    d.triangle_mesh(targets=[{"POSITION": up}, {"POSITION": right}], weights=mesh_weights)
    d.doc["nodes"].append({"mesh": 0, **({"weights": node_weights} if node_weights is not None else {})})
    return d


@pytest.mark.parametrize("mesh_weights, node_weights, shift", [
    ([0.5, 0.25], None, (0.25, 0, 0.5)),     # the mesh's default weights
    ([0.5, 0.25], [1.0, -2.0], (-2, 0, 1)),  # the node's replace them
    (None, None, (0, 0, 0)),                 # no weights: the base shape
    ([0.0, 0.0], None, (0, 0, 0)),
])
def test_morph_targets_are_blended_by_the_default_weights(tmp_path, mesh_weights, node_weights, shift):
    corners, _ = _corners(_morph_doc(mesh_weights, node_weights).write(tmp_path))
    np.testing.assert_allclose(corners, TRIANGLE + np.array(shift), atol=1e-6)


def test_morph_normal_displacements_turn_the_shading_normals(tmp_path):
    """NORMAL (0, 0, 1) displaced by 0.5 x (2, 0, -2): the shading normal is (1, 0, 0)."""
    d = Doc()
    normal = d.add(np.tile([0, 0, 1], (3, 1)))
    d.triangle_mesh({"NORMAL": normal}, targets=[{"NORMAL": d.add(np.tile([2, 0, -2], (3, 1)))}], weights=[0.5])
    d.doc["nodes"].append({"mesh": 0})
    _, scene = _corners(d.write(tmp_path))
    np.testing.assert_allclose(scene.shading_normal.reshape(3, 3), np.tile([1.0, 0, 0], (3, 1)), atol=1e-6)


# --- Skins -----------------------------------------------------------------------------------

def _column_major(m: np.ndarray) -> np.ndarray:
    return m.T.reshape(16)


def _translation(x, y, z) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _skin_doc(joints, weights, joint_nodes, inverse_bind=None, mesh_node=None, normal=False) -> Doc:
    """The triangle skinned to len(joint_nodes) joints (nodes 1...), the mesh on node 0 (mesh_node:
    its other fields, e.g. a transform the skin must ignore); joints (3, 4), weights (3, 4) floats."""
    d = Doc()
    attributes = {"JOINTS_0": d.add(joints, UBYTE, "VEC4"), "WEIGHTS_0": d.add(weights, FLOAT, "VEC4")}
    if normal:
        attributes["NORMAL"] = d.add(np.tile(normal, (3, 1)))
    d.triangle_mesh(attributes)
    skin = {"joints": list(range(1, 1 + len(joint_nodes)))}
    if inverse_bind is not None:
        skin["inverseBindMatrices"] = d.add(np.array([_column_major(m) for m in inverse_bind]), FLOAT, "MAT4")
    d.doc["skins"] = [skin]
    d.doc["nodes"] = [{"mesh": 0, "skin": 0, **(mesh_node or {})}, *joint_nodes]
    d.doc["scenes"][0]["nodes"] = list(range(1 + len(joint_nodes)))
    return d


def test_each_vertex_follows_its_joints_and_the_skinned_node_transform_is_not_used(tmp_path):
    """Joint 0 at (0, 0, 5) with an identity inverse bind; joint 1 at (0, 3, 0) turned by 90 degrees
    about z, with inverse bind T(-1, 0, 0), so J1 = T(0, 3, 0) R T(-1, 0, 0): v0 = (0, 0, 0) on joint
    0, v1 = (1, 0, 0) on joint 1, v2 = (0, 1, 0) half each (weights 0.6 + 0.6, normalised). The
    mesh node's translation (100, 0, 0) is ignored, as the specification requires."""
    joints = [[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]]
    weights = [[1, 0, 0, 0], [1, 0, 0, 0], [0.6, 0.6, 0, 0]]
    s = math.sin(math.pi / 4)
    d = _skin_doc(joints, weights, [{"translation": [0, 0, 5]}, {"translation": [0, 3, 0], "rotation": [0, 0, s, s]}],
                  inverse_bind=[np.eye(4), _translation(-1, 0, 0)], mesh_node={"translation": [100, 0, 0]})
    corners, _ = _corners(d.write(tmp_path))
    # v1: T(-1,0,0) -> (0, 0, 0), R -> (0, 0, 0), + (0, 3, 0); v2: joint 0 (0, 1, 5), joint 1
    # T(-1,0,0) -> (-1, 1, 0), R (x, y) -> (-y, x): (-1, -1, 0), + (0, 3, 0) = (-1, 2, 0)
    expected = np.array([[0, 0, 5], [0, 3, 0], [-0.5, 1.5, 2.5]])
    np.testing.assert_allclose(corners, expected, atol=1e-6)


def test_a_joint_deep_in_the_hierarchy_outside_the_scene_is_placed_by_its_ancestors(tmp_path):
    """Joint node 1 (at (1, 0, 0)) is the child of node 2 (turned by 90 degrees about z, at (0, 0, 7)),
    and node 2 is in no scene: the joint's world is T(0, 0, 7) R T(1, 0, 0), v -> R v + (0, 1, 7)."""
    s = math.sin(math.pi / 4)
    d = _skin_doc([[0, 0, 0, 0]] * 3, [[1, 0, 0, 0]] * 3, [{"translation": [1, 0, 0]}])
    d.doc["nodes"].append({"translation": [0, 0, 7], "rotation": [0, 0, s, s], "children": [1]})
    d.doc["scenes"][0]["nodes"] = [0]
    corners, _ = _corners(d.write(tmp_path))
    turned = np.stack([-TRIANGLE[:, 1], TRIANGLE[:, 0], TRIANGLE[:, 2]], axis=1)
    np.testing.assert_allclose(corners, turned + np.array([0, 1, 7]), atol=1e-6)


def test_a_rotating_joint_turns_normals_and_a_mirroring_one_keeps_front_faces(tmp_path):
    """Rotation by 90 degrees about x takes the geometric normal (0, 0, 1) to (0, -1, 0) and the
    vertex normals (0, 0.6, 0.8) to (0, -0.8, 0.6); a joint scaled by (-1, 1, 1) mirrors the
    triangle, its winding is reversed (the front face stays on the mirrored +z side, as for a
    mirroring node) and the vertex normals (0.6, 0, 0.8) become (-0.6, 0, 0.8)."""
    s = math.sin(math.pi / 4)
    d = _skin_doc([[0, 0, 0, 0]] * 3, [[1, 0, 0, 0]] * 3, [{"rotation": [s, 0, 0, s]}], normal=[0, 0.6, 0.8])
    _, scene = _corners(d.write(tmp_path))
    np.testing.assert_allclose(scene.normal[0], [0, -1, 0], atol=1e-6)
    np.testing.assert_allclose(scene.shading_normal.reshape(3, 3), np.tile([0, -0.8, 0.6], (3, 1)), atol=1e-6)
    d = _skin_doc([[0, 0, 0, 0]] * 3, [[1, 0, 0, 0]] * 3, [{"scale": [-1, 1, 1]}], normal=[0.6, 0, 0.8])
    corners, scene = _corners(d.write(tmp_path, "mirror.gltf"))
    np.testing.assert_allclose(scene.normal[0], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(scene.shading_normal.reshape(3, 3), np.tile([-0.6, 0, 0.8], (3, 1)), atol=1e-6)
    assert sorted(map(tuple, np.round(corners, 6) + 0.0)) == sorted(map(tuple, TRIANGLE * [-1, 1, 1] + 0.0))


def test_a_skin_whose_joint_is_the_node_renders_as_the_rigid_instance(tmp_path):
    """One joint with the mesh node's own world transform and an identity inverse bind: the same
    triangles as the unskinned node (a rotation, a scale and a translation)."""
    transform = {"translation": [1, 2, 3], "rotation": [0, 0, math.sin(0.3), math.cos(0.3)], "scale": [2, 1, 0.5]}
    skinned = _skin_doc([[0, 0, 0, 0]] * 3, [[1, 0, 0, 0]] * 3, [transform])
    rigid = Doc()
    rigid.triangle_mesh()
    rigid.doc["nodes"].append({"mesh": 0, **transform})
    a, _ = _corners(skinned.write(tmp_path, "skinned.gltf"))
    b, _ = _corners(rigid.write(tmp_path, "rigid.gltf"))
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_zero_weights_follow_the_first_joint(tmp_path):
    d = _skin_doc([[1, 0, 0, 0]] * 3, [[0, 0, 0, 0]] * 3, [{"translation": [9, 0, 0]}, {"translation": [0, 4, 0]}])
    corners, _ = _corners(d.write(tmp_path))
    np.testing.assert_allclose(corners, TRIANGLE + np.array([0, 4, 0]), atol=1e-6)


# --- What is refused -------------------------------------------------------------------------

def _bad_joint(d):
    d.doc["accessors"][0]["normalized"] = True  # JOINTS_0 as normalized bytes


def _bad_joint_index(d):
    d.blob = bytes([7]) + d.blob[1:]  # joint 7 of a 1-joint skin


def _unpaired(d):
    del d.doc["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"]


def _few_matrices(d):
    d.doc["skins"][0]["joints"] = [1, 2]
    d.doc["nodes"].append({})


@pytest.mark.parametrize("mutate, fragment", [
    (_bad_joint, "accessor 0 is VEC4 normalized unsigned byte; JOINTS needs VEC4 unsigned byte or unsigned short (at meshes[0].primitives[0].attributes.JOINTS_0)"),
    (_bad_joint_index, "joint 7 is out of range for the 1 joints of skins[0] (at meshes[0].primitives[0].attributes"
                       ".JOINTS_0)"),
    (_unpaired, "JOINTS_0 without WEIGHTS_0 (at meshes[0].primitives[0].attributes)"),
    (_few_matrices, "has 1 matrices for 2 joints (at skins[0].inverseBindMatrices)"),
])
def test_bad_skins_are_refused_naming_the_json_path(tmp_path, mutate, fragment):
    d = _skin_doc([[0, 0, 0, 0]] * 3, [[1, 0, 0, 0]] * 3, [{}], inverse_bind=[np.eye(4)])
    mutate(d)
    d.doc["scenes"][0]["nodes"] = [i for i in range(len(d.doc["nodes"])) if i != 2 or len(d.doc["nodes"]) < 3]
    with pytest.raises(SceneError, match=r"pose\.gltf: .*" + re.escape(fragment)):
        _corners(d.write(tmp_path))


@pytest.mark.parametrize("mesh_weights, node_weights, fragment", [
    ([0.5], None, "1 weights for 2 morph targets (at meshes[0].weights)"),
    (None, [1, 2, 3], "3 weights for 2 morph targets (at nodes[0].weights)"),
])
def test_weights_must_match_the_morph_targets(tmp_path, mesh_weights, node_weights, fragment):
    with pytest.raises(SceneError, match=re.escape(fragment)):
        _corners(_morph_doc(mesh_weights, node_weights).write(tmp_path))


def test_morph_targets_of_another_count_than_position_are_refused(tmp_path):
    d = _morph_doc([1.0, 0.0])
    d.doc["accessors"][0]["count"] = 2
    with pytest.raises(SceneError, match=r"accessor 0 has 2 items, POSITION has 3 \(at meshes\[0\]\.primitives\[0\]"
                                         r"\.targets\[0\]\.POSITION\)"):
        _corners(d.write(tmp_path))


# --- EXT_mesh_gpu_instancing -----------------------------------------------------------------

def _instanced_doc(translations, rotations=None, scales=None, node=None) -> Doc:
    d = Doc()
    d.triangle_mesh()
    attributes = {"TRANSLATION": d.add(translations)}
    if rotations is not None:
        attributes["ROTATION"] = d.add(rotations, FLOAT, "VEC4")
    if scales is not None:
        attributes["SCALE"] = d.add(scales)
    d.doc["nodes"].append({"mesh": 0, **(node or {}), "extensions": {"EXT_mesh_gpu_instancing": {"attributes": attributes}}})
    d.doc["extensionsUsed"] = d.doc["extensionsRequired"] = ["EXT_mesh_gpu_instancing"]
    return d


def test_gpu_instancing_places_the_mesh_once_per_instance_after_the_node_transform(tmp_path):
    """Instances T(t_i) R(q_i) S(s_i) under the node's own translation (0, 0, 1): instance 1 turned by
    90 degrees about z and scaled by 2, the others translated only; the file requires the extension."""
    s = math.sin(math.pi / 4)
    d = _instanced_doc([[0, 0, 0], [5, 0, 0], [0, 5, 0]], rotations=[[0, 0, 0, 1], [0, 0, s, s], [0, 0, 0, 1]],
                       scales=[[1, 1, 1], [2, 2, 2], [1, 1, 1]], node={"translation": [0, 0, 1]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = pathtracer.load_scene(d.write(tmp_path))
    corners = scene.corners().astype(np.float64) + scene.center
    turned = np.stack([-TRIANGLE[:, 1], TRIANGLE[:, 0], TRIANGLE[:, 2]], axis=1) * 2
    expected = [TRIANGLE + [0, 0, 1], turned + [5, 0, 1], TRIANGLE + [0, 5, 1]]
    assert len(corners) == 3
    for got, want in zip(corners, expected):
        np.testing.assert_allclose(got, want, atol=1e-5)


def test_instance_attributes_of_different_counts_are_refused(tmp_path):
    d = _instanced_doc([[0, 0, 0], [5, 0, 0]], scales=[[1, 1, 1]])
    with pytest.raises(SceneError, match=re.escape("the instance attributes have different counts (1, 2) (at "
                                                   "nodes[0].extensions.EXT_mesh_gpu_instancing.attributes)")):
        _corners(d.write(tmp_path))


def test_instances_equal_separate_nodes_with_the_same_transforms(tmp_path):
    """Five instances (one scaled to 0 and left out, one mirrored) of a mesh with NORMAL, COLOR_0
    and a base colour texture's TEXCOORD_0 give the triangles, shading normals, colours and uv of
    five nodes with those TRS (the instances are placed all at once)."""
    rng = np.random.default_rng(5)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t, s = rng.normal(size=(5, 3)) * 3, rng.uniform(0.5, 2, size=(5, 3))
    s[1] = 0.0
    s[3, 0] = -1.5
    docs = []
    for instanced in (True, False):
        d = Doc()
        attributes = {"NORMAL": d.add(np.tile([0.6, 0, 0.8], (3, 1))),
                      "COLOR_0": d.add(np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 0.5]]), FLOAT, "VEC4"),
                      "TEXCOORD_0": d.add(np.array([[0, 0], [1, 0], [0, 1]]), FLOAT, "VEC2")}
        d.triangle_mesh(attributes)
        import base64 as b64
        import io
        from PIL import Image
        buf = io.BytesIO()
        Image.new("RGBA", (2, 2), (200, 100, 50, 255)).save(buf, "PNG")
        d.doc["textures"], d.doc["images"] = [{"source": 0}], [{"uri": "data:image/png;base64," + b64.b64encode(buf.getvalue()).decode()}]
        d.doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        if instanced:
            ext = {"TRANSLATION": d.add(t), "ROTATION": d.add(q, FLOAT, "VEC4"), "SCALE": d.add(s)}
            d.doc["nodes"] = [{"mesh": 0, "extensions": {"EXT_mesh_gpu_instancing": {"attributes": ext}}}]
            d.doc["extensionsUsed"] = ["EXT_mesh_gpu_instancing"]
        else:
            d.doc["nodes"] = [{"mesh": 0, "translation": list(t[i]), "rotation": list(q[i]), "scale": list(s[i])}
                              for i in range(5)]
            d.doc["scenes"][0]["nodes"] = list(range(5))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            docs.append(pathtracer.load_scene(d.write(tmp_path, f"i{instanced}.gltf")))
    a, b = docs
    assert a.n_triangles == b.n_triangles == 4
    np.testing.assert_allclose(a.corners() + a.center, b.corners() + b.center, atol=1e-5)
    np.testing.assert_allclose(a.normal, b.normal, atol=1e-6)
    np.testing.assert_allclose(a.shading_normal, b.shading_normal, atol=1e-6)
    np.testing.assert_array_equal(a.color, b.color)
    np.testing.assert_array_equal(a.uv[0], b.uv[0])
