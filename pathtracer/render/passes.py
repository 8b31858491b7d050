"""The pass loop: passes of samples over the image, batches accumulated in order.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from pathtracer.integrator.path import AOV_LAYOUT
from pathtracer.materials.registry import LOBES
from pathtracer.render.adaptive import lanes_of, pilot_spp
from pathtracer.render.deadline import Deadline
from pathtracer.render.film import Film, tiles
from pathtracer.render.guiding import GuideTraining
from pathtracer.render.setup import _Setup


def _batches(n_pixels: int, count: int, batch_size: int) -> list:
    """Lane ranges [lo, hi) of a pass with `count` samples per pixel (pixel-major): each tile's
    lanes (film.tiles) in as few batches of at most batch_size as can be, evenly."""
    batches = []
    for t0, t1 in tiles(n_pixels):
        base, lanes = t0 * count, (t1 - t0) * count
        k = -(-lanes // batch_size)
        batches += [(base + b * lanes // k, base + (b + 1) * lanes // k) for b in range(k)]
    return batches


@dataclass(frozen=True)
class PassStatus:
    """What render()'s `status` callback receives after each pass, for a progress display."""

    samples: int                  # samples per pixel so far
    max_samples: int              # the most the render may take (settings.samples_per_pixel)
    seconds: float                # since the passes started
    relative_error: float | None  # the estimate a target error is compared with (None without one, or < 2 spp)
    time_limit: float | None      # settings.time_limit
    target_error: float | None    # settings.target_error
    dashboard: str | None = None  # a cluster's Dask dashboard address (pool.dashboard_link), None without one


class PassImages:
    """What render()'s `watch` callback may read after a pass, computed only when asked: image()
    the (H, W, 3) float32 mean so far and layers() the AOV layers asked for (name -> (H, W, k)
    float32); a cluster's film on its workers is then gathered once for the pass (a preview
    request: 48 bytes a pixel reach the client)."""

    def __init__(self, loop) -> None:
        self._loop, self._film = loop, None

    def _current(self) -> Film:
        loop = self._loop
        if self._film is None:
            if loop.remote is None:
                self._film = loop.film
            else:
                film = loop.film
                self._film = Film(film.width, film.height, film.sum_odd is not None,
                                  0 if film.aov_sum is None else len(film.aov_sum))
                loop.remote.gather_into(self._film)
        return self._film

    def image(self) -> np.ndarray:
        return self._current().image()

    def layers(self) -> dict:
        film = self._current()
        return {name: film.variance_of_mean() if name == "variance" else film.aov_image(AOV_LAYOUT[name])
                for name in self._loop.setup.settings.aovs}


class _PassLoop:
    """Adds passes to film until the settings' samples per pixel or a stop; two passes are in flight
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

    def __init__(self, pool, job, film: Film, setup: _Setup, start: float, callbacks: tuple, scene) -> None:
        self.pool, self.job, self.film, self.setup, self.start = pool, job, film, setup, start
        self.progress, self.status, self.should_stop, self.watch = callbacks
        dashboard_link = getattr(pool, "dashboard_link", None)  # a DaskPool's; asked once, for the status only
        self.dashboard = (dashboard_link() or None) if dashboard_link is not None and self.status is not None else None
        n_pixels = setup.width * setup.height
        self.spp = setup.settings.samples_per_pixel
        self.spp_per_pass = int(max(1, min(self.spp, setup.settings.batch_size // n_pixels)))
        self.in_flight = (pool.passes_in_flight(n_pixels * self.spp_per_pass)
                          if hasattr(pool, "passes_in_flight") else 2)
        self.pending = deque()  # passes in flight: (count, [(lo, hi, future)]), accumulated in order
        self.submitted, self.pass_index = 0, 0  # samples per pixel handed to the pool; passes so far
        self.stopped_by, self.hold = None, False  # a final stop (interrupt, time-limit); the target reached
        self.reached_at = None  # samples per pixel when the estimate reached the target, passes still in flight
        self.embree_seconds, self.rays = 0.0, 0
        limit = setup.settings.time_limit  # render/deadline.py: which passes start; the pass it cuts
        self.deadline = None if limit is None else Deadline(start, limit, getattr(pool, "workers", setup.threads))
        smooth = any(LOBES[k].smooth for k in scene.kinds_present())
        self.training = GuideTraining(scene, setup.settings, self.spp_per_pass, smooth)  # the path guide
        # adaptive sampling (render/adaptive.py): uniform passes for the pilot, then the allocated samples
        self.uniform_end = pilot_spp(self.spp) if setup.settings.adaptive else self.spp
        self.allocated, self.cursor = None, 0  # the allocated (pixel, sample number) lanes; how many are submitted
        # a cluster keeps the film on its workers (render/cluster_film.py), but for adaptive sampling
        self.remote = None
        if getattr(pool, "film_on_workers", False) and not setup.settings.adaptive:
            from pathtracer.render.cluster_film import RemoteFilm
            self.remote = RemoteFilm(pool, film)

    def run(self) -> tuple:
        """(stopped_by, Embree seconds, rays cast, target_reached_at)."""
        while True:
            while self.stopped_by is None and not self.hold and len(self.pending) < self.in_flight and self._can_submit():
                self._submit()
            if not self.pending:
                if self._allocate():
                    continue
                if self.remote is not None:  # the tiles come to the client once, now
                    embree_seconds, rays = self.remote.gather_into(self.film)
                    self.embree_seconds, self.rays = self.embree_seconds + embree_seconds, self.rays + rays
                stopped_by = self.stopped_by or ("target-error" if self.hold else "spp")
                return stopped_by, self.embree_seconds, self.rays, self.reached_at if stopped_by == "target-error" else None
            if self._cut():
                continue
            count, jobs = self.pending.popleft()
            self._accumulate(count, jobs)
            if self.deadline is not None:
                self.deadline.pass_done(sum(hi - lo for lo, hi, _ in jobs))
            self._decide()
            if hasattr(self.pool, "passes_in_flight"):  # a cluster's workers of the moment
                self.in_flight = self.pool.passes_in_flight(self.setup.width * self.setup.height * self.spp_per_pass)

    def _can_submit(self) -> bool:
        """Whether a pass may start: uniform passes up to uniform_end (the guide's iterations
        permitting), then the allocated samples of adaptive sampling once they are allocated;
        under a time limit, only a pass predicted to end within it (_fits)."""
        if self.submitted < self.uniform_end:
            lanes = self.setup.width * self.setup.height * min(self.spp_per_pass, self.uniform_end - self.submitted)
            return self.training.may_submit(self.submitted) and self._fits(lanes)
        return self.allocated is not None and self.cursor < len(self.allocated[0]) and self._fits(
            min(len(self.allocated[0]) - self.cursor, self._allocated_pass_lanes()))

    def _fits(self, lanes: int) -> bool:
        """Under a time limit, whether a pass of `lanes` lanes is predicted to end within it
        (render/deadline.py); one that does not ends the render."""
        if self.deadline is None:
            return True
        if not self.deadline.measured():
            return self.deadline.first_round(self.pending)
        if self.deadline.fits(self.pending, lanes):
            return True
        self.stopped_by = self.stopped_by or "time-limit"
        return False

    def _allocate(self) -> bool:
        """Adaptive sampling, once the pilot is in the film: the rest of the samples allocated
        (render/adaptive.py); whether there are any to render."""
        if self.allocated is not None or self.uniform_end >= self.spp or self.stopped_by is not None:
            return False
        self.allocated = lanes_of(self.film.allocation(self.spp - self.uniform_end), self.uniform_end)
        return len(self.allocated[0]) > 0

    def _submit(self) -> None:
        if self.submitted >= self.uniform_end:
            return self._submit_allocated()
        count = self.training.pass_count(self.submitted, min(self.spp_per_pass, self.uniform_end - self.submitted))
        batches = _batches(self.setup.width * self.setup.height, count, self.setup.settings.batch_size)
        jobs = [(lo, hi, self.pool.submit(self.job, self.pass_index, b, count, self.submitted, lo, hi,
                                          (self.training.job_args(lo, hi, count), None)))
                for b, (lo, hi) in enumerate(batches)]
        self.pending.append((count, jobs))
        self.submitted += count
        self.pass_index += 1

    def _allocated_pass_lanes(self) -> int:
        return max(self.setup.width * self.setup.height * self.spp_per_pass, self.setup.settings.batch_size)

    def _submit_allocated(self) -> None:
        """A pass of allocated samples: as many as a uniform pass has lanes, in batches (lo, hi are
        positions in the allocated lanes)."""
        batch = self.setup.settings.batch_size
        end = min(len(self.allocated[0]), self.cursor + self._allocated_pass_lanes())
        jobs = []
        for b, lo in enumerate(range(self.cursor, end, batch)):
            hi = min(lo + batch, end)
            samples = (self.allocated[0][lo:hi], self.allocated[1][lo:hi])
            jobs.append((lo, hi, self.pool.submit(self.job, self.pass_index, b, 0, 0, 0, hi - lo, (None, samples))))
        self.pending.append((None, jobs))
        self.cursor = end
        self.pass_index += 1

    def _cut(self) -> bool:
        """Under a time limit, waits for the next pass until the limit (render/deadline.py); if
        it is not all in by then, the batches that are go into the film (their pixels' samples
        counted per pixel, Film.extra), the rest are dropped, and the render ends. Whole passes
        only for a film on a cluster's workers, a paired film and allocated samples."""
        count, jobs = self.pending[0]
        if self.deadline is None or self.remote is not None or count is None or self.film.sum_odd is not None:
            return False
        done = self.deadline.wait(jobs)
        if done is None:
            return False
        for lo, hi, future in done:
            self._add_batch(lo, hi, count, future.result())
            self.film.add_extra(lo, hi, count)
        for _, pass_jobs in self.pending:
            for _, _, future in pass_jobs:
                future.cancel()
        self.pending.clear()
        self.stopped_by = "time-limit"
        return True

    def _accumulate(self, count: int | None, jobs: list) -> None:
        """A pass's batches added to the film in batch order (count None: allocated samples)."""
        film = self.film
        if count is None:
            for lo, hi, future in jobs:
                value, batch_embree, batch_rays, _, _, lane_rays = future.result()
                film.add_samples(self.allocated[0][lo:hi], self.allocated[1][lo:hi], value, lane_rays)
                self.embree_seconds += batch_embree
                self.rays += batch_rays
            film.samples = film.total // (self.setup.width * self.setup.height)
            return
        if self.remote is not None:  # added on the workers, in the same order
            self._accumulate_remote(count, jobs)
            return
        self.training.begin(film)
        for lo, hi, future in jobs:  # in batch order: deterministic sums
            result = future.result()
            self._add_batch(lo, hi, count, result)
            self.training.add(result[4], result[2])  # the guide's records, the batch's rays
        film.samples += count
        self.training.after_pass(film)

    def _add_batch(self, lo: int, hi: int, count: int, result: tuple) -> None:
        """A batch's samples (and AOV rows) added to the local film as sample numbers
        film.samples + l % count of its pixels; its Embree seconds and rays counted."""
        film = self.film
        value, batch_embree, batch_rays, aov, _, lane_rays = result
        if lane_rays is None:
            film.add_lanes(lo, hi, count, value, film.samples)
        else:  # adaptive sampling's pilot: the film keeps each pixel's rays too
            film.add_lanes(lo, hi, count, value, film.samples, lane_rays)
        if aov is not None:
            film.add_aov_lanes(lo, hi, count, aov)
        self.embree_seconds += batch_embree
        self.rays += batch_rays

    def _accumulate_remote(self, count: int, jobs: list) -> None:
        """A pass added on the cluster's workers (the film and a training guide's records); at the
        end of a training iteration the tiles' owners compute what the guide reads of the film
        (render/guiding.py iteration_summary) and that and the records come to the client once."""
        training, recording = self.training, self.training.needs_film()
        training.begin(self.film, sums=False)
        self.remote.add_pass(count, jobs, recording)
        self.film.samples += count
        if training.at_end(self.film.samples):
            parts, training.rays = self.remote.end_iteration(training.tree.iteration == 0)
            training.energy = self.remote.take_stats()
            training.conclude(self.film.samples, self.film.width * self.film.height, parts)

    def _decide(self) -> None:
        """Reports the pass, then sets stopped_by or hold (see the class)."""
        film, settings, spp = self.film, self.setup.settings, self.spp
        error = self._error()
        seconds = time.perf_counter() - self.start
        if self.progress is not None:
            self.progress(film.samples, spp)
        status = PassStatus(film.samples, spp, seconds, error, settings.time_limit, settings.target_error,
                            self.dashboard)
        if self.watch is not None:  # before the status: a watcher's figures (an error) may be shown with it
            self.watch(status, PassImages(self))
        if self.status is not None:
            self.status(status)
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
        return (self.remote or film).relative_error(setup.settings.paired)

    def _cancel_beyond_next(self) -> None:
        """Cancels the passes in flight after the next (only a cluster keeps more than two in flight)."""
        while len(self.pending) > 1:
            count, jobs = self.pending.pop()
            for _, _, future in jobs:
                future.cancel()
            if count is None:  # allocated samples: submitted again from the first of them
                self.cursor = jobs[0][0]
            else:
                self.submitted -= count
            self.pass_index -= 1
