"""The clearcoat's own normal (KHR_materials_clearcoat clearcoatNormalTexture; without one the coat
has no normal mapping even where the base has): the layered lobe with a coat normal tilted away
from the shading normal (chi-square of sampling, weight = f |cos| / p_sa, density = sample's,
white furnace <= 1, the coat's albedo E_c at wo . n_c), and the shading stage that finds it."""
import dataclasses
import numpy as np
import pytest

from pathtracer.materials import albedo
from pathtracer.materials.gltf_layered import GltfLayered
from pathtracer.materials.base import sample_in
from pathtracer.core.measures import Convention
from pathtracer.core.vector import orthonormal_basis
from pathtracer.materials.frames import ShadingFrames
from pathtracer.materials.params import Parameters

from tests.materials.test_lobes import _params, _wo, check_chi2, check_conventions, check_furnace, furnace
from tests.io.gltf.test_extensions import _load, _material_doc

ANGLES = [0.0, 30.0, 60.0, 89.0]
SIGNIFICANCE = 1 - 0.99 ** (1 / len(ANGLES))  # Sidak: 1% for the family


def _unit(theta_deg, phi_deg):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], np.float32)


def tilted(normal):
    """GltfLayered with P.coat_normal = `normal` (local frame) on every lane, as the
    integrator supplies it (frames.ShadingFrames.coat_normals)."""
    def with_normal(P):
        m = P.albedo.shape[-1]
        return dataclasses.replace(P, coat_normal=np.repeat(np.asarray(normal, np.float32)[:, None], m, axis=1))

    class Tilted(GltfLayered):
        @staticmethod
        def sample(P, wo, u, entering):
            return GltfLayered.sample(with_normal(P), wo, u, entering)

        @staticmethod
        def eval(P, wo, wi, entering):
            return GltfLayered.eval(with_normal(P), wo, wi, entering)

        @staticmethod
        def density(P, wo, wi, entering):
            return GltfLayered.density(with_normal(P), wo, wi, entering)
    return Tilted


TILT = _unit(25.0, 40.0)  # 25 degrees from the shading normal, towards azimuth 40 (wo lies at azimuth 0)
COATED = {"albedo": (0.7, 0.5, 0.3), "roughness": 0.6, "clearcoat": 1.0, "clearcoat_roughness": 0.2}


@pytest.mark.parametrize("theta", ANGLES)
def test_tilted_coat_chi2_sampling_matches_density(theta):
    check_chi2(tilted(TILT), COATED, theta, SIGNIFICANCE, seed=9101)


def test_tilted_coat_weight_is_f_cos_over_p_sa_and_density_is_samples():
    check_conventions(tilted(TILT), COATED)


@pytest.mark.parametrize("theta", [0.0, 30.0, 60.0, 80.0, 89.0])
@pytest.mark.parametrize("name, values", [
    ("coat-over-white-dielectric", {"clearcoat": 1.0, "clearcoat_roughness": 0.3, "roughness": 0.5}),
    ("smooth-coat-over-metal", {"clearcoat": 1.0, "clearcoat_roughness": 0.05, "metallic": 1.0, "roughness": 0.3}),
    ("coat+sheen", {"clearcoat": 1.0, "clearcoat_roughness": 0.3, "sheen_color": (1.0, 1.0, 1.0),
                    "sheen_roughness": 0.5, "roughness": 0.4})])
def test_tilted_coat_white_furnace_is_at_most_one(name, values, theta):
    """White colours: <= 1 of what the surface receives, and the sampled albedo equals the
    quadrature of f |cos| where the lobes are wide enough for it."""
    check_furnace(tilted(TILT), {**values, "albedo": (1.0, 1.0, 1.0)}, theta,
                  quadrature=theta < 89 and values["clearcoat_roughness"] > 0.1)


@pytest.mark.parametrize("theta", [0.0, 45.0, 75.0])
def test_the_coat_reflects_its_albedo_at_its_own_normal(theta):
    """Over a base that reflects nothing (black, no specular), the coat alone reflects c E_c(wo . n_c):
    f = c F D G2 / (4 (wo.n_c) wi_z), whose f wi_z is the coat's own cosine-weighted lobe."""
    values = {"albedo": (0.0, 0.0, 0.0), "spec_weight": 0.0, "clearcoat": 0.8, "clearcoat_roughness": 0.4}
    mean, err, _ = furnace(tilted(TILT), values, theta, n=400_000)
    mu = float(np.dot(_wo(theta, 1)[:, 0], TILT))
    a, b = albedo.ggx_albedo(np.float32([mu]), np.float32([0.4 ** 2]))
    expected = 0.8 * (0.04 * a[0] + b[0])
    assert np.all(np.abs(mean - expected) < 5 * err + 2e-3), (mean, expected, err)


def test_wo_below_the_coat_horizon_gets_no_coat_and_no_nan():
    """A coat normal tilted away from wo (wo . n_c < 0, which the shading stage's bending
    prevents, but a lobe must survive): finite weights, no coat reflection, furnace <= 1."""
    away = _unit(40.0, 180.0)
    values = {"albedo": (1.0, 1.0, 1.0), "clearcoat": 1.0, "clearcoat_roughness": 0.3, "roughness": 0.5}
    mean, err, _ = furnace(tilted(away), values, 80.0)
    assert np.all(np.isfinite(mean)) and np.all(mean <= 1 + 4 * err)


def test_coat_normal_along_the_shading_normal_is_the_untilted_coat():
    """coat_normal = (0, 0, 1): the same f and densities as the lobe without one (to rounding)."""
    rng = np.random.default_rng(11)
    m = 20_000
    values = {**COATED, "sheen_color": (0.5, 0.5, 0.5), "sheen_roughness": 0.3}
    P = _params(GltfLayered, m, **values)
    wo = np.stack([_unit(t, p) for t, p in zip(rng.uniform(0, 89, m), rng.uniform(0, 360, m))], axis=1)
    wi = np.stack([_unit(t, p) for t, p in zip(rng.uniform(0, 89, m), rng.uniform(0, 360, m))], axis=1)
    entering = np.ones(m, bool)
    lobe = tilted((0.0, 0.0, 1.0))
    np.testing.assert_allclose(lobe.eval(P, wo, wi, entering), GltfLayered.eval(P, wo, wi, entering), rtol=2e-5, atol=1e-7)
    u = rng.random((3, m), dtype=np.float32)
    for conv in (Convention.SOLID_ANGLE, Convention.PROJECTED):
        a = sample_in(lobe, P, wo, u, conv, entering)
        b = sample_in(GltfLayered, P, wo, u, conv, entering)
        same = np.all(np.abs(a.wi - b.wi) < 1e-4, axis=0)  # the coat's samples turn with its frame
        assert same.mean() > 0.3
        np.testing.assert_allclose(a.density[same], b.density[same], rtol=2e-3)


# ------------------------------------------------------------------------------ shading stage
def _texel(direction):
    """An 8-bit tangent-space normal-map colour for a unit direction (x along T, y along B, z along n)."""
    return tuple(int(round((0.5 + 0.5 * c) * 255)) for c in direction) + (255,)


def _decoded(colour, scale=1.0):
    x, y, z = (2 * c / 255 - 1 for c in colour[:3])
    n = np.array([x * scale, y * scale, z])
    return n / np.linalg.norm(n)


def _coat_normal_world(path):
    """The shading normal and the coat normal (world space) at two points of each quad, seen from above."""
    scene = _load(path)
    geometric = np.ascontiguousarray(scene.normal.T, dtype=np.float32)
    frames = ShadingFrames(scene, geometric)
    prim = np.arange(scene.n_triangles)
    k = len(prim)
    bu, bv = np.full(k, 0.25, np.float32), np.full(k, 0.25, np.float32)
    mat = scene.material[prim]
    direction = np.repeat(np.float32([[0.3], [0.1], [-1.0]]) / np.float32(np.sqrt(1.1)), k, axis=1)
    side = np.ones(k, np.float32)
    normal = geometric[:, prim]
    shade = frames.normal(prim, bu, bv, side, normal, direction, mat) if frames.enabled else normal
    t, b = orthonormal_basis(shade)
    P = Parameters(clearcoat=np.ones(k, np.float32))
    frames.coat_normals(P, (mat, prim, bu, bv), side, normal, direction, (shade, t, b))
    if P.coat_normal is None:
        return scene, shade, shade
    c = P.coat_normal
    return scene, shade, t * c[0] + b * c[1] + shade * c[2]


def test_the_coat_has_no_normal_map_where_only_the_base_has_one(tmp_path):
    """KHR_materials_clearcoat: without clearcoatNormalTexture the coat is not normal-mapped, even
    where the base is: the coat keeps the geometric normal while the shading normal tilts."""
    colour = _texel(_unit(30.0, 0.0))
    doc = _material_doc({"normalTexture": {"index": 0},
                         "extensions": {"KHR_materials_clearcoat": {"clearcoatFactor": 1.0}}})
    doc.texture(colour)
    _, shade, coat = _coat_normal_world(doc.write(tmp_path))
    assert np.all(shade[2] < 0.9)  # the base's map tilts the shading normal by ~30 degrees
    np.testing.assert_allclose(coat, np.repeat(np.float32([[0], [0], [1]]), coat.shape[1], axis=1), atol=1e-6)


def test_the_coat_follows_its_own_normal_map_and_scale(tmp_path):
    """clearcoatNormalTexture (scale 0.5) tilts the coat's normal as normalTexture tilts the
    base's: n = normalize(x s T + y s B + z n), here T = +x, B = -y (the quad's uv = xy, glTF's v
    runs down); the base keeps its own map."""
    coat_colour, base_colour = _texel(_unit(35.0, 60.0)), _texel(_unit(20.0, 200.0))
    doc = _material_doc({"normalTexture": {"index": 1},
                         "extensions": {"KHR_materials_clearcoat": {
                             "clearcoatFactor": 1.0, "clearcoatNormalTexture": {"index": 0, "scale": 0.5}}}})
    doc.texture(coat_colour)
    doc.texture(base_colour)
    scene, shade, coat = _coat_normal_world(doc.write(tmp_path))
    x, y, z = _decoded(coat_colour, 0.5)
    expected = np.array([x, -y, z])
    np.testing.assert_allclose(coat, np.repeat(expected[:, None], coat.shape[1], axis=1), atol=1e-5)
    bx, by, bz = _decoded(base_colour)
    np.testing.assert_allclose(shade[:, 0], [bx, -by, bz], atol=1e-5)
    image = __import__("pathtracer").render(scene, 16, 16, spp=2, background=(0.5, 0.5, 0.5), seed=1).image
    assert np.all(np.isfinite(image)) and image.mean() > 0
