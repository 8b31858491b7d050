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
from pathtracer.render.film import tiles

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


def iteration_summary(sums: tuple, start: tuple | None, baseline: np.ndarray | None) -> tuple:
    """One tile's figures at the end of an iteration (a cluster's tile owner computes them where
    its sums are, a local render tile by tile: the same additions). sums = (sum, sum_sq, samples)
    of the film now, start the same when the iteration began (None: an empty film), baseline
    iteration 0's per-pixel sample variance of the tile or None. Returns (estimate (n,) float32
    each pixel's channel mean, variance (3, n) the iteration's sample variance s^2, guided =
    sum of s^2 / (mu^2 + 0.01), base = the same sum for the baseline (0.0 without one))."""
    total, total_sq, samples = sums
    sum0, sum_sq0, samples0 = (0.0, 0.0, 0) if start is None else start
    n = samples - samples0
    mean = (total - sum0) / n
    variance = np.maximum((total_sq - sum_sq0) / n - mean * mean, 0.0) * (n / (n - 1))  # unbiased s^2
    mu = total / samples
    scale = 1.0 / (mu * mu + 1e-2)
    estimate = (total.mean(axis=0) / samples).astype(np.float32)
    base = 0.0 if baseline is None else float(np.sum(baseline * scale))
    return estimate, variance, float(np.sum(variance * scale)), base


class GuideTraining:
    """The guide's state in one render: `tree` the SDTree of the iteration under way (None: no
    guiding), iteration_end the samples per pixel at which it ends, recording whether its
    samples are recorded; energy and count the records summed in batch order. A local render
    calls begin(film) and after_pass(film); a cluster render's tile owners compute
    iteration_summary themselves and the pass loop calls conclude() with the figures."""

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
        self.start = None        # (samples per pixel, rays) when the iteration began
        self.start_sums = None   # a local film's (sum, sum_sq, samples) when the iteration began
        self.baseline = None     # a local film's iteration-0 sample variances, one (3, n) array a tile
        self.baseline_rays = None  # iteration 0's rays per sample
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

    def at_end(self, samples: int) -> bool:
        """Whether a recorded iteration ends at `samples` samples per pixel."""
        return self.needs_film() and samples >= self.iteration_end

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

    def begin(self, film, sums: bool = True) -> None:
        """Called before the iteration's first pass is added to the film; sums: keep a copy of
        the film's sums (a local render; a cluster's tile owners keep their own)."""
        if self.start is None:
            self.start = (film.samples, self.rays)
            if sums:
                self.start_sums = (film.sum.copy(), film.sum_sq.copy(), film.samples)

    def after_pass(self, film) -> None:
        """A local render's pass added: at an iteration's end the summary tile by tile, then conclude."""
        if not self.at_end(film.samples):
            return
        first, parts = self.tree.iteration == 0, []
        for i, (t0, t1) in enumerate(tiles(film.sum.shape[1])):
            start = None if self.start_sums is None else tuple(a[:, t0:t1] for a in self.start_sums[:2]) + \
                (self.start_sums[2],)
            part = iteration_summary((film.sum[:, t0:t1], film.sum_sq[:, t0:t1], film.samples), start,
                                     None if self.baseline is None else self.baseline[i])
            parts.append(part)
        if first:
            self.baseline = [variance for _, variance, _, _ in parts]
        self.conclude(film.samples, film.sum.shape[1], [(e, g, b) for e, _, g, b in parts])

    def conclude(self, samples: int, pixels: int, parts: list) -> None:
        """At an iteration's end: judge it (auto), build the next guide, set the next end. parts:
        each tile's (estimate, guided, base) of iteration_summary in tile order; self.rays the
        render's rays so far."""
        samples0, rays0 = self.start
        rays = (self.rays - rays0) / ((samples - samples0) * pixels)
        k = self.tree.iteration
        self.start = self.start_sums = None
        if k == 0:
            self.baseline_rays = rays
        elif self.mode == "auto" and k >= AUTO_FROM and not self._pays(parts, rays):
            self.tree, self.switched_off_at, self.iteration_end = None, samples, self.spp
            self.baseline = None
            return
        sums = self.energy if self.energy is not None else (np.zeros(self.tree.building.child.size),
                                                            np.zeros(self.tree.leaves), np.zeros(self.tree.leaves))
        self.tree = self.tree.next(*sums)
        self.estimate = np.concatenate([estimate for estimate, _, _ in parts])
        self.iterations += 1
        self.energy = None
        self.iteration_end = self._end(samples, k + 1)
        self.recording = self.iteration_end < self.spp

    def _pays(self, parts: list, rays: float) -> bool:
        """Whether the guided iteration's efficiency per sample, 1 / (relative variance x rays x
        GUIDED_COST), is at least iteration 0's; both relative to the pixel means of all samples so
        far, sum of s^2 / (mu^2 + 0.01) over pixels and channels (the tiles' sums added in tile
        order: the same figure on a cluster)."""
        guided = sum(g for _, g, _ in parts) * rays * GUIDED_COST
        return guided <= sum(b for _, _, b in parts) * self.baseline_rays


def _bounds(scene) -> tuple:
    """The scene's bounding box (scene coordinates), float64."""
    corners = scene.corners().reshape(-1, 3).astype(np.float64)
    return corners.min(axis=0), corners.max(axis=0)
