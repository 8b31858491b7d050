"""pathtracer: a NumPy wavefront path tracer whose BSDFs report densities per
unit projected solid angle and whose lights report densities per unit area."""
from __future__ import annotations

__version__ = "0.1.0"

from pathtracer.core.errors import PathtracerError, SceneError, SettingsError  # noqa: E402
from pathtracer.io.loader import load_scene  # noqa: E402
from pathtracer.render import render  # noqa: E402
from pathtracer.render.result import RenderResult  # noqa: E402
from pathtracer.render.settings import RenderSettings  # noqa: E402

__all__ = ["load_scene", "render", "RenderSettings", "RenderResult", "PathtracerError", "SceneError",
           "SettingsError", "__version__"]
