"""Render orchestration: the set-up of a render from its settings, passes over the image,
batches of paths, workers.

render(scene, settings) runs three steps: the set-up (_set_up: what the settings resolve to for
this scene: camera, image size, environment map, workers; the scene-dependent checks), the pass
loop (_PassLoop) and the result (_result). A pass adds ``spp_per_pass`` samples to every pixel.
Its lanes (pixel-major) are cut into fixed batches; batch b of pass k draws all of its random
numbers from the stream (seed, k, b), and batches are accumulated in order, so the image is
bit-identical for a seed whatever the number of threads.
"""
from __future__ import annotations

import dataclasses
import os
import signal
import time
import warnings
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .camera import DEFAULT_FOV, RayGenerator, frame_bbox
from .errors import PathtracerError
from .film import Film
from .integrator import AOV_LAYOUT, AOV_ROWS, PathIntegrator, TraceSettings
from .sampler import SobolSampler
from .scene import Camera
from .settings import DEFAULT_WIDTH, FORK_OK, IgnoredSetting, RenderSettings

# Forked worker processes share the scene and BVH copy-on-write and run without a common GIL
# (2 cores: ~1.2-1.3x the throughput of two threads). Below PROCESS_MIN_SAMPLES the pool's
# start-up (~20 ms) is not worth it.
PROCESS_MIN_SAMPLES = 1 << 18
MAX_DERIVED_SIZE = 1 << 16  # the largest width or height derived from a camera's aspect ratio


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
    aovs: dict = field(default_factory=dict)  # the layers RenderSettings.aovs asked for: name -> (H, W, k) float32
    # stopped by a target error whose estimate was already reached at fewer samples per pixel than
    # the render ended with (a pass in flight is kept): those samples per pixel, else None
    target_reached_at: int | None = None

    @property
    def relative_error(self) -> float:
        """Estimated relative RMS error of the image, sqrt(sum var(mean) / sum mean^2) (inf with
        fewer than 2 samples): var from the per-pixel sample variance, exact for independent
        samples and an overestimate for the Sobol sampler's (3-6x on the Cornell box); with
        paired_variance (Sobol renders with a target error) from the spread of two independent
        sequences per pixel instead. After denoising (aovs["noisy"]), that of the noisy image the
        variance belongs to: the denoiser gives no error estimate of its own."""
        image = self.aovs.get("noisy", self.image)
        return relative_error(image, self.variance if self.paired_variance is None else self.paired_variance)


def relative_error(image: np.ndarray, variance: np.ndarray) -> float:
    power = float(np.sum(np.asarray(image, dtype=np.float64) ** 2))
    if power <= 0:
        return float("inf") if not np.all(np.asarray(variance) == 0) else 0.0
    return float(np.sqrt(np.sum(np.asarray(variance, dtype=np.float64)) / power))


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
    count - 1 of each pixel. Returns (radiance (3, hi - lo) float32, Embree seconds, rays, the
    per-sample AOV rows (integrator.AOV_ROWS, hi - lo) float32 or None when aovs is False)."""

    def __init__(self, integrator, rays, seed: int, sampler: str, replicates: int = 1, aovs: bool = False) -> None:
        self.integrator, self.rays, self.seed, self.sampler = integrator, rays, seed, sampler
        self.replicates, self.aovs = replicates, aovs

    def __call__(self, pass_index: int, batch_index: int, count: int, first: int, lo: int, hi: int):
        timer = self.integrator.accel.timer
        before = timer.thread_totals()
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence([self.seed, pass_index, batch_index])))
        lanes = np.arange(lo, hi, dtype=np.int64)
        pixel = lanes // count
        ld = SobolSampler(pixel, first + lanes % count, self.seed, self.replicates) if self.sampler == "sobol" else None
        jitter = rng.random((2, hi - lo), dtype=np.float32) if ld is None else ld.pair(0)
        origin, direction = self.rays.generate(pixel, jitter[0], jitter[1])
        aov = np.zeros((AOV_ROWS, hi - lo), dtype=np.float32) if self.aovs else None
        value = self.integrator.trace(origin, direction, rng, ld, aov)
        after = timer.thread_totals()
        return value, after[0] - before[0], after[1] - before[1], aov


@dataclass(frozen=True)
class JobRecipe:
    """What a render's _BatchJob is built from: arrays and small objects that pickle (no Embree
    scene), so that a cluster's workers can build the job (and its BVH) themselves (cluster.py)."""

    scene: object
    trace: TraceSettings
    rays: RayGenerator
    seed: int
    sampler: str
    replicates: int  # scrambled Sobol sequences per pixel (2 for a paired error estimate)
    aovs: bool = False  # record the first-hit AOVs (albedo, normal, depth, position)

    def build(self) -> _BatchJob:
        """The job, with its integrator and the scene's BVH (Embree builds it here)."""
        return _BatchJob(PathIntegrator(self.scene, self.trace), self.rays, self.seed, self.sampler, self.replicates,
                         self.aovs)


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


# --- set-up: what the settings resolve to for this scene -------------------------------------

@dataclass
class _Setup:
    """A render's settings resolved against its scene: everything the passes and the result need."""

    settings: RenderSettings
    camera: Camera
    width: int
    height: int
    spp: int             # the most samples per pixel (settings.samples_per_pixel)
    background: tuple    # (R, G, B) floats
    environment: object  # environment.EnvironmentMap or None
    threads: int
    # two independently scrambled Sobol sequences per pixel (even and odd sample numbers): a
    # target error is then estimated from the spread of their means, since Sobol samples are not
    # independent and their sample variance overstates the error (3-6x on the Cornell box)
    paired: bool


def _set_up(scene, settings: RenderSettings) -> _Setup:
    """Reads the environment map, refuses a render that can only be black, chooses the camera and
    the image size, and checks that the film fits in memory (PathtracerError otherwise)."""
    environment = settings.environment
    if isinstance(environment, (str, bytes)) or hasattr(environment, "__fspath__"):
        from .environment import load_environment
        environment = load_environment(os.fsdecode(environment), settings.input_limits)
    check_lighting(scene, settings.background_radiance, settings.allow_dark, environment)
    camera, width, height = view(scene, settings)
    paired = settings.sampler == "sobol" and settings.target_error is not None
    _check_film_memory(width, height, paired)
    return _Setup(settings=settings, camera=camera, width=width, height=height,
                  spp=settings.samples_per_pixel, background=settings.background_radiance,
                  environment=environment, threads=settings.threads or os.cpu_count() or 1,
                  paired=paired)


def view(scene, settings: RenderSettings) -> tuple:
    """(camera, width, height) of a render of scene: settings.camera, else the look-at camera,
    else the scene's camera_index-th (or first) camera, else one framing the bounding box; a
    perspective camera takes settings.fov if given (the scene's camera stays as loaded); a missing
    width or height follows the camera's aspect ratio (a warning if the image's differs)."""
    camera = settings.camera if settings.camera is not None else settings.look_at_camera()
    if camera is None and settings.camera_index is None and not scene.cameras:
        aspect = settings.width / settings.height if settings.width and settings.height else 1.0
        camera = frame_bbox(scene.bbox_min, scene.bbox_max, settings.fov or DEFAULT_FOV, aspect)
    elif camera is None:
        camera = _scene_camera(scene, settings.camera_index)
    _warn_ignored(settings, camera)
    if settings.fov is not None and camera.ortho_height is None:
        camera = dataclasses.replace(camera, fov_y=settings.fov)
    width, height = _image_size(settings.width, settings.height, camera.aspect)
    if camera.aspect and abs(width / height - camera.aspect) > 0.01:
        warnings.warn(f"image aspect {width / height:.4g} differs from the camera's "
                      f"{camera.aspect:.4g}; keeping the vertical field of view")
    return camera, width, height


def _warn_ignored(settings: RenderSettings, camera: Camera) -> None:
    """A warning (settings.IgnoredSetting) for each view setting that has no effect."""
    if settings.up is not None and settings.look_from is None:
        warnings.warn(IgnoredSetting("{0} has no effect without {1} and {2}", "up", "look_from", "look_at"))
    if settings.camera_index is not None and (settings.camera is not None or settings.look_from is not None):
        other = "camera" if settings.camera is not None else "look_from"
        warnings.warn(IgnoredSetting("{0} has no effect with {1}, whose camera replaces the scene's",
                                     "camera_index", other))
    if settings.fov is not None and camera.ortho_height is not None:
        warnings.warn(IgnoredSetting("{0} has no effect on the orthographic camera {name!r}", "fov",
                                     name=camera.name))


def _scene_camera(scene, index: int | None) -> Camera:
    """The scene's index-th camera (the first when index is None)."""
    index = 0 if index is None else index
    if not index < len(scene.cameras):
        raise PathtracerError(f"camera {index} does not exist: the scene has {len(scene.cameras)} camera(s)")
    return scene.cameras[index]


def _image_size(width, height, aspect) -> tuple:
    """(width, height): as given, the missing one from the camera's aspect ratio (width / height),
    DEFAULT_WIDTH wide when neither is given; a derived size beyond MAX_DERIVED_SIZE is refused."""
    if width is None and height is None:
        width = DEFAULT_WIDTH
    if width is not None and height is not None:
        return width, height
    given = width if width is not None else height
    derived = given if not aspect else (given / aspect if height is None else given * aspect)
    if not 0 < derived <= MAX_DERIVED_SIZE:  # a finite, sane image (aspect ratios of 1e-300 exist in files)
        raise PathtracerError(f"the camera's aspect ratio {aspect:.4g} gives an image {derived:.4g} pixels "
                              f"{'high' if height is None else 'wide'}; give both --width and --height")
    derived = max(1, round(derived))
    return (width, derived) if height is None else (derived, height)


def _pool(job, setup: _Setup):
    """The workers: with settings.scheduler a Dask cluster's (cluster.DaskPool; job is then the
    JobRecipe its workers build the job from), else forked processes (settings.parallel
    "processes", or "auto" for renders of at least PROCESS_MIN_SAMPLES samples with more than one
    worker where fork exists) or threads."""
    if setup.settings.scheduler is not None:
        from .cluster import DaskPool
        return DaskPool(job, setup.settings)
    parallel = setup.settings.parallel
    use_processes = parallel == "processes" or (
        parallel == "auto" and setup.threads > 1 and FORK_OK
        and setup.width * setup.height * setup.spp >= PROCESS_MIN_SAMPLES)
    return _ProcessPool(job, setup.threads) if use_processes else ThreadPoolExecutor(max_workers=setup.threads)


# --- the pass loop -----------------------------------------------------------------------------

def _batches(n_pixels: int, count: int, batch_size: int) -> list:
    """Lane ranges [lo, hi) of a pass with `count` samples per pixel (pixel-major)."""
    lanes = n_pixels * count
    k = -(-lanes // batch_size)
    return [(b * lanes // k, (b + 1) * lanes // k) for b in range(k)]


@dataclass(frozen=True)
class PassStatus:
    """What render()'s `status` callback receives after each pass, for a progress display."""

    samples: int                  # samples per pixel so far
    max_samples: int              # the most the render may take (settings.samples_per_pixel)
    seconds: float                # since the passes started
    relative_error: float | None  # the estimate a target error is compared with (None without one, or < 2 spp)
    time_limit: float | None      # settings.time_limit
    target_error: float | None    # settings.target_error


class _PassLoop:
    """Adds passes to film until setup.spp samples per pixel or a stop; two passes are in flight
    (the pool starts the next while this thread adds the last to the film, and a pass's slowest
    batch does not leave the other workers idle; a cluster's pool asks for as many as keep its
    workers busy, pool.passes_in_flight), and batches are added in order.

    After each pass: an interrupt or a spent time limit starts no new pass (the next one, in
    flight, is kept; later ones are cancelled). With a target error, the error predicted after the
    next pass (the estimate now x sqrt(samples now / samples then), the 1/sqrt(N) of independent
    samples) decides: at or below the target, no pass after it starts (`hold`). If the estimate
    after it is still above the target (a wrong prediction), passes start again, so a render
    stopped by its target error ends at or below it, usually with no pass more than it needed.
    Every decision depends only on the film, so the image stays the same for a seed."""

    def __init__(self, pool, job, film: Film, setup: _Setup, start: float, callbacks: tuple) -> None:
        self.pool, self.job, self.film, self.setup, self.start = pool, job, film, setup, start
        self.progress, self.status, self.should_stop = callbacks
        n_pixels = setup.width * setup.height
        self.spp_per_pass = int(max(1, min(setup.spp, setup.settings.batch_size // n_pixels)))
        self.in_flight = (pool.passes_in_flight(n_pixels * self.spp_per_pass)
                          if hasattr(pool, "passes_in_flight") else 2)
        self.pending = deque()  # passes in flight: (count, [(lo, hi, future)]), accumulated in order
        self.submitted, self.pass_index = 0, 0  # samples per pixel handed to the pool; passes so far
        self.stopped_by, self.hold = None, False  # a final stop (interrupt, time-limit); the target reached
        self.reached_at = None  # samples per pixel when the estimate reached the target, passes still in flight
        self.embree_seconds, self.rays = 0.0, 0

    def run(self) -> tuple:
        """(stopped_by, Embree seconds, rays cast, target_reached_at)."""
        while True:
            while (self.stopped_by is None and not self.hold and self.submitted < self.setup.spp
                   and len(self.pending) < self.in_flight):
                self._submit()
            if not self.pending:
                stopped_by = self.stopped_by or ("target-error" if self.hold else "spp")
                return stopped_by, self.embree_seconds, self.rays, self.reached_at if stopped_by == "target-error" else None
            self._accumulate(*self.pending.popleft())
            self._decide()

    def _submit(self) -> None:
        count = min(self.spp_per_pass, self.setup.spp - self.submitted)
        batches = _batches(self.setup.width * self.setup.height, count, self.setup.settings.batch_size)
        jobs = [(lo, hi, self.pool.submit(self.job, self.pass_index, b, count, self.submitted, lo, hi))
                for b, (lo, hi) in enumerate(batches)]
        self.pending.append((count, jobs))
        self.submitted += count
        self.pass_index += 1

    def _accumulate(self, count: int, jobs: list) -> None:
        film = self.film
        for lo, hi, future in jobs:  # in batch order: deterministic sums
            value, batch_embree, batch_rays, aov = future.result()
            film.add_lanes(lo, hi, count, value, film.samples)
            if aov is not None:
                film.add_aov_lanes(lo, hi, count, aov)
            self.embree_seconds += batch_embree
            self.rays += batch_rays
        film.samples += count

    def _decide(self) -> None:
        """Reports the pass, then sets stopped_by or hold (see the class)."""
        film, settings, spp = self.film, self.setup.settings, self.setup.spp
        error = self._error()
        seconds = time.perf_counter() - self.start
        if self.progress is not None:
            self.progress(film.samples, spp)
        if self.status is not None:
            self.status(PassStatus(film.samples, spp, seconds, error, settings.time_limit, settings.target_error))
        if self.stopped_by is not None:
            return
        if film.samples < spp and self.should_stop is not None and self.should_stop():
            self.stopped_by = "interrupt"
        elif film.samples < spp and settings.time_limit is not None and seconds >= settings.time_limit:
            self.stopped_by = "time-limit"
        elif error is not None:
            then = film.samples + (self.pending[0][0] if self.pending else 0)
            self.hold = error * np.sqrt(film.samples / then) <= settings.target_error
            if not self.hold or error > settings.target_error:
                self.reached_at = None
            elif self.reached_at is None and self.pending:
                self.reached_at = film.samples
        if self.stopped_by is not None or self.hold:
            self._cancel_beyond_next()

    def _error(self) -> float | None:
        """The film's estimated relative error, with a target error and at least 2 samples."""
        film, setup = self.film, self.setup
        if setup.settings.target_error is None or film.samples < 2:
            return None
        return relative_error(film.image(), film.paired_error_variance() if setup.paired else film.variance_of_mean())

    def _cancel_beyond_next(self) -> None:
        """Cancels the passes in flight after the next (only a cluster keeps more than two in flight)."""
        while len(self.pending) > 1:
            count, jobs = self.pending.pop()
            for _, _, future in jobs:
                future.cancel()
            self.submitted -= count
            self.pass_index -= 1


# --- the result --------------------------------------------------------------------------------

def _result(setup: _Setup, film: Film, seconds: float, outcome: tuple, execution: dict) -> RenderResult:
    """The film's image and variances, with the settings the EXR header records (and `execution`:
    a cluster's scheduler and workers, cluster.DaskPool.header_fields); outcome: _PassLoop.run's."""
    settings = setup.settings
    stopped_by, embree_seconds, rays, reached_at = outcome
    variance = film.variance_of_mean()
    return RenderResult(
        image=film.image(), variance=variance, spp=film.samples, seconds=seconds,
        paired_variance=film.paired_error_variance() if setup.paired else None,
        embree_seconds=embree_seconds, rays=rays,
        interrupted=stopped_by == "interrupt", stopped_by=stopped_by, target_reached_at=reached_at,
        settings={"spp": film.samples, "seed": settings.seed, "max_depth": settings.max_depth,
                  "pdf_convention": settings.pdf_convention.value, "sampler": settings.sampler,
                  "width": setup.width, "height": setup.height, "background": setup.background,
                  "camera": setup.camera.name,
                  "environment": getattr(setup.environment, "name", "") or "none",
                  **{name: getattr(settings, name) for name in ("time_limit", "target_error")
                     if getattr(settings, name) is not None}, **execution},
        aovs={name: variance if name == "variance" else film.aov_image(AOV_LAYOUT[name]) for name in settings.aovs},
    )


# --- render ------------------------------------------------------------------------------------

def render(scene, *args, settings: RenderSettings | None = None, progress=None, should_stop=None, status=None,
           **options) -> RenderResult:
    """Render ``scene``; the result's image is (H, W, 3) float32 linear RGB.

    render(scene, settings) with a RenderSettings (settings.py documents every option), or the
    keyword form render(scene, width, height, spp=16, ...) whose keywords are RenderSettings
    fields (width and height may come first, positionally); keywords given with a settings object
    replace its fields. A bad value raises SettingsError before anything is read; what cannot be
    rendered with this scene (see _set_up and view) raises PathtracerError.
    progress(done_spp, total_spp) and status(PassStatus) are called after each pass (the status
    also has the seconds spent and, with a target error, the error estimate); should_stop() is
    polled between passes (an interrupted render keeps the samples it has). The image is the same bit for bit
    whatever settings.threads and settings.parallel.
    """
    settings = _settings_of(args, settings, options)
    setup = _set_up(scene, settings)
    rays = RayGenerator(setup.camera, setup.width, setup.height, scene.center)
    trace = TraceSettings(max_depth=settings.max_depth, convention=settings.pdf_convention,
                          background=setup.background, rr_depth=settings.rr_depth, environment=setup.environment)
    traced_aovs = [name for name in settings.aovs if name in AOV_LAYOUT]
    recipe = JobRecipe(scene, trace, rays, settings.seed, settings.sampler, 2 if setup.paired else 1, bool(traced_aovs))
    job = recipe if settings.scheduler is not None else recipe.build()  # a cluster's workers build their own
    film = Film(setup.width, setup.height, setup.paired, AOV_ROWS if traced_aovs else 0)
    start = time.perf_counter()
    with _pool(job, setup) as pool:
        outcome = _PassLoop(pool, job, film, setup, start, (progress, status, should_stop)).run()
        execution = pool.header_fields() if hasattr(pool, "header_fields") else {}
    return _result(setup, film, time.perf_counter() - start, outcome, execution)


def _settings_of(args: tuple, settings: RenderSettings | None, options: dict) -> RenderSettings:
    """The RenderSettings of a render() call: a settings object (positional or keyword), with the
    options (width and height possibly positional) replacing its fields, or built from them."""
    if args and isinstance(args[0], RenderSettings):
        if settings is not None:
            raise TypeError("render() got the settings twice")
        settings, args = args[0], args[1:]
    if len(args) > 2:
        raise TypeError(f"render() takes the settings, or width and height, positionally ({len(args)} more given)")
    for name, value in zip(("width", "height"), args):
        if name in options:
            raise TypeError(f"render() got multiple values for {name!r}")
        options[name] = value
    if settings is None:
        return RenderSettings(**options)
    return dataclasses.replace(settings, **options) if options else settings
