"""render(): a render from its settings, in three steps: set-up, passes, result.
"""
from __future__ import annotations

import dataclasses
import time

from pathtracer.integrator.path import AOV_ROWS
from pathtracer.render.adaptive import AdaptiveFilm
from pathtracer.render.default_light import DEFAULT_BACKGROUND, with_default_light
from pathtracer.render.film import Film
from pathtracer.render.passes import _PassLoop
from pathtracer.render.result import RenderResult, _result
from pathtracer.render.settings import RenderSettings
from pathtracer.render.setup import _set_up
from pathtracer.render.workers import JobRecipe, _pool, traces_aovs


def render(scene, *args, settings: RenderSettings | None = None, progress=None, should_stop=None, status=None,
           watch=None, **options) -> RenderResult:
    """Render ``scene``; the result's image is (H, W, 3) float32 linear RGB.

    render(scene, settings) with a RenderSettings (render/settings.py documents every option), or the
    keyword form render(scene, width, height, spp=16, ...) whose keywords are RenderSettings
    fields (width and height may come first, positionally); keywords given with a settings object
    replace its fields. A bad value raises SettingsError before anything is read; what cannot be
    rendered with this scene (see _set_up and view) raises PathtracerError.
    progress(done_spp, total_spp) and status(PassStatus) are called after each pass (the status
    also has the seconds spent and, with a target error, the error estimate); should_stop() is
    polled between passes (an interrupted render keeps the samples it has); watch(PassStatus,
    PassImages) is called after each pass, before status, with the image so far on request
    (render/passes.py PassImages: image(), layers()). The image is the same bit for bit
    whatever settings.threads and settings.parallel.
    """
    settings = _settings_of(args, settings, options)
    settings, lit_by_default = with_default_light(scene, settings)
    setup = _set_up(scene, settings)
    recipe = JobRecipe.of(scene, setup)
    job = recipe if settings.scheduler is not None else recipe.build()  # a cluster's workers build their own
    film = (AdaptiveFilm(setup.width, setup.height) if settings.adaptive else
            Film(setup.width, setup.height, settings.paired, AOV_ROWS if traces_aovs(settings) else 0))
    start = time.perf_counter()
    with _pool(job, setup) as pool:
        loop = _PassLoop(pool, job, film, setup, start, (progress, status, should_stop, watch), scene)
        outcome = loop.run()
        execution = pool.header_fields() if hasattr(pool, "header_fields") else {}
    result = _result(setup, film, time.perf_counter() - start, outcome, execution)
    result.guide = loop.training.tree
    if lit_by_default:  # the header and the summary name the light the scene did not have
        result.settings["default_light"] = "white background " + ",".join(f"{c:g}" for c in DEFAULT_BACKGROUND)
    return result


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
