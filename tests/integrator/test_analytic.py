"""Analytic scenes: white furnaces, a closed emitting room, Lambert's polygon irradiance."""
import numpy as np
import pytest

import pathtracer
from pathtracer.integrator.path import PathIntegrator
from pathtracer.render.settings import RenderSettings
from pathtracer.core.measures import Convention
from pathtracer.scene.camera import Camera

from tests.conftest import box_triangles, make_scene, quad

CONVENTIONS = list(Convention)


def _camera(position, target, fov=40.0):
    position = np.array(position, float)
    return Camera(position=position, forward=np.array(target, float) - position,
                  up=np.array([0.0, 1.0, 0.0]), fov_y=fov)


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_white_furnace_convex_object(convention):
    """An albedo-1 diffuse box under a uniform environment is invisible: every pixel = background.

    Projected convention: weight = albedo = 1 exactly, so the image is exactly 1.
    The others compute f|cos|/p_sa or f * pi: within 2 float32 ulps per bounce.
    """
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=False), {"albedo": (1, 1, 1)})])
    result = pathtracer.render(scene, 32, 32, spp=8, max_depth=-1, pdf_convention=convention,
                               background=(1, 1, 1), camera=_camera((0.5, 1.2, 5), (0, 0, 0)))
    if convention is Convention.PROJECTED:
        assert np.all(result.image == 1.0)
    else:
        np.testing.assert_allclose(result.image, 1.0, rtol=4 * np.finfo(np.float32).eps)


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_closed_room_geometric_series(convention):
    """Inside a closed room whose walls have albedo a and emit Le: L = Le / (1 - a)."""
    albedo, le = 0.5, 1.0
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=True),
                         {"albedo": (albedo,) * 3, "emission": (le,) * 3})])
    result = pathtracer.render(scene, 16, 16, spp=64, max_depth=-1, pdf_convention=convention,
                               camera=_camera((0.1, 0.2, 0.3), (0, 0, -1), fov=90), seed=3)
    expected = le / (1 - albedo)
    mean = result.image.mean()
    stderr = np.sqrt(result.variance.mean() / result.image.size)
    assert abs(mean - expected) < 5 * stderr + 1e-3, (mean, stderr)
    assert np.all(np.isfinite(result.image))


def polygon_irradiance(x, normal, polygon, radiance):
    """Lambert's formula: E = L/2 * sum_i angle_i * (n . unit(r_i x r_{i+1})) for a
    uniformly emitting polygon seen from x, r_i the unit vectors to its corners."""
    r = polygon - x
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    total = 0.0
    for i in range(len(r)):
        a, b = r[i], r[(i + 1) % len(r)]
        c = np.cross(a, b)
        total += np.arccos(np.clip(a @ b, -1, 1)) * (normal @ c) / np.linalg.norm(c)
    return 0.5 * radiance * abs(total)


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_direct_lighting_matches_polygon_irradiance(convention):
    """A diffuse plane under a quad emitter: L_o = albedo / pi * E(x), with E from Lambert's formula."""
    albedo, le = 0.8, 3.0
    light = np.array([(-0.5, 1, -0.3), (0.7, 1, -0.3), (0.7, 1, 0.4), (-0.5, 1, 0.4)], float)
    floor = quad((-20, 0, -20), (-20, 0, 20), (20, 0, 20), (20, 0, -20))  # faces +y
    emitter = quad(*light)  # wound to face -y (towards the floor)
    assert np.cross(light[1] - light[0], light[2] - light[0])[1] < 0
    scene = make_scene([(floor, {"albedo": (albedo,) * 3}), (emitter, {"albedo": (0, 0, 0), "emission": (le,) * 3})])
    points = np.array([(0.0, 0.0, 0.0), (0.5, 0.0, 0.2), (2.0, 0.0, -1.0), (-3.0, 0.0, 4.0), (0.1, 0, 0.39)])
    samples = 40_000
    integrator = PathIntegrator(scene, RenderSettings(max_depth=2, pdf_convention=convention))
    rng = np.random.default_rng(7)
    origin = np.repeat(points + [0, 0.5, 0], samples, axis=0) - scene.center
    direction = np.tile(np.array([[0.0, -1.0, 0.0]], np.float32), (len(origin), 1))
    radiance = integrator.trace(origin.astype(np.float32).T, direction.T, rng)[0].reshape(len(points), samples)
    for k, x in enumerate(points):
        expected = albedo / np.pi * polygon_irradiance(x, np.array([0, 1.0, 0]), light, le)
        mean = radiance[k].mean()
        stderr = radiance[k].std() / np.sqrt(samples)
        assert abs(mean - expected) < 5 * stderr + 1e-6 * expected, (k, mean, expected, stderr)


def test_max_depth_one_sees_only_emitters():
    light = quad((-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1))  # faces -y
    floor = quad((-5, 0, -5), (-5, 0, 5), (5, 0, 5), (5, 0, -5))
    scene = make_scene([(floor, {"albedo": (0.5,) * 3}), (light, {"emission": (2, 2, 2)})])
    cam = _camera((0, 0.5, 0), (0, 10, 0.001), fov=30)  # looks up at the light
    image = pathtracer.render(scene, 8, 8, spp=4, max_depth=1, camera=cam).image
    assert np.all(image == 2.0)
    cam_down = _camera((0, 0.5, 0), (0, -10, 0.001), fov=30)  # the floor: lit only indirectly
    assert np.all(pathtracer.render(scene, 8, 8, spp=4, max_depth=1, camera=cam_down).image == 0)
    assert np.all(pathtracer.render(scene, 8, 8, spp=4, max_depth=2, camera=cam_down).image > 0)


def test_russian_roulette_from_the_first_bounce_is_unbiased():
    """Roulette from depth 1 changes the noise, not the mean: the closed room still gives Le/(1-a)."""
    albedo = 0.7
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=True),
                         {"albedo": (albedo,) * 3, "emission": (1.0,) * 3})])
    result = pathtracer.render(scene, 16, 16, spp=128, max_depth=-1, rr_depth=1, seed=9,
                               camera=_camera((0.1, 0.2, 0.3), (0, 0, -1), fov=90))
    stderr = np.sqrt(result.variance.mean() / result.image.size)
    assert abs(result.image.mean() - 1 / (1 - albedo)) < 5 * stderr, (result.image.mean(), stderr)


def test_pixel_zero_zero_is_top_left():
    """A light seen only in the upper-left quadrant of the view lands in the first rows and columns."""
    light = quad((-2, 0.5, -5), (-0.5, 0.5, -5), (-0.5, 2, -5), (-2, 2, -5))  # faces +z, up-left
    scene = make_scene([(light, {"emission": (1, 1, 1)})])
    image = pathtracer.render(scene, 20, 20, spp=1, camera=_camera((0, 0, 0), (0, 0, -1), fov=60)).image
    lit = np.argwhere(image[:, :, 0] > 0)
    assert len(lit) and lit[:, 0].max() < 10 and lit[:, 1].max() < 10


def test_scene_far_from_the_origin_renders_like_at_the_origin():
    """Translated by 1e5, the Cornell-like room gives the same image (recentred float32 geometry)."""
    def room(offset):
        offset = np.array(offset, float)
        walls = [[list(np.add(v, offset)) for v in t] for t in box_triangles((-1, -1, -1), (1, 1, 1), inward=True)]
        lamp = [[list(np.add(v, offset)) for v in t]
                for t in quad((-0.3, 0.99, -0.3), (0.3, 0.99, -0.3), (0.3, 0.99, 0.3), (-0.3, 0.99, 0.3))]
        cam = _camera(offset + [0, 0, 0.9], offset + [0, 0, -1], fov=70)
        return make_scene([(walls, {"albedo": (0.6,) * 3}), (lamp, {"emission": (5, 5, 5)})]), cam
    near, cam_near = room((0, 0, 0))
    far, cam_far = room((1e5, -1e5, 1e5))
    a = pathtracer.render(near, 24, 24, spp=32, camera=cam_near, seed=1)
    b = pathtracer.render(far, 24, 24, spp=32, camera=cam_far, seed=1)
    np.testing.assert_allclose(b.image, a.image, rtol=1e-4, atol=1e-5)


def _lit_plane_radiance(lights, points, convention=Convention.PROJECTED, albedo=0.6, samples=2000):
    """Radiance leaving points of a diffuse floor (y = 0) lit only by punctual lights, max depth 2."""
    floor = quad((-50, 0, -50), (-50, 0, 50), (50, 0, 50), (50, 0, -50))
    scene = make_scene([(floor, {"albedo": (albedo,) * 3})])
    from pathtracer.scene.lights import PunctualLights
    placed = dict(lights)
    placed["position"] = np.asarray(lights["position"], float) - scene.center
    scene.lights = PunctualLights(**placed)
    integrator = PathIntegrator(scene, RenderSettings(max_depth=2, pdf_convention=convention))
    origin = np.repeat(np.asarray(points, float) + [0, 0.25, 0], samples, axis=0) - scene.center
    direction = np.tile(np.float32([[0, -1, 0]]), (len(origin), 1))
    out = integrator.trace(origin.astype(np.float32).T, direction.T, np.random.default_rng(2)).T
    return out.reshape(len(points), samples, 3).astype(np.float64).mean(axis=1)


def _light(kind, position, direction, intensity, inner=0.0, outer=np.pi / 4):
    return {"kind": [kind], "position": [position], "direction": [direction], "intensity": [intensity],
            "cos_inner": [np.cos(inner)], "cos_outer": [np.cos(outer)], "light_range": [np.inf]}


@pytest.mark.parametrize("convention", CONVENTIONS, ids=lambda c: c.value)
def test_point_spot_and_directional_light_irradiance(convention):
    from pathtracer.scene.lights import DIRECTIONAL, POINT, SPOT
    albedo = 0.6
    pts = np.array([(0.0, 0, 0), (1.5, 0, 0.5), (-3.0, 0, 2.0)])
    # point light of intensity I at height h: E = I cos / d^2
    I, h = np.array([4.0, 2.0, 1.0]), 2.0
    got = _lit_plane_radiance(_light(POINT, (0, h, 0), (0, -1, 0), I), pts, convention)
    d2 = pts[:, 0] ** 2 + pts[:, 2] ** 2 + h * h
    expected = albedo / np.pi * I[None, :] * (h / np.sqrt(d2))[:, None] / d2[:, None]
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    # directional light of irradiance E at 60 degrees from the normal: L = albedo/pi E cos
    E, t = np.array([3.0, 3.0, 3.0]), np.radians(60)
    got = _lit_plane_radiance(_light(DIRECTIONAL, (0, 0, 0), (np.sin(t), -np.cos(t), 0), E), pts, convention)
    np.testing.assert_allclose(got, np.tile(albedo / np.pi * E * np.cos(t), (3, 1)), rtol=1e-5)
    # spot light pointing down: full inside the inner cone, (smooth)^2 between, 0 outside
    inner, outer = np.radians(20), np.radians(40)
    got = _lit_plane_radiance(_light(SPOT, (0, h, 0), (0, -1, 0), I, inner, outer), pts, convention)
    cos = h / np.sqrt(d2)
    att = np.clip((cos - np.cos(outer)) / (np.cos(inner) - np.cos(outer)), 0, 1) ** 2
    np.testing.assert_allclose(got, expected * att[:, None], rtol=1e-5, atol=1e-7)
    assert att[0] == 1 and 0 < att[1] < 1 and att[2] == 0
    # a light below the floor: no lane gets a shadow ray, the floor stays black
    got = _lit_plane_radiance(_light(POINT, (0, -h, 0), (0, 1, 0), I), pts, convention)
    assert np.all(got == 0)


def test_smooth_glass_in_a_white_furnace_returns_exactly_the_background():
    """A non-absorbing smooth dielectric sphere (ior 1.5) under a uniform environment: every path
    escapes with throughput 1 (reflection: 1; refraction in and out: (1/1.5^2) x 1.5^2 = 1 in
    float32), so the image equals the background exactly."""
    from tests.materials.test_frames import _sphere
    corners, _ = _sphere(8, 16)
    scene = make_scene([([list(map(list, t)) for t in corners], {"kind": 2, "specular": (1, 1, 1), "ior": 1.5})])
    result = pathtracer.render(scene, 24, 24, spp=8, max_depth=1000, rr_depth=1000, background=(1, 1, 1),
                               camera=_camera((0.3, 0.4, 3.5), (0, 0, 0), fov=40))
    assert np.all(result.image == 1.0), np.unique(result.image)


def test_roulette_with_the_eta_scale_keeps_paths_inside_glass(monkeypatch):
    """Roulette on beta x eta_scale (Mitsuba, pbrt): in a white furnace a non-absorbing glass sphere
    keeps beta eta_scale = 1 on every path, so paths inside the glass (beta = 1/1.5^2) survive with
    q = RR_MAX instead of 0.44. Both are unbiased (mean 1 within noise); the eta scale gives the
    lower variance (measured 6x on this scene), compared in the same test with it switched off."""
    from pathtracer.integrator import path as integrator
    from tests.materials.test_frames import _sphere
    corners, _ = _sphere(8, 16)
    scene = make_scene([([list(map(list, t)) for t in corners], {"kind": 2, "specular": (1, 1, 1), "ior": 1.5})])

    def furnace():
        return pathtracer.render(scene, 24, 24, spp=64, max_depth=-1, rr_depth=1, background=(1, 1, 1), seed=1,
                                 camera=_camera((0.3, 0.4, 3.5), (0, 0, 0), fov=40))
    with_eta = furnace()
    start = integrator.PathState.start
    monkeypatch.setattr(integrator.PathState, "start",
                        staticmethod(lambda o, d, flagged, refracts, aovs=False: start(o, d, flagged, False, aovs)))
    without = furnace()
    for result in (with_eta, without):
        stderr = np.sqrt(result.variance.mean() / result.image.size)
        assert abs(result.image.mean() - 1.0) < 5 * stderr, (result.image.mean(), stderr)
    assert with_eta.variance.mean() < 0.5 * without.variance.mean(), (with_eta.variance.mean(), without.variance.mean())
