"""A neutral default light for a scene that nothing lights, as a glTF viewer shows a model under
its default environment (a glTF file has no environment of its own; DamagedHelmet, lit only by
its emissive texture, renders almost black without one).

With settings.default_light (the CLI's default), and no punctual light, no environment and no
background: a scene without emitters is lit by DEFAULT_BACKGROUND at once; a scene with emitters
first gets a probe render (PROBE_WIDTH pixels across, PROBE_SPP spp, one thread, its own camera):
if fewer than LIT_FRACTION of the probe's pixels that see the scene reach LIT_RATIO x the
brightest emitter's luminance (emission factor x strength), its emitters light little of what
the camera sees and the background is DEFAULT_BACKGROUND too. The result's settings say so
(default_light) and the CLI's summary line names it. Measured at 48 px x 4 spp: the bundled
Cornell box 0.88 of its seen pixels lit, seen from outside (the OBJ's framing) 0.52,
EmissiveStrengthTest 0.64, DamagedHelmet 0.15.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np

DEFAULT_BACKGROUND = (1.0, 1.0, 1.0)  # uniform white radiance: a white furnace sky, no colour cast
PROBE_WIDTH, PROBE_SPP = 48, 4
LIT_RATIO = 1e-3  # a pixel is lit above this fraction of the brightest emitter's luminance
LIT_FRACTION = 1 / 3  # emitters light "little" of the view below this fraction of the pixels that see the scene
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)  # Rec. 709


def needs_default_light(scene, settings) -> bool:
    """Whether the render should be lit by DEFAULT_BACKGROUND (see the module)."""
    if not settings.default_light or settings.background is not None or settings.environment is not None:
        return False
    if scene.lights is not None and len(scene.lights):
        return False
    emission = np.asarray(scene.materials.emission, dtype=np.float32)
    emits = np.any(emission > 0, axis=1)
    if not len(scene.emissive_triangles()):  # none; but a file whose emitters were all dropped stays an error
        return not scene.dropped_emitters
    return _lit_fraction(scene, settings, float(np.max(emission[emits] @ LUMINANCE))) < LIT_FRACTION


def _lit_fraction(scene, settings, peak: float) -> float:
    """The fraction of a probe render's pixels that see the scene and reach LIT_RATIO x peak."""
    from pathtracer.render import render
    width = PROBE_WIDTH
    height = None if settings.width is None or settings.height is None else \
        max(1, round(PROBE_WIDTH * settings.height / settings.width))
    probe = dataclasses.replace(settings, width=width, height=height, spp=PROBE_SPP, threads=1, parallel="threads",
                                aovs=("depth",), time_limit=None, target_error=None, adaptive=False, guiding="off",
                                scheduler=None, default_light=False, allow_dark=True)
    with warnings.catch_warnings():  # the render's own set-up says them
        warnings.simplefilter("ignore")
        result = render(scene, probe)
    seen = result.aovs["depth"][..., 0] > 0
    if not seen.any():
        return 1.0  # the camera sees nothing of the scene: a background would only fill the frame
    luminance = result.image @ LUMINANCE
    return float(np.mean(luminance[seen] > LIT_RATIO * peak))


def with_default_light(scene, settings) -> tuple:
    """(settings, lit by default): the settings with DEFAULT_BACKGROUND where the scene needs it."""
    if not needs_default_light(scene, settings):
        return settings, False
    return dataclasses.replace(settings, background=DEFAULT_BACKGROUND), True
