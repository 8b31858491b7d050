"""Render orchestration: passes over the image, batches of paths, threads.

A pass adds ``spp_per_pass`` samples to every pixel. Its lanes (pixel-major)
are cut into fixed batches; batch b of pass k draws all of its random numbers
from the stream (seed, k, b), and batches are accumulated in order, so the
image is bit-identical for a seed whatever the number of threads.
"""
from __future__ import annotations

import os
import signal
import sys
import time
import warnings
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .camera import RayGenerator, frame_bbox
from .errors import PathtracerError
from .film import Film
from .integrator import PathIntegrator, TraceSettings
from .measures import Convention
from .sampler import SobolSampler
from .scene import check_power

SAMPLERS = ("sobol", "independent")
# Forked worker processes share the scene and BVH copy-on-write and run without a common GIL
# (2 cores: ~1.2-1.3x the throughput of two threads). Linux only: fork is unsafe on macOS and
# absent on Windows. Below PROCESS_MIN_SAMPLES the pool's start-up (~20 ms) is not worth it.
FORK_OK = sys.platform.startswith("linux")
PROCESS_MIN_SAMPLES = 1 << 18
DEFAULT_BATCH = 1 << 15  # paths per batch: amortises Python overhead, bounded memory, >1 batch per pass for threads


@dataclass
class RenderResult:
    """image : (H, W, 3) float32; variance : (H, W, 3) float32 of the pixel means."""

    image: np.ndarray
    variance: np.ndarray
    spp: int
    seconds: float
    embree_seconds: float
    rays: int
    interrupted: bool = False
    settings: dict = field(default_factory=dict)
    stopped_by: str = "spp"  # what ended the render: spp, time-limit, target-error or interrupt
    paired_variance: np.ndarray | None = None  # Film.paired_error_variance: for stratified samples

    @property
    def relative_error(self) -> float:
        """Estimated relative RMS error of the image, sqrt(sum var(mean) / sum mean^2) (inf with
        fewer than 2 samples): var from the per-pixel sample variance, exact for independent
        samples and an overestimate for the Sobol sampler's (3-6x on the Cornell box); with
        paired_variance (Sobol renders with a target error) from the spread of two independent
        sequences per pixel instead."""
        return relative_error(self.image, self.variance if self.paired_variance is None else self.paired_variance)


def relative_error(image: np.ndarray, variance: np.ndarray) -> float:
    power = float(np.sum(np.asarray(image, dtype=np.float64) ** 2))
    if power <= 0:
        return float("inf") if not np.all(np.asarray(variance) == 0) else 0.0
    return float(np.sqrt(np.sum(np.asarray(variance, dtype=np.float64)) / power))


def choose_camera(scene, camera_index=None, camera=None, aspect=1.0):
    """The camera to render with: an explicit one, the scene's N-th, the first, or a framing."""
    if camera is not None:
        return camera
    if camera_index is not None:
        if not 0 <= camera_index < len(scene.cameras):
            raise PathtracerError(f"camera {camera_index} does not exist: the scene has "
                                  f"{len(scene.cameras)} camera(s)")
        return scene.cameras[camera_index]
    if scene.cameras:
        return scene.cameras[0]
    return frame_bbox(scene.bbox_min, scene.bbox_max, aspect=aspect)


def check_lighting(scene, background, allow_dark: bool = False, environment=None) -> None:
    """Refuse to render an image that can only be black, unless asked to."""
    if len(scene.emissive_triangles()) or (scene.lights is not None and len(scene.lights)) or environment is not None:
        return
    if scene.dropped_emitters:
        raise PathtracerError(f"{scene.source}: the scene's emitters have zero area or lie beyond float32's "
                              f"range ({scene.dropped_emitters} emissive triangle(s) dropped)")
    if max(background) <= 0 and not allow_dark:
        raise PathtracerError(f"{scene.source}: the scene has no emitter and no --background, so the "
                              "image would be black (pass --allow-dark to render it anyway)")


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not on every platform
        return None


def _check_film_memory(width: int, height: int, paired: bool) -> None:
    """Refuse an image whose film cannot fit in memory before allocating it: float64 sums and sums
    of squares (48 bytes a pixel, 72 paired) and the float32 image and variance returned (24)."""
    need = width * height * ((72 if paired else 48) + 24)
    have = _physical_memory()
    if have is not None and need > have:
        raise PathtracerError(f"an image of {width}x{height} pixels needs {need / 2**30:.1f} GiB for its film, "
                              f"more than this machine's {have / 2**30:.1f} GiB of memory")


class _BatchJob:
    """Traces one batch: lanes [lo, hi) of a pass whose samples are numbers first .. first +
    count - 1 of each pixel. Returns (radiance (3, hi - lo) float32, Embree seconds, rays)."""

    def __init__(self, integrator, rays, seed: int, sampler: str, replicates: int = 1) -> None:
        self.integrator, self.rays, self.seed, self.sampler = integrator, rays, seed, sampler
        self.replicates = replicates

    def __call__(self, pass_index: int, batch_index: int, count: int, first: int, lo: int, hi: int):
        timer = self.integrator.accel.timer
        before = timer.thread_totals()
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence([self.seed, pass_index, batch_index])))
        lanes = np.arange(lo, hi, dtype=np.int64)
        pixel = lanes // count
        ld = SobolSampler(pixel, first + lanes % count, self.seed, self.replicates) if self.sampler == "sobol" else None
        jitter = rng.random((2, hi - lo), dtype=np.float32) if ld is None else ld.pair(0)
        origin, direction = self.rays.generate(pixel, jitter[0], jitter[1])
        value = self.integrator.trace(origin, direction, rng, ld)
        after = timer.thread_totals()
        return value, after[0] - before[0], after[1] - before[1]


_JOBS = {}  # the jobs forked workers inherit, by key


def _run_forked(key, args):
    return _JOBS[key](*args)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool


class _Pending:
    """An AsyncResult seen as a future (result()); a plain wrapper, no reference cycle that would
    keep finished batches alive until the cyclic garbage collector runs."""

    __slots__ = ("_async",)

    def __init__(self, async_result) -> None:
        self._async = async_result

    def result(self):
        return self._async.get()


class _ProcessPool:
    """Forked workers that inherit `job` (scene, BVH, integrator), with a submit() like an executor's."""

    def __init__(self, job, workers: int) -> None:
        import multiprocessing
        self.key = id(job)
        _JOBS[self.key] = job
        with warnings.catch_warnings():  # 3.12+ warns about fork with threads (BLAS pools): the children only trace
            warnings.simplefilter("ignore", DeprecationWarning)
            self.pool = multiprocessing.get_context("fork").Pool(workers, initializer=_ignore_sigint)

    def submit(self, fn, *args):
        """fn(*args) in a worker; fn must be the pool's job (the workers hold it, not a pickle)."""
        assert fn is _JOBS[self.key]
        return _Pending(self.pool.apply_async(_run_forked, (self.key, args)))

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.pool.terminate()
        self.pool.join()
        _JOBS.pop(self.key, None)


def render(scene, width: int = 512, height: int = 512, spp: int = 16, seed: int = 0,
           max_depth: int = 8, pdf_convention="projected", background=(0.0, 0.0, 0.0),
           camera=None, camera_index=None, threads=None, batch_size: int = DEFAULT_BATCH,
           progress=None, should_stop=None, rr_depth: int = 5, allow_dark: bool = True,
           environment=None, time_limit: float | None = None, target_error: float | None = None,
           sampler: str = "sobol", parallel: str = "auto") -> RenderResult:
    """Render ``scene`` and return the image (H, W, 3) float32 linear RGB.

    progress(done_spp, total_spp) is called after each pass; should_stop() is
    polled between passes (an interrupted render keeps the samples it has).
    environment: an equirectangular EXR path or an environment.EnvironmentMap (not with background).
    time_limit (seconds) and target_error (relative RMS error, see RenderResult.relative_error)
    stop the render early, after the pass that reached them; spp is then the maximum.
    sampler: "sobol" (pixel position, and light point and BSDF direction of the first bounces from
    shuffled Owen-scrambled Sobol pairs, see sampler.py) or "independent" (all pseudo-random).
    parallel: "threads", "processes" (forked workers: no GIL between them; Linux) or "auto"
    (processes for renders of at least PROCESS_MIN_SAMPLES samples with more than one worker).
    The image is the same bit for bit whichever is used.
    """
    if width <= 0 or height <= 0:
        raise PathtracerError(f"image size {width}x{height} must be positive")
    if spp <= 0:
        raise PathtracerError(f"--spp must be at least 1 (got {spp})")
    if time_limit is not None and not time_limit > 0:
        raise PathtracerError(f"--time-limit must be positive (got {time_limit})")
    if target_error is not None and not target_error > 0:
        raise PathtracerError(f"--target-error must be positive (got {target_error})")
    if max_depth == 0 or max_depth < -1:
        raise PathtracerError(f"--max-depth must be -1 or at least 1 (got {max_depth})")
    background = tuple(float(c) for c in background)
    if len(background) != 3:
        raise PathtracerError("--background must be three numbers R,G,B")
    check_power(4 * np.pi * np.asarray(background), "--background: 4 pi x radiance")
    convention = Convention.parse(pdf_convention)
    if parallel not in ("auto", "threads", "processes"):
        raise PathtracerError(f"unknown parallel mode {parallel!r}: choose auto, threads or processes")
    if parallel == "processes" and not FORK_OK:
        raise PathtracerError("parallel='processes' needs fork (Linux); use 'threads'")
    if sampler not in SAMPLERS:
        raise PathtracerError(f"unknown sampler {sampler!r}: choose one of {', '.join(SAMPLERS)}")
    if isinstance(environment, (str, bytes)) or hasattr(environment, "__fspath__"):
        from .environment import load_environment
        environment = load_environment(os.fspath(environment))
    if environment is not None and max(background) > 0:
        raise PathtracerError("--environment and --background cannot be used together")
    check_lighting(scene, background, allow_dark, environment)
    threads = max(1, int(threads or os.cpu_count() or 1))
    _check_film_memory(width, height, sampler == "sobol" and target_error is not None)

    cam = choose_camera(scene, camera_index, camera, aspect=width / height)
    rays = RayGenerator(cam, width, height, scene.center)
    integrator = PathIntegrator(scene, TraceSettings(max_depth=max_depth, convention=convention,
                                                     background=background, rr_depth=rr_depth,
                                                     environment=environment))

    n_pixels = width * height
    spp_per_pass = int(max(1, min(spp, batch_size // n_pixels)))

    def batches(count: int):
        """Lane ranges [lo, hi) of a pass with `count` samples per pixel (pixel-major)."""
        lanes = n_pixels * count
        k = -(-lanes // batch_size)
        return [(b * lanes // k, (b + 1) * lanes // k) for b in range(k)]

    # Sobol samples are not independent, so their sample variance overstates the error (3-6x on
    # the Cornell box): to stop at a target error, two independently scrambled sequences per
    # pixel (even and odd sample numbers) give an unbiased estimate from the spread of their means.
    paired = sampler == "sobol" and target_error is not None
    job = _BatchJob(integrator, rays, seed, sampler, 2 if paired else 1)
    film = Film(width, height, paired)
    start = time.perf_counter()
    interrupted = False
    stopped_by = "spp"
    pass_index = 0
    submitted = 0  # samples per pixel of the passes handed to the pool
    pending = deque()  # passes in flight: (count, [(lo, hi, future)]), accumulated in order

    def stop_reason():
        if should_stop is not None and should_stop():
            return "interrupt"
        if time_limit is not None and film.samples and time.perf_counter() - start >= time_limit:
            return "time-limit"
        if target_error is not None and film.samples >= 2 and relative_error(
                film.image(), film.paired_error_variance() if paired else film.variance_of_mean()) <= target_error:
            return "target-error"
        return None

    use_processes = parallel == "processes" or (
        parallel == "auto" and threads > 1 and FORK_OK and n_pixels * spp >= PROCESS_MIN_SAMPLES)
    embree_seconds, rays_cast = 0.0, 0
    with (_ProcessPool(job, threads) if use_processes else ThreadPoolExecutor(max_workers=threads)) as pool:
        # Two passes in flight: the pool starts the next pass while this thread adds the last one
        # to the film, and a pass's slowest batch does not leave the other workers idle.
        stopping = False
        while True:
            while not stopping and submitted < spp and len(pending) < 2:
                count = min(spp_per_pass, spp - submitted)
                jobs = [(lo, hi, pool.submit(job, pass_index, b, count, submitted, lo, hi))
                        for b, (lo, hi) in enumerate(batches(count))]
                pending.append((count, jobs))
                submitted += count
                pass_index += 1
            if not pending:
                break
            count, jobs = pending.popleft()
            for lo, hi, future in jobs:  # accumulate in batch order: deterministic sums
                value, batch_embree, batch_rays = future.result()
                film.add_lanes(lo, hi, count, value, film.samples)
                embree_seconds += batch_embree
                rays_cast += batch_rays
            film.samples += count
            if progress is not None:
                progress(film.samples, spp)
            if not stopping and film.samples < spp:
                reason = stop_reason()
                if reason is not None:  # the pass already in flight is kept, no new one starts
                    stopping, stopped_by = True, reason
                    interrupted = reason == "interrupt"
    seconds = time.perf_counter() - start
    return RenderResult(
        image=film.image(), variance=film.variance_of_mean(), spp=film.samples, seconds=seconds,
        paired_variance=film.paired_error_variance() if paired else None,
        embree_seconds=embree_seconds, rays=rays_cast,
        interrupted=interrupted, stopped_by=stopped_by,
        settings={"spp": film.samples, "seed": seed, "max_depth": max_depth,
                  "pdf_convention": convention.value, "sampler": sampler, "width": width, "height": height,
                  "background": background, "camera": cam.name,
                  "environment": getattr(environment, "name", "") or "none"},
    )
