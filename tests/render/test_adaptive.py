"""Adaptive sampling (render/adaptive.py): unbiased (block means against a uniform render, and an
analytic room), samples go where the pilot's error is, the allocation's arithmetic, deterministic
with threads and processes, and the settings it refuses."""
import numpy as np
import pytest

import pathtracer
from pathtracer import SettingsError
from pathtracer.render.adaptive import AdaptiveFilm, _share, lanes_of, pilot_spp
from pathtracer.scene.camera import Camera

from tests.conftest import CORNELL_OBJ, block_z, box_triangles, make_scene

CORNELL_VIEW = {"look_from": (-278.0, 273.0, 800.0), "look_at": (-278.0, 273.0, 0.0), "fov": 39.3}


@pytest.fixture(scope="module")
def cornell():
    return pathtracer.load_scene(CORNELL_OBJ)


def test_adaptive_block_means_agree_with_a_uniform_render(cornell):
    kw = dict(spp=64, aovs=("variance",), sampler="independent", guiding="off", **CORNELL_VIEW)
    adaptive = pathtracer.render(cornell, 64, 48, adaptive=True, seed=1, **kw)
    uniform = pathtracer.render(cornell, 64, 48, seed=2, **kw)
    z = block_z(adaptive, uniform)
    assert z.max() < 5, z.max()
    assert adaptive.spp == 64


def test_adaptive_closed_room_is_the_geometric_series():
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=True),
                         {"albedo": (0.5,) * 3, "emission": (1.0,) * 3})])
    camera = Camera(position=np.array([0.1, 0.2, 0.3]), forward=np.array([-0.1, -0.2, -1.3]),
                    up=np.array([0.0, 1.0, 0.0]), fov_y=90)
    result = pathtracer.render(scene, 16, 16, spp=64, max_depth=-1, camera=camera, seed=3, adaptive=True)
    stderr = np.sqrt(result.variance.mean() / result.image.size)
    assert abs(result.image.mean() - 2.0) < 5 * stderr + 1e-3


def test_samples_go_where_the_other_half_s_pilot_is_noisy():
    film = AdaptiveFilm(8, 1)
    rng = np.random.default_rng(0)
    pixel = np.repeat(np.arange(8), 8)
    sample = np.tile(np.arange(8), 8)
    noise = np.where(pixel >= 4, 1.0, 0.01)  # pixels 4..7 noisy
    value = np.float32(1.0 + noise * rng.standard_normal(len(pixel)))[None].repeat(3, axis=0)
    film.add_samples(pixel, sample, value)
    allocation = film.allocation(16)
    assert allocation.sum(axis=1).tolist() == [64, 64]  # 16 x 8 pixels, half each
    assert np.all(allocation[:, 4:].sum(axis=1) > 3 * allocation[:, :4].sum(axis=1))
    pixels, numbers = lanes_of(allocation, 8)
    assert np.all(np.diff(pixels) >= 0) and np.all(numbers >= 8)
    for half in (0, 1):  # half h's extra samples are the numbers 8 + 2 j + h, j = 0, 1, ...
        sel = numbers % 2 == half
        assert np.array_equal(np.bincount(pixels[sel], minlength=8), allocation[half])


def test_shares_are_whole_and_sum_to_the_budget():
    share = _share(np.array([0.0, 1.0, 2.0, 3.0]), 10)
    assert share.sum() == 10 and share.tolist() == [0, 2, 3, 5]
    assert _share(np.zeros(4), 6).tolist() == [2, 2, 1, 1]
    assert pilot_spp(64) == 16 and pilot_spp(8) == 8 and pilot_spp(1000) == 250


def test_adaptive_images_are_the_same_with_threads_and_processes(cornell):
    kw = dict(spp=16, seed=4, threads=2, batch_size=700, adaptive=True, **CORNELL_VIEW)
    a = pathtracer.render(cornell, 40, 30, parallel="threads", **kw)
    b = pathtracer.render(cornell, 40, 30, parallel="processes", **kw)
    c = pathtracer.render(cornell, 40, 30, **{**kw, "threads": 1})
    assert np.array_equal(a.image, b.image) and np.array_equal(a.image, c.image)


@pytest.mark.parametrize("clash", [dict(time_limit=1.0), dict(target_error=0.1), dict(aovs="albedo"),
                                   dict(guiding="on"), dict(spp=4)])
def test_adaptive_refuses_what_it_does_not_combine_with_yet(clash):
    with pytest.raises(SettingsError, match="adaptive"):
        pathtracer.RenderSettings(**{"spp": 64, "adaptive": True, **clash})
