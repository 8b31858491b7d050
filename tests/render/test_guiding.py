"""Path guiding in renders (render/guiding.py): unbiased (an analytic room in every pdf convention,
block means of the indirect-lit scene against an unguided render), deterministic (threads and
processes), the training schedule, `auto` below its minimum, and the setting's checks."""
import numpy as np
import pytest

import pathtracer
from pathtracer import SettingsError
from pathtracer.core.measures import Convention
from pathtracer.render.guiding import GUIDING_MIN_SPP, GuideTraining
from pathtracer.scene.camera import Camera

from tests.conftest import CORNELL_OBJ, block_z, box_triangles, make_indirect, make_scene


@pytest.fixture(scope="module")
def indirect(tmp_path_factory):
    module = make_indirect()
    path = module.main(str(tmp_path_factory.mktemp("indirect")))["indirect"]
    return pathtracer.load_scene(path), module.CAMERAS["indirect"]


@pytest.mark.parametrize("convention", list(Convention), ids=lambda c: c.value)
def test_guided_closed_room_is_the_geometric_series(convention):
    """Walls of albedo a emitting Le all round: L = Le / (1 - a) everywhere, guided or not."""
    albedo, le = 0.5, 1.0
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=True),
                         {"albedo": (albedo,) * 3, "emission": (le,) * 3})])
    camera = Camera(position=np.array([0.1, 0.2, 0.3]), forward=np.array([-0.1, -0.2, -1.3]),
                    up=np.array([0.0, 1.0, 0.0]), fov_y=90)
    result = pathtracer.render(scene, 16, 16, spp=64, max_depth=-1, pdf_convention=convention, camera=camera,
                               seed=3, guiding="on")
    mean, stderr = result.image.mean(), np.sqrt(result.variance.mean() / result.image.size)
    assert abs(mean - le / (1 - albedo)) < 5 * stderr + 1e-3, (mean, stderr)
    assert np.all(np.isfinite(result.image))


def test_guided_indirect_scene_block_means_agree_with_unguided(indirect):
    scene, view = indirect
    kw = dict(spp=64, aovs=("variance",), sampler="independent", **view)
    guided = pathtracer.render(scene, 48, 48, guiding="on", seed=1, **kw)
    plain = pathtracer.render(scene, 48, 48, guiding="off", seed=2, **kw)
    z = block_z(guided, plain)
    assert z.max() < 5, z.max()
    assert not np.array_equal(guided.image, pathtracer.render(scene, 48, 48, guiding="off", seed=1, **kw).image)
    # the result carries the guide its last samples used: trained, and it has learned somewhere
    assert guided.guide.iteration >= 2 and guided.guide.guided.any() and plain.guide is None


def test_guided_images_are_the_same_with_threads_and_processes():
    scene = pathtracer.load_scene(CORNELL_OBJ)
    kw = dict(spp=24, seed=5, threads=2, batch_size=700, guiding="on")
    a = pathtracer.render(scene, 40, 30, parallel="threads", **kw)
    b = pathtracer.render(scene, 40, 30, parallel="processes", **kw)
    c = pathtracer.render(scene, 40, 30, **{**kw, "threads": 1})
    assert np.array_equal(a.image, b.image) and np.array_equal(a.image, c.image)
    assert not np.array_equal(a.image, pathtracer.render(scene, 40, 30, **{**kw, "guiding": "off"}).image)


def test_auto_below_its_minimum_is_off_and_costs_nothing():
    scene = pathtracer.load_scene(CORNELL_OBJ)
    kw = dict(spp=GUIDING_MIN_SPP - 1, seed=2)
    assert np.array_equal(pathtracer.render(scene, 24, 24, guiding="auto", **kw).image,
                          pathtracer.render(scene, 24, 24, guiding="off", **kw).image)


class _Settings:
    def __init__(self, spp, guiding="on", progressive=False):
        self.samples_per_pixel, self.guiding, self.progressive = spp, guiding, progressive


def test_training_iterations_double_and_the_rest_is_one_last_iteration():
    scene = pathtracer.load_scene(CORNELL_OBJ)
    ends = []
    training = GuideTraining(scene, _Settings(256), 1, smooth=True)
    start = 0
    while start < 256:
        end = training.iteration_end
        ends.append(end - start)
        start = end
        k = len(ends)
        training.iteration_end = training._end(start, k) if start < 256 else 256
    assert ends == [2, 4, 8, 16, 32, 64, 130]  # the last takes the rest: less than its size would be left
    assert GuideTraining(scene, _Settings(256, "off"), 1, smooth=True).tree is None
    assert GuideTraining(scene, _Settings(256), 1, smooth=False).tree is None  # nothing to guide
    assert GuideTraining(scene, _Settings(GUIDING_MIN_SPP - 1, "auto"), 1, smooth=True).tree is None
    assert GuideTraining(scene, _Settings(8, "on"), 1, smooth=True).tree is not None
    assert GuideTraining(scene, _Settings(10 ** 6, "auto", progressive=True), 1, smooth=True).tree is None
    assert GuideTraining(scene, _Settings(64, "on"), 3, smooth=True)._size(0) == 3  # whole passes


def test_guiding_setting_is_checked():
    with pytest.raises(SettingsError, match="guiding"):
        pathtracer.RenderSettings(guiding="sometimes")
