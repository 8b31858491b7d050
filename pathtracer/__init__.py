"""pathtracer: a NumPy wavefront path tracer whose BSDFs report densities per
unit projected solid angle and whose lights report densities per unit area."""
from __future__ import annotations

__version__ = "0.1.0"

from pathtracer.core.errors import PathtracerError, SceneError, SettingsError  # noqa: E402
from pathtracer.io.loader import load_scene  # noqa: E402
from pathtracer.render import render  # noqa: E402
from pathtracer.render.result import RenderResult  # noqa: E402
from pathtracer.render.settings import RenderSettings  # noqa: E402

__all__ = ["load_scene", "render", "show", "RenderSettings", "RenderResult", "PathtracerError", "SceneError",
           "SettingsError", "__version__"]


def show(what, exposure: float = 0.0, tonemap: str = "clip", layer: str | None = None):
    """An EXR file (a path) or a RenderResult as a picture (io/preview.py Picture, the preview's
    exposure and tone curve): displayed at once in Jupyter or IPython, and returned (a notebook
    cell's last value shows itself too). layer: one of a result's AOV layers of three channels
    instead of its image."""
    import os

    from pathtracer.io.preview import Picture
    if isinstance(what, RenderResult):
        image, name = (what.image if layer is None else what.aovs[layer]), layer or ""
    elif isinstance(what, (str, os.PathLike)):
        if layer is not None:
            raise ValueError("layer= picks one of a RenderResult's layers; an EXR shows its image")
        from pathtracer.io.exr import read_exr
        image, name = read_exr(os.fspath(what))[0], os.path.basename(os.fspath(what))
    else:
        raise TypeError(f"show() takes an EXR's path or a RenderResult (got {type(what).__name__})")
    picture = Picture(image, exposure, tonemap, name)
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:
        return picture
    if get_ipython() is not None:
        display(picture)
        return None  # displayed once: a returned value would show a second time
    return picture
