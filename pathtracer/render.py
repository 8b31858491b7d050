"""Render orchestration: passes over the image, batches of paths, threads.

A pass adds ``spp_per_pass`` samples to every pixel. Its lanes (pixel-major)
are cut into fixed batches; batch b of pass k draws all of its random numbers
from the stream (seed, k, b), and batches are accumulated in order, so the
image is bit-identical for a seed whatever the number of threads.
"""
from __future__ import annotations

import os
import time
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

SAMPLERS = ("sobol", "independent")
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

    @property
    def relative_error(self) -> float:
        """Estimated relative RMS error of the image, sqrt(sum var(mean) / sum mean^2), from the
        per-pixel sample variance (inf with fewer than 2 samples)."""
        return relative_error(self.image, self.variance)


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
        raise PathtracerError(f"{scene.source}: the scene's emitters have zero area "
                              f"({scene.dropped_emitters} degenerate emissive triangle(s))")
    if max(background) <= 0 and not allow_dark:
        raise PathtracerError(f"{scene.source}: the scene has no emitter and no --background, so the "
                              "image would be black (pass --allow-dark to render it anyway)")


def render(scene, width: int = 512, height: int = 512, spp: int = 16, seed: int = 0,
           max_depth: int = 8, pdf_convention="projected", background=(0.0, 0.0, 0.0),
           camera=None, camera_index=None, threads=None, batch_size: int = DEFAULT_BATCH,
           progress=None, should_stop=None, rr_depth: int = 5, allow_dark: bool = True,
           environment=None, time_limit: float | None = None, target_error: float | None = None,
           sampler: str = "sobol") -> RenderResult:
    """Render ``scene`` and return the image (H, W, 3) float32 linear RGB.

    progress(done_spp, total_spp) is called after each pass; should_stop() is
    polled between passes (an interrupted render keeps the samples it has).
    environment: an equirectangular EXR path or an environment.EnvironmentMap (not with background).
    time_limit (seconds) and target_error (relative RMS error, see RenderResult.relative_error)
    stop the render early, after the pass that reached them; spp is then the maximum.
    sampler: "sobol" (pixel position, and light point and BSDF direction of the first bounces from
    shuffled Owen-scrambled Sobol pairs, see sampler.py) or "independent" (all pseudo-random).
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
    if len(background) != 3 or not all(np.isfinite(background)) or min(background) < 0:
        raise PathtracerError("--background must be three finite non-negative numbers")
    convention = Convention.parse(pdf_convention)
    if sampler not in SAMPLERS:
        raise PathtracerError(f"unknown sampler {sampler!r}: choose one of {', '.join(SAMPLERS)}")
    if isinstance(environment, (str, bytes)) or hasattr(environment, "__fspath__"):
        from .environment import EnvironmentMap
        from .exr import read_exr
        environment = EnvironmentMap(read_exr(str(environment))[0], name=str(environment))
    if environment is not None and max(background) > 0:
        raise PathtracerError("--environment and --background cannot be used together")
    check_lighting(scene, background, allow_dark, environment)
    threads = max(1, int(threads or os.cpu_count() or 1))

    cam = choose_camera(scene, camera_index, camera, aspect=width / height)
    rays = RayGenerator(cam, width, height, scene.center)
    integrator = PathIntegrator(scene, TraceSettings(max_depth=max_depth, convention=convention,
                                                     background=background, rr_depth=rr_depth,
                                                     environment=environment))
    film = Film(width, height)

    n_pixels = width * height
    spp_per_pass = int(max(1, min(spp, batch_size // n_pixels)))

    def batches(count: int):
        """Lane ranges [lo, hi) of a pass with `count` samples per pixel (pixel-major)."""
        lanes = n_pixels * count
        k = -(-lanes // batch_size)
        return [(b * lanes // k, (b + 1) * lanes // k) for b in range(k)]

    def run_batch(pass_index: int, batch_index: int, count: int, first: int, lo: int, hi: int):
        """Lanes [lo, hi) of a pass whose samples are numbers first .. first + count - 1 of each pixel."""
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence([seed, pass_index, batch_index])))
        lanes = np.arange(lo, hi, dtype=np.int64)
        pixel = lanes // count
        ld = SobolSampler(pixel, first + lanes % count, seed) if sampler == "sobol" else None
        jitter = rng.random((2, hi - lo), dtype=np.float32) if ld is None else ld.pair(0)
        origin, direction = rays.generate(pixel, jitter[0], jitter[1])
        return integrator.trace(origin, direction, rng, ld)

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
        if target_error is not None and film.samples >= 2 and \
                relative_error(film.image(), film.variance_of_mean()) <= target_error:
            return "target-error"
        return None

    with ThreadPoolExecutor(max_workers=threads) as pool:
        # Two passes in flight: the pool starts the next pass while this thread adds the last one
        # to the film, and a pass's slowest batch does not leave the other threads idle.
        stopping = False
        while True:
            while not stopping and submitted < spp and len(pending) < 2:
                count = min(spp_per_pass, spp - submitted)
                jobs = [(lo, hi, pool.submit(run_batch, pass_index, b, count, submitted, lo, hi))
                        for b, (lo, hi) in enumerate(batches(count))]
                pending.append((count, jobs))
                submitted += count
                pass_index += 1
            if not pending:
                break
            count, jobs = pending.popleft()
            for lo, hi, job in jobs:  # accumulate in batch order: deterministic sums
                film.add_lanes(lo, hi, count, job.result())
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
        embree_seconds=integrator.accel.timer.seconds, rays=integrator.accel.timer.rays,
        interrupted=interrupted, stopped_by=stopped_by,
        settings={"spp": film.samples, "seed": seed, "max_depth": max_depth,
                  "pdf_convention": convention.value, "sampler": sampler, "width": width, "height": height,
                  "background": background, "camera": cam.name,
                  "environment": getattr(environment, "name", "") or "none"},
    )
