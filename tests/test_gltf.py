"""glTF loading: emissive strength, cameras, transforms, the shared third-party scenes."""
import json
import math
import warnings

import numpy as np
import pytest

import pathtracer
from pathtracer.gltf import read_header

from conftest import CORNELL_GLTF, CORNELL_OBJ, shared_scene


def _load_quiet(path):
    """A shared scene with its 'not rendered yet' warnings silenced: (JSON header, Scene)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_header(path), pathtracer.load_scene(path)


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
    from pathtracer.camera import RayGenerator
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
