"""KHR_materials_diffuse_transmission: the Lambertian transmission lobe of the glTF base
(gltf_base._diffuse_btdf, the fourth component of GltfTransmission and GltfLayered), as the BSDF
tests check every lobe (chi-square of the sampled directions, the conventions, the white furnace),
plus what the extension says of it and what the loader and the integrator do with it."""
from __future__ import annotations

import numpy as np
import pytest

import pathtracer
from pathtracer.materials.gltf_layered import GltfLayered
from pathtracer.materials.gltf_base import GltfTransmission
from pathtracer.materials.registry import KIND_GLTF, KIND_GLTF_TRANSMISSION
from tests.materials.test_lobes import ANGLES, _params, _wo, check_chi2, check_conventions, check_furnace

CASES = {
    "dt-only": (GltfTransmission, {"roughness": 0.4, "diffuse_transmission": 0.6, "dt_color": (0.9, 0.5, 0.2)}),
    "dt-full-metal-half": (GltfTransmission, {"roughness": 0.3, "diffuse_transmission": 1.0, "metallic": 0.5}),
    "dt+thin-transmission": (GltfTransmission, {"roughness": 0.5, "transmission": 0.5, "thin": 1.0,
                                                "diffuse_transmission": 0.8}),
    "dt-volume-inside": (GltfTransmission, {"roughness": 0.5, "transmission": 0.3, "thin": 0.0,
                                            "diffuse_transmission": 0.7, "_entering": False}),
    "dt-under-coat-and-sheen": (GltfLayered, {"roughness": 0.4, "clearcoat": 1.0, "clearcoat_roughness": 0.2,
                                              "sheen_color": (0.5, 0.5, 0.5), "sheen_roughness": 0.5,
                                              "diffuse_transmission": 0.5}),
}
SIGNIFICANCE = 1 - 0.99 ** (1 / (len(ANGLES) * len(CASES)))


@pytest.mark.parametrize("theta", ANGLES)
@pytest.mark.parametrize("name", list(CASES))
def test_chi2_sampling_matches_density(name, theta):
    lobe, values = CASES[name]
    check_chi2(lobe, values, theta, SIGNIFICANCE, seed=9001)


@pytest.mark.parametrize("name", list(CASES))
def test_weight_is_f_cos_over_p_in_every_convention(name):
    check_conventions(*CASES[name])


@pytest.mark.parametrize("theta", [0.0, 45.0, 80.0, 89.0])
@pytest.mark.parametrize("dt", [0.3, 1.0])
def test_white_furnace_is_one_whatever_the_share_transmitted(theta, dt):
    """White base and transmission colour, metallic 0, no specular transmission: reflection
    (1 - d)(1 - E_s), diffuse transmission d (1 - E_s) and the specular E_s add up to 1 (the
    quadrature of f |cos| over the sphere agrees)."""
    values = {"albedo": (1.0, 1.0, 1.0), "roughness": 0.5, "diffuse_transmission": dt}
    mean, err = check_furnace(GltfTransmission, values, theta, quadrature=theta < 89)
    assert np.all(np.abs(mean - 1) < 5 * err + 2.5e-3), (mean, err)


def test_the_transmitted_share_is_d_c_times_what_passes_the_specular_layer():
    """Albedo below the surface = (1 - t) d c (1 - E_s(wo)): with the base black all of the
    diffuse part's light goes through, tinted by the colour, per channel."""
    values = {"albedo": (0.0, 0.0, 0.0), "roughness": 0.6, "diffuse_transmission": 0.5, "dt_color": (1.0, 0.5, 0.25),
              "transmission": 0.2, "thin": 1.0}
    n = 400_000
    P = _params(GltfTransmission, n, **values)
    rng = np.random.default_rng(11)
    wo = _wo(30.0, n)
    sample = GltfTransmission.sample(P, wo, rng.random((3, n), dtype=np.float32), np.ones(n, bool))
    below = (sample.wi[2] < 0) & ~sample.invalid
    # the samples below the surface: weight f |cos| / p_sa of the mixture; their sum / n is the albedo below
    f_cos = GltfTransmission.eval(P, wo, sample.wi, np.ones(n, bool)) * np.abs(sample.wi[2])
    from pathtracer.core.measures import Convention, density_in
    p = density_in(sample.density, sample.wi[2], Convention.SOLID_ANGLE)
    dt_albedo = np.where(below, f_cos / np.where(p > 0, p, 1), 0).astype(np.float64).mean(axis=1)
    # 1 - E_s(wo) from the lobe's own reflection of a white, non-transmitting copy minus its diffuse part
    from pathtracer.materials.gltf_base import _albedo_wo, _specular_f0
    a, b = _albedo_wo(P, wo[:, :1], GltfTransmission._ggx(P.map(lambda v: v[..., :1])))[:2]
    f0, weight = _specular_f0(P.map(lambda v: v[..., :1]))
    rest = 1 - weight * (float(np.max(f0)) * a + b)
    expected = (1 - 0.2) * 0.5 * np.array([1.0, 0.5, 0.25]) * float(rest[0])
    # the specular transmission adds t base (1 - F) T below: 0 for a black base
    assert np.all(np.abs(dt_albedo - expected) < 4e-3), (dt_albedo, expected)


def test_no_diffuse_transmission_is_the_transmission_lobe_bit_for_bit():
    """d = 0 on every lane (the column present) gives the same f, densities and samples as
    without the columns: the extension off costs nothing but its gathers."""
    rng = np.random.default_rng(3)
    m = 20_000
    values = {"roughness": 0.5, "transmission": 0.5, "thin": 1.0}
    P0 = _params(GltfTransmission, m, **values)
    P1 = _params(GltfTransmission, m, **values, diffuse_transmission=0.0)
    wo = _wo(40.0, m)
    u = rng.random((3, m), dtype=np.float32)
    e = np.ones(m, bool)
    s0, s1 = GltfTransmission.sample(P0, wo, u, e), GltfTransmission.sample(P1, wo, u, e)
    assert np.array_equal(s0.wi, s1.wi) and np.array_equal(s0.invalid, s1.invalid)
    assert np.allclose(s0.f, s1.f, rtol=0, atol=0)


def _leaf_doc(dt: float, behind: bool):
    """A unit square leaf (two triangles, normal +z) at z = 0 seen from above (camera at z = 2),
    lit by a small emissive square at z = -1 facing +z (behind the leaf) or at z = 1 facing -z
    (in front of it, beside the camera's line of sight)."""
    import base64
    import json
    leaf = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    s, z = 0.3, (-1.0 if behind else 1.0)
    lamp = np.array([[-s, -s, z], [s, -s, z], [s, s, z], [-s, -s, z], [s, s, z], [-s, s, z]], np.float32)
    if not behind:
        lamp = lamp[[0, 2, 1, 3, 5, 4]]  # facing -z
        lamp[:, 0] += 1.6  # out of the camera's view
    blob = leaf.tobytes() + lamp.tobytes()
    material = {"pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.8, 0.2, 1], "metallicFactor": 0.0},
                "extensions": {"KHR_materials_diffuse_transmission": {
                    "diffuseTransmissionFactor": dt, "diffuseTransmissionColorFactor": [1.0, 0.2, 0.1]}}}
    return json.dumps({
        "asset": {"version": "2.0"}, "extensionsUsed": ["KHR_materials_diffuse_transmission"], "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [{"mesh": 0}, {"mesh": 1}, {"camera": 0, "translation": [0, 0, 2]}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.01}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]},
                   {"primitives": [{"attributes": {"POSITION": 1}, "material": 1}]}],
        "materials": [material, {"emissiveFactor": [1, 1, 1],
                                 "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 20}}}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 6, "type": "VEC3",
                       "min": [-1, -1, 0], "max": [1, 1, 0]},
                      {"bufferView": 1, "componentType": 5126, "count": 6, "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteLength": 72}, {"buffer": 0, "byteOffset": 72, "byteLength": 72}],
        "buffers": [{"byteLength": 144, "uri": "data:application/octet-stream;base64," +
                     base64.b64encode(blob).decode()}],
    })


@pytest.mark.parametrize("dt", [0.0, 0.6])
def test_a_leaf_lit_from_behind_glows_in_its_transmission_colour_and_nee_finds_the_lamp(tmp_path, dt):
    """Lamp behind the leaf: with d = 0.6 the leaf shows (1, 0.2, 0.1)-tinted light, red > green,
    and next-event estimation through it converges to what BSDF sampling alone gives (the same
    mean with MIS; a missing light sample below would lose most of it); with d = 0 it is dark."""
    path = tmp_path / "leaf.gltf"
    path.write_text(_leaf_doc(dt, behind=True))
    scene = pathtracer.load_scene(str(path))
    kind = KIND_GLTF_TRANSMISSION if dt > 0 else KIND_GLTF
    assert scene.materials.kind[0] == kind
    from pathtracer.integrator.path import PathIntegrator
    from pathtracer.render.settings import RenderSettings
    assert PathIntegrator(scene, RenderSettings()).through_material[0] == (dt > 0)  # NEE below it too
    r = pathtracer.render(scene, 16, 16, spp=256, max_depth=3, seed=1)
    centre = r.image[4:12, 4:12].reshape(-1, 3).mean(axis=0)
    if dt == 0:
        assert centre.max() == 0
        return
    assert centre[0] > 3 * centre[1] > 0, centre
    # BSDF sampling only (NEE through the surface off): the same expectation
    from pathtracer.integrator import path as integrator
    old = integrator.NEE_THROUGH_TRANSMISSION
    integrator.NEE_THROUGH_TRANSMISSION = False
    try:
        b = pathtracer.render(scene, 16, 16, spp=4096, max_depth=3, seed=2)
    finally:
        integrator.NEE_THROUGH_TRANSMISSION = old
    bsdf_only = b.image[4:12, 4:12].reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(centre, bsdf_only, rtol=0.05)


def test_a_material_without_diffuse_transmission_gathers_no_columns_for_it():
    """The transmission test scene (no KHR_materials_diffuse_transmission): the integrator's
    columns for the transmission kind leave the extension's out."""
    from pathtracer.integrator.path import PathIntegrator
    from pathtracer.render.settings import RenderSettings
    from tests.conftest import shared_scene
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = pathtracer.load_scene(shared_scene("TransmissionTest/TransmissionTest.glb"))
    it = PathIntegrator(scene, RenderSettings())
    cols = it.queues.columns[GltfTransmission]
    assert "transmission" in cols and "diffuse_transmission" not in cols


def test_the_loader_reads_the_factors_and_the_textures_channels(tmp_path):
    """diffuseTransmissionTexture's alpha multiplies the factor (linear), the colour texture's RGB
    (sRGB-decoded) the colour, as the extension says; the material becomes gltf-transmission."""
    import base64
    import io
    import json
    from PIL import Image
    from pathtracer.materials.params import params
    buf = io.BytesIO()
    Image.new("RGBA", (2, 2), (255, 128, 0, 128)).save(buf, format="PNG")
    png = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0.5, 0.5]] * 3, np.float32)
    blob = tri.tobytes() + uv.tobytes()
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "material": 0}]}],
        "materials": [{"extensions": {"KHR_materials_diffuse_transmission": {
            "diffuseTransmissionFactor": 0.8, "diffuseTransmissionTexture": {"index": 0},
            "diffuseTransmissionColorFactor": [0.5, 1.0, 1.0], "diffuseTransmissionColorTexture": {"index": 0}}}}],
        "textures": [{"source": 0}], "images": [{"uri": png}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 24}],
        "buffers": [{"byteLength": 60, "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    }
    path = tmp_path / "dt.gltf"
    path.write_text(json.dumps(doc))
    scene = pathtracer.load_scene(str(path))
    assert scene.materials.kind[0] == KIND_GLTF_TRANSMISSION
    assert scene.materials.transmission[0] == 0 and scene.materials.diffuse_transmission[0] == np.float32(0.8)
    one = np.zeros(1, np.int64)
    P = params(scene, ("diffuse_transmission", "dt_color"), one.astype(np.int32), one, np.float32([0.3]),
               np.float32([0.3]))
    assert P.diffuse_transmission[0] == pytest.approx(0.8 * 128 / 255, abs=2e-3)
    srgb_128 = ((128 / 255 + 0.055) / 1.055) ** 2.4
    np.testing.assert_allclose(P.dt_color[:, 0], [0.5 * 1.0, 1.0 * srgb_128, 0.0], atol=2e-3)
