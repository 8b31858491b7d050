"""Determinism, the film, EXR output, and agreement of the three pdf conventions."""
import numpy as np
import pytest

import pathtracer
from pathtracer.exr import read_exr, write_exr
from pathtracer.film import Film
from pathtracer.files import atomic_write
from pathtracer.preview import png_bytes

from conftest import CORNELL_GLTF


@pytest.fixture(scope="module")
def cornell():
    return pathtracer.load_scene(CORNELL_GLTF)


def test_forked_workers_give_the_same_image_as_threads(cornell):
    kw = dict(spp=5, seed=3, threads=2, batch_size=700)
    a = pathtracer.render(cornell, 40, 30, parallel="threads", **kw)
    b = pathtracer.render(cornell, 40, 30, parallel="processes", **kw)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.variance, b.variance)
    assert a.rays == b.rays and b.embree_seconds > 0


def test_same_seed_same_image_whatever_the_threads(cornell):
    a = pathtracer.render(cornell, 40, 30, spp=6, seed=11, threads=1, batch_size=1000)
    b = pathtracer.render(cornell, 40, 30, spp=6, seed=11, threads=2, batch_size=1000)
    c = pathtracer.render(cornell, 40, 30, spp=6, seed=12, threads=2, batch_size=1000)
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)


def test_interrupted_render_keeps_whole_passes(cornell):
    calls = []
    result = pathtracer.render(cornell, 16, 16, spp=40, batch_size=16 * 16 * 4,
                               should_stop=lambda: len(calls) >= 2,
                               progress=lambda done, total: calls.append(done))
    # the stop is seen after pass 2; pass 3 was already in flight (two passes are) and is kept
    assert result.interrupted and result.spp == 12 and result.settings["spp"] == 12
    assert calls == [4, 8, 12]


def test_conventions_agree_on_the_cornell_box(cornell):
    """Block means (8x8 pixels) of the four conventions agree within 4.5 sigma (Sidak-style bound
    for 48 blocks x 3 channels x 3 pairs at 1%). The glTF box is metallic-roughness (GGX): its
    lobes report p_sa under FLAGGED, so MIS converts."""
    images = {}
    for convention in ("projected", "solid-angle", "reciprocal", "flagged"):
        images[convention] = pathtracer.render(cornell, 48, 64, spp=48, seed=hash(convention) % 1000,
                                               pdf_convention=convention)
    def blocks(a):
        return a.reshape(8, 8, 6, 8, 3).mean(axis=(1, 3))
    base = images["projected"]
    for other in ("solid-angle", "reciprocal", "flagged"):
        r = images[other]
        diff = blocks(base.image) - blocks(r.image)
        sigma = np.sqrt((blocks(base.variance) + blocks(r.variance)) / 64)
        z = np.abs(diff) / np.maximum(sigma, 1e-12)
        assert z.max() < 4.5, (other, z.max())


def test_film_accumulates_in_float64():
    film = Film(1, 1)
    one = np.ones((3, 1), np.float32)
    film.add_lanes(0, 1, 1, one * np.float32(2.0 ** 24))
    for _ in range(4):
        film.add_lanes(0, 1, 1, one)  # a float32 sum would stay at 2^24
    assert film.sum[0, 0] == 2.0 ** 24 + 4
    # lanes of two samples per pixel, cut mid-pixel: each pixel gets the sum of its own lanes
    film = Film(3, 1)
    values = np.arange(6, dtype=np.float32)[None, :].repeat(3, axis=0)
    film.add_lanes(0, 3, 2, values[:, :3])
    film.add_lanes(3, 6, 2, values[:, 3:])
    np.testing.assert_array_equal(film.sum[:, 0], [0 + 1, 2 + 3, 4 + 5])
    np.testing.assert_array_equal(film.sum_sq[:, 0], [0 + 1, 4 + 9, 16 + 25])


def test_exr_round_trip_with_header(tmp_path):
    rng = np.random.default_rng(0)
    image = rng.random((7, 5, 3), dtype=np.float32) * 100
    path = str(tmp_path / "x.exr")
    write_exr(path, image, {"spp": 3, "pdf_convention": "projected"})
    back, attributes = read_exr(path)
    assert np.array_equal(back, image)
    assert attributes["spp"] == "3" and attributes["pdf_convention"] == "projected"
    assert [p.name for p in tmp_path.iterdir()] == ["x.exr"]  # no temporary left behind


def test_failed_write_leaves_old_file_intact(tmp_path):
    path = tmp_path / "keep.exr"
    path.write_bytes(b"old")

    def half_then_fail(tmp):
        with open(tmp, "wb") as handle:
            handle.write(b"partial")
        raise KeyboardInterrupt  # e.g. Ctrl-C in the middle of writing

    with pytest.raises(KeyboardInterrupt):
        atomic_write(str(path), half_then_fail)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.exr"]


def test_png_preview_is_valid():
    data = png_bytes(np.full((3, 4, 3), 0.5, np.float32))
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and b"IHDR" in data and data.endswith(b"IEND\xaeB`\x82")


def test_relative_error_estimate_matches_the_actual_error(cornell):
    """With independent samples the variance-based estimate of the relative RMS error agrees
    (within 25%) with the error measured against an independent high-spp render."""
    from pathtracer.render import relative_error
    reference = pathtracer.render(cornell, 16, 16, spp=2048, seed=100).image.astype(np.float64)
    low = pathtracer.render(cornell, 16, 16, spp=32, seed=1, sampler="independent")
    actual = np.sqrt(np.sum((low.image - reference) ** 2) / np.sum(reference ** 2))
    assert low.relative_error == pytest.approx(actual, rel=0.25)
    assert relative_error(np.zeros((2, 2, 3)), np.zeros((2, 2, 3))) == 0.0


def test_sobol_sampler_beats_independent_and_the_estimate_is_conservative(cornell):
    """Stratified pixel, light and BSDF samples lower the actual error at equal spp (median of 3
    seeds), and the iid variance estimate then overstates it."""
    reference = pathtracer.render(cornell, 16, 16, spp=2048, seed=100).image.astype(np.float64)

    def error(result):
        return np.sqrt(np.sum((result.image - reference) ** 2) / np.sum(reference ** 2))
    runs = {s: [pathtracer.render(cornell, 16, 16, spp=32, seed=k, sampler=s) for k in range(3)]
            for s in ("independent", "sobol")}
    iid, ld = (np.median([error(r) for r in runs[s]]) for s in ("independent", "sobol"))
    assert ld < 0.8 * iid, (ld, iid)
    assert all(error(r) < r.relative_error for r in runs["sobol"])


@pytest.mark.parametrize("parallel", ["threads", "processes"])
def test_memory_does_not_grow_with_passes(cornell, parallel):
    """Finished batches are freed when added to the film, not left to the cyclic garbage
    collector (disabled here, so any reference cycle holding results would show as growth)."""
    import gc
    import tracemalloc
    seen = []
    gc.disable()
    tracemalloc.start()
    try:
        pathtracer.render(cornell, 96, 96, spp=40, batch_size=4096, threads=2, parallel=parallel,
                          progress=lambda done, total: seen.append(tracemalloc.get_traced_memory()[0]))
    finally:
        tracemalloc.stop()
        gc.enable()
    # 30 passes of results would be 30 x 96^2 x 12 bytes = 3.3 MB if they were kept
    assert seen[-1] - seen[9] < 2 ** 20, (seen[9], seen[-1])


def test_sobol_target_error_estimate_tracks_the_actual_error(cornell):
    """With a target error the Sobol sampler runs two independently scrambled sequences per pixel
    and estimates the error from their spread: over 6 seeds its RMS matches the actual RMS error
    (against an 8192-spp reference) within 25%, where the iid estimate overstates it ~3x."""
    reference = pathtracer.render(cornell, 16, 16, spp=8192, seed=100, sampler="independent").image.astype(np.float64)
    actual, estimated = [], []
    for seed in range(6):
        r = pathtracer.render(cornell, 16, 16, spp=32, seed=seed, target_error=1e-9)  # never reached: all 32 spp
        assert r.spp == 32 and r.paired_variance is not None
        actual.append(np.sqrt(np.sum((r.image - reference) ** 2) / np.sum(reference ** 2)))
        estimated.append(r.relative_error)
    rms_actual, rms_estimated = np.sqrt(np.mean(np.square(actual))), np.sqrt(np.mean(np.square(estimated)))
    assert rms_estimated == pytest.approx(rms_actual, rel=0.25), (actual, estimated)
