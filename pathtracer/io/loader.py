"""Scene loading by file type."""
from __future__ import annotations

import os

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import InputLimits
from pathtracer.io.files import SceneFiles, check_regular_input

FORMATS = {".obj": "obj", ".gltf": "gltf", ".glb": "gltf"}


def load_scene(path, limits: InputLimits | None = None):
    """Load an OBJ (+MTL) or glTF 2.0 (.gltf/.glb) file as a Scene.

    limits: what the loaders may read (limits.InputLimits): by default only regular files under the
    scene file's folder, at most 4 GiB each, images of at most 2^26 pixels."""
    path = os.fspath(path)
    check_regular_input(path)
    kind = FORMATS.get(os.path.splitext(path)[1].lower())
    if kind is None:
        raise SceneError(f"{path}: unknown scene format (expected .obj, .gltf or .glb)")
    files = SceneFiles(path, limits)
    try:
        if kind == "obj":
            from pathtracer.io.obj import load_obj
            return load_obj(path, files)
        from pathtracer.io.gltf import load_gltf
        return load_gltf(path, files)
    except OSError as exc:
        raise SceneError(f"{path}: {exc.strerror or exc}") from None
    except MemoryError:
        raise SceneError(f"{path}: out of memory while loading the scene") from None
