"""A render's set-up: what the settings resolve to for its scene (camera, image size,
environment map) and the scene-dependent checks.
"""
from __future__ import annotations

import dataclasses
import os
import warnings
from dataclasses import dataclass

from pathtracer.core.errors import PathtracerError
from pathtracer.render.settings import DEFAULT_WIDTH, IgnoredSetting, RenderSettings
from pathtracer.scene.camera import DEFAULT_FOV, Camera, frame_bbox

MAX_DERIVED_SIZE = 1 << 16  # the largest width or height derived from a camera's aspect ratio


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


@dataclass
class _Setup:
    """What a render's settings resolve to against its scene (the settings themselves are read
    from `settings`, the one record of them): its camera and image size, the environment map
    read, and the number of workers."""

    settings: RenderSettings
    camera: Camera
    width: int
    height: int
    environment: object  # scene/environment.py EnvironmentMap or None
    threads: int


def _set_up(scene, settings: RenderSettings) -> _Setup:
    """Reads the environment map, refuses a render that can only be black, chooses the camera and
    the image size, and checks that the film fits in memory (PathtracerError otherwise)."""
    environment = settings.environment
    if isinstance(environment, (str, bytes)) or hasattr(environment, "__fspath__"):
        from pathtracer.io.environment import load_environment
        environment = load_environment(os.fsdecode(environment), settings.input_limits)
    check_lighting(scene, settings.background_radiance, settings.allow_dark, environment)
    camera, width, height = view(scene, settings)
    _check_film_memory(width, height, settings.paired)
    return _Setup(settings=settings, camera=camera, width=width, height=height, environment=environment,
                  threads=settings.threads or os.cpu_count() or 1)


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
