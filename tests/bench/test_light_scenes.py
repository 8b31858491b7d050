"""The light-sampling benchmark scenes (scenes/lights/make_lights.py, issue 23) have the properties
the issue asks of them: at least 64 lamps of radiances spread over two decades in a hall several
times larger than their spacing, with occluders; a panel of at least a quarter of a wall with
surfaces within one panel width of it; and both render finite images from their cameras."""
from __future__ import annotations


import numpy as np
import pytest

import pathtracer

from tests.conftest import make_lights


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    module = make_lights()
    paths = module.main(str(tmp_path_factory.mktemp("lights")))
    return {name: pathtracer.load_scene(path) for name, path in paths.items()}, module.CAMERAS


def _emitters(scene):
    lamps = np.flatnonzero(np.any(scene.materials.emission > 0, axis=1))
    return lamps, scene.materials.emission[lamps].mean(axis=1)


def test_many_lights(scenes):
    scene = scenes[0]["many-lights"]
    lamps, le = _emitters(scene)
    assert len(lamps) >= 64 and le.max() / le.min() >= 100 * (1 - 1e-6)
    centres = np.array([scene.v0[scene.material == m].mean(axis=0) for m in lamps])
    spacing = np.median(np.sort(np.linalg.norm(centres[:, None] - centres[None], axis=2), axis=1)[:, 1])
    assert (scene.bbox_max - scene.bbox_min).max() >= 4 * spacing
    inside = ~np.isin(scene.material, lamps) & np.all(np.abs(scene.v0 + scene.e1 / 2) < 0.9 * (scene.bbox_max - scene.bbox_min) / 2, axis=1)
    assert inside.sum() >= 24  # occluders inside the hall, off its walls


def test_large_light(scenes):
    scene = scenes[0]["large-light"]
    lamps, _ = _emitters(scene)
    panel = np.isin(scene.material, lamps)
    extent = scene.bbox_max - scene.bbox_min
    assert scene.area[panel].sum() >= 0.25 * extent[0] * extent[1] * (1 - 1e-6)  # of the wall it is on
    corners = scene.corners()
    lo, hi = corners[panel].reshape(-1, 3).min(axis=0), corners[panel].reshape(-1, 3).max(axis=0)
    panel_width = (hi - lo).max()
    furniture = np.isin(scene.material, [i for i, n in enumerate(scene.materials.names) if n not in ("wall", "panel")])
    assert furniture.sum() >= 24  # three boxes
    near = corners[furniture]  # (k, 3, 3): each triangle's nearest corner to the panel (an axis-aligned rectangle)
    distance = np.linalg.norm(np.maximum(np.maximum(lo - near, 0), near - hi), axis=2).min(axis=1)
    assert np.all(distance <= panel_width), distance.max()


@pytest.mark.parametrize("name", ["many-lights", "large-light"])
def test_they_render_from_their_cameras(scenes, name):
    scene, camera = scenes[0][name], scenes[1][name]
    image = pathtracer.render(scene, 24, 16, spp=4, seed=1, **camera).image
    assert np.all(np.isfinite(image)) and image.mean() > 0


def test_halls_with_fewer_lamps(tmp_path):
    """hall-4 and hall-16 (for choosing LIGHT_TREE_MIN) are the hall with 2 x 2 and 4 x 4 lamps over
    the same two decades of radiance; the 8 x 8 hall is the many-lights scene itself; and
    large-light-8x8 is the large-light room with its panel in 64 quads."""
    module = make_lights()
    paths = module.main(str(tmp_path), halls=True)
    for name, lamps in (("hall-4", 4), ("hall-16", 16)):
        scene = pathtracer.load_scene(paths[name])
        index, le = _emitters(scene)
        assert len(index) == lamps and len(scene.emissive_triangles()) == 2 * lamps
        assert abs(le.max() / le.min() - 100) < 1e-3
        assert module.CAMERAS[name] == module.CAMERAS["many-lights"]
    assert module.many_lights(8).lines == module.many_lights().lines
    # the panel cut into 8 x 8 quads: the same light, 128 triangles
    whole, cut = (pathtracer.load_scene(paths[name]) for name in ("large-light", "large-light-8x8"))
    assert len(cut.emissive_triangles()) == 128 and module.CAMERAS["large-light-8x8"] == module.CAMERAS["large-light"]
    for scene in (whole, cut):
        rows = scene.emissive_triangles()
        assert abs(scene.area[rows].sum() - 3.0) < 1e-5
        corners = scene.corners()[rows].reshape(-1, 3) + scene.center
        np.testing.assert_allclose([corners.min(axis=0), corners.max(axis=0)], [[1, 0.75, 0.001], [3, 2.25, 0.001]], atol=1e-6)
