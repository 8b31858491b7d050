"""glTF loading: emissive strength, cameras, transforms, the shared third-party scenes."""
import json
import math
import warnings

import numpy as np
import pytest

import pathtracer
from pathtracer.core.limits import InputLimits
from pathtracer.io.gltf.data import split_glb

from tests.conftest import CORNELL_GLTF, CORNELL_OBJ, shared_scene


def _json_of(path) -> dict:
    """The JSON of a .gltf file, or of a .glb's JSON chunk, as written (what the tests compare
    the loaded scene with)."""
    with open(path, "rb") as handle:
        data = handle.read()
    return json.loads(split_glb(data, str(path))[0] if data[:4] == b"glTF" else data)


def _load_quiet(path):
    """A shared scene with its 'not rendered yet' warnings silenced: (JSON header, Scene)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _json_of(path), pathtracer.load_scene(path)


def test_emissive_strength_multiplies_emissive_factor():
    header, scene = _load_quiet(shared_scene("EmissiveStrengthTest/EmissiveStrengthTest.glb"))
    checked = 0
    for material in header["materials"]:
        strength = material.get("extensions", {}).get("KHR_materials_emissive_strength", {}).get(
            "emissiveStrength", 1.0)
        expected = np.float32(np.array(material.get("emissiveFactor", [0, 0, 0])) * strength)
        row = scene.materials.names.index(material["name"])
        np.testing.assert_array_equal(scene.materials.emission[row], expected)
        checked += strength != 1.0
    assert checked == 4  # strengths 2, 4, 8, 16


def test_perspective_camera_keeps_vertical_fov_and_aspect():
    header, scene = _load_quiet(shared_scene("TransmissionTest/TransmissionTest.glb"))
    persp = header["cameras"][0]["perspective"]
    assert len(scene.cameras) == 1
    assert scene.cameras[0].fov_y == pytest.approx(math.degrees(persp["yfov"]))
    assert scene.cameras[0].aspect == pytest.approx(persp["aspectRatio"])


def test_camera_nodes_perspective_and_orthographic():
    """Cameras in node order, with their node transforms; the orthographic one keeps ymag, and
    renders parallel rays (every pixel of a plane facing it at the same depth)."""
    path = shared_scene("Cameras/glTF/Cameras.gltf")
    header, scene = _load_quiet(path)
    assert len(scene.cameras) == 2
    for camera, node in zip(scene.cameras, [n for n in header["nodes"] if "camera" in n]):
        np.testing.assert_allclose(camera.position, node["translation"])
        gl = header["cameras"][node["camera"]]
        if gl["type"] == "orthographic":
            assert camera.ortho_height == pytest.approx(gl["orthographic"]["ymag"])
        else:
            assert camera.ortho_height is None
            assert camera.fov_y == pytest.approx(math.degrees(gl["perspective"]["yfov"]))
    ortho = next(c for c in scene.cameras if c.ortho_height is not None)
    from pathtracer.scene.camera import RayGenerator
    rays = RayGenerator(ortho, 8, 8, scene.center)
    origins, directions = rays.generate(np.arange(64), np.full(64, 0.5, np.float32), np.full(64, 0.5, np.float32))
    assert np.allclose(directions, directions[:, :1]) and np.ptp(origins[0]) == pytest.approx(2 * ortho.ortho_height * 7 / 8, rel=1e-5)


def test_cornell_gltf_matches_obj():
    """The bundled glTF Cornell box has the OBJ's triangles, albedos and (emissive-strength) light."""
    obj, gltf = pathtracer.load_scene(CORNELL_OBJ), pathtracer.load_scene(CORNELL_GLTF)
    assert obj.n_triangles == gltf.n_triangles
    np.testing.assert_allclose(obj.bbox_min, gltf.bbox_min, atol=1e-4)
    for name in obj.materials.names:
        i, j = obj.materials.names.index(name), gltf.materials.names.index(name)
        np.testing.assert_allclose(obj.materials.albedo[i], gltf.materials.albedo[j], rtol=1e-6)
        np.testing.assert_allclose(obj.materials.emission[i], gltf.materials.emission[j], rtol=1e-6)
    assert gltf.cameras[0].fov_y == pytest.approx(2 * math.degrees(math.atan(12.5 / 35)))


def _gltf_with_nodes(tmp_path, nodes, scene_nodes):
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    import base64
    data = base64.b64encode(positions.tobytes()).decode()
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": scene_nodes}], "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
        "materials": [{"emissiveFactor": [1, 1, 1]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "buffers": [{"byteLength": 36, "uri": "data:application/octet-stream;base64," + data}],
    }
    path = tmp_path / "t.gltf"
    path.write_text(json.dumps(doc))
    return str(path)


def test_instancing_hierarchy_and_mirroring(tmp_path):
    """One mesh used by two nodes (one under a translated parent, one mirrored): two triangles,
    both facing +z, as the specification requires of mirrored instances."""
    nodes = [{"mesh": 0}, {"translation": [5, 0, 0], "children": [2]},
             {"mesh": 0, "scale": [-1, 1, 1]}]
    scene = pathtracer.load_scene(_gltf_with_nodes(tmp_path, nodes, [0, 1]))
    assert scene.n_triangles == 2
    corners = scene.corners().astype(np.float64) + scene.center
    assert sorted(corners[:, :, 0].min(axis=1)) == pytest.approx([0, 4])
    np.testing.assert_allclose(scene.normal[:, 2], [1, 1])


SHARED = ["AttenuationTest/AttenuationTest.glb", "Box/Box.glb", "BoxTextured/BoxTextured.glb",
          "Cameras/glTF/Cameras.gltf", "EmissiveStrengthTest/EmissiveStrengthTest.glb",
          "LightsPunctualLamp/glTF/LightsPunctualLamp.gltf", "SpecularTest/SpecularTest.glb",
          "TransmissionRoughnessTest/TransmissionRoughnessTest.glb", "TransmissionTest/TransmissionTest.glb",
          "MetalRoughSpheresNoTextures/MetalRoughSpheresNoTextures.glb"]


@pytest.mark.parametrize("relative", SHARED)
def test_shared_scenes_load_and_render_finite(relative):
    path = shared_scene(relative)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = pathtracer.load_scene(path)
    assert scene.n_triangles > 0
    result = pathtracer.render(scene, 24, 16, spp=2, max_depth=3, background=(0.5, 0.5, 0.5))
    assert np.all(np.isfinite(result.image)) and np.all(result.image >= 0)
    assert result.image.max() > 0


def test_khr_materials_specular_factors():
    header, scene = _load_quiet(shared_scene("SpecularTest/SpecularTest.glb"))
    checked = 0
    for material in header["materials"]:
        spec = material.get("extensions", {}).get("KHR_materials_specular")
        if spec is None:
            continue
        row = scene.materials.names.index(material["name"])
        assert scene.materials.spec_weight[row] == np.float32(spec.get("specularFactor", 1.0))
        np.testing.assert_array_equal(scene.materials.spec_color[row],
                                      np.float32(spec.get("specularColorFactor", [1, 1, 1])))
        checked += 1
    assert checked >= 10


# --- Bad input: one SceneError naming the JSON path, never another exception -----------------

_TRIANGLE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
_INDICES = np.array([0, 1, 2], np.uint16)


def _data_uri(blob: bytes) -> str:
    import base64
    return "data:application/octet-stream;base64," + base64.b64encode(blob).decode()


def _triangle_doc(indices=_INDICES) -> dict:
    """A valid glTF: one emissive triangle (POSITION, uint16 indices) on one node, every other
    top-level array present so that mutations can refer into it."""
    blob = _TRIANGLE.tobytes() + np.asarray(indices, np.uint16).tobytes() + b"\0\0"
    return {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
        "materials": [{"emissiveFactor": [1, 1, 1]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
        "buffers": [{"byteLength": 44, "uri": _data_uri(blob)}],
    }


def _write(tmp_path, doc, name="t.gltf") -> str:
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(path)


def _set(where: str, value):
    """A mutation: the JSON path `where` (dots and [i]) set to `value`; value DELETE removes it."""
    import re
    keys = [int(k[1:-1]) if k.startswith("[") else k for k in re.findall(r"\[\d+\]|[^.\[\]]+", where)]

    def mutate(doc):
        parent = doc
        for key in keys[:-1]:
            parent = parent.setdefault(key, {}) if isinstance(parent, dict) else parent[key]
        if value is DELETE:
            del parent[keys[-1]]
        elif isinstance(parent, list) and keys[-1] == len(parent):
            parent.append(value)
        else:
            parent[keys[-1]] = value
        return doc
    return mutate


DELETE = object()


def _attribute_doc(semantic: str, values: np.ndarray, doc: dict) -> dict:
    """`doc` (the triangle) with a float attribute `semantic` of `values` (3 rows) as accessor 2,
    read by the loader: TEXCOORD_0 by an emissive texture, TANGENT by a normal texture."""
    blob = _TRIANGLE.tobytes() + _INDICES.tobytes() + b"\0\0" + values.astype(np.float32).tobytes()
    doc["buffers"][0] = {"byteLength": len(blob), "uri": _data_uri(blob)}
    doc["bufferViews"].append({"buffer": 0, "byteOffset": 44, "byteLength": len(blob) - 44})
    doc["accessors"].append({"bufferView": 2, "componentType": 5126, "count": 3,
                             "type": {2: "VEC2", 3: "VEC3", 4: "VEC4"}[values.shape[1]]})
    doc["meshes"][0]["primitives"][0]["attributes"][semantic] = 2
    doc["textures"], doc["images"] = [{"source": 0}], [{"uri": _png_uri()}]
    doc["materials"][0]["emissiveTexture" if semantic.startswith("TEXCOORD") else "normalTexture"] = {"index": 0}
    if semantic == "TANGENT":
        doc["accessors"].append({"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC2"})
        doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 3
    return doc
_TEXTURED = {"emissiveTexture": {"index": 0}}
_PERSPECTIVE = {"type": "perspective", "perspective": {"yfov": 0.7}}
_LIGHTS = "extensions.KHR_lights_punctual.lights"
_SPARSE = {"count": 1, "indices": {"bufferView": 1, "componentType": 5123}, "values": {"bufferView": 0}}

MALFORMED = [  # (id, mutation of _triangle_doc, fragment of the message)
    # top level and asset
    ("top-array", lambda d: [], "expected an object, got an array of 0 items (at the top level)"),
    ("top-string", lambda d: '"glTF"', "expected an object, got the string 'glTF' (at the top level)"),
    ("top-null", lambda d: "null", "expected an object, got null (at the top level)"),
    ("asset-string", _set("asset", "2.0"), "expected an object, got the string '2.0' (at asset)"),
    ("asset-missing", _set("asset", DELETE), "'asset' is missing (at the top level)"),
    ("version-1", _set("asset.version", "1.0"), "not supported (2.0 only) (at asset.version)"),
    ("version-number", _set("asset.version", 2), "expected a string, got the number 2 (at asset.version)"),
    # scenes and nodes
    ("scene-range", _set("scene", 1), "scene 1 does not exist (the file has only 1) (at scene)"),
    ("scene-node-range", _set("scenes[0].nodes", [3]),
     "node 3 does not exist (the file has only 1) (at scenes[0].nodes[0])"),
    ("scene-node-repeated", _set("scenes[0].nodes", [0, 0]),
     "an item is repeated (the items must be unique) (at scenes[0].nodes)"),
    ("node-not-object", _set("nodes[0]", [0]), "expected an object, got an array of 1 items (at nodes[0])"),
    ("child-range", _set("nodes[0].children", [7]), "node 7 does not exist (the file has only 1) (at nodes[0].children[0])"),
    ("child-of-itself", _set("nodes[0].children", [0]),
     "node 0 is already a child of itself (the nodes must form trees) (at nodes[0].children)"),
    ("cycle", lambda d: d["nodes"].extend([{"children": [2]}, {"children": [1]}]) or d, "has a cycle"),
    ("two-parents", lambda d: d["nodes"].extend([{"children": [0]}, {"children": [0]}]) or d,
     "node 0 is already a child of node 1 (the nodes must form trees) (at nodes[2].children)"),
    ("scene-lists-a-child", lambda d: d["nodes"].append({"children": [0]}) or d,
     "node 0 is a child of node 1, not a root (at scenes[0].nodes)"),
    ("mesh-range", _set("nodes[0].mesh", 1), "mesh 1 does not exist (the file has only 1) (at nodes[0].mesh)"),
    ("camera-range", _set("nodes[0].camera", 0), "camera 0 does not exist (the file has none) (at nodes[0].camera)"),
    ("light-range", _set("nodes[0].extensions", {"KHR_lights_punctual": {"light": 2}}),
     "light 2 does not exist (the file has none) (at nodes[0].extensions.KHR_lights_punctual.light)"),
    ("matrix-15", _set("nodes[0].matrix", [1.0] * 15), "expected an array of 16 items, got 15 (at nodes[0].matrix)"),
    ("translation-2", _set("nodes[0].translation", [1, 2]), "expected an array of 3 items, got 2 (at nodes[0].translation)"),
    ("rotation-string", _set("nodes[0].rotation", [0, 0, "0", 1]),
     "expected a number, got the string '0' (at nodes[0].rotation[2])"),
    ("scale-string", _set("nodes[0].scale", [1, "1", 1]), "expected a number, got the string '1' (at nodes[0].scale[1])"),
    ("node-name-number", _set("nodes[0].name", 3), "expected a string, got the number 3 (at nodes[0].name)"),
    # meshes and primitives
    ("primitives-missing", _set("meshes[0].primitives", DELETE), "'primitives' is missing (at meshes[0])"),
    ("attributes-array", _set("meshes[0].primitives[0].attributes", [0]), "(at meshes[0].primitives[0].attributes)"),
    ("no-position", _set("meshes[0].primitives[0].attributes", {"COLOR_0": 0}),
     "POSITION attribute is missing (at meshes[0].primitives[0].attributes)"),
    ("attribute-range", _set("meshes[0].primitives[0].attributes.NORMAL", 5),
     "accessor 5 does not exist (the file has only 2) (at meshes[0].primitives[0].attributes.NORMAL)"),
    ("indices-range", _set("meshes[0].primitives[0].indices", 2), "(at meshes[0].primitives[0].indices)"),
    ("material-range", _set("meshes[0].primitives[0].material", 1),
     "material 1 does not exist (the file has only 1) (at meshes[0].primitives[0].material)"),
    ("mode-7", _set("meshes[0].primitives[0].mode", 7), "(at meshes[0].primitives[0].mode)"),
    ("uv-scalar", _set("meshes[0].primitives[0].attributes.TEXCOORD_0", 1),
     "accessor 1 is SCALAR unsigned short; TEXCOORD needs VEC2 float or normalized unsigned byte or normalized "
     "unsigned short (at meshes[0].primitives[0].attributes.TEXCOORD_0)"),
    ("uv-count", lambda d: _set("meshes[0].primitives[0].attributes.TEXCOORD_0", 2)(
        _set("accessors[2]", {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC2"})(d)),
     "accessor 2 has 4 items, POSITION has 3 (at meshes[0].primitives[0].attributes.TEXCOORD_0)"),
    ("tangent-vec3", lambda d: _set("meshes[0].primitives[0].attributes.TANGENT", 0)(d),
     "TANGENT needs VEC4 float (at meshes[0].primitives[0].attributes.TANGENT)"),
    ("normal-bytes", lambda d: _set("meshes[0].primitives[0].attributes.NORMAL", 2)(
        _set("accessors[2]", {"bufferView": 0, "componentType": 5121, "count": 3, "type": "VEC3"})(d)),
     "NORMAL needs VEC3 float (at meshes[0].primitives[0].attributes.NORMAL)"),
    ("indices-normalized", _set("accessors[1].normalized", True), "indices needs SCALAR unsigned byte"),
    ("indices-not-triangles", _set("accessors[1].count", 2),
     "2 vertices do not make whole triangles (not a multiple of 3) (at meshes[0].primitives[0].indices)"),
    # accessors, sparse accessors, buffer views, buffers
    ("count-negative", _set("accessors[0].count", -5), "-5 is out of range: it must be >= 1 (at accessors[0].count)"),
    ("count-true", _set("accessors[0].count", True), "expected an integer, got the boolean true (at accessors[0].count)"),
    ("count-past-view", _set("accessors[0].count", 30), "bufferViews[0] has 36 (at accessors[0])"),
    ("component-type", _set("accessors[0].componentType", 5124), "(at accessors[0].componentType)"),
    ("accessor-type", _set("accessors[0].type", "VEC5"), "'VEC5' is not one of SCALAR"),
    ("accessor-offset-negative", _set("accessors[0].byteOffset", -4), "(at accessors[0].byteOffset)"),
    ("accessor-offset-past-view", _set("accessors[0].byteOffset", 4),
     "need 40 bytes; bufferViews[0] has 36 (at accessors[0])"),
    ("normalized-string", _set("accessors[0].normalized", "yes"),
     "expected true or false, got the string 'yes' (at accessors[0].normalized)"),
    ("view-range", _set("accessors[0].bufferView", 2),
     "bufferView 2 does not exist (the file has only 2) (at accessors[0].bufferView)"),
    ("sparse-count-0", _set("accessors[0].sparse", {**_SPARSE, "count": 0}), "(at accessors[0].sparse.count)"),
    ("sparse-index-type", _set("accessors[0].sparse", {**_SPARSE, "indices": {"bufferView": 1, "componentType": 5126}}),
     "(at accessors[0].sparse.indices.componentType)"),
    ("sparse-values-missing", _set("accessors[0].sparse", {k: v for k, v in _SPARSE.items() if k != "values"}),
     "'values' is missing (at accessors[0].sparse)"),
    ("sparse-past-view", _set("accessors[0].sparse", {**_SPARSE, "count": 3, "indices": {"bufferView": 1, "componentType": 5125}}),
     "bufferViews[1] has 6 (at accessors[0].sparse.indices)"),
    ("sparse-index-range", lambda d: _set("accessors[0].sparse", {**_SPARSE, "count": 3})(_triangle_doc([0, 1, 999])),
     "sparse index 999 is out of range for an accessor of 3 elements (at accessors[0].sparse.indices)"),
    ("sparse-view-range", _set("accessors[0].sparse", {**_SPARSE, "values": {"bufferView": 9}}),
     "(at accessors[0].sparse.values.bufferView)"),
    ("buffer-range", _set("bufferViews[0].buffer", 1),
     "buffer 1 does not exist (the file has only 1) (at bufferViews[0].buffer)"),
    ("view-past-buffer", _set("bufferViews[1].byteLength", 40),
     "past the end of buffers[0] (byteLength 44) (at bufferViews[1])"),
    ("view-length-0", _set("bufferViews[0].byteLength", 0), "(at bufferViews[0].byteLength)"),
    ("stride-2", _set("bufferViews[0].byteStride", 2), "(at bufferViews[0].byteStride)"),
    ("stride-below-element", _set("bufferViews[0].byteStride", 8),
     "elements of 12 bytes do not fit the byteStride 8 of bufferViews[0] (at accessors[0])"),
    ("buffer-longer-than-data", _set("buffers[0].byteLength", 4400), "holds 44 bytes (at buffers[0])"),
    ("buffer-no-uri", _set("buffers[0].uri", DELETE), "the buffer has no uri (at buffers[0])"),
    ("buffer-bad-base64", _set("buffers[0].uri", "data:application/octet-stream;base64,A"), "malformed base64 data: URI"),
    ("buffer-uri-number", _set("buffers[0].uri", 7), "expected a string, got the number 7 (at buffers[0].uri)"),
    # materials, texture infos, textures, images, samplers
    ("materials-object", _set("materials", {}), "expected an array, got an object (at materials)"),
    ("metallic-null", _set("materials[0].pbrMetallicRoughness.metallicFactor", None),
     "expected a number, got null (at materials[0].pbrMetallicRoughness.metallicFactor)"),
    ("roughness-true", _set("materials[0].pbrMetallicRoughness.roughnessFactor", True), "got the boolean true"),
    ("base-colour-2", _set("materials[0].pbrMetallicRoughness.baseColorFactor", [1, 1]),
     "expected an array of 4 items, got 2 (at materials[0].pbrMetallicRoughness.baseColorFactor)"),
    ("base-colour-nan", _set("materials[0].pbrMetallicRoughness.baseColorFactor", [float("nan"), 1, 1, 1]),
     "not finite (NaN, Infinity and 1e999 are not valid glTF numbers) (at materials[0].pbrMetallicRoughness.baseColorFactor[0])"),
    ("emissive-1e999", lambda d: json.dumps(d).replace('"emissiveFactor": [1, 1, 1]', '"emissiveFactor": [1e999, 1, 1]'),
     "the number inf is not finite (NaN, Infinity and 1e999 are not valid glTF numbers) (at materials[0].emissiveFactor[0])"),
    ("emissive-4", _set("materials[0].emissiveFactor", [1, 1, 1, 1]), "(at materials[0].emissiveFactor)"),
    ("strength-string", _set("materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength", "2"),
     "expected a number, got the string '2' (at materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength)"),
    ("strength-negative", _set("materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength", -1),
     "must be >= 0 (at materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength)"),
    ("ior-below-1", _set("materials[0].extensions.KHR_materials_ior.ior", 0.5),
     "it must be >= 1 or exactly 0 (at materials[0].extensions.KHR_materials_ior.ior)"),
    ("specular-colour-negative", _set("materials[0].extensions.KHR_materials_specular.specularColorFactor", [1, -1, 1]),
     "(at materials[0].extensions.KHR_materials_specular.specularColorFactor[1])"),
    ("thickness-negative", _set("materials[0].extensions.KHR_materials_volume.thicknessFactor", -1),
     "(at materials[0].extensions.KHR_materials_volume.thicknessFactor)"),
    ("attenuation-distance-0", _set("materials[0].extensions.KHR_materials_volume.attenuationDistance", 0),
     "must be > 0 (at materials[0].extensions.KHR_materials_volume.attenuationDistance)"),
    ("alpha-mode", _set("materials[0].alphaMode", "CUTOUT"),
     "'CUTOUT' is not one of OPAQUE, MASK, BLEND (at materials[0].alphaMode)"),
    ("alpha-cutoff-negative", _set("materials[0].alphaCutoff", -0.5), "(at materials[0].alphaCutoff)"),
    ("texture-range", _set("materials[0].emissiveTexture", {"index": 3}),
     "texture 3 does not exist (the file has none) (at materials[0].emissiveTexture.index)"),
    ("texture-index-string", _set("materials[0].emissiveTexture", {"index": "0"}),
     "expected an integer, got the string '0' (at materials[0].emissiveTexture.index)"),
    ("texture-index-missing", _set("materials[0].normalTexture", {"scale": 1}),
     "'index' is missing (at materials[0].normalTexture)"),
    ("tex-coord-negative", _set("materials[0].emissiveTexture", {"index": 0, "texCoord": -1}),
     "(at materials[0].emissiveTexture.texCoord)"),
    ("texture-transform-offset-3", lambda d: _set("textures", [{}])(_set(
        "materials[0].emissiveTexture", {"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0, 0, 0]}}})(d)),
     "expected an array of 2 items, got 3 (at materials[0].emissiveTexture.extensions.KHR_texture_transform.offset)"),
    ("sampler-range", lambda d: _set("textures", [{"sampler": 1, "source": 0}])(_set("images", [{"uri": "a.png"}])(d)),
     "sampler 1 does not exist (the file has none) (at textures[0].sampler)"),
    ("image-range", _set("textures", [{"source": 2}]), "image 2 does not exist (the file has none) (at textures[0].source)"),
    ("image-empty", _set("images", [{}]), "exactly one of uri and bufferView must be given (at images[0])"),
    ("image-view-range", _set("images", [{"bufferView": 4, "mimeType": "image/png"}]), "(at images[0].bufferView)"),
    ("image-undecodable", lambda d: _set("textures", [{"source": 0}])(_set("materials[0]", {**_TEXTURED})(
        _set("images", [{"bufferView": 0, "mimeType": "image/png"}])(d))), "cannot decode image"),
    ("wrap-mode", _set("samplers", [{"wrapS": 1}]), "1 is not one of 33071, 33648, 10497 (at samplers[0].wrapS)"),
    # cameras
    ("camera-without-yfov", _set("cameras", [{"type": "perspective", "perspective": {"znear": 0.1}}]),
     "'yfov' is missing (at cameras[0].perspective)"),
    ("camera-yfov-0", _set("cameras", [{"type": "perspective", "perspective": {"yfov": 0}}]),
     "(at cameras[0].perspective.yfov)"),
    ("camera-aspect-negative", _set("cameras", [{"type": "perspective", "perspective": {"yfov": 0.5, "aspectRatio": -1}}]),
     "(at cameras[0].perspective.aspectRatio)"),
    ("camera-type", _set("cameras", [{"type": "fisheye"}]), "(at cameras[0].type)"),
    ("camera-object-missing", _set("cameras", [{"type": "orthographic"}]),
     "type 'orthographic' needs the field 'orthographic' (at cameras[0])"),
    ("ymag-string", _set("cameras", [{"type": "orthographic", "orthographic": {"xmag": 1, "ymag": "1"}}]),
     "expected a number, got the string '1' (at cameras[0].orthographic.ymag)"),
    ("xmag-0", _set("cameras", [{"type": "orthographic", "orthographic": {"xmag": 0, "ymag": 1}}]),
     "(at cameras[0].orthographic.xmag)"),
    # KHR_lights_punctual
    ("lights-object", _set(_LIGHTS, {}), "expected an array, got an object (at extensions.KHR_lights_punctual.lights)"),
    ("light-type", _set(_LIGHTS, [{"type": "area"}]), "(at extensions.KHR_lights_punctual.lights[0].type)"),
    ("light-intensity-string", _set(_LIGHTS, [{"type": "point", "intensity": "5"}]),
     "expected a number, got the string '5' (at extensions.KHR_lights_punctual.lights[0].intensity)"),
    ("light-intensity-negative", _set(_LIGHTS, [{"type": "point", "intensity": -1}]),
     "must be >= 0 (at extensions.KHR_lights_punctual.lights[0].intensity)"),
    ("light-intensity-nan", _set(_LIGHTS, [{"type": "point", "intensity": float("nan")}]),
     "(at extensions.KHR_lights_punctual.lights[0].intensity)"),
    ("light-colour-2", _set(_LIGHTS, [{"type": "point", "color": [1, 1]}]),
     "(at extensions.KHR_lights_punctual.lights[0].color)"),
    ("light-range-0", _set(_LIGHTS, [{"type": "point", "range": 0}]), "(at extensions.KHR_lights_punctual.lights[0].range)"),
    ("spot-cone-order", _set(_LIGHTS, [{"type": "spot", "spot": {"innerConeAngle": 0.6, "outerConeAngle": 0.5}}]),
     "innerConeAngle 0.6 is greater than outerConeAngle 0.5 (at extensions.KHR_lights_punctual.lights[0].spot)"),
    ("spot-cone-wide", _set(_LIGHTS, [{"type": "spot", "spot": {"outerConeAngle": 2}}]),
     "(at extensions.KHR_lights_punctual.lights[0].spot.outerConeAngle)"),
    # numbers the renderer stores as float32 (the Number rule), and > 0 in float32 where the spec says > 0
    ("strength-1e39", _set("materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength", 1e39),
     "1e+39 does not fit in float32 (|value| <= 3.4028235e+38) "
     "(at materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength)"),
    ("ior-1e39", _set("materials[0].extensions.KHR_materials_ior.ior", 1e39),
     "does not fit in float32 (|value| <= 3.4028235e+38) (at materials[0].extensions.KHR_materials_ior.ior)"),
    ("normal-scale-minus-1e39", _set("materials[0].normalTexture", {"index": 0, "scale": -1e39}),
     "(at materials[0].normalTexture.scale)"),
    ("transform-scale-1e39", lambda d: _set("textures", [{}])(_set("materials[0].emissiveTexture", {
        "index": 0, "extensions": {"KHR_texture_transform": {"scale": [1, 1e39]}}})(d)),
     "does not fit in float32 (|value| <= 3.4028235e+38) "
     "(at materials[0].emissiveTexture.extensions.KHR_texture_transform.scale[1])"),
    ("light-intensity-1e39", _set(_LIGHTS, [{"type": "point", "intensity": 1e39}]),
     "does not fit in float32 (|value| <= 3.4028235e+38) (at extensions.KHR_lights_punctual.lights[0].intensity)"),
    ("light-range-1e-300", _set(_LIGHTS, [{"type": "point", "range": 1e-300}]),
     "1e-300 is 0 in float32: it must be > 0 in float32 too (at extensions.KHR_lights_punctual.lights[0].range)"),
    ("ymag-1e-50", _set("cameras", [{"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1e-50}}]),
     "is 0 in float32: it must be > 0 in float32 too (at cameras[0].orthographic.ymag)"),
    ("yfov-1e-46", _set("cameras", [{"type": "perspective", "perspective": {"yfov": 1e-46}}]),
     "(at cameras[0].perspective.yfov)"),
    ("attenuation-distance-1e-60", _set("materials[0].extensions.KHR_materials_volume.attenuationDistance", 1e-60),
     "in float32 too (at materials[0].extensions.KHR_materials_volume.attenuationDistance)"),
    ("translation-1e39", _set("nodes[0].translation", [0, 1e39, 0]), "(at nodes[0].translation[1])"),
    # extensions the file requires and the loader does not implement
    ("requires-basisu", _set("extensionsRequired", ["KHR_texture_basisu"]),
     "the file requires the extension 'KHR_texture_basisu', which this loader does not implement (at extensionsRequired)"),
    ("requires-two", _set("extensionsRequired", ["KHR_texture_transform", "EXT_lights_image_based", "KHR_texture_basisu"]),
     "requires the extensions 'EXT_lights_image_based', 'KHR_texture_basisu', which this loader does not implement"),
    ("extensions-used-string", _set("extensionsUsed", "KHR_lights_punctual"), "(at extensionsUsed)"),
    # accessor sizes (with the default 4 GiB limit on file bytes)
    ("zero-filled-accessor-huge", _set("accessors[2]", {"componentType": 5126, "count": 400_000_000, "type": "VEC3"}),
     "400,000,000 elements of 12 bytes decode to 4,800,000,000 bytes, more than the limit of 4,294,967,296 "
     "(--max-file-bytes) (at accessors[2])"),
    ("sparse-accessor-huge", _set("accessors[2]", {"componentType": 5126, "count": 400_000_000, "type": "VEC3",
                                                   "sparse": _SPARSE}), "(at accessors[2])"),
    ("accessors-huge-in-all", lambda d: _set("accessors[3]", {"componentType": 5126, "count": 200_000_000, "type": "VEC3"})(
        _set("accessors[2]", {"componentType": 5126, "count": 200_000_000, "type": "VEC3"})(d)),
     "the accessors decode to 4,800,000,042 bytes in all, more than the limit of 4,294,967,296 (--max-file-bytes) "
     "(at accessors)"),
    # vertex attributes the loader reads hold finite values
    ("uv-nan", lambda d: _attribute_doc("TEXCOORD_0", np.array([[0, 0], [np.nan, 1], [1, 1]], np.float32), d),
     "accessor 2 holds non-finite values (element 1 is [nan, 1.0]; 1 elements in all) "
     "(at meshes[0].primitives[0].attributes.TEXCOORD_0)"),
    ("normal-inf", lambda d: _attribute_doc("NORMAL", np.array([[0, 0, 1], [0, 0, 1], [0, np.inf, 1]], np.float32), d),
     "accessor 2 holds non-finite values (element 2 is [0.0, inf, 1.0]; 1 elements in all) "
     "(at meshes[0].primitives[0].attributes.NORMAL)"),
    ("tangent-nan", lambda d: _attribute_doc("TANGENT", np.array([[1, 0, 0, 1]] * 2 + [[np.nan, 0, 0, 1]], np.float32), d),
     "accessor 2 holds non-finite values (element 2 is [nan, 0.0, 0.0, 1.0]; 1 elements in all) "
     "(at meshes[0].primitives[0].attributes.TANGENT)"),
    ("position-unsigned-short", lambda d: _set("accessors[0]", {"bufferView": 1, "componentType": 5123, "count": 1,
                                                                "type": "VEC3"})(d),
     "POSITION needs VEC3 float (integer formats need KHR_mesh_quantization in extensionsUsed)"),
    # broken JSON, and what only trimesh's decoded geometry shows
    ("json-syntax", lambda d: '{"asset": ', "not a valid glTF file"),
    ("json-deep", lambda d: '{"asset": ' + "[" * 100000 + "]" * 100000 + "}", "not a valid glTF file"),
    ("index-999", lambda d: _triangle_doc(indices=[0, 1, 999]),
     "vertex index 999 is out of range for 3 vertices (at meshes[0].primitives[0].indices)"),
]


@pytest.mark.parametrize("mutation, fragment", [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED])
def test_malformed_gltf_gives_one_line_naming_the_json_path(tmp_path, mutation, fragment):
    path = _write(tmp_path, mutation(_triangle_doc()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(pathtracer.SceneError) as info:
            pathtracer.load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    assert fragment in message


def _glb(doc: dict, chunks=None, version=2, length_change=0, last_chunk_change=0) -> bytes:
    """A .glb of `doc` and the given (type, bytes) chunks after the JSON chunk (default: a BIN
    chunk with doc's buffer 0, taken out of its data URI); the header's length and the last
    chunk's length changed by the given amounts."""
    import base64
    import struct
    if chunks is None:
        blob = base64.b64decode(doc["buffers"][0].pop("uri").split(",", 1)[1])
        chunks = [(b"BIN\0", blob)]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = [(b"JSON", text)] + chunks
    body = b"".join(struct.pack("<I4s", len(data) + (last_chunk_change if k == len(chunks) - 1 else 0), kind) + data
                    for k, (kind, data) in enumerate(chunks))
    return struct.pack("<4sII", b"glTF", version, 12 + len(body) + length_change) + body


GLB_MALFORMED = [
    ("too-short", lambda d: b"glTF\x02\x00\x00\x00garbage", "truncated GLB file"),
    ("version-1", lambda d: _glb(d, version=1), "GLB container version 1 is not supported"),
    ("length-past-end", lambda d: _glb(d, length_change=100), "truncated GLB file: its header gives a length"),
    ("cut", lambda d: _glb(d)[:-8], "truncated GLB file"),
    ("chunk-past-end", lambda d: _glb(d, last_chunk_change=4), "chunk 1 ('BIN') of 48 bytes runs past the end of the file"),
    ("no-bin-chunk", lambda d: _glb(_set("buffers[0].uri", DELETE)(d), chunks=[]),
     "the buffer has no uri and the GLB file no BIN chunk (at buffers[0])"),
    ("bin-chunk-short", lambda d: _glb(_set("buffers[0].uri", DELETE)(d), chunks=[(b"BIN\0", b"\0" * 8)]),
     "byteLength is 44 but the BIN chunk holds 8 bytes (at buffers[0])"),
    ("bin-chunk-third", lambda d: _glb(_set("buffers[0].uri", DELETE)(d), chunks=[(b"XTRA", b"1234"), (b"BIN\0", b"\0" * 44)]),
     "GLB chunk 2 is a BIN chunk"),
    ("second-buffer-without-uri", lambda d: _glb(_set("buffers[1]", {"byteLength": 4})(d)),
     "only buffers[0] of a .glb may leave it out, for the BIN chunk) (at buffers[1])"),
]


@pytest.mark.parametrize("make, fragment", [c[1:] for c in GLB_MALFORMED], ids=[c[0] for c in GLB_MALFORMED])
def test_malformed_glb_structure(tmp_path, make, fragment):
    path = tmp_path / "t.glb"
    path.write_bytes(make(_triangle_doc()))
    with pytest.raises(pathtracer.SceneError) as info:
        pathtracer.load_scene(str(path))
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_valid_glb_of_the_triangle_loads(tmp_path):
    path = tmp_path / "t.glb"
    path.write_bytes(_glb(_triangle_doc()))
    assert pathtracer.load_scene(str(path)).n_triangles == 1


def test_spec_defaults_written_out_load_identically(tmp_path):
    """The validated dict holds the specification's defaults: a file that writes them out gives
    the same scene as one that leaves them out."""
    bare = _triangle_doc()
    bare["materials"][0]["emissiveTexture"] = {"index": 0}
    bare["textures"], bare["images"] = [{"source": 0}], [{"uri": _png_uri()}]
    bare["accessors"].append({"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC2"})
    bare["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 2
    full = json.loads(json.dumps(bare))
    full["nodes"][0].update(translation=[0, 0, 0], rotation=[0, 0, 0, 1], scale=[1, 1, 1], children=[])
    full["meshes"][0]["primitives"][0]["mode"] = 4
    for accessor in full["accessors"]:
        accessor.update(byteOffset=0, normalized=False)
    full["bufferViews"][0]["byteOffset"] = 0
    full["textures"][0]["sampler"] = 0
    full["samplers"] = [{"wrapS": 10497, "wrapT": 10497}]
    full["materials"][0].update(
        pbrMetallicRoughness={"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 1, "roughnessFactor": 1},
        alphaMode="OPAQUE", alphaCutoff=0.5, doubleSided=False,
        emissiveTexture={"index": 0, "texCoord": 0, "extensions": {
            "KHR_texture_transform": {"offset": [0, 0], "rotation": 0, "scale": [1, 1]}}},
        extensions={"KHR_materials_emissive_strength": {"emissiveStrength": 1}, "KHR_materials_ior": {"ior": 1.5},
                    "KHR_materials_specular": {"specularFactor": 1, "specularColorFactor": [1, 1, 1]},
                    "KHR_materials_transmission": {"transmissionFactor": 0}})
    a, b = (pathtracer.load_scene(_write(tmp_path, doc, name)) for doc, name in ((bare, "bare.gltf"), (full, "full.gltf")))
    for name in ("v0", "e1", "e2", "material"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in ("albedo", "emission", "metallic", "roughness", "ior", "spec_weight", "spec_color", "kind"):
        np.testing.assert_array_equal(getattr(a.materials, name), getattr(b.materials, name))
    for slot in a.materials.slots:
        np.testing.assert_array_equal(a.materials.slots[slot].transform, b.materials.slots[slot].transform)
    np.testing.assert_array_equal(a.uv[0], b.uv[0])


def _png_uri() -> str:
    import base64
    import io
    from PIL import Image
    buffer = io.BytesIO()
    Image.new("RGBA", (2, 2), (255, 128, 0, 255)).save(buffer, "PNG")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def test_factors_out_of_unit_range_are_clamped_with_one_warning(tmp_path):
    doc = _triangle_doc()
    doc["materials"][0]["pbrMetallicRoughness"] = {"baseColorFactor": [-1, 2, 0.5, 1], "metallicFactor": 1.5}
    doc["materials"][0]["emissiveFactor"] = [-1, 1, 0]
    with pytest.warns(UserWarning) as record:
        scene = pathtracer.load_scene(_write(tmp_path, doc))
    clamped = [str(w.message) for w in record if "clamped" in str(w.message)]
    assert len(clamped) == 1
    for field in ("baseColorFactor", "metallicFactor", "emissiveFactor"):
        assert f"materials[0].pbrMetallicRoughness.{field}" in clamped[0] or f"materials[0].{field}" in clamped[0]
    np.testing.assert_array_equal(scene.materials.albedo[0], [0, 1, 0.5])
    assert scene.materials.metallic[0] == 1
    np.testing.assert_array_equal(scene.materials.emission[0], [0, 1, 0])


# --- Valid corner cases -----------------------------------------------------------------------

@pytest.mark.parametrize("hidden", [{"scale": [0, 0, 0]}, {"matrix": [0] * 16}, {"scale": [1, 0, 0]}],
                         ids=["scale-0", "zero-matrix", "rank-1"])
def test_node_scaled_to_zero_is_hidden_and_the_rest_renders(tmp_path, hidden):
    """A node whose linear part has rank <= 1 (valid glTF: a hidden part) contributes nothing, no
    error and no 'degenerate triangles' warning; a scene of only such nodes has no triangles."""
    doc = _triangle_doc()
    doc["nodes"] = [{"mesh": 0}, {"mesh": 0, **hidden}]
    doc["scenes"] = [{"nodes": [0, 1]}]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = pathtracer.load_scene(_write(tmp_path, doc))
    assert scene.n_triangles == 1
    image = pathtracer.render(scene, 8, 8, spp=1, max_depth=2).image
    assert np.all(np.isfinite(image))
    doc["scenes"] = [{"nodes": [1]}]
    with pytest.raises(pathtracer.SceneError, match="has no triangles"):
        pathtracer.load_scene(_write(tmp_path, doc, "hidden.gltf"))


def test_singular_transform_flattens_normals_to_the_plane(tmp_path):
    """scale [1, 1, 0] flattens a tilted triangle with vertex normals into z = 0: the cofactor
    matrix (defined where the inverse is not) maps every normal to +-z; a non-uniform scale
    matches the inverse transpose."""
    doc = _triangle_doc()
    tilted = np.array([[0, 0, 0], [1, 0, 1], [0, 1, 1]], np.float32)
    normal = np.cross(tilted[1] - tilted[0], tilted[2] - tilted[0])
    normals = np.tile(normal / np.linalg.norm(normal), (3, 1)).astype(np.float32) + np.float32([[0.2, 0, 0]] * 3)
    blob = tilted.tobytes() + _INDICES.tobytes() + b"\0\0" + normals.tobytes()
    doc["buffers"][0] = {"byteLength": len(blob), "uri": _data_uri(blob)}
    doc["bufferViews"].append({"buffer": 0, "byteOffset": 44, "byteLength": 36})
    doc["accessors"].append({"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3"})
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 2
    doc["nodes"][0]["scale"] = [1, 1, 0]
    flat = pathtracer.load_scene(_write(tmp_path, doc))
    assert flat.n_triangles == 1 and abs(flat.normal[0, 2]) == pytest.approx(1)
    assert flat.shading_normal is None or np.allclose(np.abs(flat.shading_normal.reshape(3, 3)[:, 2]), 1)
    doc["nodes"][0]["scale"] = [2, 1, 0.5]
    scaled = pathtracer.load_scene(_write(tmp_path, doc, "scaled.gltf"))
    expected = normals.astype(np.float64) @ np.linalg.inv(np.diag([2, 1, 0.5]))
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(scaled.shading_normal.reshape(3, 3), expected, atol=1e-6)


def test_sparse_positions_are_applied(tmp_path):
    """A POSITION accessor without a buffer view, all its values from sparse substitution
    (trimesh reads only the zero base): the triangle is where the sparse values put it."""
    doc = _triangle_doc()
    blob = _TRIANGLE.tobytes() + _INDICES.tobytes() + b"\0\0"
    doc["accessors"][0] = {"componentType": 5126, "count": 3, "type": "VEC3",
                           "sparse": {"count": 3, "indices": {"bufferView": 1, "componentType": 5123},
                                      "values": {"bufferView": 0}}}
    doc["buffers"][0] = {"byteLength": len(blob), "uri": _data_uri(blob)}
    scene = pathtracer.load_scene(_write(tmp_path, doc))
    np.testing.assert_allclose(scene.corners()[0] + scene.center, _TRIANGLE, atol=1e-6)


# --- Files the scene names: only regular files under its folder -------------------------------

def _textured_doc(image_uri: str, buffer_uri: str | None = None) -> dict:
    doc = _triangle_doc()
    if buffer_uri is not None:
        doc["buffers"][0]["uri"] = buffer_uri
    doc["materials"][0]["emissiveTexture"] = {"index": 0}
    doc["textures"], doc["images"] = [{"source": 0}], [{"uri": image_uri}]
    doc["accessors"].append({"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC2"})
    doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 2
    return doc


def test_texture_coordinates_a_primitive_lacks_give_a_warning(tmp_path):
    doc = _textured_doc(_png_uri())
    doc["materials"][0]["emissiveTexture"]["texCoord"] = 5
    with pytest.warns(UserWarning, match=r"lack .*meshes\[0\]\.primitives\[0\] TEXCOORD_5"):
        scene = pathtracer.load_scene(_write(tmp_path, doc))
    assert len(scene.textures) == 1


def _scene_folder(tmp_path):
    import base64
    folder = tmp_path / "scene"
    folder.mkdir()
    png = base64.b64decode(_png_uri().split(",", 1)[1])
    (tmp_path / "secret.png").write_bytes(png)
    (folder / "inside.png").write_bytes(png)
    blob = _TRIANGLE.tobytes() + _INDICES.tobytes() + b"\0\0"
    (tmp_path / "outside.bin").write_bytes(blob)
    (folder / "inside.bin").write_bytes(blob)
    return folder


@pytest.mark.parametrize("image_uri", ["../secret.png", "%2e%2e/secret.png", "{tmp}/secret.png", "file://{tmp}/secret.png"],
                         ids=["dot-dot", "percent-encoded", "absolute", "file-uri"])
def test_image_uri_outside_the_scene_folder_is_refused(tmp_path, image_uri):
    folder = _scene_folder(tmp_path)
    path = _write(folder, _textured_doc(image_uri.format(tmp=tmp_path)))
    with pytest.raises(pathtracer.SceneError, match=r"outside the scene's folder .*\(at images\[0\]\.uri\)"):
        pathtracer.load_scene(path)
    ok = pathtracer.load_scene(_write(folder, _textured_doc("inside.png", "inside.bin"), "ok.gltf"))
    assert len(ok.textures) == 1
    allowed = pathtracer.load_scene(path, limits=InputLimits(allow_outside=True))
    assert len(allowed.textures) == 1


def test_buffer_uri_outside_the_scene_folder_is_refused(tmp_path):
    folder = _scene_folder(tmp_path)
    path = _write(folder, _textured_doc("inside.png", "../outside.bin"))
    with pytest.raises(pathtracer.SceneError, match=r"outside the scene's folder .*\(at buffers\[0\]\.uri\)"):
        pathtracer.load_scene(path)


@pytest.mark.parametrize("fifo", ["image", "buffer"])
def test_fifo_uri_is_refused_without_blocking(tmp_path, fifo):
    import os
    import signal
    folder = _scene_folder(tmp_path)
    os.mkfifo(folder / "pipe")
    doc = _textured_doc("pipe", "inside.bin") if fifo == "image" else _textured_doc("inside.png", "pipe")

    def blocked(signum, frame):
        raise AssertionError("opening the FIFO blocked")
    previous = signal.signal(signal.SIGALRM, blocked)
    signal.alarm(10)
    try:
        with pytest.raises(pathtracer.SceneError, match=rf"FIFO.*\(at {fifo}s\[0\]\.uri\)"):
            pathtracer.load_scene(_write(folder, doc))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# --- Blow-ups: what a small file declares is bounded before anything is allocated ------------------

def test_accessor_sizes_are_bounded_by_the_limit_on_file_bytes(tmp_path):
    """count x element size of every accessor, with or without a buffer view, is bounded by
    --max-file-bytes (a zero-filled accessor costs memory without costing file bytes)."""
    doc = _triangle_doc()
    doc["accessors"].append({"componentType": 5126, "count": 200, "type": "VEC3"})  # 2400 bytes of zeros
    path = _write(tmp_path, doc)
    with pytest.raises(pathtracer.SceneError, match=r"200 elements of 12 bytes decode to 2,400 bytes, more than "
                                                    r"the limit of 2,000 \(--max-file-bytes\) \(at accessors\[2\]\)"):
        pathtracer.load_scene(path, limits=InputLimits(max_file_bytes=2000))
    assert pathtracer.load_scene(path, limits=InputLimits(max_file_bytes=3000)).n_triangles == 1


def test_zero_filled_positions_are_skipped_before_any_per_vertex_work(tmp_path):
    """The reviewer's 4 KB file: POSITION without a buffer view (zeros, allowed by the
    specification) of 6e7 VEC3 took 13 GB; its triangles are all degenerate, so the primitive is
    skipped with a warning, at once."""
    import time
    doc = _triangle_doc()
    doc["accessors"].append({"componentType": 5126, "count": 60_000_000, "type": "VEC3"})
    doc["meshes"][0]["primitives"].append({"attributes": {"POSITION": 2}})
    start = time.perf_counter()
    with pytest.warns(UserWarning, match=r"holds no data .* skipped: meshes\[0\]\.primitives\[1\]"):
        scene = pathtracer.load_scene(_write(tmp_path, doc))
    assert scene.n_triangles == 1 and time.perf_counter() - start < 5


def _png_bytes(size=(2, 2), colour=(255, 128, 0, 255)) -> bytes:
    import io
    from PIL import Image
    buffer = io.BytesIO()
    Image.new("RGBA", size, colour).save(buffer, "PNG")
    return buffer.getvalue()


def test_textures_aliasing_one_image_decode_it_once(tmp_path, monkeypatch):
    """12 textures of one image (the reviewer's 4 GB case) decode it once; its use as sRGB colour
    and as linear data makes two textures, other wrap modes share the texels; textures of a
    material that no primitive uses are not decoded at all."""
    from pathtracer.io import images
    calls = []
    real = images.decode_image
    monkeypatch.setattr(images, "decode_image", lambda data, *a: calls.append(len(data)) or real(data, *a))
    (tmp_path / "big.png").write_bytes(_png_bytes((4, 4)))
    (tmp_path / "unused.png").write_bytes(b"not a png")
    doc = _textured_doc("big.png")
    doc["images"].append({"uri": "unused.png"})
    doc["samplers"] = [{"wrapS": 33071, "wrapT": 33071}]
    doc["textures"] = [{"source": 0}] * 11 + [{"source": 0, "sampler": 0}, {"source": 1}]
    material = doc["materials"][0]
    material["pbrMetallicRoughness"] = {"baseColorTexture": {"index": 11}, "metallicRoughnessTexture": {"index": 3}}
    material["emissiveTexture"] = {"index": 5}
    material["normalTexture"] = {"index": 7}
    doc["materials"].append({"emissiveTexture": {"index": 12}})  # no primitive uses it: never decoded
    scene = pathtracer.load_scene(_write(tmp_path, doc))
    assert len(calls) == 1
    assert len(scene.textures) == 3  # linear (repeat), sRGB (repeat), sRGB (clamp)
    linear = [t for t in scene.textures if t.lut[0, 128] == np.float32(128 / 255)]
    assert len(linear) == 1
    srgb = [t for t in scene.textures if t is not linear[0]]
    assert srgb[0].texels is srgb[1].texels and {t.wrap_s for t in srgb} == {10497, 33071}
    assert scene.materials.slots["base_tex"].index[0] != scene.materials.slots["emissive_tex"].index[0]
    assert "emissive_tex" in scene.materials.slots and scene.materials.slots["emissive_tex"].index[1] == -1


def test_a_buffer_file_named_many_ways_is_read_once(tmp_path, monkeypatch):
    """'big.bin', './big.bin', '././big.bin', 'sub/../big.bin', '%62ig.bin' and a symlink are one
    file: read once (the cache is keyed on the resolved real path)."""
    import os
    from pathtracer.io.files import SceneFiles
    reads = []
    real = SceneFiles.read
    monkeypatch.setattr(SceneFiles, "read", lambda self, name, *a, **k: reads.append(name) or real(self, name, *a, **k))
    blob = _TRIANGLE.tobytes() + _INDICES.tobytes() + b"\0\0"
    (tmp_path / "big.bin").write_bytes(blob)
    (tmp_path / "sub").mkdir()
    os.symlink("big.bin", tmp_path / "link.bin")
    names = ["big.bin", "./big.bin", "././big.bin", "sub/../big.bin", "%62ig.bin", "link.bin"]
    doc = _triangle_doc()
    doc["buffers"] = [{"byteLength": 44, "uri": name} for name in names]
    doc["bufferViews"][1]["buffer"] = 5
    scene = pathtracer.load_scene(_write(tmp_path, doc))
    assert scene.n_triangles == 1 and len(reads) == 1


# --- Required extensions, trimesh's log -------------------------------------------------------------

def test_extensions_only_used_are_ignored_and_trimesh_is_quiet(tmp_path, capfd):
    """An unimplemented extension listed in extensionsUsed only (the file has fallback data) loads;
    trimesh's own log lines ('failed to process extension ...', no 'warning:' prefix) are
    silenced, and its logger's level restored."""
    import logging
    doc = _triangle_doc()
    doc["extensionsUsed"] = ["KHR_draco_mesh_compression", "KHR_materials_unlit"]
    doc["extensionsRequired"] = ["KHR_texture_transform"]  # implemented
    doc["meshes"][0]["primitives"][0]["extensions"] = {
        "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}
    level = logging.getLogger("trimesh").level
    scene = pathtracer.load_scene(_write(tmp_path, doc))
    assert scene.n_triangles == 1
    assert "failed to process" not in capfd.readouterr().err
    assert logging.getLogger("trimesh").level == level


# --- Files from the wild that earlier versions loaded ---------------------------------------------

def _quantized_doc(float_data: bool) -> dict:
    """A quad (two triangles) with normals and uvs: as float32, or as gltfpack writes it with
    KHR_mesh_quantization (unsigned short POSITION scaled back by its node, normalized byte
    NORMAL, unsigned short TEXCOORD_0 scaled back by KHR_texture_transform)."""
    positions = np.array([[-1, -1, 0.5], [1, -1, 0.5], [1, 1, 0.5], [-1, 1, 0.5]], np.float64)
    normals = np.tile([0.0, 0.6, 0.8], (4, 1))
    uvs = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float64)
    indices = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    if float_data:
        parts = [positions.astype(np.float32), normals.astype(np.float32), uvs.astype(np.float32)]
        formats = [(5126, False), (5126, False), (5126, False)]
        node, transform = {"mesh": 0}, {}
    else:  # position = q / 65535 * 4 - 2 (node: scale 4, translation -2); uv = q / 1000 (texture transform)
        q = np.round((positions + 2) / 4 * 65535).astype(np.uint16)
        parts = [np.pad(q, ((0, 0), (0, 1))), np.pad(np.round(normals * 127).astype(np.int8), ((0, 0), (0, 1))),
                 np.round(uvs * 1000).astype(np.uint16)]
        formats = [(5123, True), (5120, True), (5123, False)]
        node = {"mesh": 0, "scale": [4, 4, 4], "translation": [-2, -2, -2]}
        transform = {"extensions": {"KHR_texture_transform": {"scale": [0.001, 0.001]}}}
    blob, views, accessors = b"", [], []
    for k, (part, (component, normalized), kind) in enumerate(zip(parts, formats, ("VEC3", "VEC3", "VEC2"))):
        data = part.tobytes()
        stride = {"byteStride": part.shape[1] * part.itemsize} if part.shape[1] == 4 else {}
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data), **stride})
        accessors.append({"bufferView": k, "componentType": component, "normalized": normalized, "count": 4,
                          "type": kind})
        blob += data + b"\0" * (-len(data) % 4)
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": 12})
    accessors.append({"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"})
    blob += indices.tobytes()
    doc = {
        "asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [node],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3,
                                    "material": 0}]}],
        "materials": [{"emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": 0, **transform}}],
        "textures": [{"source": 0}], "images": [{"uri": _png_uri()}],
        "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": len(blob), "uri": _data_uri(blob)}],
    }
    if not float_data:
        doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_mesh_quantization", "KHR_texture_transform"]
    return doc


def test_khr_mesh_quantization_matches_the_float_mesh(tmp_path):
    """gltfpack's default output loads, and its normalized integers are read as such: the
    quantized quad has the float quad's corners, shading normals and (transformed) uvs, to the
    quantization step."""
    plain = pathtracer.load_scene(_write(tmp_path, _quantized_doc(True), "float.gltf"))
    quantized = pathtracer.load_scene(_write(tmp_path, _quantized_doc(False), "quantized.gltf"))
    np.testing.assert_allclose(quantized.corners() + quantized.center, plain.corners() + plain.center, atol=1e-4)
    np.testing.assert_allclose(quantized.shading_normal, plain.shading_normal, atol=1e-2)
    a, b = plain.materials.slots["emissive_tex"], quantized.materials.slots["emissive_tex"]
    uv_plain = plain.uv[0].reshape(-1, 2)
    uv_quantized = quantized.uv[0].reshape(-1, 2) @ b.transform[0].reshape(2, 3)[:, :2].T + b.transform[0][[2, 5]]
    np.testing.assert_allclose(uv_quantized, uv_plain @ a.transform[0].reshape(2, 3)[:, :2].T, atol=1e-6)
    without = _quantized_doc(False)
    without["extensionsUsed"] = without["extensionsRequired"] = ["KHR_texture_transform"]
    with pytest.raises(pathtracer.SceneError, match=r"POSITION needs VEC3 float \(integer formats need "
                                                    r"KHR_mesh_quantization in extensionsUsed\)"):
        pathtracer.load_scene(_write(tmp_path, without, "unflagged.gltf"))


def test_glb_with_trailing_bytes_loads_with_a_warning(tmp_path):
    path = tmp_path / "t.glb"
    path.write_bytes(_glb(_triangle_doc()) + b"\0" * 5)
    with pytest.warns(UserWarning, match="5 bytes after the GLB file's declared length of [0-9,]+ are ignored"):
        assert pathtracer.load_scene(str(path)).n_triangles == 1


@pytest.mark.parametrize("where, value", [
    ("materials[0].doubleSided", 1), ("asset.minVersion", 2),
    ("cameras", [{"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0, "zfar": -1}}]),
    ("cameras", [{"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": -1, "zfar": 0}}]),
    ("materials[0].occlusionTexture", {"index": 0, "strength": "full"}),
    ("materials[0].extensions.KHR_materials_volume", {"thicknessFactor": 1, "thicknessTexture": {"index": 7}}),
    ("images", [{"bufferView": 0}]),  # mimeType left out: the image is sniffed, and unused here
    ("accessors[0].sparse", {**_SPARSE, "values": {"bufferView": 0}}),
], ids=["doubleSided-1", "minVersion-number", "znear-0", "ortho-znear-negative", "occlusion-strength-string",
        "thickness-texture-range", "image-without-mimeType", "byteOffset-without-view"])
def test_fields_the_renderer_never_reads_do_not_refuse_a_file(tmp_path, where, value):
    doc = _set(where, value)(_triangle_doc())
    if where == "accessors[0].sparse":  # sparse-only, with a byteOffset the specification forbids
        doc["accessors"][0] = {"componentType": 5126, "count": 3, "type": "VEC3", "byteOffset": 0,
                               "sparse": {**_SPARSE, "count": 3, "indices": {"bufferView": 1, "componentType": 5123}}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # occlusionTexture: 'not rendered yet'
        assert pathtracer.load_scene(_write(tmp_path, doc)).n_triangles == 1


def _corners_of(tmp_path, node: dict, name: str, match: str | None):
    doc = _triangle_doc()
    doc["nodes"][0].update(node)
    path = _write(tmp_path, doc, name)
    if match is None:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            scene = pathtracer.load_scene(path)
    else:
        with pytest.warns(UserWarning, match=match):
            scene = pathtracer.load_scene(path)
    return scene.corners() + scene.center


def test_node_rotation_off_unit_is_normalised_and_matrix_wins_over_trs(tmp_path):
    """A rotation of length 2 is normalised, a zero one is the identity (each with one warning
    naming the node); matrix given with TRS: the matrix is used, with a warning."""
    quarter = [0, 0, math.sqrt(0.5), math.sqrt(0.5)]
    expected = _corners_of(tmp_path, {"rotation": quarter}, "unit.gltf", None)
    np.testing.assert_allclose(_corners_of(tmp_path, {"rotation": [2 * c for c in quarter]}, "long.gltf",
                                           r"not unit quaternions, normalised \(at nodes\[0\]\.rotation\)"),
                               expected, atol=1e-6)
    np.testing.assert_allclose(_corners_of(tmp_path, {"rotation": [0, 0, 0, 0]}, "zero.gltf",
                                           r"zero rotation quaternions, replaced by the identity \(at nodes\[0\]"),
                               _TRIANGLE[None], atol=1e-6)
    shifted = np.eye(4)
    shifted[3, :3] = [5, 0, 0]  # column-major: translation in the last four entries
    np.testing.assert_allclose(_corners_of(tmp_path, {"matrix": shifted.ravel().tolist(), "scale": [3, 3, 3]},
                                           "matrix.gltf", r"matrix given with translation/rotation/scale \(the matrix "
                                                          r"is used, as by most viewers\) \(at nodes\[0\]\)"),
                               _TRIANGLE[None] + [5, 0, 0], atol=1e-6)


# --- Lights and cameras under degenerate node frames ----------------------------------------------

def test_lights_and_cameras_under_a_node_scaled_to_zero(tmp_path):
    """scale [0, 0, 0] is valid glTF: a spot or directional light, or a camera, under such a node
    has no direction and is skipped with one warning naming the nodes; a point light keeps
    shining (it needs only its position)."""
    doc = _triangle_doc()
    doc["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": t, "name": t} for t in
                                                            ("point", "spot", "directional")]}}
    doc["cameras"] = [_PERSPECTIVE]
    hidden = [{"scale": [0, 0, 0], "translation": [0, 0, 2], "extensions": {"KHR_lights_punctual": {"light": k}}}
              for k in range(3)]
    doc["nodes"] += hidden + [{"scale": [0, 0, 0], "camera": 0, "name": "eye"}, {"camera": 0, "translation": [0, 0, 3]}]
    doc["scenes"] = [{"nodes": list(range(len(doc["nodes"])))}]
    with pytest.warns(UserWarning) as record:
        scene = pathtracer.load_scene(_write(tmp_path, doc))
    skipped = [str(w.message) for w in record if "no usable frame" in str(w.message)]
    assert len(skipped) == 1
    assert "nodes[2] (light), nodes[3] (light), nodes[4] 'eye' (camera)" in skipped[0]
    assert scene.lights.names == ["point"]
    assert len(scene.cameras) == 1 and scene.cameras[0].position[2] == 3
    image = pathtracer.render(scene, 8, 8, spp=1, max_depth=2).image
    assert np.all(np.isfinite(image))


# --- Primitive modes -------------------------------------------------------------------------------

def _triangles(corners: np.ndarray) -> set:
    """Triangles as a set, each rotated to start at its smallest corner (its winding kept)."""
    out = set()
    for triangle in np.round(corners, 6).tolist():
        k = triangle.index(min(triangle))
        out.add(tuple(map(tuple, triangle[k:] + triangle[:k])))
    return out


@pytest.mark.parametrize("indexed", [True, False], ids=["indexed", "not-indexed"])
def test_triangle_fans_and_strips_give_the_triangle_lists_triangles(tmp_path, indexed):
    """A quad as a fan (0, 1, 2, 3) and as a strip (1, 2, 0, 3) has the triangles, with their
    windings, of the list (0, 1, 2), (0, 2, 3); trimesh skips fans: they are triangulated here."""
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)

    def load(mode, order):
        vertices = quad if indexed else quad[order]
        indices = np.array(order, np.uint16)
        blob = vertices.tobytes() + indices.tobytes() + b"\0" * (-indices.nbytes % 4)
        doc = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
               "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": mode, "material": 0}]}],
               "materials": [{"emissiveFactor": [1, 1, 1]}],
               "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(vertices), "type": "VEC3"}],
               "bufferViews": [{"buffer": 0, "byteLength": vertices.nbytes}],
               "buffers": [{"byteLength": len(blob), "uri": _data_uri(blob)}]}
        if indexed:
            doc["meshes"][0]["primitives"][0]["indices"] = 1
            doc["accessors"].append({"bufferView": 1, "componentType": 5123, "count": len(order), "type": "SCALAR"})
            doc["bufferViews"].append({"buffer": 0, "byteOffset": vertices.nbytes, "byteLength": indices.nbytes})
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            scene = pathtracer.load_scene(_write(tmp_path, doc, f"mode{mode}.gltf"))
        return _triangles(scene.corners() + scene.center)

    listed = load(4, [0, 1, 2, 0, 2, 3])
    assert len(listed) == 2
    assert load(6, [0, 1, 2, 3]) == listed
    assert load(5, [1, 2, 0, 3]) == listed
