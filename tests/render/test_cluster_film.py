"""The film kept on a cluster's workers (render/cluster_film.py) and the tiles it is cut into
(render/film.py, render/passes.py): batches never cross a tile, a tile's sums on a worker are the
local film's bit for bit, no per-sample result reaches the client, a worker that joins takes work
and one killed mid-render changes nothing."""
import os
import signal
import time

import numpy as np
import pytest

import pathtracer
from pathtracer.render import film as film_module
from pathtracer.render.film import Film, tiles
from pathtracer.render.passes import _batches
from pathtracer.render.result import relative_error

from tests.conftest import CORNELL_OBJ

WAIT = 60  # seconds a test waits for the cluster to reach a state (not a measurement)


def test_batches_stay_inside_tiles_and_cover_every_lane(monkeypatch):
    monkeypatch.setattr(film_module, "TILE_PIXELS", 100)
    for n_pixels, count, batch in ((1000, 1, 64), (1001, 3, 50), (99, 4, 1000), (250, 2, 7)):
        got = _batches(n_pixels, count, batch)
        assert got[0][0] == 0 and got[-1][1] == n_pixels * count
        assert all(a[1] == b[0] for a, b in zip(got, got[1:])) and all(hi - lo <= batch for lo, hi in got)
        edges = {t0 * count for t0, _ in tiles(n_pixels)}
        assert all(not any(lo < e < hi for e in edges) for lo, hi in got)  # no batch crosses a tile's edge
    # an image of one tile keeps the batches it always had: the lanes in equal parts
    lanes, k = 99 * 4, -(-99 * 4 // 50)
    assert _batches(99, 4, 50) == [(b * lanes // k, (b + 1) * lanes // k) for b in range(k)]


def test_the_tiled_error_estimate_is_the_whole_image_one_for_one_tile(monkeypatch):
    rng = np.random.default_rng(2)
    film = Film(30, 20, paired=True)
    for first in range(6):
        film.add_lanes(0, 600, 1, rng.random((3, 600)).astype(np.float32), first)
        film.samples += 1
    for paired, variance in ((True, film.paired_error_variance()), (False, film.variance_of_mean())):
        whole = relative_error(film.image(), variance)
        assert film.relative_error(paired) == whole  # one tile: the same sums, bit for bit
        monkeypatch.setattr(film_module, "TILE_PIXELS", 64)  # ten tiles: the same sums in another order
        assert len(tiles(600)) == 10 and film.relative_error(paired) == pytest.approx(whole, rel=1e-12)
        monkeypatch.undo()
    # views: a tile's arrays are the film's own
    part = film.tile(100, 250)
    assert part.width == 150 and np.shares_memory(part.sum, film.sum) and part.samples == film.samples


distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=50) as local, distributed.Client(local) as client:
        yield local, client


@pytest.fixture
def small_tiles(monkeypatch):
    """Tiles of 256 pixels (a 32x32 image is four), tasks of a few batches."""
    from pathtracer.render import cluster as cluster_module
    monkeypatch.setattr(film_module, "TILE_PIXELS", 256)
    monkeypatch.setattr(cluster_module, "TASK_LANES", 1024)

    def no_samples_to_the_client(self, task, index):
        raise AssertionError("a batch's samples were brought to the client")
    monkeypatch.setattr(cluster_module.DaskPool, "value", no_samples_to_the_client)


@pytest.fixture(scope="module")
def cornell():
    return pathtracer.load_scene(CORNELL_OBJ)


def _same_bits(a, b) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _workers(client, n: int) -> None:
    deadline = time.monotonic() + WAIT
    while len(client.nthreads()) != n:
        assert time.monotonic() < deadline, f"the cluster did not reach {n} worker(s)"
        time.sleep(0.1)


def test_tiles_on_the_workers_are_the_local_film_bit_for_bit(cluster, cornell, small_tiles):
    _, client = cluster
    options = dict(spp=6, seed=4, batch_size=100, aovs=("albedo", "depth", "variance"))
    here = pathtracer.render(cornell, 32, 32, **options)
    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client)
    assert _same_bits(here.image, there.image) and _same_bits(here.variance, there.variance)
    for name in ("albedo", "depth"):
        assert _same_bits(here.aovs[name], there.aovs[name])
    assert there.rays == here.rays and there.spp == 6
    # several samples a pixel and pass (16x16 = one tile of 256), and a target error's paired sums over four tiles
    assert _same_bits(pathtracer.render(cornell, 16, 16, spp=8, seed=2, batch_size=1024).image,
                      pathtracer.render(cornell, 16, 16, spp=8, seed=2, batch_size=1024, scheduler=client).image)
    options = dict(spp=300, seed=3, batch_size=200, target_error=0.2)
    here = pathtracer.render(cornell, 32, 32, **options)
    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client)
    assert here.stopped_by == there.stopped_by == "target-error" and here.spp == there.spp < 300
    assert _same_bits(here.image, there.image) and _same_bits(here.paired_variance, there.paired_variance)


def test_a_worker_killed_mid_render_loses_no_tile(cluster, cornell, small_tiles):
    _, client = cluster
    _workers(client, 2)
    options = dict(spp=24, seed=9, batch_size=128)
    victim = sorted(client.run(os.getpid).values())[0]
    killed = []

    def kill_after_the_third_pass(done, total):
        if done == 3 and not killed:
            os.kill(victim, signal.SIGKILL)  # the tiles it held are recomputed from their lineage
            killed.append(done)

    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client, progress=kill_after_the_third_pass)
    here = pathtracer.render(cornell, 32, 32, **options)
    assert killed == [3] and there.spp == 24
    assert _same_bits(here.image, there.image)
    _workers(client, 2)


def test_a_worker_that_joins_mid_render_takes_tasks(cluster, cornell, small_tiles):
    local, client = cluster
    local.scale(1)
    _workers(client, 1)
    before = set(client.nthreads())
    joined = []

    def add_a_worker(done, total):
        if not joined:
            local.scale(2)
            _workers(client, 2)
            joined.append(done)

    try:
        with distributed.get_task_stream(client) as stream:
            there = pathtracer.render(cornell, 32, 32, spp=40, seed=6, batch_size=128, scheduler=client,
                                      progress=add_a_worker)
        newcomer = set(client.nthreads()) - before
        assert joined == [1] and len(newcomer) == 1
        worked = {r["worker"] for r in stream.data if str(r["key"]).startswith("pathtracer-batches")}
        assert newcomer <= worked  # the new worker rendered batches of this render
        assert _same_bits(there.image, pathtracer.render(cornell, 32, 32, spp=40, seed=6, batch_size=128).image)
    finally:
        local.scale(2)
        _workers(client, 2)


def test_a_guided_render_keeps_its_film_and_the_guides_records_on_the_workers(cluster, cornell, small_tiles):
    """Training reads the film and the summed records at the end of each iteration: they come to the
    client then (no batch's samples ever do) and the image is still the local one."""
    _, client = cluster
    options = dict(spp=24, seed=5, batch_size=300, guiding="on")
    with distributed.get_task_stream(client) as stream:
        there = pathtracer.render(cornell, 32, 24, **options, scheduler=client)
    keys = [str(r["key"]) for r in stream.data]
    assert any(k.startswith("pathtracer-stats") for k in keys) and any(k.startswith("pathtracer-tile") for k in keys)
    assert _same_bits(there.image, pathtracer.render(cornell, 32, 24, **options).image)
    assert there.guide is not None and there.guide.iteration >= 2


def test_cli_denoise_and_aovs_with_a_scheduler_write_the_local_file(cluster, tmp_path):
    """--denoise (Open Image Denoise on the gathered film, on the client, from the albedo and normal
    layers summed on the workers) and --aov with --scheduler: the denoised image is the local one."""
    pytest.importorskip("pyoidn")
    import subprocess
    import sys

    from pathtracer.io.exr import read_exr
    local, _ = cluster
    files = []
    for where in ((), ("--scheduler", local.scheduler_address)):
        out = tmp_path / f"d{len(files)}.exr"
        args = ["-o", out, "--width", 24, "--spp", 4, "--seed", 3, "--denoise", "--aov", "depth", *where]
        run = subprocess.run([sys.executable, "-m", "pathtracer.cli", "render", CORNELL_OBJ, *map(str, args)],
                             capture_output=True, text=True, timeout=WAIT)
        assert run.returncode == 0, run.stderr
        files.append(read_exr(str(out)))
    (here, _), (there, header) = files
    assert header["denoised"] == "true" and header["workers"] == 2
    assert _same_bits(here, there)
