"""scenes/lights/make_lights.py (a script, not in the package) as a module, for the benchmarks that
render its scenes (lights.py, light_tree.py, vs_mitsuba.py)."""
from __future__ import annotations

import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def make_lights():
    """The module scenes/lights/make_lights.py: main(folder, halls=False) writes the scenes, CAMERAS."""
    spec = importlib.util.spec_from_file_location("make_lights", os.path.join(ROOT, "scenes", "lights", "make_lights.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
