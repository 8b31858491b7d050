"""Render settings and their validation, determinism, the film, EXR output, and agreement of the
three pdf conventions."""
import dataclasses

import numpy as np
import pytest

import pathtracer
from pathtracer import RenderSettings, SettingsError
from pathtracer.scene.camera import look_at
from pathtracer.io.exr import read_exr, write_exr
from pathtracer.render.film import Film
from pathtracer.io.files import atomic_write
from pathtracer.core.measures import Convention
from pathtracer.render.setup import view

from tests.conftest import CORNELL_GLTF, CORNELL_OBJ


@pytest.fixture(scope="module")
def cornell():
    return pathtracer.load_scene(CORNELL_GLTF)


def test_forked_workers_give_the_same_image_as_threads(cornell):
    kw = dict(spp=5, seed=3, threads=2, batch_size=700)
    a = pathtracer.render(cornell, 40, 30, parallel="threads", **kw)
    b = pathtracer.render(cornell, 40, 30, parallel="processes", **kw)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.variance, b.variance)
    assert a.rays == b.rays and b.embree_seconds > 0


@pytest.mark.parametrize("options, fields, message", [
    ({"width": 0}, ("width",), "width must be at least 1 (got 0)"),
    ({"height": -16}, ("height",), "height must be at least 1"),
    ({"width": 1.5}, ("width",), "width must be an integer"),
    ({"spp": 0}, ("spp",), "spp must be in [1, 2147483647] (got 0)"),
    ({"spp": 2 ** 31}, ("spp",), "spp must be in [1, "),
    ({"spp": True}, ("spp",), "spp must be an integer"),
    ({"seed": -1}, ("seed",), "seed must be in [0, 9223372036854775807]"),
    ({"seed": 2 ** 64}, ("seed",), "seed must be in [0, "),
    ({"sampler": "halton"}, ("sampler",), "sampler must be one of sobol, independent (got 'halton')"),
    ({"time_limit": 0}, ("time_limit",), "time_limit must be in (0, inf) (got 0)"),
    ({"time_limit": float("inf")}, ("time_limit",), "time_limit is not a finite number"),
    ({"target_error": -0.1}, ("target_error",), "target_error must be in (0, inf)"),
    ({"target_error": float("nan")}, ("target_error",), "target_error is not a finite number"),
    ({"target_error": "0.1"}, ("target_error",), "target_error must be a number"),
    ({"aovs": ("depth", "uv")}, ("aovs",), "aovs must be one of albedo, normal, depth, position, variance (got 'uv')"),
    ({"max_depth": 0}, ("max_depth",), "max_depth must be -1 (unlimited) or at least 1 (got 0)"),
    ({"max_depth": -2}, ("max_depth",), "max_depth must be -1 (unlimited) or at least 1 (got -2)"),
    ({"rr_depth": -1}, ("rr_depth",), "rr_depth must be at least 0"),
    ({"pdf_convention": "area"}, ("pdf_convention",), "pdf_convention must be one of solid-angle, projected"),
    ({"background": (1, 2)}, ("background",), "background must be three finite numbers"),
    ({"background": (float("nan"), 0, 0)}, ("background",), "background must be three finite numbers"),
    ({"background": "1,1,1"}, ("background",), "background must be three finite numbers"),
    ({"background": (1, -1, 1)}, ("background",), "must be finite, non-negative and below"),
    ({"background": (2e18, 0, 0)}, ("background",), "4 pi x radiance 2.513e+19 must be"),
    ({"environment": 3}, ("environment",), "environment must be an EXR file's path or an EnvironmentMap"),
    ({"environment": "e.exr", "background": (0.5, 0.5, 0.5)}, ("environment", "background"), "cannot be used together"),
    ({"input_limits": 5}, ("input_limits",), "input_limits must be a files.InputLimits"),
    ({"camera": "front"}, ("camera",), "camera must be a scene.Camera"),
    ({"camera_index": -1}, ("camera_index",), "camera_index must be at least 0"),
    ({"look_from": (1, 1, 1)}, ("look_from", "look_at"), "look_from and look_at must be given together"),
    ({"look_at": (0, 0, 0)}, ("look_from", "look_at"), "must be given together"),
    ({"look_from": (np.inf, 0, 0), "look_at": (0, 0, 0)}, ("look_from",), "look_from must be three finite numbers"),
    ({"look_from": (1, 1, 1), "look_at": (1, 1, 1)}, ("look_from", "look_at", "up"), "are the same point"),
    ({"look_from": (0, 1, 3), "look_at": (0, 1, 0), "up": (0, 0, 0)}, ("look_from", "look_at", "up"), "up direction is parallel"),
    ({"camera": look_at((0, 0, 1), (0, 0, 0)), "look_from": (0, 0, 1), "look_at": (0, 0, 0)},
     ("camera", "look_from"), "camera and look_from cannot be used together"),
    ({"fov": 0}, ("fov",), "fov must be in (0, 180) (got 0)"),
    ({"fov": 180}, ("fov",), "fov must be in (0, 180)"),
    ({"fov": 1e39}, ("fov",), "fov must be in (0, 180) (got 1e+39)"),
    ({"threads": 0}, ("threads",), "threads must be in [1, 1024] (got 0)"),
    ({"parallel": "gpu"}, ("parallel",), "parallel must be one of auto, threads, processes (got 'gpu')"),
    ({"batch_size": 0}, ("batch_size",), "batch_size must be at least 1"),
])
def test_settings_refuse_a_bad_value_naming_it(options, fields, message):
    """Every rule on a render option, checked when the settings are made (nothing read yet)."""
    with pytest.raises(SettingsError) as info:
        RenderSettings(**options)
    assert message in str(info.value) and info.value.fields == fields
    assert isinstance(info.value, pathtracer.PathtracerError)
    if message.startswith(fields[0]):  # the CLI names the same fields as its options
        assert info.value.named(lambda f: f"'--{f}'").startswith(f"'--{fields[0]}'")


def test_settings_are_normalised_and_validated_again_on_replace():
    s = RenderSettings(width=np.int64(40), spp=np.int32(8), background=(1, 0, 0.5), pdf_convention="solid_angle",
                       aovs="variance", look_from=[0, 1, 3], look_at=np.zeros(3), fov=np.float32(30))
    assert type(s.width) is int and type(s.spp) is int and s.background == (1.0, 0.0, 0.5)
    assert s.pdf_convention is Convention.SOLID_ANGLE and s.aovs == ("variance",) and s.look_from == (0.0, 1.0, 3.0)
    assert s == RenderSettings(width=40, spp=8, background=(1.0, 0.0, 0.5), pdf_convention=Convention.SOLID_ANGLE,
                               aovs=("variance",), look_from=(0, 1, 3), look_at=(0, 0, 0), fov=30)
    assert s.look_at_camera().fov_y == 30 and RenderSettings().look_at_camera() is None
    with pytest.raises(SettingsError, match="spp"):
        dataclasses.replace(s, spp=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.spp = 4
    assert RenderSettings().samples_per_pixel == 64 and RenderSettings(time_limit=1).samples_per_pixel == 2 ** 31 - 1
    assert RenderSettings(spp=3, target_error=0.1).samples_per_pixel == 3
    assert RenderSettings().background_radiance == (0.0, 0.0, 0.0)
    # a black background is no background, and may then go with an environment (once an error)
    assert RenderSettings(background=(0, 0, 0)).background is None
    assert RenderSettings(background=(0, 0, 0), environment="e.exr").environment == "e.exr"


def test_settings_object_and_keywords_render_the_same_image(cornell):
    kw = dict(spp=3, seed=7, max_depth=4, pdf_convention="flagged", sampler="independent", batch_size=900,
              background=(0.1, 0.2, 0.3))
    settings = RenderSettings(width=20, height=12, **kw)
    a = pathtracer.render(cornell, settings)
    b = pathtracer.render(cornell, 20, 12, **kw)
    c = pathtracer.render(cornell, settings=settings)
    d = pathtracer.render(cornell, RenderSettings(width=8, height=8, **kw), width=20, height=12)  # keywords replace
    for other in (b, c, d):
        assert np.array_equal(a.image, other.image) and np.array_equal(a.variance, other.variance)
        assert a.settings == other.settings
    with pytest.raises(TypeError, match="multiple values for 'width'"):
        pathtracer.render(cornell, 20, 12, width=20)
    with pytest.raises(TypeError, match="no_such_option"):
        pathtracer.render(cornell, 20, 12, no_such_option=1)


def test_view_follows_the_camera_aspect_and_frames_a_scene_without_camera(cornell):
    """The image size from the camera's aspect ratio and the framing camera, in the library as in
    the CLI; fov overrides a perspective scene camera without changing the scene's."""
    wide = pathtracer.load_scene(CORNELL_GLTF)
    wide.cameras[0] = dataclasses.replace(wide.cameras[0], aspect=2.0)
    assert view(wide, RenderSettings(width=40))[1:] == (40, 20)
    assert view(wide, RenderSettings(height=10))[1:] == (20, 10)
    assert view(wide, RenderSettings())[1:] == (512, 256)
    camera, width, height = view(cornell, RenderSettings(width=16, fov=20))
    assert camera.fov_y == 20 and cornell.cameras[0].fov_y != 20 and (width, height) == (16, 16)
    box = pathtracer.load_scene(CORNELL_OBJ)
    camera, width, height = view(box, RenderSettings(width=30, height=10))
    assert camera.name == "framed" and (width, height) == (30, 10)
    assert view(box, RenderSettings(look_from=(0, 0, 5), look_at=(0, 0, 0)))[0].name == "look-at"
    with pytest.raises(pathtracer.PathtracerError, match="camera 3 does not exist"):
        view(cornell, RenderSettings(camera_index=3))
    with pytest.warns(UserWarning, match="differs from the camera's"):
        view(wide, RenderSettings(width=10, height=10))


def test_same_seed_same_image_whatever_the_threads(cornell):
    a = pathtracer.render(cornell, 40, 30, spp=6, seed=11, threads=1, batch_size=1000)
    b = pathtracer.render(cornell, 40, 30, spp=6, seed=11, threads=2, batch_size=1000)
    c = pathtracer.render(cornell, 40, 30, spp=6, seed=12, threads=2, batch_size=1000)
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)


def test_interrupted_render_keeps_whole_passes(cornell):
    calls = []
    result = pathtracer.render(cornell, 16, 16, spp=40, batch_size=16 * 16 * 4, guiding="off",  # passes of 4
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
    np.testing.assert_array_equal(film.sum[0], [0 + 1, 2 + 3, 4 + 5])  # (3, pixels): component-major
    np.testing.assert_array_equal(film.sum_sq[0], [0 + 1, 4 + 9, 16 + 25])


def test_exr_round_trip_with_header(tmp_path):
    rng = np.random.default_rng(0)
    image = rng.random((7, 5, 3), dtype=np.float32) * 100
    path = str(tmp_path / "x.exr")
    write_exr(path, image, {"spp": 3, "pdf_convention": "projected", "seconds": 0.1, "seed": 2 ** 40,
                            "background": (0.5, 0, 1), "interrupted": True})
    back, attributes = read_exr(path)
    assert np.array_equal(back, image)
    # natural types: an int, a str, a float (32 bits in the file, read as the decimal written),
    # a v3f; an int beyond EXR's 32 bits and a bool as strings
    assert attributes == {"spp": 3, "pdf_convention": "projected", "seconds": 0.1, "seed": str(2 ** 40),
                          "background": (0.5, 0.0, 1.0), "interrupted": "true"}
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




def test_relative_error_estimate_matches_the_actual_error(cornell):
    """With independent samples the variance-based estimate of the relative RMS error agrees
    (within 25%) with the error measured against an independent high-spp render."""
    from pathtracer.render.result import relative_error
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


_TIMED_RENDER = """
import sys, pathtracer
scene = pathtracer.load_scene(sys.argv[1])
r = pathtracer.render(scene, width=int(sys.argv[3]), height=int(sys.argv[3]), time_limit=float(sys.argv[2]), threads=2)
print(r.seconds, r.spp, r.stopped_by)
"""


@pytest.mark.parametrize("limit, size", [(1.5, 384), (2.0, 512)])  # keeping the pass in flight overran by 0.24-0.64 s
def test_time_limit_holds_on_a_loaded_machine(limit, size):
    """Two renders at once on the same cores, each stops within max(5% of its limit, 0.2 s) of it
    (a pass of 1 spp takes 0.15-0.5 s here; the first pass, which always runs, well within the limit)."""
    import subprocess
    import sys
    runs = [subprocess.Popen([sys.executable, "-c", _TIMED_RENDER, CORNELL_OBJ, str(limit), str(size)],
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) for _ in range(2)]
    for run in runs:
        out, _ = run.communicate(timeout=120)
        seconds, spp, stopped_by = out.split()
        assert stopped_by == "time-limit" and int(spp) >= 1
        assert float(seconds) <= limit + max(0.05 * limit, 0.2), out
