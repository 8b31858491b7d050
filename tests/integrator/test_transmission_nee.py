"""Next-event estimation through transmissive surfaces (issue 14): rough glTF transmission panes
lit by lights on their far side. With NEE on both sides and MIS the estimate stays unbiased (the
same mean as BSDF sampling alone, and a quadrature reference) and its variance drops."""
import numpy as np
import pytest

import pathtracer
from pathtracer.integrator import path as integrator
from pathtracer.materials.gltf_base import GltfTransmission
from pathtracer.integrator.path import PathIntegrator
from pathtracer.render.settings import RenderSettings
from pathtracer.core.measures import Convention
from pathtracer.materials.registry import KIND_GLTF_TRANSMISSION
from pathtracer.scene.camera import Camera
from pathtracer.materials.params import Parameters

from tests.conftest import chi2_pvalue, make_scene, quad

FROSTED = {"kind": KIND_GLTF_TRANSMISSION, "albedo": (1.0, 0.9, 0.8), "metallic": 0.0, "roughness": 0.45,
           "ior": 1.5, "transmission": 1.0, "thin": 1.0}
LE = 4.0


def _pane_over_light(half: float, pane: dict, depth: float = 1.0):
    """A 6 x 6 pane in y = 0 facing +y and a square emitter of half-size `half` in y = -depth
    facing it (towards +y)."""
    glass = quad((-3, 0, -3), (-3, 0, 3), (3, 0, 3), (3, 0, -3))
    h = half
    light = quad((-h, -depth, -h), (-h, -depth, h), (h, -depth, h), (h, -depth, -h))
    return make_scene([(glass, pane), (light, {"albedo": (0, 0, 0), "emission": (LE,) * 3})])


def _trace(scene, wo_world, n, convention=Convention.PROJECTED, through=True, seed=1, monkeypatch=None):
    """(3, n) float64 radiance of n rays ending at the pane's centre from direction wo_world
    (unit, above the pane), max depth 2 (direct light only)."""
    monkeypatch.setattr(integrator, "NEE_THROUGH_TRANSMISSION", through)
    tracer = PathIntegrator(scene, RenderSettings(max_depth=2, pdf_convention=convention))
    wo = np.asarray(wo_world, np.float64)
    origin = (wo * 0.5 - scene.center).astype(np.float32)[:, None].repeat(n, axis=1)
    direction = np.float32(-wo)[:, None].repeat(n, axis=1)
    return tracer.trace(origin, direction, np.random.default_rng(seed)).astype(np.float64)


def _quadrature(P: dict, wo_world, depth: float, half: float, n: int = 1200, sigma=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(3,) Le x integral over the emitter of f(wo, wi) |cos_x| cos_y / d^2 exp(-sigma d) dA (float64
    sums of the lobe's float32 eval; sigma: absorption below the pane), by a product midpoint rule
    in s, t in (-1, 1) with x = c + a sinh(k s): points crowd around c, where the straight-through
    direction meets the light plane (a refracted lobe peaks nearer the normal, still well inside)."""
    wo = np.asarray(wo_world, np.float64)
    centre = -wo[[0, 2]] / wo[1] * depth  # where the straight-through direction meets y = -depth
    k = 6.0
    total = np.zeros(3)
    s = (np.arange(n) + 0.5) / n * 2 - 1
    coords, weights = [], []
    for c in centre:  # each half of (-1, 1) onto one side of c: a sinh(k s) reaches the edge at s = +-1
        reach = np.where(s < 0, half + c, half - c)
        coords.append(c + reach * np.sinh(k * s) / np.sinh(k))
        weights.append(reach * k * np.cosh(k * s) / np.sinh(k) * (2 / n))
    x, z = coords
    wx, wz = weights
    wo_local = np.float32([[wo[0]], [wo[2]], [wo[1]]])  # frame t = +x, b = +z, n = +y (isotropic lobe)
    for row in range(n):
        to = np.stack([x[row] * np.ones(n), np.full(n, -depth), z])
        d2 = np.sum(to * to, axis=0)
        wi = to / np.sqrt(d2)
        cos_y = -wi[1]  # the emitter faces +y
        wi_local = np.float32(np.stack([wi[0], wi[2], wi[1]]))
        lanes = Parameters(**{key: np.broadcast_to(np.asarray(v, np.float32)[..., None], np.shape(v) + (n,)).copy()
                              for key, v in P.items()})
        f = GltfTransmission.eval(lanes, np.repeat(wo_local, n, axis=1), wi_local, np.ones(n, bool))
        g = np.abs(wi[1]) * cos_y / d2 * wx[row] * wz
        total += (f.astype(np.float64) * g * np.exp(-np.outer(sigma, np.sqrt(d2)))).sum(axis=1)
    return LE * total


def _params(pane: dict) -> dict:
    keys = GltfTransmission.columns
    defaults = {"spec_weight": 1.0, "spec_color": (1.0, 1.0, 1.0)}
    return {k: pane.get(k, defaults.get(k)) for k in keys}


@pytest.mark.parametrize("thin", [1.0, 0.0], ids=["thin-walled", "volume"])
@pytest.mark.parametrize("convention", list(Convention), ids=lambda c: c.value)
def test_light_through_a_rough_pane_matches_quadrature(convention, thin, monkeypatch):
    """A rough transmissive pane over a large emitter, seen at 35 degrees: the radiance through it is
    Le times the integral of the BTDF over the emitter (quadrature), with NEE through the pane and
    with BSDF sampling alone, in every pdf convention. A volume (refracting) interface with the
    emitter in the glass checks the 1/eta^2 scaling and the generalised half vector on both paths."""
    pane = {**FROSTED, "thin": thin}
    half, depth = 12.0, 1.0
    scene = _pane_over_light(half, pane, depth)
    theta = np.radians(35)
    wo = (np.sin(theta), np.cos(theta), 0.0)
    expected = _quadrature(_params(pane), wo, depth, half)
    assert expected.min() > 0.2 * LE
    n = 60_000
    for through in (True, False):
        radiance = _trace(scene, wo, n, convention, through, seed=3, monkeypatch=monkeypatch)
        mean, stderr = radiance.mean(axis=1), radiance.std(axis=1) / np.sqrt(n)
        assert np.all(np.abs(mean - expected) < 5 * stderr + 2e-3 * expected), (through, mean, expected, stderr)


@pytest.mark.parametrize("thin, gain", [(1.0, 100), (0.0, 1.3)], ids=["thin-walled", "volume"])
def test_nee_through_a_frosted_pane_is_unbiased_and_less_noisy(thin, gain, monkeypatch):
    """A small light 1 under a frosted pane seen head-on: the same mean with and without NEE through
    the pane (z-test per channel), and per-sample variance lower by `gain` with it: over 100x for a
    thin wall (the issue's case, measured 4600x), 1.3x for a refracting one (measured 1.75x; the
    refracted lobe is 1/eta^2 narrower, so BSDF sampling alone finds the light more often)."""
    scene = _pane_over_light(0.1, {**FROSTED, "thin": thin})
    wo = (0.0, 1.0, 0.0)
    n = 80_000
    new = _trace(scene, wo, n, through=True, seed=5, monkeypatch=monkeypatch)
    old = _trace(scene, wo, n, through=False, seed=6, monkeypatch=monkeypatch)
    z = (new.mean(axis=1) - old.mean(axis=1)) / np.sqrt(new.var(axis=1) / n + old.var(axis=1) / n)
    assert np.all(np.abs(z) < 4.5), z
    assert np.all(gain * new.var(axis=1) < old.var(axis=1)), (new.var(axis=1), old.var(axis=1))


def test_a_pane_that_does_not_transmit_gets_no_light_from_below(monkeypatch):
    """transmission 0: NEE through is off for the material (no shadow rays below, nothing added), and
    the pane under which the light sits stays black whatever the flag."""
    scene = _pane_over_light(0.5, {**FROSTED, "transmission": 0.0})
    monkeypatch.setattr(integrator, "NEE_THROUGH_TRANSMISSION", True)
    assert not PathIntegrator(scene, RenderSettings()).through
    radiance = _trace(scene, (0.0, 1.0, 0.0), 2000, through=True, monkeypatch=monkeypatch)
    assert np.all(radiance == 0)


def _frosted_room():
    """A frosted pane above a small lamp that shines up at it, a diffuse floor and back wall; the camera
    looks down at the pane and the floor beside it."""
    floor = quad((-2, -1, -2), (-2, -1, 2), (2, -1, 2), (2, -1, -2))
    wall = quad((-2, -1, -2), (2, -1, -2), (2, 1.5, -2), (-2, 1.5, -2))
    glass = quad((-1.5, 0, -1.0), (-1.5, 0, 1.0), (-0.1, 0, 1.0), (-0.1, 0, -1.0))
    lamp = quad((-1.1, -0.5, -0.3), (-1.1, -0.5, 0.3), (-0.5, -0.5, 0.3), (-0.5, -0.5, -0.3))  # faces +y
    camera = Camera(position=np.array([0.0, 3.0, 2.5]), forward=np.array([0.0, -3.0, -2.5]),
                    up=np.array([0.0, 1.0, 0.0]), fov_y=55.0)
    return make_scene([(floor, {"albedo": (0.7, 0.7, 0.7)}), (wall, {"albedo": (0.8, 0.8, 0.8)}),
                       (glass, FROSTED), (lamp, {"albedo": (0, 0, 0), "emission": (8.0,) * 3})], [camera]), camera


def test_rendered_images_with_and_without_nee_through_agree(monkeypatch):
    """The full renderer, max depth 3, 1024 spp: the 4 x 4 pixel block means of the two estimators
    agree (chi-square over the blocks of their z-scores; fewer samples fail here only because BSDF
    sampling alone misses the lamp near the pane's edges and then underestimates its own variance),
    and the pixels that see the pane (first hit in y = 0) are less than half as noisy with NEE."""
    scene, camera = _frosted_room()
    images = {}
    for through in (True, False):
        monkeypatch.setattr(integrator, "NEE_THROUGH_TRANSMISSION", through)
        images[through] = pathtracer.render(scene, 32, 32, spp=1024, seed=11 if through else 12, max_depth=3,
                                            camera=camera, threads=1, parallel="threads", sampler="independent",
                                            aovs=("position",))
    a, b = images[True], images[False]

    def blocks(x):
        return x[..., 0].astype(np.float64).reshape(8, 4, 8, 4).sum(axis=(1, 3)) / 16

    mean_a, mean_b = blocks(a.image), blocks(b.image)
    var_a, var_b = blocks(a.variance) / 16, blocks(b.variance) / 16
    ok = (var_a + var_b) > 0
    z2 = (mean_a - mean_b)[ok] ** 2 / (var_a + var_b)[ok]
    assert ok.sum() >= 40 and chi2_pvalue(float(z2.sum()), int(ok.sum())) > 1e-3, (z2.sum(), ok.sum())
    glass = np.abs(a.aovs["position"][..., 1]) < 1e-3
    assert glass.sum() > 100 and np.array_equal(glass, np.abs(b.aovs["position"][..., 1]) < 1e-3)
    assert a.variance[glass].mean() < 0.5 * b.variance[glass].mean(), (a.variance[glass].mean(), b.variance[glass].mean())


@pytest.mark.parametrize("convention", [Convention.PROJECTED, Convention.SOLID_ANGLE], ids=lambda c: c.value)
def test_point_light_behind_a_frosted_pane(convention, monkeypatch):
    """A point light 0.7 below a thin frosted pane (BSDF sampling can never hit it): seen at 20
    degrees, the pane's radiance is f(wo, wi) |cos_i| I / d^2 exactly (one deterministic shadow ray
    from below the pane); without NEE through the pane it was black."""
    from pathtracer.scene.lights import POINT, PunctualLights
    scene = make_scene([(quad((-3, 0, -3), (-3, 0, 3), (3, 0, 3), (3, 0, -3)), FROSTED)])
    light = np.array([0.2, -0.7, 0.1])
    intensity = np.array([2.0, 1.0, 0.5])
    scene.lights = PunctualLights([POINT], [light - scene.center], [(0, 1, 0)], [intensity], [1.0], [0.0], [np.inf])
    theta = np.radians(20)
    wo = np.array([0.0, np.cos(theta), np.sin(theta)])
    radiance = _trace(scene, wo, 64, convention, through=True, monkeypatch=monkeypatch)
    to = light / np.linalg.norm(light)  # from the hit point (the origin) to the light
    P = Parameters(**{k: np.asarray(v, np.float32).reshape(-1, 1) if np.ndim(v) else np.float32([v]) for k, v in _params(FROSTED).items()})
    f = GltfTransmission.eval(P, np.float32([[wo[0]], [wo[2]], [wo[1]]]), np.float32([[to[0]], [to[2]], [to[1]]]),
                              np.ones(1, bool))[:, 0]
    expected = f * abs(to[1]) * intensity / np.dot(light, light)
    assert expected.min() > 0
    np.testing.assert_allclose(radiance, np.broadcast_to(expected[:, None], radiance.shape), rtol=2e-4)
    assert np.all(_trace(scene, wo, 64, convention, through=False, monkeypatch=monkeypatch) == 0)


def test_uniform_environment_through_a_pane_agrees_with_bsdf_sampling(monkeypatch):
    """A thin frosted pane under a uniform environment map (importance-sampled by NEE on both sides,
    MIS against the BSDF's samples when they escape): the same mean as with BSDF sampling alone and as
    with a constant background (never sampled by NEE), per channel (z-tests)."""
    from pathtracer.scene.environment import EnvironmentMap
    scene = make_scene([(quad((-30, 0, -30), (-30, 0, 30), (30, 0, 30), (30, 0, -30)), FROSTED)])
    wo = (0.0, np.cos(np.radians(50)), np.sin(np.radians(50)))
    n = 40_000
    runs = []
    for settings, environment in (({}, EnvironmentMap(np.ones((8, 16, 3), np.float32))), ({"background": (1.0, 1.0, 1.0)}, None)):
        for through in (True, False):
            monkeypatch.setattr(integrator, "NEE_THROUGH_TRANSMISSION", through)
            tracer = PathIntegrator(scene, RenderSettings(max_depth=2, **settings), environment)
            origin = (np.asarray(wo) * 0.5 - scene.center).astype(np.float32)[:, None].repeat(n, axis=1)
            out = tracer.trace(origin, np.float32(-np.asarray(wo))[:, None].repeat(n, axis=1),
                               np.random.default_rng(len(runs)))
            runs.append(out.astype(np.float64))
    means = np.array([r.mean(axis=1) for r in runs])
    stderr = np.array([r.std(axis=1) / np.sqrt(n) for r in runs])
    assert 0.5 < means[0].min() and means[0].max() < 1.0  # the pane loses energy (single scattering)
    for k in range(1, 4):
        z = (means[k] - means[0]) / np.hypot(stderr[k], stderr[0])
        assert np.all(np.abs(z) < 4.5), (k, z)
