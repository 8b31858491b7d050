"""Triangle lights sampled by solid angle (integrator/triangle_lights.py, switched on by
integrator/lights.py SOLID_ANGLE_SAMPLING; off by default until it measures better): the density a
sample reports is the density of its direction (so the MIS weight of a BSDF-sampled hit, computed
from the direction alone, matches NEE's); the point lies on the triangle; direct lighting still
equals Lambert's polygon formula in every convention; and a whole image, the large-light scene,
has the expectation of area sampling (16x16 block means within 5 standard errors)."""
from __future__ import annotations


import numpy as np
import pytest

import pathtracer
from pathtracer.integrator import lights
from pathtracer.integrator.triangle_lights import SOLID_ANGLE_MAX, SOLID_ANGLE_MIN, Frame, candidates

from tests.conftest import block_z, make_lights
from tests.integrator import test_analytic as analytic


def _frame(m, rng):
    """A triangle of area ~0.5 seen from m points 0.05 .. 2 above it and beside it, normals random
    in the upper hemisphere."""
    v0, e1, e2 = (np.repeat(np.array(x, np.float64)[:, None], m, axis=1) for x in ((0, 0, 0), (1, 0, 0), (0.2, 1, 0)))
    p = np.stack([rng.uniform(-0.5, 1.5, m), rng.uniform(-0.5, 1.5, m), rng.uniform(-2, -0.05, m)])
    n = rng.normal(size=(3, m))
    n[2] = -np.abs(n[2])
    n /= np.linalg.norm(n, axis=0)
    return Frame(p, n, v0, e1, e2), (v0, e1, e2, p)


def test_a_samples_density_is_its_directions_and_its_point_is_on_the_triangle():
    rng = np.random.default_rng(5)
    frame, (v0, e1, e2, p) = _frame(20_000, rng)
    assert frame.use.mean() > 0.9
    w, p_sa = frame.sample(rng.random(20_000), rng.random(20_000))
    use = frame.use
    np.testing.assert_allclose(frame.density_sa(w)[use], p_sa[use], rtol=1e-6)
    y, b1, b2, d2, cos_y = frame.hit(w)
    np.testing.assert_allclose(y[:, use], (v0 + b1 * e1 + b2 * e2)[:, use], atol=1e-9)
    np.testing.assert_allclose(d2[use], np.sum((y - p) ** 2, axis=0)[use], rtol=1e-9)
    assert np.all((b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1 + 1e-12))


def test_the_switch_between_solid_angle_and_area_depends_on_point_and_triangle_alone():
    """Far points (area / d^2 below SOLID_ANGLE_MIN) are not candidates; the rest use solid angle
    where Omega is in [SOLID_ANGLE_MIN, SOLID_ANGLE_MAX]: the same for the sample and the hit."""
    v0, e1, e2 = (np.array(x, np.float32)[:, None] for x in ((0, 0, 0), (1, 0, 0), (0, 1, 0)))
    far = np.float32([[0.3], [0.3], [100.0]])
    near = np.float32([[0.3], [0.3], [0.5]])
    assert not candidates(far, v0, e1, e2, np.float32([0.5]))[0]
    assert candidates(near, v0, e1, e2, np.float32([0.5]))[0]
    frame = Frame(near, np.float32([[0], [0], [-1]]), v0, e1, e2)
    assert SOLID_ANGLE_MIN <= frame.solid_angle[0] <= SOLID_ANGLE_MAX and frame.use[0]


@pytest.mark.parametrize("convention", analytic.CONVENTIONS, ids=lambda c: c.value)
def test_direct_lighting_still_matches_polygon_irradiance(convention, monkeypatch):
    monkeypatch.setattr(lights, "SOLID_ANGLE_SAMPLING", True)
    analytic.test_direct_lighting_matches_polygon_irradiance(convention)


def test_the_large_light_scene_has_the_expectation_of_area_sampling(monkeypatch, tmp_path):
    module = make_lights()
    scene = pathtracer.load_scene(module.main(str(tmp_path))["large-light"])
    settings = dict(sampler="independent", threads=1, **module.CAMERAS["large-light"])
    area = pathtracer.render(scene, 32, 32, spp=512, seed=1, **settings)
    monkeypatch.setattr(lights, "SOLID_ANGLE_SAMPLING", True)
    angle = pathtracer.render(scene, 32, 32, spp=256, seed=2, **settings)
    z = block_z(angle, area)
    assert z.max() < 5, z
