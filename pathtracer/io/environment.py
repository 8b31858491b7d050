"""Environment maps from EXR files.
"""
from __future__ import annotations

import os

from pathtracer.scene.environment import EnvironmentMap


def load_environment(path: str, limits=None) -> EnvironmentMap:
    """An equirectangular EXR file (checked like scene files: regular, size and pixel caps)."""
    from pathtracer.io.exr import read_exr
    return EnvironmentMap(read_exr(path, limits)[0], name=os.path.basename(path))
