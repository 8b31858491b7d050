"""The scene scripts of scenes/ (not in the package) as modules, for the benchmarks that render their
scenes: scenes/lights/make_lights.py (lights.py, light_tree.py, vs_mitsuba.py) and
scenes/indirect/make_indirect.py (guiding.py)."""
from __future__ import annotations

import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _script(folder: str, name: str):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scenes", folder, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make_lights():
    """The module scenes/lights/make_lights.py: main(folder, halls=False) writes the scenes, CAMERAS."""
    return _script("lights", "make_lights")


def make_indirect():
    """The module scenes/indirect/make_indirect.py: main(folder) writes the scene, CAMERAS."""
    return _script("indirect", "make_indirect")
