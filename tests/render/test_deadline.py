"""The time limit that holds (render/deadline.py): predictions, the cut pass, its per-pixel counts."""
import time

import numpy as np

import pathtracer
from pathtracer.render import deadline as deadline_module
from pathtracer.render.deadline import Deadline
from pathtracer.render.film import Film

from tests.conftest import CORNELL_OBJ


class _Future:
    def __init__(self, done_at: float) -> None:
        self.done_at = done_at

    def done(self) -> bool:
        return time.perf_counter() >= self.done_at


def test_first_round_gives_every_worker_a_batch():
    d = Deadline(time.perf_counter(), 1.0, workers=2)
    one_batch = [(1, [(0, 10, None)])]
    assert d.first_round([]) and d.first_round(one_batch)
    assert not d.first_round(one_batch * 2) and not d.measured()


def test_fits_predicts_from_the_rate_between_passes():
    start = time.perf_counter() - 0.5
    d = Deadline(start, 1.0, workers=2)
    d.done_at = [(start + 0.3, 100), (start + 0.4, 200)]  # 0.1 s a pass of 100 lanes after the first
    assert d.measured()
    assert d.fits([], 100)  # 0.5 + 0.1 <= 1
    assert d.fits([(1, [(0, 100, None)] * 3)], 100)  # 0.5 + 0.4
    assert not d.fits([(1, [(0, 100, None)] * 5)], 100)  # 0.5 + 0.6
    d.done_at = d.done_at[:1]  # one pass in: the time so far per lane, 0.3 s / 100 lanes
    assert d.fits([], 100) and not d.fits([], 200)


def test_wait_keeps_the_batches_finished_by_the_limit():
    start = time.perf_counter()
    d = Deadline(start, 0.05, workers=2)
    jobs = [(0, 4, _Future(start)), (4, 8, _Future(start + 10)), (8, 12, _Future(start))]
    d.done_at = [(start, 4)]
    kept = d.wait(jobs)
    assert [lo for lo, _, _ in kept] == [0, 8] and time.perf_counter() - start < 1.0
    assert Deadline(start, 10.0, 2).wait([(0, 4, _Future(start))]) is None


def test_wait_before_any_pass_waits_for_the_whole_pass():
    start = time.perf_counter()
    d = Deadline(start, 0.01, workers=2)
    assert d.wait([(0, 4, _Future(start + 0.05))]) is None and time.perf_counter() - start >= 0.05


def test_a_cut_pass_counts_samples_per_pixel():
    film = Film(4, 1)
    film.add_lanes(0, 8, 2, np.ones((3, 8), np.float32))  # a pass of 2 spp: every pixel 1.0
    film.samples = 2
    film.add_lanes(0, 3, 2, np.full((3, 3), 4.0, np.float32), first=2)  # pixel 0 two more, pixel 1 one
    film.add_extra(0, 3, 2)
    assert film.counts().tolist() == [4, 3, 2, 2]
    assert np.allclose(film.image()[0, :, 0], [(2 + 8) / 4, (2 + 4) / 3, 1.0, 1.0])
    var = film.variance_of_mean()[0, :, 0]
    mean1 = 6 / 3
    assert np.isclose(var[1], (np.sum((np.array([1, 1, 4.0]) - mean1) ** 2) / 2) / 3, rtol=1e-6)


def test_a_render_cut_at_its_limit_by_a_wrong_prediction(monkeypatch):
    """Every pass predicted to fit: the limit then cuts the pass in flight at a batch boundary;
    the render still ends near its limit, every pixel with a sample, the image close to a full one."""
    monkeypatch.setattr(deadline_module.Deadline, "fits", lambda self, pending, lanes: True)
    scene = pathtracer.load_scene(CORNELL_OBJ)
    r = pathtracer.render(scene, width=256, height=256, time_limit=0.8, threads=2, parallel="threads",
                          batch_size=4096)
    assert r.stopped_by == "time-limit" and r.seconds <= 0.8 + 0.2
    assert r.cut_samples > 0 and r.settings["cut_samples"] == r.cut_samples
    assert np.all(np.isfinite(r.image)) and r.spp >= 1
    full = pathtracer.render(scene, width=256, height=256, spp=r.spp + 1, threads=2)
    assert abs(float(r.image.mean()) / float(full.image.mean()) - 1) < 0.05
