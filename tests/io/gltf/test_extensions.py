"""glTF features beyond the core material: COLOR_0 vertex colours, KHR_materials_clearcoat /
_sheen / _anisotropy / _unlit, KHR_materials_volume absorption, KHR_mesh_quantization formats,
EXT_texture_webp, and the compressed-geometry extensions (EXT_meshopt_compression,
KHR_draco_mesh_compression). Every file is built here, in code, except the shared AttenuationTest."""
import base64
import io
import json
import math
import warnings

import numpy as np
import pytest

import pathtracer
from pathtracer.io.gltf import schema as gltf_schema
from pathtracer.materials.registry import KIND_GLTF, KIND_GLTF_LAYERED, KIND_GLTF_TRANSMISSION, KIND_UNLIT

from tests.conftest import shared_scene

FLOAT, BYTE, UBYTE, SHORT, USHORT, UINT = 5126, 5120, 5121, 5122, 5123, 5125
DTYPES = {FLOAT: np.float32, BYTE: np.int8, UBYTE: np.uint8, SHORT: np.int16, USHORT: np.uint16, UINT: np.uint32}
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}

# a quad of two triangles (four vertices, shared corners 0 and 2)
QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])


def _data_uri(blob: bytes, media: str = "application/octet-stream") -> str:
    return f"data:{media};base64," + base64.b64encode(blob).decode()


class Doc:
    """A glTF document under construction: accessors are packed into one buffer, each element
    padded to 4 bytes (the vertex attribute alignment glTF requires) with a byteStride."""

    def __init__(self) -> None:
        self.blob = b""
        self.json = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
                     "meshes": [{"primitives": []}], "materials": [], "accessors": [], "bufferViews": [],
                     "buffers": []}

    def view(self, data: bytes, stride: int | None = None) -> int:
        self.json["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data),
                                         **({"byteStride": stride} if stride else {})})
        self.blob += data + b"\0" * (-len(data) % 4)
        return len(self.json["bufferViews"]) - 1

    def accessor(self, values, component: int = FLOAT, normalized: bool = False, vertex: bool = True,
                 **more) -> int:
        values = np.asarray(values).astype(DTYPES[component])
        values = values.reshape(len(values), -1)
        width = values.shape[1]
        stride = None
        if vertex and values.itemsize * width % 4:  # pad each element to 4 bytes
            pad = (-values.itemsize * width) % 4 // values.itemsize
            values = np.pad(values, ((0, 0), (0, pad)))
            stride = values.itemsize * values.shape[1]
        elif vertex and width == 4 and values.itemsize == 1:
            stride = 4
        view = self.view(values.tobytes(), stride)
        self.json["accessors"].append({"bufferView": view, "componentType": component, "normalized": normalized,
                                       "count": len(values), "type": TYPES[width], **more})
        return len(self.json["accessors"]) - 1

    def primitive(self, positions=QUAD, faces=QUAD_FACES, material: int | None = None, **attributes) -> dict:
        prim = {"attributes": {"POSITION": self.accessor(positions), **attributes},
                "indices": self.accessor(np.asarray(faces).reshape(-1), USHORT, vertex=False)}
        if material is not None:
            prim["material"] = material
        self.json["meshes"][0]["primitives"].append(prim)
        return prim

    def texture(self, colour, fmt: str = "PNG") -> int:
        """A texture of a new 2x2 image of one RGBA colour."""
        from PIL import Image
        buffer = io.BytesIO()
        Image.new("RGBA", (2, 2), colour).save(buffer, fmt, **({"lossless": True} if fmt == "WEBP" else {}))
        images = self.json.setdefault("images", [])
        images.append({"uri": _data_uri(buffer.getvalue(), f"image/{fmt.lower()}")})
        textures = self.json.setdefault("textures", [])
        textures.append({"source": len(images) - 1})
        return len(textures) - 1

    def write(self, tmp_path, name: str = "t.gltf") -> str:
        self.json["buffers"] = [{"byteLength": len(self.blob), "uri": _data_uri(self.blob)}]
        path = tmp_path / name
        path.write_text(json.dumps(self.json))
        return str(path)


def _load(path: str, allowed: str | None = None):
    """load_scene with every warning an error, except those matching `allowed`."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if allowed:
            warnings.filterwarnings("ignore", message=allowed)
        return pathtracer.load_scene(path)


def _triangle_corners(scene) -> np.ndarray:
    return scene.corners().astype(np.float64) + scene.center


# --- COLOR_0 ---------------------------------------------------------------------------------

COLOURS = np.array([[0.1, 0.2, 0.3, 0.9], [0.4, 0.5, 0.6, 0.8], [0.7, 0.8, 0.9, 0.7], [0.25, 0.5, 0.75, 0.6]])


def test_color_0_float_rgba_exact_per_corner_mirrored_instance_too(tmp_path):
    """Float VEC4 vertex colours reach Scene.color per corner, exactly (float32 of the file's
    values, linear: no sRGB decoding); a mirrored instance reverses its winding and its colours
    follow their corners."""
    doc = Doc()
    doc.primitive(COLOR_0=doc.accessor(COLOURS))
    doc.json["nodes"] = [{"mesh": 0}, {"mesh": 0, "scale": [-1, 1, 1], "translation": [5, 0, 0]}]
    doc.json["scenes"] = [{"nodes": [0, 1]}]
    scene = _load(doc.write(tmp_path))
    color = scene.color.reshape(-1, 3, 4)
    np.testing.assert_array_equal(color[:2], COLOURS.astype(np.float32)[QUAD_FACES])
    np.testing.assert_array_equal(color[2:], COLOURS.astype(np.float32)[QUAD_FACES[:, ::-1]])
    corners = _triangle_corners(scene)
    np.testing.assert_allclose(corners[2:, :, 0], 5 - QUAD[QUAD_FACES[:, ::-1]][:, :, 0], atol=1e-6)


@pytest.mark.parametrize("component", [UBYTE, USHORT])
def test_color_0_normalized_unsigned_integers_rgb_gets_alpha_one(tmp_path, component):
    """Normalized unsigned byte / short VEC3 colours: code / (2^bits - 1), alpha 1."""
    top = np.iinfo(DTYPES[component]).max
    codes = np.array([[0, top, 1], [top // 2, 3, top], [7, 0, 0], [top, top, top - 1]])
    doc = Doc()
    doc.primitive(COLOR_0=doc.accessor(codes, component, normalized=True))
    scene = _load(doc.write(tmp_path))
    expected = np.concatenate([codes / top, np.ones((4, 1))], axis=1).astype(np.float32)
    np.testing.assert_array_equal(scene.color.reshape(-1, 3, 4), expected[QUAD_FACES])


def test_color_0_sparse_substitution_is_applied(tmp_path):
    """A sparse COLOR_0 accessor: its base values, with vertex 2 substituted."""
    doc = Doc()
    prim = doc.primitive(COLOR_0=doc.accessor(COLOURS))
    accessor = doc.json["accessors"][prim["attributes"]["COLOR_0"]]
    substitute = np.array([[0.05, 0.15, 0.95, 0.5]], np.float32)
    accessor["sparse"] = {"count": 1, "indices": {"bufferView": doc.view(np.array([2, 0], np.uint16).tobytes()),
                                                  "componentType": USHORT},
                          "values": {"bufferView": doc.view(substitute.tobytes())}}
    scene = _load(doc.write(tmp_path))
    expected = COLOURS.astype(np.float32).copy()
    expected[2] = substitute[0]
    np.testing.assert_array_equal(scene.color.reshape(-1, 3, 4), expected[QUAD_FACES])


def test_primitives_without_color_0_are_white_and_only_color_0_is_read(tmp_path):
    """Two primitives, one with COLOR_0 and one with only COLOR_1: the second's corners are white
    (the NaN rows of CornerData become 1), COLOR_1 is not read; no colours at all: Scene.color None."""
    doc = Doc()
    doc.primitive(COLOR_0=doc.accessor(COLOURS))
    doc.primitive(positions=QUAD + [0, 0, 1], COLOR_1=doc.accessor(COLOURS[:, :3]))
    scene = _load(doc.write(tmp_path))
    color = scene.color.reshape(-1, 3, 4)
    np.testing.assert_array_equal(color[:2], COLOURS.astype(np.float32)[QUAD_FACES])
    np.testing.assert_array_equal(color[2:], np.ones((2, 3, 4), np.float32))
    plain = Doc()
    plain.primitive(COLOR_1=plain.accessor(COLOURS))
    assert _load(plain.write(tmp_path, "plain.gltf")).color is None


def test_color_0_signed_or_non_finite_is_refused(tmp_path):
    doc = Doc()
    doc.primitive(COLOR_0=doc.accessor(np.zeros((4, 4)), BYTE, normalized=True))
    with pytest.raises(pathtracer.SceneError, match=r"COLOR_0 needs VEC3/VEC4 float or normalized unsigned byte or "
                                                    r"normalized unsigned short \(at meshes\[0\]\.primitives\[0\]"):
        pathtracer.load_scene(doc.write(tmp_path))
    bad = COLOURS.copy()
    bad[3, 1] = np.nan
    doc = Doc()
    doc.primitive(COLOR_0=doc.accessor(bad))
    with pytest.raises(pathtracer.SceneError, match=r"non-finite values \(element 3 .*attributes\.COLOR_0\)"):
        pathtracer.load_scene(doc.write(tmp_path, "nan.gltf"))


def test_khr_mesh_quantization_normalized_formats_are_exact(tmp_path):
    """KHR_mesh_quantization's normalized integers: POSITION normalized byte, NORMAL normalized
    short, TEXCOORD_0 normalized unsigned short, COLOR_0 normalized unsigned byte RGBA, each
    decoded as max(c / (2^(bits-1) - 1), -1) (signed) or c / (2^bits - 1) (unsigned)."""
    positions = np.array([[-127, -127, 0], [127, -127, 0], [127, 127, 0], [-128, 127, 0]])
    normals = np.array([[0, 0, 32767], [0, 100, 32767], [-32768, 0, 32767], [0, 0, 32767]])
    uvs = np.array([[0, 65535], [65535, 65535], [65535, 0], [12345, 0]])
    colours = np.array([[255, 0, 0, 255], [0, 255, 0, 128], [0, 0, 255, 1], [51, 102, 153, 204]])
    doc = Doc()
    doc.json["extensionsUsed"] = doc.json["extensionsRequired"] = ["KHR_mesh_quantization"]
    doc.json["materials"] = [{"emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": doc.texture((9, 9, 9, 255))}}]
    doc.json["meshes"][0]["primitives"].append({
        "attributes": {"POSITION": doc.accessor(positions, BYTE, normalized=True),
                       "NORMAL": doc.accessor(normals, SHORT, normalized=True),
                       "TEXCOORD_0": doc.accessor(uvs, USHORT, normalized=True),
                       "COLOR_0": doc.accessor(colours, UBYTE, normalized=True)},
        "indices": doc.accessor(QUAD_FACES.reshape(-1), USHORT, vertex=False), "material": 0})
    scene = _load(doc.write(tmp_path))
    expect_p = np.maximum(positions / 127, -1)[QUAD_FACES]
    np.testing.assert_allclose(_triangle_corners(scene), expect_p, atol=1e-6)
    n = np.maximum(normals / 32767, -1)
    unit = n / np.linalg.norm(n, axis=1)[:, None]
    np.testing.assert_allclose(scene.shading_normal.reshape(-1, 3, 3), unit[QUAD_FACES], atol=1e-6)
    np.testing.assert_allclose(scene.uv[0].reshape(-1, 3, 2), (uvs / 65535)[QUAD_FACES], atol=1e-7)
    np.testing.assert_array_equal(scene.color.reshape(-1, 3, 4), (colours / 255).astype(np.float32)[QUAD_FACES])


# --- Material extensions -----------------------------------------------------------------------

def _material_doc(*materials) -> Doc:
    """One quad primitive per material."""
    doc = Doc()
    doc.json["materials"] = list(materials)
    for m in range(len(materials)):
        doc.primitive(positions=QUAD + [0, 0, m], material=m, TEXCOORD_0=doc.accessor(QUAD[:, :2]))
    return doc


def _texels(scene, slot: str, material: int) -> np.ndarray:
    """The linear RGBA of the (one-colour) texture in `slot` of `material`."""
    texture = scene.textures[scene.materials.slots[slot].index[material]]
    return texture.lookup(np.array([[0.5, 0.5]], np.float32))[0]


def _srgb(code: int) -> float:
    c = code / 255
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def test_clearcoat_sheen_anisotropy_values_and_textures_reach_their_columns_and_slots(tmp_path):
    doc = _material_doc()
    tex = [doc.texture((40 * k + 20, 30, 200, 100)) for k in range(5)]
    doc.json["materials"] = [{"extensions": {
        "KHR_materials_clearcoat": {"clearcoatFactor": 0.7, "clearcoatRoughnessFactor": 0.3,
                                    "clearcoatTexture": {"index": tex[0]},
                                    "clearcoatRoughnessTexture": {"index": tex[1], "texCoord": 0}},
        "KHR_materials_sheen": {"sheenColorFactor": [0.9, 0.4, 0.1], "sheenRoughnessFactor": 0.45,
                                "sheenColorTexture": {"index": tex[2]}, "sheenRoughnessTexture": {"index": tex[3]}},
        "KHR_materials_anisotropy": {"anisotropyStrength": 0.6, "anisotropyRotation": -1.25,
                                     "anisotropyTexture": {"index": tex[4]}}}}]
    doc.primitive(material=0, TEXCOORD_0=doc.accessor(QUAD[:, :2]))
    scene = _load(doc.write(tmp_path))
    m = scene.materials
    assert m.kind[0] == KIND_GLTF_LAYERED
    for column, value in (("clearcoat", 0.7), ("clearcoat_roughness", 0.3), ("sheen_roughness", 0.45),
                          ("anisotropy", 0.6), ("anisotropy_rotation", -1.25)):
        assert getattr(m, column)[0] == np.float32(value), column
    np.testing.assert_array_equal(m.sheen_color[0], np.float32([0.9, 0.4, 0.1]))
    # each slot has its own image; sheen colour is sRGB-decoded, the others are linear data
    for k, slot in enumerate(("clearcoat_tex", "clearcoat_roughness_tex", "sheen_color_tex", "sheen_roughness_tex",
                              "anisotropy_tex")):
        rgb = [_srgb(c) for c in (40 * k + 20, 30, 200)] if slot == "sheen_color_tex" else \
            [c / 255 for c in (40 * k + 20, 30, 200)]
        np.testing.assert_allclose(_texels(scene, slot, 0), rgb + [100 / 255], rtol=1e-6, err_msg=slot)


@pytest.mark.parametrize("extensions, transmits, kind", [
    ({}, False, KIND_GLTF),
    ({}, True, KIND_GLTF_TRANSMISSION),
    ({"KHR_materials_clearcoat": {"clearcoatFactor": 0.0, "clearcoatRoughnessFactor": 0.5},
      "KHR_materials_sheen": {"sheenRoughnessFactor": 1.0}, "KHR_materials_anisotropy": {"anisotropyRotation": 2.0}},
     False, KIND_GLTF),  # every layer's factor 0: off
    ({"KHR_materials_clearcoat": {"clearcoatFactor": 0.01}}, False, KIND_GLTF_LAYERED),
    ({"KHR_materials_sheen": {"sheenColorFactor": [0, 0, 0.2]}}, False, KIND_GLTF_LAYERED),
    ({"KHR_materials_anisotropy": {"anisotropyStrength": 0.2}}, False, KIND_GLTF_LAYERED),
    ({"KHR_materials_clearcoat": {"clearcoatFactor": 1.0}}, True, KIND_GLTF_LAYERED),
])
def test_kind_of_layered_and_transmitting_materials(tmp_path, extensions, transmits, kind):
    """Layered when a clearcoat, sheen colour or anisotropy is > 0, transmitting or not; its
    transmission columns are kept either way. No 'not rendered yet' warning (_load)."""
    material = {"extensions": dict(extensions)}
    if transmits:
        material["extensions"]["KHR_materials_transmission"] = {"transmissionFactor": 0.8}
    scene = _load(_material_doc(material).write(tmp_path))
    assert scene.materials.kind[0] == kind
    assert scene.materials.transmission[0] == np.float32(0.8 if transmits else 0.0)


def test_clearcoat_defaults_and_the_coat_normal_texture(tmp_path):
    """The specification's defaults (clearcoat 0, roughness 0; sheen black, roughness 0;
    anisotropy 0, rotation 0) fill an empty extension object; a clearcoatNormalTexture is read
    into the coat's normal-map slot with its scale, without a warning."""
    doc = _material_doc({"extensions": {"KHR_materials_clearcoat": {}, "KHR_materials_sheen": {},
                                        "KHR_materials_anisotropy": {}}},
                        {"extensions": {"KHR_materials_clearcoat": {"clearcoatFactor": 1,
                                                                    "clearcoatNormalTexture": {"index": 0, "scale": -0.5}}}})
    doc.texture((128, 128, 255, 255))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = pathtracer.load_scene(doc.write(tmp_path))
    assert [str(w.message) for w in caught] == []
    slot = scene.materials.slots["coat_normal_tex"]
    assert list(slot.index) == [-1, 0] and list(scene.materials.coat_normal_scale) == [1.0, -0.5]
    assert "normal_tex" not in scene.materials.slots  # the base has no normal map
    m = scene.materials
    for column in ("clearcoat", "clearcoat_roughness", "sheen_roughness", "anisotropy", "anisotropy_rotation"):
        assert getattr(m, column)[0] == 0, column
    assert not m.sheen_color[0].any() and m.kind[0] == KIND_GLTF


def test_unlit_emits_its_base_colour_times_its_texture(tmp_path):
    """KHR_materials_unlit: KIND_UNLIT, emission = albedo = baseColorFactor rgb, and the emissive
    slot is the base colour texture (the same sRGB texture); emissiveFactor is not used."""
    doc = _material_doc()
    tex = doc.texture((200, 100, 50, 255))
    other = doc.texture((1, 2, 3, 255))
    doc.json["materials"] = [
        {"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.6, 0.4, 1.0], "baseColorTexture": {"index": tex}},
         "emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": other}, "extensions": {"KHR_materials_unlit": {}}},
        {"pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.3, 0.4, 1.0]}, "extensions": {"KHR_materials_unlit": {}}}]
    doc.json["extensionsUsed"] = doc.json["extensionsRequired"] = ["KHR_materials_unlit"]
    for m in range(2):
        doc.primitive(positions=QUAD + [0, 0, m], material=m, TEXCOORD_0=doc.accessor(QUAD[:, :2]))
    scene = _load(doc.write(tmp_path))
    m = scene.materials
    assert list(m.kind) == [KIND_UNLIT, KIND_UNLIT]
    np.testing.assert_array_equal(m.emission, np.float32([[0.8, 0.6, 0.4], [0.2, 0.3, 0.4]]))
    np.testing.assert_array_equal(m.albedo, m.emission)
    slots = m.slots
    assert slots["emissive_tex"].index[0] == slots["base_tex"].index[0] >= 0 and slots["emissive_tex"].index[1] == -1
    np.testing.assert_allclose(_texels(scene, "emissive_tex", 0)[:3], [_srgb(200), _srgb(100), _srgb(50)], rtol=1e-6)


def test_volume_absorption_sigma_a(tmp_path):
    """sigma_a = -ln(attenuationColor) / attenuationDistance per channel, a colour of 0 giving
    -ln(1e-30) / d; in world units whatever the node's scale (the extension gives the distance in
    world space); zero for the default infinite distance and for thin-walled materials (no
    thickness), where the extension has no volume to absorb in."""
    volume = {"thicknessFactor": 1.0, "attenuationColor": [0.1, 0.5, 0.0], "attenuationDistance": 2.0}
    transmission = {"transmissionFactor": 1.0}
    doc = _material_doc({"extensions": {"KHR_materials_transmission": transmission, "KHR_materials_volume": volume}},
                        {"extensions": {"KHR_materials_transmission": transmission,
                                        "KHR_materials_volume": {"thicknessFactor": 1.0,
                                                                 "attenuationColor": [0.1, 0.5, 0.0]}}},
                        {"extensions": {"KHR_materials_transmission": transmission,
                                        "KHR_materials_volume": {**volume, "thicknessFactor": 0.0}}})
    doc.json["nodes"][0]["scale"] = [3, 3, 3]
    scene = _load(doc.write(tmp_path))
    m = scene.materials
    expected = [-math.log(0.1) / 2, -math.log(0.5) / 2, -math.log(1e-30) / 2]
    np.testing.assert_array_equal(m.sigma_a[0], np.float32(expected))
    assert m.thin[0] == 0 and m.kind[0] == KIND_GLTF_TRANSMISSION
    assert not m.sigma_a[1].any() and not m.sigma_a[2].any() and m.thin[2] == 1


def test_attenuation_test_loads_without_not_rendered_yet():
    """The shared AttenuationTest (KHR_materials_volume attenuation on refracting spheres): no
    'not rendered yet' warning, and each attenuating material's sigma_a is its JSON's."""
    path = shared_scene("AttenuationTest/AttenuationTest.glb")
    scene = _load(path)
    from pathtracer.io.gltf.data import split_glb
    with open(path, "rb") as handle:
        header = json.loads(split_glb(handle.read(), path)[0])
    checked = 0
    for material in header["materials"]:
        volume = material.get("extensions", {}).get("KHR_materials_volume")
        if not volume or "attenuationDistance" not in volume:
            continue
        row = scene.materials.names.index(material["name"])
        expected = [-math.log(c) / volume["attenuationDistance"] for c in volume["attenuationColor"]]
        np.testing.assert_allclose(scene.materials.sigma_a[row], expected, rtol=1e-6)
        checked += 1
    assert checked == 11


# --- EXT_texture_webp --------------------------------------------------------------------------

def test_webp_image_is_preferred_over_the_fallback_and_may_be_required(tmp_path):
    """A texture with EXT_texture_webp reads the WebP image (decoded by Pillow), not its fallback
    `source`; with the extension required (no fallback source) the file loads too."""
    doc = _material_doc({"emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": 0}})
    doc.texture((250, 10, 10, 255))                     # texture 0: the PNG fallback, image 0
    doc.texture((10, 250, 10, 255), fmt="WEBP")         # image 1: the WebP
    doc.json["textures"] = [{"source": 0, "extensions": {"EXT_texture_webp": {"source": 1}}}]
    doc.json["extensionsUsed"] = ["EXT_texture_webp"]
    scene = _load(doc.write(tmp_path))
    np.testing.assert_allclose(_texels(scene, "emissive_tex", 0), [_srgb(10), _srgb(250), _srgb(10), 1], rtol=1e-6)
    doc.json["textures"] = [{"extensions": {"EXT_texture_webp": {"source": 1}}}]
    doc.json["extensionsRequired"] = ["EXT_texture_webp"]
    scene = _load(doc.write(tmp_path, "required.gltf"))
    np.testing.assert_allclose(_texels(scene, "emissive_tex", 0), [_srgb(10), _srgb(250), _srgb(10), 1], rtol=1e-6)


def test_avif_image_is_read_where_pillow_decodes_it_else_the_fallback(tmp_path, monkeypatch):
    """EXT_texture_avif: the AVIF image (lossy: its green within a few codes) in preference to the
    fallback `source`, and required files load; without an AVIF decoder the fallback PNG is read,
    and a file that requires the extension is refused naming it."""
    if not gltf_schema.avif_supported():
        pytest.skip("this Pillow has no AVIF decoder")
    doc = _material_doc({"emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": 0}})
    doc.texture((250, 10, 10, 255))                     # texture 0: the PNG fallback, image 0
    doc.texture((10, 250, 10, 255), fmt="AVIF")         # image 1: the AVIF
    doc.json["textures"] = [{"source": 0, "extensions": {"EXT_texture_avif": {"source": 1}}}]
    doc.json["extensionsUsed"] = ["EXT_texture_avif"]
    texel = _texels(_load(doc.write(tmp_path)), "emissive_tex", 0)
    assert texel[1] > 0.9 and texel[0] < 0.05 and texel[2] < 0.05, texel
    monkeypatch.setattr(gltf_schema, "avif_supported", lambda: False)
    monkeypatch.setattr(pathtracer.io.gltf.materials, "avif_supported", lambda: False)
    np.testing.assert_allclose(_texels(_load(doc.write(tmp_path, "fallback.gltf")), "emissive_tex", 0),
                               [_srgb(250), _srgb(10), _srgb(10), 1], rtol=1e-6)
    doc.json["textures"] = [{"extensions": {"EXT_texture_avif": {"source": 1}}}]
    doc.json["extensionsRequired"] = ["EXT_texture_avif"]
    with pytest.raises(pathtracer.SceneError, match="requires the extension 'EXT_texture_avif'"):
        _load(doc.write(tmp_path, "required.gltf"))


# --- KHR_materials_pbrSpecularGlossiness ---------------------------------------------------------

def _params_at(scene, material: int, columns=("albedo", "roughness", "metallic", "spec_color", "spec_weight", "ior")):
    """params.params of `material` at the middle of its quad (uv (0.5, 0.5) of QUAD)."""
    from pathtracer.materials.params import params
    prim = int(np.flatnonzero(scene.material == material)[0])
    one = np.array([prim])
    return params(scene, columns, np.array([material], np.int32), one, np.float32([0.25]), np.float32([0.25]))


def test_specular_glossiness_factors_map_to_the_metallic_roughness_lobe(tmp_path):
    """c_diff = diffuse (1 - max3(specular)), F0 = specular (= 0.04 spec_color at ior 1.5, weight 1),
    roughness = 1 - glossiness, metallic 0; the metallic-roughness fields are not used; no warning."""
    sg = {"diffuseFactor": [0.8, 0.6, 0.4, 1.0], "specularFactor": [0.5, 0.2, 0.1], "glossinessFactor": 0.7}
    doc = _material_doc({"pbrMetallicRoughness": {"baseColorFactor": [0, 0, 1, 1], "metallicFactor": 1.0},
                         "extensions": {"KHR_materials_pbrSpecularGlossiness": sg}})
    doc.json["extensionsUsed"] = ["KHR_materials_pbrSpecularGlossiness"]
    scene = _load(doc.write(tmp_path))
    assert scene.materials.kind[0] == KIND_GLTF
    P = _params_at(scene, 0)
    np.testing.assert_allclose(P.albedo[:, 0], np.array([0.8, 0.6, 0.4]) * (1 - 0.5), rtol=1e-6)
    np.testing.assert_allclose(0.04 * P.spec_color[:, 0], [0.5, 0.2, 0.1], rtol=1e-6)
    assert P.roughness[0] == pytest.approx(0.3, abs=1e-7) and P.metallic[0] == 0
    assert P.ior[0] == 1.5 and P.spec_weight[0] == 1


def test_specular_glossiness_textures_are_read_per_texel(tmp_path):
    """specularGlossinessTexture: RGB (sRGB) multiplies specular, A (linear) glossiness, and the
    diffuse darkening uses the textured specular; diffuseTexture is the base colour texture."""
    doc = _material_doc({})
    diffuse = doc.texture((200, 100, 50, 255))
    spec_gloss = doc.texture((128, 255, 64, 102))   # specular codes, glossiness 102/255 = 0.4
    sg = {"diffuseTexture": {"index": diffuse}, "specularGlossinessTexture": {"index": spec_gloss},
          "specularFactor": [0.5, 0.5, 0.5], "glossinessFactor": 0.5}
    doc.json["materials"] = [{"extensions": {"KHR_materials_pbrSpecularGlossiness": sg}}]
    scene = _load(doc.write(tmp_path))
    P = _params_at(scene, 0)
    specular = 0.5 * np.array([_srgb(128), _srgb(255), _srgb(64)])
    np.testing.assert_allclose(0.04 * P.spec_color[:, 0], specular, rtol=1e-5)
    np.testing.assert_allclose(P.albedo[:, 0], np.array([_srgb(200), _srgb(100), _srgb(50)]) * (1 - specular.max()),
                               rtol=1e-5)
    assert P.roughness[0] == pytest.approx(1 - 0.5 * 102 / 255, abs=1e-6)


def test_grey_specular_glossiness_renders_as_the_equivalent_metallic_roughness(tmp_path):
    """specular 0.04 (F0 of ior 1.5), glossiness 0.6, diffuse d is the metallic-roughness material
    of base colour 0.96 d, roughness 0.4, metallic 0: the same image, to float rounding."""
    light = {"emissiveFactor": [1, 1, 1], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 5}}}
    sg = {"KHR_materials_pbrSpecularGlossiness": {"diffuseFactor": [0.7, 0.5, 0.3, 1],
                                                  "specularFactor": [0.04, 0.04, 0.04], "glossinessFactor": 0.6}}
    mr = {"pbrMetallicRoughness": {"baseColorFactor": [0.7 * 0.96, 0.5 * 0.96, 0.3 * 0.96, 1], "metallicFactor": 0.0,
                                   "roughnessFactor": 0.4}}
    images = []
    for material in ({"extensions": sg}, mr):
        doc = _material_doc(material, light)
        images.append(pathtracer.render(_load(doc.write(tmp_path, f"m{len(images)}.gltf")), 16, 16, spp=16, seed=3,
                                        background=(0.2, 0.2, 0.2)).image)
    np.testing.assert_allclose(images[0], images[1], rtol=2e-4, atol=1e-6)


# --- Compressed geometry -------------------------------------------------------------------------

@pytest.mark.parametrize("extension, module", [("KHR_draco_mesh_compression", "DracoPy"),
                                               ("EXT_meshopt_compression", "meshopt")])
def test_compressed_file_without_its_decoder_names_the_pip_install(tmp_path, monkeypatch, extension, module):
    monkeypatch.setattr(gltf_schema, "decoder_installed", lambda name: False)
    doc = Doc()
    doc.primitive()
    doc.json["extensionsUsed"] = doc.json["extensionsRequired"] = [extension]
    with pytest.raises(pathtracer.SceneError) as info:
        pathtracer.load_scene(doc.write(tmp_path))
    assert str(info.value).endswith(f": {extension} needs {module}, not installed (pip install 'pathtracer[compressed]' "
                                    f"adds it): the file requires the extension {extension!r}, which this loader does "
                                    "not implement (at extensionsRequired)")


def _meshopt_doc(positions, faces, corrupt: bool = False) -> tuple:
    """gltfpack's layout, as (JSON, BIN chunk): float positions (ATTRIBUTES), octahedral normals
    (ATTRIBUTES with the OCTAHEDRAL filter: normalized bytes, KHR_mesh_quantization) and indices
    (TRIANGLES) encoded in buffer 0, the BIN chunk of a .glb; their views in buffer 1, a fallback
    buffer without data. The normals are each triangle grid's (0.6, 0, 0.8)."""
    meshopt = pytest.importorskip("meshopt")
    n, m = len(positions), np.asarray(faces).size
    octahedral = meshopt.encode_filter_oct(np.tile(np.float32([0.6, 0, 0.8, 0]), (n, 1)), 4, 8)
    parts = [(np.ascontiguousarray(positions, np.float32), 12, "ATTRIBUTES", "NONE"),
             (octahedral, 4, "ATTRIBUTES", "OCTAHEDRAL"),
             (np.asarray(faces, np.uint16).reshape(-1), 2, "TRIANGLES", "NONE")]
    blob, views, plain = b"", [], 0
    for k, (values, stride, mode, filter_name) in enumerate(parts):
        encoded = meshopt.encode_gltf_buffer(values, mode)
        if corrupt and k == 0:
            encoded = encoded[:5] + b"\xff" * (len(encoded) - 5)
        count = len(values)
        ext = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(encoded), "byteStride": stride,
               "count": count, "mode": mode, "filter": filter_name}
        views.append({"buffer": 1, "byteOffset": plain, "byteLength": stride * count,
                      **({"byteStride": stride} if mode == "ATTRIBUTES" else {}),
                      "extensions": {"EXT_meshopt_compression": ext}})
        blob += encoded + b"\0" * (-len(encoded) % 4)
        plain += stride * count
    used = ["EXT_meshopt_compression", "KHR_mesh_quantization"]
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": used, "extensionsRequired": used,
           "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}]}],
           "accessors": [{"bufferView": 0, "componentType": FLOAT, "count": n, "type": "VEC3"},
                         {"bufferView": 1, "componentType": BYTE, "normalized": True, "count": n, "type": "VEC3"},
                         {"bufferView": 2, "componentType": USHORT, "count": m, "type": "SCALAR"}],
           "bufferViews": views,
           "buffers": [{"byteLength": len(blob)},
                       {"byteLength": plain, "extensions": {"EXT_meshopt_compression": {"fallback": True}}}]}
    return doc, blob


def _write_meshopt(tmp_path, doc: dict, blob: bytes, glb: bool) -> str:
    """The document as a .glb (the encoded bytes its BIN chunk) or a .gltf (a data: URI)."""
    if not glb:
        doc = {**doc, "buffers": [{**doc["buffers"][0], "uri": _data_uri(blob)}, doc["buffers"][1]]}
        path = tmp_path / "m.gltf"
        path.write_text(json.dumps(doc))
        return str(path)
    import struct
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    path = tmp_path / "m.glb"
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)
    return str(path)


def _grid(k: int = 6):
    """A k x k grid of vertices (2 (k-1)^2 triangles), bumped in z so that nothing is flat."""
    y, x = np.mgrid[0:k, 0:k]
    positions = np.stack([x.ravel(), y.ravel(), 0.1 * np.sin(x.ravel() + 2 * y.ravel())], axis=1).astype(np.float32)
    corner = [j * k + i for j in range(k - 1) for i in range(k - 1)]  # lower-left corner of each quad
    quads = [(c, c + 1, c + k + 1, c + k) for c in corner]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return positions, faces


def _rotation_free(corners: np.ndarray) -> list:
    """Triangles (n, 3, 3) in order, each as the rotation of its corners that starts at the
    smallest one (the winding kept), rounded to 1e-6."""
    out = []
    for triangle in np.round(corners, 6).tolist():
        start = triangle.index(min(triangle))
        out.append(tuple(map(tuple, triangle[start:] + triangle[:start])))
    return out


@pytest.mark.parametrize("glb", [False, True])
def test_meshopt_compressed_file_decodes_to_the_mesh_it_encodes(tmp_path, glb):
    """meshopt's encoder makes the file (.gltf, or .glb with the encoded bytes in its BIN chunk):
    the loaded triangles are the float mesh's, exactly (the vertex codec is lossless; the index
    codec keeps each triangle and its winding, but may rotate its corners), and the octahedral
    normals (0.6, 0, 0.8) to their 8-bit quantization; corrupt data is one error naming the view."""
    positions, faces = _grid()
    scene = _load(_write_meshopt(tmp_path, *_meshopt_doc(positions, faces), glb))
    assert _rotation_free(_triangle_corners(scene)) == _rotation_free(positions.astype(np.float64)[faces])
    np.testing.assert_allclose(scene.shading_normal.reshape(-1, 3), np.tile([0.6, 0, 0.8], (3 * len(faces), 1)),
                               atol=0.01)
    with pytest.raises(pathtracer.SceneError, match=r"cannot decode the compressed view .*\(at bufferViews\[0\]"
                                                    r"\.extensions\.EXT_meshopt_compression\)"):
        pathtracer.load_scene(_write_meshopt(tmp_path, *_meshopt_doc(positions, faces, corrupt=True), glb))


def test_meshopt_view_larger_than_its_buffer_view_is_refused_before_decoding(tmp_path):
    positions, faces = _grid()
    doc, blob = _meshopt_doc(positions, faces)
    doc["bufferViews"][0]["extensions"]["EXT_meshopt_compression"]["count"] = 10 ** 6
    with pytest.raises(pathtracer.SceneError, match=r"count 1000000 x byteStride 12 = 12,000,000 bytes is more than "
                                                    r"the view's byteLength 432 \(at bufferViews\[0\]"):
        pathtracer.load_scene(_write_meshopt(tmp_path, doc, blob, False))


def _draco_doc(positions, faces, colours) -> dict:
    """A Draco primitive (made by DracoPy's encoder): POSITION and COLOR_0 (normalized unsigned
    byte) in the bitstream, their accessors without buffer views (extensionsRequired)."""
    draco = pytest.importorskip("DracoPy")
    blob = draco.encode(positions, faces, colors=colours, quantization_bits=16, preserve_order=True)
    n = len(positions)
    ids = {a["attribute_type"]: a["unique_id"] for a in draco.decode(blob).attributes}  # 0: position, 2: colour
    return {"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_draco_mesh_compression"],
            "extensionsRequired": ["KHR_draco_mesh_compression"], "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1}, "indices": 2, "extensions": {
                "KHR_draco_mesh_compression": {"bufferView": 0,
                                               "attributes": {"POSITION": ids[0], "COLOR_0": ids[2]}}}}]}],
            "accessors": [{"componentType": FLOAT, "count": n, "type": "VEC3"},
                          {"componentType": UBYTE, "normalized": True, "count": n, "type": "VEC4"},
                          {"componentType": USHORT, "count": faces.size, "type": "SCALAR"}],
            "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
            "buffers": [{"byteLength": len(blob), "uri": _data_uri(blob)}]}


def test_draco_compressed_file_decodes_to_the_mesh_it_encodes(tmp_path):
    """DracoPy's encoder makes the file: the loaded triangles are the mesh's to Draco's 16-bit
    position quantization step, and the vertex colours (lossless) exactly its codes / 255."""
    positions, faces = _grid()
    colours = np.stack([np.arange(36) * 7 % 256, np.arange(36) * 3, 255 - np.arange(36), np.full(36, 200)],
                       axis=1).astype(np.uint8)
    path = tmp_path / "d.gltf"
    path.write_text(json.dumps(_draco_doc(positions, faces, colours)))
    scene = _load(str(path))
    step = np.ptp(positions) / (2 ** 16 - 1)
    np.testing.assert_allclose(_triangle_corners(scene), positions.astype(np.float64)[faces], atol=step)
    np.testing.assert_array_equal(scene.color.reshape(-1, 3, 4), (colours / 255).astype(np.float32)[faces])


def test_draco_data_that_does_not_decode_or_match_is_one_error(tmp_path):
    positions, faces = _grid()
    doc = _draco_doc(positions, faces, np.full((36, 4), 9, np.uint8))
    doc["accessors"][0]["count"] = 35
    doc["accessors"][1]["count"] = 35
    path = tmp_path / "d.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(pathtracer.SceneError, match=r"decoded 36 elements of 3 components; accessor 0 has 35 of 3"):
        pathtracer.load_scene(str(path))
    doc = _draco_doc(positions, faces, np.full((36, 4), 9, np.uint8))
    doc["buffers"][0]["uri"] = _data_uri(b"DRACO" + b"\0" * (doc["buffers"][0]["byteLength"] - 5))
    path.write_text(json.dumps(doc))
    with pytest.raises(pathtracer.SceneError, match=r"cannot decode the Draco data .*\(at meshes\[0\]\.primitives\[0\]"
                                                    r"\.extensions\.KHR_draco_mesh_compression\)"):
        pathtracer.load_scene(str(path))


@pytest.mark.parametrize("extension", ["KHR_draco_mesh_compression", "EXT_meshopt_compression"])
def test_compressed_data_without_fallback_is_decoded_when_only_used(tmp_path, extension):
    """Some exporters list the extension as used only, with no uncompressed fallback (COLLADA2GLTF's
    Draco files: accessors without buffer views; a meshopt fallback buffer without data): the
    compressed data is decoded all the same."""
    positions, faces = _grid()
    if extension == "KHR_draco_mesh_compression":
        doc = _draco_doc(positions, faces, np.full((36, 4), 9, np.uint8))
        path = tmp_path / "d.gltf"
        path.write_text(json.dumps(doc | {"extensionsRequired": []}))
        path = str(path)
    else:
        doc, blob = _meshopt_doc(positions, faces)
        path = _write_meshopt(tmp_path, doc | {"extensionsRequired": ["KHR_mesh_quantization"]}, blob, False)
    corners, expected = _triangle_corners(_load(path)), positions.astype(np.float64)[faces]
    if extension == "KHR_draco_mesh_compression":  # to the 16-bit quantization step
        np.testing.assert_allclose(corners, expected, atol=np.ptp(positions) / (2 ** 16 - 1))
    else:
        assert _rotation_free(corners) == _rotation_free(expected)


@pytest.mark.parametrize("extension, module", [("KHR_draco_mesh_compression", "DracoPy"),
                                               ("EXT_meshopt_compression", "meshopt")])
def test_compressed_data_without_fallback_or_decoder_names_the_pip_install(tmp_path, monkeypatch, extension, module):
    """The same files (their compressed bytes are never read) without the decoder: one error
    naming the extension and the pip install, not 'no triangles' or 'the buffer has no uri'."""
    monkeypatch.setattr(gltf_schema, "decoder_installed", lambda name: False)
    doc = Doc()
    prim = doc.primitive()
    if extension == "KHR_draco_mesh_compression":
        for accessor in (prim["attributes"]["POSITION"], prim["indices"]):
            del doc.json["accessors"][accessor]["bufferView"]
        prim["extensions"] = {extension: {"bufferView": 0, "attributes": {"POSITION": 0}}}
        at = r"meshes\[0\]\.primitives\[0\]"
    else:
        doc.json["bufferViews"][0].update(buffer=1, extensions={extension: {
            "buffer": 0, "byteLength": 4, "byteStride": 12, "count": 4, "mode": "ATTRIBUTES"}})
        at = r"bufferViews\[0\]"
    doc.json["extensionsUsed"] = [extension]
    path = doc.write(tmp_path)
    saved = json.loads(open(path).read())
    saved["buffers"].append({"byteLength": 48, "extensions": {"EXT_meshopt_compression": {"fallback": True}}})
    open(path, "w").write(json.dumps(saved))
    with pytest.raises(pathtracer.SceneError, match=rf"the data is {extension} compressed, without an uncompressed "
                                                    rf"fallback, and its decoder {module} is not installed \(pip "
                                                    rf"install 'pathtracer\[compressed\]' adds it\) \(at {at}"
                                                    rf"\.extensions\.{extension}\)"):
        pathtracer.load_scene(path)
