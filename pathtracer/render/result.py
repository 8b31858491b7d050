"""RenderResult: the image, its variance, the AOV layers and what the render did.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pathtracer.integrator.path import AOV_LAYOUT
from pathtracer.render.film import Film
from pathtracer.render.setup import _Setup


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
    # the path guide the last samples used (an integrator/guiding.py SDTree, in scene coordinates:
    # world - scene.center), None without guiding or where auto switched it off
    guide: object = None
    # samples of a last pass that a time limit cut at a batch boundary (render/deadline.py), in the
    # pixels its finished batches cover; spp counts whole passes; 0 without a cut
    cut_samples: int = 0

    def _repr_png_(self) -> bytes:
        """The image as a notebook shows it: the preview's sRGB, clipped (io/preview.py)."""
        from pathtracer.io.preview import png_bytes
        return png_bytes(self.image)

    def __repr__(self) -> str:  # the arrays' reprs would fill a notebook cell
        height, width = self.image.shape[:2]
        return (f"<RenderResult {width}x{height}, {self.spp} spp in {self.seconds:.2f} s, "
                f"stopped by {self.stopped_by}, layers {sorted(self.aovs) or 'none'}>")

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


def _result(setup: _Setup, film: Film, seconds: float, outcome: tuple, execution: dict) -> RenderResult:
    """The film's image and variances, with the settings the EXR header records (and `execution`:
    a cluster's scheduler and workers, cluster.DaskPool.header_fields); outcome: _PassLoop.run's."""
    settings = setup.settings
    stopped_by, embree_seconds, rays, reached_at = outcome
    variance = film.variance_of_mean()
    result = RenderResult(
        image=film.image(), variance=variance, spp=film.samples, seconds=seconds,
        paired_variance=film.paired_error_variance() if settings.paired else None,
        embree_seconds=embree_seconds, rays=rays,
        interrupted=stopped_by == "interrupt", stopped_by=stopped_by, target_reached_at=reached_at,
        settings={"spp": film.samples, "seed": settings.seed, "max_depth": settings.max_depth,
                  "pdf_convention": settings.pdf_convention.value, "sampler": settings.sampler,
                  "width": setup.width, "height": setup.height, "background": settings.background_radiance,
                  "camera": setup.camera.name,
                  "environment": getattr(setup.environment, "name", "") or "none",
                  **{name: getattr(settings, name) for name in ("time_limit", "target_error")
                     if getattr(settings, name) is not None}, **execution},
        aovs={name: variance if name == "variance" else film.aov_image(AOV_LAYOUT[name]) for name in settings.aovs},
        cut_samples=0 if film.extra is None else int(film.extra.sum()),
    )
    if result.cut_samples:  # the EXR header says so: its pixels differ in samples
        result.settings["cut_samples"] = result.cut_samples
    return result
