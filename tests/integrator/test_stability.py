"""Numerical stability on hard cases: every result finite, non-negative and equal to the analytic
or reference value."""
import numpy as np
import pytest

import pathtracer
from pathtracer.materials.diffuse import Diffuse
from pathtracer.materials.params import Parameters
from pathtracer.materials.base import sample_in
from pathtracer.render.film import Film
from pathtracer.integrator.path import PathIntegrator
from pathtracer.render.settings import RenderSettings
from pathtracer.core.measures import Convention
from pathtracer.scene.camera import Camera
from pathtracer.scene.scene import CornerData, build_scene
from pathtracer.scene.materials import Materials

from tests.conftest import make_scene, quad

CONVENTIONS = list(Convention)


@pytest.mark.parametrize("convention", Convention.measures(), ids=lambda c: c.value)
def test_cosine_samples_at_and_just_below_the_horizon(convention):
    """u1 = 1 gives z = 0 exactly (and 1 - 2^-24 just above it): weights stay finite, >= 0,
    and equal the albedo where the sample is above the horizon."""
    u1 = np.float32([1.0, 1.0 - 2 ** -24, 1.0 - 2 ** -23, 0.0])
    u = np.stack([u1, np.float32([0.3, 0.7, 0.0, 0.5]), np.zeros(4, np.float32)])
    albedo = np.full((3, 4), 0.8, np.float32)
    wi, weight, density, _ = sample_in(Diffuse, Parameters(albedo=albedo), None, u, convention)
    assert np.all(np.isfinite(weight)) and np.all(weight >= 0) and np.all(np.isfinite(density))
    above = wi[2] > 0
    np.testing.assert_allclose(weight[:, above], 0.8, rtol=1e-6)
    assert wi[2, 0] == 0 and above[1:].all()


def _plane_and_light(light_corners, emission, albedo=0.5):
    floor = quad((-1e3, 0, -1e3), (-1e3, 0, 1e3), (1e3, 0, 1e3), (1e3, 0, -1e3))
    return make_scene([(floor, {"albedo": (albedo,) * 3}), (light_corners, {"albedo": (0, 0, 0), "emission": emission})])


def _radiance_at(scene, point, convention, samples=20000, max_depth=2, height=0.5):
    """Mean red radiance seen looking straight down from `height` above `point`, its standard
    error, and the (3, samples) float64 estimates."""
    integrator = PathIntegrator(scene, RenderSettings(max_depth=max_depth, pdf_convention=convention))
    origin = np.float32(point) + np.float32([0, height, 0]) - scene.center.astype(np.float32)
    origin = np.repeat(origin[:, None], samples, axis=1)
    direction = np.repeat(np.float32([[0], [-1], [0]]), samples, axis=1)
    out = integrator.trace(origin, direction, np.random.default_rng(1)).astype(np.float64)
    return out[0].mean(), out[0].std() / np.sqrt(samples), out


def _square_light(center, size, height):
    cx, cz = center
    h = size / 2
    return quad((cx - h, height, cz - h), (cx + h, height, cz - h), (cx + h, height, cz + h), (cx - h, height, cz + h))


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_light_very_close_to_the_surface_it_lights(convention):
    """A 1 x 1 light 1e-4 above the floor: directly under it the floor sees a full hemisphere of
    radiance Le (almost): L_o = albedo Le (1 - small), with a finite, positive estimate."""
    le = 2.0
    scene = _plane_and_light(_square_light((0, 0), 1.0, 1e-4), (le,) * 3)
    mean, err, out = _radiance_at(scene, (0, 0, 0), convention, height=5e-5)
    assert np.all(np.isfinite(out)) and np.all(out >= 0)
    assert mean == pytest.approx(0.5 * le, rel=2e-3)


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_tiny_light_gives_the_same_far_irradiance_as_a_large_one(convention):
    """A light of area 1e-8 and one of area 1 with the same power, 2 above the floor: 10 away the
    tiny one matches the point-light limit E = Le A cos_l cos_r / d^2 to 1e-3 (its estimate is
    finite), and the large one agrees within its finite size (1%)."""
    big = _plane_and_light(_square_light((0, 0), 1.0, 2.0), (1.0,) * 3)
    tiny = _plane_and_light(_square_light((0, 0), 1e-4, 2.0), (1e8,) * 3)
    far = (10.0, 0.0, 0.0)
    m_big, _, _ = _radiance_at(big, far, convention)
    m_tiny, _, out = _radiance_at(tiny, far, convention)
    assert np.all(np.isfinite(out)) and np.all(out >= 0)
    d2, cos = 104.0, 2.0 / np.sqrt(104.0)
    point_limit = 0.5 / np.pi * 1.0 * cos * cos / d2
    assert m_tiny == pytest.approx(point_limit, rel=1e-3)
    assert m_big == pytest.approx(m_tiny, rel=1e-2)


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_camera_and_light_grazing_a_plane(convention):
    """A camera 0.01 above the floor looking 89.9 degrees from its normal, and a 2 x 0.2 light 100
    away, 89.9 degrees from the normal (all of it above the floor): finite, non-negative pixels
    equal to albedo/pi E(x), E from Lambert's polygon formula at the view's floor point (to 2%)."""
    from tests.integrator.test_analytic import polygon_irradiance
    t = np.radians(89.9)
    center = np.array([0.0, 100 * np.cos(t), -100 * np.sin(t)])
    facing = -center / np.linalg.norm(center)                      # the light faces the origin
    side = np.array([1.0, 0.0, 0.0])
    up = np.cross(facing, side)
    corners = [center - side - 0.1 * up, center + side - 0.1 * up, center + side + 0.1 * up, center - side + 0.1 * up]
    assert min(c[1] for c in corners) > 0
    light = quad(*map(tuple, corners))
    if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ facing < 0:
        light = [[tr[0], tr[2], tr[1]] for tr in light]
    le, albedo = 1e3, 0.5
    scene = _plane_and_light(light, (le,) * 3, albedo)
    position, forward = np.array([0.0, 0.01, 0.0]), np.array([0.0, -np.cos(t), -np.sin(t)])
    cam = Camera(position=position, forward=forward, up=np.array([0.0, 1.0, 0.0]), fov_y=0.01)
    image = pathtracer.render(scene, 4, 4, spp=256, max_depth=2, camera=cam, pdf_convention=convention).image
    assert np.all(np.isfinite(image)) and np.all(image >= 0)
    hit = position + forward * (position[1] / -forward[1])          # the view's centre on the floor
    expected = albedo / np.pi * polygon_irradiance(hit, np.array([0.0, 1.0, 0.0]), np.array(corners), le)
    assert image[:, :, 0].mean() == pytest.approx(expected, rel=0.02), (image[:, :, 0].mean(), expected)


def test_shading_normals_facing_away_from_the_geometric_normal():
    """Vertex normals pointing into the surface (a data error) are flipped: finite, >= 0, and a
    white furnace stays at (or just below) 1."""
    floor = np.array([[[-5, 0, -5], [-5, 0, 5], [5, 0, 5]], [[-5, 0, -5], [5, 0, 5], [5, 0, -5]]], float)
    away = np.broadcast_to([0.3, -0.9, 0.1], (2, 3, 3)).copy()
    scene = build_scene(floor, np.zeros(2), Materials.from_rows([{"name": "w", "albedo": (1, 1, 1)}]), [], corner_data=CornerData(normals=away))
    cam = Camera(position=np.array([0.0, 2.0, 2.0]), forward=np.array([0.0, -1.0, -1.0]),
                 up=np.array([0.0, 1.0, 0.0]), fov_y=40)
    image = pathtracer.render(scene, 16, 16, spp=16, max_depth=-1, background=(1, 1, 1), camera=cam).image
    assert np.all(np.isfinite(image)) and np.all(image >= 0) and np.all(image <= 1 + 1e-6)
    assert image.mean() > 0.95  # measured 0.972: the energy lost is that of samples discarded as leaks


def test_ten_million_samples_in_one_pixel_lose_no_precision():
    """The film sums in float64: 10^7 samples of 0.1f accumulate to 10^7 x 0.1f to 1e-9 relative
    (a float32 running sum of 0.1 stops growing at 2^21, a fifth of the way)."""
    film = Film(1, 1)
    value = np.float32(0.1)
    batch = np.full((3, 1_000_000), value, np.float32)  # a pass of 10^6 samples in the one pixel
    for _ in range(10):
        film.add_lanes(0, 1_000_000, 1_000_000, batch)
    film.samples = 10_000_000
    assert film.image()[0, 0, 0] == value
    assert abs(film.sum[0, 0] - 1e7 * float(value)) < 1e-9 * 1e7 * float(value)  # (3, pixels): red, pixel 0
