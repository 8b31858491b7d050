"""Environment maps: sampling against the density, and analytic lighting with MIS."""
import numpy as np
import pytest

import pathtracer
from pathtracer.scene.environment import EnvironmentMap
from pathtracer.io.exr import write_exr
from pathtracer.core.measures import Convention
from pathtracer.scene.camera import Camera

from tests.conftest import box_triangles, chi2_test, make_scene, quad


def test_sampling_matches_pixel_probabilities_and_density():
    rng = np.random.default_rng(0)
    env = EnvironmentMap((rng.random((16, 32, 3)) ** 3 * 10).astype(np.float32))
    n = 1_000_000
    u = rng.random((2, n))
    d, radiance, pdf = env.sample(u[0], u[1])
    np.testing.assert_allclose(np.linalg.norm(d, axis=0), 1, atol=1e-6)
    i, j = env._pixel(d)
    p, dof = chi2_test(np.bincount(i * 32 + j, minlength=16 * 32), env.pixel_prob.ravel() * n)
    assert p > 0.01 and dof > 400
    agree = np.isclose(pdf, env.pdf_sa(d), rtol=1e-5)
    assert agree.mean() > 0.9999  # all but directions on a pixel edge
    assert np.mean(1 / pdf) == pytest.approx(4 * np.pi, rel=5e-3)  # E[1/p] = the sphere's solid angle


@pytest.mark.parametrize("convention", list(Convention), ids=lambda c: c.value)
def test_upper_hemisphere_sky_lights_a_floor(convention, tmp_path):
    """Radiance 2 above the horizon, 0 below: a diffuse floor of albedo a returns a * 2."""
    sky = np.zeros((32, 64, 3), np.float32)
    sky[:16] = 2.0
    path = str(tmp_path / "sky.exr")
    write_exr(path, sky)
    floor = quad((-50, 0, -50), (-50, 0, 50), (50, 0, 50), (50, 0, -50))
    scene = make_scene([(floor, {"albedo": (0.5, 0.5, 0.5)})])
    cam = Camera(position=np.array([0.0, 1.0, 0.0]), forward=np.array([0.0, -1.0, 0.001]),
                 up=np.array([0.0, 0.0, -1.0]), fov_y=30)
    result = pathtracer.render(scene, 8, 8, spp=256, max_depth=2, environment=path,
                               pdf_convention=convention, seed=4)
    result_cam = pathtracer.render(scene, 8, 8, spp=256, max_depth=2, environment=path, camera=cam,
                                   pdf_convention=convention, seed=4)
    stderr = np.sqrt(result_cam.variance.mean() / result_cam.image.size)
    assert abs(result_cam.image.mean() - 1.0) < 5 * stderr + 1e-3, (result_cam.image.mean(), stderr)
    assert np.all(np.isfinite(result.image))


def test_environment_and_background_are_exclusive(tmp_path):
    path = str(tmp_path / "e.exr")
    write_exr(path, np.ones((4, 8, 3), np.float32))
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=False), {})])
    with pytest.raises(pathtracer.PathtracerError, match="cannot be used together"):
        pathtracer.render(scene, 4, 4, spp=1, environment=path, background=(1, 1, 1))


def test_column_search_matches_counting_the_row_cdf():
    rng = np.random.default_rng(3)
    for shape in ((16, 32), (7, 1), (5, 3), (9, 257)):
        image = (rng.random(shape + (3,)) ** 4 * 10).astype(np.float32)
        image[:, : shape[1] // 3] = 0  # zero-probability columns: runs of equal cdf values
        image[0, 0] = 1.0
        env = EnvironmentMap(image)
        rows = rng.integers(0, shape[0], 20_000)
        u2 = rng.random(20_000).astype(np.float32)
        u2[:3] = [0.0, 1 - 2 ** -24, 0.5]
        expected = np.minimum((env.col_cdf[rows] < u2[:, None]).sum(axis=1), env.width - 1)
        assert np.array_equal(env._column(rows, u2), expected)
