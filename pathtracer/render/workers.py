"""Batch jobs and the pools that run them: threads or forked processes (a Dask cluster:
render/cluster.py).
"""
from __future__ import annotations

import dataclasses
import signal
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from pathtracer.core.sobol import SobolSampler
from pathtracer.integrator.guided import Recorder
from pathtracer.integrator.path import AOV_LAYOUT, AOV_ROWS, PathIntegrator
from pathtracer.render.settings import FORK_OK, RenderSettings
from pathtracer.render.setup import _Setup
from pathtracer.scene.camera import RayGenerator

# Forked worker processes share the scene and BVH copy-on-write and run without a common GIL
# (2 cores: ~1.2-1.3x the throughput of two threads). Below PROCESS_MIN_SAMPLES the pool's
# start-up (~20 ms) is not worth it.
PROCESS_MIN_SAMPLES = 1 << 18


class _BatchJob:
    """Traces one batch: lanes [lo, hi) of a pass whose samples are numbers first .. first +
    count - 1 of each pixel, or with options = (guiding, (pixel, number)) the samples number[i] of
    pixels pixel[i] (k,) (adaptive sampling; lo = 0, hi = k); guiding = (guide, record, estimate) or
    None: guided by `guide` (an integrator/guiding.py SDTree, or None) and, with `record`, binning
    its records into the guide's building trees; `estimate` the pixel means of the batch's pixels
    from its first on, when the guide was built (its Russian roulette). Returns (radiance (3, hi - lo)
    float32, Embree seconds, rays, the per-sample AOV rows (path.AOV_ROWS, hi - lo) float32 or None
    when aovs is False, the binned records (energy, count) or None, each lane's intersection rays
    (hi - lo,) int32 for adaptive sampling or None)."""

    def __init__(self, integrator, rays, seed: int, sampler: str, replicates: int = 1, aovs: bool = False) -> None:
        self.integrator, self.rays, self.seed, self.sampler = integrator, rays, seed, sampler
        self.replicates, self.aovs = replicates, aovs
        self.count_rays = bool(getattr(integrator.settings, "adaptive", False))  # adaptive sampling weighs pixels by cost

    def __call__(self, pass_index: int, batch_index: int, count: int, first: int, lo: int, hi: int, options=None):
        timer = self.integrator.accel.timer
        before = timer.thread_totals()
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence([self.seed, pass_index, batch_index])))
        guiding, samples = options or (None, None)
        lane_rays = np.zeros(hi - lo, np.int32) if samples is not None or self.count_rays else None
        if samples is None:
            lanes = np.arange(lo, hi, dtype=np.int64)
            pixel, number = lanes // count, first + lanes % count
        else:  # explicit samples (adaptive sampling): lo = 0, hi = their count
            pixel, number = samples
        ld = SobolSampler(pixel, number, self.seed, self.replicates) if self.sampler == "sobol" else None
        jitter = rng.random((2, hi - lo), dtype=np.float32) if ld is None else ld.pair(0)
        origin, direction = self.rays.generate(pixel, jitter[0], jitter[1])
        aov = np.zeros((AOV_ROWS, hi - lo), dtype=np.float32) if self.aovs else None
        guide, record, estimate = guiding or (None, False, None)
        recorder = Recorder() if record else None
        guided = guide is not None and guide.guided.any()
        if guided and estimate is not None:  # each lane's pixel mean, for the guide's Russian roulette
            estimate = estimate[pixel - pixel[0]]
        value = self.integrator.trace(origin, direction, rng, ld, aov,
                                      (guide if guided else None, recorder, estimate if guided else None), lane_rays)
        stats = guide.bin_records(*recorder.records(value)) if record else None
        after = timer.thread_totals()
        return value, after[0] - before[0], after[1] - before[1], aov, stats, lane_rays


@dataclass(frozen=True)
class JobRecipe:
    """What a render's _BatchJob is built from: the scene, the render's settings (without their
    scheduler: a distributed.Client does not pickle, and workers need not know it), its rays and
    its environment map; arrays and small objects that pickle (no Embree scene), so that a
    cluster's workers can build the job (and its BVH) themselves (cluster.py)."""

    scene: object
    settings: RenderSettings
    rays: RayGenerator
    environment: object = None  # scene/environment.py EnvironmentMap or None

    @staticmethod
    def of(scene, setup) -> "JobRecipe":
        rays = RayGenerator(setup.camera, setup.width, setup.height, scene.center)
        return JobRecipe(scene, dataclasses.replace(setup.settings, scheduler=None), rays, setup.environment)

    def build(self) -> _BatchJob:
        """The job, with its integrator and the scene's BVH (Embree builds it here): the settings'
        seed and sampler, two scrambled Sobol sequences per pixel for a paired error estimate,
        the first-hit AOVs when one is asked for."""
        s = self.settings
        return _BatchJob(PathIntegrator(self.scene, s, self.environment), self.rays, s.seed, s.sampler,
                         2 if s.paired or s.adaptive else 1, traces_aovs(s))


def traces_aovs(settings) -> bool:
    """Whether the integrator records first-hit AOVs for these settings (integrator.AOV_LAYOUT)."""
    return any(name in AOV_LAYOUT for name in settings.aovs)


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

    def done(self) -> bool:
        return self._async.ready()

    def cancel(self) -> bool:
        """A pool's batch cannot be withdrawn: it runs, and the pool's end (terminate) drops it."""
        return False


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


def _pool(job, setup: _Setup):
    """The workers: with settings.scheduler a Dask cluster's (cluster.DaskPool; job is then the
    JobRecipe its workers build the job from), else forked processes (settings.parallel
    "processes", or "auto" for renders of at least PROCESS_MIN_SAMPLES samples with more than one
    worker where fork exists) or threads."""
    if setup.settings.scheduler is not None:
        from pathtracer.render.cluster import DaskPool
        return DaskPool(job, setup.settings)
    parallel = setup.settings.parallel
    use_processes = parallel == "processes" or (
        parallel == "auto" and setup.threads > 1 and FORK_OK
        and setup.width * setup.height * setup.settings.samples_per_pixel >= PROCESS_MIN_SAMPLES)
    return _ProcessPool(job, setup.threads) if use_processes else ThreadPoolExecutor(max_workers=setup.threads)
