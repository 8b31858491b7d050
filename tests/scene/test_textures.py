"""Texture lookups: exact texel values, sRGB decoding, wrap modes, transforms, glTF end to end."""
import base64
import io
import json

import numpy as np
import pytest

import pathtracer
from pathtracer.scene.textures import CLAMP, MIRROR, REPEAT, Texture, srgb_to_linear
from pathtracer.io.images import decode_image


def _grid_texture(wrap_s=REPEAT, wrap_t=REPEAT):
    texels = np.arange(4 * 3 * 1, dtype=np.float32).reshape(3, 4, 1)  # H=3, W=4
    return Texture(texels, wrap_s, wrap_t)


def _uv_of(i, j, w=4, h=3):
    """uv of the centre of texel (column i, row j)."""
    return np.array([[(i + 0.5) / w, (j + 0.5) / h]], np.float32)


def test_texel_centres_return_exact_values():
    tex = _grid_texture()
    for j in range(3):
        for i in range(4):
            assert tex.lookup(_uv_of(i, j))[0, 0] == tex.texels[j, i, 0]


def test_bilinear_halfway_between_texels():
    tex = _grid_texture()
    uv = np.array([[1.0 / 4, 0.5 / 3]], np.float32)  # between columns 0 and 1 of row 0
    assert tex.lookup(uv)[0, 0] == pytest.approx(0.5)


@pytest.mark.parametrize("mode, expected", [(REPEAT, 3.0), (CLAMP, 0.0), (MIRROR, 0.0)])
def test_wrap_modes_left_of_the_image(mode, expected):
    """Texel centre of column -1: repeat -> column 3, clamp -> column 0, mirror -> column 0."""
    tex = _grid_texture(wrap_s=mode)
    assert tex.lookup(_uv_of(-1, 0))[0, 0] == expected


@pytest.mark.parametrize("mode, expected", [(REPEAT, 1.0), (CLAMP, 3.0), (MIRROR, 2.0)])
def test_wrap_modes_right_of_the_image(mode, expected):
    """Column 5 (two past the last): repeat -> 1, clamp -> 3, mirror -> 2."""
    tex = _grid_texture(wrap_s=mode)
    assert tex.lookup(_uv_of(5, 0))[0, 0] == expected


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 1000, 1024, 4096])
def test_wrapped_indices_are_the_modulo_definitions_for_every_size(n):
    """_wrap (a bit mask for power-of-two sizes) against the definitions: repeat i mod n, mirror
    the period 2n folded back, clamp to [0, n - 1], for negative, in-range and far indices."""
    from pathtracer.scene.textures import _wrap
    i = np.concatenate([np.arange(-3 * n - 2, 3 * n + 3), [-(2 ** 40) - 1, 2 ** 40 + 7]]).astype(np.int64)
    np.testing.assert_array_equal(_wrap(i, n, REPEAT), i % n)
    period = i % (2 * n)
    np.testing.assert_array_equal(_wrap(i, n, MIRROR), np.where(period < n, period, 2 * n - 1 - period))
    np.testing.assert_array_equal(_wrap(i, n, CLAMP), np.minimum(np.maximum(i, 0), n - 1))


def test_nearest_filter_returns_the_texel_the_point_falls_in():
    """magFilter NEAREST: any point inside texel (i, j), near its edges too, gives that texel's
    value exactly; outside the image the wrap modes pick the texel (repeat, clamp)."""
    texels = np.arange(4 * 3 * 1, dtype=np.float32).reshape(3, 4, 1)
    tex = Texture(texels, REPEAT, CLAMP, nearest=True)
    for j in range(3):
        for i in range(4):
            for du, dv in ((0.01, 0.01), (0.99, 0.5), (0.5, 0.99)):
                uv = np.array([[(i + du) / 4, (j + dv) / 3]], np.float32)
                assert tex.lookup(uv)[0, 0] == texels[j, i, 0]
    uv = np.array([[-0.1 / 4, 0.5 / 3], [4.2 / 4, -0.5], [1.5 / 4, 9.0]], np.float32)
    np.testing.assert_array_equal(tex.lookup(uv)[:, 0], [3.0, 0.0, 9.0])  # (3, 0), (0, 0), (1, 2)
    assert Texture(texels).lookup(np.array([[0.99 / 4, 0.5 / 3]], np.float32))[0, 0] != texels[0, 0, 0]  # bilinear blends


def test_gltf_mag_filter_nearest_keeps_texels_flat(tmp_path):
    """A 2x2 texture over a quad that fills a 4x4 image: with magFilter NEAREST every sample of
    pixel (0, 1) falls in the top-left texel (red, exactly); the default (bilinear) blends it."""
    rgba = np.array([[[255, 0, 0, 255], [0, 0, 255, 255]], [[0, 255, 0, 255], [255, 255, 255, 255]]], np.uint8)
    nearest = _render_emission(_textured_quad_gltf(tmp_path, rgba, {"index": 0}, {"magFilter": 9728}))
    np.testing.assert_array_equal(nearest[0, 1], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(nearest[1, 1], [1.0, 0.0, 0.0])
    linear = _render_emission(_textured_quad_gltf(tmp_path, rgba, {"index": 0}, {"magFilter": 9729}))
    assert linear[1, 1, 2] > 0.01  # blue from the texel to its right


def test_srgb_decoding():
    np.testing.assert_allclose(srgb_to_linear(np.array([0.0, 0.04045, 0.5, 1.0])),
                               [0.0, 0.04045 / 12.92, ((0.5 + 0.055) / 1.055) ** 2.4, 1.0], rtol=1e-12)


def _png(rgba):
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(np.asarray(rgba, np.uint8), "RGBA").save(buffer, format="PNG")
    return buffer.getvalue()


def test_decode_png_keeps_8bit_values():
    """8-bit images stay 8-bit codes; lookups decode them (sRGB colour, linear alpha) exactly."""
    rgba = np.array([[[255, 0, 128, 255], [1, 2, 3, 4]]], np.uint8)
    out = decode_image(_png(rgba), "test")
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, rgba)
    tex = Texture(out, CLAMP, CLAMP, srgb=True)
    got = tex.lookup(np.array([[0.25, 0.5], [0.75, 0.5]], np.float32))
    expected = np.concatenate([srgb_to_linear(rgba[0, :, :3] / 255.0), rgba[0, :, 3:] / 255.0], axis=1)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def _textured_quad_gltf(tmp_path, image_rgba, texture_info, sampler=None, factor=(1, 1, 1, 1), material=None,
                        tangent=None):
    """A unit quad (z = 0, facing +z) with uv (0,0) at its top-left, emissive with a texture
    (or with the given material, whose textures refer to texture 0)."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = pos.tobytes() + uv.tobytes() + idx.tobytes()
    if tangent is not None:
        blob += b"\0" * 4 + np.tile(np.float32(tangent), (4, 1)).tobytes()  # at offset 96
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [material or {"pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, 1]},
                                   "emissiveFactor": list(factor[:3]), "emissiveTexture": texture_info}],
        "textures": [{"source": 0, **({"sampler": 0} if sampler else {})}],
        "samplers": [sampler] if sampler else [],
        "images": [{"uri": "data:image/png;base64," + base64.b64encode(_png(image_rgba)).decode()}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    }
    if tangent is not None:
        doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = 3
        doc["accessors"].append({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"})
        doc["bufferViews"].append({"buffer": 0, "byteOffset": 96, "byteLength": 64})
        doc["buffers"][0]["byteLength"] = len(blob)
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    path = tmp_path / "quad.gltf"
    path.write_text(json.dumps(doc))
    return str(path)


def _render_emission(path, width=4, height=4):
    from pathtracer.scene.camera import Camera
    scene = pathtracer.load_scene(path)
    cam = Camera(position=np.array([0.5, 0.5, 2.0]), forward=np.array([0, 0, -1.0]),
                 up=np.array([0, 1.0, 0]), fov_y=2 * np.degrees(np.arctan(0.25)))  # sees exactly the quad
    return pathtracer.render(scene, width, height, spp=64, max_depth=1, camera=cam).image


def test_emissive_texture_is_srgb_decoded_and_oriented(tmp_path):
    """A 2x2 texture: top-left red (sRGB 255), top-right sRGB 128 grey. The top-left image quadrant
    shows the top-left texel (uv (0,0) is the image's top-left), linearised."""
    rgba = np.array([[[255, 0, 0, 255], [128, 128, 128, 255]],
                     [[0, 0, 255, 255], [0, 255, 0, 255]]], np.uint8)
    image = _render_emission(_textured_quad_gltf(tmp_path, rgba, {"index": 0}, {"magFilter": 9728, "wrapS": 33071, "wrapT": 33071}))
    # pixel centres at 1/8 and 3/8 of the quad stay within a texel's flat region only at the
    # corners; compare the outer corner pixels, which bilinear-clamp to the corner texels
    np.testing.assert_allclose(image[0, 0], [1, 0, 0], atol=0.15)
    grey = srgb_to_linear(128 / 255)
    assert image[0, 3, 0] == pytest.approx(grey, abs=0.08) and image[0, 3, 1] == pytest.approx(grey, abs=0.08)
    assert image[3, 0, 2] > 0.8 and image[3, 3, 1] > 0.8


def test_texture_transform_offset_and_scale(tmp_path):
    """KHR_texture_transform scale 0.5 offset (0.5, 0): the quad shows the right half of the image."""
    rgba = np.zeros((1, 2, 4), np.uint8)
    rgba[..., 3] = 255
    rgba[0, 1, 1] = 255  # right texel green, left black
    info = {"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0], "scale": [0.5, 1]}}}
    image = _render_emission(_textured_quad_gltf(tmp_path, rgba, info, {"wrapS": 33071, "wrapT": 33071}))
    assert image[:, :, 1].min() > 0.5 and image[:, :, 0].max() == 0


@pytest.mark.parametrize("tangent, axis", [(None, 0), ((0.0, 1.0, 0.0, 1.0), 1)], ids=["uv-derivatives", "file-TANGENT"])
def test_normal_map_tilts_the_shading_normal(tmp_path, tangent, axis):
    """A constant normal map encoding n = (sin t, 0, cos t) in tangent space: a directional light
    along the tilted normal gives the full albedo/pi E, not E cos t. T = +x from the uvs, or +y
    from a TANGENT attribute (0, 1, 0, 1), which then wins."""
    from pathtracer.integrator.path import PathIntegrator
    from pathtracer.render.settings import RenderSettings
    from pathtracer.scene.lights import DIRECTIONAL, PunctualLights
    t = np.radians(35)
    texel = np.round((np.array([np.sin(t), 0.0, np.cos(t)]) * 0.5 + 0.5) * 255).astype(np.uint8)
    rgba = np.concatenate([texel, [255]])[None, None, :].repeat(2, 0).repeat(2, 1)
    material = {"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicFactor": 0.0,
                                         "roughnessFactor": 1.0},
                "normalTexture": {"index": 0}}
    scene = pathtracer.load_scene(_textured_quad_gltf(tmp_path, rgba, None, material=material, tangent=tangent))
    decoded = (texel / 255.0) * 2 - 1
    decoded /= np.linalg.norm(decoded)
    if axis == 1:  # tangent space x is world +y
        decoded = decoded[[1, 0, 2]]
    results = []
    for direction in (-decoded, np.array([0, 0, -1.0])):
        scene.lights = PunctualLights([DIRECTIONAL], [[0, 0, 0]], [direction], [[1.0, 1.0, 1.0]], [1.0], [0.7], [np.inf])
        integrator = PathIntegrator(scene, RenderSettings(max_depth=2))
        origin = np.tile(np.float32([[0.5, 0.5, 1.0]]) - scene.center.astype(np.float32), (4000, 1))
        direction_in = np.tile(np.float32([[0, 0, -1]]), (4000, 1))
        results.append(integrator.trace(origin.T, direction_in.T, np.random.default_rng(0)).T.astype(np.float64).mean(axis=0))
    along_normal, along_geometric = results
    # the glTF BRDF with roughness 1 is not exactly Lambertian: compare the ratio, which is
    # cos(tilt) for a diffuse response (the specular part is small at roughness 1, F0 0.04)
    ratio = along_geometric[0] / along_normal[0]
    assert ratio == pytest.approx(decoded[2], rel=0.05), (ratio, decoded[2])
    assert along_normal[0] > along_geometric[0]


def _alpha_scene(tmp_path, rgba, mode, factor_alpha=1.0, cutoff=0.5):
    """The textured quad as an alpha-tested/blended black occluder at z = 0, in front of an
    emitter of radiance 1 at z = -1 (facing +z)."""
    material = {"pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, factor_alpha], "baseColorTexture": {"index": 0}},
                "alphaMode": mode, "alphaCutoff": cutoff}
    scene = pathtracer.load_scene(_textured_quad_gltf(tmp_path, rgba, None, {"wrapS": 33071, "wrapT": 33071},
                                                      material=material))
    from pathtracer.scene.scene import CornerData, build_scene
    from pathtracer.scene.materials import Materials
    corners = scene.corners().astype(np.float64) + scene.center
    back = np.array([[[-5, -5, -1], [5, -5, -1], [5, 5, -1]], [[-5, -5, -1], [5, 5, -1], [-5, 5, -1]]], float)
    rows = [{"name": "quad", "kind": scene.materials.kind[0], "albedo": (0, 0, 0), "alpha": factor_alpha,
             "alpha_mode": scene.materials.alpha_mode[0], "alpha_cutoff": cutoff,
             "base_tex": (0, 0, (1, 0, 0, 0, 1, 0))},
            {"name": "lamp", "albedo": (0, 0, 0), "emission": (1, 1, 1)}]
    uv = np.concatenate([scene.uv[0].reshape(-1, 3, 2), np.zeros((2, 3, 2))])
    return build_scene(np.concatenate([corners, back]), np.array([0, 0, 1, 1]), Materials.from_rows(rows), [],
                       corner_data=CornerData(uvs={0: uv}), textures=scene.textures)


def test_alpha_mask_lets_light_through_the_cut_out_part(tmp_path):
    rgba = np.zeros((1, 2, 4), np.uint8)
    rgba[0, 0, 3] = 255  # left half opaque, right half transparent (alpha 0)
    image = _render_emission_scene(_alpha_scene(tmp_path, rgba, "MASK"))
    assert np.all(image[:, 0] == 0) and np.all(image[:, 3] == 1)


def test_alpha_blend_transmits_one_minus_alpha_on_average(tmp_path):
    rgba = np.full((1, 1, 4), 255, np.uint8)
    image = _render_emission_scene(_alpha_scene(tmp_path, rgba, "BLEND", factor_alpha=0.25), spp=256)
    assert image.mean() == pytest.approx(0.75, abs=0.02)


def _render_emission_scene(scene, spp=16):
    from pathtracer.scene.camera import Camera
    cam = Camera(position=np.array([0.5, 0.5, 2.0]), forward=np.array([0, 0, -1.0]),
                 up=np.array([0, 1.0, 0]), fov_y=2 * np.degrees(np.arctan(0.25)))
    return pathtracer.render(scene, 4, 4, spp=spp, max_depth=1, camera=cam).image


def test_extension_textures_scale_transmission_and_specular(tmp_path):
    """transmissionTexture R x transmissionFactor; specularTexture A x specularFactor;
    specularColorTexture RGB (sRGB) x specularColorFactor."""
    from pathtracer.materials import params as shading
    rgba = np.full((1, 1, 4), (128, 64, 255, 51), np.uint8)
    ext = {"KHR_materials_transmission": {"transmissionFactor": 0.8, "transmissionTexture": {"index": 0}},
           "KHR_materials_specular": {"specularFactor": 0.5, "specularTexture": {"index": 0},
                                      "specularColorFactor": [1, 1, 1], "specularColorTexture": {"index": 0}}}
    material = {"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}, "extensions": ext}
    scene = pathtracer.load_scene(_textured_quad_gltf(tmp_path, rgba, None, material=material))
    one = np.array([0])
    P = shading.params(scene, ("transmission", "spec_weight", "spec_color"), one, one,
                       np.float32([0.3]), np.float32([0.3]))
    assert P.transmission[0] == pytest.approx(0.8 * 128 / 255, rel=1e-6)
    assert P.spec_weight[0] == pytest.approx(0.5 * 51 / 255, rel=1e-6)
    np.testing.assert_allclose(P.spec_color[:, 0], srgb_to_linear(np.array([128, 64, 255]) / 255.0), rtol=1e-6)
