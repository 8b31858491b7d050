"""Training the path guide in the pass loop (Mueller et al. 2017): iterations of doubling length,
the guide rebuilt from each one's records, and the `auto` rule that switches it off where it does
not pay.

Iteration k takes 2^(k + 1) samples per pixel (rounded up to whole passes) and is sampled with the guide
learned in iteration k - 1 (iteration 0 with none: the BSDF alone). Training stops after the
iteration whose successor would leave less than its own length for the rest: the rest of the
samples are one last iteration with the last guide, which records nothing. Every sample of every
iteration stays in the image (each is an unbiased estimate). An iteration's passes start only
once the iteration before is in the film and its guide built (a barrier), so which guide a sample
uses never depends on timing or on how many workers there are.

`auto` (the default): off below GUIDING_MIN_SPP samples per pixel, in progressive renders (a time
limit or a target error: their budget is not known in advance, and a render stopped at n samples
per pixel keeps the image of a render of n) and in scenes without a smooth lobe (as `on` is
there); otherwise on while each guided iteration's efficiency per sample, 1 / (relative
variance per sample x rays per sample x GUIDED_COST), is at least that of iteration 0 (BSDF
sampling only); the first iteration below it switches the guide off for the rest of the render.
Relative variance per sample: the mean over pixels and channels of s^2 / (mu^2 + 0.01), s^2 the
iteration's own sample variance of the pixel, mu the pixel's mean over all samples so far (the
same mu for both iterations compared: a mean of few samples overstates mu^2). Rays are
counted, not timed, so the decision (and the image) is the same in every run.
"""
from __future__ import annotations

import numpy as np

from pathtracer.integrator.guiding import SDTree

# auto: fewer samples than this leave too little to train with (benchmarks/guiding.py, 160x120: at 64
# spp the guide's training cost more than it saved on all three scenes)
GUIDING_MIN_SPP = 256
# time per ray of a guided, recording sample / an unguided, recording one: 1.42x on the indirect-lit
# scene, 1.45x on cornell-spheres (batches of 19,200 paths, 2-core AMD EPYC Zen 3, 2026-12-22, after
# the guide's float32 lookups; 1.9x before them)
GUIDED_COST = 1.45
# auto judges from iteration AUTO_FROM on; judging at 3 (a guide refined twice) cost 27% of the
# efficiency of the indirect scene at 256 spp where the guide was then switched off: 1 judges early
AUTO_FROM = 1


class GuideTraining:
    """The guide's state in one render: `tree` the SDTree of the iteration under way (None: no
    guiding), iteration_end the samples per pixel at which it ends, recording whether its
    samples are recorded; energy and count the records summed in batch order."""

    def __init__(self, scene, settings, spp_per_pass: int, smooth: bool) -> None:
        mode, spp = settings.guiding, settings.samples_per_pixel
        self.mode, self.spp, self.step = mode, spp, spp_per_pass
        on = smooth and (mode == "on" or (mode == "auto" and spp >= GUIDING_MIN_SPP and not settings.progressive
                                                 and not getattr(settings, "adaptive", False)))
        self.tree = SDTree.start(*_bounds(scene)) if on else None
        self.iteration_end = self._end(0, 0) if on else spp
        self.recording = on and self.iteration_end < spp
        self.energy = None       # the records' sums (building energies, counts, radiance per leaf)
        self.estimate = None     # (n,) float32 each pixel's mean (channel mean) when the guide was built
        self.start_sums = None   # (sum, sum_sq, samples, rays) of the film when the iteration began
        self.baseline = None     # iteration 0's (per-pixel sample variance, rays per sample)
        self.rays = 0
        self.switched_off_at = None  # samples per pixel where auto turned the guide off
        self.iterations = 0

    def _size(self, k: int) -> int:
        """2^(k + 1) samples per pixel (at least two: an iteration's own sample variance), whole passes."""
        return -(-(2 << k) // self.step) * self.step

    def _end(self, start: int, k: int) -> int:
        """Where iteration k starting at `start` ends: start + its size, or spp where less than its
        size would be left after it (it is then the last, and takes the rest)."""
        end = start + self._size(k)
        return self.spp if self.spp - end < self._size(k) else end

    def needs_film(self) -> bool:
        """Whether the film's sums are read between passes: while iterations are recorded."""
        return self.tree is not None and self.recording

    def pass_count(self, submitted: int, count: int) -> int:
        """The samples per pixel of the next pass: `count`, cut at the iteration's end."""
        return min(count, self.iteration_end - submitted) if self.tree is not None else count

    def may_submit(self, submitted: int) -> bool:
        """Whether a pass may start at `submitted` samples per pixel: not past the iteration's end."""
        return self.tree is None or submitted < self.iteration_end

    def job_args(self, lo: int, hi: int, count: int) -> tuple:
        """(guide or None, record, estimate) for batch [lo, hi) of a pass with `count` samples per
        pixel of this iteration (a guide that has learned nothing only bins the records: the batch
        samples the BSDF alone); estimate: the pixel means of its pixels (Russian roulette, None
        before any guide)."""
        if self.tree is None or not (self.recording or self.tree.guided.any()):
            return None, False, None
        estimate = None if self.estimate is None else self.estimate[lo // count:(hi - 1) // count + 1]
        return self.tree, self.recording, estimate

    def add(self, stats, rays: int) -> None:
        """A batch's binned records (energy, count) or None, in batch order."""
        self.rays += rays
        if stats is None:
            return
        self.energy = list(stats) if self.energy is None else [a + b for a, b in zip(self.energy, stats)]

    def begin(self, film) -> None:
        """Called before the iteration's first pass is added to the film."""
        if self.start_sums is None:
            self.start_sums = (film.sum.copy(), film.sum_sq.copy(), film.samples, self.rays)

    def after_pass(self, film) -> None:
        """At an iteration's end: judge it (auto), build the next guide, set the next end."""
        if self.tree is None or film.samples < self.iteration_end or not self.recording:
            return
        variance, rays = self._variance(film)
        k = self.tree.iteration
        if k == 0:
            self.baseline = (variance, rays)
        elif self.mode == "auto" and k >= AUTO_FROM and not self._pays(film, variance, rays):
            self.tree, self.switched_off_at, self.iteration_end = None, film.samples, self.spp
            return
        sums = self.energy if self.energy is not None else (np.zeros(self.tree.building.child.size),
                                                            np.zeros(self.tree.leaves), np.zeros(self.tree.leaves))
        self.tree = self.tree.next(*sums)
        self.estimate = (film.sum.mean(axis=0) / film.samples).astype(np.float32)
        self.iterations += 1
        self.energy = self.start_sums = None
        self.iteration_end = self._end(film.samples, k + 1)
        self.recording = self.iteration_end < self.spp

    def _variance(self, film) -> tuple:
        """(per-pixel sample variance (3, n) of the iteration just ended, its rays per sample)."""
        sum0, sum_sq0, samples0, rays0 = self.start_sums
        n = film.samples - samples0
        mean = (film.sum - sum0) / n
        variance = np.maximum((film.sum_sq - sum_sq0) / n - mean * mean, 0.0) * (n / (n - 1))
        return variance, (self.rays - rays0) / (n * film.sum.shape[1])

    def _pays(self, film, variance, rays) -> bool:
        """Whether the guided iteration's efficiency per sample, 1 / (relative variance x rays x
        GUIDED_COST), is at least iteration 0's; both relative to the pixel means of all samples so
        far, (sigma^2 / (mu^2 + 0.01)) averaged over pixels and channels."""
        mu = film.sum / film.samples
        scale = 1.0 / (mu * mu + 1e-2)
        base_variance, base_rays = self.baseline
        guided = float(np.mean(variance * scale)) * rays * GUIDED_COST
        return guided <= float(np.mean(base_variance * scale)) * base_rays

def _bounds(scene) -> tuple:
    """The scene's bounding box (scene coordinates), float64."""
    corners = scene.corners().reshape(-1, 3).astype(np.float64)
    return corners.min(axis=0), corners.max(axis=0)
