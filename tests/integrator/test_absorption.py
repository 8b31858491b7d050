"""Beer-Lambert absorption inside refracting volumes (KHR_materials_volume attenuation, the material
column sigma_a): segments and shadow rays inside a volume material are attenuated by
exp(-sigma_a length); without absorption nothing changes, bit for bit."""
import numpy as np
import pytest

import pathtracer
from pathtracer.integrator.path import PathIntegrator, transmittance
from pathtracer.render.settings import RenderSettings
from pathtracer.core.measures import Convention
from pathtracer.materials.registry import KIND_DIELECTRIC
from pathtracer.scene.camera import Camera

from tests.conftest import box_triangles, make_scene, quad
from tests.integrator.test_analytic import polygon_irradiance
from tests.integrator.test_transmission_nee import FROSTED, LE, _pane_over_light, _params, _quadrature, _trace

SIGMA = (0.25, 1.0, 2.5)  # per unit length, per channel
CLEAR = {"kind": KIND_DIELECTRIC, "specular": (1.0, 1.0, 1.0), "ior": 1.0}  # refracts straight on


def _box_before_emitter(material: dict, depth: float = 1.0):
    """A box of thickness `depth` along z ([-1, 1]^2 x [-depth/2, depth/2]) of `material`, and behind
    it a large emitter in z = -2 facing +z."""
    box = box_triangles((-1, -1, -depth / 2), (1, 1, depth / 2), inward=False)
    emitter = quad((-50, -50, -2), (50, -50, -2), (50, 50, -2), (-50, 50, -2))
    return make_scene([(box, material), (emitter, {"albedo": (0, 0, 0), "emission": (LE,) * 3})])


def _parallel_rays(scene, n: int, spread: float = 0.8):
    """n rays along -z from z = 3 at random points of [-spread, spread]^2 (through the box's faces)."""
    xy = np.random.default_rng(0).uniform(-spread, spread, (2, n))
    origin = np.stack([xy[0], xy[1], np.full(n, 3.0)]) - scene.center[:, None]
    direction = np.zeros((3, n), np.float32)
    direction[2] = -1
    return origin.astype(np.float32), direction


def test_straight_through_an_absorbing_box_is_exp_minus_sigma_d_per_channel():
    """An index-1 dielectric box (every ray refracts straight on, weight 1) of depth d in front of a
    uniform emitter: each ray brings Le exp(-sigma d), per channel, to float32 precision."""
    depth = 1.0
    scene = _box_before_emitter({**CLEAR, "sigma_a": SIGMA}, depth)
    tracer = PathIntegrator(scene, RenderSettings(max_depth=8))
    assert tracer.sigma_material is not None
    radiance = tracer.trace(*_parallel_rays(scene, 500), np.random.default_rng(1))
    expected = LE * np.exp(-np.array(SIGMA) * depth)[:, None]
    np.testing.assert_allclose(radiance, np.broadcast_to(expected, radiance.shape), rtol=2e-5)
    clear = _box_before_emitter(CLEAR, depth)
    assert np.all(PathIntegrator(clear, RenderSettings()).trace(*_parallel_rays(clear, 500), np.random.default_rng(1)) == LE)


def test_an_absorbing_glass_slab_scales_the_transmitted_image_by_exp_minus_sigma_d():
    """A smooth (roughness 0) glTF volume slab of index 1.5: at normal incidence, max depth 3 (the
    straight path in and out; NEE from its far face), the radiance with absorption is that without
    times exp(-sigma d) lane by lane, the same random numbers giving the same paths."""
    slab = {**FROSTED, "roughness": 0.0, "thin": 0.0}
    depth = 0.5
    images = []
    for sigma in ((0.0, 0.0, 0.0), SIGMA):
        scene = _box_before_emitter({**slab, "sigma_a": sigma}, depth)
        tracer = PathIntegrator(scene, RenderSettings(max_depth=3))
        images.append(tracer.trace(*_parallel_rays(scene, 4000, spread=0.5), np.random.default_rng(4)).astype(np.float64))
    plain, absorbed = images
    lit = plain[0] > 0
    assert lit.mean() > 0.8
    ratio = absorbed[:, lit] / plain[:, lit]
    np.testing.assert_allclose(ratio, np.broadcast_to(np.exp(-np.array(SIGMA) * depth)[:, None], ratio.shape), rtol=1e-4)


@pytest.mark.parametrize("convention", [Convention.PROJECTED, Convention.FLAGGED], ids=lambda c: c.value)
def test_light_inside_an_absorbing_volume_through_a_rough_interface(convention, monkeypatch):
    """A rough volume interface (y = 0) over an emitter inside the absorbing glass below it: the
    radiance is Le x the integral of the BTDF x exp(-sigma r) over the emitter (quadrature), with NEE
    through the interface (shadow rays attenuated in the medium they enter) and without it (the
    refracted segments attenuated), the two MIS-combined."""
    pane = {**FROSTED, "thin": 0.0, "sigma_a": SIGMA}
    half, depth = 12.0, 1.0
    scene = _pane_over_light(half, pane, depth)
    wo = (np.sin(np.radians(35)), np.cos(np.radians(35)), 0.0)
    expected = _quadrature(_params(pane), wo, depth, half, sigma=SIGMA)
    n = 60_000
    for through in (True, False):
        radiance = _trace(scene, wo, n, convention, through, seed=8, monkeypatch=monkeypatch)
        mean, stderr = radiance.mean(axis=1), radiance.std(axis=1) / np.sqrt(n)
        assert np.all(np.abs(mean - expected) < 5 * stderr + 2e-3 * expected), (through, mean, expected, stderr)


def test_shadow_rays_inside_a_medium_are_attenuated():
    """Inside an absorbing index-1 box: a diffuse floor lit by a lamp also inside. Seen from outside
    straight down (max depth 3), L = exp(-sigma t) albedo / pi x the integral of Le exp(-sigma r)
    cos cos / r^2 over the lamp (quadrature), t the camera ray's path in the box."""
    sigma, albedo = np.array(SIGMA) * 0.5, 0.8
    lamp = np.array([(-0.4, 0.6, -0.3), (0.4, 0.6, -0.3), (0.4, 0.6, 0.3), (-0.4, 0.6, 0.3)])  # faces -y
    scene = make_scene([(box_triangles((-2, -1, -2), (2, 1, 2), inward=False), {**CLEAR, "sigma_a": tuple(sigma)}),
                        (quad((-1.5, -0.5, -1.5), (-1.5, -0.5, 1.5), (1.5, -0.5, 1.5), (1.5, -0.5, -1.5)),
                         {"albedo": (albedo,) * 3}),
                        (quad(*lamp), {"albedo": (0, 0, 0), "emission": (LE,) * 3})])
    x = np.array([0.7, -0.5, 0.2])
    n = 40_000
    origin = np.repeat((x + [0, 2.0, 0] - scene.center)[:, None], n, axis=1).astype(np.float32)
    direction = np.repeat(np.float32([[0], [-1], [0]]), n, axis=1)
    radiance = PathIntegrator(scene, RenderSettings(max_depth=3)).trace(origin, direction, np.random.default_rng(2))
    g = (np.arange(400) + 0.5) / 400
    s, t = np.meshgrid(g, g)
    y = lamp[0] + s.ravel()[:, None] * (lamp[1] - lamp[0]) + t.ravel()[:, None] * (lamp[3] - lamp[0])
    r = y - x
    d2 = np.sum(r * r, axis=1)
    cos = r[:, 1] / np.sqrt(d2)  # the floor's and the lamp's cosines are equal (parallel planes)
    irradiance = LE * 0.48 * np.mean(cos * cos / d2 * np.exp(-np.outer(sigma, np.sqrt(d2))), axis=1)  # area 0.48
    expected = np.exp(-sigma * 1.5) * albedo / np.pi * irradiance
    unabsorbed = albedo / np.pi * polygon_irradiance(x, np.array([0, 1.0, 0]), lamp, LE)
    assert np.all(expected < 0.9 * unabsorbed)
    mean = radiance.astype(np.float64).mean(axis=1)
    stderr = radiance.astype(np.float64).std(axis=1) / np.sqrt(n)
    assert np.all(np.abs(mean - expected) < 5 * stderr + 1e-3 * expected), (mean, expected, stderr)


def _glass_cube_scene(sigma, thin=0.0):
    """A rough glass cube (KHR volume unless thin) on a diffuse floor under a lamp, with a camera."""
    cube = box_triangles((-0.5, 0, -0.5), (0.5, 1, 0.5), inward=False)
    floor = quad((-3, 0, -3), (-3, 0, 3), (3, 0, 3), (3, 0, -3))
    lamp = quad((-0.5, 2.5, -0.5), (0.5, 2.5, -0.5), (0.5, 2.5, 0.5), (-0.5, 2.5, 0.5))
    camera = Camera(position=np.array([1.5, 2.0, 3.0]), forward=np.array([-1.5, -1.5, -3.0]),
                    up=np.array([0.0, 1.0, 0.0]), fov_y=45.0)
    glass = {**FROSTED, "roughness": 0.2, "thin": thin, "sigma_a": sigma}
    return make_scene([(cube, glass), (floor, {"albedo": (0.6, 0.6, 0.6)}),
                       (lamp, {"albedo": (0, 0, 0), "emission": (10.0,) * 3})], [camera]), camera


def _render(scene, camera):
    return pathtracer.render(scene, 24, 24, spp=16, seed=5, camera=camera, threads=1, parallel="threads",
                             max_depth=-1, rr_depth=2)


def test_no_absorption_is_bit_identical(monkeypatch):
    """sigma_a 0, and sigma_a on a thin-walled material (no volume: ignored), leave the absorption
    machinery off and give the same image; forcing it on with every coefficient 0 gives the same
    image too, bit for bit (transmittance exactly 1, no extra random numbers, roulette unchanged)."""
    scene, camera = _glass_cube_scene((0.0, 0.0, 0.0))
    assert PathIntegrator(scene, RenderSettings()).sigma_material is None
    reference = _render(scene, camera)
    thin, _ = _glass_cube_scene(SIGMA, thin=1.0)
    assert PathIntegrator(thin, RenderSettings()).sigma_material is None
    thin_zero, _ = _glass_cube_scene((0.0, 0.0, 0.0), thin=1.0)
    assert np.array_equal(_render(thin, camera).image, _render(thin_zero, camera).image)
    flags = PathIntegrator._media_flags

    def forced(self, scene):
        flags(self, scene)
        self.sigma_material = np.zeros((3, len(scene.materials)), np.float32)
    monkeypatch.setattr(PathIntegrator, "_media_flags", forced)
    forced_image = _render(scene, camera)
    assert np.array_equal(forced_image.image, reference.image) and np.array_equal(forced_image.variance, reference.variance)


def test_absorption_darkens_the_cube_only_and_stays_finite():
    """The same glass cube with sigma_a > 0 (unlimited depth, roulette from depth 2): the image is
    finite and darker (absorption only removes energy)."""
    scene, camera = _glass_cube_scene((0.0, 0.0, 0.0))
    absorbing, _ = _glass_cube_scene(SIGMA)
    a, b = _render(scene, camera), _render(absorbing, camera)
    assert np.all(np.isfinite(b.image)) and b.image.mean() < 0.97 * a.image.mean()


def test_transmittance_is_exactly_one_without_absorption():
    sigma = np.float32([[0.0, 0.5, 0.0], [0.0, 0.0, 2.0], [0.0, 1.0, 0.0]])
    length = np.float32([np.inf, 2.0, 1e30])
    out = transmittance(sigma, length)
    assert out.dtype == np.float32 and np.all(out[:, 0] == 1) and out[0, 2] == 1 and out[1, 2] == 0
    np.testing.assert_allclose(out[:, 1], np.exp(-np.float32([0.5, 0.0, 1.0]) * 2), rtol=1e-6)
